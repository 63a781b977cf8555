//! The scenario file's schema as serde sees it: every table refuses unknown keys. Conversion to
//! a [`crate::Task`] (units, defaults, checks) is in `convert.rs`.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::geometry::SolidAxis;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    pub name: String,
    pub description: Option<String>,
    pub gravity: bool,
    pub knots_per_phase: Option<i64>,
    pub corridor: Option<RawCorridor>,
    pub carrying: Option<RawCarrying>,
    pub object: RawObject,
    pub agent: RawAgent,
    pub start: RawStart,
    pub goal: RawGoal,
    pub time: Option<RawTime>,
    pub partner: Option<RawPartner>,
    pub structure: Option<BTreeMap<String, Vec<i64>>>,
    pub switches: Option<Vec<RawSwitch>>,
    pub impact: Option<RawImpact>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObject {
    pub mass: Option<f64>,
    pub inertia: Option<f64>,
    pub friction: f64,
    pub shape: RawShape,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub(crate) enum RawShape {
    Circle { radius: f64 },
    Rectangle { width: f64, height: f64, corner_radius: Option<f64> },
    Polygon { vertices: Vec<[f64; 2]>, corner_radius: Option<f64> },
    Samples { points: Vec<[f64; 2]> },
    Urdf { file: String, link: Option<String>, axis: SolidAxis, corner_radius: Option<f64> },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawAgent {
    pub end_effectors: Vec<String>,
    pub max_force: f64,
    pub max_acceleration: Option<f64>,
    pub workspace: RawWorkspace,
    pub free_margin: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawWorkspace {
    pub x: [f64; 2],
    pub z: [f64; 2],
}

/// A pose or a velocity: `x`, `z` and exactly one of `phi` (rad, rad/s) or `phi_deg`. Only a
/// table: an array `[x, z, φ]` would leave the angle's unit to a guess, and is refused saying
/// what a pose is.
#[derive(Clone, Debug)]
pub(crate) struct RawPlanar {
    pub x: f64,
    pub z: f64,
    pub phi: Option<f64>,
    pub phi_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanarFields {
    x: f64,
    z: f64,
    phi: Option<f64>,
    phi_deg: Option<f64>,
}

impl<'de> Deserialize<'de> for RawPlanar {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Table;
        impl<'de> serde::de::Visitor<'de> for Table {
            type Value = RawPlanar;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a table { x = …, z = …, phi_deg = … } (or phi in radians)")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<RawPlanar, A::Error> {
                let p = PlanarFields::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(RawPlanar { x: p.x, z: p.z, phi: p.phi, phi_deg: p.phi_deg })
            }
        }
        deserializer.deserialize_map(Table)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawStart {
    pub pose: RawPlanar,
    pub velocity: Option<RawPlanar>,
    pub contacts: Option<BTreeMap<String, f64>>,
    pub contacts_deg: Option<BTreeMap<String, f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGoal {
    pub pose: RawPlanar,
    pub velocity: Option<RawPlanar>,
    pub constraint: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCorridor {
    pub enabled: Option<bool>,
    pub half_width: Option<f64>,
    pub angle_margin_deg: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCarrying {
    pub enabled: Option<bool>,
    pub max_speed: Option<f64>,
    pub max_turn_rate_deg: Option<f64>,
    pub min_free_phase: Option<f64>,
    pub duration_weight: Option<f64>,
    pub smoothness_weight: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTime {
    pub max_total: Option<f64>,
    pub max_contact_phase: Option<f64>,
    pub max_free_phase: Option<f64>,
    pub min_phase: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPartner {
    pub stiffness: [f64; 3],
    pub damping: [f64; 3],
    pub goal: Option<RawPlanar>,
    pub goal_velocity: Option<RawPlanar>,
}

/// A partial change of the partner's parameters; what is left out stays as it was.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPartnerUpdate {
    pub stiffness: Option<[f64; 3]>,
    pub damping: Option<[f64; 3]>,
    pub goal: Option<RawPlanar>,
    pub goal_velocity: Option<RawPlanar>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawSwitch {
    pub at: f64,
    pub goal: Option<RawPlanar>,
    pub partner: Option<RawPartnerUpdate>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawImpactObjective {
    Halt,
    HaltAndPush,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawImpact {
    pub objective: RawImpactObjective,
    pub push_target: Option<f64>,
    pub alpha_bounds: Option<[f64; 2]>,
}
