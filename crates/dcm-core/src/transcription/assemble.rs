//! How a [`Segment`](super::Segment)'s NLP is assembled, in the manner of TOWR on ifopt: each
//! variable set adds itself and hands back its part of the [`Layout`]; each constraint set and
//! cost term is added by a function of its own, its blocks declaring their local variables
//! through [`Locals`] (so a block's positions and Hessian pairs come from one declaration).
//!
//! The order in which sets are added is the problem's order of variables and rows; it is part
//! of what a solve does (the same problem, the same iterations), so it is kept as it was.

use std::sync::Arc;

use super::blocks::*;
use super::{EndEffectorStart, Layout, Run, SegmentSpec, TranscriptionError, TranscriptionOptions, planning_cone};
use crate::friction::FrictionCone;
use crate::geometry::PolarSpline;
use crate::nlp::{Locals, Problem, ProblemBuilder};

const INF: f64 = f64::INFINITY;

/// Checks what a segment is built from: the structure against the end-effectors, the options
/// and time bounds, the contact windows and targets.
pub(super) fn validate(spec: &SegmentSpec, options: &TranscriptionOptions) -> Result<(), TranscriptionError> {
    validate_structure(spec)?;
    validate_options(options)?;
    let structure = |m: String| Err(TranscriptionError::Structure(m));
    let t = spec.time;
    if !(t.min_phase > 0.0
        && t.min_phase <= t.max_contact_phase
        && t.min_phase <= t.max_free_phase
        && t.max_total > 0.0)
    {
        return structure(format!(
            "time bounds are not intervals (min phase {}, max contact phase {}, max free phase {}, total {})",
            t.min_phase, t.max_contact_phase, t.max_free_phase, t.max_total
        ));
    }
    let k = spec.sides.len();
    if !spec.contact_windows.is_empty() && spec.contact_windows.len() != k {
        return structure(format!("{} contact windows for {k} end-effectors", spec.contact_windows.len()));
    }
    for (e, window) in spec.contact_windows.iter().enumerate() {
        if let Some([lo, hi]) = *window
            && !(lo.is_finite() && hi.is_finite() && lo < hi)
        {
            return structure(format!(
                "contact window [{lo}, {hi}] for the {} end-effector is not an interval",
                spec.sides[e]
            ));
        }
    }
    Ok(())
}

/// The structure's rows follow the end-effectors, with one phase count in range, and the
/// start has a state for each end-effector.
fn validate_structure(spec: &SegmentSpec) -> Result<(), TranscriptionError> {
    let structure = |m: String| Err(TranscriptionError::Structure(m));
    let k = spec.sides.len();
    let phases = spec.structure.phase_count();
    if k == 0 || spec.structure.rows.len() != k {
        return structure(format!("{} rows for {k} end-effectors", spec.structure.rows.len()));
    }
    for (row, side) in spec.structure.rows.iter().zip(&spec.sides) {
        if row.end_effector != *side {
            return structure(format!("rows must follow the end-effectors' order ({side} expected)"));
        }
        if row.in_contact.len() != phases {
            return structure("rows of different lengths".into());
        }
    }
    if phases == 0 || phases > crate::model::MAX_PHASES {
        return structure(format!("needs between 1 and {} phases, got {phases}", crate::model::MAX_PHASES));
    }
    if spec.start.end_effectors.len() != k {
        return Err(TranscriptionError::Start(format!(
            "{} end-effector states for {k} end-effectors",
            spec.start.end_effectors.len()
        )));
    }
    Ok(())
}

