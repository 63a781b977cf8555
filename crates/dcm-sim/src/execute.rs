//! Execution with contacts: hands as rapier balls driven by an impedance controller along the
//! plan's end-effector motion, real contacts with friction μ against the object's collider,
//! and the contact forces measured from the solver's contact impulses.

use dcm_core::{FrictionCone, Object, Plan, PlanSample, Pose, State, Vec2};

use crate::closed_loop::Sensors;
use crate::common::{Backend, HandCommand, SimError, SimPartner, wrap_angle};
use crate::grip;
use crate::playback::{PlaybackTrace, admit, check_step};

/// A gain over time: constant, or piecewise linear through `(t, value)` points (held before
/// the first and after the last).
#[derive(Clone, Debug, PartialEq)]
pub enum Profile {
    /// The same at all times.
    Constant(f64),
    /// Through these points, strictly increasing in t.
    Schedule(Vec<(f64, f64)>),
}

impl Profile {
    /// The value at `t`.
    pub fn at(&self, t: f64) -> f64 {
        match self {
            Profile::Constant(v) => *v,
            Profile::Schedule(points) => {
                let i = points.partition_point(|(pt, _)| *pt <= t);
                match (i.checked_sub(1).map(|j| points[j]), points.get(i)) {
                    (Some((_, a)), None) => a,
                    (None, Some((_, b))) => *b,
                    (Some((ta, a)), Some((tb, b))) => a + (b - a) * (t - ta) / (tb - ta),
                    (None, None) => 0.0,
                }
            }
        }
    }

    fn validate(&self, field: &'static str) -> Result<(), SimError> {
        let ok = match self {
            Profile::Constant(v) => v.is_finite() && *v >= 0.0,
            Profile::Schedule(p) => {
                !p.is_empty()
                    && p.iter().all(|(t, v)| t.is_finite() && v.is_finite() && *v >= 0.0)
                    && p.windows(2).all(|w| w[0].0 < w[1].0)
            }
        };
        if ok {
            Ok(())
        } else {
            Err(SimError::Setting {
                field,
                problem: format!("{self:?}: values must be finite and ≥ 0, times increasing"),
            })
        }
    }
}

/// Settings of an execution.
#[derive(Clone, Debug, PartialEq)]
pub struct ExecuteSettings {
    /// Simulation step (s).
    pub step: f64,
    /// Which rapier backend.
    pub backend: Backend,
    /// Extrusion depth in 3D (m).
    pub depth: f64,
    /// Interval of the recorded trajectory and contact forces (s).
    pub record_every: f64,
    /// Hand radius (m).
    pub hand_radius: f64,
    /// Hand mass (kg).
    pub hand_mass: f64,
    /// Moment of inertia of the hand and its wrist (kg·m²).
    pub hand_inertia: f64,
    /// Natural frequency (rad/s) of the wrist's critically damped orientation servo, which
    /// turns each hand with the planned object so that a held contact does not roll over the
    /// ball (with the hand's orientation fixed, a 20° turn rolls the contact 7 mm along the
    /// surface of a 2 cm ball, and the plan's sticking contacts are lost).
    pub wrist_frequency: f64,
    /// Impedance stiffness K(t) (N/m), unless the plan sets one.
    pub stiffness: Profile,
    /// Impedance damping D(t) (N·s/m), unless the plan sets one; `None`: critical for the hand,
    /// 2√(K m).
    pub damping: Option<Profile>,
    /// Share of the stiffness that acts along the contact normal while the plan has a hand in
    /// contact (its damping critical for that share): the hand is stiff along the surface,
    /// where it holds the object by friction, and compliant across it, where it pushes with the
    /// planned force. With the same stiffness across, an object a millimetre off its planned
    /// pose changes the pushing force by 2 N (2000 N/m): a contact planned at a few newtons is
    /// lost, and one planned at 50 N pinches. 1: isotropic. Where the plan sets its own gains
    /// (impact plans) they act in every direction.
    pub contact_normal_ratio: f64,
    /// A squeeze (N) on top of the planned force of a hand the plan has in contact, along the
    /// inward normal (with the executor's gains): a contact planned at a fraction of a
    /// newton is kept rather than lost to a millimetre's error (measured on the catalogue: with
    /// 0.5 N the contact kept in regrasps rose from 91-94 % to 95-98 %).
    pub contact_preload: f64,
    /// A contact force below this (N) counts as no contact.
    pub contact_threshold: f64,
    /// The window (s) the peak contact force is averaged over, as a force sensor's filter
    /// would: with rigid contacts a collision is resolved in one step, and its force is the
    /// impulse over the step (measured on one plan: 257, 491, 610 and 1383 N at steps of 2, 1,
    /// 0.5 and 0.25 ms, the same 0.3-0.5 N·s), a figure of the step and not of the contact.
    /// 0: the largest force of any one step.
    pub force_window: f64,
    /// Least distance (m) of a free hand's surface from the object's between knots.
    pub free_clearance: f64,
    /// The average speed (m/s) at which the clearance is taken away before a make and given
    /// after a break.
    pub landing_speed: f64,
    /// How long (s) to simulate on after the plan's end, the hands holding its last targets
    /// with its last gains (to see whether what the plan left stays where it was left); the
    /// recorded trajectory and contacts cover it too, the RMSE and final error do not.
    pub settle: f64,
    /// The object's own impedance: a wrench towards the planned state, made by the hands that
    /// hold the object ([`ObjectImpedance`]); `None`: the hands track the planned pose alone
    /// (the impact bench, whose figures are of that executor).
    pub object_impedance: Option<ObjectImpedance>,
    /// The hands' force bound (N), as the plan's: each friction-cone coefficient of what the
    /// object's impedance asks of a hand at most this (`dcm sim` and verification set the
    /// task's); `None`: unbounded.
    pub max_force: Option<f64>,
}

