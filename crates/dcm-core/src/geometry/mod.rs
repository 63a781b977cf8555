//! Planar geometry: vectors in the x–z plane, the polar boundary spline and object shapes.

mod shape;
mod spline;
mod urdf;
mod vec2;

pub use shape::{Shape, ShapeError, ShapeKind, Solid, SolidAxis};
pub use spline::{BoundaryPoint, PolarSpline};
pub use urdf::{UrdfError, UrdfGeometry, UrdfLink, read_urdf_link};
pub use vec2::Vec2;
