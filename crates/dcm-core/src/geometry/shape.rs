//! Object shapes: the exact geometry (for inertia and exact distance queries with parry) and
//! the smooth polar spline the trajectory optimisation works on.

use std::f64::consts::{PI, TAU};

use parry2d_f64::math::{Pose, Vector};
use parry2d_f64::shape::SharedShape;

use super::spline::{PolarSpline, SplineFitError};
use super::urdf::UrdfGeometry;
use super::vec2::Vec2;

/// Largest number of polygon vertices or boundary samples accepted.
pub const MAX_OUTLINE_POINTS: usize = 10_000;

/// Largest extent accepted for any dimension of a shape, in metres.
pub const MAX_EXTENT: f64 = 100.0;

/// Default corner radius of rounded polygons: 2 cm, or a quarter of the shortest edge if that is
/// smaller.
pub const DEFAULT_CORNER_RADIUS: f64 = 0.02;

/// What a shape was made from, with its defining dimensions (object frame, origin at the
/// centroid, SI units).
#[derive(Clone, Debug, PartialEq)]
pub enum ShapeKind {
    /// A disc.
    Circle {
        /// Radius.
        radius: f64,
    },
    /// An axis-aligned rectangle.
    Rectangle {
        /// Extent along the object's x axis.
        width: f64,
        /// Extent along the object's z axis.
        height: f64,
        /// Fillet radius the spline uses at each corner.
        corner_radius: f64,
    },
    /// A simple polygon, counter-clockwise, centred on its area centroid.
    Polygon {
        /// Vertices.
        vertices: Vec<Vec2>,
        /// Fillet radius the spline uses at each corner (clamped per corner, see
        /// [`Shape::polygon`]).
        corner_radius: f64,
    },
    /// Boundary samples the spline passes through, counter-clockwise, centred on the area
    /// centroid of the polygon they form.
    Samples {
        /// The samples.
        points: Vec<Vec2>,
    },
}

/// The out-of-plane axis of a 3D solid: which of its own axes points out of the plane of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolidAxis {
    /// The solid's x axis.
    X,
    /// The solid's y axis.
    Y,
    /// The solid's z axis.
    Z,
}

/// A 3D solid whose cross-section is the planar shape (URDF collision geometry).
#[derive(Clone, Debug, PartialEq)]
pub struct Solid {
    /// The solid's geometry.
    pub geometry: UrdfGeometry,
    /// Which of its axes is out of the plane.
    pub axis: SolidAxis,
}

impl Solid {
    /// Extent of the solid out of the plane of motion.
    pub fn depth(&self) -> f64 {
        match (self.geometry, self.axis) {
            (UrdfGeometry::Box { size }, axis) => size[axis as usize],
            (UrdfGeometry::Cylinder { length, .. }, SolidAxis::Z) => length,
            (UrdfGeometry::Cylinder { radius, .. }, _) => 2.0 * radius,
            (UrdfGeometry::Sphere { radius }, _) => 2.0 * radius,
        }
    }

    /// Moment of inertia per unit mass about the out-of-plane axis through the centroid.
    pub fn unit_inertia(&self) -> f64 {
        match (self.geometry, self.axis) {
            (UrdfGeometry::Box { size }, axis) => {
                let (a, b) = in_plane_pair(size, axis);
                (a * a + b * b) / 12.0
            }
            (UrdfGeometry::Cylinder { radius, .. }, SolidAxis::Z) => radius * radius / 2.0,
            (UrdfGeometry::Cylinder { radius, length }, _) => (3.0 * radius * radius + length * length) / 12.0,
            (UrdfGeometry::Sphere { radius }, _) => 0.4 * radius * radius,
        }
    }
}

/// The two in-plane extents of a box whose `axis` points out of the plane, in the plane's
/// (x, z) order.
fn in_plane_pair(size: [f64; 3], axis: SolidAxis) -> (f64, f64) {
    match axis {
        SolidAxis::X => (size[1], size[2]),
        SolidAxis::Y => (size[0], size[2]),
        SolidAxis::Z => (size[0], size[1]),
    }
}

