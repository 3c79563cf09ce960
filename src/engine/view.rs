//! The read-only view of the room (design.md §2.1): what sensors, probes and the recorder
//! may read, ground truth included. Controllers never get one; they get their inbox.

use nalgebra::Isometry3;

use crate::clock::{Stamped, Tick};
use crate::events::RunEvent;
use crate::ids::{BodyId, RobotId};
use crate::model::Model;
use crate::sensors::Reading;
use crate::sim::servo::ServoState;
use crate::sim::{Contact, World};

/// The room at one tick, read-only.
#[derive(Clone, Copy)]
pub struct WorldView<'a> {
    pub(super) model: &'a Model,
    pub(super) tick: Tick,
    pub(super) world: &'a World,
    pub(super) link_poses: &'a [Vec<Isometry3<f64>>],
    pub(super) servos: &'a [ServoState],
    pub(super) contacts: &'a [Contact],
    pub(super) events: &'a [RunEvent],
    pub(super) inbox: &'a [Option<Stamped<Reading>>],
    pub(super) tool_seen_at: &'a [Vec<Option<Tick>>],
    pub(super) tasks: &'a [crate::control::TaskSlot],
}

impl<'a> WorldView<'a> {
    /// The model of the run.
    pub fn model(&self) -> &'a Model {
        self.model
    }

    /// The tick viewed.
    pub fn tick(&self) -> Tick {
        self.tick
    }

    /// Its time (s).
    pub fn t_s(&self) -> f64 {
        self.tick as f64 * self.model.sim.dt_s()
    }

    /// The physics step (s).
    pub fn dt_s(&self) -> f64 {
        self.model.sim.dt_s()
    }

    /// `world_from_link` of every link of a robot.
    pub fn link_poses(&self, robot: RobotId) -> &'a [Isometry3<f64>] {
        &self.link_poses[robot.index()]
    }

    /// What the correctors of a task believe about its plan (identity without correctors).
    pub fn correction(
        &self,
        task: crate::ids::TaskId,
    ) -> &'a crate::control::stack::PlanCorrection {
        &self.tasks[task.index()].correction
    }

    /// Where a task's plan clock is now: the time, less what it stood still while its device
    /// was held (the time to compare the device with its plan at).
    pub fn plan_time(&self, task: crate::ids::TaskId) -> crate::control::TaskTime {
        self.tasks[task.index()].plan_time(self.tick)
    }

    /// Whether a task's safety checks held its device at its last update.
    pub fn task_held(&self, task: crate::ids::TaskId) -> bool {
        self.tasks[task.index()].held
    }

    /// The beam of a task with a `beam_enable` check as last decided (None without a beam).
    pub fn beam_on(&self, task: crate::ids::TaskId) -> Option<bool> {
        self.tasks[task.index()].beam_on
    }

    /// `world_from_flange` of a robot.
    pub fn world_from_flange(&self, robot: RobotId) -> Isometry3<f64> {
        let r = &self.model.robots[robot.index()];
        self.link_poses[robot.index()][r.description.flange]
    }

    /// `world_from_tool` of a robot (its flange with the scene's tool offset).
    pub fn world_from_tool(&self, robot: RobotId) -> Isometry3<f64> {
        let r = &self.model.robots[robot.index()];
        self.world_from_flange(robot) * r.flange_from_tool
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

    /// Robot links touching something.
    pub fn contacts(&self) -> &'a [Contact] {
        self.contacts
    }

    /// The events of the step that led to this tick.
    pub fn events(&self) -> &'a [RunEvent] {
        self.events
    }

    /// The latest reading sensor `s` delivered (what the controllers see).
    pub fn delivered(&self, s: crate::ids::SensorId) -> Option<&'a Stamped<Reading>> {
        self.inbox.get(s.index())?.as_ref()
    }

    /// When tool `k` of tracker `s` was last measured in a delivered reading.
    pub fn tool_seen_at(&self, s: crate::ids::SensorId, k: usize) -> Option<Tick> {
        *self.tool_seen_at.get(s.index())?.get(k)?
    }

    /// The same view with `events` in place of the step's: for feeding a probe scripted
    /// events in tests.
    pub fn with_events(self, events: &'a [RunEvent]) -> Self {
        Self { events, ..self }
    }

    /// The rapier world, for the queries of `sim` (ray casts, distances).
    pub fn world(&self) -> &'a World {
        self.world
    }
}
