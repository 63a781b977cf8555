//! What both backends share: the world's interface, its set-up, the simulated partner, errors.

use dcm_core::model::{Partner, PartnerParams};
use dcm_core::rng::SplitMix64;
use dcm_core::{Object, Pose, State, Twist, Vec2};

/// Why a simulation cannot run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The plan is empty or broken.
    #[error("plan: {0}")]
    Plan(String),
    /// The plan was made for another object.
    #[error("the plan is for object `{plan}`, the simulation has `{object}`")]
    OtherObject {
        /// The plan's object.
        plan: String,
        /// The simulation's.
        object: String,
    },
    /// The robot's controller could not command the hands (its own error, in words).
    #[error("controller: {0}")]
    Controller(String),
    /// A setting out of range.
    #[error("{field}: {problem}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

/// Which rapier backend simulates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Backend {
    /// rapier2d: the plane of motion.
    #[default]
    TwoD,
    /// rapier3d: the object extruded, out-of-plane motion locked.
    ThreeD,
}

impl Backend {
    /// Both, for suites that run in each.
    pub const ALL: [Backend; 2] = [Backend::TwoD, Backend::ThreeD];

    /// `2d` or `3d`.
    pub fn name(self) -> &'static str {
        match self {
            Backend::TwoD => "2d",
            Backend::ThreeD => "3d",
        }
    }

    /// A world of `setup` in this backend.
    pub fn world(self, setup: &WorldSetup) -> Result<Box<dyn ObjectWorld>, SimError> {
        Ok(match self {
            Backend::TwoD => Box::new(crate::d2::World::new(setup)?),
            Backend::ThreeD => Box::new(crate::d3::World::new(setup)?),
        })
    }
}

impl std::str::FromStr for Backend {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "2d" => Ok(Backend::TwoD),
            "3d" => Ok(Backend::ThreeD),
            other => Err(SimError::Setting { field: "backend", problem: format!("`{other}` is not `2d` or `3d`") }),
        }
    }
}

/// A force on the object: where it acts and its components, both in the object frame (from
/// the centre of mass), so that the force turns with the object as a hand's contact force does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyForce {
    /// Point of application in the object frame (m).
    pub point: Vec2,
    /// Force in the object frame (N).
    pub force: Vec2,
}

/// A simulated world, as playback and execution see it, whichever the backend.
pub trait ObjectWorld {
    /// Simulated time (s).
    fn time(&self) -> f64;
    /// The object's pose (φ unwrapped: it counts whole turns).
    fn pose(&self) -> Pose;
    /// The object's velocity.
    fn velocity(&self) -> Twist;
    /// Number of hands.
    fn hand_count(&self) -> usize;
    /// Hand `i`'s state.
    fn hand(&self, i: usize) -> HandState;
    /// One step with `forces` on the object and `hand_commands` on the hands held constant
    /// over it, the partner's wrench from the state at the start of the step. Returns per hand
    /// the contact force it exerted on the object over the step (world frame, from the
    /// solver's contact impulses).
    fn step(&mut self, forces: &[BodyForce], hand_commands: &[HandCommand]) -> Vec<Vec2>;
}

/// A hand's state, world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HandState {
    /// Centre (m).
    pub position: Vec2,
    /// Velocity (m/s).
    pub velocity: Vec2,
    /// Angle (rad, unwrapped).
    pub angle: f64,
    /// Angular velocity (rad/s).
    pub angular_velocity: f64,
}

/// What a hand's controller commands for one step, world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HandCommand {
    /// Force on the hand (N).
    pub force: Vec2,
    /// Torque on the hand (N·m).
    pub torque: f64,
}

/// A hand: a ball driven by an impedance controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandSetup {
    /// Centre at the start (world frame).
    pub start: Vec2,
    /// Radius (m).
    pub radius: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Moment of inertia about the out-of-plane axis (kg·m²): the hand and the wrist turning it.
    pub inertia: f64,
}

