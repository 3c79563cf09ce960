//! Rigid-body math shared by every layer: poses from the book's yaw-pitch-roll angles and
//! small helpers. nalgebra f64 only (shared/design.md §4).

mod pose;

pub use pose::{fnv1a64, pose_from_xyz_rpy, rotation_from_rpy, wrap_angle};