/// Why a shape could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A dimension is NaN or infinite.
    #[error("{0} is not a finite number")]
    NotFinite(&'static str),
    /// A dimension is zero, negative or absurdly large.
    #[error("{what} must be in (0, {max}] m, got {value}")]
    BadDimension {
        /// Which dimension.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The accepted maximum.
        max: f64,
    },
    /// The corner radius is negative or not finite.
    #[error("corner radius must be finite and ≥ 0, got {0}")]
    BadCornerRadius(f64),
    /// Too few or too many points.
    #[error("needs between 3 and {MAX_OUTLINE_POINTS} points, got {0}")]
    PointCount(usize),
    /// A point is NaN or infinite.
    #[error("point {0} is not finite")]
    PointNotFinite(usize),
    /// Two consecutive points coincide.
    #[error("points {0} and {1} coincide (zero-length edge)")]
    ZeroLengthEdge(usize, usize),
    /// Two edges cross.
    #[error("self-intersecting: edge {0} crosses edge {1}")]
    SelfIntersecting(usize, usize),
    /// The outline encloses no area.
    #[error("encloses no area (all points on a line?)")]
    NoArea,
    /// A ray from the centroid crosses the boundary more than once.
    #[error(
        "not star-shaped about its centroid: the polar boundary needs every ray from the centroid \
         to cross the boundary exactly once (first failure near point {0})"
    )]
    NotStarShaped(usize),
    /// An extent beyond [`MAX_EXTENT`].
    #[error("extends {0:.3} m from its centroid; at most {MAX_EXTENT} m is accepted")]
    TooLarge(f64),
    /// The spline fit failed (should not happen for a validated outline).
    #[error("spline fit failed: {0}")]
    Spline(#[from] SplineFitError),
}

/// An object's shape: exact geometry plus the smooth polar spline of its boundary.
///
/// The object frame has its origin at the area centroid (uniform density). Polygons are given
/// a fillet of radius `corner_radius` at every corner before the spline is fitted, so the
/// spline is smooth and follows the straight edges to well under a millimetre; only the corner
/// regions (a distance of about `corner_radius` from each corner, for a right angle) are
/// rounded. Mass properties and [`Shape::signed_distance`] use the exact, unrounded geometry.
#[derive(Clone, Debug)]
pub struct Shape {
    kind: ShapeKind,
    solid: Option<Solid>,
    spline: PolarSpline,
    area: f64,
    unit_inertia: f64,
    exact: SharedShape,
    /// For non-convex outlines: the outline, for the inside test.
    nonconvex_outline: Option<Vec<Vec2>>,
}

impl Shape {
    /// A disc of the given radius.
    pub fn circle(radius: f64) -> Result<Self, ShapeError> {
        check_dimension("radius", radius)?;
        Ok(Self {
            kind: ShapeKind::Circle { radius },
            solid: None,
            spline: PolarSpline::constant(radius, 16)?,
            area: PI * radius * radius,
            unit_inertia: radius * radius / 2.0,
            exact: SharedShape::ball(radius),
            nonconvex_outline: None,
        })
    }

    /// An axis-aligned rectangle `width × height`, corners rounded by `corner_radius` in the
    /// spline (`None`: [`DEFAULT_CORNER_RADIUS`], or a quarter of the shorter side if smaller).
    pub fn rectangle(width: f64, height: f64, corner_radius: Option<f64>) -> Result<Self, ShapeError> {
        check_dimension("width", width)?;
        check_dimension("height", height)?;
        let (hw, hh) = (width / 2.0, height / 2.0);
        let vertices = [Vec2::new(hw, -hh), Vec2::new(hw, hh), Vec2::new(-hw, hh), Vec2::new(-hw, -hh)];
        let corner = resolve_corner_radius(corner_radius, width.min(height))?;
        let spline = rounded_spline(&vertices, corner)?;
        Ok(Self {
            kind: ShapeKind::Rectangle { width, height, corner_radius: corner },
            solid: None,
            spline,
            area: width * height,
            unit_inertia: (width * width + height * height) / 12.0,
            exact: SharedShape::cuboid(hw, hh),
            nonconvex_outline: None,
        })
    }

