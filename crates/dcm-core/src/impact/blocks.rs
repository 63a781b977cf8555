//! The blocks the impact transcription is assembled from: each a residual on a few local
//! variables along the line of approach (positions in m, velocities in m/s, forces as the
//! object's acceleration f/M in m/s²), its local layout documented on it.

use crate::nlp::Residual;
use crate::scalar::Scalar;

/// Integration of a double integrator over one interval of a phase of duration `T` split into
/// `knots` intervals, exact when the acceleration is linear in time over the interval (what the
/// plan's interpolation and a playback of it assume). Local variables:
/// `[T, p_i, v_i, a_i, p_j, v_j, a_j]`. Rows: `p_j − p_i − h v_i − h²/6 (2a_i + a_j)` and
/// `v_j − v_i − h/2 (a_i + a_j)`, `h = T / knots`.
pub(crate) struct Integration {
    pub knots: f64,
}

impl Residual for Integration {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let h = x[0] * (1.0 / self.knots);
        let (pi, vi, ai, pj, vj, aj) = (x[1], x[2], x[3], x[4], x[5], x[6]);
        out[0] = pj - pi - h * vi - h * h * (1.0 / 6.0) * (ai * 2.0 + aj);
        out[1] = vj - vi - h * 0.5 * (ai + aj);
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 0), (0, 2), (0, 3), (0, 6)])
    }
}

/// The same with no acceleration (the object coasting before contact). Local variables:
/// `[T, p_i, v_i, p_j, v_j]`. Rows: `p_j − p_i − h v_i`, `v_j − v_i`.
pub(crate) struct Coast {
    pub knots: f64,
}

impl Residual for Coast {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let h = x[0] * (1.0 / self.knots);
        out[0] = x[3] - x[1] - h * x[2];
        out[1] = x[4] - x[2];
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 2)])
    }
}

/// The critically damped force transmission of one controller stage (SPEC §6),
/// `f̈ = α² (f_d − f) − 2α ḟ`, over one interval with the set-point `f_d` held, integrated by the
/// same rule as [`Integration`] with `f̈` at both ends from the stage's `α`. Local variables:
/// `[T, α, f_d, f_i, ḟ_i, f_j, ḟ_j]`; rows as [`Integration`]'s for `(f, ḟ, f̈)`.
pub(crate) struct Transmission {
    pub knots: f64,
}

impl Transmission {
    fn rate<T: Scalar>(alpha: T, target: T, f: T, df: T) -> T {
        alpha * alpha * (target - f) - alpha * df * 2.0
    }
}

impl Residual for Transmission {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let h = x[0] * (1.0 / self.knots);
        let (alpha, target, fi, dfi, fj, dfj) = (x[1], x[2], x[3], x[4], x[5], x[6]);
        let (ai, aj) = (Self::rate(alpha, target, fi, dfi), Self::rate(alpha, target, fj, dfj));
        out[0] = fj - fi - h * dfi - h * h * (1.0 / 6.0) * (ai * 2.0 + aj);
        out[1] = dfj - dfi - h * 0.5 * (ai + aj);
    }
}

/// The impact-agnostic contact condition at one knot: the relaxed complementarity
/// `f · gap ≤ ε` between the force and the gap `p_object − p_end_effector − half_width`, both
/// non-negative by their own bounds. Local variables: `[p_object, p_end_effector, f]`.
pub(crate) struct Complementarity {
    pub half_width: f64,
}

impl Residual for Complementarity {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x[2] * (x[0] - x[1] - self.half_width);
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 2), (1, 2)])
    }
}

/// A weighted integral of a squared quantity over one interval by the trapezoidal rule:
/// `w h (q_i² + q_j²) / 2`. Local variables: `[T, q_i, q_j]`.
pub(crate) struct SquaredIntegral {
    pub knots: f64,
    pub weight: f64,
}

impl Residual for SquaredIntegral {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let h = x[0] * (1.0 / self.knots);
        out[0] = h * (x[1] * x[1] + x[2] * x[2]) * (0.5 * self.weight);
    }
}

/// How far a stage's set-point leads the force it produces, over one interval:
/// `w h (f_d − (f_i + f_j)/2)²`. A soft stage (small α) has to lead by more to shape the same
/// force, so this is what makes softness cost something. Local variables: `[T, f_d, f_i, f_j]`.
pub(crate) struct Lead {
    pub knots: f64,
    pub weight: f64,
}

impl Residual for Lead {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let h = x[0] * (1.0 / self.knots);
        let lead = x[1] - (x[2] + x[3]) * 0.5;
        out[0] = h * lead * lead * self.weight;
    }
}

/// `w (x₀ − x₁ − offset)²`: a squared difference (the end-effector's velocity against the
/// object's at the impact; a stage's α against a preferred value with `x₁` absent).
pub(crate) struct SquaredDifference {
    pub weight: f64,
    pub offset: f64,
}

impl Residual for SquaredDifference {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let d = if x.len() > 1 { x[0] - x[1] - self.offset } else { x[0] - self.offset };
        out[0] = d * d * self.weight;
    }
}

/// `Σ wᵢ xᵢ` (linear): a weighted sum (the time spent, the span of the phases, a gap).
pub(crate) struct WeightedSum {
    pub weights: Vec<f64>,
}

impl Residual for WeightedSum {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x.iter().zip(&self.weights).fold(T::from(0.0), |s, (v, w)| s + *v * *w);
    }
    fn is_linear(&self) -> bool {
        true
    }
}