/// How the executor takes the object back to its plan (docs/sim.md, "The object's own
/// impedance"). It measures the object's pose and velocity, as a robot does, and adds to the
/// plan's own forces a spring-damper wrench towards the planned state, `m ω² e + 2 ζ m ω ė`
/// per degree of freedom (`J` for the turn), that the hands that hold the object make inside
/// their friction cones (a small QP per step: [`crate::grip`]). The hands' targets move with
/// the object by `following` of its measured error, so that they stay near their places on
/// the object as it is, not as it was planned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectImpedance {
    /// Natural frequency of the position error (rad/s).
    pub frequency: f64,
    /// Natural frequency of the orientation error (rad/s).
    pub turn_frequency: f64,
    /// Damping ratio of both.
    pub damping_ratio: f64,
    /// Share of the object's measured pose error, in [0, 1], that the hands' targets follow:
    /// at 1 a hand keeps its place on the object wherever the object is, and only the wrench
    /// corrects; below 1, the hands' own springs correct the rest through their contacts.
    pub following: f64,
    /// Reserve kept inside the friction cone by the corrected forces (the planner's is 0.2).
    pub friction_margin: f64,
    /// The most the correction asks of the object (m/s²; for the turn, this over the object's
    /// bounding radius): a large error, a plan lost, is not answered with a squeeze far beyond
    /// the plan's (unsaturated, a 15° error during a fast swing asked 42 N·m of a 1 kg box, and
    /// the hands squeezed it with 150 N each).
    pub max_acceleration: f64,
}

impl Default for ObjectImpedance {
    /// 20 rad/s for position, 60 rad/s for orientation, critically damped, the targets
    /// following 0.8 of the error, a 0.2 reserve, at most 6 m/s²: measured on `dcm bench
    /// execution` (docs/sim.md gives the sweep).
    fn default() -> Self {
        Self {
            frequency: 20.0,
            turn_frequency: 60.0,
            damping_ratio: 1.0,
            following: 0.8,
            friction_margin: 0.2,
            max_acceleration: 6.0,
        }
    }
}

impl ObjectImpedance {
    fn validate(&self) -> Result<(), SimError> {
        let bad = |field, problem: String| Err(SimError::Setting { field, problem });
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !positive(self.frequency) {
            return bad("object_impedance.frequency", format!("must be positive (rad/s), got {}", self.frequency));
        }
        if !positive(self.turn_frequency) {
            return bad(
                "object_impedance.turn_frequency",
                format!("must be positive (rad/s), got {}", self.turn_frequency),
            );
        }
        if !(self.damping_ratio >= 0.0 && self.damping_ratio.is_finite()) {
            return bad("object_impedance.damping_ratio", format!("must be ≥ 0, got {}", self.damping_ratio));
        }
        if !(0.0..=1.0).contains(&self.following) {
            return bad("object_impedance.following", format!("must be in [0, 1], got {}", self.following));
        }
        if !positive(self.max_acceleration) {
            return bad(
                "object_impedance.max_acceleration",
                format!("must be positive (m/s²), got {}", self.max_acceleration),
            );
        }
        if !(0.0..1.0).contains(&self.friction_margin) {
            return bad("object_impedance.friction_margin", format!("must be in [0, 1), got {}", self.friction_margin));
        }
        Ok(())
    }
}

