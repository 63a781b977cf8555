//! The `Plan`: what every planner in dcm returns, and what simulation, the daemon, Python and
//! MCAP consume.
//!
//! A plan is a time-indexed sequence of knots (object state, and per end-effector position,
//! contact state, force and impedance), the phase timings, the structure of the motion, and per
//! segment how it was obtained. [`Plan::at`] evaluates it at any time by interpolation. The JSON
//! form (serde) round-trips exactly.

use serde::{Deserialize, Serialize};

use crate::geometry::Vec2;
use crate::impact::ImpactMethod;
use crate::model::{Pose, Side, Structure, StructureRow, Twist};
use crate::transcription::Primitive;

/// Version of the plan's JSON form; bumped on incompatible changes.
pub const PLAN_FORMAT_VERSION: u32 = 1;

/// A hybrid plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// [`PLAN_FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// The task's full name (scenario/variant).
    pub task: String,
    /// [`crate::Object::fingerprint`] of the object the plan was made for.
    pub object: String,
    /// The end-effectors, in the order of every per-end-effector list below.
    pub end_effectors: Vec<Side>,
    /// Knots, strictly increasing in time.
    pub knots: Vec<Knot>,
    /// Phases in order; they tile the plan's time span.
    pub phases: Vec<PhaseTiming>,
    /// The structure of the motion the plan follows.
    pub structure: Structure,
    /// The segments the plan was assembled from, in order.
    pub segments: Vec<Segment>,
}

/// The plan at one instant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Knot {
    /// Time from the plan's start (s).
    pub t: f64,
    /// Object pose.
    pub pose: Pose,
    /// Object velocity.
    pub velocity: Twist,
    /// Per end-effector, in [`Plan::end_effectors`] order.
    pub end_effectors: Vec<EndEffectorKnot>,
}

/// One end-effector at one knot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndEffectorKnot {
    /// World position (m).
    pub position: Vec2,
    /// Whether it is in contact with the object.
    pub in_contact: bool,
    /// Polar contact angle β (rad, object frame) when in contact.
    pub contact_angle: Option<f64>,
    /// Force applied to the object, world frame (N); zero in free motion.
    pub force: Vec2,
    /// Impedance stiffness (N/m), for plans that set it.
    pub stiffness: Option<f64>,
    /// Impedance damping (N·s/m), for plans that set it.
    pub damping: Option<f64>,
    /// Polar rates `[β̇, ρ̇]` about the object's centre in its frame (rad/s, m/s): zero for a
    /// sticking contact; when both knots of an interval have them, [`Plan::at`] interpolates
    /// the end-effector's polar coordinates by cubic Hermite (so a hand that reaches the
    /// surface at rest relative to it is planned to).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polar_rates: Option<[f64; 2]>,
}

/// One phase: when it starts, how long it lasts, who is in contact.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseTiming {
    /// Start time (s).
    pub start: f64,
    /// Duration (s).
    pub duration: f64,
    /// Per end-effector, in [`Plan::end_effectors`] order.
    pub in_contact: Vec<bool>,
}

/// What a segment was solved as: one vocabulary from the planner through the protocol to
/// Python. Written as its name (`Cnt&Sw2Cnt`, `whole-path`, `impact_aware`, `hold`) in JSON
/// and words; an enum on the wire.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SegmentKind {
    /// A HOLM primitive (SPEC §3).
    Holm(Primitive),
    /// The whole path for a structure that is no primitive (`dcm solve` of a longer structure).
    WholePath,
    /// A lone pusher's brake: one hand pushes, lets go and lands again to stop the object,
    /// `landings` times (`Cnt2Sw2Cnt`, `Cnt2Sw2Cnt2Sw2Cnt`, …), solved as one whole path.
    Brake {
        /// Landings (at least 1).
        landings: usize,
    },
    /// The impact transcription (SPEC §5), aware or agnostic.
    Impact(ImpactMethod),
    /// A hold with nothing before it to name it (a hold after a segment keeps that segment's
    /// kind).
    Hold,
}

impl SegmentKind {
    /// The name: [`Primitive::name`], `whole-path`, `Cnt2Sw2Cnt…`, [`ImpactMethod::name`] or
    /// `hold`.
    pub fn name(&self) -> String {
        match self {
            SegmentKind::Holm(p) => p.name(),
            SegmentKind::WholePath => "whole-path".into(),
            SegmentKind::Brake { landings } => vec!["Cnt"; landings + 1].join("2Sw2"),
            SegmentKind::Impact(m) => m.name().into(),
            SegmentKind::Hold => "hold".into(),
        }
    }

    /// Parses [`SegmentKind::name`].
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "whole-path" => Some(SegmentKind::WholePath),
            "hold" => Some(SegmentKind::Hold),
            "impact_aware" => Some(SegmentKind::Impact(ImpactMethod::Aware)),
            "impact_agnostic" => Some(SegmentKind::Impact(ImpactMethod::Agnostic)),
            _ => Primitive::parse(name).map(SegmentKind::Holm).or_else(|| {
                let landings = name.matches("2Sw2").count();
                (landings > 0 && name == vec!["Cnt"; landings + 1].join("2Sw2"))
                    .then_some(SegmentKind::Brake { landings })
            }),
        }
    }

    /// The kind of a segment solved for `structure`: its primitive, or the whole path.
    pub fn of_structure(structure: &Structure) -> Self {
        Primitive::from_structure(structure).map_or(SegmentKind::WholePath, SegmentKind::Holm)
    }

    /// The contacts the segment makes: a landing in each `Sw2Cnt` of its primitive; the impact
    /// transcription makes its one.
    pub fn landings(&self) -> usize {
        match self {
            SegmentKind::Holm(p) => {
                std::iter::once(p.left).chain(p.right).filter(|a| *a == crate::transcription::ArmPhases::Sw2Cnt).count()
            }
            SegmentKind::Brake { landings } => *landings,
            SegmentKind::Impact(_) => 1,
            SegmentKind::WholePath | SegmentKind::Hold => 0,
        }
    }
}