/// Everything a world is built from.
#[derive(Clone, Debug)]
pub struct WorldSetup {
    /// The task's object.
    pub object: Object,
    /// Gravity (m/s², along −z).
    pub gravity: f64,
    /// The object's state at `start_time`.
    pub start: State,
    /// Time at the start (s).
    pub start_time: f64,
    /// Step (s).
    pub step: f64,
    /// The simulated partner, if any.
    pub partner: Option<SimPartner>,
    /// Hands (none for playback: no colliders then).
    pub hands: Vec<HandSetup>,
    /// Extrusion depth in 3D (m).
    pub depth: f64,
}

impl WorldSetup {
    /// Checks every number that a rapier world would take silently.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field, problem: String| Err(SimError::Setting { field, problem });
        if !(self.step > 0.0 && self.step <= 0.1) {
            return bad("step", format!("must be in (0, 0.1] s, got {}", self.step));
        }
        if !self.gravity.is_finite() {
            return bad("gravity", format!("must be finite, got {}", self.gravity));
        }
        if !(self.start.pose.is_finite() && self.start.velocity.is_finite() && self.start_time.is_finite()) {
            return bad("start", "pose, velocity and time must be finite".into());
        }
        if !(self.depth > 0.0 && self.depth.is_finite()) {
            return bad("depth", format!("must be positive, got {}", self.depth));
        }
        for h in &self.hands {
            let positive = |v: f64| v > 0.0 && v.is_finite();
            if !(positive(h.radius) && positive(h.mass) && positive(h.inertia) && h.start.is_finite()) {
                return bad(
                    "hands",
                    format!("radius, mass and inertia must be positive and the start finite, got {h:?}"),
                );
            }
        }
        if let Some(p) = &self.partner {
            p.validate()?;
        }
        Ok(())
    }
}

/// Samples of the planner's surface the collider is built from.
const OUTLINE_SAMPLES: usize = 256;

/// The largest distance (m) the collider may leave between itself and the planner's surface:
/// a tenth of a millimetre, a two-hundredth of the hands' 2 cm radius. A polar spline through
/// a convex outline wiggles inwards near its corners by less (measured: at most 21 µm on
/// rectangles of eight proportions and rounded 3- to 8-gons, docs/sim.md); a concave outline
/// leaves centimetres.
pub const MAX_COLLIDER_DEVIATION: f64 = 1e-4;

/// The collider the hands touch: the convex hull of the planner's polar spline sampled, and how
/// far (m) the spline lies inside it at most.
#[derive(Clone, Debug, PartialEq)]
pub struct ColliderOutline {
    /// The hull's vertices, counter-clockwise (object frame).
    pub outline: Vec<Vec2>,
    /// The largest distance of a sample of the spline from the hull's boundary (m): where the
    /// hands touch the collider and the plan has them on the spline, at most this apart.
    pub deviation: f64,
}

/// The collider of `object`: the convex hull of its spline's samples, refused when the spline
/// lies more than [`MAX_COLLIDER_DEVIATION`] inside it (a concave object, which the hands
/// would touch where the plan has no surface).
pub fn convex_outline(object: &Object) -> Result<ColliderOutline, SimError> {
    let samples = object.shape.spline().sample(OUTLINE_SAMPLES);
    let points: Vec<rapier2d_f64::math::Vector> =
        samples.iter().map(|p| rapier2d_f64::math::Vector::new(p.x, p.z)).collect();
    let hull: Vec<Vec2> =
        rapier2d_f64::parry::transformation::convex_hull_idx(&points).into_iter().map(|i| samples[i]).collect();
    if hull.len() < 3 {
        return Err(SimError::Setting { field: "object", problem: "its outline has no area".into() });
    }
    let deviation = samples.iter().map(|&p| distance_to_outline(&hull, p)).fold(0.0, f64::max);
    if deviation > MAX_COLLIDER_DEVIATION {
        return Err(SimError::Setting {
            field: "object",
            problem: format!(
                "execution with contacts needs a convex object: this one's surface lies up to {:.1} mm inside its convex hull",
                deviation * 1e3
            ),
        });
    }
    Ok(ColliderOutline { outline: hull, deviation })
}

