//! A plan's segments as problems again: each solved segment of a [`Plan`] rebuilt as the
//! [`Segment`] it is a solution of — its structure, start, end and knots read off the plan,
//! its physics from the task — with the plan's values as the solution vector. What a
//! controller re-solves at control rate, for any plan dcm made for the task (a plan file
//! too), without the planner's own problems travelling with the plan.

use super::{
    EndEffectorStart, Run, Segment, SegmentSpec, SegmentStart, SolvedSegment, TranscriptionError, TranscriptionOptions,
    planning_cone,
};
use crate::model::{Goal, State, Structure, StructureRow, Task};
use crate::plan::{Plan, SegmentOrigin};

/// How near (s) a knot must be to a phase boundary to count as on it.
const ON_KNOT: f64 = 1e-6;

/// Every segment of `plan` the trajectory optimisation solved, as a [`SolvedSegment`] for
/// `task` (its start the plan's time where it begins). Holds and fallbacks (no solve, nothing
/// to solve again) are left out: the plan's time between the segments returned is theirs. The
/// options are the task's ([`TranscriptionOptions::for_task`]) with the plan's knots per phase
/// and without the planner's corridor (a controller tracks the plan itself). Refused for a plan
/// of another object or end-effectors, or one whose segments do not fall on its knots and
/// phases.
pub fn solved_segments(task: &Task, plan: &Plan) -> Result<Vec<SolvedSegment>, TranscriptionError> {
    check_plan(task, plan)?;
    plan.segments
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.origin, SegmentOrigin::Solved { .. }))
        .map(|(i, s)| {
            solved_segment(task, plan, s.start, s.end)
                .map_err(|e| TranscriptionError::Start(format!("segment {i} ({}): {e}", s.primitive)))
        })
        .collect()
}

/// Every maximal run of `plan`'s solved segments with no hold or fallback between them and
/// one partner throughout, as one [`SolvedSegment`] for `task` (as [`solved_segments`] makes
/// each): a controller's receding window then runs on across a contact change the planner
/// solved as two segments, instead of shrinking to nothing at the end of each. A run ends where
/// the plan holds, falls back or the partner switches (its goal or gains).
pub fn solved_runs(task: &Task, plan: &Plan) -> Result<Vec<SolvedSegment>, TranscriptionError> {
    check_plan(task, plan)?;
    // (start, end, index of its first segment) of each run.
    let mut runs: Vec<(f64, f64, usize)> = Vec::new();
    for (i, s) in plan.segments.iter().enumerate().filter(|(_, s)| matches!(s.origin, SegmentOrigin::Solved { .. })) {
        match runs.last_mut() {
            Some(run)
                if (s.start - run.1).abs() < ON_KNOT
                    && task.partner_at(s.start - ON_KNOT) == task.partner_at(s.start + ON_KNOT) =>
            {
                run.1 = s.end
            }
            _ => runs.push((s.start, s.end, i)),
        }
    }
    runs.into_iter()
        .map(|(start, end, i)| {
            solved_segment(task, plan, start, end)
                .map_err(|e| TranscriptionError::Start(format!("the run of segments from segment {i}: {e}")))
        })
        .collect()
}

/// Refuses a plan that is not valid, or is for another object or end-effectors than `task`'s.
fn check_plan(task: &Task, plan: &Plan) -> Result<(), TranscriptionError> {
    plan.validate().map_err(|e| TranscriptionError::Start(format!("the plan: {e}")))?;
    if plan.object != task.object.fingerprint() || plan.end_effectors != task.agent.sides() {
        return Err(TranscriptionError::Start(format!(
            "the plan is for object `{}` and end-effectors {:?}, the task has `{}` and {:?}",
            plan.object,
            plan.end_effectors,
            task.object.fingerprint(),
            task.agent.sides()
        )));
    }
    Ok(())
}

