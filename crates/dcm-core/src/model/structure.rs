use serde::{Deserialize, Serialize};

use super::agent::Side;

/// The structure of the motion: for each end-effector, whether it is in contact in each phase
/// (the K × N table of SPEC §2).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Structure {
    /// One row per end-effector, all of the same length.
    pub rows: Vec<StructureRow>,
}

/// One end-effector's phase sequence.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct StructureRow {
    /// Which end-effector.
    pub end_effector: Side,
    /// In contact (`true`) or in free motion (`false`), per phase.
    pub in_contact: Vec<bool>,
}

impl Structure {
    /// Number of phases (0 for an empty table).
    pub fn phase_count(&self) -> usize {
        self.rows.first().map_or(0, |r| r.in_contact.len())
    }

    /// The row of `side`.
    pub fn row(&self, side: Side) -> Option<&StructureRow> {
        self.rows.iter().find(|r| r.end_effector == side)
    }

    /// How many times each end-effector's contact state changes, in row order.
    pub fn contact_changes(&self) -> Vec<usize> {
        self.rows.iter().map(|r| r.in_contact.windows(2).filter(|w| w[0] != w[1]).count()).collect()
    }

    /// The row as a compact string, `C` in contact and `F` free: e.g. `CFC`.
    pub fn row_string(row: &StructureRow) -> String {
        row.in_contact.iter().map(|c| if *c { 'C' } else { 'F' }).collect()
    }
}