impl ExecuteSettings {
    /// Refuses a setting out of range, by name.
    pub fn validate(&self) -> Result<(), SimError> {
        check_step(self.step, self.record_every)?;
        self.stiffness.validate("stiffness")?;
        if let Some(d) = &self.damping {
            d.validate("damping")?;
        }
        if !(self.hand_inertia > 0.0 && self.hand_inertia.is_finite()) {
            return Err(SimError::Setting { field: "hand_inertia", problem: format!("{}", self.hand_inertia) });
        }
        if !(self.wrist_frequency >= 0.0 && self.wrist_frequency * self.step < 1.0) {
            return Err(SimError::Setting {
                field: "wrist_frequency",
                problem: format!("must be ≥ 0 and below 1/step for a stable servo, got {}", self.wrist_frequency),
            });
        }
        if !(self.contact_normal_ratio > 0.0 && self.contact_normal_ratio <= 1.0) {
            return Err(SimError::Setting {
                field: "contact_normal_ratio",
                problem: format!("must be in (0, 1], got {}", self.contact_normal_ratio),
            });
        }
        if !(self.contact_preload >= 0.0 && self.contact_preload.is_finite()) {
            return Err(SimError::Setting {
                field: "contact_preload",
                problem: format!("must be a force ≥ 0, got {}", self.contact_preload),
            });
        }
        if !(self.force_window >= 0.0 && self.force_window <= 1.0) {
            return Err(SimError::Setting {
                field: "force_window",
                problem: format!("must be in [0, 1] s, got {}", self.force_window),
            });
        }
        if !(self.landing_speed > 0.0 && self.landing_speed.is_finite()) {
            return Err(SimError::Setting {
                field: "landing_speed",
                problem: format!("must be positive, got {}", self.landing_speed),
            });
        }
        if !(self.free_clearance >= 0.0 && self.free_clearance.is_finite()) {
            return Err(SimError::Setting { field: "free_clearance", problem: format!("{}", self.free_clearance) });
        }
        if !(self.contact_threshold >= 0.0 && self.contact_threshold.is_finite()) {
            return Err(SimError::Setting {
                field: "contact_threshold",
                problem: format!("{}", self.contact_threshold),
            });
        }
        if let Some(impedance) = &self.object_impedance {
            impedance.validate()?;
        }
        if let Some(max) = self.max_force
            && !(max > 0.0 && max.is_finite())
        {
            return Err(SimError::Setting {
                field: "max_force",
                problem: format!("must be a positive force (N), got {max}"),
            });
        }
        if !(self.settle >= 0.0 && self.settle <= 600.0) {
            return Err(SimError::Setting {
                field: "settle",
                problem: format!("must be in [0, 600] s, got {}", self.settle),
            });
        }
        Ok(())
    }
}

impl Default for ExecuteSettings {
    fn default() -> Self {
        Self {
            step: 1e-3,
            backend: Backend::TwoD,
            depth: 0.2,
            record_every: 0.01,
            hand_radius: 0.02,
            hand_mass: 0.5,
            hand_inertia: 2e-3,
            wrist_frequency: 100.0,
            stiffness: Profile::Constant(2000.0),
            damping: None,
            contact_normal_ratio: 0.1,
            contact_preload: 0.5,
            contact_threshold: 0.05,
            force_window: 0.01,
            free_clearance: 0.01,
            landing_speed: 0.05,
            settle: 0.0,
            object_impedance: Some(ObjectImpedance::default()),
            max_force: None,
        }
    }
}

/// The contact forces at one recorded instant.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ContactSample {
    /// Time (s).
    pub t: f64,
    /// Per hand: measured force on the object (world frame, N).
    pub measured: Vec<Vec2>,
    /// Per hand: the plan's force.
    pub planned: Vec<Vec2>,
    /// Per hand: the hand's centre.
    pub hands: Vec<Vec2>,
    /// The simulated object's pose.
    pub object: dcm_core::Pose,
}

/// The outcome of an execution.
#[derive(Clone, Debug, PartialEq)]
pub struct ExecutionTrace {
    /// The object's motion against the plan (as for playback).
    pub motion: PlaybackTrace,
    /// Contact forces every `record_every`.
    pub contacts: Vec<ContactSample>,
    /// Largest measured contact force of any hand (N), averaged over `force_window`.
    pub peak_contact_force: f64,
    /// Largest measured contact force of any hand at any one step (N): for a collision, its
    /// impulse over the step.
    pub peak_step_force: f64,
    /// When the peak was measured (s) and at which hand.
    pub peak_at: (f64, usize),
    /// Fraction of the time the plan pushes (over hands) with a measured contact.
    pub contact_kept: f64,
    /// RMSE of measured against planned force over the steps where the plan pushes (N).
    pub force_rmse: f64,
    /// When each hand first touched the object, how long it touched it, and whether it still
    /// does at the end; the object's final state.
    pub touch: Touch,
    /// How far (m) the planner's surface lies inside the collider the hands touched, at most
    /// ([`crate::ColliderOutline::deviation`]).
    pub collider_deviation: f64,
}