/// The segment of `plan` from `start` to `end`, for `task`.
fn solved_segment(task: &Task, plan: &Plan, start: f64, end: f64) -> Result<SolvedSegment, TranscriptionError> {
    let refuse = |why: String| TranscriptionError::Start(why);
    let phases: Vec<&crate::plan::PhaseTiming> =
        plan.phases.iter().filter(|p| p.start >= start - ON_KNOT && p.start < end - ON_KNOT).collect();
    if phases.is_empty() {
        return Err(refuse(format!("no phase between {start} and {end} s")));
    }
    let knots: Vec<&crate::plan::Knot> =
        plan.knots.iter().filter(|k| k.t >= start - ON_KNOT && k.t <= end + ON_KNOT).collect();
    if knots.len() < 2 {
        return Err(refuse(format!("{} knots between {start} and {end} s: a segment needs two at least", knots.len())));
    }
    let intervals = (knots.len() - 1) / phases.len();
    if intervals == 0 || intervals * phases.len() + 1 != knots.len() {
        return Err(refuse(format!("{} knots do not make {} phases of equal intervals", knots.len(), phases.len())));
    }
    for (q, p) in phases.iter().enumerate() {
        if (knots[q * intervals].t - p.start).abs() > ON_KNOT {
            return Err(refuse(format!("phase {q} does not begin on a knot")));
        }
    }
    let sides = plan.end_effectors.clone();
    let structure = Structure {
        rows: sides
            .iter()
            .enumerate()
            .map(|(e, &side)| StructureRow {
                end_effector: side,
                in_contact: phases.iter().map(|p| p.in_contact[e]).collect(),
            })
            .collect(),
    };
    let (first, last) = (knots[0], knots[knots.len() - 1]);
    let end_effectors = (0..sides.len())
        .map(|e| {
            let k = &first.end_effectors[e];
            let q = first.pose.to_object_frame(k.position);
            let near = known_angle(plan, e, start).unwrap_or(0.0);
            let beta = k.contact_angle.unwrap_or_else(|| unwrap_near(q.z.atan2(q.x), near));
            if phases[0].in_contact[e] {
                EndEffectorStart::Contact { beta }
            } else {
                EndEffectorStart::Free { beta: unwrap_near(q.z.atan2(q.x), near), rho: q.norm() }
            }
        })
        .collect();
    // A landing in the segment is drawn to where the plan lands.
    let contact_targets = (0..sides.len())
        .map(|e| {
            let landing = (1..phases.len()).rev().find(|&q| phases[q].in_contact[e] && !phases[q - 1].in_contact[e])?;
            (phases[landing..].iter().all(|p| p.in_contact[e])).then_some(())?;
            knots[landing * intervals].end_effectors[e].contact_angle
        })
        .collect();
    let duration = end - start;
    let spec = SegmentSpec {
        task: plan.task.clone(),
        object: task.object.clone(),
        gravity: task.gravity.acceleration(),
        partner: task.partner_at(start).copied(),
        workspace: task.agent.workspace,
        free_margin: task.agent.free_margin,
        max_force: task.agent.max_force(),
        sides,
        structure,
        time: crate::model::TimeBounds { max_total: task.time.max_total.max(2.0 * duration), ..task.time },
        start: SegmentStart { state: State { pose: first.pose, velocity: first.velocity }, end_effectors },
        goal: Goal { pose: last.pose, velocity: last.velocity, as_constraint: false },
        contact_targets,
        contact_windows: Vec::new(),
    };
    let options = TranscriptionOptions {
        knots_per_phase: intervals,
        object_corridor: None,
        corridor_way: None,
        max_knot_interval: None,
        ..TranscriptionOptions::for_task(task)
    };
    let segment = Segment::new(spec, options)?;
    let x = segment.seed_from_plan(plan, start)?;
    Ok(SolvedSegment { spec: segment.spec().clone(), options: segment.options().clone(), x, start })
}

/// `angle` moved by whole turns to within half a turn of `near`: a polar angle read off a
/// position (in (−π, π]) on the same branch as the plan's contact angles, which go on past a
/// turn as the object turns.
fn unwrap_near(angle: f64, near: f64) -> f64 {
    angle + std::f64::consts::TAU * ((near - angle) / std::f64::consts::TAU).round()
}

/// The contact angle end-effector `e` had last at or before `t` in the plan, else the first
/// it has after.
fn known_angle(plan: &Plan, e: usize, t: f64) -> Option<f64> {
    let angle = |k: &crate::plan::Knot| k.end_effectors.get(e).and_then(|x| x.contact_angle);
    plan.knots.iter().rev().filter(|k| k.t <= t + ON_KNOT).find_map(angle).or_else(|| plan.knots.iter().find_map(angle))
}

