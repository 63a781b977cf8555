use crate::friction::FrictionCone;
use crate::geometry::Shape;

/// The manipulated object: shape, mass properties and the friction at the agent's contacts.
#[derive(Clone, Debug)]
pub struct Object {
    /// Shape (object frame at the centre of mass).
    pub shape: Shape,
    /// Mass (kg).
    pub mass: f64,
    /// Moment of inertia about the out-of-plane axis through the centre of mass (kg·m²).
    pub inertia: f64,
    /// Friction coefficient μ between end-effectors and object.
    pub friction: f64,
}

impl Object {
    /// An object whose inertia is computed from its shape and mass unless `inertia` is given.
    pub fn new(shape: Shape, mass: f64, friction: f64, inertia: Option<f64>) -> Self {
        let inertia = inertia.unwrap_or(mass * shape.unit_inertia());
        Self { shape, mass, inertia, friction }
    }

    /// The friction cone at the agent's contacts.
    pub fn friction_cone(&self) -> FrictionCone {
        FrictionCone::new(self.friction)
    }

    /// A text that identifies the object's physics, so a plan can be matched to the object it
    /// was made for.
    pub fn fingerprint(&self) -> String {
        format!(
            "{}; m = {} kg; J = {:.6e} kg·m²; μ = {}",
            self.shape.describe(),
            self.mass,
            self.inertia,
            self.friction
        )
    }
}

/// The reference objects of SPEC §1: 1 kg each, μ = 0.5, inertia from shape and mass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReferenceObject {
    /// Circle, r = 0.265 m.
    Circle,
    /// Square, 0.5 × 0.5 m.
    Square,
    /// The "parallelogram box", 0.36 × 0.64 m.
    Box,
}

impl ReferenceObject {
    /// All three, in the order of SPEC §1.
    pub const ALL: [ReferenceObject; 3] = [ReferenceObject::Circle, ReferenceObject::Square, ReferenceObject::Box];

    /// A short name: `circle`, `square`, `box`.
    pub fn name(self) -> &'static str {
        match self {
            ReferenceObject::Circle => "circle",
            ReferenceObject::Square => "square",
            ReferenceObject::Box => "box",
        }
    }

    /// The object.
    pub fn object(self) -> Object {
        // Constant, valid dimensions: these constructors cannot fail.
        let shape = match self {
            ReferenceObject::Circle => Shape::circle(0.265),
            ReferenceObject::Square => Shape::rectangle(0.5, 0.5, None),
            ReferenceObject::Box => Shape::rectangle(0.36, 0.64, None),
        }
        .expect("reference dimensions are valid");
        Object::new(shape, 1.0, 0.5, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_objects_have_the_spec_mass_properties() {
        let c = ReferenceObject::Circle.object();
        assert!((c.inertia - 0.265f64.powi(2) / 2.0).abs() < 1e-15);
        let s = ReferenceObject::Square.object();
        assert!((s.inertia - 0.5 / 12.0).abs() < 1e-15);
        let b = ReferenceObject::Box.object();
        assert!((b.inertia - (0.36f64.powi(2) + 0.64f64.powi(2)) / 12.0).abs() < 1e-15);
        for o in [c, s, b] {
            assert_eq!((o.mass, o.friction), (1.0, 0.5));
        }
    }
}
