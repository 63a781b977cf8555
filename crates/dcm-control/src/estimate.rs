//! Online estimation of the partner's intention (docs/estimate.md).
//!
//! The partner acts on the object as a spring-damper towards their own goal, per degree of
//! freedom: `λ = K (y* − y) − D ẏ` (SPEC §1, ẏ* = 0). The robot is told none of it. It measures
//! the object's pose and velocity and its own hands' contact forces, and the object's dynamics
//! leave the partner's wrench as what the hands and gravity do not explain:
//! `λ = M ÿ + M g − h`. Written about a reference pose `y_ref`, the model is linear in
//! `θ = (b, K, D)` with `b = K (y* − y_ref)`, the partner's force with the object at rest at
//! `y_ref`:
//!
//! ```text
//! λ = b − K (y − y_ref) − D ẏ
//! ```
//!
//! Each degree of freedom has a Kalman filter over its θ (adskalman, on our nalgebra); the
//! parameters walk at random (the filter's process noise: forgetting). The goal is
//! `y* = y_ref + b / K`, its uncertainty from θ's covariance. What the data identify is read off
//! the covariance: with the object at rest only `b − K (y − y_ref)` is seen, and K stays as
//! uncertain as it was; a follower (K ≈ 0) reveals no goal at all.
//!
//! A change of mind is a change point in θ. It shows in the filter's innovations, normalised
//! by their predicted deviation: a two-sided CUSUM on them (Page's test) raises it, and so does
//! a burst of samples far outside their predicted spread. On a change, that degree of freedom's
//! filter forgets: `y_ref` moves to the object's pose, `b` starts afresh and K and D are
//! loosened, so that the estimate re-converges within a few tenths of a second.
//!
//! Why the change detection is written here rather than taken from the `changepoint` crate
//! (Bayesian online change-point detection): measured on 20 000 samples of N(0, 1) (200 s at
//! 100 Hz), its `Bocpd` keeps every run length's statistics (0.15 ms a step at the end, growing
//! with the run, and its probabilities overflowed to `inf` after a shift), and its
//! `BocpdTruncated` cut the long run's hypothesis, putting 85 % of the run length's mass on one
//! step throughout a stationary stretch, so that it cannot tell a change from none. It would
//! also bring a second nalgebra (0.34) with ndarray and rayon. Page's CUSUM costs two
//! additions a sample and has a known false-alarm rate.

use adskalman::{CovarianceUpdateMethod, ObservationModel, StateAndCovariance, TransitionModelLinearNoControl};
use dcm_core::{Object, PartnerParams, Pose, State, Twist};
use nalgebra::{Matrix1, Matrix1x3, Matrix3, Matrix3x1, Vector1, Vector3};
use serde::Serialize;

/// The degrees of freedom, in the order of every per-DoF array.
pub const DOFS: [&str; 3] = ["x", "z", "phi"];

/// How the estimator runs. Per-DoF arrays are `[x, z, φ]` in N, m, rad (N·m for torques).
/// Read from JSON (or a Python dict), the fields left out are the defaults' and an unknown one
/// is refused.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSettings {
    /// The samples' expected interval (s): the control period.
    pub period: f64,
    /// A gap between samples longer than this (s) restarts the differencing: the object's
    /// acceleration over it is not known well enough.
    pub max_gap: f64,
    /// The prior's deviation of `b` (N, N, N·m), at the start and after a change.
    pub force_std: [f64; 3],
    /// The prior's stiffness (mean 0) deviation (N/m, N/m, N·m/rad).
    pub stiffness_std: [f64; 3],
    /// The prior's damping (mean 0) deviation (N·s/m, N·s/m, N·m·s/rad).
    pub damping_std: [f64; 3],
    /// How fast the parameters may drift: the random walk's deviation per √s of `b`, K and D
    /// (the filter's forgetting).
    pub drift: [[f64; 3]; 3],
    /// The partner's wrench's deviation per sample the filter starts from (N, N, N·m); it is
    /// then learnt from the innovations ([`EstimatorSettings::noise_adaptation`]).
    pub noise_std: [f64; 3],
    /// How much of the measured pose's difference from the pose predicted along the measured
    /// velocity is taken each sample, in (0, 1]: 1 takes the raw pose (docs/estimate.md).
    pub pose_smoothing: f64,
    /// The least deviation the noise may be learnt down to (N, N, N·m).
    pub noise_floor: [f64; 3],
    /// The learning rate of the noise (per sample).
    pub noise_adaptation: f64,
    /// No change is raised in the first this many seconds (the filter and its noise settle).
    pub warm_up: f64,
    /// The CUSUM's reference, in deviations: it accumulates the normalised innovation's
    /// excess over this (a change of 2 × this many deviations is the one it is tuned for).
    pub cusum_drift: f64,
    /// The CUSUM's threshold: a change is raised when either side's sum passes it.
    pub cusum_threshold: f64,
    /// A sample whose normalised innovation is beyond this many deviations is an outlier: not
    /// used (a force spike) …
    pub outlier_gate: f64,
    /// … unless this many come in a row on the same side: then the partner changed (a jump).
    pub outlier_burst: usize,
    /// A partner's wrench beyond this (N, N, N·m) is not a person's: the sample is refused.
    pub plausible_wrench: [f64; 3],
    /// On a change: how loose K and D become, as a share of their value (at least their
    /// prior's deviation times [`EstimatorSettings::change_floor`]). A change of mind is first
    /// taken for a new goal (`b` afresh, the gains nearly kept): loosening the gains as much
    /// as `b` left a rotation's goal 14° uncertain a second after its switch.
    pub change_loosening: f64,
    /// On a change within [`EstimatorSettings::relearn_within`] of the last one in the same
    /// DoF (the gains changed too: a new goal alone did not explain the data), K and D are
    /// loosened this much instead.
    pub relearn_loosening: f64,
    /// See [`EstimatorSettings::relearn_loosening`] (s).
    pub relearn_within: f64,
    /// On a change: K's and D's deviations at least this share of the prior's.
    pub change_floor: f64,
    /// The stiffness from which a partner leads a DoF (N/m, N/m, N·m/rad): at least this with
    /// confidence (two deviations) is a leader, below it with confidence a follower.
    pub leader_stiffness: [f64; 3],
    /// K counts as identified when its deviation is at most this share of it (or a quarter of
    /// the leader's stiffness, for a follower's K ≈ 0).
    pub stiffness_identified: f64,
    /// The goal counts as identified when the partner leads and its deviation is at most this
    /// (m, m, rad).
    pub goal_identified: [f64; 3],
    /// The partner's goal has moved from the one the robot plans for when an identified goal
    /// lies further than this from it (m, m, rad) plus two deviations
    /// ([`PartnerEstimate::departure`]).
    pub goal_moved: [f64; 3],
    /// The partner's pull where the object is departs from the model's when it differs by more
    /// than this (N, N, N·m) plus three deviations: a follower's change of goal, which a soft
    /// spring still shows, or a leader's not yet told from their stiffness.
    pub pull_moved: [f64; 3],
}

impl Default for EstimatorSettings {
    /// 100 Hz samples; priors wide enough for K up to 200 N/m (20 N·m/rad) and D up to 60
    /// N·s/m; a CUSUM tuned for a change of one deviation with a threshold of 12 (its false
    /// alarms on white noise: one in about 10⁵ samples a side, docs/estimate.md); a leader from
    /// 10 N/m (1 N·m/rad).
    fn default() -> Self {
        Self {
            period: 0.01,
            max_gap: 0.05,
            force_std: [30.0, 30.0, 10.0],
            stiffness_std: [150.0, 150.0, 15.0],
            damping_std: [40.0, 40.0, 4.0],
            drift: [[0.3, 0.3, 0.03], [0.5, 0.5, 0.05], [0.3, 0.3, 0.03]],
            noise_std: [1.0, 1.0, 0.3],
            pose_smoothing: 0.1,
            noise_floor: [0.05, 0.05, 0.01],
            noise_adaptation: 0.005,
            warm_up: 1.0,
            cusum_drift: 0.5,
            cusum_threshold: 12.0,
            outlier_gate: 6.0,
            outlier_burst: 3,
            plausible_wrench: [1000.0, 1000.0, 300.0],
            change_loosening: 0.1,
            relearn_loosening: 0.5,
            relearn_within: 2.0,
            change_floor: 0.02,
            leader_stiffness: [10.0, 10.0, 1.0],
            stiffness_identified: 0.2,
            goal_identified: [0.03, 0.03, 5f64.to_radians()],
            goal_moved: [0.05, 0.05, 5f64.to_radians()],
            pull_moved: [2.0, 2.0, 0.3],
        }
    }
}

