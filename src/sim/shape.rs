//! Collision geometry, shared by robot links (from URDF), scene bodies and the recorder.

use nalgebra::Isometry3;

/// A primitive shape in its own frame (metres). Capsules and cylinders run along local z,
/// centred on the origin, as in URDF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Box with half extents along x, y, z.
    Box {
        /// Half extents (m).
        half_extents_m: [f64; 3],
    },
    /// Sphere.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
    /// Capsule: a cylinder of `2·half_length_m` along z with hemispherical caps.
    Capsule {
        /// Half length of the cylindrical part (m).
        half_length_m: f64,
        /// Radius (m).
        radius_m: f64,
    },
    /// Cylinder of length `2·half_length_m` along z.
    Cylinder {
        /// Half length (m).
        half_length_m: f64,
        /// Radius (m).
        radius_m: f64,
    },
}

/// A shape placed in a body (or link) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedShape {
    /// The shape's frame in the body frame.
    pub body_from_shape: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
}
