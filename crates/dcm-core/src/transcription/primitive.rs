//! HOLM primitives (SPEC §3): two-phase segments named by what each arm does.

use crate::model::{
    Goal, Gravity, PartnerParams, Pose, ReferenceObject, Side, State, Structure, StructureRow, TimeBounds, Twist,
    Workspace,
};

use super::{EndEffectorStart, SegmentSpec, SegmentStart};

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

/// One task of the HOLM bench (SPEC §3): move a reference object from rest at the origin to
/// `goal`, with the goal only in the cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrimitiveTask {
    /// The object.
    pub object: ReferenceObject,
    /// The segment's goal (and the partner's).
    pub goal: Pose,
}

/// The partner of the bench tasks, as in the reference examples: it pulls the object towards
/// the goal in translation (K = 10 N/m, D = 10 N·s/m) and only damps the rotation (K_φ = 0,
/// D_φ = 10 N·m·s/rad), so the robot has to do the turning.
pub fn bench_partner(goal: Pose) -> PartnerParams {
    PartnerParams { goal, goal_velocity: Twist::default(), stiffness: [10.0, 10.0, 0.0], damping: [10.0, 10.0, 10.0] }
}

/// A seeded task set: `per_object` tasks for each reference object, translations of 0–1 m in
/// any direction and rotations of 0–180°. The same seed gives the same tasks on every machine.
pub fn bench_tasks(per_object: usize, seed: u64) -> Vec<PrimitiveTask> {
    let mut rng = crate::rng::SplitMix64::new(seed);
    let mut tasks = Vec::with_capacity(3 * per_object);
    for object in ReferenceObject::ALL {
        for _ in 0..per_object {
            let distance = rng.unit();
            let heading = rng.unit() * std::f64::consts::TAU;
            let rotation = rng.unit() * std::f64::consts::PI;
            let goal = Pose::new(distance * heading.cos(), distance * heading.sin(), rotation);
            tasks.push(PrimitiveTask { object, goal });
        }
    }
    tasks
}

impl Primitive {
    /// The segment of this primitive for a bench task: vertical plane, the bench partner, a
    /// 2 × 2 m workspace around the start, cone coefficients up to 20 N, the reference's phase
    /// bounds. One arm starts under the object (β = 270°, as in the reference examples); two
    /// arms start at its sides (left 180°, right 0°). An arm that starts free is 5 cm off the
    /// surface at the same angle.
    pub fn bench_spec(&self, task: &PrimitiveTask) -> SegmentSpec {
        use std::f64::consts::PI;
        let object = task.object.object();
        let structure = self.structure();
        let sides: Vec<Side> = structure.rows.iter().map(|r| r.end_effector).collect();
        let spline = object.shape.spline();
        let end_effectors = structure
            .rows
            .iter()
            .map(|row| {
                let beta = match (self.right, row.end_effector) {
                    (None, _) => 1.5 * PI,
                    (Some(_), Side::Left) => PI,
                    (Some(_), Side::Right) => 0.0,
                };
                if row.in_contact[0] {
                    EndEffectorStart::Contact { beta }
                } else {
                    EndEffectorStart::Free { beta, rho: spline.radius(beta) + 0.05 }
                }
            })
            .collect();
        SegmentSpec {
            task: format!("bench/{}/{}", self.name(), task.object.name()),
            object,
            gravity: Gravity::VerticalPlane.acceleration(),
            partner: Some(bench_partner(task.goal)),
            workspace: Workspace { x: [-2.0, 2.0], z: [-2.0, 2.0] },
            free_margin: 0.01,
            max_force: 20.0,
            sides,
            structure,
            time: TimeBounds::default(),
            start: SegmentStart { state: State::default(), end_effectors },
            goal: Goal { pose: task.goal, velocity: Twist::default(), as_constraint: false },
            contact_targets: Vec::new(),
            contact_windows: Vec::new(),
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

    #[test]
    fn bench_tasks_are_reproducible_and_in_range() {
        let a = bench_tasks(15, 7);
        assert_eq!(a.len(), 45);
        assert_eq!(a, bench_tasks(15, 7));
        assert_ne!(a, bench_tasks(15, 8));
        for object in ReferenceObject::ALL {
            assert_eq!(a.iter().filter(|t| t.object == object).count(), 15);
        }
        for t in &a {
            let d = t.goal.x.hypot(t.goal.z);
            assert!((0.0..=1.0).contains(&d) && (0.0..=std::f64::consts::PI).contains(&t.goal.phi), "{t:?}");
        }
    }
}
