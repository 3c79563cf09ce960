//! The read-only room at one tick as the sensors sample it (design.md §2.1): the robots'
//! links and drives, the bodies, the tools, the patient and the physics world for line of
//! sight. Ground truth: what a sensor measures, with its own noise. It holds nothing of
//! the controllers or the run, so a sensor kind depends on the room alone, not on the
//! engine that builds the view.

use nalgebra::Isometry3;

use crate::clock::Tick;
use crate::ids::{BodyId, RobotId, ToolId};
use crate::room::robot::RobotModel;
use crate::room::tool::{Carrier, ToolModel};
use crate::sim::servo::ServoState;
use crate::sim::{Entity, World};
use crate::sources::patient::PatientModel;

/// The room at one tick, read-only.
#[derive(Clone, Copy)]
pub struct RoomView<'a> {
    pub(crate) tick: Tick,
    pub(crate) dt_s: f64,
    pub(crate) robots: &'a [RobotModel],
    pub(crate) tools: &'a [ToolModel],
    pub(crate) patient: Option<&'a PatientModel>,
    pub(crate) world: &'a World,
    pub(crate) link_poses: &'a [Vec<Isometry3<f64>>],
    pub(crate) servos: &'a [ServoState],
    pub(crate) loads: &'a [crate::room::load::ToolLoad],
    pub(crate) bones: &'a [Option<crate::imaging::removal::BoneVoxels>],
}

impl<'a> RoomView<'a> {
    /// The tick viewed.
    pub fn tick(&self) -> Tick {
        self.tick
    }

    /// Its time (s).
    pub fn t_s(&self) -> f64 {
        self.tick as f64 * self.dt_s
    }

    /// The physics step (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The robots, in scene order.
    pub fn robots(&self) -> &'a [RobotModel] {
        self.robots
    }

    /// The tracked tools, in scene order.
    pub fn tools(&self) -> &'a [ToolModel] {
        self.tools
    }

    /// The phantom patient, if the room has one.
    pub fn patient(&self) -> Option<&'a PatientModel> {
        self.patient
    }

    /// `world_from_link` of every link of a robot.
    pub fn link_poses(&self, robot: RobotId) -> &'a [Isometry3<f64>] {
        &self.link_poses[robot.index()]
    }

    /// `world_from_flange` of a robot.
    pub fn world_from_flange(&self, robot: RobotId) -> Isometry3<f64> {
        let r = &self.robots[robot.index()];
        self.link_poses[robot.index()][r.description.flange]
    }

    /// `world_from_tool` of a robot (its flange with the scene's tool offset).
    pub fn world_from_tool(&self, robot: RobotId) -> Isometry3<f64> {
        let r = &self.robots[robot.index()];
        self.world_from_flange(robot) * r.flange_from_tool
    }

    /// A body's removable bone as cut so far (None for other bodies).
    pub fn bone(&self, body: BodyId) -> Option<&'a crate::imaging::removal::BoneVoxels> {
        self.bones.get(body.index())?.as_ref()
    }

    /// The loads on a robot's tool now (contact, the hand's push).
    pub fn load(&self, robot: RobotId) -> &'a crate::room::load::ToolLoad {
        &self.loads[robot.index()]
    }

    /// A robot's joint positions (rad / m): the drive's true state.
    pub fn joints(&self, robot: RobotId) -> &'a [f64] {
        &self.servos[robot.index()].q
    }

    /// A robot's drive state: set-points, interpolation, saturation count.
    pub fn drive(&self, robot: RobotId) -> &'a ServoState {
        &self.servos[robot.index()]
    }

    /// `world_from_body` of a scene body.
    pub fn body_pose(&self, body: BodyId) -> Isometry3<f64> {
        self.world.body_pose(body.index())
    }

    /// `world_from_tool` of a tracked tool, and the physics entity that carries it (which a
    /// line of sight to its own markers may pass through).
    pub fn tool_pose(&self, tool: ToolId) -> (Isometry3<f64>, Entity) {
        let t = &self.tools[tool.index()];
        match t.carrier {
            Carrier::Flange(r) => {
                let link = self.robots[r.index()].description.flange;
                (
                    self.world_from_flange(r) * t.carrier_from_tool,
                    Entity::RobotLink { robot: r, link },
                )
            }
            Carrier::Body(b) => (self.body_pose(b) * t.carrier_from_tool, Entity::Body(b)),
        }
    }

    /// The rapier world, for the queries of `sim` (ray casts, distances).
    pub fn world(&self) -> &'a World {
        self.world
    }
}