impl std::fmt::Display for SegmentKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl Serialize for SegmentKind {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.name())
    }
}

impl<'de> Deserialize<'de> for SegmentKind {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        SegmentKind::parse(&name).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown segment kind {name:?} (a HOLM primitive such as `Cnt&Sw2Cnt`, `whole-path`, `impact_aware`, `impact_agnostic`, `Cnt2Sw2Cnt` or `hold`)"
            ))
        })
    }
}

/// A piece of the plan solved as one problem (a HOLM primitive, or the whole path).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// What was solved.
    pub primitive: SegmentKind,
    /// Start time (s).
    pub start: f64,
    /// End time (s).
    pub end: f64,
    /// How the segment was obtained.
    pub origin: SegmentOrigin,
}

/// How a segment was obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SegmentOrigin {
    /// Solved by the trajectory optimisation.
    Solved {
        /// Solver statistics.
        stats: SolverStats,
    },
    /// The solver failed; the outer level's interpolated trajectory stands in.
    Fallback {
        /// Why, in words (the solver's status and message).
        reason: String,
        /// Statistics of the failed solve, if it ran.
        stats: Option<SolverStats>,
    },
    /// No solve: the object held at rest where the segment before left it, the hands where
    /// they are with their forces, until a replanning takes over at the time it was asked for
    /// (the plan ended before the partner changed their mind, and nobody knew they would).
    Hold,
}

/// What the solver reported for a segment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverStats {
    /// Final status (`Converged` in JSON).
    pub status: crate::nlp::Status,
    /// SQP iterations.
    pub iterations: u32,
    /// Wall-clock solve time (ms).
    pub solve_ms: f64,
    /// Final objective.
    pub objective: f64,
    /// Final constraint violation (max norm).
    pub constraint_violation: f64,
    /// Number of decision variables.
    pub variables: u32,
}

impl SolverStats {
    /// The statistics of a solve of a problem of `variables` variables.
    pub fn of(result: &crate::nlp::SolveResult, variables: usize) -> Self {
        Self {
            status: result.status,
            iterations: result.iteration_count() as u32,
            solve_ms: result.solve_ms,
            objective: result.objective,
            constraint_violation: result.kkt.primal,
            variables: variables as u32,
        }
    }
}

/// The plan evaluated at a time between knots.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSample {
    /// The time.
    pub t: f64,
    /// Object pose (cubic Hermite between knots, from poses and velocities).
    pub pose: Pose,
    /// Object velocity (the derivative of the cubic).
    pub velocity: Twist,
    /// Per end-effector: world position (its object-frame position carried by the pose).
    pub positions: Vec<Vec2>,
    /// Per end-effector: position in the object frame (from the centre; polar angle and radius
    /// interpolated between the knots' object-frame positions — cubic Hermite when the knots
    /// have polar rates, linear otherwise — so a sticking contact stays where it is on the
    /// object and a free end-effector goes round it).
    pub object_frame_positions: Vec<Vec2>,
    /// Per end-effector: force (linear within a contact phase, zero out of contact).
    pub forces: Vec<Vec2>,
    /// Per end-effector: contact state of the phase containing `t`.
    pub in_contact: Vec<bool>,
}

/// Why a plan is not usable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The JSON could not be parsed into a plan.
    #[error("plan JSON: {0}")]
    Json(String),
    /// Written by an incompatible version.
    #[error("plan format version {found} is not supported (this build reads {PLAN_FORMAT_VERSION})")]
    Version {
        /// The version found.
        found: u32,
    },
    /// The plan has no knots.
    #[error("the plan is empty (no knots)")]
    Empty,
    /// A number is NaN or infinite.
    #[error("{0} is not a finite number")]
    NotFinite(String),
    /// Times do not increase.
    #[error("knot times must increase strictly (knot {0})")]
    TimeOrder(usize),
    /// A per-end-effector list has the wrong length.
    #[error("{0} has the wrong number of end-effector entries")]
    EndEffectorCount(String),
    /// Phases or segments are inconsistent with the knots or the structure.
    #[error("{0}")]
    Inconsistent(String),
    /// Asked for a time outside the plan.
    #[error("t = {t} s is outside the plan's span [{start}, {end}] s")]
    OutOfRange {
        /// Requested time.
        t: f64,
        /// Plan start.
        start: f64,
        /// Plan end.
        end: f64,
    },
}

/// The largest speed (m/s, rad/s) at which a plan's end counts as at rest for
/// [`Plan::held_until`].
pub const HOLD_SPEED: f64 = 1e-3;

/// How long (s) a hold's forces take to go over from the plan's last ones to the holding ones.
pub const HOLD_BLEND: f64 = 0.05;

