//! A solved segment moved on in time: what a receding-horizon controller re-solves at every
//! tick, warm-started from the last solution.

use super::{EndEffectorStart, Layout, Run, Segment, SegmentStart, TranscriptionError};
use crate::model::{Pose, State, Twist};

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
