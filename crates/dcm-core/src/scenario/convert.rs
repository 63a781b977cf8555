//! From the raw schema to a validated [`Task`]: units, documented defaults, geometry, and then
//! [`Task::validate`] for every relation between fields.

use std::collections::BTreeMap;
use std::path::Path;

use super::raw::*;
use super::{Fault, ScenarioErrorKind};
use crate::geometry::{Shape, ShapeError, UrdfError, Vec2, read_urdf_link};
use crate::model::{
    Agent, Carrying, ContactAngle, Corridor, EndEffector, Goal, Gravity, ImpactObjective, ImpactTask, Object, Partner,
    PartnerParams, Pose, Side, State, Structure, StructureRow, Task, TimeBounds, Twist, Workspace,
};

/// Default clearance of a free end-effector from the surface (m).
pub const DEFAULT_FREE_MARGIN: f64 = 0.01;
/// Default knots per phase (SPEC §2).
pub const DEFAULT_KNOTS_PER_PHASE: usize = 6;
/// Default bounds on the impact-aware force-transmission parameter α (1/s).
pub const DEFAULT_ALPHA_BOUNDS: [f64; 2] = [0.5, 20.0];

pub(crate) fn task_from_table(table: toml::Table, base_dir: &Path, variant: Option<String>) -> Result<Task, Fault> {
    let raw: RawScenario = serde_path_to_error::deserialize(table).map_err(schema_fault)?;
    let task = convert(raw, base_dir, variant)?;
    task.validate().map_err(|e| Fault::invalid(e.field, e.problem))?;
    Ok(task)
}

/// A serde error, with the path of the offending field and the kind of problem.
fn schema_fault(e: serde_path_to_error::Error<toml::de::Error>) -> Fault {
    let path = e.path().to_string();
    let message = e.inner().message().trim().to_string();
    // serde_path_to_error's path ends at the unknown key itself, but at the enclosing table
    // for a missing one.
    let named = |prefix: &str| {
        message.strip_prefix(prefix).and_then(|rest| rest.split('`').nth(1)).map(|key| {
            if path == "." {
                key.to_string()
            } else if path == key || path.ends_with(&format!(".{key}")) {
                path.clone()
            } else {
                format!("{path}.{key}")
            }
        })
    };
    let (kind, field) = if message.starts_with("unknown field") {
        (ScenarioErrorKind::UnknownField, named("unknown field"))
    } else if message.starts_with("missing field") {
        (ScenarioErrorKind::MissingField, named("missing field"))
    } else if message.starts_with("unknown variant") {
        (ScenarioErrorKind::Invalid, Some(path.clone()))
    } else {
        (ScenarioErrorKind::WrongType, Some(path.clone()))
    };
    let message = match kind {
        ScenarioErrorKind::UnknownField => format!("{message} (see docs/scenarios.md)"),
        _ => message,
    };
    Fault { field: field.filter(|f| f != "."), kind, message }
}

fn convert(raw: RawScenario, base_dir: &Path, variant: Option<String>) -> Result<Task, Fault> {
    let object = object(raw.object, base_dir)?;
    let corridor = corridor(raw.corridor, &object)?;
    let agent = agent(&raw.agent)?;
    let start = State {
        pose: pose("start.pose", &raw.start.pose)?,
        velocity: twist("start.velocity", raw.start.velocity.as_ref())?,
    };
    let start_contacts = contacts(raw.start.contacts, raw.start.contacts_deg)?;
    let goal = Goal {
        pose: pose("goal.pose", &raw.goal.pose)?,
        velocity: twist("goal.velocity", raw.goal.velocity.as_ref())?,
        as_constraint: raw.goal.constraint.unwrap_or(false),
    };
    let time = time(raw.time);
    let knots_per_phase = match raw.knots_per_phase {
        None => DEFAULT_KNOTS_PER_PHASE,
        Some(k) => usize::try_from(k)
            .map_err(|_| Fault::invalid("knots_per_phase", format!("must be between 2 and 1000, got {k}")))?,
    };
    let structure = raw.structure.map(structure).transpose()?;
    let (partner, goal_switches) = partner_and_switches(raw.partner, raw.switches, goal.pose)?;
    let impact = impact(raw.impact)?;
    Ok(Task {
        name: raw.name,
        variant,
        description: raw.description.unwrap_or_default(),
        object,
        agent,
        partner,
        gravity: if raw.gravity { Gravity::VerticalPlane } else { Gravity::TableTop },
        start,
        start_contacts,
        goal,
        goal_switches,
        time,
        knots_per_phase,
        corridor,
        carrying: carrying(raw.carrying)?,
        structure,
        impact,
    })
}