impl Plan {
    /// The agent's force effort ∫ Σ_κ |f_κ| dt (N·s), trapezoidal over the knots.
    pub fn force_effort(&self) -> f64 {
        let total = |k: &Knot| k.end_effectors.iter().map(|e| e.force.norm()).sum::<f64>();
        self.knots.windows(2).map(|w| 0.5 * (w[1].t - w[0].t) * (total(&w[0]) + total(&w[1]))).sum()
    }

    /// Appends `next`, which starts where this plan ends (same object and end-effectors):
    /// its times are shifted to follow on, the shared boundary knot is kept once, phases,
    /// structure columns and segments are appended.
    pub fn append(&mut self, next: Plan) -> Result<(), PlanError> {
        if next.object != self.object || next.end_effectors != self.end_effectors {
            return Err(PlanError::Inconsistent("appended plan is for another object or other end-effectors".into()));
        }
        let offset = self.span().map_or(0.0, |(_, end)| end) - next.span().map_or(0.0, |(start, _)| start);
        let skip = usize::from(!self.knots.is_empty());
        self.knots.extend(next.knots.into_iter().skip(skip).map(|mut k| {
            k.t += offset;
            k
        }));
        self.phases.extend(next.phases.into_iter().map(|mut p| {
            p.start += offset;
            p
        }));
        for (row, extra) in self.structure.rows.iter_mut().zip(next.structure.rows) {
            row.in_contact.extend(extra.in_contact);
        }
        self.segments.extend(next.segments.into_iter().map(|mut s| {
            s.start += offset;
            s.end += offset;
            s
        }));
        Ok(())
    }

    /// The plan held at its end until `t` (a [`SegmentOrigin::Hold`] segment): the object at
    /// rest where the plan left it, the hands where they are, their forces going over in
    /// [`HOLD_BLEND`] from the plan's last ones (which may decelerate the object) to `forces`
    /// (one per end-effector: those that hold it at rest), their gains kept. Refused where the
    /// plan does not end at rest (an object in motion is not held by keeping still), where `t`
    /// is not after its end, or with a force per end-effector missing.
    pub fn held_until(&self, t: f64, forces: &[Vec2]) -> Result<Plan, PlanError> {
        let last =
            self.knots.last().ok_or_else(|| PlanError::Inconsistent("an empty plan has no end to hold".into()))?;
        let end = last.t;
        if !(t > end && t.is_finite()) {
            return Err(PlanError::Inconsistent(format!(
                "a hold until {t} s must end after the plan's end at {end} s"
            )));
        }
        if forces.len() != last.end_effectors.len() || forces.iter().any(|f| !(f.x.is_finite() && f.z.is_finite())) {
            return Err(PlanError::Inconsistent(format!(
                "a hold needs a finite force for each of the {} end-effectors, got {forces:?}",
                last.end_effectors.len()
            )));
        }
        let speed = last.velocity.to_array().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if speed > HOLD_SPEED {
            return Err(PlanError::Inconsistent(format!(
                "the plan ends in motion ({speed:.3} m/s or rad/s), not at rest to be held"
            )));
        }
        let in_contact: Vec<bool> = last.end_effectors.iter().map(|e| e.in_contact).collect();
        let held = |at: f64| {
            let mut k = last.clone();
            k.t = at;
            k.velocity = Twist::default();
            for (e, f) in k.end_effectors.iter_mut().zip(forces) {
                e.force = if e.in_contact { *f } else { Vec2::default() };
                e.polar_rates = e.polar_rates.map(|_| [0.0; 2]);
            }
            k
        };
        let blend = HOLD_BLEND.min(0.5 * (t - end));
        let primitive = self.segments.last().map_or(SegmentKind::Hold, |s| s.primitive);
        Ok(Plan {
            format_version: self.format_version,
            task: self.task.clone(),
            object: self.object.clone(),
            end_effectors: self.end_effectors.clone(),
            knots: vec![last.clone(), held(end + blend), held(t)],
            phases: vec![PhaseTiming { start: end, duration: t - end, in_contact: in_contact.clone() }],
            structure: Structure {
                rows: self
                    .structure
                    .rows
                    .iter()
                    .zip(&in_contact)
                    .map(|(r, &c)| StructureRow { end_effector: r.end_effector, in_contact: vec![c] })
                    .collect(),
            },
            segments: vec![Segment { primitive, start: end, end: t, origin: SegmentOrigin::Hold }],
        })
    }

    /// The plan up to the end of its first segment that ends at or after `t` (the segment in
    /// execution at `t` runs to its end): knots, phases, structure columns and segments after
    /// it are dropped. The whole plan if `t` is past its end.
    pub fn up_to_segment_end_after(&self, t: f64) -> Plan {
        let Some(end) = self.segments.iter().map(|s| s.end).find(|&e| e >= t - 1e-12) else {
            return self.clone();
        };
        let keep_phases = self.phases.iter().take_while(|p| p.start < end - 1e-12).count();
        Plan {
            format_version: self.format_version,
            task: self.task.clone(),
            object: self.object.clone(),
            end_effectors: self.end_effectors.clone(),
            knots: self.knots.iter().filter(|k| k.t <= end + 1e-12).cloned().collect(),
            phases: self.phases[..keep_phases].to_vec(),
            structure: Structure {
                rows: self
                    .structure
                    .rows
                    .iter()
                    .map(|r| StructureRow {
                        end_effector: r.end_effector,
                        in_contact: r.in_contact[..keep_phases.min(r.in_contact.len())].to_vec(),
                    })
                    .collect(),
            },
            segments: self.segments.iter().filter(|s| s.end <= end + 1e-12).cloned().collect(),
        }
    }

