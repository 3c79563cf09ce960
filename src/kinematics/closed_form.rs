//! The book's closed-form models a robot description can declare (`<medrob_kinematics>` in
//! a URDF): which model, and where its DH base frame sits in the robot's root frame. Plain
//! kinematics data, so controllers and tools can use it without the simulation.

use nalgebra::Isometry3;

/// Which of the book's closed-form models a URDF follows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AnalyticKind {
    /// The six-joint elbow manipulator (Table C.1).
    Elbow6(crate::kinematics::arm6::Elbow6),
    /// The seven-joint DLR/KUKA arm (Table 3.1).
    Lbr7(crate::kinematics::arm7::Lbr7),
    /// The C-arm (Table 3.2); its flange link is the beam frame O5 (z = beam axis).
    CArm(crate::kinematics::carm::CArm),
    /// A stereotaxic frame's needle mechanism (Ex. 1.1, eq. 1.3); its flange is the needle's
    /// tip, z along the needle.
    Needle(crate::kinematics::arc::NeedleMechanism),
}

impl AnalyticKind {
    /// The model is an arm whose tool takes any pose it reaches (six- or seven-joint).
    pub fn is_arm(&self) -> bool {
        matches!(self, AnalyticKind::Elbow6(_) | AnalyticKind::Lbr7(_))
    }

    /// The model has no roll about its tool's z (a needle): poses are compared by their
    /// axis.
    pub fn axis_only(&self) -> bool {
        matches!(self, AnalyticKind::Needle(_))
    }
}

/// A closed-form model and where its DH base frame sits in the URDF root frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyticModel {
    /// The model.
    pub kind: AnalyticKind,
    /// `urdf_root_from_dh_base` (the book's base frame of the six-joint arm is at the shoulder).
    pub root_from_dh_base: Isometry3<f64>,
}

impl AnalyticModel {
    /// `root_from_flange` by the closed-form model (None if `q` has the wrong length).
    pub fn flange_pose(&self, q: &[f64]) -> Option<Isometry3<f64>> {
        let local = match self.kind {
            AnalyticKind::Elbow6(r) => r.fk(&<[f64; 6]>::try_from(q).ok()?),
            AnalyticKind::Lbr7(r) => r.fk(&<[f64; 7]>::try_from(q).ok()?),
            AnalyticKind::CArm(c) => c.chain().fk(q).ok()?,
            AnalyticKind::Needle(n) => n.fk(&<[f64; 5]>::try_from(q).ok()?),
        };
        Some(self.root_from_dh_base * local)
    }

    /// Number of joints of the model.
    pub fn dof(&self) -> usize {
        match self.kind {
            AnalyticKind::Elbow6(_) => 6,
            AnalyticKind::Lbr7(_) => 7,
            AnalyticKind::CArm(_) | AnalyticKind::Needle(_) => 5,
        }
    }
}