/// Contact as measured, whatever the plan said: per hand, when it first touched the object,
/// for how long in all, and whether it touches it at the end.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Touch {
    /// Per hand: time of the first step with a measured force above the threshold (s).
    pub first: Vec<Option<f64>>,
    /// Per hand: total time with a measured force above the threshold (s).
    pub duration: Vec<f64>,
    /// Per hand: whether the last step measured a force above the threshold.
    pub at_end: Vec<bool>,
    /// The object's state at the end.
    pub final_state: State,
}

impl Touch {
    pub(crate) fn new(hands: usize) -> Self {
        Self {
            first: vec![None; hands],
            duration: vec![0.0; hands],
            at_end: vec![false; hands],
            final_state: State::default(),
        }
    }

    /// Counts one step of `dt` ending at `t` with the measured forces.
    pub(crate) fn observe(&mut self, t: f64, dt: f64, measured: &[Vec2], threshold: f64) {
        for (i, f) in measured.iter().enumerate() {
            let touching = f.norm() > threshold;
            if touching {
                self.first[i].get_or_insert(t);
                self.duration[i] += dt;
            }
            self.at_end[i] = touching;
        }
    }
}

/// Where hand `i`'s centre should be at `sample`: the planned end-effector point (carried
/// with the planned object pose) moved out along the surface normal by the hand's radius. A
/// free hand is kept `clearance` off the surface between knots too (the plan keeps it there
/// only at the knots, and a path interpolated between two knots either side of a corner cuts
/// the corner).
pub(crate) fn hand_target(object: &Object, sample: &PlanSample, i: usize, radius: f64, clearance: f64) -> Vec2 {
    let q = sample.object_frame_positions[i];
    let beta = q.z.atan2(q.x);
    let spline = object.shape.spline();
    let boundary = spline.boundary(beta);
    let q = if sample.in_contact[i] {
        q
    } else {
        // Clear of the surface within twice the clearance either side of its ray, not only
        // along it: past a corner the radius along the ray has a peak, a target that follows
        // it bends sharply there, and a hand flying past at speed cuts the bend into the
        // corner (dyadic_box_rotate_180: a 130 N strike at 1.8 m/s, the turn 12° off).
        // (With no clearance, as for the path's own velocity, the ray's radius alone.)
        let widest = if clearance > 0.0 {
            let half = 2.0 * clearance / boundary.radius.max(1e-6);
            (-4..=4).map(|j| spline.radius(beta + half * j as f64 / 4.0)).fold(boundary.radius, f64::max)
        } else {
            boundary.radius
        };
        Vec2::polar(beta).scale(q.norm().max(widest + clearance))
    };
    world_point(sample.pose, q + boundary.normal * radius)
}

/// The world position of the object-frame point `local` on the object at `pose`.
fn world_point(pose: Pose, local: Vec2) -> Vec2 {
    let (s, c) = pose.phi.sin_cos();
    Vec2::new(pose.x + c * local.x - s * local.z, pose.z + s * local.x + c * local.z)
}

/// The clearance of hand `i` at `t`: all of `clearance` in mid-flight, none at a break or a make
/// (where the plan has the hand on the surface), so that the target does not jump there. After a
/// break it grows within 30 ms (at most a quarter of the flight): the hand gets clear of an
/// object that may not be quite where it was planned. Before a make it fades in a smoothstep,
/// at rest at the surface, at `landing_speed` on average: a 1 cm clearance taken away in 30 ms
/// threw the hand onto the object at 0.3 m/s, a one-step impulse of 80 N or more. A flight too
/// short to land the whole clearance at that speed in half of it keeps less.
fn clearance_at(plan: &Plan, i: usize, t: f64, clearance: f64, landing_speed: f64) -> f64 {
    let free = |p: &dcm_core::plan::PhaseTiming| !p.in_contact[i];
    let Some(p) = plan.phases.iter().position(|p| p.start <= t && t <= p.start + p.duration && free(p)) else {
        return 0.0;
    };
    // The free run holding t, and whether contact comes before and after it.
    let (mut a, mut b) = (p, p);
    while a > 0 && free(&plan.phases[a - 1]) {
        a -= 1;
    }
    while b + 1 < plan.phases.len() && free(&plan.phases[b + 1]) {
        b += 1;
    }
    let (start, end) = (plan.phases[a].start, plan.phases[b].start + plan.phases[b].duration);
    let flight = end - start;
    let smooth = |w: f64| {
        let w = w.clamp(0.0, 1.0);
        w * w * (3.0 - 2.0 * w)
    };
    let leaving = if a > 0 { clearance * smooth((t - start) / (0.25 * flight).min(0.03)) } else { clearance };
    let landing = if b + 1 < plan.phases.len() {
        let c = clearance.min(landing_speed * 0.5 * flight);
        if c > 0.0 { c * smooth((end - t) * landing_speed / c) } else { 0.0 }
    } else {
        clearance
    };
    leaving.min(landing)
}

