//! Kinematics of serial robots (book ch. 2–4): forward kinematics of a joint tree and
//! joint-space trajectories. nalgebra f64 only; knows nothing of physics or recording.

mod chain;
mod trajectory;

pub use chain::{JointKind, JointTree, KinError, TreeJoint};
pub use trajectory::{CubicTrajectory, Knot, TrajectoryError};