/// What the estimator refuses, by name.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EstimateError {
    /// A setting or a model value out of range.
    #[error("{field}: {problem}")]
    Setting {
        /// The setting.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

impl EstimatorSettings {
    /// Refuses a setting out of range, by name.
    pub fn validate(&self) -> Result<(), EstimateError> {
        let bad =
            |field: &str, problem: String| Err(EstimateError::Setting { field: format!("estimate.{field}"), problem });
        let positive = |v: f64| v > 0.0 && v.is_finite();
        for (field, v) in [
            ("period", self.period),
            ("max_gap", self.max_gap),
            ("cusum_drift", self.cusum_drift),
            ("cusum_threshold", self.cusum_threshold),
            ("outlier_gate", self.outlier_gate),
            ("change_loosening", self.change_loosening),
            ("change_floor", self.change_floor),
            ("relearn_loosening", self.relearn_loosening),
            ("relearn_within", self.relearn_within),
            ("stiffness_identified", self.stiffness_identified),
        ] {
            if !positive(v) {
                return bad(field, format!("must be positive and finite, got {v}"));
            }
        }
        if self.max_gap < self.period {
            return bad("max_gap", format!("must be at least the period ({} s), got {}", self.period, self.max_gap));
        }
        if !(self.warm_up >= 0.0 && self.warm_up.is_finite()) {
            return bad("warm_up", format!("must be a time ≥ 0 (s), got {}", self.warm_up));
        }
        if !(self.pose_smoothing > 0.0 && self.pose_smoothing <= 1.0) {
            return bad("pose_smoothing", format!("must be in (0, 1], got {}", self.pose_smoothing));
        }
        if !(self.noise_adaptation > 0.0 && self.noise_adaptation <= 1.0) {
            return bad("noise_adaptation", format!("must be in (0, 1], got {}", self.noise_adaptation));
        }
        if self.outlier_burst == 0 {
            return bad("outlier_burst", "must be at least 1 sample".into());
        }
        let per_dof = [
            ("force_std", self.force_std),
            ("stiffness_std", self.stiffness_std),
            ("damping_std", self.damping_std),
            ("noise_std", self.noise_std),
            ("noise_floor", self.noise_floor),
            ("plausible_wrench", self.plausible_wrench),
            ("leader_stiffness", self.leader_stiffness),
            ("goal_identified", self.goal_identified),
            ("goal_moved", self.goal_moved),
            ("pull_moved", self.pull_moved),
            ("drift[0]", self.drift[0]),
            ("drift[1]", self.drift[1]),
            ("drift[2]", self.drift[2]),
        ];
        for (field, values) in per_dof {
            for (d, v) in values.iter().enumerate() {
                let drift = field.starts_with("drift");
                if !(v.is_finite() && (*v > 0.0 || (drift && *v == 0.0))) {
                    return bad(&format!("{field}.{}", DOFS[d]), format!("must be positive and finite, got {v}"));
                }
            }
        }
        Ok(())
    }
}

/// One sample of what the robot measures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PartnerSample {
    /// Time (s).
    pub t: f64,
    /// The object's measured pose and velocity.
    pub object: State,
    /// The robot's hands' wrench on the object, world frame `[f_x, f_z, τ]` about its centre of
    /// mass (N, N, N·m), the mean over the interval since the last sample (the force sensors).
    pub hands_wrench: [f64; 3],
    /// Whether a hand is making or breaking contact around this sample (the robot knows when
    /// it does): the impact's impulses and the contact point's uncertainty leave no partner's
    /// wrench to trust, and the sample only moves the differencing on.
    pub contact_switching: bool,
}

/// Why a sample was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RejectionKind {
    /// A value that is not a number (NaN or infinite).
    Invalid,
    /// Its time does not come after the last sample's.
    TimeOrder,
    /// Too long after the last sample (dropped samples): the differencing restarts.
    Gap,
    /// A partner's wrench no person exerts.
    Implausible,
    /// A hand making or breaking contact ([`PartnerSample::contact_switching`]).
    ContactSwitch,
    /// Far outside its predicted spread, alone: a spike.
    Outlier,
}

/// A sample not used, and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rejection {
    /// The sample's time (s; NaN if that was what was wrong).
    pub t: f64,
    /// What kind of problem.
    pub kind: RejectionKind,
    /// In words, naming the field.
    pub reason: String,
}

/// What raised a change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ChangeCause {
    /// The CUSUM on the normalised innovations passed its threshold.
    Cusum,
    /// Samples far outside their spread, several in a row on one side.
    Jump,
}

/// A change of the partner detected in one degree of freedom.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChangeEvent {
    /// When it was raised (s).
    pub t: f64,
    /// The degree of freedom (`x`, `z`, `phi`).
    pub dof: &'static str,
    /// What raised it.
    pub cause: ChangeCause,
    /// The estimate just before it (the filter's, about to forget).
    pub before: DofEstimate,
}

/// What became of one sample (as JSON: `{"status": "used" | "anchored" | "rejected", …}`).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum SampleOutcome {
    /// The first sample after a start or a gap: it anchors the differencing.
    Anchored,
    /// Used by the filters (per DoF: `false` where it was an outlier there).
    Used {
        /// Per DoF whether the filter took it.
        dofs: [bool; 3],
    },
    /// Not used.
    Rejected(Rejection),
}

/// The partner's role in one degree of freedom.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// K at least the leader's stiffness, with confidence: the partner pulls towards a goal.
    Leader,
    /// K below it with confidence: the partner goes along (and shows no goal).
    Follower,
    /// The data do not yet tell.
    Undetermined,
}

/// The estimate in one degree of freedom.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DofEstimate {
    /// K (N/m; N·m/rad for φ).
    pub stiffness: f64,
    /// Its deviation.
    pub stiffness_std: f64,
    /// D (N·s/m; N·m·s/rad).
    pub damping: f64,
    /// Its deviation.
    pub damping_std: f64,
    /// The partner's goal `y_ref + b / K` (m; rad), where K > 0.
    pub goal: Option<f64>,
    /// Its deviation (infinite where there is no goal).
    pub goal_std: f64,
    /// The partner's wrench were the object at rest where it now is (N; N·m): what is seen
    /// whether or not K and the goal are told apart.
    pub rest_wrench: f64,
    /// Its deviation.
    pub rest_wrench_std: f64,
    /// Leader, follower or undetermined.
    pub role: Role,
    /// Whether K is identified ([`EstimatorSettings::stiffness_identified`]).
    pub stiffness_identified: bool,
    /// Whether the goal is identified (a leader, its deviation within
    /// [`EstimatorSettings::goal_identified`]).
    pub goal_identified: bool,
    /// Why not, where either is not.
    pub unidentified: Option<String>,
    /// The wrench's noise the filter has learnt (deviation per sample).
    pub noise_std: f64,
}

/// The estimate of the partner at one time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartnerEstimate {
    /// Time of the last sample used (s).
    pub t: f64,
    /// The object's pose the estimate is at (the measured one, smoothed), `[x, z, φ]`.
    pub pose: [f64; 3],
    /// Whether the estimator is past its warm-up ([`EstimatorSettings::warm_up`]): before, it
    /// raises no change and departs from no model.
    pub warm: bool,
    /// Per degree of freedom, `[x, z, φ]`.
    pub dofs: [DofEstimate; 3],
}

