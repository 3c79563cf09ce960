use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// How a joint moves its child link (URDF joint types that medrob supports).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis` by `q` rad (URDF `revolute` and `continuous`).
    Revolute,
    /// Translation along `axis` by `q` m (URDF `prismatic`).
    Prismatic,
    /// No motion (URDF `fixed`).
    Fixed,
}

/// One joint of a [`JointTree`]: `parent_from_child(q) = parent_from_joint · motion(q)`.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeJoint {
    /// Joint name (from the URDF).
    pub name: String,
    /// Motion type.
    pub kind: JointKind,
    /// Index of the parent link.
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// The joint frame in the parent link frame (URDF `<origin>`).
    pub parent_from_joint: Isometry3<f64>,
    /// Motion axis in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Index into the joint-value vector `q`, for moving joints.
    pub dof: Option<usize>,
}

/// Errors of kinematic queries.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinError {
    /// The joint vector has the wrong length (style.md §4.3).
    #[error("joint vector has {got} values, the chain has {expected} joints")]
    Dof {
        /// Values given.
        got: usize,
        /// Moving joints of the chain.
        expected: usize,
    },
}

/// A kinematic tree of links connected by joints, in the form URDF describes robots
/// (book §2.5: a linkage is a chain of frames, each placed relative to its parent).
///
/// Joints are stored parents-first, so one pass computes every link pose. For the book's
/// robots the URDF joint origins are the DH `K_i` transforms of spec kinematics.md §2
/// ("DH → URDF mapping"), so link frames of this tree reproduce the DH frames.
#[derive(Clone, Debug, PartialEq)]
pub struct JointTree {
    /// Link names; index 0 is the root.
    pub links: Vec<String>,
    /// Joints, ordered so that each joint's parent link is placed before it.
    pub joints: Vec<TreeJoint>,
    /// Number of moving joints (length of `q`).
    pub dof: usize,
}

impl JointTree {
    /// Poses `root_from_link` of every link (indexed like `links`) at joint values `q`
    /// (rad for revolute, m for prismatic joints).
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>, KinError> {
        let mut out = Vec::with_capacity(self.links.len());
        self.link_poses_into(q, &mut out)?;
        Ok(out)
    }

    /// As [`Self::link_poses`], filling `out` (resized to the link count) without allocating
    /// once it has the capacity: for the per-tick loop.
    pub fn link_poses_into(
        &self,
        q: &[f64],
        out: &mut Vec<Isometry3<f64>>,
    ) -> Result<(), KinError> {
        if q.len() != self.dof {
            return Err(KinError::Dof {
                got: q.len(),
                expected: self.dof,
            });
        }
        out.clear();
        out.resize(self.links.len(), Isometry3::identity());
        for j in &self.joints {
            let motion = match (j.kind, j.dof) {
                (JointKind::Revolute, Some(i)) => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&j.axis, q[i]),
                ),
                (JointKind::Prismatic, Some(i)) => Isometry3::from_parts(
                    Translation3::from(j.axis.into_inner() * q[i]),
                    UnitQuaternion::identity(),
                ),
                _ => Isometry3::identity(),
            };
            out[j.child] = out[j.parent] * j.parent_from_joint * motion;
        }
        Ok(())
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l == name)
    }

    /// The moving joints in `q` order.
    pub fn moving_joints(&self) -> impl Iterator<Item = &TreeJoint> {
        let mut v: Vec<&TreeJoint> = self.joints.iter().filter(|j| j.dof.is_some()).collect();
        v.sort_by_key(|j| j.dof);
        v.into_iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::pose_from_xyz_rpy;
    use approx::assert_relative_eq;
    use std::f64::consts::FRAC_PI_2;

    /// The book's one-joint planar robot (Example 2.3, eq. 2.16) followed by a fixed tool
    /// joint at L along x: FK = R(z, θ) T(L, 0, 0).
    fn one_joint(l: f64) -> JointTree {
        JointTree {
            links: vec!["base".into(), "link".into(), "gripper".into()],
            joints: vec![
                TreeJoint {
                    name: "j1".into(),
                    kind: JointKind::Revolute,
                    parent: 0,
                    child: 1,
                    parent_from_joint: Isometry3::identity(),
                    axis: Vector3::z_axis(),
                    dof: Some(0),
                },
                TreeJoint {
                    name: "tool".into(),
                    kind: JointKind::Fixed,
                    parent: 1,
                    child: 2,
                    parent_from_joint: pose_from_xyz_rpy([l, 0.0, 0.0], [0.0; 3]),
                    axis: Vector3::z_axis(),
                    dof: None,
                },
            ],
            dof: 1,
        }
    }

    #[test]
    fn one_joint_robot_fk_matches_eq_2_16() {
        let tree = one_joint(0.5);
        for theta in [0.0, 0.3, FRAC_PI_2, -2.0] {
            let poses = tree.link_poses(&[theta]).unwrap();
            let p = poses[2].translation.vector;
            assert_relative_eq!(
                p,
                Vector3::new(0.5 * theta.cos(), 0.5 * theta.sin(), 0.0),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn wrong_dof_is_a_typed_error() {
        let tree = one_joint(0.5);
        assert_eq!(
            tree.link_poses(&[0.0, 1.0]).unwrap_err(),
            KinError::Dof {
                got: 2,
                expected: 1
            }
        );
    }

    #[test]
    fn prismatic_joint_translates_along_axis() {
        let mut tree = one_joint(0.5);
        tree.joints[0].kind = JointKind::Prismatic;
        let poses = tree.link_poses(&[0.2]).unwrap();
        assert_relative_eq!(
            poses[2].translation.vector,
            Vector3::new(0.5, 0.0, 0.2),
            epsilon = 1e-12
        );
    }
}