/// The transcription options in range.
fn validate_options(options: &TranscriptionOptions) -> Result<(), TranscriptionError> {
    let structure = |m: String| Err(TranscriptionError::Structure(m));
    if options.knots_per_phase < 2 || options.knots_per_phase > crate::model::MAX_KNOTS_PER_PHASE {
        return structure(format!("knots per phase {} out of range", options.knots_per_phase));
    }
    if !(0.0..1.0).contains(&options.friction_margin) {
        return structure(format!("friction margin {} is not in [0, 1)", options.friction_margin));
    }
    if let Some(c) = options.object_corridor
        && !(c.half_width.is_finite() && c.half_width > 0.0 && c.angle_margin.is_finite() && c.angle_margin >= 0.0)
    {
        return structure(format!(
            "object corridor: half-width {} must be positive and angle margin {} not negative",
            c.half_width, c.angle_margin
        ));
    }
    if let Some(c) = options.carrying {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !(positive(c.max_speed)
            && positive(c.max_turn_rate)
            && non_negative(c.min_free_phase)
            && non_negative(c.duration_weight)
            && non_negative(c.smoothness_weight))
        {
            return structure(format!(
                "carrying: speed and turning rate must be positive, the least flight and the weights not negative, got {c:?}"
            ));
        }
    }
    let w = &options.weights;
    for (name, v) in [
        ("goal_position", w.goal_position),
        ("goal_angle", w.goal_angle),
        ("goal_velocity", w.goal_velocity),
        ("force", w.force),
        ("object_path", w.object_path),
        ("free_path", w.free_path),
        ("contact_target", w.contact_target),
        ("object_tracking", w.object_tracking),
        ("object_smoothness", w.object_smoothness),
        ("plan_tracking", w.plan_tracking),
        ("plan_timing", w.plan_timing),
        ("plan_tracking_velocity", w.plan_tracking_velocity),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return structure(format!("weights.{name} must be finite and not negative, got {v}"));
        }
    }
    if let Some(dt) = options.max_knot_interval
        && !(dt > 0.0 && dt.is_finite())
    {
        return structure(format!("max knot interval {dt} is not positive"));
    }
    if options.max_rate.is_nan() || options.max_rate <= 0.0 {
        return structure(format!("max rate {} is not positive", options.max_rate));
    }
    Ok(())
}

/// The references of the plan-tracking costs, which a segment moves in place: per knot but
/// the first its state, per phase its duration (empty where not weighted).
#[derive(Debug, Default)]
pub(super) struct PlanReferences {
    pub states: Vec<Arc<SharedState>>,
    pub durations: Vec<Arc<SharedValues<1>>>,
}

/// The problem under construction, with what every set needs to know.
pub(super) struct Assembly<'s> {
    b: ProblemBuilder,
    spec: &'s SegmentSpec,
    options: &'s TranscriptionOptions,
    spline: Arc<PolarSpline>,
    cone: FrictionCone,
    /// Intervals per phase, N.
    n: usize,
    /// Largest radius of the boundary (m): the scale of angles in the costs.
    r_bar: f64,
    /// The external wrench in the dynamics, when the options ask for one.
    external: Option<Arc<SharedValues<3>>>,
}

impl<'s> Assembly<'s> {
    pub fn new(
        spec: &'s SegmentSpec,
        options: &'s TranscriptionOptions,
        spline: Arc<PolarSpline>,
        external: Option<Arc<SharedValues<3>>>,
    ) -> Self {
        let r_bar = spline.max_radius();
        Self {
            b: ProblemBuilder::new(),
            spec,
            options,
            spline,
            cone: planning_cone(spec, options),
            n: options.knots_per_phase,
            r_bar,
            external,
        }
    }

    /// Every variable set, then every constraint set and cost term; the problem and its layout.
    pub fn build(mut self) -> Result<(Problem, Layout, PlanReferences), TranscriptionError> {
        let layout = self.variables()?;
        self.object_motion(&layout);
        for e in 0..self.spec.sides.len() {
            self.free_motion(&layout, e);
            self.workspace_and_forces(&layout, e);
        }
        self.time_and_paths(&layout);
        self.corridor(&layout);
        self.goal(&layout);
        self.contact_targets(&layout)?;
        let references = self.plan_tracking(&layout);
        Ok((self.b.build()?, layout, references))
    }

    /// The variable sets: durations, the object's states, each end-effector's runs.
    fn variables(&mut self) -> Result<Layout, TranscriptionError> {
        let durations = self.durations();
        let [pose, velocity, acceleration] = self.object_states();
        let mut runs = Vec::with_capacity(self.spec.sides.len());
        for e in 0..self.spec.sides.len() {
            runs.push(self.end_effector_runs(e)?);
        }
        let phases = self.spec.structure.phase_count();
        Ok(Layout { phases, intervals: self.n, durations, pose, velocity, acceleration, runs })
    }

