//! A solved segment moved on in time: what a receding-horizon controller re-solves at every
//! tick, warm-started from the last solution.

use super::{EndEffectorStart, Layout, Run, Segment, SegmentStart, TranscriptionError};
use crate::model::{Pose, State, StructureRow, Twist};
use crate::plan::{Plan, SegmentOrigin};

/// The least a phase with time elapsed in it may still last (s): a receding horizon whose
/// first phase is nearly over keeps it, this short, until the next phase takes over.
pub const MIN_REMAINING_PHASE: f64 = 1e-3;

/// Where a time falls on a phase's knots: the interval, its length and the fraction into it.
#[derive(Clone, Copy)]
struct Between {
    i: usize,
    h: f64,
    s: f64,
}

impl Between {
    /// The cubic Hermite value from values `a`, `b` and slopes `da`, `db` at the two knots.
    fn cubic(&self, a: f64, b: f64, da: f64, db: f64) -> f64 {
        let (s, h) = (self.s, self.h);
        let (h00, h10, h01, h11) = (
            2.0 * s * s * s - 3.0 * s * s + 1.0,
            s * s * s - 2.0 * s * s + s,
            -2.0 * s * s * s + 3.0 * s * s,
            s * s * s - s * s,
        );
        h00 * a + h10 * h * da + h01 * b + h11 * h * db
    }

    /// The cubic's derivative.
    fn cubic_rate(&self, a: f64, b: f64, da: f64, db: f64) -> f64 {
        let s = self.s;
        let (d00, d10, d01, d11) =
            (6.0 * s * s - 6.0 * s, 3.0 * s * s - 4.0 * s + 1.0, -6.0 * s * s + 6.0 * s, 3.0 * s * s - 2.0 * s);
        (d00 * a + d01 * b) / self.h + d10 * da + d11 * db
    }

    fn linear(&self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.s
    }
}

impl Segment {
    /// This segment started from the object's `state` instead, in place: the NLP keeps its
    /// structure (only the start's fixed bounds move), so that a solver set up for it serves
    /// it still (`Sqp::rebind`) — a controller's tick from the measured state, without
    /// building the NLP again. The corridor and the object-tracking cost keep the segment's
    /// first start as their reference, as the task's way rather than the tick's. A state that
    /// is not finite is refused, and the segment is left as it was.
    pub fn restart(&mut self, state: State) -> Result<(), TranscriptionError> {
        if !(state.pose.is_finite() && state.velocity.is_finite()) {
            return Err(TranscriptionError::Start(format!("a measured state must be finite, not {state:?}")));
        }
        let (pose, velocity) = (state.pose.to_array(), state.velocity.to_array());
        for d in 0..3 {
            self.problem.set_fixed(self.layout.pose[0][d], pose[d])?;
            self.problem.set_fixed(self.layout.velocity[0][d], velocity[d])?;
        }
        self.spec.start.state = state;
        Ok(())
    }

    /// This segment started from `start` instead, in place: the object's state as
    /// [`Segment::restart`] moves it, and each end-effector that the first phase holds at the
    /// start where `start` has it — a contact's angle, a free end-effector's polar position —
    /// so that a controller's tick goes on from where the hands are (or were planned to be).
    /// An end-effector of the other kind (a contact where the structure starts free, say), a
    /// start of the wrong size or one not finite is refused, and the segment is left as it was.
    pub fn restart_from(&mut self, start: &SegmentStart) -> Result<(), TranscriptionError> {
        let k = self.spec.sides.len();
        if start.end_effectors.len() != k {
            return Err(TranscriptionError::Start(format!(
                "a start needs {k} end-effectors, got {}",
                start.end_effectors.len()
            )));
        }
        // Every fixed value first, so that a refusal leaves the problem untouched.
        let mut moves = Vec::new();
        for (e, (side, new)) in self.spec.sides.iter().zip(&start.end_effectors).enumerate() {
            let first = self.layout.runs[e].iter().find(|r| r.phases().0 == 0);
            match (first, *new) {
                (Some(Run::Contact { beta, .. }), EndEffectorStart::Contact { beta: b }) if b.is_finite() => {
                    moves.push((*beta, b));
                }
                (Some(Run::Free { polar, .. }), EndEffectorStart::Free { beta, rho })
                    if beta.is_finite() && rho.is_finite() =>
                {
                    moves.extend([(polar[0][0], beta), (polar[0][1], rho)]);
                }
                (Some(Run::Free { polar, .. }), EndEffectorStart::Contact { beta }) if beta.is_finite() => {
                    moves.extend([(polar[0][0], beta), (polar[0][1], self.spline.radius(beta))]);
                }
                (_, new) => {
                    return Err(TranscriptionError::Start(format!(
                        "the {side} end-effector cannot start as {new:?}: the first phase has it {}",
                        if self.spec.structure.rows[e].in_contact[0] { "in contact" } else { "free" }
                    )));
                }
            }
        }
        self.restart(start.state)?;
        for (j, value) in moves {
            self.problem.set_fixed(j, value)?;
        }
        self.spec.start.end_effectors = start.end_effectors.clone();
        Ok(())
    }

