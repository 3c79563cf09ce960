//! The tracked tools of the room: marker sets carried by a robot's flange or a body (spec
//! registration §10.2 "Tool pose"). Below the families: the optical tracker measures them.

use nalgebra::{Isometry3, Point3};

use crate::ids::{BodyId, RobotId};

/// What carries a tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Carrier {
    /// A robot's flange.
    Flange(RobotId),
    /// A scene body.
    Body(BodyId),
}

/// A tracked tool: markers in its own frame, carried by a flange or a body
/// (spec registration §10.2 "Tool pose").
#[derive(Clone, Debug, PartialEq)]
pub struct ToolModel {
    /// Scene id.
    pub id: String,
    /// What carries it.
    pub carrier: Carrier,
    /// The tool frame in the carrier's frame.
    pub carrier_from_tool: Isometry3<f64>,
    /// Marker centres in the tool frame (m).
    pub markers_in_tool: Vec<Point3<f64>>,
    /// The tip in the tool frame (m).
    pub tip_in_tool: Point3<f64>,
}
