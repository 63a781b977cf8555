//! The small blocks the phase-based transcription is assembled from. Each is a residual on a
//! few local variables, written once for every scalar type; their layout of local variables is
//! documented on each.

use std::sync::Arc;

use super::Layout;
use crate::friction::FrictionCone;
use crate::geometry::{PolarSpline, Vec2};
use crate::model::PartnerParams;
use crate::nlp::{Locals, Residual, pairs_between, pairs_within};
use crate::scalar::Scalar;

/// Where one knot's object state sits among a block's local variables.
#[derive(Clone, Copy, Debug)]
pub(crate) struct StateAt {
    pub pose: [usize; 3],
    pub velocity: [usize; 3],
    pub acceleration: [usize; 3],
}

impl StateAt {
    /// Declares knot `k`'s pose, velocity and acceleration, in that order.
    pub fn declare(locals: &mut Locals, layout: &Layout, k: usize) -> Self {
        let pose = locals.group(layout.pose[k]);
        let velocity = locals.group(layout.velocity[k]);
        let acceleration = locals.group(layout.acceleration[k]);
        Self { pose, velocity, acceleration }
    }
}

/// Integration of the object over one interval of a phase of duration `T` split into `knots`
/// intervals, exact when the acceleration is linear in time over the interval (as it is under
/// forces interpolated linearly between knots, which is how a plan is executed). Local
/// variables: the phase's duration `T`, the states at both ends; `h = T / knots`. Rows:
/// `y_j − y_i − h ẏ_i − h²/6 (2 ÿ_i + ÿ_j)` and `ẏ_j − ẏ_i − h/2 (ÿ_i + ÿ_j)`. (The trapezoidal
/// pose row `y_j − y_i − h/2 (ẏ_i + ẏ_j)` differs from it by `h²/12 (ÿ_j − ÿ_i)`, which on long
/// intervals is what a physics playback of the plan drifts by.)
pub(crate) struct ObjectIntegration {
    pub knots: f64,
    pub duration: usize,
    pub from: StateAt,
    pub to: StateAt,
}

impl Residual for ObjectIntegration {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let h = x[self.duration] * (1.0 / self.knots);
        let half_h = h * 0.5;
        let h2_6 = h * h * (1.0 / 6.0);
        let (from, to) = (&self.from, &self.to);
        for d in 0..3 {
            let (yi, vi, ai) = (x[from.pose[d]], x[from.velocity[d]], x[from.acceleration[d]]);
            let (yj, vj, aj) = (x[to.pose[d]], x[to.velocity[d]], x[to.acceleration[d]]);
            out[d] = yj - yi - h * vi - h2_6 * (ai + ai + aj);
            out[3 + d] = vj - vi - half_h * (ai + aj);
        }
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        // The step h = T/N multiplies velocities and accelerations, h² the accelerations.
        let t = [self.duration];
        let mut pairs = pairs_within(&t);
        for group in [self.from.velocity, self.from.acceleration, self.to.acceleration] {
            pairs.extend(pairs_between(&t, &group));
        }
        Some(pairs)
    }
}

/// Trapezoidal integration of a free end-effector's polar coordinates `[β, ρ, β̇, ρ̇]` over one
/// interval: local variables the phase's duration `T` and the polar coordinates at both ends.
pub(crate) struct FreeIntegration {
    pub knots: f64,
    pub duration: usize,
    pub from: [usize; 4],
    pub to: [usize; 4],
}

impl Residual for FreeIntegration {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let half_h = x[self.duration] * (0.5 / self.knots);
        for d in 0..2 {
            out[d] = x[self.to[d]] - x[self.from[d]] - half_h * (x[self.from[2 + d]] + x[self.to[2 + d]]);
        }
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        let rates = [self.from[2], self.from[3], self.to[2], self.to[3]];
        Some(pairs_between(&[self.duration], &rates))
    }
}

/// Where a contact's angle and cone coefficients sit among a block's local variables.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ContactAt {
    pub beta: usize,
    pub coefficients: [usize; 2],
}

/// Where the partner's view of the object sits: position `[x, z]` and velocity.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PartnerAt {
    pub position: [usize; 2],
    pub velocity: [usize; 3],
}