/// The distance from `p` to the closed polygon `outline`'s boundary.
fn distance_to_outline(outline: &[Vec2], p: Vec2) -> f64 {
    let n = outline.len();
    (0..n)
        .map(|i| {
            let (a, b) = (outline[i], outline[(i + 1) % n]);
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.dot(ab).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
            (p - (a + ab * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// An angle difference brought into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f64::consts::PI { w + t } else { w }
}

/// Noise on the partner's wrench: Gaussian, held for `hold` seconds at a time (a human's force
/// wanders at a few hertz, not at the step rate), from a seeded generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartnerNoise {
    /// Standard deviation of each force component (N).
    pub force_std: f64,
    /// Standard deviation of the torque (N·m).
    pub torque_std: f64,
    /// How long one sample is held (s).
    pub hold: f64,
    /// Seed.
    pub seed: u64,
}

/// The simulated partner: SPEC §1's spring-damper towards its own goal, with its parameters
/// switched at given times (the non-stationary partner) and optional noise.
#[derive(Clone, Debug, PartialEq)]
pub struct SimPartner {
    /// Parameters and their switches.
    pub partner: Partner,
    /// Noise, if any.
    pub noise: Option<PartnerNoise>,
    rng: SplitMix64,
    held: [f64; 3],
    held_until: f64,
}

impl SimPartner {
    /// A partner with these parameters and switches, without noise.
    pub fn new(partner: Partner) -> Self {
        Self { partner, noise: None, rng: SplitMix64::new(0), held: [0.0; 3], held_until: f64::NEG_INFINITY }
    }

    /// A stationary partner.
    pub fn stationary(params: PartnerParams) -> Self {
        Self::new(Partner { initial: params, switches: Vec::new() })
    }

    /// With noise.
    pub fn with_noise(mut self, noise: PartnerNoise) -> Self {
        self.rng = SplitMix64::new(noise.seed);
        self.noise = Some(noise);
        self
    }

    fn validate(&self) -> Result<(), SimError> {
        let finite = |p: &PartnerParams| {
            p.goal.is_finite()
                && p.goal_velocity.is_finite()
                && p.stiffness.iter().chain(&p.damping).all(|v| v.is_finite() && *v >= 0.0)
        };
        let all = std::iter::once(&self.partner.initial).chain(self.partner.switches.iter().map(|(_, p)| p));
        if !all.clone().all(finite) || self.partner.switches.iter().any(|(t, _)| !t.is_finite()) {
            return Err(SimError::Setting {
                field: "partner",
                problem: "goal, gains and switch times must be finite, gains non-negative".into(),
            });
        }
        if let Some(n) = self.noise
            && !(n.force_std >= 0.0
                && n.torque_std >= 0.0
                && n.hold > 0.0
                && n.force_std.is_finite()
                && n.torque_std.is_finite())
        {
            return Err(SimError::Setting { field: "partner.noise", problem: format!("{n:?} is not a noise") });
        }
        Ok(())
    }

    /// The wrench `[f_x, f_z, τ]` at time `t` on the object in `pose` moving at `velocity`.
    pub fn wrench(&mut self, t: f64, pose: Pose, velocity: Twist) -> [f64; 3] {
        let mut w = self.partner.params_at(t).wrench(pose.to_array(), velocity.to_array());
        if let Some(n) = self.noise {
            if t >= self.held_until {
                let (a, b) = (gaussian(&mut self.rng), gaussian(&mut self.rng));
                self.held = [n.force_std * a, n.force_std * b, n.torque_std * gaussian(&mut self.rng)];
                self.held_until = t + n.hold;
            }
            for (wi, hi) in w.iter_mut().zip(self.held) {
                *wi += hi;
            }
        }
        w
    }
}

/// A standard normal sample ([`SplitMix64::gaussian`]).
pub(crate) fn gaussian(rng: &mut SplitMix64) -> f64 {
    rng.gaussian()
}