    /// One duration per phase, within the phase's bounds (a flight at least the carrying
    /// limits' least flight), starting at 1 s where the bounds allow.
    fn durations(&mut self) -> Vec<usize> {
        let (spec, options, n) = (self.spec, self.options, self.n);
        let (mut lo_t, mut hi_t) = (Vec::new(), Vec::new());
        for p in 0..spec.structure.phase_count() {
            let all_contact = spec.structure.rows.iter().all(|r| r.in_contact[p]);
            let max = if all_contact { spec.time.max_contact_phase } else { spec.time.max_free_phase };
            let max = options.max_knot_interval.map_or(max, |dt| max.min(dt * n as f64));
            let min_phase = spec.time.min_phase.min(max);
            // A flight long enough for the hand to be lifted off and landed under impedance
            // control.
            let min = match options.carrying {
                Some(c) if !all_contact => min_phase.max(c.min_free_phase).min(max),
                _ => min_phase,
            };
            lo_t.push(min);
            hi_t.push(max);
        }
        let t0: Vec<f64> = lo_t.iter().zip(&hi_t).map(|(l, h)| 1.0f64.clamp(*l, *h)).collect();
        self.b.add_variables("durations", &lo_t, &hi_t, &t0).indices()
    }

    /// The object's pose, velocity and acceleration per knot, the start fixed; a carried
    /// object's speed and turning rate within what a person accepts.
    fn object_states(&mut self) -> [Vec<[usize; 3]>; 3] {
        let knots = self.spec.structure.phase_count() * self.n + 1;
        let start = self.spec.start.state;
        let (sp, sv) = (start.pose.to_array(), start.velocity.to_array());
        let b = &mut self.b;
        let mut object_set = |name: &str, fixed: Option<[f64; 3]>, init: [f64; 3], bound: [f64; 3]| {
            let mut lo: Vec<f64> = (0..3 * knots).map(|i| -bound[i % 3]).collect();
            let mut hi: Vec<f64> = (0..3 * knots).map(|i| bound[i % 3]).collect();
            if let Some(f) = fixed {
                lo[..3].copy_from_slice(&f);
                hi[..3].copy_from_slice(&f);
            }
            let initial: Vec<f64> = (0..3 * knots).map(|i| init[i % 3]).collect();
            let r = b.add_variables(name, &lo, &hi, &initial);
            (0..knots).map(|i| [r.at(3 * i), r.at(3 * i + 1), r.at(3 * i + 2)]).collect::<Vec<[usize; 3]>>()
        };
        let rate = self.options.max_rate;
        let speed = match self.options.carrying {
            Some(c) => [c.max_speed.min(rate), c.max_speed.min(rate), c.max_turn_rate.min(rate)],
            None => [rate; 3],
        };
        let pose = object_set("pose", Some(sp), sp, [INF; 3]);
        let velocity = object_set("velocity", Some(sv), sv, speed);
        let acceleration = object_set("acceleration", None, [0.0; 3], [INF; 3]);
        [pose, velocity, acceleration]
    }

    /// End-effector `e`'s runs of equal contact state, each a variable set of its own.
    fn end_effector_runs(&mut self, e: usize) -> Result<Vec<Run>, TranscriptionError> {
        let row = &self.spec.structure.rows[e].in_contact;
        let groups = runs_of(row);
        let mut runs = Vec::with_capacity(groups.len());
        for (g, &(contact, p0, p1)) in groups.iter().enumerate() {
            let run = RunSpan { e, g, runs: groups.len(), phases: (p0, p1), knots: (p0 * self.n, (p1 + 1) * self.n) };
            runs.push(if contact { self.contact_run(&run)? } else { self.free_run(&run) });
        }
        Ok(runs)
    }

    /// A contact run: its angle (fixed where it starts the segment, within the landing's
    /// window when it is the last run) and two cone coefficients per knot (zero at a make or
    /// break, where the options ask for it).
    fn contact_run(&mut self, run: &RunSpan) -> Result<Run, TranscriptionError> {
        let spec = self.spec;
        let (e, g) = (run.e, run.g);
        let name = format!("{}/run{g}", spec.sides[e]);
        let start = spec.start.end_effectors[e];
        let (lo, hi) = match (run.phases.0, start) {
            (0, EndEffectorStart::Contact { beta }) => (beta, beta),
            (0, EndEffectorStart::Free { .. }) => {
                return Err(TranscriptionError::Start(format!(
                    "the {} end-effector starts free but the structure has it in contact in the first phase",
                    spec.sides[e]
                )));
            }
            _ => match spec.contact_windows.get(e).copied().flatten() {
                Some([lo, hi]) if g + 1 == run.runs => (lo, hi),
                _ => (-INF, INF),
            },
        };
        let last_beta = start.beta();
        let beta = self.b.add_variables(&format!("{name}/beta"), &[lo], &[hi], &[last_beta.clamp(lo, hi)]).at(0);
        let count = run.knots.1 - run.knots.0 + 1;
        let mut f_hi = vec![spec.max_force; 2 * count];
        if self.options.zero_force_at_switch {
            if g > 0 {
                f_hi[0] = 0.0;
                f_hi[1] = 0.0;
            }
            if g + 1 < run.runs {
                f_hi[2 * count - 2] = 0.0;
                f_hi[2 * count - 1] = 0.0;
            }
        }
        let r = self.b.add_variables(&format!("{name}/forces"), &vec![0.0; 2 * count], &f_hi, &vec![0.0; 2 * count]);
        let forces = (0..count).map(|i| [r.at(2 * i), r.at(2 * i + 1)]).collect();
        Ok(Run::Contact { phases: run.phases, knots: run.knots, beta, forces })
    }