/// The agent: its end-effectors by name, their bounds, the workspace.
fn agent(raw: &RawAgent) -> Result<Agent, Fault> {
    let end_effectors = raw
        .end_effectors
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let side = Side::parse(name).ok_or_else(|| {
                Fault::invalid(
                    format!("agent.end_effectors[{i}]"),
                    format!("`{name}`: end-effectors are \"left\" and \"right\""),
                )
            })?;
            Ok(EndEffector { side, max_force: raw.max_force, max_acceleration: raw.max_acceleration })
        })
        .collect::<Result<Vec<_>, Fault>>()?;
    let agent = Agent {
        end_effectors,
        workspace: Workspace { x: raw.workspace.x, z: raw.workspace.z },
        free_margin: raw.free_margin.unwrap_or(DEFAULT_FREE_MARGIN),
    };
    Ok(agent)
}

/// The time bounds, each left out taking its default.
fn time(raw: Option<RawTime>) -> TimeBounds {
    let defaults = TimeBounds::default();
    match raw {
        None => defaults,
        Some(t) => TimeBounds {
            max_total: t.max_total.unwrap_or(defaults.max_total),
            max_contact_phase: t.max_contact_phase.unwrap_or(defaults.max_contact_phase),
            max_free_phase: t.max_free_phase.unwrap_or(defaults.max_free_phase),
            min_phase: t.min_phase.unwrap_or(defaults.min_phase),
        },
    }
}

/// The partner, its switches, and the goal's switches (at a time, a new goal).
#[allow(clippy::type_complexity)]
fn partner_and_switches(
    raw: Option<RawPartner>,
    switches: Option<Vec<RawSwitch>>,
    goal: Pose,
) -> Result<(Option<Partner>, Vec<(f64, Pose)>), Fault> {
    let mut goal_switches = Vec::new();
    let mut partner = match raw {
        None => None,
        Some(p) => Some(Partner {
            initial: PartnerParams {
                goal: match &p.goal {
                    Some(g) => pose("partner.goal", g)?,
                    None => goal,
                },
                goal_velocity: twist("partner.goal_velocity", p.goal_velocity.as_ref())?,
                stiffness: p.stiffness,
                damping: p.damping,
            },
            switches: Vec::new(),
        }),
    };
    for (i, s) in switches.unwrap_or_default().into_iter().enumerate() {
        let field = format!("switches[{i}]");
        if s.goal.is_none() && s.partner.is_none() {
            return Err(Fault::invalid(field, "a switch changes `goal`, `partner` or both; this one changes nothing"));
        }
        if let Some(g) = &s.goal {
            goal_switches.push((s.at, pose(&format!("{field}.goal"), g)?));
        }
        if let Some(update) = s.partner {
            let Some(p) = partner.as_mut() else {
                return Err(Fault::invalid(format!("{field}.partner"), "the scenario has no [partner] to switch"));
            };
            let previous = p.switches.last().map_or(p.initial, |(_, q)| *q);
            let next = PartnerParams {
                goal: match &update.goal {
                    Some(g) => pose(&format!("{field}.partner.goal"), g)?,
                    None => previous.goal,
                },
                goal_velocity: match &update.goal_velocity {
                    Some(v) => twist(&format!("{field}.partner.goal_velocity"), Some(v))?,
                    None => previous.goal_velocity,
                },
                stiffness: update.stiffness.unwrap_or(previous.stiffness),
                damping: update.damping.unwrap_or(previous.damping),
            };
            p.switches.push((s.at, next));
        }
    }

    Ok((partner, goal_switches))
}