    /// This plan until `t`, then `tail` (same object and end-effectors, its times absolute and
    /// starting at `t`): a receding horizon's new prediction from a tick at `t` put in place
    /// of what the plan had from then on, with what came before kept (a controller reads the
    /// contact states around `t`: whether a free hand has just let go, say). The knots before
    /// `t` are kept, and the phase holding `t` ends there, as does the segment holding it.
    /// Refused for a tail of another object or end-effectors, or one that does not start at `t`.
    pub fn spliced(&self, t: f64, tail: Plan) -> Result<Plan, PlanError> {
        if tail.object != self.object || tail.end_effectors != self.end_effectors {
            return Err(PlanError::Inconsistent("a spliced tail is for another object or other end-effectors".into()));
        }
        match tail.span() {
            Some((start, _)) if (start - t).abs() <= 1e-9 => {}
            other => {
                return Err(PlanError::Inconsistent(format!("a tail spliced at {t} s starts at {other:?}")));
            }
        }
        // Knots closer to t than this are dropped: the tail's first knot is at t.
        let eps = 1e-9;
        let mut knots: Vec<Knot> = self.knots.iter().take_while(|k| k.t < t - eps).cloned().collect();
        knots.extend(tail.knots);
        let before: Vec<usize> = (0..self.phases.len()).filter(|&i| self.phases[i].start < t - eps).collect();
        let mut phases: Vec<PhaseTiming> = before.iter().map(|&i| self.phases[i].clone()).collect();
        if let Some(last) = phases.last_mut() {
            last.duration = last.duration.min(t - last.start);
        }
        phases.extend(tail.phases);
        let structure = Structure {
            rows: self
                .structure
                .rows
                .iter()
                .zip(&tail.structure.rows)
                .map(|(r, extra)| StructureRow {
                    end_effector: r.end_effector,
                    in_contact: before
                        .iter()
                        .filter_map(|&i| r.in_contact.get(i).copied())
                        .chain(extra.in_contact.iter().copied())
                        .collect(),
                })
                .collect(),
        };
        let mut segments: Vec<Segment> = self.segments.iter().filter(|s| s.start < t - eps).cloned().collect();
        if let Some(last) = segments.last_mut() {
            last.end = last.end.min(t);
        }
        segments.extend(tail.segments);
        Ok(Plan {
            format_version: self.format_version,
            task: self.task.clone(),
            object: self.object.clone(),
            end_effectors: self.end_effectors.clone(),
            knots,
            phases,
            structure,
            segments,
        })
    }

    /// Forgets what ended before `t`: the knots before the last one at or before it, and the
    /// phases and segments that ended before it (a receding horizon's reference, spliced tick
    /// after tick, would otherwise grow by its history).
    pub fn forget_before(&mut self, t: f64) {
        let keep_from = self.knots.partition_point(|k| k.t <= t).saturating_sub(1);
        self.knots.drain(..keep_from);
        let gone = self.phases.iter().take_while(|p| p.start + p.duration < t).count();
        // A plan keeps at least its last phase.
        let gone = gone.min(self.phases.len().saturating_sub(1));
        self.phases.drain(..gone);
        for row in &mut self.structure.rows {
            row.in_contact.drain(..gone.min(row.in_contact.len()));
        }
        let gone = self.segments.iter().take_while(|s| s.end < t).count().min(self.segments.len().saturating_sub(1));
        self.segments.drain(..gone);
    }

    /// The plan from its knot `k` on, its times shifted by `dt`: the part of a plan a receding
    /// horizon has not re-solved yet, moved to follow its prediction. Phases and segments that
    /// end after knot `k`'s time are kept (the first of them from there).
    pub fn from_knot(&self, k: usize, dt: f64) -> Plan {
        let t = self.knots.get(k).map_or(f64::INFINITY, |kn| kn.t);
        let eps = 1e-9;
        let keep: Vec<usize> =
            (0..self.phases.len()).filter(|&i| self.phases[i].start + self.phases[i].duration > t + eps).collect();
        let phases = keep
            .iter()
            .map(|&i| {
                let p = &self.phases[i];
                let start = p.start.max(t);
                PhaseTiming {
                    start: start + dt,
                    duration: p.start + p.duration - start,
                    in_contact: p.in_contact.clone(),
                }
            })
            .collect();
        Plan {
            format_version: self.format_version,
            task: self.task.clone(),
            object: self.object.clone(),
            end_effectors: self.end_effectors.clone(),
            knots: self.knots.iter().skip(k).map(|kn| Knot { t: kn.t + dt, ..kn.clone() }).collect(),
            phases,
            structure: Structure {
                rows: self
                    .structure
                    .rows
                    .iter()
                    .map(|r| StructureRow {
                        end_effector: r.end_effector,
                        in_contact: keep.iter().filter_map(|&i| r.in_contact.get(i).copied()).collect(),
                    })
                    .collect(),
            },
            segments: self
                .segments
                .iter()
                .filter(|s| s.end > t + eps)
                .map(|s| Segment { start: s.start.max(t) + dt, end: s.end + dt, ..s.clone() })
                .collect(),
        }
    }

