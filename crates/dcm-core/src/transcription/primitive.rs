//! HOLM primitives (SPEC §3): two-phase segments named by what each arm does.

use crate::model::{Side, Structure, StructureRow};

/// What one arm does over the two phases of a primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArmPhases {
    /// In contact in both phases (keeps holding).
    Cnt,
    /// In contact, then free: the release that starts a grasp change.
    Cnt2Sw,
    /// Free, then in contact: the grasp change completes.
    Sw2Cnt,
}

impl ArmPhases {
    /// Contact state in phase 1 and phase 2.
    pub fn row(self) -> [bool; 2] {
        match self {
            ArmPhases::Cnt => [true, true],
            ArmPhases::Cnt2Sw => [true, false],
            ArmPhases::Sw2Cnt => [false, true],
        }
    }

    fn token(self) -> &'static str {
        match self {
            ArmPhases::Cnt => "Cnt",
            ArmPhases::Cnt2Sw => "Cnt2Sw",
            ArmPhases::Sw2Cnt => "Sw2Cnt",
        }
    }

    fn from_row(row: &[bool]) -> Option<Self> {
        match row {
            [true, true] => Some(ArmPhases::Cnt),
            [true, false] => Some(ArmPhases::Cnt2Sw),
            [false, true] => Some(ArmPhases::Sw2Cnt),
            _ => None,
        }
    }
}

/// A HOLM primitive: one arm (`right == None`) or two.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Primitive {
    /// The left (or only) arm.
    pub left: ArmPhases,
    /// The right arm, for bimanual primitives.
    pub right: Option<ArmPhases>,
}

impl Primitive {
    /// The three single-arm primitives and the seven bimanual ones (each with the arms swapped
    /// where that is a different primitive). `Cnt2Sw&Sw2Cnt` pairs a release with a regrasp; a
    /// primitive where both arms are free in a phase is left out (SPEC §3: every free phase is
    /// paired with a contact phase).
    pub fn all() -> Vec<Primitive> {
        use ArmPhases::*;
        let single = [Cnt, Cnt2Sw, Sw2Cnt].map(|a| Primitive { left: a, right: None });
        let pairs = [
            (Cnt, Cnt),
            (Cnt, Cnt2Sw),
            (Cnt2Sw, Cnt),
            (Cnt, Sw2Cnt),
            (Sw2Cnt, Cnt),
            (Cnt2Sw, Sw2Cnt),
            (Sw2Cnt, Cnt2Sw),
        ];
        single.into_iter().chain(pairs.map(|(l, r)| Primitive { left: l, right: Some(r) })).collect()
    }

    /// The name: `Cnt2Cnt`, `Cnt2Sw`, `Sw2Cnt` for one arm; `left&right` for two, e.g.
    /// `Cnt&Sw2Cnt`.
    pub fn name(&self) -> String {
        match self.right {
            None if self.left == ArmPhases::Cnt => "Cnt2Cnt".to_string(),
            None => self.left.token().to_string(),
            Some(r) => format!("{}&{}", self.left.token(), r.token()),
        }
    }

    /// Parses a name made by [`Primitive::name`].
    pub fn parse(name: &str) -> Option<Self> {
        Self::all().into_iter().find(|p| p.name() == name)
    }

    /// The structure of the motion: two phases, rows for `left` (and `right`).
    pub fn structure(&self) -> Structure {
        let mut rows = vec![StructureRow { end_effector: Side::Left, in_contact: self.left.row().to_vec() }];
        if let Some(r) = self.right {
            rows.push(StructureRow { end_effector: Side::Right, in_contact: r.row().to_vec() });
        }
        Structure { rows }
    }

    /// The primitive a two-phase structure is, if it is one.
    pub fn from_structure(s: &Structure) -> Option<Self> {
        if s.phase_count() != 2 {
            return None;
        }
        match s.rows.as_slice() {
            [only] => Some(Primitive { left: ArmPhases::from_row(&only.in_contact)?, right: None }),
            [l, r] => {
                let p = Primitive {
                    left: ArmPhases::from_row(&l.in_contact)?,
                    right: Some(ArmPhases::from_row(&r.in_contact)?),
                };
                Self::all().contains(&p).then_some(p)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_match_the_spec() {
        let names: Vec<String> = Primitive::all().iter().map(|p| p.name()).collect();
        for expected in
            ["Cnt2Cnt", "Cnt2Sw", "Sw2Cnt", "Cnt&Cnt", "Cnt&Cnt2Sw", "Cnt&Sw2Cnt", "Cnt2Sw&Sw2Cnt", "Cnt2Sw&Cnt"]
        {
            assert!(names.iter().any(|n| n == expected), "{expected} missing from {names:?}");
        }
        for p in Primitive::all() {
            assert_eq!(Primitive::parse(&p.name()), Some(p));
            assert_eq!(Primitive::from_structure(&p.structure()), Some(p));
        }
    }
}