    /// Time already spent: the first phase has lasted `phase` seconds, the segment `total`
    /// (from its first start; `total ≥ phase`), before the start the segment now has. The
    /// first phase's duration bounds and the bound on the total time lose that much, so that
    /// the phase as a whole still keeps its bounds; a phase that has lasted beyond its least
    /// duration may end at once ([`MIN_REMAINING_PHASE`]), and one beyond its most still
    /// lasts a little. Refused for times that are negative or not finite.
    pub fn set_elapsed(&mut self, phase: f64, total: f64) -> Result<(), TranscriptionError> {
        if !(phase >= 0.0 && phase.is_finite() && total >= phase && total.is_finite()) {
            return Err(TranscriptionError::Start(format!(
                "elapsed times must be finite, with 0 ≤ the first phase's ({phase} s) ≤ the segment's ({total} s)"
            )));
        }
        let (lo, hi) = self.first_phase_bounds;
        let lower = (lo - phase).max(MIN_REMAINING_PHASE);
        let upper = (hi - phase).max(lower + MIN_REMAINING_PHASE);
        self.problem.set_variable_bounds(self.layout.durations[0], lower, upper)?;
        if let Some(row) = self.total_time_row {
            let max_total = (self.spec.time.max_total - total).max(self.layout.phases as f64 * MIN_REMAINING_PHASE);
            self.problem.set_constraint_bounds(row, f64::NEG_INFINITY, max_total)?;
        }
        Ok(())
    }

    /// Moves the plan-tracking costs' references (`CostWeights::plan_tracking`,
    /// `plan_tracking_velocity` and `plan_timing`) in place: `states` one per knot but the
    /// first, `durations` one per phase (ignored where the timing is not weighted). The NLP keeps its structure, and the next
    /// solve draws each knot and phase to its new reference. Refused where the cost is not
    /// weighted, for the wrong number of values, or values not finite.
    pub fn set_plan_reference(&self, states: &[State], durations: &[f64]) -> Result<(), TranscriptionError> {
        let r = &self.plan_references;
        if r.states.is_empty() {
            return Err(TranscriptionError::Structure(
                "the segment has no plan-tracking cost (weights.plan_tracking is 0)".into(),
            ));
        }
        if states.len() != r.states.len() || states.iter().any(|s| !(s.pose.is_finite() && s.velocity.is_finite())) {
            return Err(TranscriptionError::Start(format!(
                "a plan reference needs {} finite states (one per knot but the first), got {}",
                r.states.len(),
                states.len()
            )));
        }
        if !r.durations.is_empty() && (durations.len() != r.durations.len() || durations.iter().any(|d| !d.is_finite()))
        {
            return Err(TranscriptionError::Start(format!(
                "a plan reference needs {} finite durations (one per phase), got {durations:?}",
                r.durations.len()
            )));
        }
        for (cell, state) in r.states.iter().zip(states) {
            let (p, v) = (state.pose.to_array(), state.velocity.to_array());
            cell.set([p[0], p[1], p[2], v[0], v[1], v[2]]);
        }
        for (cell, d) in r.durations.iter().zip(durations) {
            cell.set([*d]);
        }
        Ok(())
    }

