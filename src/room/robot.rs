//! The robots of the room: a URDF description placed at its base, with its drives and tool
//! offset. Below the families: sensors read a robot's geometry, executors solve its
//! kinematics, the model holds the list.

use std::sync::Arc;

use nalgebra::Isometry3;

use crate::sim::servo::ServoModel;
use crate::sim::urdf::RobotDescription;

/// A robot placed in the room.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Scene id.
    pub id: String,
    /// Kinematics, limits, geometry.
    pub description: Arc<RobotDescription>,
    /// Where its base is.
    pub world_from_base: Isometry3<f64>,
    /// Initial joint values (rad / m).
    pub initial_q: Vec<f64>,
    /// Servo model of its drives.
    pub servo: ServoModel,
    /// `flange_from_tool`.
    pub flange_from_tool: Isometry3<f64>,
    /// A radiopaque instrument on the flange.
    pub instrument: Option<Instrument>,
}

/// A solid carried by a robot's flange that x-rays see (a drill guide, a needle holder).
#[derive(Clone, Debug, PartialEq)]
pub struct Instrument {
    /// Its shape, in its frame.
    pub shape: crate::sim::shape::Shape,
    /// `flange_from_instrument`.
    pub flange_from_instrument: Isometry3<f64>,
    /// What it is made of, as x-rays see it.
    pub tissue: crate::imaging::attenuation::Tissue,
}

impl Instrument {
    /// Its solid in the flange's frame (mm).
    pub fn xray_parts(&self) -> Vec<crate::imaging::phantom::Part> {
        let pose = self.flange_from_instrument;
        let pose_mm = crate::math::isometry_mm(&pose);
        vec![crate::imaging::phantom::Part::new(
            self.shape.solid_mm(),
            pose_mm,
            self.tissue,
        )]
    }
}

impl RobotModel {
    /// `world_from_tool` at joint values `q` by the URDF joint tree (ground truth for
    /// metrics and the recorder; the controllers use the closed-form model).
    pub fn world_from_tool(&self, q: &[f64]) -> Option<Isometry3<f64>> {
        Some(self.world_from_base * self.description.flange_pose(q).ok()? * self.flange_from_tool)
    }
}