impl PartnerEstimate {
    /// The partner's parameters as estimated, each value the estimate's where it is identified
    /// and `model`'s where it is not (the goal: where the partner leads and it is identified).
    pub fn params(&self, model: &PartnerParams) -> PartnerParams {
        let mut p = *model;
        let mut goal = model.goal.to_array();
        for (d, e) in self.dofs.iter().enumerate() {
            if e.stiffness_identified {
                // K and D are not negative; an estimate below zero is noise about a follower.
                p.stiffness[d] = e.stiffness.max(0.0);
                p.damping[d] = e.damping.max(0.0);
            }
            if let (true, Some(g)) = (e.goal_identified, e.goal) {
                goal[d] = g;
            }
        }
        p.goal = Pose::new(goal[0], goal[1], goal[2]);
        p.goal_velocity = Twist::default();
        p
    }
}

/// How many deviations a departure's goal move or role must clear ([`PartnerEstimate::departure`]).
pub const DEPARTURE_DEVIATIONS: f64 = 3.0;

/// How the partner departs from the robot's model of them, with confidence: what the robot
/// replans for.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Departure {
    /// In words, one per degree of freedom that departs.
    pub reasons: Vec<String>,
    /// The partner as now estimated: the estimate's gains where identified, its goal in the
    /// DoFs whose goal moved (as far as it is known: the deviation is in the reason), the
    /// model's elsewhere.
    pub partner: PartnerParams,
    /// The goal the robot heads for: the partner's in the DoFs whose goal moved, the task's
    /// elsewhere.
    pub goal: Pose,
}

impl PartnerEstimate {
    /// How the estimate departs from `model` (the partner the robot's plan is for) and the
    /// task's `goal`, if it does with confidence: a leader's goal (K identified) further than
    /// `settings.goal_moved` plus three deviations from the model's; elsewhere the partner's
    /// pull where the object is further than `settings.pull_moved` plus three deviations from
    /// the model's (the partner's goal then set where a spring of the estimated K, or the
    /// model's, pulls so; the task's goal kept); or a role the model's gains contradict by three
    /// deviations (a leader the model takes for a follower, or the other way round).
    pub fn departure(&self, model: &PartnerParams, goal: Pose, settings: &EstimatorSettings) -> Option<Departure> {
        // Before its warm-up the estimate is mostly its prior (measured: a pull of 0 ± 10 N·m
        // at the first sample, against the model's 43, replanned for).
        if !self.warm {
            return None;
        }
        let mut reasons = Vec::new();
        let (mut partner_goal, mut task_goal) = (model.goal.to_array(), goal.to_array());
        for (d, e) in self.dofs.iter().enumerate() {
            let (name, lead) = (DOFS[d], settings.leader_stiffness[d]);
            let unit = |v: f64| if d == 2 { format!("{:.1}°", v.to_degrees()) } else { format!("{:.3} m", v) };
            // A leader's goal that has moved by far more than its deviation is replanned for
            // before it is identified to `goal_identified`: waiting for that took 0.38 s on a
            // switch of 205°, while the partner turned the held object out of the hands' grasp.
            // Its K must be identified: the goal's deviation is K's carried through y* = y_ref +
            // b / K to first order, which a K known to ±50 % does not bear (measured: a goal
            // 17 cm off claimed to ±3.6 cm, 80 ms into a run).
            // Its deviation at most twice `goal_identified`: a replan for a goal known to ±30°
            // was followed by two more as it was refined, each from a moving object.
            let leads = e.role == Role::Leader && e.stiffness_identified;
            if let (true, Some(g)) = (leads && e.goal_std <= 2.0 * settings.goal_identified[d], e.goal) {
                let moved = (g - partner_goal[d]).abs();
                if moved > settings.goal_moved[d] + DEPARTURE_DEVIATIONS * e.goal_std {
                    reasons.push(format!(
                        "the partner's goal in {name} is {} ± {}, not {}",
                        unit(g),
                        unit(e.goal_std),
                        unit(partner_goal[d])
                    ));
                    partner_goal[d] = g;
                    task_goal[d] = g;
                }
            }
            let modelled = model.stiffness[d];
            // The pull where the object is: seen whether or not K is told from the goal.
            let y = self.pose[d];
            let modelled_pull = modelled * (model.goal.to_array()[d] - y);
            let k_used = if e.stiffness_identified { e.stiffness } else { modelled };
            // Not for a leader whose K is identified: their goal says it (and its pull moves
            // with every pose the goal's test lets pass).
            if !leads
                && partner_goal[d] == model.goal.to_array()[d]
                && k_used > 1e-6
                && (e.rest_wrench - modelled_pull).abs()
                    > settings.pull_moved[d] + DEPARTURE_DEVIATIONS * e.rest_wrench_std
            {
                let force = if d == 2 { "N·m" } else { "N" };
                reasons.push(format!(
                    "the partner pulls {:.2} ± {:.2} {force} in {name} where the object is, modelled as {modelled_pull:.2}",
                    e.rest_wrench, e.rest_wrench_std
                ));
                // The spring that pulls so from here; the task's goal stays (a leader's moves
                // once it is told from their stiffness).
                partner_goal[d] = y + e.rest_wrench / k_used;
            }
            // A role is contradicted only with the stricter confidence of a replan.
            let (k, k_std) = (e.stiffness, e.stiffness_std);
            let role = if k - DEPARTURE_DEVIATIONS * k_std >= lead {
                Role::Leader
            } else if k + DEPARTURE_DEVIATIONS * k_std < lead {
                Role::Follower
            } else {
                Role::Undetermined
            };
            match role {
                Role::Leader if modelled < lead => reasons.push(format!(
                    "the partner leads in {name} (K = {:.1} ± {:.1}), modelled as a follower (K = {modelled})",
                    e.stiffness, e.stiffness_std
                )),
                Role::Follower if modelled >= lead => reasons.push(format!(
                    "the partner follows in {name} (K = {:.1} ± {:.1}), modelled as a leader (K = {modelled})",
                    e.stiffness, e.stiffness_std
                )),
                _ => {}
            }
        }
        if reasons.is_empty() {
            return None;
        }
        let mut partner = self.params(model);
        partner.goal = Pose::new(partner_goal[0], partner_goal[1], partner_goal[2]);
        // Where K was not identified, the model's K pulls towards the goal set from the pull.
        for (d, e) in self.dofs.iter().enumerate() {
            if !e.stiffness_identified {
                partner.stiffness[d] = model.stiffness[d];
            }
        }
        Some(Departure { reasons, partner, goal: Pose::new(task_goal[0], task_goal[1], task_goal[2]) })
    }
}

/// Counts over a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct EstimatorStats {
    /// Samples given.
    pub samples: usize,
    /// Samples the filters used (in at least one DoF).
    pub used: usize,
    /// Samples refused, by kind: invalid, out of time order, after a gap, implausible; and
    /// outliers (per DoF, a sample may be one in one DoF and used in another).
    pub invalid: usize,
    /// Out of time order.
    pub time_order: usize,
    /// After a gap.
    pub gaps: usize,
    /// Implausible.
    pub implausible: usize,
    /// Around a hand's contact switch.
    pub contact_switches: usize,
    /// Outliers (DoF samples).
    pub outliers: usize,
    /// Changes raised.
    pub changes: usize,
}

/// The transition of a DoF's filter over one interval: θ walks at random.
struct Drift {
    f: Matrix3<f64>,
    q: Matrix3<f64>,
}

impl TransitionModelLinearNoControl<f64, nalgebra::U3> for Drift {
    fn F(&self) -> &Matrix3<f64> {
        &self.f
    }
    fn FT(&self) -> &Matrix3<f64> {
        &self.f
    }
    fn Q(&self) -> &Matrix3<f64> {
        &self.q
    }
}