/// The impact task, when the scenario has one.
fn impact(raw: Option<RawImpact>) -> Result<Option<ImpactTask>, Fault> {
    Ok(match raw {
        None => None,
        Some(imp) => Some(ImpactTask {
            objective: match (imp.objective, imp.push_target) {
                (RawImpactObjective::Halt, None) => ImpactObjective::Halt,
                (RawImpactObjective::Halt, Some(_)) => {
                    return Err(Fault::invalid("impact.push_target", "only used with objective = \"halt_and_push\""));
                }
                (RawImpactObjective::HaltAndPush, Some(target)) => ImpactObjective::HaltAndPush { target },
                (RawImpactObjective::HaltAndPush, None) => {
                    return Err(Fault {
                        field: Some("impact.push_target".into()),
                        kind: ScenarioErrorKind::MissingField,
                        message: "missing: objective \"halt_and_push\" needs a push target".into(),
                    });
                }
            },
            alpha_bounds: imp.alpha_bounds.unwrap_or(DEFAULT_ALPHA_BOUNDS),
        }),
    })
}

/// The task's corridor, if the scenario asks for one: the object's default for what it leaves
/// out (`[corridor]` alone asks for the default).
fn corridor(raw: Option<RawCorridor>, object: &Object) -> Result<Option<Corridor>, Fault> {
    let default = Corridor::for_radius(object.shape.spline().max_radius());
    let Some(c) = raw else { return Ok(None) };
    // `enabled = false` removes it whatever else the table holds: a variant's table is merged
    // into the base's, so that is how a variant takes the base's corridor away.
    if c.enabled == Some(false) {
        return Ok(None);
    }
    Ok(Some(Corridor {
        half_width: c.half_width.unwrap_or(default.half_width),
        angle_margin: c.angle_margin_deg.map_or(default.angle_margin, f64::to_radians),
    }))
}

/// The task's carrying limits, if the scenario asks for them: the defaults for what it leaves
/// out (`[carrying]` alone asks for the defaults).
fn carrying(raw: Option<RawCarrying>) -> Result<Option<Carrying>, Fault> {
    let d = Carrying::default();
    let Some(c) = raw else { return Ok(None) };
    if c.enabled == Some(false) {
        return Ok(None);
    }
    Ok(Some(Carrying {
        max_speed: c.max_speed.unwrap_or(d.max_speed),
        max_turn_rate: c.max_turn_rate_deg.map_or(d.max_turn_rate, f64::to_radians),
        min_free_phase: c.min_free_phase.unwrap_or(d.min_free_phase),
        duration_weight: c.duration_weight.unwrap_or(d.duration_weight),
        smoothness_weight: c.smoothness_weight.unwrap_or(d.smoothness_weight),
    }))
}