    /// A simple polygon (either orientation, any frame): re-centred on its area centroid,
    /// made counter-clockwise, and required to be star-shaped about the centroid (the polar
    /// boundary needs that). Each corner gets a fillet of `corner_radius` (default as for
    /// rectangles), clamped so that a fillet never takes more than half of an adjacent edge.
    pub fn polygon(vertices: &[Vec2], corner_radius: Option<f64>) -> Result<Self, ShapeError> {
        let outline = validated_outline(vertices)?;
        let shortest = (0..outline.len())
            .map(|i| (outline[(i + 1) % outline.len()] - outline[i]).norm())
            .fold(f64::INFINITY, f64::min);
        let corner = resolve_corner_radius(corner_radius, shortest)?;
        let spline = rounded_spline(&outline, corner)?;
        Self::from_outline(ShapeKind::Polygon { vertices: outline.clone(), corner_radius: corner }, outline, spline)
    }

    /// Boundary samples the spline passes through exactly (no rounding): a simple outline,
    /// re-centred on its area centroid and star-shaped about it.
    pub fn from_samples(points: &[Vec2]) -> Result<Self, ShapeError> {
        let outline = validated_outline(points)?;
        let (angles, radii) = polar_samples(&outline)?;
        let spline = PolarSpline::fit(&angles, &radii)?;
        Self::from_outline(ShapeKind::Samples { points: outline.clone() }, outline, spline)
    }

    /// The cross-section of a URDF solid perpendicular to `axis`. Mass properties are those of
    /// the 3D solid; a box or an in-plane cylinder gets rounded corners as a rectangle does.
    pub fn from_solid(geometry: UrdfGeometry, axis: SolidAxis, corner_radius: Option<f64>) -> Result<Self, ShapeError> {
        let mut shape = match geometry {
            UrdfGeometry::Box { size } => {
                let (w, h) = in_plane_pair(size, axis);
                Self::rectangle(w, h, corner_radius)?
            }
            UrdfGeometry::Cylinder { radius, .. } if axis == SolidAxis::Z => Self::circle(radius)?,
            UrdfGeometry::Cylinder { radius, length } => Self::rectangle(2.0 * radius, length, corner_radius)?,
            UrdfGeometry::Sphere { radius } => Self::circle(radius)?,
        };
        let solid = Solid { geometry, axis };
        check_dimension("depth", solid.depth())?;
        shape.unit_inertia = solid.unit_inertia();
        shape.solid = Some(solid);
        Ok(shape)
    }

    fn from_outline(kind: ShapeKind, outline: Vec<Vec2>, spline: PolarSpline) -> Result<Self, ShapeError> {
        let (area, unit_inertia) = polygon_mass_properties(&outline);
        let points: Vec<Vector> = outline.iter().map(|p| Vector::new(p.x, p.z)).collect();
        let convex = is_convex(&outline);
        let exact = if convex { SharedShape::convex_polyline(points.clone()) } else { None };
        let (exact, nonconvex_outline) = match exact {
            Some(s) => (s, None),
            None => {
                let n = points.len() as u32;
                let indices: Vec<[u32; 2]> = (0..n).map(|i| [i, (i + 1) % n]).collect();
                (SharedShape::polyline(points, Some(indices)), Some(outline))
            }
        };
        Ok(Self { kind, solid: None, spline, area, unit_inertia, exact, nonconvex_outline })
    }

    /// What the shape was made from.
    pub fn kind(&self) -> &ShapeKind {
        &self.kind
    }

    /// The 3D solid, for shapes read from URDF.
    pub fn solid(&self) -> Option<&Solid> {
        self.solid.as_ref()
    }

    /// The polar boundary spline.
    pub fn spline(&self) -> &PolarSpline {
        &self.spline
    }

    /// Area of the exact planar shape.
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Moment of inertia per unit mass about the out-of-plane axis through the centroid, of the
    /// exact shape (the 3D solid for URDF shapes, the uniform lamina otherwise).
    pub fn unit_inertia(&self) -> f64 {
        self.unit_inertia
    }