/// Where on the object each hand made its contact: a hand that holds keeps its place there,
/// not the planned one (dragged towards its slot along the surface, a contact made off it
/// pushes across the surface as the plan never asked; docs/sim.md). A free hand lands on its
/// planned slot as before.
struct ContactsMade {
    angle: Vec<Option<f64>>,
}

impl ContactsMade {
    fn new(hands: usize) -> Self {
        Self { angle: vec![None; hands] }
    }

    /// Forgets a hand that is not `held`; remembers where a held hand first touches (if the
    /// point under its centre is found, else its planned slot).
    fn update(
        &mut self,
        object: &Object,
        sample: &PlanSample,
        measured: Pose,
        hands: &[Vec2],
        held: &[bool],
        touching: &[bool],
    ) {
        let spline = object.shape.spline();
        for (i, angle) in self.angle.iter_mut().enumerate() {
            if !held[i] {
                *angle = None;
            } else if touching[i] && angle.is_none() {
                let centre = (hands[i] - Vec2::new(measured.x, measured.z)).rotated(-measured.phi);
                let planned = sample.object_frame_positions[i];
                let slot = planned.z.atan2(planned.x);
                *angle = Some(angle_under(spline, centre, slot).unwrap_or(slot));
            }
        }
    }

    /// Puts each hand that holds where its contact was made, in the samples either side of now
    /// as well, even where the plan has the hand free at the next step: the feed-forward
    /// velocity and acceleration are differences of these samples, and a made place beside a
    /// planned free path's start is a kick of kilonewtons in one step (measured: 12 kN on the
    /// 330° turn, the ball dropped).
    fn apply(&self, object: &Object, sample: &mut PlanSample) {
        for (i, angle) in self.angle.iter().enumerate() {
            if let Some(beta) = angle {
                sample.object_frame_positions[i] = object.shape.spline().boundary(*beta).point;
            }
        }
    }
}

/// The polar angle of the surface point under `centre` (object frame): where the normal
/// through the centre of a ball touching the surface meets it, by Newton's method on
/// `(centre − p(β)) · t(β) = 0` from `beta`. `None` if it does not converge, or converges to
/// a point the centre is not outside of along the normal.
pub(crate) fn angle_under(spline: &dcm_core::PolarSpline, centre: Vec2, beta: f64) -> Option<f64> {
    let mut beta = beta;
    for _ in 0..20 {
        let b = spline.boundary(beta);
        let d = centre - b.point;
        let dg = -b.d_point.dot(b.tangent) + d.dot(b.d_tangent);
        if dg.abs() < 1e-12 {
            return None;
        }
        let step = (d.dot(b.tangent) / dg).clamp(-0.2, 0.2);
        beta -= step;
        if step.abs() < 1e-9 {
            let b = spline.boundary(beta);
            return ((centre - b.point).dot(b.normal) > 0.0).then_some(beta);
        }
    }
    None
}

/// The squeeze a hand the plan has in contact adds along its inward normal: the preload where
/// another hand holds too, none for a hand that holds alone (nothing to squeeze against, its
/// squeeze is a push the plan does not make: dyadic_push_2m/field_diagonal, a hand planned at
/// 0 N pushing 0.5 N at the box's corner, turned it 4°).
fn squeeze_of(settings: &ExecuteSettings, sample: &PlanSample) -> f64 {
    if sample.in_contact.iter().filter(|&&c| c).count() > 1 { settings.contact_preload } else { 0.0 }
}

/// One step of the object's own impedance: where the hands hold, the forces they make the
/// plan's wrench and the correction with, and the targets carried with the object.
struct Correction<'a> {
    object: &'a Object,
    impedance: &'a ObjectImpedance,
    settings: &'a ExecuteSettings,
    /// The object's bounding radius (m): the turn's saturation and the torque's scale.
    radius: f64,
}