    /// A free run: polar coordinates and their rates per knot, starting where the
    /// end-effector is when it starts the segment, at rest relative to the surface at a make
    /// or break (a soft switch).
    fn free_run(&mut self, run: &RunSpan) -> Run {
        let (spec, options, spline) = (self.spec, self.options, &self.spline);
        let (e, g, p0) = (run.e, run.g, run.phases.0);
        let count = run.knots.1 - run.knots.0 + 1;
        let last_beta = spec.start.end_effectors[e].beta();
        // A free run that starts the segment starts where the end-effector is: at its free
        // position, or at its contact point (a release at t = 0).
        let (b0, rho0) = match spec.start.end_effectors[e] {
            EndEffectorStart::Free { beta, rho } if p0 == 0 => (beta, rho),
            EndEffectorStart::Contact { beta } if p0 == 0 => (beta, spline.radius(beta)),
            _ => (last_beta, spline.radius(last_beta) + 2.0 * spec.free_margin),
        };
        let (mut lo, mut hi, mut init) =
            (Vec::with_capacity(4 * count), Vec::with_capacity(4 * count), Vec::with_capacity(4 * count));
        for i in 0..count {
            let fixed = i == 0 && p0 == 0;
            // A soft switch: a free run leaves and reaches the surface at rest relative to
            // it, so a hand is not thrown onto the object at the make.
            let at_switch = (i == 0 && g > 0) || (i + 1 == count && g + 1 < run.runs);
            let rate = if options.soft_switch && at_switch { 0.0 } else { options.max_rate };
            if fixed {
                lo.extend([b0, rho0, -rate, -rate]);
                hi.extend([b0, rho0, rate, rate]);
            } else {
                lo.extend([-INF, 0.0, -rate, -rate]);
                hi.extend([INF, 10.0 * self.r_bar + 1.0, rate, rate]);
            }
            init.extend([b0, rho0, 0.0, 0.0]);
        }
        let name = format!("{}/run{g}", spec.sides[e]);
        let r = self.b.add_variables(&format!("{name}/polar"), &lo, &hi, &init);
        let polar = (0..count).map(|i| [r.at(4 * i), r.at(4 * i + 1), r.at(4 * i + 2), r.at(4 * i + 3)]).collect();
        Run::Free { phases: run.phases, knots: run.knots, polar }
    }

    /// The object's integration per interval and its partner-aware dynamics per knot.
    fn object_motion(&mut self, layout: &Layout) {
        let spec = self.spec;
        for i in 0..layout.knots() - 1 {
            let mut locals = Locals::new();
            let duration = locals.one(layout.durations[layout.phase_of_interval(i)]);
            let from = StateAt::declare(&mut locals, layout, i);
            let to = StateAt::declare(&mut locals, layout, i + 1);
            let block = ObjectIntegration { knots: self.n as f64, duration, from, to };
            self.b.add_equality(&format!("integration/{i}"), locals.vars(), &[0.0; 6], block);
        }
        for kk in 0..layout.knots() {
            let mut locals = Locals::new();
            let phi = locals.one(layout.pose[kk][2]);
            let acceleration = locals.group(layout.acceleration[kk]);
            let partner = spec.partner.map(|p| {
                let position = locals.group([layout.pose[kk][0], layout.pose[kk][1]]);
                (p, PartnerAt { position, velocity: locals.group(layout.velocity[kk]) })
            });
            let contacts = (0..spec.sides.len())
                .filter_map(|e| layout.contact_at(e, kk))
                .map(|(beta, coefficients)| ContactAt {
                    beta: locals.one(beta),
                    coefficients: locals.group(coefficients),
                })
                .collect();
            let block = Dynamics {
                spline: self.spline.clone(),
                cone: self.cone,
                mass: spec.object.mass,
                inertia: spec.object.inertia,
                gravity: spec.gravity,
                partner,
                phi,
                acceleration,
                contacts,
                external: self.external.clone(),
            };
            self.b.add_equality(&format!("dynamics/{kk}"), locals.vars(), &[0.0; 3], block);
        }
    }

