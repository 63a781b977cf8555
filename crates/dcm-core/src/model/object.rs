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
        Self {
            shape,
            mass,
            inertia,
            friction,
        }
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