impl Correction<'_> {
    /// The wrench `[f_x, f_z, τ]` (world frame, about the centre of mass) that takes the object
    /// from `measured` towards `planned`, saturated.
    fn wrench(&self, planned: State, measured: State) -> [f64; 3] {
        let imp = self.impedance;
        let inertia = [self.object.mass, self.object.mass, self.object.inertia];
        let omega = [imp.frequency, imp.frequency, imp.turn_frequency];
        let limit = [imp.max_acceleration, imp.max_acceleration, imp.max_acceleration / self.radius];
        let (p, m) = (planned.pose.to_array(), measured.pose.to_array());
        let (v, w) = (planned.velocity.to_array(), measured.velocity.to_array());
        std::array::from_fn(|d| {
            let a = omega[d] * omega[d] * (p[d] - m[d]) + 2.0 * imp.damping_ratio * omega[d] * (v[d] - w[d]);
            inertia[d] * a.clamp(-limit[d], limit[d])
        })
    }

    /// Forces for the hands that touch (`touching`) among those the plan has holding in
    /// `planned`: they make the plan's own wrench from those hands plus `wrench`, at the places
    /// `made` (the contacts as they are), each inside its friction cone with the impedance's
    /// reserve and pushing at least the squeeze, as near to the planned force and squeeze as
    /// that allows. A hand planned in contact that does not touch is not asked for its share
    /// (nor are the others asked to make it up): it pushes its planned force as before. `None`
    /// for the other hands, and for all of them if the QP fails.
    fn held_forces(
        &self,
        planned: &PlanSample,
        made: &PlanSample,
        measured: Pose,
        hands: &[Vec2],
        touching: &[bool],
        wrench: [f64; 3],
    ) -> Vec<Option<Vec2>> {
        let spline = self.object.shape.spline();
        let squeeze = squeeze_of(self.settings, planned);
        let mut target = wrench;
        let (mut contacts, mut holders) = (Vec::new(), Vec::new());
        for i in (0..hands.len()).filter(|&i| touching[i] && planned.in_contact[i]) {
            // The plan's wrench from this hand: its force at its planned point.
            let f = planned.forces[i];
            let arm = planned.object_frame_positions[i].rotated(planned.pose.phi);
            target[0] += f.x;
            target[1] += f.z;
            target[2] += arm.cross(f);
            let q = made.object_frame_positions[i];
            let normal = spline.boundary(q.z.atan2(q.x)).normal.rotated(measured.phi);
            let point = hands[i] - normal.scale(self.settings.hand_radius) - Vec2::new(measured.x, measured.z);
            let preferred = f - normal.scale(squeeze);
            contacts.push(grip::HeldContact { point, normal, preferred });
            holders.push(i);
        }
        let mut out = vec![None; hands.len()];
        if contacts.is_empty() {
            return out;
        }
        let cone = FrictionCone::new(self.object.friction * (1.0 - self.impedance.friction_margin));
        if let Some(forces) = grip::distribute(&contacts, cone, target, squeeze, self.settings.max_force, self.radius) {
            for (f, i) in forces.into_iter().zip(holders) {
                out[i] = Some(f);
            }
        }
        out
    }

    /// Carries `sample`'s pose by `following` of the object's measured error.
    fn follow(&self, sample: &mut PlanSample, planned: Pose, measured: Pose) {
        let share = self.impedance.following;
        sample.pose = Pose {
            x: sample.pose.x + share * (measured.x - planned.x),
            z: sample.pose.z + share * (measured.z - planned.z),
            phi: sample.pose.phi + share * (measured.phi - planned.phi),
        };
    }
}

/// Executes `plan` on `object` with impedance-controlled hands and real contacts: the
/// [`PlanTracker`] in the step-wise [closed loop](crate::run_closed_loop), with no model error
/// or disturbance.
pub fn execute(
    plan: &Plan,
    object: &Object,
    gravity: f64,
    partner: Option<SimPartner>,
    settings: &ExecuteSettings,
) -> Result<ExecutionTrace, SimError> {
    let mut tracker = PlanTracker::new(plan, object, settings)?;
    crate::run_closed_loop(plan, object, gravity, partner, settings, &mut tracker, &crate::Disturbances::default())
}

/// The robot's side of open-loop execution: the plan's end-effector motion tracked by
/// impedance-controlled hands, its forces fed forward, and (with [`ObjectImpedance`]) the
/// object's measured error corrected through the hands that hold it. It sees only the
/// [`Sensors`] and its own model of the object (the plan's), never the simulated truth.
pub struct PlanTracker<'a> {
    plan: Plan,
    /// Since when the reference holds ([`PlanTracker::set_reference`]): the feed-forward's
    /// differences are not taken across an earlier time, where the reference may jump.
    valid_from: f64,
    object: &'a Object,
    settings: &'a ExecuteSettings,
    correction: Option<Correction<'a>>,
    span: (f64, f64),
    /// The plan at its start: the wrists turn from its orientation.
    first: PlanSample,
    made: ContactsMade,
}

