//! The object boundary as a closed, periodic cubic spline in polar form, `p(β) = r(β)·[cos β, sin β]`.

use std::f64::consts::TAU;

use crate::geometry::Vec2;
use crate::scalar::Scalar;

/// A closed periodic cubic spline `r(β)` over the polar angle, C² everywhere including across
/// β = 0 ≡ 2π.
///
/// Knots may be spaced unevenly (boundary samples rarely come at even angles). Evaluation
/// accepts any real β: it is wrapped into one period in a way that keeps derivatives, so an
/// optimiser may let a contact angle drift past 2π.
#[derive(Clone, Debug, PartialEq)]
pub struct PolarSpline {
    /// Knot angles, strictly increasing, spanning less than one period from `knots[0]`.
    knots: Vec<f64>,
    /// Per segment `k`: `r = c0 + c1·s + c2·s² + c3·s³` with `s = β − knots[k]`.
    coefficients: Vec<[f64; 4]>,
}

/// Where on the boundary a polar angle lands, with everything the transcriptions need about
/// that place, and the derivatives of each quantity with respect to β.
#[derive(Clone, Copy, Debug)]
pub struct BoundaryPoint<T> {
    /// Polar radius `r(β)`.
    pub radius: T,
    /// `dr/dβ`.
    pub d_radius: T,
    /// Surface point in the object frame.
    pub point: Vec2<T>,
    /// `dp/dβ`.
    pub d_point: Vec2<T>,
    /// Unit tangent, pointing in the direction of increasing β (counter-clockwise).
    pub tangent: Vec2<T>,
    /// `dt/dβ`.
    pub d_tangent: Vec2<T>,
    /// Outward unit normal.
    pub normal: Vec2<T>,
    /// `dn/dβ`.
    pub d_normal: Vec2<T>,
}

/// Why a spline could not be fitted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SplineFitError {
    /// Fewer than three samples.
    #[error("a closed spline needs at least 3 samples, got {0}")]
    TooFewSamples(usize),
    /// A sample is NaN or infinite.
    #[error("sample {0} is not a finite number")]
    NotFinite(usize),
    /// Angles are not strictly increasing within one period.
    #[error("sample angles must increase strictly within one turn (sample {0})")]
    NotIncreasing(usize),
    /// A radius is zero or negative.
    #[error("sample {0} has a radius that is not positive")]
    NonPositiveRadius(usize),
}

impl PolarSpline {
    /// Fits the interpolating periodic cubic spline through `(β_k, r_k)`.
    ///
    /// The angles must increase strictly and span less than one turn (`β_last < β_0 + 2π`).
    pub fn fit(angles: &[f64], radii: &[f64]) -> Result<Self, SplineFitError> {
        let n = angles.len().min(radii.len());
        if n < 3 {
            return Err(SplineFitError::TooFewSamples(n));
        }
        for i in 0..n {
            if !angles[i].is_finite() || !radii[i].is_finite() {
                return Err(SplineFitError::NotFinite(i));
            }
            if radii[i] <= 0.0 {
                return Err(SplineFitError::NonPositiveRadius(i));
            }
            if i > 0 && angles[i] <= angles[i - 1] {
                return Err(SplineFitError::NotIncreasing(i));
            }
        }
        if angles[n - 1] >= angles[0] + TAU {
            return Err(SplineFitError::NotIncreasing(n - 1));
        }
        let knots = angles[..n].to_vec();
        let h: Vec<f64> =
            (0..n).map(|k| if k + 1 < n { knots[k + 1] - knots[k] } else { knots[0] + TAU - knots[k] }).collect();
        let slope: Vec<f64> = (0..n).map(|k| (radii[(k + 1) % n] - radii[k]) / h[k]).collect();
        // Second derivatives M_k from the cyclic tridiagonal continuity system
        // h_{k-1}·M_{k-1} + 2(h_{k-1}+h_k)·M_k + h_k·M_{k+1} = 6(δ_k − δ_{k−1}).
        let sub: Vec<f64> = (0..n).map(|k| h[(k + n - 1) % n]).collect();
        let diag: Vec<f64> = (0..n).map(|k| 2.0 * (h[(k + n - 1) % n] + h[k])).collect();
        let sup: Vec<f64> = h.clone();
        let rhs: Vec<f64> = (0..n).map(|k| 6.0 * (slope[k] - slope[(k + n - 1) % n])).collect();
        let m = solve_cyclic_tridiagonal(&sub, &diag, &sup, &rhs);
        let coefficients = (0..n)
            .map(|k| {
                let (mk, mk1) = (m[k], m[(k + 1) % n]);
                [radii[k], slope[k] - h[k] * (2.0 * mk + mk1) / 6.0, mk / 2.0, (mk1 - mk) / (6.0 * h[k])]
            })
            .collect();
        Ok(Self { knots, coefficients })
    }