fn object(raw: RawObject, base_dir: &Path) -> Result<Object, Fault> {
    let shape_fault = |suffix: &str, e: ShapeError| {
        let field = match &e {
            ShapeError::BadDimension { what, .. } | ShapeError::NotFinite(what) => format!("object.shape.{what}"),
            ShapeError::BadCornerRadius(_) => "object.shape.corner_radius".to_string(),
            ShapeError::PointNotFinite(i) => format!("object.shape.{suffix}[{i}]"),
            _ => format!("object.shape.{suffix}"),
        };
        Fault::invalid(field, e.to_string())
    };
    let points = |v: &[[f64; 2]]| v.iter().map(|p| Vec2::new(p[0], p[1])).collect::<Vec<_>>();
    let mut urdf_mass = None;
    let mut urdf_inertia = None;
    let shape = match raw.shape {
        RawShape::Circle { radius } => Shape::circle(radius).map_err(|e| shape_fault("radius", e))?,
        RawShape::Rectangle { width, height, corner_radius } => {
            Shape::rectangle(width, height, corner_radius).map_err(|e| shape_fault("width", e))?
        }
        RawShape::Polygon { vertices, corner_radius } => {
            Shape::polygon(&points(&vertices), corner_radius).map_err(|e| shape_fault("vertices", e))?
        }
        RawShape::Samples { points: p } => Shape::from_samples(&points(&p)).map_err(|e| shape_fault("points", e))?,
        RawShape::Urdf { file, link, axis, corner_radius } => {
            let path = base_dir.join(&file);
            let urdf_fault = |e: UrdfError| Fault {
                field: Some("object.shape.file".into()),
                kind: ScenarioErrorKind::Urdf,
                message: format!("{}: {e}", path.display()),
            };
            let link = read_urdf_link(&path, link.as_deref()).map_err(urdf_fault)?;
            urdf_mass = link.mass;
            urdf_inertia = link.inertia.map(|i| i[axis as usize]);
            Shape::from_solid(link.geometry, axis, corner_radius).map_err(|e| shape_fault("file", e))?
        }
    };
    let mass = match (raw.mass, urdf_mass) {
        (Some(m), _) | (None, Some(m)) => m,
        (None, None) => {
            return Err(Fault {
                field: Some("object.mass".into()),
                kind: ScenarioErrorKind::MissingField,
                message: "missing (required unless the URDF link's <inertial> gives it)".into(),
            });
        }
    };
    // Checked here as well as in `Task::validate` so that a bad mass is reported as such and
    // not as the bad inertia computed from it.
    if !mass.is_finite() || mass <= 0.0 {
        return Err(Fault::invalid("object.mass", format!("must be a positive finite number, got {mass}")));
    }
    let inertia = raw.inertia.or(if raw.mass.is_none() { urdf_inertia } else { None });
    Ok(Object::new(shape, mass, raw.friction, inertia))
}

fn angle(field: &str, raw: &RawPlanar) -> Result<f64, Fault> {
    match (raw.phi, raw.phi_deg) {
        (Some(rad), None) => Ok(rad),
        (None, Some(deg)) => Ok(deg.to_radians()),
        (Some(_), Some(_)) => {
            Err(Fault::invalid(format!("{field}.phi_deg"), "give either phi (rad) or phi_deg (degrees), not both"))
        }
        (None, None) => Err(Fault {
            field: Some(format!("{field}.phi")),
            kind: ScenarioErrorKind::MissingField,
            message: "missing: give phi (rad) or phi_deg (degrees)".into(),
        }),
    }
}

fn pose(field: &str, raw: &RawPlanar) -> Result<Pose, Fault> {
    Ok(Pose::new(raw.x, raw.z, angle(field, raw)?))
}

fn twist(field: &str, raw: Option<&RawPlanar>) -> Result<Twist, Fault> {
    match raw {
        None => Ok(Twist::default()),
        Some(v) => Ok(Twist::new(v.x, v.z, angle(field, v)?)),
    }
}

fn contacts(
    rad: Option<BTreeMap<String, f64>>,
    deg: Option<BTreeMap<String, f64>>,
) -> Result<Vec<ContactAngle>, Fault> {
    let (table, key, scale) = match (rad, deg) {
        (Some(_), Some(_)) => {
            return Err(Fault::invalid(
                "start.contacts_deg",
                "give either contacts (rad) or contacts_deg (degrees), not both",
            ));
        }
        (Some(r), None) => (r, "contacts", 1.0),
        (None, Some(d)) => (d, "contacts_deg", std::f64::consts::PI / 180.0),
        (None, None) => return Ok(Vec::new()),
    };
    table
        .into_iter()
        .map(|(name, value)| {
            let side = Side::parse(&name).ok_or_else(|| {
                Fault::invalid(format!("start.{key}.{name}"), "end-effectors are \"left\" and \"right\"")
            })?;
            if !value.is_finite() {
                return Err(Fault::invalid(
                    format!("start.{key}.{name}"),
                    format!("must be a finite number, got {value}"),
                ));
            }
            Ok(ContactAngle { side, beta: value * scale })
        })
        .collect()
}

