//! The loads on a robot's tool (book §9.2; spec planning-replication-control.md §3.3–3.4,
//! §4.6 step 5): the contact force of the tissue or bone its tip presses into, and the
//! hand's push on its handle. The documented force model for kinematic arms: the robots
//! are posed, not pushed, so a contact force is not rapier's impulse but the body's
//! Kelvin–Voigt law on the tip's penetration, `F = max(0, k d + b ḋ) n` along the body's
//! outward normal at the nearest surface point, with `d = r_tip − signed distance of the tip
//! centre` (the tip is a sphere). A removable bone is cut by a running bur, not felt:
//! cutting forces are not modelled.

use nalgebra::{Point3, Vector3};

use crate::ids::BodyId;

/// How a body resists a tool pressed into it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stiffness {
    /// k (N/m).
    pub stiffness_n_per_m: f64,
    /// b (N·s/m).
    pub damping_ns_per_m: f64,
}

impl Stiffness {
    /// The force magnitude at depth `d` (m) growing at `d_dot` (m/s): `max(0, k d + b ḋ)`.
    pub fn force(&self, d: f64, d_dot: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        (self.stiffness_n_per_m * d + self.damping_ns_per_m * d_dot).max(0.0)
    }
}

/// One contact of a tool tip with a body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TipContact {
    /// The body.
    pub body: BodyId,
    /// Penetration depth (m).
    pub depth_m: f64,
    /// The body's outward normal (world): the direction of the force on the tool.
    pub normal: Vector3<f64>,
    /// The force on the tool (world, N).
    pub force: Vector3<f64>,
}

/// The loads on one robot's tool now.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ToolLoad {
    /// The contact, if the tip presses into a body.
    pub contact: Option<TipContact>,
    /// The depth of the last step, for ḋ.
    pub last_depth_m: f64,
    /// The hand's push on the handle: force (N) and moment (N·m) about the tool point,
    /// world frame (zero without a hand).
    pub hand_force: Vector3<f64>,
    /// The hand's moment.
    pub hand_moment: Vector3<f64>,
}

impl ToolLoad {
    /// The contact force on the tool (world, N; zero without contact).
    pub fn contact_force(&self) -> Vector3<f64> {
        self.contact.map_or(Vector3::zeros(), |c| c.force)
    }

    /// Updates the contact from the tip's deepest penetration `(body, depth, normal)` over
    /// the bodies it is in, a step of `dt` after the last.
    pub fn update_contact(
        &mut self,
        deepest: Option<(BodyId, f64, Vector3<f64>, Stiffness)>,
        dt: f64,
    ) {
        match deepest {
            Some((body, depth, normal, k)) if depth > 0.0 => {
                let d_dot = (depth - self.last_depth_m) / dt;
                let f = k.force(depth, d_dot);
                self.contact = Some(TipContact {
                    body,
                    depth_m: depth,
                    normal,
                    force: normal * f,
                });
                self.last_depth_m = depth;
            }
            _ => {
                self.contact = None;
                self.last_depth_m = 0.0;
            }
        }
    }
}

/// The tip's centre: the tool point (world).
pub fn tip_centre(world_from_tool: &nalgebra::Isometry3<f64>) -> Point3<f64> {
    Point3::from(world_from_tool.translation.vector)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// F = k·d at rest, plus b·ḋ while pressing in, never pulling.
    #[test]
    fn kelvin_voigt_contact() {
        let k = Stiffness {
            stiffness_n_per_m: 500.0,
            damping_ns_per_m: 2.0,
        };
        let mut load = ToolLoad::default();
        let dt = 1e-3;
        load.update_contact(Some((BodyId(0), 0.004, Vector3::z(), k)), dt);
        // ḋ = 4 m/s on the first step: 2 + 8 N.
        assert!((load.contact_force().z - (500.0 * 0.004 + 2.0 * 4.0)).abs() < 1e-12);
        load.update_contact(Some((BodyId(0), 0.004, Vector3::z(), k)), dt);
        assert!((load.contact_force().z - 2.0).abs() < 1e-12);
        // Pulling out fast: the damping cannot make it pull.
        load.update_contact(Some((BodyId(0), 0.0005, Vector3::z(), k)), dt);
        assert_eq!(load.contact_force(), Vector3::zeros());
        load.update_contact(None, dt);
        assert!(load.contact.is_none() && load.last_depth_m == 0.0);
    }
}