    /// A spline of constant radius (a circle about the origin).
    pub fn constant(radius: f64, knots: usize) -> Result<Self, SplineFitError> {
        let n = knots.max(3);
        let angles: Vec<f64> = (0..n).map(|k| TAU * k as f64 / n as f64).collect();
        Self::fit(&angles, &vec![radius; n])
    }

    /// Knot angles.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// Per segment `k`, `[c0, c1, c2, c3]` of `r = c0 + c1·s + c2·s² + c3·s³`, `s = β − knots[k]`
    /// (for exporting the shape to other tools).
    pub fn coefficients(&self) -> &[[f64; 4]] {
        &self.coefficients
    }

    /// `r, dr/dβ, d²r/dβ²` at any angle.
    pub fn radius_derivatives<T: Scalar>(&self, beta: T) -> [T; 3] {
        let period = ((beta.re() - self.knots[0]) / TAU).floor();
        let wrapped = beta - period * TAU;
        let w = wrapped.re();
        // Index of the last knot at or before w (the first knot is at or before w by wrapping).
        let k = self.knots.partition_point(|&b| b <= w).saturating_sub(1);
        let [c0, c1, c2, c3] = self.coefficients[k];
        let s = wrapped - self.knots[k];
        let r = ((s * c3 + c2) * s + c1) * s + c0;
        let dr = (s * (3.0 * c3) + 2.0 * c2) * s + c1;
        let ddr = s * (6.0 * c3) + 2.0 * c2;
        [r, dr, ddr]
    }

    /// Curvature of the boundary at `beta` (1/m): `(r² + 2r'² − r r'') / (r² + r'²)^{3/2}`.
    pub fn curvature(&self, beta: f64) -> f64 {
        let [r, dr, ddr] = self.radius_derivatives(beta);
        (r * r + 2.0 * dr * dr - r * ddr) / (r * r + dr * dr).powf(1.5)
    }

    /// Polar radius at `beta`.
    pub fn radius<T: Scalar>(&self, beta: T) -> T {
        self.radius_derivatives(beta)[0]
    }

    /// Surface point at `beta` in the object frame.
    pub fn point<T: Scalar>(&self, beta: T) -> Vec2<T> {
        Vec2::polar(beta).scale(self.radius(beta))
    }

    /// Point, tangent and outward normal at `beta`, each with its derivative in β.
    pub fn boundary<T: Scalar>(&self, beta: T) -> BoundaryPoint<T> {
        let [r, dr, ddr] = self.radius_derivatives(beta);
        let u = Vec2::polar(beta);
        let u_perp = u.perp();
        let point = u.scale(r);
        // p' = r'u + r u⊥ ;  p'' = (r'' − r)u + 2r' u⊥   (u' = u⊥, u⊥' = −u)
        let d_point = u.scale(dr) + u_perp.scale(r);
        let dd_point = u.scale(ddr - r) + u_perp.scale(dr * 2.0);
        let speed = d_point.norm();
        let tangent = d_point.scale(speed.recip());
        // t' = (p'' − t (t·p'')) / |p'|
        let d_tangent = (dd_point - tangent.scale(tangent.dot(dd_point))).scale(speed.recip());
        // Counter-clockwise boundary: the outward normal is the tangent turned by −90°.
        let normal = Vec2::new(tangent.z, -tangent.x);
        let d_normal = Vec2::new(d_tangent.z, -d_tangent.x);
        BoundaryPoint { radius: r, d_radius: dr, point, d_point, tangent, d_tangent, normal, d_normal }
    }