    /// The exact shape as a parry shape in the object frame.
    pub fn parry_shape(&self) -> &SharedShape {
        &self.exact
    }

    /// Signed distance from a point in the object frame to the exact boundary: positive
    /// outside, negative inside.
    pub fn signed_distance(&self, p: Vec2) -> f64 {
        let q = Vector::new(p.x, p.z);
        let projection = self.exact.project_point(&Pose::IDENTITY, q, false);
        let distance = (projection.point - q).length();
        let inside = match &self.nonconvex_outline {
            Some(outline) => point_in_polygon(outline, p),
            None => projection.is_inside,
        };
        if inside { -distance } else { distance }
    }

    /// Largest distance of the boundary from the centroid.
    pub fn bounding_radius(&self) -> f64 {
        match &self.kind {
            ShapeKind::Circle { radius } => *radius,
            ShapeKind::Rectangle { width, height, .. } => 0.5 * width.hypot(*height),
            ShapeKind::Polygon { vertices: p, .. } | ShapeKind::Samples { points: p } => {
                p.iter().map(|v| v.norm()).fold(0.0, f64::max)
            }
        }
    }

    /// A short human description, e.g. `rectangle 0.36 × 0.64 m`.
    pub fn describe(&self) -> String {
        let base = match &self.kind {
            ShapeKind::Circle { radius } => format!("circle r = {radius} m"),
            ShapeKind::Rectangle { width, height, .. } => format!("rectangle {width} × {height} m"),
            ShapeKind::Polygon { vertices, .. } => format!("polygon of {} vertices", vertices.len()),
            ShapeKind::Samples { points } => format!("{} boundary samples", points.len()),
        };
        match &self.solid {
            Some(s) => format!("{base} (section of a URDF {}, depth {} m)", s.geometry.name(), s.depth()),
            None => base,
        }
    }
}

fn check_dimension(what: &'static str, value: f64) -> Result<(), ShapeError> {
    if !value.is_finite() {
        return Err(ShapeError::NotFinite(what));
    }
    if value <= 0.0 || value > MAX_EXTENT {
        return Err(ShapeError::BadDimension { what, value, max: MAX_EXTENT });
    }
    Ok(())
}

fn resolve_corner_radius(requested: Option<f64>, shortest_edge: f64) -> Result<f64, ShapeError> {
    match requested {
        Some(r) if !r.is_finite() || r < 0.0 => Err(ShapeError::BadCornerRadius(r)),
        Some(r) => Ok(r),
        None => Ok(DEFAULT_CORNER_RADIUS.min(0.25 * shortest_edge)),
    }
}

/// Checks an outline and returns it re-centred on its centroid, counter-clockwise.
fn validated_outline(points: &[Vec2]) -> Result<Vec<Vec2>, ShapeError> {
    let n = points.len();
    if !(3..=MAX_OUTLINE_POINTS).contains(&n) {
        return Err(ShapeError::PointCount(n));
    }
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(ShapeError::PointNotFinite(i));
    }
    for i in 0..n {
        let j = (i + 1) % n;
        if (points[j] - points[i]).norm() < 1e-9 {
            return Err(ShapeError::ZeroLengthEdge(i, j));
        }
    }
    // Segment crossing test for non-adjacent edges. Quadratic, but bounded by the point limit
    // and only run once per scenario load.
    if n <= 2_000 {
        for i in 0..n {
            for j in i + 2..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                if segments_intersect(points[i], points[(i + 1) % n], points[j], points[(j + 1) % n]) {
                    return Err(ShapeError::SelfIntersecting(i, j));
                }
            }
        }
    }
    let signed_area: f64 = (0..n).map(|i| points[i].cross(points[(i + 1) % n])).sum::<f64>() / 2.0;
    if signed_area.abs() < 1e-12 {
        return Err(ShapeError::NoArea);
    }
    let mut outline = points.to_vec();
    if signed_area < 0.0 {
        outline.reverse();
    }
    let centroid = polygon_centroid(&outline);
    for p in &mut outline {
        *p = *p - centroid;
    }
    let far = outline.iter().map(|p| p.norm()).fold(0.0, f64::max);
    if far > MAX_EXTENT {
        return Err(ShapeError::TooLarge(far));
    }
    // Star-shaped about the centroid: going round, the polar angle never turns back and the
    // boundary winds exactly once (which also rules out self-intersection for large outlines).
    let mut total = 0.0;
    for i in 0..n {
        let a = outline[i];
        let b = outline[(i + 1) % n];
        let turn = a.cross(b).atan2(a.dot(b));
        if turn <= 1e-12 {
            return Err(ShapeError::NotStarShaped(i));
        }
        total += turn;
    }
    if (total - TAU).abs() > 1e-6 {
        return Err(ShapeError::NotStarShaped(0));
    }
    Ok(outline)
}