    /// End-effector `e`'s flights: per interval the integration of its polar coordinates,
    /// their path cost and (carrying) smoothness; per knot its junction with the contact it
    /// leaves or makes, or its clearance from the surface.
    fn free_motion(&mut self, layout: &Layout, e: usize) {
        let runs = &layout.runs[e];
        for (g, run) in runs.iter().enumerate() {
            let Run::Free { knots: (k0, k1), polar, .. } = run else { continue };
            for i in *k0..*k1 {
                self.flight_interval(layout, e, i, [polar[i - k0], polar[i + 1 - k0]]);
            }
            let contact_beta = |h: Option<usize>| match h.and_then(|h| runs.get(h)) {
                Some(Run::Contact { beta, .. }) => Some(*beta),
                _ => None,
            };
            let (previous, next) = (contact_beta(g.checked_sub(1)), contact_beta(Some(g + 1)));
            for (i, q) in polar.iter().enumerate() {
                let knot = k0 + i;
                let junction = if i == 0 {
                    previous
                } else if knot == *k1 {
                    next
                } else {
                    None
                };
                self.surface_at(e, knot, *q, junction);
            }
        }
    }

    /// One interval `i` of a flight between polar coordinates `ends`.
    fn flight_interval(&mut self, layout: &Layout, e: usize, i: usize, ends: [[usize; 4]; 2]) {
        let (side, n, r_bar) = (self.spec.sides[e], self.n, self.r_bar);
        let [a, c] = ends;
        let mut locals = Locals::new();
        let duration = locals.one(layout.durations[layout.phase_of_interval(i)]);
        let (from, to) = (locals.group(a), locals.group(c));
        let block = FreeIntegration { knots: n as f64, duration, from, to };
        self.b.add_equality(&format!("{side}/free_integration/{i}"), locals.vars(), &[0.0; 2], block);
        let free_path = self.options.weights.free_path;
        let path = PathCost { weights: vec![free_path * r_bar * r_bar, free_path] };
        self.b.add_cost(&format!("{side}/free_path/{i}"), &[a[0], a[1], c[0], c[1]], path);
        // Smooth flights: the trapezoidal rule admits rates that alternate from knot to knot
        // (a hand path the executor cannot follow).
        if let Some(ws) = self.options.carrying.map(|c| c.smoothness_weight).filter(|w| *w > 0.0) {
            let smooth = PathCost { weights: vec![ws * r_bar * r_bar, ws] };
            self.b.add_cost(&format!("{side}/free_smoothness/{i}"), &[a[2], a[3], c[2], c[3]], smooth);
        }
    }

    /// A flight's knot against the surface: joined to the contact at `junction`, or clear of
    /// the surface (except the fixed first knot of the segment).
    fn surface_at(&mut self, e: usize, knot: usize, q: [usize; 4], junction: Option<usize>) {
        let side = self.spec.sides[e];
        let mut locals = Locals::new();
        let (beta, rho) = (locals.one(q[0]), locals.one(q[1]));
        if let Some(contact) = junction {
            let beta_contact = locals.one(contact);
            let block = Junction { spline: self.spline.clone(), beta_free: beta, rho_free: rho, beta_contact };
            self.b.add_equality(&format!("{side}/junction/{knot}"), locals.vars(), &[0.0; 2], block);
        } else if knot != 0 {
            let block = Clearance { spline: self.spline.clone(), beta, rho };
            let margin = [self.spec.free_margin];
            self.b.add_constraint(&format!("{side}/clearance/{knot}"), locals.vars(), &margin, &[INF], block);
        }
    }