    /// Goes on with each flight under way at the start as solution `x` (the seed) has it: a
    /// free end-effector's polar rates at knot 0 held at `x`'s (within their bounds), and the
    /// clearance it must keep at the first phase's knots eased to no more than `x` has there
    /// (and the margin at most). A tick's segment starts mid-flight: rates left free there
    /// would let the plan start the hand off at a speed it does not have (measured: a hand
    /// just let go planned to leave at 3 m/s, and pushed the object 120 N while it braked), and
    /// a margin at every knot of a phase whose knots crowd into what is left of it would hold
    /// the phase as long as a flight from the surface takes, tick after tick. In place (bounds
    /// only).
    pub fn continue_flights(&mut self, x: &[f64]) -> Result<(), TranscriptionError> {
        if x.len() != self.problem.num_variables() {
            return Err(TranscriptionError::SeedSize { found: x.len(), expected: self.problem.num_variables() });
        }
        // Held to within this of the seed's (equal bounds would be another structure).
        let hold = 1e-9;
        for &(j, (lo, hi)) in &self.first_rates {
            let v = x[j].clamp(lo + hold, hi - hold);
            self.problem.set_variable_bounds(j, v - hold, v + hold)?;
        }
        let margin = self.spec.free_margin;
        for &(row, [beta, rho]) in &self.first_clearances {
            let clearance = x[rho] - self.spline.radius(x[beta]);
            self.problem.set_constraint_bounds(row, margin.min(clearance), f64::INFINITY)?;
        }
        Ok(())
    }

    /// Moves the external wrench the dynamics take (world frame `[f_x, f_z, τ]`, N and N·m)
    /// in place. Refused where the options did not ask for one, or for one not finite.
    pub fn set_external_wrench(&self, wrench: [f64; 3]) -> Result<(), TranscriptionError> {
        let Some(external) = &self.external else {
            return Err(TranscriptionError::Structure(
                "the segment's dynamics take no external wrench (options.external_wrench is off)".into(),
            ));
        };
        if wrench.iter().any(|w| !w.is_finite()) {
            return Err(TranscriptionError::Start(format!("an external wrench must be finite, got {wrench:?}")));
        }
        external.set(wrench);
        Ok(())
    }

    /// Where solution `x` has the segment at the start of phase `p`: the object's state, each
    /// end-effector in contact in phase `p` at its angle, each free one at its polar position.
    pub fn start_of_phase(&self, x: &[f64], p: usize) -> Result<SegmentStart, TranscriptionError> {
        let l = &self.layout;
        if p >= l.phases || x.len() != self.problem.num_variables() {
            return Err(TranscriptionError::Start(format!(
                "no phase {p} in a segment of {} phases, or a solution of {} values for {}",
                l.phases,
                x.len(),
                self.problem.num_variables()
            )));
        }
        let k = p * l.intervals;
        let get = |v: [usize; 3]| [x[v[0]], x[v[1]], x[v[2]]];
        let state = State { pose: Pose::from_array(get(l.pose[k])), velocity: Twist::from_array(get(l.velocity[k])) };
        let end_effectors = (0..self.spec.sides.len())
            .map(|e| match l.runs[e].iter().find(|r| r.phases().0 <= p && p <= r.phases().1) {
                Some(Run::Contact { beta, .. }) => EndEffectorStart::Contact { beta: x[*beta] },
                Some(Run::Free { knots, polar, .. }) => {
                    let q = polar[k - knots.0];
                    EndEffectorStart::Free { beta: x[q[0]], rho: x[q[1]] }
                }
                None => self.spec.start.end_effectors[e],
            })
            .collect();
        Ok(SegmentStart { state, end_effectors })
    }

    /// The segment from phase `p` on, started where solution `x` has it then
    /// ([`Segment::start_of_phase`]), its total time what `x` leaves of it, with `x`'s values
    /// for those phases as its seed: what a receding horizon goes on with once phase `p − 1`
    /// is over. Phase 0 gives this segment again. [`Segment::window`] to the last phase.
    pub fn tail(&self, x: &[f64], p: usize) -> Result<(Segment, Vec<f64>), TranscriptionError> {
        self.window(x, p, self.layout.phases)
    }