fn polygon_centroid(points: &[Vec2]) -> Vec2 {
    let n = points.len();
    let (mut a, mut cx, mut cz) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (p, q) = (points[i], points[(i + 1) % n]);
        let c = p.cross(q);
        a += c;
        cx += (p.x + q.x) * c;
        cz += (p.z + q.z) * c;
    }
    Vec2::new(cx / (3.0 * a), cz / (3.0 * a))
}

/// Area and polar moment of inertia per unit mass about the origin of a counter-clockwise
/// polygon (uniform lamina).
fn polygon_mass_properties(points: &[Vec2]) -> (f64, f64) {
    let n = points.len();
    let (mut area2, mut inertia12) = (0.0, 0.0);
    for i in 0..n {
        let (p, q) = (points[i], points[(i + 1) % n]);
        let c = p.cross(q);
        area2 += c;
        inertia12 += c * (p.x * p.x + p.x * q.x + q.x * q.x + p.z * p.z + p.z * q.z + q.z * q.z);
    }
    let area = area2 / 2.0;
    (area, inertia12 / 12.0 / area)
}

fn is_convex(points: &[Vec2]) -> bool {
    let n = points.len();
    (0..n).all(|i| {
        let (a, b, c) = (points[i], points[(i + 1) % n], points[(i + 2) % n]);
        (b - a).cross(c - b) >= -1e-12
    })
}

