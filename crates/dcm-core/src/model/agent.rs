use serde::{Deserialize, Serialize};

use crate::geometry::Vec2;

/// Which end-effector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The left end-effector (or the only one).
    Left,
    /// The right end-effector.
    Right,
}

impl Side {
    /// The other hand.
    pub fn other(self) -> Self {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }

    /// `"left"` or `"right"`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }

    /// Parses `"left"` or `"right"`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "left" => Some(Side::Left),
            "right" => Some(Side::Right),
            _ => None,
        }
    }
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One end-effector of the agent.
#[derive(Clone, Debug, PartialEq)]
pub struct EndEffector {
    /// Which one.
    pub side: Side,
    /// Upper bound on each force coefficient of the friction cone's vertex form (N).
    pub max_force: f64,
    /// Upper bound on the end-effector's acceleration (m/s²), for impact-aware tasks.
    pub max_acceleration: Option<f64>,
}

/// An axis-aligned box in the world plane that the end-effectors must stay in.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Workspace {
    /// `[min, max]` along x (m).
    pub x: [f64; 2],
    /// `[min, max]` along z (m).
    pub z: [f64; 2],
}

impl Workspace {
    /// Whether a world point lies in the box (boundary included).
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.x[0] && p.x <= self.x[1] && p.z >= self.z[0] && p.z <= self.z[1]
    }
}

/// The robot: one or two end-effectors working in a box workspace.
#[derive(Clone, Debug, PartialEq)]
pub struct Agent {
    /// The end-effectors, left first.
    pub end_effectors: Vec<EndEffector>,
    /// Where the end-effectors may be.
    pub workspace: Workspace,
    /// Clearance an end-effector in free motion keeps from the surface (m).
    pub free_margin: f64,
}

impl Agent {
    /// The end-effector on `side`, if the agent has it.
    pub fn end_effector(&self, side: Side) -> Option<&EndEffector> {
        self.end_effectors.iter().find(|e| e.side == side)
    }

    /// The sides of the end-effectors, in order.
    pub fn sides(&self) -> Vec<Side> {
        self.end_effectors.iter().map(|e| e.side).collect()
    }

    /// The least of the end-effectors' force bounds (N): what every hand can push with.
    pub fn max_force(&self) -> f64 {
        self.end_effectors.iter().map(|e| e.max_force).fold(f64::INFINITY, f64::min)
    }
}