    /// The segment of phases `from..to` only, started where solution `x` has it at phase
    /// `from`: a receding horizon of `to − from` phases. Its goal is `x`'s state at the start
    /// of phase `to` (in the cost: a horizon that ends before the segment does ends on the
    /// way, not at a goal it must reach), or this segment's goal where `to` is its end; its
    /// total time what `x` leaves for those phases; a contact made within it drawn to where
    /// `x` makes it; `x`'s values for those phases as its seed.
    pub fn window(&self, x: &[f64], from: usize, to: usize) -> Result<(Segment, Vec<f64>), TranscriptionError> {
        let l = &self.layout;
        if !(from < to && to <= l.phases) {
            return Err(TranscriptionError::Structure(format!(
                "no window of phases {from}..{to} in a segment of {} phases",
                l.phases
            )));
        }
        let start = self.start_of_phase(x, from)?;
        let outside: f64 = (0..l.phases).filter(|q| !(from..to).contains(q)).map(|q| x[l.durations[q]]).sum();
        let mut spec = self.spec.clone();
        spec.start = start;
        spec.time.max_total = (spec.time.max_total - outside).max(MIN_REMAINING_PHASE * (to - from) as f64);
        spec.structure.rows = spec
            .structure
            .rows
            .iter()
            .map(|r| StructureRow { end_effector: r.end_effector, in_contact: r.in_contact[from..to].to_vec() })
            .collect();
        if to < l.phases {
            let end = self.start_of_phase(x, to)?.state;
            spec.goal = crate::model::Goal { pose: end.pose, velocity: end.velocity, as_constraint: false };
            // Each end-effector's last contact run in the window: drawn to where x has it when
            // the window makes it, else to nothing (a target of a landing after the window
            // would pull an earlier contact).
            spec.contact_targets = (0..spec.sides.len())
                .map(|e| {
                    let last = l.runs[e]
                        .iter()
                        .rev()
                        .find(|r| matches!(r, Run::Contact { .. }) && r.phases().0 < to && r.phases().1 >= from);
                    match last {
                        Some(Run::Contact { phases, beta, .. }) if phases.0 > from => Some(x[*beta]),
                        _ => None,
                    }
                })
                .collect();
            spec.contact_windows = vec![None; spec.sides.len()];
        }
        let window = Segment::new(spec, self.options.clone())?;
        let mut seed = window.problem.initial_point().to_vec();
        self.map_seed(x, from, &window, &mut seed)?;
        let (lo, hi) = window.problem.variable_bounds();
        for (j, v) in seed.iter_mut().enumerate() {
            *v = v.clamp(lo[j], hi[j]);
        }
        Ok((window, seed))
    }

    /// The seed of `tail`, a segment built as [`Segment::tail`] builds the one from phase `p`
    /// on, from this segment's solution `x` (within the tail's bounds).
    pub fn tail_seed(&self, x: &[f64], p: usize, tail: &Segment) -> Result<Vec<f64>, TranscriptionError> {
        let mut seed = tail.problem.initial_point().to_vec();
        self.map_seed(x, p, tail, &mut seed)?;
        let (lo, hi) = tail.problem.variable_bounds();
        for (j, v) in seed.iter_mut().enumerate() {
            *v = v.clamp(lo[j], hi[j]);
        }
        Ok(seed)
    }

