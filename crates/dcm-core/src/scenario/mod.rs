//! Scenario files: a task (or a family of task variants) in TOML. The format is documented in
//! `docs/scenarios.md`; [`Scenario::load`] reads and validates a file into [`Task`]s in SI
//! units, and every refusal names the file, the line where it can, the field and the problem.

mod convert;
mod error;
mod raw;
mod spans;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

pub use error::{ScenarioError, ScenarioErrorKind};

use crate::model::Task;
use spans::{LineIndex, line_column};

/// Largest scenario file accepted (bytes).
pub const MAX_SCENARIO_BYTES: usize = 4 << 20;
/// Largest number of variants in one scenario.
pub const MAX_VARIANTS: usize = 100;

/// A loaded scenario: its base task, then one task per `[[variants]]` entry.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The scenario's name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Where it was loaded from.
    pub source: PathBuf,
    /// The base task first, then the variants in file order.
    pub tasks: Vec<Task>,
}

/// Where a problem was found, before it is turned into a [`ScenarioError`].
#[derive(Debug)]
pub(crate) struct Fault {
    pub field: Option<String>,
    pub kind: ScenarioErrorKind,
    pub message: String,
}

impl Fault {
    pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self { field: Some(field.into()), kind: ScenarioErrorKind::Invalid, message: message.into() }
    }
}

