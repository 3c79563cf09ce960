//! Math shared by every layer: the book's rotation parametrisations and poses, and the
//! small linear-algebra methods it names ([`linear`]).
//! nalgebra f64 only (shared/design.md §4).

pub mod linear;
mod pose;
pub mod rotation;

pub use pose::{
    Fnv1a, angle_between, fnv1a64, isometry_mm, mean_pose, mean_pose_around, pose_from_xyz_rpy,
    rotation_from_rpy, unit_direction, wrap_angle,
};