    /// End-effector `e` inside the workspace box at every knot, and its force cost in contact.
    fn workspace_and_forces(&mut self, layout: &Layout, e: usize) {
        let (side, ws) = (self.spec.sides[e], self.spec.workspace);
        for kk in 0..layout.knots() {
            let (angle, rho) = match (layout.contact_at(e, kk), layout.free_at(e, kk)) {
                (Some((beta, _)), _) => (beta, None),
                (None, Some(q)) => (q[0], Some(q[1])),
                (None, None) => continue,
            };
            let mut locals = Locals::new();
            let pose = locals.group(layout.pose[kk]);
            let beta = locals.one(angle);
            let rho = rho.map(|r| locals.one(r));
            let block = WorkspacePosition { spline: self.spline.clone(), pose, beta, rho };
            let (lo, hi) = ([ws.x[0], ws.z[0]], [ws.x[1], ws.z[1]]);
            self.b.add_constraint(&format!("{side}/workspace/{kk}"), locals.vars(), &lo, &hi, block);
            if let Some((_, a)) = layout.contact_at(e, kk) {
                let cost = ForceCost { weight: self.options.weights.force };
                self.b.add_cost(&format!("{side}/force/{kk}"), &a, cost);
            }
        }
    }

    /// The total time, the object's path cost, and (carrying) the duration and smoothness
    /// costs and the tracking of the straight way.
    fn time_and_paths(&mut self, layout: &Layout) {
        let (spec, w, r_bar) = (self.spec, self.options.weights, self.r_bar);
        let b = &mut self.b;
        b.add_constraint("total_time", &layout.durations, &[-INF], &[spec.time.max_total], TotalTime);
        add_consecutive_cost(b, "object_path", &layout.pose, w.object_path, r_bar);
        if let Some(c) = self.options.carrying
            && c.duration_weight > 0.0
        {
            b.add_cost("duration", &layout.durations, DurationCost { weight: c.duration_weight });
        }
        // One cost for the weight the options ask and the one carrying adds.
        let smoothness = w.object_smoothness + self.options.carrying.map_or(0.0, |c| c.smoothness_weight);
        if smoothness > 0.0 {
            add_consecutive_cost(b, "smoothness", &layout.acceleration, smoothness, r_bar);
        }
        let last = layout.knots() - 1;
        if w.object_tracking > 0.0 {
            let (a, g) = (spec.start.state.pose.to_array(), spec.goal.pose.to_array());
            for kk in 1..last {
                let s = kk as f64 / last as f64;
                let cost = PoseTrackingCost {
                    reference: std::array::from_fn(|d| a[d] + s * (g[d] - a[d])),
                    weights: [w.object_tracking, w.object_tracking, w.object_tracking * r_bar * r_bar],
                };
                b.add_cost(&format!("object_tracking/{kk}"), &layout.pose[kk], cost);
            }
        }
    }

    /// Each knot's pose but the first drawn to a reference of its own, where weighted (at
    /// first the straight way from the start to the goal), and each phase's duration (at first
    /// zero), until [`super::Segment::set_plan_reference`] moves them.
    fn plan_tracking(&mut self, layout: &Layout) -> PlanReferences {
        let w = self.options.weights.plan_tracking;
        if w <= 0.0 {
            return PlanReferences::default();
        }
        let wt = self.options.weights.plan_timing;
        let durations = if wt > 0.0 {
            layout
                .durations
                .iter()
                .enumerate()
                .map(|(p, &d)| {
                    let reference = Arc::new(SharedValues::new([0.0]));
                    let cost = PlannedDurationCost { reference: reference.clone(), weight: wt };
                    self.b.add_cost(&format!("plan_timing/{p}"), &[d], cost);
                    reference
                })
                .collect()
        } else {
            Vec::new()
        };
        let (a, g) = (self.spec.start.state.pose.to_array(), self.spec.goal.pose.to_array());
        let wv = self.options.weights.plan_tracking_velocity;
        let r2 = self.r_bar * self.r_bar;
        let last = layout.knots() - 1;
        let states = (1..=last)
            .map(|kk| {
                let s = kk as f64 / last as f64;
                let reference =
                    Arc::new(SharedState::new(std::array::from_fn(
                        |d| if d < 3 { a[d] + s * (g[d] - a[d]) } else { 0.0 },
                    )));
                let cost = PlannedStateCost { reference: reference.clone(), weights: [w, w, w * r2, wv, wv, wv * r2] };
                let mut vars = layout.pose[kk].to_vec();
                vars.extend(layout.velocity[kk]);
                self.b.add_cost(&format!("plan_tracking/{kk}"), &vars, cost);
                reference
            })
            .collect();
        PlanReferences { states, durations }
    }