    /// The boundary sampled at `n` evenly spaced angles (for plots and checks).
    pub fn sample(&self, n: usize) -> Vec<Vec2> {
        (0..n).map(|i| self.point(TAU * i as f64 / n as f64)).collect()
    }

    /// Largest radius over the boundary (sampled finely between knots).
    pub fn max_radius(&self) -> f64 {
        self.sample_radii().fold(0.0, f64::max)
    }

    /// Smallest radius over the boundary (sampled finely between knots).
    pub fn min_radius(&self) -> f64 {
        self.sample_radii().fold(f64::INFINITY, f64::min)
    }

    fn sample_radii(&self) -> impl Iterator<Item = f64> + '_ {
        let n = self.knots.len();
        (0..n).flat_map(move |k| {
            let a = self.knots[k];
            let b = if k + 1 < n { self.knots[k + 1] } else { self.knots[0] + TAU };
            (0..8).map(move |j| self.radius(a + (b - a) * j as f64 / 8.0))
        })
    }
}

/// Solves a tridiagonal system with wrap-around corners (`sub[0]` couples row 0 to the last
/// unknown, `sup[n−1]` the last row to the first) by the Sherman–Morrison correction of the
/// Thomas algorithm. The spline system is strictly diagonally dominant, so no pivoting is needed.
fn solve_cyclic_tridiagonal(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = diag.len();
    let corner_top = sub[0]; // A[0][n−1]
    let corner_bottom = sup[n - 1]; // A[n−1][0]
    let gamma = -diag[0];
    let mut b = diag.to_vec();
    b[0] -= gamma;
    b[n - 1] -= corner_bottom * corner_top / gamma;
    let x = solve_tridiagonal(sub, &b, sup, rhs);
    let mut u = vec![0.0; n];
    u[0] = gamma;
    u[n - 1] = corner_bottom;
    let z = solve_tridiagonal(sub, &b, sup, &u);
    let factor = (x[0] + corner_top * x[n - 1] / gamma) / (1.0 + z[0] + corner_top * z[n - 1] / gamma);
    x.iter().zip(&z).map(|(xi, zi)| xi - factor * zi).collect()
}

