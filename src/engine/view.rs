//! What probes and the recorder observe of a run at one tick (design.md §2.1): the room as
//! the sensors see it ([`RoomView`], ground truth included), and the run's own state on
//! top: the model, the contacts and events of the step, what the sensors delivered, what
//! each task's stack decided. Controllers never get one; they get their inbox.

use std::ops::Deref;

use crate::clock::{Stamped, Tick};
use crate::control::contract::PlanCorrection;
use crate::control::{TaskSlot, TaskTime};
use crate::events::RunEvent;
use crate::ids::{SensorId, TaskId};
use crate::model::Model;
use crate::room::view::RoomView;
use crate::sensors::Reading;
use crate::sim::Contact;

/// The run at one tick, read-only; the room's queries through [`Deref`] to its
/// [`RoomView`].
#[derive(Clone, Copy)]
pub struct Observation<'a> {
    pub(super) room: RoomView<'a>,
    pub(super) model: &'a Model,
    pub(super) contacts: &'a [Contact],
    pub(super) events: &'a [RunEvent],
    pub(super) inbox: &'a [Option<Stamped<Reading>>],
    pub(super) tool_seen_at: &'a [Vec<Option<Tick>>],
    pub(super) tasks: &'a [TaskSlot],
    pub(super) stages: &'a [crate::navigation::StageState],
    pub(super) devices: &'a [crate::devices::DeviceState],
    pub(super) inputs: &'a [Option<crate::inputs::InputValue>],
    pub(super) outputs: &'a [Option<crate::control::contract::TaskOutput>],
    pub(super) removed_voxels: &'a [(crate::ids::BodyId, nalgebra::Point3<f64>)],
}

impl<'a> Deref for Observation<'a> {
    type Target = RoomView<'a>;

    fn deref(&self) -> &RoomView<'a> {
        &self.room
    }
}

impl<'a> Observation<'a> {
    /// The model of the run.
    pub fn model(&self) -> &'a Model {
        self.model
    }

    /// The room as the sensors see it.
    pub fn room(&self) -> RoomView<'a> {
        self.room
    }

    /// What the correctors of a task believe about its plan (identity without correctors).
    pub fn correction(&self, task: TaskId) -> &'a PlanCorrection {
        &self.tasks[task.index()].correction
    }

    /// Where a task's plan clock is now: the time, less what it stood still while its device
    /// was held (the time to compare the device with its plan at).
    pub fn plan_time(&self, task: TaskId) -> TaskTime {
        self.tasks[task.index()].plan_time(self.room.tick)
    }

    /// What each corrector of a task remembers, in stack order (what it found, to compare
    /// with the truth).
    pub fn correctors(&self, task: TaskId) -> &'a [crate::control::stack::CorrectorState] {
        &self.tasks[task.index()].correctors
    }

    /// What a task's executor remembers (its belief, to compare with the truth).
    pub fn task_state(&self, task: TaskId) -> &'a crate::control::TaskState {
        &self.tasks[task.index()].state
    }

    /// What a tool-path task asks for at its plan time, in its plan's frame, and whether it
    /// dwells there (None for other tasks).
    pub fn asked_pose(&self, task: TaskId) -> Option<(nalgebra::Isometry3<f64>, bool)> {
        let slot = &self.tasks[task.index()];
        match (&self.model.tasks[task.index()].kind, &slot.state) {
            (crate::control::TaskKind::Cartesian(p), crate::control::TaskState::Cartesian(st)) => {
                Some(p.asked_at(st, slot.plan_time(self.room.tick).t_s))
            }
            _ => None,
        }
    }

    /// The tool pose a tool-path task asks for in the world now, as its correctors place it
    /// (None for other tasks).
    pub fn asked_world_pose(&self, task: TaskId) -> Option<nalgebra::Isometry3<f64>> {
        let slot = &self.tasks[task.index()];
        match (&self.model.tasks[task.index()].kind, &slot.state) {
            (crate::control::TaskKind::Cartesian(p), crate::control::TaskState::Cartesian(st)) => {
                let t_s = slot.plan_time(self.room.tick).t_s;
                Some(p.world_target(st, &slot.correction.world_from_plan, t_s).0)
            }
            _ => None,
        }
    }

    /// Whether a task's safety checks held its device at its last update.
    pub fn task_held(&self, task: TaskId) -> bool {
        self.tasks[task.index()].held
    }

    /// The beam of a task with a `beam_enable` check: its device's tool, as the check last
    /// allowed it (None for a task without a beam).
    pub fn beam_on(&self, task: TaskId) -> Option<bool> {
        let t = &self.model.tasks[task.index()];
        t.safety
            .iter()
            .any(|k| matches!(k, crate::control::stack::SafetyKind::BeamEnable(_)))
            .then(|| self.devices[t.device.index()].tool_on)
    }

    /// A robot's device: its last set-point, tool, torques.
    pub fn device(&self, robot: crate::ids::RobotId) -> &'a crate::devices::DeviceState {
        &self.devices[robot.index()]
    }

    /// The value of input channel `k` now (None before its first write).
    pub fn input(&self, k: usize) -> Option<&'a crate::inputs::InputValue> {
        self.inputs.get(k)?.as_ref()
    }

    /// Bone voxels a bur removed in the step that led here (body, centre in mm, body frame).
    pub fn removed_voxels(&self) -> &'a [(crate::ids::BodyId, nalgebra::Point3<f64>)] {
        self.removed_voxels
    }

    /// What task `task` last published.
    pub fn task_output(&self, task: TaskId) -> Option<&'a crate::control::contract::TaskOutput> {
        self.outputs.get(task.index())?.as_ref()
    }

    /// What calibration stage `k` has collected and found so far.
    pub fn stage(&self, k: crate::ids::StageId) -> &'a crate::navigation::StageState {
        &self.stages[k.index()]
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
    pub fn delivered(&self, s: SensorId) -> Option<&'a Stamped<Reading>> {
        self.inbox.get(s.index())?.as_ref()
    }

    /// When tool `k` of tracker `s` was last measured in a delivered reading.
    pub fn tool_seen_at(&self, s: SensorId, k: usize) -> Option<Tick> {
        *self.tool_seen_at.get(s.index())?.get(k)?
    }

    /// The same observation with `events` in place of the step's: for feeding a probe
    /// scripted events in tests.
    pub fn with_events(self, events: &'a [RunEvent]) -> Self {
        Self { events, ..self }
    }
}
