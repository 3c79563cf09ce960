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

impl Shape {
    /// Radius of the smallest origin-centred sphere containing the shape (m).
    pub fn bounding_radius_m(&self) -> f64 {
        match *self {
            Shape::Box { half_extents_m: h } => (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt(),
            Shape::Sphere { radius_m } => radius_m,
            Shape::Capsule {
                half_length_m,
                radius_m,
            } => half_length_m + radius_m,
            Shape::Cylinder {
                half_length_m,
                radius_m,
            } => half_length_m.hypot(radius_m),
        }
    }

    /// Volume (m³), for masses from densities.
    pub fn volume_m3(&self) -> f64 {
        use std::f64::consts::PI;
        match *self {
            Shape::Box { half_extents_m: h } => 8.0 * h[0] * h[1] * h[2],
            Shape::Sphere { radius_m: r } => 4.0 / 3.0 * PI * r * r * r,
            Shape::Capsule {
                half_length_m: l,
                radius_m: r,
            } => PI * r * r * (2.0 * l + 4.0 / 3.0 * r),
            Shape::Cylinder {
                half_length_m: l,
                radius_m: r,
            } => PI * r * r * 2.0 * l,
        }
    }
}

/// A shape placed in a body (or link) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedShape {
    /// The shape's frame in the body frame.
    pub body_from_shape: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
}