impl Segment {
    /// The vector of decision variables that has this segment follow `plan` from its time
    /// `t0`: the phases' durations, and at each knot's time the object's pose and velocity,
    /// each contact's angle and cone coefficients (the plan's force in the planning cone), each
    /// free end-effector's polar coordinates and rates, as the plan has them there; the
    /// object's acceleration from the dynamics under those forces. Within the bounds. Refused
    /// where the plan does not cover the segment's phases from `t0`.
    pub fn seed_from_plan(&self, plan: &Plan, t0: f64) -> Result<Vec<f64>, TranscriptionError> {
        let l = &self.layout;
        let (p_start, p_end) = plan.span().ok_or_else(|| TranscriptionError::Start("an empty plan".into()))?;
        let durations: Vec<f64> = (0..l.phases)
            .map(|q| {
                plan.phases
                    .iter()
                    .filter(|p| p.start >= t0 - ON_KNOT)
                    .nth(q)
                    .map(|p| p.duration)
                    .ok_or_else(|| TranscriptionError::Start(format!("the plan has no phase {q} from {t0} s")))
            })
            .collect::<Result<_, _>>()?;
        let mut x = self.problem.initial_point().to_vec();
        for (q, d) in durations.iter().enumerate() {
            x[l.durations[q]] = *d;
        }
        let mut times = vec![t0];
        for k in 1..l.knots() {
            let q = l.phase_of_interval(k - 1);
            times.push(times[k - 1] + durations[q] / l.intervals as f64);
        }
        if times[times.len() - 1] > p_end + ON_KNOT || t0 < p_start - ON_KNOT {
            return Err(TranscriptionError::Start(format!(
                "the segment's {} s from {t0} s run past the plan's span [{p_start}, {p_end}] s",
                times[times.len() - 1] - t0
            )));
        }
        let cone = planning_cone(&self.spec, &self.options);
        let spline = &self.spline;
        let sample = |t: f64| {
            plan.at(t.clamp(p_start, p_end)).map_err(|e| TranscriptionError::Start(format!("the plan at {t} s: {e}")))
        };
        // The polar coordinates of end-effector e at a sample.
        let polar = |s: &crate::plan::PlanSample, e: usize| {
            let q = s.object_frame_positions[e];
            [q.z.atan2(q.x), q.norm()]
        };
        // Each end-effector's angle at the knot before, to unwrap the next one near it.
        let mut last_beta: Vec<f64> = self.spec.start.end_effectors.iter().map(|s| s.beta()).collect();
        for (k, &t) in times.iter().enumerate() {
            let s = sample(t)?;
            let (pose, velocity) = (s.pose.to_array(), s.velocity.to_array());
            // The forces in the plan at this knot, as the dynamics take them.
            let (mut fx, mut fz, mut torque) = (0.0, 0.0, 0.0);
            for (e, last) in last_beta.iter_mut().enumerate() {
                if let Some((beta, [a1, a2])) = l.contact_at(e, k) {
                    let angle =
                        self.contact_angle_in(plan, e, t).unwrap_or_else(|| unwrap_near(polar(&s, e)[0], *last));
                    x[beta] = angle;
                    *last = angle;
                    let b = spline.boundary(angle);
                    let force = s.forces[e].rotated(-s.pose.phi);
                    let [v1, v2] = cone.edges(b.normal);
                    // force = a₁ v₁ + a₂ v₂, solved for a (the edges are independent).
                    let det = v1.cross(v2);
                    let (c1, c2) =
                        if det.abs() > 1e-12 { (force.cross(v2) / det, v1.cross(force) / det) } else { (0.0, 0.0) };
                    x[a1] = c1.max(0.0);
                    x[a2] = c2.max(0.0);
                    let f = cone.force(b.normal, [x[a1], x[a2]]);
                    torque += b.point.cross(f);
                    let w = f.rotated(s.pose.phi);
                    fx += w.x;
                    fz += w.z;
                }
                if let Some(q) = l.free_at(e, k) {
                    let [beta, rho] = polar(&s, e);
                    // The plan's rates where a knot of it has them, else central differences of
                    // its polar path (a millisecond either side, held inside the plan).
                    let on_knot = plan.knots.iter().find(|kn| (kn.t - t).abs() < ON_KNOT);
                    let rates = match on_knot.and_then(|kn| kn.end_effectors[e].polar_rates) {
                        Some(r) => r,
                        None => {
                            let h = 1e-3;
                            let (a, b) = (sample(t - h)?, sample(t + h)?);
                            let span = (b.t - a.t).max(1e-9);
                            let ([ba, ra], [bb, rb]) = (polar(&a, e), polar(&b, e));
                            let turn = (bb - ba) - std::f64::consts::TAU * ((bb - ba) / std::f64::consts::TAU).round();
                            [turn / span, (rb - ra) / span]
                        }
                    };
                    let beta = unwrap_near(beta, *last);
                    *last = beta;
                    x[q[0]] = beta;
                    x[q[1]] = rho;
                    x[q[2]] = rates[0];
                    x[q[3]] = rates[1];
                }
            }
            if let Some(p) = &self.spec.partner {
                let w = p.wrench(pose, velocity);
                fx += w[0];
                fz += w[1];
                torque += w[2];
            }
            let (m, j) = (self.spec.object.mass, self.spec.object.inertia);
            let acceleration = [fx / m, fz / m - self.spec.gravity, torque / j];
            for d in 0..3 {
                x[l.pose[k][d]] = pose[d];
                x[l.velocity[k][d]] = velocity[d];
                x[l.acceleration[k][d]] = acceleration[d];
            }
        }
        // The plan keeps one knot where two segments meet, the earlier one's: its forces and
        // so the acceleration there are that segment's last, not this one's first. The first
        // knot's acceleration is the one the integration of the first interval asks instead.
        if l.knots() > 1 {
            let h = x[l.durations[0]] / l.intervals as f64;
            for d in 0..3 {
                let (v0, v1, a1) = (x[l.velocity[0][d]], x[l.velocity[1][d]], x[l.acceleration[1][d]]);
                if h > 0.0 {
                    x[l.acceleration[0][d]] = 2.0 * (v1 - v0) / h - a1;
                }
            }
        }
        // And the first knot's forces those that make it, as near the plan's there as the
        // grasp allows (the least change of the cone coefficients, in the cone).
        self.refit_first_forces(&mut x, &cone);
        // A free run's first knot is where the end-effector starts, and each contact run
        // starting the segment keeps its angle: the start's fixed values, not the samples'.
        for (e, start) in self.spec.start.end_effectors.iter().enumerate() {
            match (self.layout.runs[e].iter().find(|r| r.phases().0 == 0), *start) {
                (Some(Run::Contact { beta, .. }), EndEffectorStart::Contact { beta: b }) => x[*beta] = b,
                (Some(Run::Free { polar, .. }), EndEffectorStart::Free { beta, rho }) => {
                    x[polar[0][0]] = beta;
                    x[polar[0][1]] = rho;
                }
                _ => {}
            }
        }
        let (lo, hi) = self.problem.variable_bounds();
        for (j, v) in x.iter_mut().enumerate() {
            *v = v.clamp(lo[j], hi[j]);
        }
        Ok(x)
    }