/// Partner-aware object dynamics at one knot (SPEC §1), with the contact forces in the vertex
/// form of the friction cone at the contact's polar angle.
///
/// Local variables: `φ` and the acceleration, with a partner the position and velocity it
/// feels, and per contact its angle and cone coefficients. Rows (N, N, N·m):
/// `M ÿ_x − Σf_x − λ_x`, `M (ÿ_z + g) − Σf_z − λ_z`, `J ÿ_φ − Σ (c − y) × f − λ_τ`.
pub(crate) struct Dynamics {
    pub spline: Arc<PolarSpline>,
    pub cone: FrictionCone,
    pub mass: f64,
    pub inertia: f64,
    pub gravity: f64,
    pub partner: Option<(PartnerParams, PartnerAt)>,
    pub phi: usize,
    pub acceleration: [usize; 3],
    pub contacts: Vec<ContactAt>,
    /// A constant external wrench, world frame (`TranscriptionOptions::external_wrench`).
    pub external: Option<Arc<SharedValues<3>>>,
}

impl Residual for Dynamics {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let phi = x[self.phi];
        let (s, c) = phi.sin_cos();
        let zero = T::from(0.0);
        let (mut fx, mut fz, mut torque) = (zero, zero, zero);
        for contact in &self.contacts {
            let [a1, a2] = contact.coefficients.map(|a| x[a]);
            let b = self.spline.boundary(x[contact.beta]);
            let f = self.cone.force(b.normal, [a1, a2]);
            // The torque about the centre of mass is the same in the object and world frames.
            torque += b.point.cross(f);
            fx += f.x * c - f.z * s;
            fz += f.x * s + f.z * c;
        }
        if let Some((p, at)) = &self.partner {
            let [px, pz] = at.position.map(|v| x[v]);
            let w = p.wrench([px, pz, phi], at.velocity.map(|v| x[v]));
            fx += w[0];
            fz += w[1];
            torque += w[2];
        }
        if let Some(external) = &self.external {
            let [ex, ez, et] = external.get();
            fx += T::from(ex);
            fz += T::from(ez);
            torque += T::from(et);
        }
        let [ax, az, aphi] = self.acceleration.map(|v| x[v]);
        out[0] = ax * self.mass - fx;
        out[1] = (az + self.gravity) * self.mass - fz;
        out[2] = aphi * self.inertia - torque;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        // Accelerations and the partner's terms are linear; each contact couples φ, its angle
        // and its coefficients (which enter linearly).
        let mut pairs = pairs_within(&[self.phi]);
        for contact in &self.contacts {
            let [a1, a2] = contact.coefficients;
            pairs.extend(pairs_between(&[self.phi], &[contact.beta, a1, a2]));
            pairs.extend(pairs_between(&[contact.beta], &[contact.beta, a1, a2]));
        }
        Some(pairs)
    }
}

/// World position of an end-effector inside the workspace box. Local variables: the object's
/// pose, the end-effector's angle and, in free motion, its radius (in contact the point is on
/// the surface).
pub(crate) struct WorkspacePosition {
    pub spline: Arc<PolarSpline>,
    pub pose: [usize; 3],
    pub beta: usize,
    pub rho: Option<usize>,
}

/// The end-effector's position in the object frame.
pub(crate) fn local_point<T: Scalar>(spline: &PolarSpline, beta: T, rho: Option<T>) -> Vec2<T> {
    match rho {
        Some(rho) => Vec2::polar(beta).scale(rho),
        None => spline.point(beta),
    }
}

impl Residual for WorkspacePosition {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let [px, pz, phi] = self.pose.map(|v| x[v]);
        let q = local_point(&self.spline, x[self.beta], self.rho.map(|r| x[r]));
        let w = q.rotated(phi);
        out[0] = px + w.x;
        out[1] = pz + w.z;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        // The point turns with φ: φ, β (and ρ) together; the translation is linear.
        let mut nonlinear = vec![self.pose[2], self.beta];
        nonlinear.extend(self.rho);
        let mut pairs = pairs_within(&nonlinear);
        // ρ enters linearly in ρ·u(β) rotated by φ.
        pairs.retain(|&(a, b)| Some(a) != self.rho || Some(b) != self.rho);
        Some(pairs)
    }
}