/// Thomas algorithm; `sub[0]` and `sup[n−1]` are ignored.
fn solve_tridiagonal(sub: &[f64], diag: &[f64], sup: &[f64], rhs: &[f64]) -> Vec<f64> {
    let n = diag.len();
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    c[0] = sup[0] / diag[0];
    d[0] = rhs[0] / diag[0];
    for i in 1..n {
        let denom = diag[i] - sub[i] * c[i - 1];
        c[i] = if i + 1 < n { sup[i] / denom } else { 0.0 };
        d[i] = (rhs[i] - sub[i] * d[i - 1]) / denom;
    }
    for i in (0..n - 1).rev() {
        d[i] -= c[i] * d[i + 1];
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// An uneven, wobbly star-shaped boundary for the property tests.
    fn wobbly() -> PolarSpline {
        let angles: Vec<f64> = (0..23).map(|k| TAU * (k as f64 + 0.3 * (k as f64).sin()) / 23.0).collect();
        let radii: Vec<f64> = angles.iter().map(|a| 0.4 + 0.1 * (3.0 * a).cos() + 0.03 * (5.0 * a).sin()).collect();
        PolarSpline::fit(&angles, &radii).expect("valid samples")
    }

    fn central<F: Fn(f64) -> Vec2>(f: F, beta: f64) -> Vec2 {
        let h = 1e-6;
        (f(beta + h) - f(beta - h)).scale(1.0 / (2.0 * h))
    }

    /// Central differences of the normal's derivative lose accuracy within a step of a knot,
    /// where the third derivative of r jumps; the tests compare away from knots.
    fn away_from_knots(s: &PolarSpline, beta: f64) -> bool {
        let w = (beta - s.knots()[0]).rem_euclid(TAU) + s.knots()[0];
        s.knots().iter().all(|k| {
            let d = (w - k).abs();
            d.min(TAU - d) > 1e-5
        })
    }

    fn close(a: Vec2, b: Vec2, tol: f64) -> bool {
        (a - b).norm() <= tol * (1.0 + b.norm())
    }

    proptest! {
        /// The curvature's magnitude is how fast the tangent turns per unit of arc length
        /// (|t'| / |p'|, from the boundary's own derivatives); a circle's is 1/r.
        #[test]
        fn the_curvature_is_the_tangents_turning_per_arc_length(beta in 0.0..TAU) {
            let s = wobbly();
            let b = s.boundary(beta);
            let turning = b.d_tangent.norm() / b.d_point.norm();
            prop_assert!((s.curvature(beta).abs() - turning).abs() <= 1e-9 * (1.0 + turning));
            let circle = PolarSpline::constant(0.3, 12).expect("circle");
            prop_assert!((circle.curvature(beta) - 1.0 / 0.3).abs() < 1e-6);
        }
    }

    #[test]
    fn interpolates_its_samples_and_is_periodic() {
        let s = wobbly();
        for (k, &b) in s.knots().iter().enumerate() {
            assert!((s.radius(b) - s.coefficients[k][0]).abs() < 1e-14);
        }
        for beta in [0.1, 1.0, 3.0, 6.0] {
            let [r0, d0, dd0] = s.radius_derivatives(beta);
            let [r1, d1, dd1] = s.radius_derivatives(beta + TAU);
            let [r2, d2, dd2] = s.radius_derivatives(beta - 2.0 * TAU);
            for (a, b) in [(r0, r1), (d0, d1), (dd0, dd1), (r0, r2), (d0, d2), (dd0, dd2)] {
                assert!((a - b).abs() < 1e-9, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn second_derivative_is_continuous_across_knots_and_the_seam() {
        let s = wobbly();
        let eps = 1e-9;
        for &b in s.knots() {
            let left = s.radius_derivatives(b - eps);
            let right = s.radius_derivatives(b + eps);
            for j in 0..3 {
                assert!((left[j] - right[j]).abs() < 1e-6, "jump in derivative {j} at {b}");
            }
        }
    }

    #[test]
    fn dual_numbers_give_the_same_derivative_as_the_analytic_one() {
        use num_dual::{Dual64, first_derivative};
        let s = wobbly();
        for beta in [0.0, 0.7, 2.9, 5.5, 6.2] {
            let (r, dr) = first_derivative(|b: Dual64| s.radius(b), beta);
            let [r_a, dr_a, _] = s.radius_derivatives(beta);
            assert!((r - r_a).abs() < 1e-14 && (dr - dr_a).abs() < 1e-12);
        }
    }

    proptest! {
        #[test]
        fn derivatives_match_central_differences(beta in -7.0f64..14.0) {
            let s = wobbly();
            prop_assume!(away_from_knots(&s, beta));
            let b = s.boundary(beta);
            let tol = 1e-6;
            let fd_r = (s.radius(beta + 1e-6) - s.radius(beta - 1e-6)) / 2e-6;
            prop_assert!((fd_r - b.d_radius).abs() <= tol * (1.0 + b.d_radius.abs()));
            prop_assert!(close(b.d_point, central(|x| s.point(x), beta), tol));
            prop_assert!(close(b.d_tangent, central(|x| s.boundary(x).tangent, beta), tol));
            prop_assert!(close(b.d_normal, central(|x| s.boundary(x).normal, beta), tol));
        }

        #[test]
        fn normals_are_unit_and_outward(beta in 0.0f64..TAU) {
            let s = wobbly();
            let b = s.boundary(beta);
            prop_assert!((b.normal.norm() - 1.0).abs() < 1e-12);
            prop_assert!((b.tangent.norm() - 1.0).abs() < 1e-12);
            prop_assert!(b.normal.dot(b.tangent).abs() < 1e-12);
            // Outward: a small step along the normal leaves the star-shaped region, one against it stays in.
            let out = b.point + b.normal.scale(1e-3);
            let inn = b.point - b.normal.scale(1e-3);
            let angle = |p: Vec2| p.z.atan2(p.x);
            prop_assert!(out.norm() > s.radius(angle(out)));
            prop_assert!(inn.norm() < s.radius(angle(inn)));
        }
    }

    /// Random star-shaped splines: 5 to 30 knots at uneven angles, radii 0.2 to 0.6 m.
    fn random_spline() -> impl Strategy<Value = PolarSpline> {
        (5usize..30).prop_flat_map(|n| {
            (proptest::collection::vec(0.2f64..1.0, n), proptest::collection::vec(0.2f64..0.6, n)).prop_map(
                |(gaps, radii)| {
                    let total: f64 = gaps.iter().sum();
                    let mut angle = 0.0;
                    let angles: Vec<f64> = gaps
                        .iter()
                        .map(|g| {
                            let a = angle;
                            angle += TAU * g / total;
                            a
                        })
                        .collect();
                    PolarSpline::fit(&angles, &radii).expect("valid samples")
                },
            )
        })
    }

    proptest! {
        #[test]
        fn derivatives_match_central_differences_on_random_splines(s in random_spline(), beta in -7.0f64..14.0) {
            prop_assume!(away_from_knots(&s, beta));
            let b = s.boundary(beta);
            prop_assert!(close(b.d_point, central(|x| s.point(x), beta), 1e-6));
            prop_assert!(close(b.d_tangent, central(|x| s.boundary(x).tangent, beta), 1e-6));
            prop_assert!(close(b.d_normal, central(|x| s.boundary(x).normal, beta), 1e-6));
        }

        #[test]
        fn rounded_box_derivatives_match_central_differences(beta in 0.0f64..TAU) {
            let shape = crate::geometry::Shape::rectangle(0.36, 0.64, None).expect("box");
            let s = shape.spline();
            prop_assume!(away_from_knots(s, beta));
            let b = s.boundary(beta);
            prop_assert!(close(b.d_point, central(|x| s.point(x), beta), 1e-6));
            prop_assert!(close(b.d_normal, central(|x| s.boundary(x).normal, beta), 1e-6));
            prop_assert!((b.normal.norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn second_order_dual_numbers_give_the_second_derivative() {
        use num_dual::{Dual2_64, second_derivative};
        let s = wobbly();
        for beta in [0.3, 2.0, 4.4] {
            let (_, d1, d2) = second_derivative(|b: Dual2_64| s.radius(b), beta);
            let [_, dr, ddr] = s.radius_derivatives(beta);
            assert!((d1 - dr).abs() < 1e-12 && (d2 - ddr).abs() < 1e-10);
        }
    }

    #[test]
    fn refuses_bad_samples() {
        assert_eq!(PolarSpline::fit(&[0.0, 1.0], &[1.0, 1.0]), Err(SplineFitError::TooFewSamples(2)));
        assert_eq!(PolarSpline::fit(&[0.0, 1.0, 1.0], &[1.0, 1.0, 1.0]), Err(SplineFitError::NotIncreasing(2)));
        assert_eq!(PolarSpline::fit(&[0.0, 1.0, 2.0], &[1.0, -1.0, 1.0]), Err(SplineFitError::NonPositiveRadius(1)));
        assert_eq!(PolarSpline::fit(&[0.0, 1.0, f64::NAN], &[1.0, 1.0, 1.0]), Err(SplineFitError::NotFinite(2)));
    }
}