fn segments_intersect(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let orient = |p: Vec2, q: Vec2, r: Vec2| (q - p).cross(r - p);
    let on_segment = |p: Vec2, q: Vec2, r: Vec2| {
        r.x >= p.x.min(q.x) - 1e-12
            && r.x <= p.x.max(q.x) + 1e-12
            && r.z >= p.z.min(q.z) - 1e-12
            && r.z <= p.z.max(q.z) + 1e-12
    };
    let (d1, d2, d3, d4) = (orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

fn point_in_polygon(points: &[Vec2], p: Vec2) -> bool {
    let n = points.len();
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (points[i], points[(i + 1) % n]);
        if (a.z > p.z) != (b.z > p.z) && p.x < a.x + (p.z - a.z) * (b.x - a.x) / (b.z - a.z) {
            inside = !inside;
        }
    }
    inside
}

/// Polar samples of an outline around the origin, sorted by angle in [0, 2π), nearly
/// coincident angles merged.
fn polar_samples(points: &[Vec2]) -> Result<(Vec<f64>, Vec<f64>), ShapeError> {
    let mut polar: Vec<(f64, f64)> = points.iter().map(|p| (p.z.atan2(p.x).rem_euclid(TAU), p.norm())).collect();
    polar.sort_by(|a, b| a.0.total_cmp(&b.0));
    polar.dedup_by(|b, a| (b.0 - a.0).abs() < 1e-10);
    if polar.len() > 1 && polar[0].0 + TAU - polar[polar.len() - 1].0 < 1e-10 {
        polar.pop();
    }
    Ok(polar.into_iter().unzip())
}

/// The spline through a densely sampled copy of the polygon with filleted corners.
fn rounded_spline(vertices: &[Vec2], corner_radius: f64) -> Result<PolarSpline, ShapeError> {
    let n = vertices.len();
    let perimeter: f64 = (0..n).map(|i| (vertices[(i + 1) % n] - vertices[i]).norm()).sum();
    let spacing = perimeter / 400.0;
    // Per corner: the two tangent points and the arc between them.
    let mut corners = Vec::with_capacity(n);
    for i in 0..n {
        let v = vertices[i];
        let prev = vertices[(i + n - 1) % n];
        let next = vertices[(i + 1) % n];
        let (lp, ln) = ((prev - v).norm(), (next - v).norm());
        let (e1, e2) = ((prev - v).scale(1.0 / lp), (next - v).scale(1.0 / ln));
        let half = 0.5 * e1.dot(e2).clamp(-1.0, 1.0).acos(); // half the interior angle
        let mut arc = Vec::new();
        // A vertex where the outline turns by less than a microradian (collinear vertices,
        // up to rounding) is no corner: its fillet would be shorter than the rounding error
        // in its centre, and that centre is where NaN came from.
        if corner_radius > 0.0 && half < 0.5 * PI - 0.5e-6 {
            let radius = corner_radius.min(0.5 * lp.min(ln) * half.tan());
            let d = radius / half.tan();
            let (t1, t2) = (v + e1.scale(d), v + e2.scale(d));
            let centre = v + (e1 + e2).scale(1.0 / (e1 + e2).norm()).scale(radius / half.sin());
            let a1 = (t1 - centre).z.atan2((t1 - centre).x);
            let a2 = (t2 - centre).z.atan2((t2 - centre).x);
            let sweep = (a2 - a1 + PI).rem_euclid(TAU) - PI;
            let steps = ((sweep.abs() / (PI / 32.0)).ceil() as usize).max(4);
            arc.extend((0..=steps).map(|k| centre + Vec2::polar(a1 + sweep * k as f64 / steps as f64).scale(radius)));
        } else {
            arc.push(v);
        }
        corners.push(arc);
    }
    let mut samples = Vec::new();
    for i in 0..n {
        samples.extend_from_slice(&corners[i]);
        let (from, to) = (corners[i][corners[i].len() - 1], corners[(i + 1) % n][0]);
        let steps = ((to - from).norm() / spacing).ceil() as usize;
        samples.extend((1..steps).map(|k| from + (to - from).scale(k as f64 / steps as f64)));
    }
    let (angles, radii) = polar_samples(&samples)?;
    // The rounded outline must still be star-shaped: the samples, taken in boundary order, go
    // round monotonically.
    let mut previous = samples[0].z.atan2(samples[0].x);
    let mut total = 0.0;
    for (k, p) in samples.iter().enumerate().skip(1).chain(std::iter::once((0, &samples[0]))) {
        let a = p.z.atan2(p.x);
        let turn = (a - previous + PI).rem_euclid(TAU) - PI;
        if turn < -1e-12 {
            return Err(ShapeError::NotStarShaped(k));
        }
        total += turn;
        previous = a;
    }
    if (total - TAU).abs() > 1e-6 {
        return Err(ShapeError::NotStarShaped(0));
    }
    Ok(PolarSpline::fit(&angles, &radii)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    const REL: f64 = 1e-9;

    fn rel_eq(a: f64, b: f64) -> bool {
        (a - b).abs() <= REL * b.abs()
    }

    #[test]
    fn circle_spline_radius_error_is_below_1e_4_of_radius() {
        for r in [0.265, 0.05, 2.0] {
            let c = Shape::circle(r).expect("circle");
            let worst = (0..3600).map(|i| (c.spline().radius(TAU * i as f64 / 3600.0) - r).abs()).fold(0.0, f64::max);
            assert!(worst < 1e-4 * r, "r = {r}: worst error {worst}");
        }
        // A circle given as boundary samples, off-centre and unevenly spaced.
        let r = 0.265;
        let pts: Vec<Vec2> = (0..48)
            .map(|k| {
                let a = TAU * (k as f64 + 0.25 * (k as f64 * 0.7).sin()) / 48.0;
                Vec2::new(1.0 + r * a.cos(), -2.0 + r * a.sin())
            })
            .collect();
        let c = Shape::from_samples(&pts).expect("samples");
        let worst = (0..3600).map(|i| (c.spline().radius(TAU * i as f64 / 3600.0) - r).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-4 * r, "sampled circle: worst error {worst}");
    }

    #[test]
    fn inertia_matches_closed_forms() {
        let c = Shape::circle(0.265).expect("circle");
        assert!(rel_eq(c.unit_inertia(), 0.265 * 0.265 / 2.0));
        assert!(rel_eq(c.area(), PI * 0.265 * 0.265));
        let r = Shape::rectangle(0.36, 0.64, None).expect("rectangle");
        assert!(rel_eq(r.unit_inertia(), (0.36 * 0.36 + 0.64 * 0.64) / 12.0));
        // The same rectangle as a polygon, off-centre and clockwise.
        let p = Shape::polygon(
            &[Vec2::new(3.0, 1.0), Vec2::new(3.0, 1.64), Vec2::new(3.36, 1.64), Vec2::new(3.36, 1.0)],
            None,
        )
        .expect("polygon");
        assert!(rel_eq(p.unit_inertia(), (0.36 * 0.36 + 0.64 * 0.64) / 12.0));
        assert!(rel_eq(p.area(), 0.36 * 0.64));
        // A right triangle with legs a, b: J_c / m = (a² + b²) / 18.
        let t =
            Shape::polygon(&[Vec2::new(0.0, 0.0), Vec2::new(0.3, 0.0), Vec2::new(0.0, 0.4)], None).expect("triangle");
        assert!(rel_eq(t.unit_inertia(), (0.09 + 0.16) / 18.0));
    }

    #[test]
    fn rectangle_boundary_is_within_1mm_away_from_the_rounded_corners() {
        let (w, h) = (0.36, 0.64);
        let shape = Shape::rectangle(w, h, None).expect("rectangle");
        let ShapeKind::Rectangle { corner_radius, .. } = *shape.kind() else { unreachable!() };
        assert_eq!(corner_radius, DEFAULT_CORNER_RADIUS);
        let (mut worst_edge, mut worst_corner) = (0.0f64, 0.0f64);
        for i in 0..20_000 {
            let p = shape.spline().point(TAU * i as f64 / 20_000.0);
            let error = shape.signed_distance(p).abs();
            // Distance along the boundary to the nearest corner: the fillet of a right angle
            // starts `corner_radius` before the corner.
            let near_corner = (w / 2.0 - p.x.abs()) < corner_radius && (h / 2.0 - p.z.abs()) < corner_radius;
            if near_corner {
                worst_corner = worst_corner.max(error);
            } else {
                worst_edge = worst_edge.max(error);
            }
        }
        println!(
            "rectangle 0.36 × 0.64: largest deviation {worst_edge:.2e} m on the edges, {worst_corner:.2e} m at the corners"
        );
        assert!(worst_edge < 1e-3, "edge deviation {worst_edge}");
        // The fillet itself deviates by at most (√2 − 1)·radius at the corner's diagonal.
        assert!(worst_corner <= (2f64.sqrt() - 1.0) * corner_radius + 1e-3, "corner deviation {worst_corner}");
    }

    #[test]
    fn signed_distance_is_exact_for_convex_and_nonconvex_outlines() {
        let r = Shape::rectangle(0.5, 0.5, None).expect("rectangle");
        assert!((r.signed_distance(Vec2::new(1.0, 0.0)) - 0.75).abs() < 1e-12);
        assert!((r.signed_distance(Vec2::new(0.0, 0.0)) + 0.25).abs() < 1e-12);
        // An L-shape (star-shaped about its centroid).
        let l = Shape::polygon(
            &[
                Vec2::new(0.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(1.0, 0.4),
                Vec2::new(0.4, 0.4),
                Vec2::new(0.4, 1.0),
                Vec2::new(0.0, 1.0),
            ],
            Some(0.0),
        )
        .expect("L");
        // Shape coordinates are relative to the L's centroid; the notch corner is (0.4, 0.4) before re-centring.
        let centroid = {
            let (a1, c1) = (0.4, Vec2::new(0.5, 0.2)); // bottom bar 1.0 × 0.4
            let (a2, c2) = (0.24, Vec2::new(0.2, 0.7)); // upper bar 0.4 × 0.6
            (c1.scale(a1) + c2.scale(a2)).scale(1.0 / (a1 + a2))
        };
        // In the notch, outside the L: 0.3 m from the inner edge x = 0.4.
        let notch = Vec2::new(0.7, 0.7) - centroid;
        let d = l.signed_distance(notch);
        assert!((d - 0.3).abs() < 1e-9, "notch distance {d}");
        // Diagonally off the notch corner: 0.1 m from both inner edges.
        let d = l.signed_distance(Vec2::new(0.5, 0.5) - centroid);
        assert!((d - 0.1).abs() < 1e-9, "corner distance {d}");
        assert!(l.signed_distance(Vec2::new(0.1, 0.1) - centroid) < 0.0);
    }

    #[test]
    fn refuses_bad_polygons() {
        let bowtie = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0)];
        assert!(matches!(Shape::polygon(&bowtie, None), Err(ShapeError::SelfIntersecting(..))));
        assert!(matches!(Shape::polygon(&[], None), Err(ShapeError::PointCount(0))));
        let line = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(2.0, 0.0)];
        assert!(Shape::polygon(&line, None).is_err());
        let nan = [Vec2::new(0.0, 0.0), Vec2::new(f64::NAN, 0.0), Vec2::new(0.0, 1.0)];
        assert_eq!(Shape::polygon(&nan, None).err(), Some(ShapeError::PointNotFinite(1)));
        // A comb is simple but not star-shaped about its centroid.
        let comb = [
            Vec2::new(0.0, 0.0),
            Vec2::new(3.0, 0.0),
            Vec2::new(3.0, 2.0),
            Vec2::new(2.9, 2.0),
            Vec2::new(2.9, 0.1),
            Vec2::new(0.1, 0.1),
            Vec2::new(0.1, 2.0),
            Vec2::new(0.0, 2.0),
        ];
        assert!(matches!(Shape::polygon(&comb, None), Err(ShapeError::NotStarShaped(_))));
        assert!(matches!(Shape::circle(-1.0), Err(ShapeError::BadDimension { .. })));
        assert!(matches!(Shape::rectangle(1.0, 1e6, None), Err(ShapeError::BadDimension { .. })));
    }

    /// Polygons up to the documented limit fit, whatever their vertex count: regular ones, and
    /// rectangles traced with thousands of collinear vertices along their edges (which once
    /// failed with "sample 0 is not a finite number" from 4 000 vertices on).
    #[test]
    fn polygons_of_up_to_ten_thousand_vertices_fit() {
        for n in [1000usize, 4000, 8000, 9000, MAX_OUTLINE_POINTS] {
            let regular: Vec<Vec2> = (0..n).map(|i| Vec2::polar(TAU * i as f64 / n as f64).scale(0.3)).collect();
            let traced: Vec<Vec2> = (0..n)
                .map(|i| {
                    let t = 4.0 * i as f64 / n as f64;
                    let f = t.fract();
                    match t.floor() as usize {
                        0 => Vec2::new(-0.2 + 0.4 * f, -0.1),
                        1 => Vec2::new(0.2, -0.1 + 0.2 * f),
                        2 => Vec2::new(0.2 - 0.4 * f, 0.1),
                        _ => Vec2::new(-0.2, 0.1 - 0.2 * f),
                    }
                })
                .collect();
            for (what, vertices) in [("regular", regular), ("traced rectangle", traced)] {
                let shape = Shape::polygon(&vertices, None).unwrap_or_else(|e| panic!("{n} vertices, {what}: {e}"));
                let spline = shape.spline();
                assert!(spline.max_radius().is_finite() && spline.min_radius() > 0.05, "{n} {what}");
            }
        }
    }
}