    /// Writes into `seed` (a vector of `into`'s variables) each of `into`'s variables that
    /// this segment's solution `x` has, `into`'s phase q being this segment's phase `p + q`
    /// (its knot k this one's knot k + p n): the part of a window another window shares, say.
    /// Variables of phases this segment does not have are left as they are. Refused for
    /// segments of other intervals or end-effectors, or vectors of the wrong sizes.
    pub fn map_seed(&self, x: &[f64], p: usize, into: &Segment, seed: &mut [f64]) -> Result<(), TranscriptionError> {
        let l = &self.layout;
        let t = &into.layout;
        if x.len() != self.problem.num_variables() {
            return Err(TranscriptionError::SeedSize { found: x.len(), expected: self.problem.num_variables() });
        }
        if seed.len() != into.problem.num_variables() {
            return Err(TranscriptionError::SeedSize { found: seed.len(), expected: into.problem.num_variables() });
        }
        if t.intervals != l.intervals || into.spec.sides != self.spec.sides || p > l.phases {
            return Err(TranscriptionError::Structure(format!(
                "phase {p} on of a segment of {} phases of {} intervals cannot seed one of {} intervals",
                l.phases, l.intervals, t.intervals
            )));
        }
        let shift = p * l.intervals;
        let shared_phases = t.phases.min(l.phases - p);
        for q in 0..shared_phases {
            seed[t.durations[q]] = x[l.durations[p + q]];
        }
        let shared_knots = t.knots().min(l.knots().saturating_sub(shift));
        for k in 0..shared_knots {
            for d in 0..3 {
                seed[t.pose[k][d]] = x[l.pose[k + shift][d]];
                seed[t.velocity[k][d]] = x[l.velocity[k + shift][d]];
                seed[t.acceleration[k][d]] = x[l.acceleration[k + shift][d]];
            }
        }
        for (e, runs) in t.runs.iter().enumerate() {
            for run in runs {
                let (phases, knots) = (run.phases(), run.knots());
                if phases.0 >= shared_phases {
                    continue;
                }
                let here = l.runs[e].iter().find(|r| r.phases().0 <= phases.0 + p && phases.0 + p <= r.phases().1);
                // Knot i of the run is knot knots.0 + i of `into`, knot knots.0 + i + shift
                // here, where the run here holds it.
                let held = |kn: (usize, usize), i: usize| {
                    let k = knots.0 + i + shift;
                    (kn.0 <= k && k <= kn.1).then(|| k - kn.0)
                };
                match (run, here) {
                    (Run::Contact { beta, forces, .. }, Some(Run::Contact { beta: b, forces: f, knots: kn, .. })) => {
                        seed[*beta] = x[*b];
                        for (i, force) in forces.iter().enumerate() {
                            if let Some(j) = held(*kn, i) {
                                seed[force[0]] = x[f[j][0]];
                                seed[force[1]] = x[f[j][1]];
                            }
                        }
                    }
                    (Run::Free { polar, .. }, Some(Run::Free { polar: q, knots: kn, .. })) => {
                        for (i, v) in polar.iter().enumerate() {
                            if let Some(j) = held(*kn, i) {
                                for c in 0..4 {
                                    seed[v[c]] = x[q[j][c]];
                                }
                            }
                        }
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }

    /// The plan of solution `x` with its knot times from `t0`: what a receding horizon
    /// predicts from a tick at `t0`.
    pub fn prediction(&self, x: &[f64], t0: f64, origin: SegmentOrigin) -> Result<Plan, TranscriptionError> {
        if x.len() != self.problem.num_variables() {
            return Err(TranscriptionError::SeedSize { found: x.len(), expected: self.problem.num_variables() });
        }
        Ok(self.plan_of(x, t0, origin))
    }

    /// Solution `x` resampled `dt` later: the seed of a tick `dt` after the one that solved
    /// `x` (the first phase `dt` shorter, the later ones as they were; see
    /// [`Segment::shifted`]). Refused unless `0 < dt <` the first phase's duration.
    pub fn shifted_seed(&self, x: &[f64], dt: f64) -> Result<Vec<f64>, TranscriptionError> {
        let l = &self.layout;
        if x.len() != self.problem.num_variables() {
            return Err(TranscriptionError::SeedSize { found: x.len(), expected: self.problem.num_variables() });
        }
        let first = x[l.durations[0]];
        if !(dt > 0.0 && dt < first) {
            return Err(TranscriptionError::Start(format!(
                "a shift must be a positive time shorter than the first phase's {first} s, not {dt} s"
            )));
        }
        let times = self.knot_times(x);
        let n = l.intervals;
        // New knot k of the first phase sits at dt + k (T₀ − dt)/n on the old timeline; later
        // knots keep their times.
        let at = |k: usize| -> Between {
            let tau = dt + k as f64 * (first - dt) / n as f64;
            let i = times[..=n].partition_point(|t| *t <= tau).saturating_sub(1).min(n - 1);
            let h = times[i + 1] - times[i];
            Between { i, h, s: ((tau - times[i]) / h).clamp(0.0, 1.0) }
        };
        let mut seed = x.to_vec();
        seed[l.durations[0]] = first - dt;
        for k in 0..=n {
            let b = at(k);
            resample_object(l, x, &mut seed, k, b);
            for runs in &l.runs {
                for run in runs {
                    resample_run(run, x, &mut seed, k, b);
                }
            }
        }
        Ok(seed)
    }

    /// This segment started `dt` later along its solution `x`: the object's state and each
    /// free end-effector where `x` has them at `dt` (contacts keep their angles), the goal
    /// and everything else unchanged — with the seed for it, `x` resampled at the new knot
    /// times (the first phase `dt` shorter, the later ones as they were). The new NLP has
    /// this one's structure ([`crate::nlp::Problem::same_structure`]): a solver set up for
    /// this one serves it (`Sqp::rebind`), and `x`'s multipliers fit it row for row.
    ///
    /// Between knots the object moves on the cubic its pose and velocity define (exact under
    /// the acceleration linear in time the transcription integrates), a free end-effector on
    /// the cubic of its polar coordinates and rates; accelerations, rates and forces are
    /// interpolated linearly.
    pub fn shifted(&self, x: &[f64], dt: f64) -> Result<(Segment, Vec<f64>), TranscriptionError> {
        let l = &self.layout;
        if x.len() != self.problem.num_variables() {
            return Err(TranscriptionError::SeedSize { found: x.len(), expected: self.problem.num_variables() });
        }
        let first = x[l.durations[0]];
        let (lo, _) = self.problem.variable_bounds();
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(TranscriptionError::Start(format!("a shift must be a positive time, not {dt} s")));
        }
        if first - dt < lo[l.durations[0]] {
            return Err(TranscriptionError::Start(format!(
                "cannot shift by {dt} s: the first phase lasts {first} s and may not be shorter than {} s",
                lo[l.durations[0]]
            )));
        }
        let seed = self.shifted_seed(x, dt)?;
        let state = State {
            pose: Pose::from_array(l.pose[0].map(|v| seed[v])),
            velocity: Twist::from_array(l.velocity[0].map(|v| seed[v])),
        };
        let end_effectors = (0..self.spec.sides.len())
            .map(|e| match (l.contact_at(e, 0), l.free_at(e, 0)) {
                (Some((beta, _)), _) => EndEffectorStart::Contact { beta: seed[beta] },
                (None, Some(q)) => EndEffectorStart::Free { beta: seed[q[0]], rho: seed[q[1]] },
                (None, None) => self.spec.start.end_effectors[e],
            })
            .collect();
        let mut spec = self.spec.clone();
        spec.start = SegmentStart { state, end_effectors };
        let shifted = Segment::new(spec, self.options.clone())?;
        Ok((shifted, seed))
    }
}

/// The object's pose, velocity and acceleration at new knot `k` of the first phase.
fn resample_object(l: &Layout, x: &[f64], seed: &mut [f64], k: usize, b: Between) {
    let (a, c) = (b.i, b.i + 1);
    for j in 0..3 {
        let (pa, pc) = (x[l.pose[a][j]], x[l.pose[c][j]]);
        let (va, vc) = (x[l.velocity[a][j]], x[l.velocity[c][j]]);
        seed[l.pose[k][j]] = b.cubic(pa, pc, va, vc);
        seed[l.velocity[k][j]] = b.cubic_rate(pa, pc, va, vc);
        seed[l.acceleration[k][j]] = b.linear(x[l.acceleration[a][j]], x[l.acceleration[c][j]]);
    }
}

/// A run's variables at new knot `k` of the first phase, when the run holds that knot and
/// the two old knots around it.
fn resample_run(run: &Run, x: &[f64], seed: &mut [f64], k: usize, b: Between) {
    let (a, c) = (b.i, b.i + 1);
    match run {
        Run::Contact { knots, forces, .. } if knots.0 <= a && c <= knots.1 && k >= knots.0 && k <= knots.1 => {
            let (fa, fc, fk) = (forces[a - knots.0], forces[c - knots.0], forces[k - knots.0]);
            for j in 0..2 {
                seed[fk[j]] = b.linear(x[fa[j]], x[fc[j]]);
            }
        }
        Run::Free { knots, polar, .. } if knots.0 <= a && c <= knots.1 && k >= knots.0 && k <= knots.1 => {
            let (qa, qc, qk) = (polar[a - knots.0], polar[c - knots.0], polar[k - knots.0]);
            for j in 0..2 {
                let (va, vc, ra, rc) = (x[qa[j]], x[qc[j]], x[qa[j + 2]], x[qc[j + 2]]);
                seed[qk[j]] = b.cubic(va, vc, ra, rc);
                seed[qk[j + 2]] = b.linear(ra, rc);
            }
        }
        _ => {}
    }
}