/// One sample's observation of a DoF's θ: `λ = [1, −(y − y_ref), −ẏ] θ`.
struct Observation {
    h: Matrix1x3<f64>,
    ht: Matrix3x1<f64>,
    r: Matrix1<f64>,
}

impl ObservationModel<f64, nalgebra::U3, nalgebra::U1> for Observation {
    fn H(&self) -> &Matrix1x3<f64> {
        &self.h
    }
    fn HT(&self) -> &Matrix3x1<f64> {
        &self.ht
    }
    fn R(&self) -> &Matrix1<f64> {
        &self.r
    }
}

/// One DoF's filter and its change detector.
#[derive(Clone, Debug)]
struct DofFilter {
    /// θ = (b, K, D) and its covariance.
    theta: Vector3<f64>,
    cov: Matrix3<f64>,
    /// The reference pose `b` is about.
    reference: f64,
    /// The learnt noise variance, and how many samples taught it.
    noise: f64,
    noise_samples: usize,
    /// The CUSUM's two sides.
    cusum: (f64, f64),
    /// Outliers in a row, and on which side.
    burst: (usize, f64),
    /// When the last change was raised (s).
    last_change: f64,
    /// K and D, with their variances, at the last sample the detector had no doubt about (both
    /// CUSUM sides below their drift, the innovation within three deviations): what a change
    /// restarts from. The samples of a change before it is raised pull K and D along with `b`
    /// (one sample of a 30° switch took a 3 N·m/rad K to 0.9).
    settled: Option<[f64; 4]>,
}

/// The partner's intention estimator: a filter per DoF over its (b, K, D), change detection on
/// the innovations, the estimate with what is identified (see the module's docs).
#[derive(Clone, Debug)]
pub struct PartnerEstimator {
    settings: EstimatorSettings,
    /// The model's mass, inertia and weight: `M` and `M g` per DoF.
    inertia: [f64; 3],
    weight: [f64; 3],
    filters: [DofFilter; 3],
    /// The last sample differencing starts from.
    anchor: Option<PartnerSample>,
    /// The smoothed pose at the anchor.
    smoothed: [f64; 3],
    /// The last time given (s) whatever came of it, and when the estimator started.
    last_t: Option<f64>,
    started: Option<f64>,
    estimate_t: f64,
    stats: EstimatorStats,
    changes: Vec<ChangeEvent>,
    rejections: Vec<Rejection>,
}

/// At most this many rejections are kept with their reasons (all are counted).
const KEPT_REJECTIONS: usize = 100;