fn structure(table: BTreeMap<String, Vec<i64>>) -> Result<Structure, Fault> {
    let mut rows = Vec::new();
    for (name, phases) in table {
        let field = format!("structure.{name}");
        let side =
            Side::parse(&name).ok_or_else(|| Fault::invalid(&field, "end-effectors are \"left\" and \"right\""))?;
        let in_contact = phases
            .iter()
            .enumerate()
            .map(|(i, v)| match v {
                0 => Ok(false),
                1 => Ok(true),
                other => Err(Fault::invalid(
                    format!("{field}[{i}]"),
                    format!("must be 1 (contact) or 0 (free), got {other}"),
                )),
            })
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(StructureRow { end_effector: side, in_contact });
    }
    rows.sort_by_key(|r| r.end_effector);
    Ok(Structure { rows })
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::{Carrying, Corridor, Scenario};

    const BASE: &str = r#"
name = "carried"
gravity = true
[object]
mass = 1.0
friction = 0.5
shape = { type = "rectangle", width = 0.36, height = 0.64 }
[agent]
end_effectors = ["left", "right"]
max_force = 50.0
workspace = { x = [-1.0, 1.0], z = [-1.0, 1.0] }
[start]
pose = { x = 0.0, z = 0.0, phi_deg = 0.0 }
[goal]
pose = { x = 0.3, z = 0.3, phi_deg = 90.0 }
"#;

    fn load(extra: &str) -> Scenario {
        Scenario::from_toml(&format!("{BASE}{extra}"), Path::new("carried.toml"), Path::new(".")).expect("loads")
    }

    #[test]
    fn corridor_and_carrying_are_asked_for_and_take_defaults_for_what_is_left_out() {
        let plain = load("");
        assert_eq!((plain.base().corridor, plain.base().carrying), (None, None));

        let asked = load("[corridor]\n[carrying]\nmax_speed = 0.3\n");
        let task = asked.base();
        let radius = task.object.shape.spline().max_radius();
        assert_eq!(task.corridor, Some(Corridor::for_radius(radius)));
        assert!((task.corridor.expect("corridor").half_width - 0.5 * radius).abs() < 1e-12);
        assert_eq!(task.carrying, Some(Carrying { max_speed: 0.3, ..Carrying::default() }));

        // A variant removes what the base asks for.
        let removed = load(
            "[corridor]\nhalf_width = 0.1\n[carrying]\n[[variants]]\nname = \"free\"\ncorridor = { enabled = false }\ncarrying = { enabled = false }\n",
        );
        let base = removed.base();
        assert_eq!(base.corridor.map(|c| c.half_width), Some(0.1));
        let free = removed.variant("free").expect("variant");
        assert_eq!((free.corridor, free.carrying), (None, None));
    }

    #[test]
    fn a_start_faster_than_the_carrying_limits_is_refused() {
        let text = format!("{BASE}[carrying]\n").replace(
            "pose = { x = 0.0, z = 0.0, phi_deg = 0.0 }",
            "pose = { x = 0.0, z = 0.0, phi_deg = 0.0 }\nvelocity = { x = 0.8, z = 0.0, phi_deg = 0.0 }",
        );
        let e = Scenario::from_toml(&text, Path::new("fast.toml"), Path::new(".")).expect_err("refused");
        assert_eq!(e.field.as_deref(), Some("start.velocity"), "{e}");
        assert!(e.message.contains("carrying limits"), "{e}");
    }
}