/// Clearance of a free end-effector from the surface along its ray: `ρ − r(β)`.
pub(crate) struct Clearance {
    pub spline: Arc<PolarSpline>,
    pub beta: usize,
    pub rho: usize,
}

impl Residual for Clearance {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x[self.rho] - self.spline.radius(x[self.beta]);
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(pairs_within(&[self.beta]))
    }
}

/// A free end-effector at a make or break knot is at its contact point: rows
/// `β_free − β_contact` and `ρ_free − r(β_contact)`.
pub(crate) struct Junction {
    pub spline: Arc<PolarSpline>,
    pub beta_free: usize,
    pub rho_free: usize,
    pub beta_contact: usize,
}

impl Residual for Junction {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x[self.beta_free] - x[self.beta_contact];
        out[1] = x[self.rho_free] - self.spline.radius(x[self.beta_contact]);
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(pairs_within(&[self.beta_contact]))
    }
}

/// Total duration `Σ T_p` (a linear row).
pub(crate) struct TotalTime;

impl Residual for TotalTime {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x.iter().fold(T::from(0.0), |a, t| a + *t);
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// What the motion's duration costs, `w Σ T_p` over the durations.
pub(crate) struct DurationCost {
    pub weight: f64,
}

impl Residual for DurationCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = x.iter().fold(T::from(0.0), |a, t| a + *t) * self.weight;
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// Distance of the final state to the goal: `w_p ‖Δxz‖² + w_φ Δφ² + w_v ‖Δẏ‖²` over local
/// variables `[y(3), ẏ(3)]`.
pub(crate) struct GoalCost {
    pub goal: [f64; 6],
    pub position_weight: f64,
    pub angle_weight: f64,
    pub velocity_weight: f64,
}

impl Residual for GoalCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let d = |i: usize| x[i] - self.goal[i];
        out[0] = (d(0).powi(2) + d(1).powi(2)) * self.position_weight
            + d(2).powi(2) * self.angle_weight
            + (d(3).powi(2) + d(4).powi(2) + d(5).powi(2)) * self.velocity_weight;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some((0..6).map(|i| (i, i)).collect())
    }
}

/// The final state equals the goal: rows `y − y*`, `ẏ − ẏ*` over `[y(3), ẏ(3)]` (linear).
pub(crate) struct GoalConstraint {
    pub goal: [f64; 6],
}

impl Residual for GoalConstraint {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        for i in 0..6 {
            out[i] = x[i] - self.goal[i];
        }
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// A sum of weighted squares of differences between consecutive values: the path length
/// regulariser. Local variables `[u_i(k), u_j(k)]`, cost `Σ w_d (u_j,d − u_i,d)²`.
pub(crate) struct PathCost {
    pub weights: Vec<f64>,
}

impl Residual for PathCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let k = self.weights.len();
        let mut total = T::from(0.0);
        for d in 0..k {
            total += (x[k + d] - x[d]).powi(2) * self.weights[d];
        }
        out[0] = total;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        let k = self.weights.len();
        Some((0..k).flat_map(|d| [(d, d), (d, k + d), (k + d, k + d)]).collect())
    }
}

/// A contact angle's distance to its target, `w (β − β*)²` over `[β]` (the target given on the
/// unwrapped side the caller means).
pub(crate) struct ContactTargetCost {
    pub target: f64,
    pub weight: f64,
}

impl Residual for ContactTargetCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = (x[0] - self.target).powi(2) * self.weight;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 0)])
    }
}

/// A knot's pose near a reference pose: `Σ w_d (y_d − y*_d)²` over `[y(3)]`.
pub(crate) struct PoseTrackingCost {
    pub reference: [f64; 3],
    pub weights: [f64; 3],
}

impl Residual for PoseTrackingCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let mut total = T::from(0.0);
        for ((y, r), w) in x.iter().zip(self.reference).zip(self.weights) {
            total += (*y - r).powi(2) * w;
        }
        out[0] = total;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some((0..3).map(|d| (d, d)).collect())
    }
}