impl PartnerEstimator {
    /// An estimator for a partner holding `object` (the robot's model of it) under `gravity`
    /// (m/s², ≥ 0).
    pub fn new(object: &Object, gravity: f64, settings: EstimatorSettings) -> Result<Self, EstimateError> {
        settings.validate()?;
        let model = |field: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(v)
            } else {
                Err(EstimateError::Setting {
                    field: field.into(),
                    problem: format!("the estimator's model needs a positive finite value, got {v}"),
                })
            }
        };
        let mass = model("object.mass", object.mass)?;
        let inertia = model("object.inertia", object.inertia)?;
        if !(gravity >= 0.0 && gravity.is_finite()) {
            return Err(EstimateError::Setting {
                field: "gravity".into(),
                problem: format!("must be finite and ≥ 0 (m/s²), got {gravity}"),
            });
        }
        let filters = std::array::from_fn(|d| DofFilter {
            theta: Vector3::zeros(),
            cov: Matrix3::from_diagonal(&Vector3::new(
                settings.force_std[d].powi(2),
                settings.stiffness_std[d].powi(2),
                settings.damping_std[d].powi(2),
            )),
            reference: 0.0,
            noise: settings.noise_std[d].powi(2),
            noise_samples: 0,
            cusum: (0.0, 0.0),
            burst: (0, 0.0),
            last_change: f64::NEG_INFINITY,
            settled: None,
        });
        Ok(Self {
            settings,
            inertia: [mass, mass, inertia],
            weight: [0.0, mass * gravity, 0.0],
            filters,
            anchor: None,
            smoothed: [0.0; 3],
            last_t: None,
            started: None,
            estimate_t: f64::NAN,
            stats: EstimatorStats::default(),
            changes: Vec::new(),
            rejections: Vec::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// Takes one sample: checks it, and where it is sound updates the filters and looks for a
    /// change. A sample that is not sound is rejected with its reason and changes nothing (and
    /// the next sound one only anchors the differencing again).
    pub fn update(&mut self, sample: &PartnerSample) -> (SampleOutcome, Vec<ChangeEvent>) {
        self.stats.samples += 1;
        if let Some(reason) = invalid(sample) {
            self.stats.invalid += 1;
            self.anchor = None;
            return (self.reject(sample.t, RejectionKind::Invalid, reason), Vec::new());
        }
        if let Some(last) = self.last_t
            && sample.t <= last
        {
            self.stats.time_order += 1;
            let reason = format!("t: {} s does not come after the last sample's {last} s", sample.t);
            return (self.reject(sample.t, RejectionKind::TimeOrder, reason), Vec::new());
        }
        self.last_t = Some(sample.t);
        let started = *self.started.get_or_insert(sample.t);
        let Some(anchor) = self.anchor.replace(*sample) else {
            self.smoothed = sample.object.pose.to_array();
            if self.stats.used == 0 {
                for (d, f) in self.filters.iter_mut().enumerate() {
                    f.reference = sample.object.pose.to_array()[d];
                }
            }
            return (SampleOutcome::Anchored, Vec::new());
        };
        let dt = sample.t - anchor.t;
        if dt > self.settings.max_gap {
            self.stats.gaps += 1;
            let reason = format!(
                "t: {dt:.3} s since the last sample, more than max_gap {} s (dropped samples): the differencing restarts here",
                self.settings.max_gap
            );
            return (self.reject(sample.t, RejectionKind::Gap, reason), Vec::new());
        }
        let (v0, v1) = (anchor.object.velocity.to_array(), sample.object.velocity.to_array());
        if sample.contact_switching || anchor.contact_switching {
            self.stats.contact_switches += 1;
            self.smoothed = sample.object.pose.to_array();
            let reason = "contact_switching: a hand is making or breaking contact".to_string();
            return (self.reject(sample.t, RejectionKind::ContactSwitch, reason), Vec::new());
        }
        // The pose the regression sees: the measured one smoothed along the measured velocity.
        // The raw pose's noise would pass for motion: held still for minutes, its millimetre
        // told the filter K ≈ 0 with confidence (the regression diluted towards zero).
        let y0 = self.smoothed;
        let alpha = self.settings.pose_smoothing;
        let y1: [f64; 3] = std::array::from_fn(|d| {
            let predicted = y0[d] + 0.5 * (v0[d] + v1[d]) * dt;
            predicted + alpha * (sample.object.pose.to_array()[d] - predicted)
        });
        let wrench: [f64; 3] =
            std::array::from_fn(|d| self.inertia[d] * (v1[d] - v0[d]) / dt + self.weight[d] - sample.hands_wrench[d]);
        if let Some(d) = (0..3).find(|&d| wrench[d].abs() > self.settings.plausible_wrench[d]) {
            self.stats.implausible += 1;
            let reason = format!(
                "hands_wrench.{}: leaves the partner {:.1} (beyond the plausible {}): a sensor fault",
                DOFS[d], wrench[d], self.settings.plausible_wrench[d]
            );
            return (self.reject(sample.t, RejectionKind::Implausible, reason), Vec::new());
        }
        self.smoothed = y1;
        let warm = sample.t - started >= self.settings.warm_up;
        let mut used = [false; 3];
        let mut changes = Vec::new();
        for d in 0..3 {
            let (y, v) = (0.5 * (y0[d] + y1[d]), 0.5 * (v0[d] + v1[d]));
            match self.step_dof(d, DofSample { t: sample.t, dt, y, v, wrench: wrench[d] }, warm) {
                Step::Used => used[d] = true,
                Step::Outlier => self.stats.outliers += 1,
                Step::Changed(cause, before) => {
                    used[d] = true;
                    changes.push(ChangeEvent { t: sample.t, dof: DOFS[d], cause, before });
                }
            }
        }
        self.estimate_t = sample.t;
        if used.iter().any(|u| *u) {
            self.stats.used += 1;
        }
        self.stats.changes += changes.len();
        self.changes.extend(changes.iter().cloned());
        (SampleOutcome::Used { dofs: used }, changes)
    }

    /// One DoF's predict, gate, update and change test.
    fn step_dof(&mut self, d: usize, at: DofSample, warm: bool) -> Step {
        let DofSample { t, dt, y, v, wrench } = at;
        let s = &self.settings;
        let drift = s.drift.map(|row| row[d]);
        let (gate, burst, cusum_drift, cusum_threshold) =
            (s.outlier_gate, s.outlier_burst, s.cusum_drift, s.cusum_threshold);
        let (adaptation, floor) = (s.noise_adaptation, s.noise_floor[d].powi(2));
        let transition = Drift {
            f: Matrix3::identity(),
            q: Matrix3::from_diagonal(&Vector3::new(drift[0].powi(2), drift[1].powi(2), drift[2].powi(2))) * dt,
        };
        let f = &self.filters[d];
        let prior = transition.predict(&StateAndCovariance::new(f.theta, f.cov));
        let h = Matrix1x3::new(1.0, -(y - f.reference), -v);
        let spread = (h * prior.covariance() * h.transpose())[(0, 0)];
        let innovation = wrench - (h * prior.state())[(0, 0)];
        let normalised = innovation / (spread + f.noise).sqrt();
        let mut changed = None;
        if warm && normalised.abs() > gate {
            let f = &mut self.filters[d];
            let side = normalised.signum();
            f.burst = if f.burst.1 == side { (f.burst.0 + 1, side) } else { (1, side) };
            if f.burst.0 < burst {
                // A spike: time passes for the filter, the sample is not used.
                (f.theta, f.cov) = (*prior.state(), *prior.covariance());
                return Step::Outlier;
            }
            changed = Some(ChangeCause::Jump);
        } else {
            self.filters[d].burst = (0, 0.0);
        }
        let mut prior = prior;
        if changed.is_none() && warm {
            let f = &mut self.filters[d];
            f.cusum =
                ((f.cusum.0 + normalised - cusum_drift).max(0.0), (f.cusum.1 - normalised - cusum_drift).max(0.0));
            if f.cusum.0.max(f.cusum.1) > cusum_threshold {
                changed = Some(ChangeCause::Cusum);
            }
        }
        let before = changed.map(|_| self.dof_estimate(d, y, v));
        if changed.is_some() {
            prior = self.forget(d, t, y, prior);
        }
        let f = &mut self.filters[d];
        // The noise is learnt from innovations that look like noise, once the filter's own
        // uncertainty no longer dominates them (before, e² − spread is mostly the parameters'
        // error, and learnt from the first samples it put the noise at its floor).
        if changed.is_none() && normalised.abs() < 3.0 && spread < f.noise {
            f.noise_samples += 1;
            f.noise = (f.noise + adaptation * (innovation * innovation - spread - f.noise)).max(floor);
        }
        let h = Matrix1x3::new(1.0, -(y - f.reference), -v);
        let observation = Observation { h, ht: h.transpose(), r: Matrix1::new(f.noise) };
        match observation.update(&prior, &Vector1::new(wrench), CovarianceUpdateMethod::JosephForm) {
            Ok(posterior) => {
                f.theta = *posterior.state();
                f.cov = posterior.covariance().symmetric_part();
                // K and D are not negative. Where K is not yet told from the goal, a change of
                // mind fits as well by a K below zero (a 30° switch of a 3 N·m/rad partner, half
                // a radian from y_ref, took K to −1.3 in five samples, and no change was
                // raised); held at zero, the innovations it leaves raise the change. Not in the
                // warm-up: from the prior's K = 0, the estimate converges through negative values.
                // The estimate is projected onto K ≥ 0 (then D ≥ 0) weighted by its covariance, so
                // that b moves with K as they are correlated (Simon and Chia's estimate
                // projection); K alone set to zero left the innovations biased and raised false
                // changes.
                if warm {
                    for i in [1, 2] {
                        if f.theta[i] < 0.0 && f.cov[(i, i)] > 0.0 {
                            let column = f.cov.column(i).into_owned();
                            f.theta -= column * (f.theta[i] / f.cov[(i, i)]);
                            f.theta[i] = 0.0;
                        }
                    }
                }
            }
            // Not positive definite (it cannot be, R > 0): the prior stands.
            Err(_) => (f.theta, f.cov) = (*prior.state(), *prior.covariance()),
        }
        if changed.is_none() && f.cusum.0.max(f.cusum.1) < cusum_drift && normalised.abs() < 3.0 {
            f.settled = Some([f.theta[1], f.theta[2], f.cov[(1, 1)], f.cov[(2, 2)]]);
        }
        match (changed, before) {
            (Some(cause), Some(before)) => Step::Changed(cause, before),
            _ => Step::Used,
        }
    }

    /// A change in DoF `d` at pose `y`: `b` is taken about `y` and starts afresh, K and D are
    /// loosened, the detectors restart.
    fn forget(
        &mut self,
        d: usize,
        t: f64,
        y: f64,
        prior: StateAndCovariance<f64, nalgebra::U3>,
    ) -> StateAndCovariance<f64, nalgebra::U3> {
        let s = &self.settings;
        let f = &mut self.filters[d];
        let shift = y - f.reference;
        let mut theta = *prior.state();
        theta[0] -= theta[1] * shift;
        f.reference = y;
        let share = if t - f.last_change <= s.relearn_within { s.relearn_loosening } else { s.change_loosening };
        f.last_change = t;
        let loose = |value: f64, variance: f64, prior_std: f64| {
            variance.max((share * value).powi(2)).max((s.change_floor * prior_std).powi(2))
        };
        let cov = prior.covariance();
        let [k, damping, k_var, d_var] = f.settled.unwrap_or([theta[1], theta[2], cov[(1, 1)], cov[(2, 2)]]);
        (theta[1], theta[2]) = (k, damping);
        let cov = Matrix3::from_diagonal(&Vector3::new(
            s.force_std[d].powi(2),
            loose(k, k_var, s.stiffness_std[d]),
            loose(damping, d_var, s.damping_std[d]),
        ));
        f.cusum = (0.0, 0.0);
        f.burst = (0, 0.0);
        StateAndCovariance::new(theta, cov)
    }

    /// The estimate of DoF `d` with the object at `y` (moving at `v`).
    fn dof_estimate(&self, d: usize, y: f64, _v: f64) -> DofEstimate {
        let s = &self.settings;
        let f = &self.filters[d];
        let (b, k, damping) = (f.theta[0], f.theta[1], f.theta[2]);
        let (k_std, d_std) = (f.cov[(1, 1)].max(0.0).sqrt(), f.cov[(2, 2)].max(0.0).sqrt());
        let lead = s.leader_stiffness[d];
        let role = if k - 2.0 * k_std >= lead {
            Role::Leader
        } else if k + 2.0 * k_std < lead {
            Role::Follower
        } else {
            Role::Undetermined
        };
        let (goal, goal_std) = if k > 0.0 {
            // y* = y_ref + b / K; its deviation to first order in (b, K).
            let j = Vector3::new(1.0 / k, -b / (k * k), 0.0);
            (Some(f.reference + b / k), (j.transpose() * f.cov * j)[(0, 0)].max(0.0).sqrt())
        } else {
            (None, f64::INFINITY)
        };
        let stiffness_identified = k_std <= (s.stiffness_identified * k.abs()).max(0.25 * lead);
        let goal_identified = role == Role::Leader && goal_std <= s.goal_identified[d];
        let dof = DOFS[d];
        let unidentified = match (role, stiffness_identified, goal_identified) {
            (_, true, true) => None,
            (Role::Follower, _, _) => Some(format!("a follower in {dof} (K < {lead}): their goal exerts no force")),
            (_, false, _) => Some(format!(
                "the object has not moved enough in {dof} to tell K from the goal: only the partner's pull where it is is seen"
            )),
            (_, true, false) => Some(format!("the goal in {dof} is not yet within {}", s.goal_identified[d])),
        };
        DofEstimate {
            stiffness: k,
            stiffness_std: k_std,
            damping,
            damping_std: d_std,
            goal,
            goal_std,
            rest_wrench: b - k * (y - f.reference),
            rest_wrench_std: {
                let j = Vector3::new(1.0, -(y - f.reference), 0.0);
                (j.transpose() * f.cov * j)[(0, 0)].max(0.0).sqrt()
            },
            role,
            stiffness_identified,
            goal_identified,
            unidentified,
            noise_std: f.noise.sqrt(),
        }
    }

    /// The estimate now (at the last sample's pose).
    pub fn estimate(&self) -> PartnerEstimate {
        let pose = if self.anchor.is_some() { self.smoothed } else { [0.0; 3] };
        let velocity = self.anchor.map_or([0.0; 3], |a| a.object.velocity.to_array());
        let warm = self.started.is_some_and(|s| self.estimate_t - s >= self.settings.warm_up);
        PartnerEstimate {
            t: self.estimate_t,
            pose,
            warm,
            dofs: std::array::from_fn(|d| self.dof_estimate(d, pose[d], velocity[d])),
        }
    }

    /// The counts so far.
    pub fn stats(&self) -> &EstimatorStats {
        &self.stats
    }

    /// Every change raised so far.
    pub fn changes(&self) -> &[ChangeEvent] {
        &self.changes
    }

    /// The first rejections, with their reasons (all are counted in [`PartnerEstimator::stats`]).
    pub fn rejections(&self) -> &[Rejection] {
        &self.rejections
    }

    fn reject(&mut self, t: f64, kind: RejectionKind, reason: String) -> SampleOutcome {
        let rejection = Rejection { t, kind, reason };
        if self.rejections.len() < KEPT_REJECTIONS {
            self.rejections.push(rejection.clone());
        }
        SampleOutcome::Rejected(rejection)
    }
}

/// One DoF's share of a sample: its time and interval, the mean pose and velocity over the
/// interval, and the partner's wrench the dynamics leave.
#[derive(Clone, Copy)]
struct DofSample {
    t: f64,
    dt: f64,
    y: f64,
    v: f64,
    wrench: f64,
}

/// What a DoF's filter did with a sample.
enum Step {
    Used,
    Outlier,
    Changed(ChangeCause, DofEstimate),
}

/// The first value of `sample` that is not a number, named.
fn invalid(sample: &PartnerSample) -> Option<String> {
    let (p, v) = (sample.object.pose.to_array(), sample.object.velocity.to_array());
    let mut fields: Vec<(String, f64)> = vec![("t".into(), sample.t)];
    fields.extend(DOFS.iter().zip(p).map(|(d, x)| (format!("object.pose.{d}"), x)));
    fields.extend(DOFS.iter().zip(v).map(|(d, x)| (format!("object.velocity.{d}"), x)));
    fields.extend(DOFS.iter().zip(sample.hands_wrench).map(|(d, x)| (format!("hands_wrench.{d}"), x)));
    fields.into_iter().find(|(_, x)| !x.is_finite()).map(|(name, x)| format!("{name}: {x} is not a number"))
}

#[cfg(test)]
mod tests_support {
    //! The estimator's test world: synthetic samples of a moving object and a partner.
    use dcm_core::rng::SplitMix64;

    use super::*;

    /// The catalogue's box: 1 kg, 0.36 × 0.64 m, under gravity.
    pub fn object() -> Object {
        Object::new(dcm_core::Shape::rectangle(0.36, 0.64, None).expect("box"), 1.0, 0.5, None)
    }

    pub const GRAVITY: f64 = 9.81;

    /// A partner with these gains towards `goal`.
    pub fn partner(stiffness: [f64; 3], damping: [f64; 3], goal: [f64; 3]) -> PartnerParams {
        PartnerParams {
            goal: Pose::new(goal[0], goal[1], goal[2]),
            goal_velocity: Twist::default(),
            stiffness,
            damping,
        }
    }

    /// A world the estimator samples: the object moves along `y(t) = centre + amplitude ·
    /// sin(ω t + phase)` per DoF, the partner acts on it, and the hands' sensors read what
    /// makes it move so (their mean over each interval), with the noise of the bench's sensors
    /// (2 N per hand and component, averaged over 10 steps, on two hands: 0.9 N; 1 mm, 0.2° on
    /// the pose).
    pub struct World {
        pub centre: [f64; 3],
        pub amplitude: [f64; 3],
        pub omega: [f64; 3],
        /// The partner from t = 0, and `(t, partner from then)`.
        pub partner: PartnerParams,
        pub switches: Vec<(f64, PartnerParams)>,
        pub rng: SplitMix64,
        pub noise: bool,
    }

    impl World {
        pub fn moving(partner: PartnerParams) -> Self {
            Self {
                centre: [0.0, 0.0, 0.3],
                amplitude: [0.15, 0.1, 0.4],
                omega: [1.3, 1.7, 1.1],
                partner,
                switches: Vec::new(),
                rng: SplitMix64::new(7),
                noise: true,
            }
        }

        fn partner_at(&self, t: f64) -> &PartnerParams {
            self.switches.iter().rev().find(|(at, _)| *at <= t).map_or(&self.partner, |(_, p)| p)
        }

        fn state(&self, t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
            let y = std::array::from_fn(|d| self.centre[d] + self.amplitude[d] * (self.omega[d] * t + d as f64).sin());
            let v = std::array::from_fn(|d| self.amplitude[d] * self.omega[d] * (self.omega[d] * t + d as f64).cos());
            let a = std::array::from_fn(|d| {
                -self.amplitude[d] * self.omega[d].powi(2) * (self.omega[d] * t + d as f64).sin()
            });
            (y, v, a)
        }

        /// The sample at `t` (the hands' mean over `[t − period, t]`).
        pub fn sample(&mut self, t: f64, period: f64) -> PartnerSample {
            let object = object();
            let inertia = [object.mass, object.mass, object.inertia];
            let mut hands = [0.0; 3];
            let n = 10;
            for i in 0..n {
                let s = t - period + (i as f64 + 0.5) * period / n as f64;
                let (y, v, a) = self.state(s);
                let partner = self.partner_at(s).wrench(y, v);
                for d in 0..3 {
                    let weight = if d == 1 { object.mass * GRAVITY } else { 0.0 };
                    hands[d] += (inertia[d] * a[d] + weight - partner[d]) / n as f64;
                }
            }
            let (mut y, v, _) = self.state(t);
            if self.noise {
                for (d, h) in hands.iter_mut().enumerate() {
                    *h += [0.9, 0.9, 0.27][d] * self.rng.gaussian();
                    y[d] += [1e-3, 1e-3, 0.2f64.to_radians()][d] * self.rng.gaussian();
                }
            }
            PartnerSample {
                t,
                object: State { pose: Pose::new(y[0], y[1], y[2]), velocity: Twist::new(v[0], v[1], v[2]) },
                hands_wrench: hands,
                contact_switching: false,
            }
        }
    }

    /// Runs the estimator on `world` from `from` to `to` at 100 Hz, the changes it raised.
    pub fn run(estimator: &mut PartnerEstimator, world: &mut World, from: f64, to: f64) -> Vec<ChangeEvent> {
        let period = estimator.settings().period;
        let mut changes = Vec::new();
        let mut k = (from / period).round() as usize;
        while k as f64 * period <= to + 1e-9 {
            let (_, c) = estimator.update(&world.sample(k as f64 * period, period));
            changes.extend(c);
            k += 1;
        }
        changes
    }

    pub fn estimator() -> PartnerEstimator {
        PartnerEstimator::new(&object(), GRAVITY, EstimatorSettings::default()).expect("estimator")
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::*;
    use super::*;

    /// A leader's gains and goal come out of 10 s of motion under noise, within their reported
    /// deviations (three of them), and the estimate says what it identified.
    #[test]
    fn a_leaders_gains_and_goal_are_estimated_within_their_deviations() {
        let truth = partner([60.0, 40.0, 4.0], [15.0, 10.0, 1.0], [0.3, 0.2, 0.8]);
        let mut world = World::moving(truth);
        let mut e = estimator();
        let changes = run(&mut e, &mut world, 0.0, 10.0);
        assert!(changes.is_empty(), "{changes:?}");
        let estimate = e.estimate();
        let goal = truth.goal.to_array();
        for (d, dof) in estimate.dofs.iter().enumerate() {
            let name = DOFS[d];
            assert_eq!(dof.role, Role::Leader, "{name}: {dof:?}");
            assert!(dof.stiffness_identified && dof.goal_identified, "{name}: {dof:?}");
            assert!(dof.unidentified.is_none(), "{name}: {dof:?}");
            let k_error = dof.stiffness - truth.stiffness[d];
            assert!(
                k_error.abs() < 0.1 * truth.stiffness[d],
                "{name}: K {} against {}",
                dof.stiffness,
                truth.stiffness[d]
            );
            assert!(
                k_error.abs() < 3.0 * dof.stiffness_std,
                "{name}: K off by {k_error}, deviation {}",
                dof.stiffness_std
            );
            let g = dof.goal.expect("a goal");
            assert!(
                (g - goal[d]).abs() < 3.0 * dof.goal_std.max(1e-4),
                "{name}: goal {g} against {}, σ {}",
                goal[d],
                dof.goal_std
            );
            assert!((dof.damping - truth.damping[d]).abs() < 0.2 * truth.damping[d], "{name}: D {}", dof.damping);
        }
        assert_eq!(e.stats().used, 1000, "{:?}", e.stats());
        let params = estimate.params(&partner([0.0; 3], [0.0; 3], [0.0; 3]));
        assert!((params.goal.x - 0.3).abs() < 0.01 && (params.stiffness[0] - 60.0).abs() < 6.0, "{params:?}");
    }

    /// With the object held still, only the partner's pull where it is shows: K and the goal
    /// are not told apart, and the estimate says so rather than invent them.
    #[test]
    fn at_rest_the_stiffness_is_not_told_from_the_goal() {
        let truth = partner([40.0, 40.0, 4.0], [10.0, 10.0, 1.0], [0.2, 0.0, 0.5]);
        let mut world = World { amplitude: [0.0; 3], centre: [0.0; 3], ..World::moving(truth) };
        let mut e = estimator();
        run(&mut e, &mut world, 0.0, 5.0);
        let estimate = e.estimate();
        let x = &estimate.dofs[0];
        assert!(!x.stiffness_identified && !x.goal_identified, "{x:?}");
        assert!(x.unidentified.as_deref().is_some_and(|r| r.contains("not moved enough")), "{x:?}");
        assert_ne!(x.role, Role::Leader, "{x:?}");
        // What is seen: the partner's 8 N towards +x (and 2 N·m in φ).
        assert!((x.rest_wrench - 8.0).abs() < 0.2, "{x:?}");
        assert!((estimate.dofs[2].rest_wrench - 2.0).abs() < 0.1, "{:?}", estimate.dofs[2]);
        // The parameters keep the model's where nothing is identified.
        let model = partner([30.0; 3], [5.0; 3], [0.1, 0.1, 0.1]);
        assert_eq!(estimate.params(&model).goal, model.goal);
    }

    /// A follower pulls nowhere: the role says so and no goal is claimed.
    #[test]
    fn a_follower_shows_no_goal() {
        let truth = partner([0.0; 3], [8.0, 8.0, 0.5], [0.0; 3]);
        let mut world = World::moving(truth);
        let mut e = estimator();
        run(&mut e, &mut world, 0.0, 10.0);
        for (d, dof) in e.estimate().dofs.iter().enumerate() {
            assert_eq!(dof.role, Role::Follower, "{}: {dof:?}", DOFS[d]);
            assert!(!dof.goal_identified && dof.stiffness_identified, "{}: {dof:?}", DOFS[d]);
            assert!(dof.unidentified.as_deref().is_some_and(|r| r.contains("follower")), "{dof:?}");
        }
    }

    /// A change of mind — the goal moves 30 cm in x and 57° in φ at 5 s — is raised within
    /// 0.3 s in both, none in z, and the goal re-converges within 3 cm and 5° by a second
    /// after it.
    #[test]
    fn a_change_of_goal_is_detected_and_the_estimate_reconverges() {
        let before = partner([40.0, 40.0, 4.0], [10.0, 10.0, 1.0], [0.2, 0.0, 0.5]);
        let after = PartnerParams { goal: Pose::new(-0.1, 0.0, -0.5), ..before };
        let mut world = World::moving(before);
        world.switches.push((5.0, after));
        let mut e = estimator();
        assert!(run(&mut e, &mut world, 0.0, 4.99).is_empty());
        let settings = EstimatorSettings::default();
        assert_eq!(e.estimate().departure(&before, before.goal, &settings), None);
        let changes = run(&mut e, &mut world, 5.0, 6.0);
        for dof in ["x", "phi"] {
            let first =
                changes.iter().find(|c| c.dof == dof).unwrap_or_else(|| panic!("no change in {dof}: {changes:?}"));
            assert!(first.t - 5.0 <= 0.3, "{dof} raised at {}", first.t);
        }
        assert!(changes.iter().all(|c| c.dof != "z"), "{changes:?}");
        let estimate = e.estimate();
        let (x, phi) = (&estimate.dofs[0], &estimate.dofs[2]);
        assert!((x.goal.expect("x goal") + 0.1).abs() < 0.03, "{x:?}");
        assert!((phi.goal.expect("φ goal") + 0.5).abs() < 5f64.to_radians(), "{phi:?}");
        // The robot's model (the partner before) is departed from in x (φ's goal is not yet
        // identified to 5°): the goal to replan for is the new one there, the task's elsewhere.
        let departure = estimate.departure(&before, before.goal, &settings).expect("a departure");
        assert!(departure.reasons[0].contains("goal in x"), "{departure:?}");
        assert!((departure.goal.x + 0.1).abs() < 0.03 && departure.goal.z == 0.0, "{departure:?}");
        assert!((departure.partner.stiffness[0] - 40.0).abs() < 8.0, "{departure:?}");
    }

    /// Ten minutes of noise with a partner who does not change raise no change (the CUSUM's
    /// threshold against its false alarms).
    #[test]
    fn noise_alone_raises_no_change_in_ten_minutes() {
        let truth = partner([40.0, 40.0, 4.0], [10.0, 10.0, 1.0], [0.2, 0.0, 0.5]);
        let mut world = World::moving(truth);
        let mut e = estimator();
        let changes = run(&mut e, &mut world, 0.0, 600.0);
        assert!(changes.len() <= 1, "{} false alarms: {changes:?}", changes.len());
        assert_eq!(e.stats().samples, 60_001);
    }

    /// Samples that are not sound are rejected with a reason naming the field, and change
    /// nothing: a NaN, a repeated time, a gap of dropped samples, a force spike (an outlier in
    /// its DoF, the others used) and a sensor fault beyond any person's force.
    #[test]
    fn bad_samples_are_rejected_with_their_reason_and_change_nothing() {
        let truth = partner([40.0, 40.0, 4.0], [10.0, 10.0, 1.0], [0.2, 0.0, 0.5]);
        let mut clean = estimator();
        let mut world = World::moving(truth);
        run(&mut clean, &mut world, 0.0, 6.0);
        let mut e = estimator();
        let mut world = World::moving(truth);
        run(&mut e, &mut world, 0.0, 3.0);
        let period = 0.01;
        let mut nan = world.sample(3.01, period);
        nan.hands_wrench[1] = f64::NAN;
        let (outcome, _) = e.update(&nan);
        let SampleOutcome::Rejected(r) = outcome else { panic!("{outcome:?}") };
        assert_eq!(r.kind, RejectionKind::Invalid);
        assert!(r.reason.starts_with("hands_wrench.z: NaN"), "{}", r.reason);
        let mut nan_pose = world.sample(3.02, period);
        nan_pose.object.pose.phi = f64::INFINITY;
        let (outcome, _) = e.update(&nan_pose);
        assert!(
            matches!(&outcome, SampleOutcome::Rejected(r) if r.reason.starts_with("object.pose.phi")),
            "{outcome:?}"
        );
        assert_eq!(e.update(&world.sample(3.03, period)).0, SampleOutcome::Anchored);
        let (outcome, _) = e.update(&world.sample(3.03, period));
        assert!(matches!(&outcome, SampleOutcome::Rejected(r) if r.kind == RejectionKind::TimeOrder), "{outcome:?}");
        // 0.1 s of samples dropped.
        let (outcome, _) = e.update(&world.sample(3.13, period));
        assert!(
            matches!(&outcome, SampleOutcome::Rejected(r) if r.kind == RejectionKind::Gap && r.reason.contains("max_gap")),
            "{outcome:?}"
        );
        let mut spike = world.sample(3.15, period);
        spike.hands_wrench[0] += 150.0;
        let (outcome, changes) = e.update(&spike);
        assert_eq!(outcome, SampleOutcome::Used { dofs: [false, true, true] });
        assert!(changes.is_empty());
        let mut fault = world.sample(3.16, period);
        fault.hands_wrench[2] = 5e3;
        let (outcome, _) = e.update(&fault);
        assert!(
            matches!(&outcome, SampleOutcome::Rejected(r) if r.kind == RejectionKind::Implausible && r.reason.starts_with("hands_wrench.phi")),
            "{outcome:?}"
        );
        let changes = run(&mut e, &mut world, 3.17, 6.0);
        assert!(changes.is_empty() && e.changes().is_empty(), "{changes:?}");
        let stats = e.stats();
        assert_eq!((stats.invalid, stats.time_order, stats.gaps, stats.outliers, stats.implausible), (2, 1, 1, 1, 1));
        assert_eq!(e.rejections().len(), 5);
        // The estimate is the clean run's, to its noise.
        for (d, (a, b)) in e.estimate().dofs.iter().zip(&clean.estimate().dofs).enumerate() {
            assert!((a.stiffness - b.stiffness).abs() < 0.05 * truth.stiffness[d], "{}: {a:?} against {b:?}", DOFS[d]);
            let (ga, gb) = (a.goal.expect("goal"), b.goal.expect("goal"));
            assert!((ga - gb).abs() < [0.01, 0.01, 0.02][d], "{}: {ga} against {gb}", DOFS[d]);
        }
    }

    /// A firm leader's goal jumping 40 cm is a hundred newtons at once: raised as a jump on the
    /// third sample, not dropped as three spikes.
    #[test]
    fn a_burst_of_outliers_is_a_jump() {
        let before = partner([200.0, 200.0, 20.0], [40.0, 40.0, 4.0], [0.2, 0.0, 0.5]);
        let after = PartnerParams { goal: Pose::new(-0.2, 0.0, 0.5), ..before };
        let mut world = World::moving(before);
        world.switches.push((4.0, after));
        let mut e = estimator();
        run(&mut e, &mut world, 0.0, 3.99);
        let changes = run(&mut e, &mut world, 4.0, 4.5);
        let first = changes.first().expect("a change");
        assert_eq!((first.dof, first.cause), ("x", ChangeCause::Jump));
        assert!(first.t <= 4.0 + 3.5 * 0.01, "{}", first.t);
        assert!((e.estimate().dofs[0].goal.expect("goal") + 0.2).abs() < 0.01, "{:?}", e.estimate().dofs[0]);
    }

    /// Settings and models out of range are refused by name.
    #[test]
    fn settings_out_of_range_are_refused_by_name() {
        let refused = |settings: EstimatorSettings| match PartnerEstimator::new(&object(), GRAVITY, settings) {
            Err(EstimateError::Setting { field, .. }) => field,
            Ok(_) => panic!("accepted"),
        };
        assert_eq!(refused(EstimatorSettings { period: 0.0, ..Default::default() }), "estimate.period");
        assert_eq!(refused(EstimatorSettings { max_gap: 0.001, ..Default::default() }), "estimate.max_gap");
        assert_eq!(
            refused(EstimatorSettings { noise_std: [1.0, f64::NAN, 1.0], ..Default::default() }),
            "estimate.noise_std.z"
        );
        assert_eq!(refused(EstimatorSettings { outlier_burst: 0, ..Default::default() }), "estimate.outlier_burst");
        let light = Object { mass: 0.0, ..object() };
        assert!(
            matches!(PartnerEstimator::new(&light, GRAVITY, Default::default()), Err(EstimateError::Setting { field, .. }) if field == "object.mass")
        );
        assert!(PartnerEstimator::new(&object(), -1.0, Default::default()).is_err());
    }
}

#[cfg(test)]
mod seeded_partners {
    //! Over seeded random leaders (K 10–200 N/m, D 0–50 N·s/m, the rotation's a tenth of them
    //! per m²; goals within ±0.5 m and ±180°), the estimate converges to each within its
    //! reported deviations, and identifies most goals within 10 s.
    use dcm_core::rng::SplitMix64;

    use super::tests_support::*;
    use super::*;

    #[test]
    fn random_leaders_are_estimated_within_their_deviations() {
        let mut rng = SplitMix64::new(21);
        let mut goals_identified = 0;
        for case in 0..20 {
            let k = 10.0 + 190.0 * rng.unit();
            let d = 50.0 * rng.unit();
            let goal = [rng.unit() - 0.5, rng.unit() - 0.5, std::f64::consts::PI * (2.0 * rng.unit() - 1.0)];
            let truth = partner([k, k, 0.1 * k], [d, d, 0.1 * d], goal);
            let mut world = World::moving(truth);
            world.rng = SplitMix64::new(100 + case);
            let mut e = estimator();
            let changes = run(&mut e, &mut world, 0.0, 10.0);
            assert!(changes.is_empty(), "case {case}: {changes:?}");
            for (i, dof) in e.estimate().dofs.iter().enumerate() {
                let what = format!("case {case} ({truth:?}), {}: {dof:?}", DOFS[i]);
                assert!((dof.stiffness - truth.stiffness[i]).abs() <= 4.0 * dof.stiffness_std, "{what}");
                let g = dof.goal.unwrap_or(f64::NAN);
                assert!((g - goal[i]).abs() <= 4.0 * dof.goal_std, "{what}");
                // At 10.6 N/m, against a leader's 10, the role is rightly undetermined.
                assert!(dof.stiffness_identified && dof.role != Role::Follower, "{what}");
                goals_identified += usize::from(dof.goal_identified);
            }
        }
        // A goal far from where the object moved, behind a soft spring, stays uncertain for
        // longer (2.9 rad away at 1.5 N·m/rad: ±11° after 10 s).
        assert!(goals_identified >= 50, "{goals_identified} of 60 goals identified");
    }
}