impl<'a> PlanTracker<'a> {
    /// A tracker of `plan` for `object` (the controller's model of it) with `settings`.
    pub fn new(plan: &'a Plan, object: &'a Object, settings: &'a ExecuteSettings) -> Result<Self, SimError> {
        let span = admit(plan, object)?;
        settings.validate()?;
        let correction = settings.object_impedance.as_ref().map(|impedance| Correction {
            object,
            impedance,
            settings,
            radius: object.shape.spline().max_radius(),
        });
        let first = plan.at(span.0).map_err(|e| SimError::Plan(e.to_string()))?;
        let made = ContactsMade::new(plan.end_effectors.len());
        Ok(Self { plan: plan.clone(), valid_from: span.0, object, settings, correction, span, first, made })
    }

    /// Tracks `plan` from now on instead, valid from `t` (a controller's new prediction from
    /// a tick at `t`, spliced into what it tracked before: [`Plan::spliced`]). The hands'
    /// feed-forward velocity and acceleration are differences of the reference from `t` on
    /// only; where the hands made their contacts and how the wrists turn carry over.
    pub fn set_reference(&mut self, plan: Plan, t: f64) -> Result<(), SimError> {
        let span = plan.span().ok_or_else(|| SimError::Plan("an empty reference".into()))?;
        if !(span.0 <= t && t <= span.1) || plan.end_effectors.len() != self.plan.end_effectors.len() {
            return Err(SimError::Plan(format!(
                "a reference valid from {t} s must hold it (it spans {span:?}) and have {} end-effectors",
                self.plan.end_effectors.len()
            )));
        }
        (self.plan, self.span, self.valid_from) = (plan, span, t);
        Ok(())
    }

    /// The reference tracked now.
    pub fn reference(&self) -> &Plan {
        &self.plan
    }

    /// The settings it tracks with.
    pub fn settings(&self) -> &ExecuteSettings {
        self.settings
    }

    /// Per hand, the polar angle (object frame) where it made the contact it holds, as
    /// measured when it first touched; `None` for a hand that does not hold (or without the
    /// object's impedance, which keeps them).
    pub fn contacts_made(&self) -> &[Option<f64>] {
        &self.made.angle
    }

    /// The plan at `t`, held at its ends.
    fn at(&self, t: f64) -> Result<PlanSample, SimError> {
        self.plan.at(t.clamp(self.span.0, self.span.1)).map_err(|e| SimError::Plan(e.to_string()))
    }

    /// The plan's own stiffness or damping of end-effector `i` at `t`, where it sets one.
    fn planned_gain(&self, t: f64, i: usize, damping: bool) -> Option<f64> {
        let j = self.plan.knots.partition_point(|kn| kn.t <= t).saturating_sub(1);
        let e = &self.plan.knots[j].end_effectors[i];
        if damping { e.damping } else { e.stiffness }
    }
}