/// Values shared between a cost block and the segment that moves them: `f64`s as atomic
/// bits, so that a block of a built problem (which is `Send + Sync`, and not to be reached
/// into) reads the reference its segment last set.
pub struct SharedValues<const N: usize>([std::sync::atomic::AtomicU64; N]);

/// A shared state `[x, z, φ, ẋ, ż, φ̇]`.
pub type SharedState = SharedValues<6>;

impl<const N: usize> SharedValues<N> {
    pub(crate) fn new(values: [f64; N]) -> Self {
        Self(values.map(|v| std::sync::atomic::AtomicU64::new(v.to_bits())))
    }

    pub(crate) fn set(&self, values: [f64; N]) {
        for (cell, v) in self.0.iter().zip(values) {
            cell.store(v.to_bits(), std::sync::atomic::Ordering::Relaxed);
        }
    }

    pub(crate) fn get(&self) -> [f64; N] {
        std::array::from_fn(|d| f64::from_bits(self.0[d].load(std::sync::atomic::Ordering::Relaxed)))
    }
}

impl<const N: usize> std::fmt::Debug for SharedValues<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SharedValues({:?})", self.get())
    }
}

/// `w (T − r)²` on a phase's duration, to a reference the segment moves.
pub(crate) struct PlannedDurationCost {
    pub reference: std::sync::Arc<SharedValues<1>>,
    pub weight: f64,
}

impl Residual for PlannedDurationCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = (x[0] - self.reference.get()[0]).powi(2) * self.weight;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 0)])
    }
}

/// `Σ w_d (y_d − r_d)²` over a knot's state `[x, z, φ, ẋ, ż, φ̇]`, to a reference the segment
/// moves.
pub(crate) struct PlannedStateCost {
    pub reference: std::sync::Arc<SharedState>,
    pub weights: [f64; 6],
}

impl Residual for PlannedStateCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let reference = self.reference.get();
        let mut total = T::from(0.0);
        for ((y, r), w) in x.iter().zip(reference).zip(self.weights) {
            total += (*y - r).powi(2) * w;
        }
        out[0] = total;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some((0..6).map(|d| (d, d)).collect())
    }
}

/// The object's pose inside a corridor round the straight segment from `a` to `b`: rows
/// `t·(p − a)` (along, in `[−d, L + d]`), `n·(p − a)` (across, in `[−d, d]`) and `φ` (between
/// the two ends' orientations, widened by a margin) over `[x, z, φ]`, with `t` the unit
/// direction, `n` its normal and `L = |b − a|` (for `a = b`, `t` is the x axis: a square round
/// the point). Linear.
pub(crate) struct ObjectCorridor {
    pub from: [f64; 2],
    pub along: [f64; 2],
}

impl ObjectCorridor {
    /// The corridor from pose `a` to pose `b` (`[x, z, φ]`), and its rows' bounds for
    /// half-width `d` and angle margin `m`.
    pub fn new(a: [f64; 3], b: [f64; 3], d: f64, m: f64) -> (Self, [f64; 3], [f64; 3]) {
        let (dx, dz) = (b[0] - a[0], b[1] - a[1]);
        let length = dx.hypot(dz);
        let along = if length > 1e-9 { [dx / length, dz / length] } else { [1.0, 0.0] };
        (Self { from: [a[0], a[1]], along }, [-d, -d, a[2].min(b[2]) - m], [length + d, d, a[2].max(b[2]) + m])
    }
}

impl Residual for ObjectCorridor {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        let (px, pz) = (x[0] - self.from[0], x[1] - self.from[1]);
        let [tx, tz] = self.along;
        out[0] = px * tx + pz * tz;
        out[1] = pz * tx - px * tz;
        out[2] = x[2];
    }
    fn is_linear(&self) -> bool {
        true
    }
}

/// Force regularisation `w (a₁² + a₂²)` over `[a₁, a₂]`.
pub(crate) struct ForceCost {
    pub weight: f64,
}

impl Residual for ForceCost {
    fn eval<T: Scalar>(&self, x: &[T], out: &mut [T]) {
        out[0] = (x[0].powi(2) + x[1].powi(2)) * self.weight;
    }
    fn hessian_pairs(&self) -> Option<Vec<(usize, usize)>> {
        Some(vec![(0, 0), (1, 1)])
    }
}