    /// Parses and validates a plan from JSON.
    pub fn from_json(text: &str) -> Result<Self, PlanError> {
        let plan: Plan = serde_json::from_str(text).map_err(|e| PlanError::Json(e.to_string()))?;
        plan.validate()?;
        Ok(plan)
    }

    /// The plan as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        // Serialising plain data with finite floats cannot fail; non-finite numbers become null
        // and are refused again by `from_json`.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// Start and end time.
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((self.knots.first()?.t, self.knots.last()?.t))
    }

    /// Checks that the plan is complete and consistent: non-empty, finite, times increasing,
    /// one entry per end-effector everywhere, phases matching the structure.
    pub fn validate(&self) -> Result<(), PlanError> {
        if self.format_version != PLAN_FORMAT_VERSION {
            return Err(PlanError::Version { found: self.format_version });
        }
        if self.knots.is_empty() {
            return Err(PlanError::Empty);
        }
        let k = self.end_effectors.len();
        // The field's name is only written out for the error (a plan has thousands of values).
        fn finite(v: f64, what: impl FnOnce() -> String) -> Result<(), PlanError> {
            if v.is_finite() { Ok(()) } else { Err(PlanError::NotFinite(what())) }
        }
        for (i, knot) in self.knots.iter().enumerate() {
            finite(knot.t, || format!("knots[{i}].t"))?;
            if i > 0 && knot.t <= self.knots[i - 1].t {
                return Err(PlanError::TimeOrder(i));
            }
            for (name, v) in [("pose", knot.pose.to_array()), ("velocity", knot.velocity.to_array())] {
                for (j, x) in v.iter().enumerate() {
                    finite(*x, || format!("knots[{i}].{name}[{j}]"))?;
                }
            }
            if knot.end_effectors.len() != k {
                return Err(PlanError::EndEffectorCount(format!("knots[{i}]")));
            }
            for (j, e) in knot.end_effectors.iter().enumerate() {
                let at = || format!("knots[{i}].end_effectors[{j}]");
                for (name, v) in [("position", e.position), ("force", e.force)] {
                    finite(v.x, || format!("{}.{name}.x", at()))?;
                    finite(v.z, || format!("{}.{name}.z", at()))?;
                }
                for (name, v) in
                    [("contact_angle", e.contact_angle), ("stiffness", e.stiffness), ("damping", e.damping)]
                {
                    if let Some(v) = v {
                        finite(v, || format!("{}.{name}", at()))?;
                    }
                }
                if let Some(rates) = e.polar_rates {
                    for (r, v) in rates.iter().enumerate() {
                        finite(*v, || format!("{}.polar_rates[{r}]", at()))?;
                    }
                }
            }
        }
        for (i, p) in self.phases.iter().enumerate() {
            finite(p.start, || format!("phases[{i}].start"))?;
            finite(p.duration, || format!("phases[{i}].duration"))?;
            if p.in_contact.len() != k {
                return Err(PlanError::EndEffectorCount(format!("phases[{i}]")));
            }
        }
        if self.structure.rows.len() != k
            || self.structure.rows.iter().zip(&self.end_effectors).any(|(r, s)| r.end_effector != *s)
        {
            return Err(PlanError::Inconsistent("structure rows do not match the plan's end-effectors".into()));
        }
        if self.end_effectors.iter().enumerate().any(|(i, s)| self.end_effectors[..i].contains(s)) {
            return Err(PlanError::Inconsistent("an end-effector is listed twice".into()));
        }
        if self.structure.rows.iter().any(|r| r.in_contact.len() != self.phases.len()) {
            return Err(PlanError::Inconsistent(format!(
                "structure has {} phases, the plan {}",
                self.structure.phase_count(),
                self.phases.len()
            )));
        }
        for (i, s) in self.segments.iter().enumerate() {
            finite(s.start, || format!("segments[{i}].start"))?;
            finite(s.end, || format!("segments[{i}].end"))?;
            if s.end < s.start {
                return Err(PlanError::Inconsistent(format!("segments[{i}] ends before it starts")));
            }
        }
        Ok(())
    }

    /// The plan at time `t` (within its span).
    pub fn at(&self, t: f64) -> Result<PlanSample, PlanError> {
        let (start, end) = self.span().ok_or(PlanError::Empty)?;
        if !(t >= start && t <= end) {
            return Err(PlanError::OutOfRange { t, start, end });
        }
        // Interval [i, i+1] holding t (the last interval for t = end).
        let i = self.knots.partition_point(|k| k.t <= t).saturating_sub(1).min(self.knots.len().saturating_sub(2));
        let a = &self.knots[i];
        let Some(b) = self.knots.get(i + 1) else {
            return Ok(self.sample_of(a));
        };
        let h = b.t - a.t;
        let s = (t - a.t) / h;
        let lerp = |x: f64, y: f64| x + (y - x) * s;
        // Cubic Hermite basis on [0, 1].
        let (h00, h10, h01, h11) = (
            2.0 * s * s * s - 3.0 * s * s + 1.0,
            s * s * s - 2.0 * s * s + s,
            -2.0 * s * s * s + 3.0 * s * s,
            s * s * s - s * s,
        );
        let (pa, pb, va, vb) = (a.pose.to_array(), b.pose.to_array(), a.velocity.to_array(), b.velocity.to_array());
        let pose: [f64; 3] = std::array::from_fn(|j| h00 * pa[j] + h10 * h * va[j] + h01 * pb[j] + h11 * h * vb[j]);
        // Its derivative: with pose and velocity at both knots the cubic is the exact motion
        // under an acceleration linear in time, which is what the transcription integrates.
        let (d00, d10, d01, d11) =
            (6.0 * s * s - 6.0 * s, 3.0 * s * s - 4.0 * s + 1.0, -6.0 * s * s + 6.0 * s, 3.0 * s * s - 2.0 * s);
        let velocity: [f64; 3] = std::array::from_fn(|j| (d00 * pa[j] + d01 * pb[j]) / h + d10 * va[j] + d11 * vb[j]);
        let in_contact = self.contact_at(t, a);
        let object_frame_positions: Vec<Vec2> = a
            .end_effectors
            .iter()
            .zip(&b.end_effectors)
            .map(|(ea, eb)| {
                // In polar coordinates about the centre: a free end-effector going round the
                // object between two knots goes round it, not along the chord through it.
                let (qa, qb) = (a.pose.to_object_frame(ea.position), b.pose.to_object_frame(eb.position));
                let (ba, bb) = (qa.z.atan2(qa.x), qb.z.atan2(qb.x));
                let bb = ba + (bb - ba) - std::f64::consts::TAU * ((bb - ba) / std::f64::consts::TAU).round();
                let (ra, rb) = (qa.norm(), qb.norm());
                let (beta, rho) = match (ea.polar_rates, eb.polar_rates) {
                    (Some(da), Some(db)) => (
                        h00 * ba + h10 * h * da[0] + h01 * bb + h11 * h * db[0],
                        h00 * ra + h10 * h * da[1] + h01 * rb + h11 * h * db[1],
                    ),
                    _ => (lerp(ba, bb), lerp(ra, rb)),
                };
                Vec2::polar(beta).scale(rho)
            })
            .collect();
        let (sp, cp) = pose[2].sin_cos();
        let positions = object_frame_positions
            .iter()
            .map(|q| Vec2::new(pose[0] + cp * q.x - sp * q.z, pose[1] + sp * q.x + cp * q.z))
            .collect();
        let forces = a
            .end_effectors
            .iter()
            .zip(&b.end_effectors)
            .zip(&in_contact)
            .map(|((ea, eb), c)| {
                if *c { Vec2::new(lerp(ea.force.x, eb.force.x), lerp(ea.force.z, eb.force.z)) } else { Vec2::default() }
            })
            .collect();
        Ok(PlanSample {
            t,
            pose: Pose::from_array(pose),
            velocity: Twist::from_array(velocity),
            positions,
            object_frame_positions,
            forces,
            in_contact,
        })
    }

    /// The contact state at `t`: from the phase holding `t` when phases are given, otherwise
    /// from the knot at or before it.
    fn contact_at(&self, t: f64, before: &Knot) -> Vec<bool> {
        self.phases
            .iter()
            .rev()
            .find(|p| p.start <= t)
            .map(|p| p.in_contact.clone())
            .unwrap_or_else(|| before.end_effectors.iter().map(|e| e.in_contact).collect())
    }

    fn sample_of(&self, k: &Knot) -> PlanSample {
        PlanSample {
            t: k.t,
            pose: k.pose,
            velocity: k.velocity,
            positions: k.end_effectors.iter().map(|e| e.position).collect(),
            object_frame_positions: k.end_effectors.iter().map(|e| k.pose.to_object_frame(e.position)).collect(),
            forces: k.end_effectors.iter().map(|e| if e.in_contact { e.force } else { Vec2::default() }).collect(),
            in_contact: k.end_effectors.iter().map(|e| e.in_contact).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::StructureRow;
    use proptest::prelude::*;

    #[test]
    fn every_segment_kind_reads_back_from_its_name_and_counts_its_landings() {
        let kinds = Primitive::all()
            .into_iter()
            .map(SegmentKind::Holm)
            .chain([SegmentKind::WholePath, SegmentKind::Hold, SegmentKind::Brake { landings: 1 }])
            .chain([SegmentKind::Brake { landings: 3 }])
            .chain(ImpactMethod::ALL.map(SegmentKind::Impact));
        for kind in kinds {
            assert_eq!(SegmentKind::parse(&kind.name()), Some(kind), "{kind}");
            let json = serde_json::to_string(&kind).expect("json");
            assert_eq!(json, format!("\"{kind}\""));
            assert_eq!(serde_json::from_str::<SegmentKind>(&json).expect("reads back"), kind);
        }
        let landings = |name: &str| SegmentKind::parse(name).expect("a segment kind").landings();
        assert_eq!((landings("Cnt2Sw&Sw2Cnt"), landings("Cnt&Cnt"), landings("Cnt2Sw2Cnt2Sw2Cnt")), (1, 0, 2));
        for wrong in ["", "Cnt2", "Cnt2Sw2", "Sw2Cnt2Sw2Cnt", "fallback"] {
            assert_eq!(SegmentKind::parse(wrong), None, "{wrong}");
        }
        let refused = serde_json::from_str::<SegmentKind>("\"Cnt&Cnt&Cnt\"").expect_err("refused").to_string();
        assert!(refused.contains("unknown segment kind \"Cnt&Cnt&Cnt\""), "{refused}");
    }

    /// A plan of two phases (both hands in contact, then the left one free) with irregular
    /// numbers, the kind a solver writes.
    fn sample_plan(seed: f64) -> Plan {
        let n = 9;
        let knots = (0..n)
            .map(|i| {
                let t = i as f64 * 0.37 + seed * 1e-3;
                let w = (t * 1.7 + seed).sin();
                Knot {
                    t,
                    pose: Pose::new(0.1 * t + w / 3.0, 0.05 * t * t, std::f64::consts::FRAC_PI_3 * w),
                    velocity: Twist::new(0.1 + w * 1e-7, 0.1 * t, (t + seed).cos() / 7.0),
                    end_effectors: vec![
                        EndEffectorKnot {
                            position: Vec2::new(-0.2 + w * 0.01, 0.3),
                            in_contact: i < 5,
                            contact_angle: if i < 5 { Some(std::f64::consts::PI + 1e-9 * seed) } else { None },
                            force: if i < 5 { Vec2::new(1.0 / 3.0, 9.81 * w) } else { Vec2::default() },
                            stiffness: Some(400.0 + w),
                            damping: Some(2.0 * 400f64.sqrt()),
                            polar_rates: None,
                        },
                        EndEffectorKnot {
                            position: Vec2::new(0.2, 0.3 - w * 0.01),
                            in_contact: true,
                            contact_angle: Some(0.1 * seed),
                            force: Vec2::new(-1.0 / 3.0, 2.0 + w),
                            stiffness: None,
                            damping: None,
                            polar_rates: Some([0.0, 0.0]),
                        },
                    ],
                }
            })
            .collect();
        let split = 4.0 * 0.37 + seed * 1e-3;
        Plan {
            format_version: PLAN_FORMAT_VERSION,
            task: "box_translate_rotate".into(),
            object: "rectangle 0.36 × 0.64 m; m = 1 kg".into(),
            end_effectors: vec![Side::Left, Side::Right],
            phases: vec![
                PhaseTiming { start: seed * 1e-3, duration: split - seed * 1e-3, in_contact: vec![true, true] },
                PhaseTiming { start: split, duration: 8.0 * 0.37 - split, in_contact: vec![false, true] },
            ],
            structure: Structure {
                rows: vec![
                    StructureRow { end_effector: Side::Left, in_contact: vec![true, false] },
                    StructureRow { end_effector: Side::Right, in_contact: vec![true, true] },
                ],
            },
            segments: vec![
                Segment {
                    primitive: SegmentKind::parse("Cnt&Cnt2Sw").expect("a segment kind"),
                    start: 0.0,
                    end: 8.0 * 0.37,
                    origin: SegmentOrigin::Solved {
                        stats: SolverStats {
                            status: crate::nlp::Status::Converged,
                            iterations: 17,
                            solve_ms: 2.718_281_9 * seed,
                            objective: 1e-17 * seed,
                            constraint_violation: 2.2e-12,
                            variables: 188,
                        },
                    },
                },
                Segment {
                    primitive: SegmentKind::parse("Cnt&Sw2Cnt").expect("a segment kind"),
                    start: 8.0 * 0.37,
                    end: 8.0 * 0.37,
                    origin: SegmentOrigin::Fallback {
                        reason: "MaxIterations after 200 iterations".into(),
                        stats: None,
                    },
                },
            ],
            knots,
        }
    }

    proptest! {
        #[test]
        fn json_round_trip_is_exact(seed in -1e3f64..1e3) {
            let plan = sample_plan(seed);
            plan.validate().expect("valid");
            let back = Plan::from_json(&plan.to_json()).expect("parses");
            prop_assert_eq!(back, plan);
        }
    }

    #[test]
    fn interpolation_hits_knots_and_stays_between() {
        let plan = sample_plan(0.5);
        for k in &plan.knots {
            let s = plan.at(k.t).expect("in span");
            assert!((s.pose.x - k.pose.x).abs() < 1e-12 && (s.pose.phi - k.pose.phi).abs() < 1e-12);
            assert!((s.velocity.z - k.velocity.z).abs() < 1e-12);
        }
        let (a, b) = (&plan.knots[2], &plan.knots[3]);
        let mid = plan.at(0.5 * (a.t + b.t)).expect("in span");
        let lo = a.end_effectors[1].position.z.min(b.end_effectors[1].position.z);
        let hi = a.end_effectors[1].position.z.max(b.end_effectors[1].position.z);
        assert!(mid.positions[1].z >= lo && mid.positions[1].z <= hi);
        // In the second phase the left hand is free: no force.
        let late = plan.at(plan.phases[1].start + 0.01).expect("in span");
        assert_eq!(late.in_contact, vec![false, true]);
        assert_eq!(late.forces[0], Vec2::default());
        assert!(matches!(plan.at(-1.0), Err(PlanError::OutOfRange { .. })));
        assert!(matches!(plan.at(f64::NAN), Err(PlanError::OutOfRange { .. })));
    }

    #[test]
    fn hermite_reproduces_a_cubic_trajectory() {
        // x(t) = t³ − t: Hermite interpolation from exact positions and velocities is exact.
        let mut plan = sample_plan(0.0);
        for k in &mut plan.knots {
            k.pose.x = k.t.powi(3) - k.t;
            k.velocity.x = 3.0 * k.t * k.t - 1.0;
        }
        for i in 0..100 {
            let t = 2.9 * i as f64 / 100.0;
            let s = plan.at(t).expect("in span");
            assert!((s.pose.x - (t.powi(3) - t)).abs() < 1e-12, "t = {t}");
        }
    }

    #[test]
    fn a_plan_at_rest_is_held_with_the_forces_given_and_round_trips() {
        let mut plan = sample_plan(1.0);
        let end = plan.span().expect("span").1;
        // In motion at its end: refused.
        assert!(plan.held_until(end + 1.0, &[Vec2::default(); 2]).is_err());
        if let Some(last) = plan.knots.last_mut() {
            last.velocity = Twist::default();
        }
        assert!(plan.held_until(end, &[Vec2::default(); 2]).is_err(), "not after the end");
        assert!(plan.held_until(end + 1.0, &[Vec2::default()]).is_err(), "a force per end-effector");
        let forces = [Vec2::new(0.0, 0.0), Vec2::new(-1.0, 9.81)];
        let hold = plan.held_until(end + 1.0, &forces).expect("held");
        assert_eq!(hold.segments.len(), 1);
        assert_eq!(hold.segments[0].origin, SegmentOrigin::Hold);
        let last = hold.knots.last().expect("knots");
        assert_eq!((last.t, last.pose), (end + 1.0, plan.knots.last().expect("knots").pose));
        // The free left hand pushes nothing; the right one holds with the force given.
        assert_eq!(last.end_effectors[0].force, Vec2::default());
        assert_eq!(last.end_effectors[1].force, forces[1]);
        assert!((hold.knots[1].t - end - HOLD_BLEND).abs() < 1e-12);
        plan.append(hold).expect("appends");
        plan.validate().expect("a valid plan");
        assert_eq!(Plan::from_json(&plan.to_json()).expect("reads back"), plan);
    }

    #[test]
    fn refuses_broken_plans() {
        let mut empty = sample_plan(1.0);
        empty.knots.clear();
        assert_eq!(Plan::from_json(&empty.to_json()), Err(PlanError::Empty));
        let nan = sample_plan(1.0).to_json().replacen("\"t\": 0.001", "\"t\": NaN", 1);
        assert!(matches!(Plan::from_json(&nan), Err(PlanError::Json(_))));
        let mut order = sample_plan(1.0);
        order.knots[3].t = order.knots[2].t;
        assert_eq!(order.validate(), Err(PlanError::TimeOrder(3)));
        let mut count = sample_plan(1.0);
        count.knots[2].end_effectors.pop();
        assert_eq!(count.validate(), Err(PlanError::EndEffectorCount("knots[2]".into())));
        let mut inf = sample_plan(1.0);
        inf.knots[1].end_effectors[0].force.x = f64::INFINITY;
        assert!(matches!(inf.validate(), Err(PlanError::NotFinite(f)) if f == "knots[1].end_effectors[0].force.x"));
        let unknown = sample_plan(1.0).to_json().replacen("\"task\"", "\"tsak\"", 1);
        assert!(matches!(Plan::from_json(&unknown), Err(PlanError::Json(m)) if m.contains("tsak")));
    }

    /// A receding horizon's reference: the plan up to a tick at t, then a new tail from t on
    /// (here the plan itself from a knot, moved to start at t). What came before t stays — the
    /// phase holding t ends there — the tail follows, and the result is a valid plan; a tail of
    /// other end-effectors, or one that does not start at t, is refused.
    #[test]
    fn a_tail_is_spliced_in_at_a_tick_and_the_past_is_kept() {
        let plan = sample_plan(0.0);
        let t = 2.0;
        let later = plan.from_knot(6, t - plan.knots[6].t);
        assert_eq!(later.knots[0].t, t);
        assert_eq!(later.phases.len(), 1, "the phase holding knot 6, from there");
        assert_eq!(later.phases[0].start, t);
        later.validate().expect("a valid plan");
        let spliced = plan.spliced(t, later.clone()).expect("spliced");
        spliced.validate().expect("a valid plan");
        assert!(spliced.knots.iter().filter(|k| k.t < t).count() == plan.knots.iter().filter(|k| k.t < t).count());
        assert_eq!(spliced.at(t).expect("t").pose, later.knots[0].pose);
        // The phase holding t (the second, from 1.48 s) ends at t; the tail's follows.
        assert_eq!(spliced.phases.len(), 3);
        assert!((spliced.phases[1].start + spliced.phases[1].duration - t).abs() < 1e-12);
        assert_eq!(spliced.structure.rows[0].in_contact, vec![true, false, false]);
        assert_eq!(spliced.at(t - 0.1).expect("before t").in_contact, plan.at(t - 0.1).expect("before t").in_contact);
        // Forgetting what ended before 1.6 s keeps a knot before it and the phase holding it.
        let mut forgot = spliced.clone();
        forgot.forget_before(1.6);
        forgot.validate().expect("a valid plan");
        assert!(forgot.knots[0].t <= 1.6 && forgot.knots[1].t > 1.6);
        assert_eq!(forgot.phases.len(), 2);
        assert_eq!(forgot.at(1.7).expect("1.7 s"), spliced.at(1.7).expect("1.7 s"));
        let mut other = later.clone();
        other.end_effectors.pop();
        assert!(matches!(plan.spliced(t, other), Err(PlanError::Inconsistent(_))));
        assert!(matches!(plan.spliced(t + 0.1, later), Err(PlanError::Inconsistent(_))));
    }
}