impl crate::HandController for PlanTracker<'_> {
    fn command(&mut self, sensors: &Sensors) -> Result<Vec<HandCommand>, SimError> {
        let (object, settings) = (self.object, self.settings);
        let (t, dt) = (sensors.t, settings.step);
        let k = self.plan.end_effectors.len();
        let (r, m) = (settings.hand_radius, settings.hand_mass);
        // Which hands touched the object in the last step (the force sensor's reading).
        let touching: Vec<bool> =
            sensors.contact_forces.iter().map(|f| f.norm() > settings.contact_threshold).collect();
        // The samples the feed-forward differences: about now, or ahead of it where a step
        // back would cross into what the reference was before it was last set (one-sided
        // differences then: the velocity's of second order, the acceleration's of first).
        let forward = t - dt < self.valid_from - 1e-12;
        let (mut now, mut ahead, mut behind) = if forward {
            (self.at(t)?, self.at(t + dt)?, self.at(t + 2.0 * dt)?)
        } else {
            (self.at(t)?, self.at(t + dt)?, self.at(t - dt)?)
        };
        let plan = &self.plan;
        let measured_state = sensors.object;
        let mut held = vec![None; k];
        if let Some(correction) = &self.correction {
            // Hands the plan has holding by the executor's own law (not on the plan's gains).
            let own: Vec<bool> =
                (0..k).map(|i| now.in_contact[i] && self.planned_gain(t, i, false).is_none()).collect();
            let hands: Vec<Vec2> = sensors.hands.iter().map(|h| h.position).collect();
            let planned = now.clone();
            self.made.update(object, &now, measured_state.pose, &hands, &own, &touching);
            for sample in [&mut now, &mut ahead, &mut behind] {
                self.made.apply(object, sample);
            }
            let wrench = correction.wrench(State { pose: planned.pose, velocity: planned.velocity }, measured_state);
            let holding: Vec<bool> = (0..k).map(|i| own[i] && touching[i]).collect();
            held = correction.held_forces(&planned, &now, measured_state.pose, &hands, &holding, wrench);
            for sample in [&mut now, &mut ahead, &mut behind] {
                correction.follow(sample, planned.pose, measured_state.pose);
            }
        }
        let mut commands = Vec::with_capacity(k);
        for (i, held) in held.iter().enumerate() {
            let clearance = clearance_at(plan, i, t, settings.free_clearance, settings.landing_speed);
            let mut target = hand_target(object, &now, i, r, clearance);
            // Velocity and acceleration along the planned path itself (the clearance only
            // moves the target, and differencing it would turn its onset into a kick).
            let (centre, next, previous) = (
                hand_target(object, &now, i, r, 0.0),
                hand_target(object, &ahead, i, r, 0.0),
                hand_target(object, &behind, i, r, 0.0),
            );
            // (With `forward`, `previous` is the sample two steps ahead.)
            let mut velocity = if forward {
                (next * 4.0 - centre * 3.0 - previous) * (0.5 / dt)
            } else {
                (next - previous) * (0.5 / dt)
            };
            let acceleration = if forward {
                (centre - next * 2.0 + previous) * (1.0 / (dt * dt))
            } else {
                (next - centre * 2.0 + previous) * (1.0 / (dt * dt))
            };
            if self.correction.is_some() && now.in_contact[i] && squeeze_of(settings, &now) == 0.0 {
                // A hand that holds alone (no squeeze presses it on) stays on the surface it
                // pushes, where the object is and as it moves: along the normal, the target and
                // its velocity are the measured surface's wherever the planned ones would take
                // the hand off it (the share of the object's error the targets do not follow,
                // and the planned velocity, held a lone pusher 5 mm above the face it was to
                // brake with while its planned force rose: the normal stiffness is a tenth of
                // the hand's).
                let (pose, v) = (measured_state.pose, measured_state.velocity);
                let q = now.object_frame_positions[i];
                let normal = object.shape.spline().boundary(q.z.atan2(q.x)).normal;
                // Where the target would be on the measured object.
                let on = world_point(pose, q + normal * r);
                let n = normal.rotated(pose.phi);
                let off = (target - on).dot(n);
                if off > 0.0 {
                    target = target - n.scale(off);
                }
                let surface = Vec2::new(v.x - v.phi * (on.z - pose.z), v.z + v.phi * (on.x - pose.x));
                let away = (velocity - surface).dot(n);
                if away > 0.0 {
                    velocity = velocity - n.scale(away);
                }
            }
            let planned_stiffness = self.planned_gain(t, i, false);
            let stiffness = planned_stiffness.unwrap_or_else(|| settings.stiffness.at(t));
            let damping = self.planned_gain(t, i, true).unwrap_or_else(|| match &settings.damping {
                Some(d) => d.at(t),
                None => 2.0 * (stiffness * m).sqrt(),
            });
            let hand = sensors.hands[i];
            // Feed-forward: the planned contact force (the hand pushes with it) and the hand's
            // own inertia along the planned path; feedback: the spring-damper.
            let (e, de) = (target - hand.position, velocity - hand.velocity);
            let own_law = settings.contact_normal_ratio < 1.0 || settings.contact_preload > 0.0;
            let force = if now.in_contact[i] && planned_stiffness.is_none() && own_law {
                // The executor's own law on a held contact: the planned force and the squeeze
                // along the inward normal (the planned one, carried with the planned pose);
                // across the surface the share of the stiffness, critically damped.
                let q = now.object_frame_positions[i];
                let n = object.shape.spline().boundary(q.z.atan2(q.x)).normal.rotated(now.pose.phi);
                let (en, den) = (n.scale(e.dot(n)), n.scale(de.dot(n)));
                let kn = stiffness * settings.contact_normal_ratio;
                let dn = if settings.contact_normal_ratio < 1.0 { 2.0 * (kn * m).sqrt() } else { damping };
                // The hand's share of the object's wrench where it holds; the plan's force and
                // the squeeze otherwise.
                held.unwrap_or_else(|| now.forces[i] - n.scale(squeeze_of(settings, &now)))
                    + acceleration * m
                    + (e - en) * stiffness
                    + en * kn
                    + (de - den) * damping
                    + den * dn
            } else {
                let feedforward = if now.in_contact[i] { held.unwrap_or(now.forces[i]) } else { Vec2::default() };
                feedforward + acceleration * m + e * stiffness + de * damping
            };
            // The wrist turns the hand with the planned object (from the start's orientation).
            let (w, inertia) = (settings.wrist_frequency, settings.hand_inertia);
            let angle_error = wrap_angle(now.pose.phi - self.first.pose.phi - hand.angle);
            let torque = inertia * w * w * angle_error + 2.0 * inertia * w * (now.velocity.phi - hand.angular_velocity);
            commands.push(HandCommand { force, torque });
        }
        Ok(commands)
    }
}
