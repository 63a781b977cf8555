//! Reading an object's collision geometry and inertia from a URDF file (`urdf-rs`).

use std::path::Path;

/// The URDF collision primitives dcm turns into planar sections.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UrdfGeometry {
    /// A box with the given edge lengths along its x, y, z axes.
    Box {
        /// Edge lengths.
        size: [f64; 3],
    },
    /// A cylinder along its z axis.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Length along z.
        length: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
}

impl UrdfGeometry {
    /// The URDF element name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Box { .. } => "box",
            Self::Cylinder { .. } => "cylinder",
            Self::Sphere { .. } => "sphere",
        }
    }
}

/// A link's collision geometry and, where the URDF gives it, its mass and principal inertia.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfLink {
    /// The link's name.
    pub name: String,
    /// Its collision geometry.
    pub geometry: UrdfGeometry,
    /// Mass from `<inertial>`, if the link has one with a positive mass.
    pub mass: Option<f64>,
    /// Diagonal `[ixx, iyy, izz]` from `<inertial>`, if given.
    pub inertia: Option<[f64; 3]>,
}

/// Why a URDF could not be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum UrdfError {
    /// The file could not be read or parsed.
    #[error("cannot read URDF: {0}")]
    Read(String),
    /// No link of that name.
    #[error("no link named `{0}` (links: {1})")]
    NoSuchLink(String, String),
    /// No link given and the file has several with collision geometry.
    #[error("several links have collision geometry ({0}); name one with `link`")]
    AmbiguousLink(String),
    /// The link has no collision element.
    #[error("link `{0}` has no <collision> element")]
    NoCollision(String),
    /// The link has several collision elements.
    #[error("link `{0}` has {1} <collision> elements; dcm needs exactly one")]
    SeveralCollisions(String, usize),
    /// Mesh or capsule geometry.
    #[error("link `{0}`: {1} collision geometry is not supported (box, cylinder and sphere are)")]
    Unsupported(String, &'static str),
    /// A rotated collision or inertial frame.
    #[error("link `{0}`: the {1} origin is rotated (rpy ≠ 0); give the section axis with `axis` instead")]
    Rotated(String, &'static str),
    /// NaN, infinite or non-positive numbers.
    #[error("link `{0}`: {1}")]
    BadNumber(String, String),
}

/// Reads one link of a URDF file: `link` names it, or the file must have exactly one link with
/// collision geometry.
pub fn read_urdf_link(path: &Path, link: Option<&str>) -> Result<UrdfLink, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|e| UrdfError::Read(e.to_string()))?;
    let robot = urdf_rs::read_from_string(&text).map_err(|e| UrdfError::Read(e.to_string()))?;
    let chosen = match link {
        Some(name) => robot.links.iter().find(|l| l.name == name).ok_or_else(|| {
            let names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
            UrdfError::NoSuchLink(name.to_string(), names.join(", "))
        })?,
        None => {
            let with: Vec<&urdf_rs::Link> = robot.links.iter().filter(|l| !l.collision.is_empty()).collect();
            match with.as_slice() {
                [one] => *one,
                [] => return Err(UrdfError::NoCollision(robot.name.clone())),
                many => {
                    let names: Vec<&str> = many.iter().map(|l| l.name.as_str()).collect();
                    return Err(UrdfError::AmbiguousLink(names.join(", ")));
                }
            }
        }
    };
    let name = chosen.name.clone();
    let collision = match chosen.collision.as_slice() {
        [one] => one,
        [] => return Err(UrdfError::NoCollision(name)),
        many => return Err(UrdfError::SeveralCollisions(name, many.len())),
    };
    if collision.origin.rpy.iter().any(|a| *a != 0.0) {
        return Err(UrdfError::Rotated(name, "collision"));
    }
    let positive = |what: &str, v: f64| -> Result<f64, UrdfError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(UrdfError::BadNumber(name.clone(), format!("{what} must be a positive number, got {v}")))
        }
    };
    let geometry = match &collision.geometry {
        urdf_rs::Geometry::Box { size } => UrdfGeometry::Box {
            size: [
                positive("box size x", size[0])?,
                positive("box size y", size[1])?,
                positive("box size z", size[2])?,
            ],
        },
        urdf_rs::Geometry::Cylinder { radius, length } => UrdfGeometry::Cylinder {
            radius: positive("cylinder radius", *radius)?,
            length: positive("cylinder length", *length)?,
        },
        urdf_rs::Geometry::Sphere { radius } => UrdfGeometry::Sphere { radius: positive("sphere radius", *radius)? },
        urdf_rs::Geometry::Capsule { .. } => return Err(UrdfError::Unsupported(name, "capsule")),
        urdf_rs::Geometry::Mesh { .. } => return Err(UrdfError::Unsupported(name, "mesh")),
    };
    let inertial = &chosen.inertial;
    // urdf-rs fills a missing <inertial> with zeros: a zero mass means "not given".
    let mass = if inertial.mass.value == 0.0 { None } else { Some(positive("mass", inertial.mass.value)?) };
    let i = &inertial.inertia;
    let inertia = if [i.ixx, i.iyy, i.izz].iter().all(|v| *v == 0.0) {
        None
    } else {
        if inertial.origin.rpy.iter().any(|a| *a != 0.0) {
            return Err(UrdfError::Rotated(name, "inertial"));
        }
        Some([positive("ixx", i.ixx)?, positive("iyy", i.iyy)?, positive("izz", i.izz)?])
    };
    Ok(UrdfLink { name, geometry, mass, inertia })
}
