//! Kinematics of the book (ch. 2–4, App. C/D): the DH convention and serial chains with
//! their geometric Jacobians, closed-form inverse kinematics of the book's robots (three-,
//! six- and seven-joint arms, C-arm, center-of-arc, stereotaxic frame, concentric needles),
//! dexterity, joint-space trajectories, and forward kinematics of URDF joint trees.
//! nalgebra f64 only; knows nothing of physics or recording. Lengths are in whatever unit
//! the caller uses (the book's test vectors run in mm, the simulation in m).

pub mod arc;
pub mod arm6;
pub mod arm7;
pub mod arm8;
pub mod carm;
mod chain;
pub mod closed_form;
pub mod dexterity;
pub mod dh;
pub mod ik;
#[cfg(test)]
mod jacobian_tests;
pub mod statics;
mod trajectory;

pub use chain::{JointKind, JointTree, KinError, TreeJoint};
pub use ik::{Config, IkError};
pub use trajectory::{CubicTrajectory, Knot, TrajectoryError, cubic_coefficients};
