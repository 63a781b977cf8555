use std::path::PathBuf;

/// What kind of problem a scenario file has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScenarioErrorKind {
    /// The file could not be read.
    Io,
    /// Not valid TOML.
    Syntax,
    /// A key the format does not have.
    UnknownField,
    /// A required key is absent.
    MissingField,
    /// A value of the wrong type or shape (a string for a number, three items for two, …).
    WrongType,
    /// A value that is well-formed but wrong: NaN, negative mass, outside the workspace, …
    Invalid,
    /// A referenced URDF file could not be used.
    Urdf,
}

/// A scenario file that cannot be loaded: which file, where in it (line, variant, field) and
/// what is wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct ScenarioError {
    /// The file (or the name given to text loaded from memory).
    pub file: PathBuf,
    /// 1-based line, where known.
    pub line: Option<usize>,
    /// 1-based column, where known.
    pub column: Option<usize>,
    /// The variant being loaded, for errors in a `[[variants]]` entry.
    pub variant: Option<String>,
    /// Dotted path of the field, e.g. `object.mass`.
    pub field: Option<String>,
    /// Kind of problem.
    pub kind: ScenarioErrorKind,
    /// What is wrong, in words.
    pub message: String,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file.display())?;
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(f, ":{l}:{c}")?,
            (Some(l), None) => write!(f, ":{l}")?,
            _ => {}
        }
        f.write_str(": ")?;
        if let Some(v) = &self.variant {
            write!(f, "variant `{v}`: ")?;
        }
        if let Some(field) = &self.field {
            write!(f, "{field}: ")?;
        }
        f.write_str(&self.message)
    }
}