    /// The object inside its corridor at every knot but the fixed first.
    fn corridor(&mut self, layout: &Layout) {
        let Some(c) = self.options.object_corridor else { return };
        let (a, g) = (self.spec.start.state.pose, self.spec.goal.pose);
        let [from, to] = self.options.corridor_way.unwrap_or([a.to_array(), g.to_array()]);
        for kk in 1..layout.knots() {
            let (corridor, mut lo, mut hi) =
                ObjectCorridor::new([from[0], from[1], a.phi], [to[0], to[1], g.phi], c.half_width, c.angle_margin);
            // The orientation within the margin of what the segment and the whole way turn
            // through: a partner turning the object towards the goal may carry it on while a
            // hand is off.
            lo[2] = lo[2].min(from[2].min(to[2]) - c.angle_margin);
            hi[2] = hi[2].max(from[2].max(to[2]) + c.angle_margin);
            self.b.add_constraint(&format!("object_corridor/{kk}"), &layout.pose[kk], &lo, &hi, corridor);
        }
    }

    /// The goal on the final state: a constraint, or a cost.
    fn goal(&mut self, layout: &Layout) {
        let last = layout.knots() - 1;
        let mut final_vars = layout.pose[last].to_vec();
        final_vars.extend(layout.velocity[last]);
        let (g, w) = (self.spec.goal, self.options.weights);
        let goal = [g.pose.x, g.pose.z, g.pose.phi, g.velocity.x, g.velocity.z, g.velocity.phi];
        if g.as_constraint {
            self.b.add_equality("goal", &final_vars, &[0.0; 6], GoalConstraint { goal });
        } else {
            let cost = GoalCost {
                goal,
                position_weight: w.goal_position,
                angle_weight: w.goal_angle,
                velocity_weight: w.goal_velocity,
            };
            self.b.add_cost("goal", &final_vars, cost);
        }
    }

    /// Each end-effector's last contact angle drawn towards its target, where one is given.
    fn contact_targets(&mut self, layout: &Layout) -> Result<(), TranscriptionError> {
        let spec = self.spec;
        let k = spec.sides.len();
        if !spec.contact_targets.is_empty() && spec.contact_targets.len() != k {
            return Err(TranscriptionError::Structure(format!(
                "{} contact targets for {k} end-effectors",
                spec.contact_targets.len()
            )));
        }
        for (e, target) in spec.contact_targets.iter().enumerate() {
            let Some(target) = *target else { continue };
            let last = layout.runs[e].iter().rev().find_map(|r| match r {
                Run::Contact { beta, .. } => Some(*beta),
                Run::Free { .. } => None,
            });
            match last {
                Some(beta) if target.is_finite() => {
                    let cost = ContactTargetCost { target, weight: self.options.weights.contact_target };
                    self.b.add_cost(&format!("contact_target/{e}"), &[beta], cost);
                }
                _ => {
                    return Err(TranscriptionError::Structure(format!(
                        "contact target {target} for the {} end-effector, which has no contact run or no finite target",
                        spec.sides[e]
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Where a run of an end-effector lies: which end-effector, which of its `runs` runs, and its
/// first and last phase and knot.
struct RunSpan {
    e: usize,
    g: usize,
    runs: usize,
    phases: (usize, usize),
    knots: (usize, usize),
}

/// The runs of equal contact state in a row: `(in contact, first phase, last phase)`.
fn runs_of(row: &[bool]) -> Vec<(bool, usize, usize)> {
    let mut runs: Vec<(bool, usize, usize)> = Vec::new();
    for (p, &c) in row.iter().enumerate() {
        match runs.last_mut() {
            Some(last) if last.0 == c => last.2 = p,
            _ => runs.push((c, p, p)),
        }
    }
    runs
}

/// A cost on the change of an object quantity (pose, acceleration) between consecutive knots,
/// `w (Δx² + Δz² + r̄² Δφ²)` per interval, named `name/i`.
fn add_consecutive_cost(b: &mut ProblemBuilder, name: &str, per_knot: &[[usize; 3]], weight: f64, r_bar: f64) {
    for (i, pair) in per_knot.windows(2).enumerate() {
        let mut vars = pair[0].to_vec();
        vars.extend(pair[1]);
        b.add_cost(&format!("{name}/{i}"), &vars, PathCost { weights: vec![weight, weight, weight * r_bar * r_bar] });
    }
}