    /// Changes the first knot's cone coefficients by the least (in norm) that makes the wrench
    /// the dynamics there ask for, given its acceleration, then puts them back in the cone.
    fn refit_first_forces(&self, x: &mut [f64], cone: &crate::friction::FrictionCone) {
        let l = &self.layout;
        let spec = &self.spec;
        let (pose, velocity) = (l.pose[0].map(|v| x[v]), l.velocity[0].map(|v| x[v]));
        let (s, c) = pose[2].sin_cos();
        // The wrench the contacts must make: m a + m g − partner.
        let partner = spec.partner.map_or([0.0; 3], |p| p.wrench(pose, velocity));
        let a = l.acceleration[0].map(|v| x[v]);
        let need = [
            spec.object.mass * a[0] - partner[0],
            spec.object.mass * (a[1] + spec.gravity) - partner[1],
            spec.object.inertia * a[2] - partner[2],
        ];
        // Columns of the grasp matrix (world frame) and the wrench the coefficients make now.
        let mut columns: Vec<(usize, [f64; 3])> = Vec::new();
        let mut made = [0.0; 3];
        for e in 0..spec.sides.len() {
            if let Some((beta, coefficients)) = l.contact_at(e, 0) {
                let b = self.spline.boundary(x[beta]);
                for (edge, j) in cone.edges(b.normal).into_iter().zip(coefficients) {
                    let w = [edge.x * c - edge.z * s, edge.x * s + edge.z * c, b.point.cross(edge)];
                    for d in 0..3 {
                        made[d] += w[d] * x[j];
                    }
                    columns.push((j, w));
                }
            }
        }
        if columns.is_empty() {
            return;
        }
        let r: [f64; 3] = std::array::from_fn(|d| need[d] - made[d]);
        // The least-norm change Gᵀ (G Gᵀ + εI)⁻¹ r (a little regularisation for grasps that
        // cannot make every direction).
        let mut m = [[0.0; 3]; 3];
        for (_, w) in &columns {
            for i in 0..3 {
                for k in 0..3 {
                    m[i][k] += w[i] * w[k];
                }
            }
        }
        for (i, row) in m.iter_mut().enumerate() {
            row[i] += 1e-9;
        }
        let Some(y) = solve3(m, r) else { return };
        for (j, w) in &columns {
            x[*j] = (x[*j] + w[0] * y[0] + w[1] * y[1] + w[2] * y[2]).max(0.0);
        }
    }

    /// The plan's contact angle of end-effector `e` at `t`, from the knot at or before it.
    fn contact_angle_in(&self, plan: &Plan, e: usize, t: f64) -> Option<f64> {
        let i = plan.knots.partition_point(|k| k.t <= t + ON_KNOT).saturating_sub(1);
        plan.knots.get(i)?.end_effectors.get(e)?.contact_angle
    }
}

/// `m y = r` for a 3×3 `m`, by Cramer's rule; `None` when `m` is singular.
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    if d.abs() < 1e-18 {
        return None;
    }
    Some(std::array::from_fn(|col| {
        let mut a = m;
        for (row, v) in a.iter_mut().zip(r) {
            row[col] = v;
        }
        det(a) / d
    }))
}