// A scenario error carries file, line, variant and field by value; loading is a cold path and
// the error is meant to be read, so it is not boxed.
#[allow(clippy::result_large_err)]
impl Scenario {
    /// Reads and validates a scenario file. URDF files it references are resolved relative to
    /// the file's directory.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let io_error = |message: String| ScenarioError {
            file: path.to_path_buf(),
            line: None,
            column: None,
            variant: None,
            field: None,
            kind: ScenarioErrorKind::Io,
            message,
        };
        let meta = std::fs::metadata(path).map_err(|e| io_error(format!("cannot read: {e}")))?;
        if meta.len() > MAX_SCENARIO_BYTES as u64 {
            return Err(io_error(format!(
                "{} bytes is larger than the {MAX_SCENARIO_BYTES} bytes accepted",
                meta.len()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| io_error(format!("cannot read: {e}")))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, path, dir)
    }

    /// Parses and validates scenario text. `source` names it in errors; `base_dir` is where
    /// relative URDF paths are resolved.
    pub fn from_toml(text: &str, source: &Path, base_dir: &Path) -> Result<Self, ScenarioError> {
        let index = LineIndex::new(text);
        let error = |variant: Option<(usize, &str)>, fault: Fault| {
            let located = fault.field.as_deref().and_then(|f| match variant {
                Some((i, _)) => index.locate_in_variant(i, f),
                None => index.locate(f),
            });
            ScenarioError {
                file: source.to_path_buf(),
                line: located.map(|l| l.0),
                column: located.map(|l| l.1),
                variant: variant.map(|(_, name)| name.to_string()),
                field: fault.field,
                kind: fault.kind,
                message: fault.message,
            }
        };
        if text.len() > MAX_SCENARIO_BYTES {
            return Err(error(
                None,
                Fault {
                    field: None,
                    kind: ScenarioErrorKind::Io,
                    message: format!("{} bytes is larger than the {MAX_SCENARIO_BYTES} bytes accepted", text.len()),
                },
            ));
        }
        let mut document: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let at = e.span().map(|s| line_column(text, s.start));
            ScenarioError {
                file: source.to_path_buf(),
                line: at.map(|a| a.0),
                column: at.map(|a| a.1),
                variant: None,
                field: None,
                kind: ScenarioErrorKind::Syntax,
                message: format!("TOML syntax error: {}", e.message().trim()),
            }
        })?;
        let variants = match document.remove("variants") {
            None => Vec::new(),
            Some(toml::Value::Array(items)) => items,
            Some(_) => {
                return Err(error(
                    None,
                    Fault {
                        field: Some("variants".into()),
                        kind: ScenarioErrorKind::WrongType,
                        message: "must be an array of tables ([[variants]])".into(),
                    },
                ));
            }
        };
        if variants.len() > MAX_VARIANTS {
            return Err(error(
                None,
                Fault::invalid("variants", format!("at most {MAX_VARIANTS} variants, got {}", variants.len())),
            ));
        }
        let base = convert::task_from_table(document.clone(), base_dir, None).map_err(|f| error(None, f))?;
        let mut tasks = vec![base];
        let mut names = BTreeSet::new();
        for (i, item) in variants.into_iter().enumerate() {
            let field = format!("variants[{i}]");
            let toml::Value::Table(mut overrides) = item else {
                return Err(error(
                    None,
                    Fault { field: Some(field), kind: ScenarioErrorKind::WrongType, message: "must be a table".into() },
                ));
            };
            let name = match overrides.remove("name") {
                Some(toml::Value::String(s)) if valid_variant_name(&s) => s,
                Some(toml::Value::String(s)) => {
                    return Err(error(
                        None,
                        Fault::invalid(
                            format!("{field}.name"),
                            format!("`{s}`: variant names are non-empty and use letters, digits, `_`, `-` and `.`"),
                        ),
                    ));
                }
                Some(_) => {
                    return Err(error(
                        None,
                        Fault {
                            field: Some(format!("{field}.name")),
                            kind: ScenarioErrorKind::WrongType,
                            message: "must be a string".into(),
                        },
                    ));
                }
                None => {
                    return Err(error(
                        None,
                        Fault {
                            field: Some(format!("{field}.name")),
                            kind: ScenarioErrorKind::MissingField,
                            message: "missing: every variant needs a name".into(),
                        },
                    ));
                }
            };
            if !names.insert(name.clone()) {
                return Err(error(None, Fault::invalid(format!("{field}.name"), format!("`{name}` is used twice"))));
            }
            let mut merged = document.clone();
            merge(&mut merged, overrides);
            let task = convert::task_from_table(merged, base_dir, Some(name.clone()))
                .map_err(|f| error(Some((i, &name)), f))?;
            tasks.push(task);
        }
        Ok(Self {
            name: tasks[0].name.clone(),
            description: tasks[0].description.clone(),
            source: source.to_path_buf(),
            tasks,
        })
    }

    /// Every task: the base first, then the variants in file order.
    pub fn tasks(&self) -> &[Task] {
        &self.tasks
    }

    /// The base task.
    pub fn base(&self) -> &Task {
        &self.tasks[0]
    }

    /// The task of the variant `name`.
    pub fn variant(&self, name: &str) -> Option<&Task> {
        self.tasks.iter().find(|t| t.variant.as_deref() == Some(name))
    }

    /// One line: name, object, agent, motion, partner, variants.
    pub fn summary(&self) -> String {
        let t = self.base();
        let d = (t.goal.pose.x - t.start.pose.x).hypot(t.goal.pose.z - t.start.pose.z);
        let rot = (t.goal.pose.phi - t.start.pose.phi).to_degrees();
        let hands = match t.agent.end_effectors.len() {
            1 => "1 end-effector".to_string(),
            n => format!("{n} end-effectors"),
        };
        let partner = match &t.partner {
            Some(p) if p.switches.is_empty() => "partner".to_string(),
            Some(p) => format!("partner ({})", count(p.switches.len(), "switch", "switches")),
            None => "no partner".to_string(),
        };
        let kind = if t.impact.is_some() { "impact-aware, " } else { "" };
        let variants = match self.tasks.len() - 1 {
            0 => String::new(),
            n => format!(", {}", count(n, "variant", "variants")),
        };
        format!(
            "{}: {}{}, {} kg; {hands}; {:.2} m, {rot:+.0}°; {partner}{variants}",
            self.name,
            kind,
            t.object.shape.describe(),
            t.object.mass,
            d
        )
    }
}

fn count(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

fn valid_variant_name(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

/// Deep merge: tables merge key by key, anything else (numbers, strings, arrays) is replaced.
fn merge(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

impl LineIndex {
    /// For an error in variant `i`: the line in the variant's own table if it sets the field
    /// (or an enclosing table), otherwise the line in the base document.
    fn locate_in_variant(&self, i: usize, field: &str) -> Option<(usize, usize)> {
        let own = format!("variants[{i}].{field}");
        let floor = format!("variants[{i}]");
        let mut p = own;
        loop {
            if p == floor {
                break;
            }
            if let Some(hit) = self.exact(&p) {
                return Some(hit);
            }
            match p.rfind(['.', '[']) {
                Some(cut) => p.truncate(cut),
                None => break,
            }
        }
        self.locate(field).or_else(|| self.exact(&floor))
    }
}

/// A scenario's text without its `[[switches]]`: the task as a robot is told it (the partner's
/// change of mind being for the robot to find out; `Task::without_switches`).
pub fn text_without_switches(text: &str) -> Result<String, String> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
    table.remove("switches");
    toml::to_string(&table).map_err(|e| e.to_string())
}
