//! The engine: one step function shared by the CLI, the tests and the benchmarks
//! (style.md §2.2), the state it advances, and the read-only [`Observation`] of the run. The
//! scenario driver ([`crate::run`]) loops over it and feeds the outputs; the engine knows
//! nothing of probes, reports or recordings.

mod view;

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Isometry3;

use crate::clock::{Stamped, Tick};
use crate::control::contract::TaskOutput;
use crate::control::{self, Command, Inbox, TaskSlot};
use crate::devices::{self, DeviceState};
use crate::events::{RunEvent, Touched};
use crate::ids::{RobotId, SensorId, TaskId};
use crate::inputs::{InputLog, InputValue, InputWriter};
use crate::model::{BodyKind, Model};
use crate::room::view::RoomView;
use crate::sensors::{self, Reading, SensorState};
use crate::sim::servo::ServoState;
use crate::sim::{Contact, Entity, World};
use crate::sources::{MotionSource, Moves, SourceState};

pub use view::Observation;

/// Everything of a run that changes per step, apart from the rapier world (style.md §6:
/// plain data, `Clone + PartialEq`).
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Ticks done.
    pub tick: Tick,
    /// One drive state per robot.
    pub servos: Vec<ServoState>,
    /// One state per sensor.
    pub sensors: Vec<SensorState>,
    /// The latest delivered reading of each sensor (the controllers' inbox).
    pub inbox: Vec<Option<Stamped<Reading>>>,
    /// Per sensor, per tool: when the tool was last measured in a delivered reading.
    pub tool_seen_at: Vec<Vec<Option<Tick>>>,
    /// One state per task.
    pub tasks: Vec<TaskSlot>,
    /// One state per calibration stage.
    pub stages: Vec<crate::navigation::StageState>,
    /// The touching pairs after the last step (sorted), for contact started/ended events.
    pub touching: Vec<(RobotId, Touched)>,
    /// One state per motion source (a hand's random stream, tremor and drift).
    pub sources: Vec<SourceState>,
    /// The input channels' values (None before the first write).
    pub inputs: Vec<Option<InputValue>>,
    /// What each task published at its last update (the others read it at their next).
    pub outputs: Vec<Option<TaskOutput>>,
    /// One state per robot's device: its last joint set-point, tool, torques.
    pub devices: Vec<DeviceState>,
    /// The loads on each robot's tool (contact, the hand's push).
    pub loads: Vec<crate::room::load::ToolLoad>,
    /// Each body's removable bone as cut so far (None for other bodies).
    pub bones: Vec<Option<crate::imaging::removal::BoneVoxels>>,
}

/// What one step produced, for the outputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Whether any task ran in this step.
    pub controller_ran: bool,
    /// Robots whose drives hit a limit in this step.
    pub saturated: Vec<bool>,
    /// rapier quarantined a body with non-finite numbers.
    pub non_finite: bool,
    /// Events of this step, in the order they happened.
    pub events: Vec<RunEvent>,
    /// Bone voxels a bur removed in this step: the body and the voxel's centre (body frame,
    /// mm).
    pub removed_voxels: Vec<(crate::ids::BodyId, nalgebra::Point3<f64>)>,
}

/// Wall time (ns) spent in each phase of the loop over `steps` steps, measured only when
/// profiling is on (`medrob bench core`): it never feeds back into the simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Steps measured.
    pub steps: u64,
    /// Motion sources: scripted (kinematic) bodies posed for the next tick.
    pub motion_ns: u64,
    /// Sensors sampled and their samples delivered.
    pub sensors_ns: u64,
    /// Control tasks run and the devices resolve their set-points (IK, Jacobian, torques).
    pub control_ns: u64,
    /// Servo models integrated and the links posed by forward kinematics.
    pub servo_fk_ns: u64,
    /// rapier's step.
    pub physics_ns: u64,
    /// Touching pairs collected (exact distances) and contact events.
    pub contacts_ns: u64,
    /// Probes observing the step (measured by the driver).
    pub probes_ns: u64,
    /// The recorder observing the step, when recording (measured by the driver).
    pub recording_ns: u64,
}

impl PhaseTimes {
    /// Phase names and their total times, in loop order.
    pub fn phases(&self) -> [(&'static str, u64); 8] {
        [
            ("motion", self.motion_ns),
            ("sensors", self.sensors_ns),
            ("control", self.control_ns),
            ("servo_fk", self.servo_fk_ns),
            ("physics", self.physics_ns),
            ("contacts", self.contacts_ns),
            ("probes", self.probes_ns),
            ("recording", self.recording_ns),
        ]
    }
}

/// Adds the time since `*since` to the phase `field` picks and restarts the clock.
fn lap(
    profile: &mut Option<PhaseTimes>,
    since: &mut Option<Instant>,
    field: fn(&mut PhaseTimes) -> &mut u64,
) {
    if let (Some(p), Some(t)) = (profile.as_mut(), since.as_mut()) {
        let now = Instant::now();
        *field(p) += now.duration_since(*t).as_nanos() as u64;
        *t = now;
    }
}

/// A world, its state and the per-step scratch buffers. A clone taken mid-run is a branch
/// point: stepped on, it reaches the same final state as the original (physics included).
#[derive(Clone)]
pub struct Simulation {
    /// Shared, never changed: a clone of the simulation (a branch point) shares it too.
    model: Arc<Model>,
    world: World,
    state: State,
    /// `world_from_link` of every link of every robot, after the last step (f64 ground truth).
    link_poses: Vec<Vec<Isometry3<f64>>>,
    /// One command buffer per task.
    commands: Vec<Command>,
    /// The encoder sensor of each robot.
    encoder_of: Vec<usize>,
    contacts: Vec<Contact>,
    touching_now: Vec<(RobotId, Touched)>,
    report: StepReport,
    profile: Option<PhaseTimes>,
    /// Body poses the motion sources wrote for the next tick (scratch).
    moves: Vec<(crate::ids::BodyId, Isometry3<f64>)>,
    /// The operator's switches for the inbox (scratch, from the inputs).
    switches: Vec<Option<bool>>,
    /// The tasks' commanded targets for the inbox (scratch, from the inputs).
    targets: Vec<Option<Isometry3<f64>>>,
    /// Every change of every input, when logging (`--inputs-out`, replay tests).
    input_log: Option<(InputLog, Vec<Option<InputValue>>)>,
}

fn touched(e: Entity) -> Touched {
    match e {
        Entity::Body(b) => Touched::Body(b),
        Entity::Floor => Touched::Floor,
        Entity::RobotLink { robot, .. } => Touched::Robot(robot),
    }
}

/// The room of `model` at tick 0: the floor, the robots at their initial joint values and
/// the bodies at their initial poses, with each robot's link poses. A run starts from it;
/// a planner probes it for collisions.
pub fn room_world(model: &Model) -> (World, Vec<Vec<Isometry3<f64>>>) {
    let mut world = World::new(model.sim);
    if model.floor {
        world.add_floor();
    }
    let mut link_poses = Vec::with_capacity(model.robots.len());
    for r in &model.robots {
        let mut poses = Vec::new();
        // The initial joint values were checked against the chain when the scene was
        // compiled, so FK cannot fail here; an empty pose list would only hide links.
        if r.description
            .tree
            .link_poses_into(&r.initial_q, &mut poses)
            .is_ok()
        {
            for p in &mut poses {
                *p = r.world_from_base * *p;
            }
        }
        world.add_robot(&r.description, &poses);
        link_poses.push(poses);
    }
    for b in &model.bodies {
        let (kinematic, mass) = match &b.kind {
            BodyKind::Static => (false, None),
            BodyKind::Dynamic { mass_kg } => (false, Some(*mass_kg)),
            BodyKind::Kinematic(_) | BodyKind::Patient { .. } => (true, None),
        };
        world.add_body(
            &b.shape,
            &b.start_pose(&model.bodies),
            kinematic,
            mass,
            b.friction,
        );
    }
    (world, link_poses)
}

impl Simulation {
    /// Builds the world of `model` at tick 0: robots at their initial joint values, bodies
    /// at their initial poses. The simulation owns (a share of) its model, so a session can
    /// hold both and outlive the scope that loaded the scene.
    pub fn new(model: impl Into<Arc<Model>>) -> Self {
        let shared: Arc<Model> = model.into();
        let model = &*shared;
        let (world, link_poses) = room_world(model);
        let servos = model
            .robots
            .iter()
            .map(|r| r.servo.initial_state(&r.initial_q))
            .collect();
        let commands = model
            .tasks
            .iter()
            .map(|t| Command {
                joint: vec![0.0; model.robots[t.device.index()].description.dof()],
                ..Command::default()
            })
            .collect();
        let encoder_of = (0..model.robots.len())
            .map(|i| {
                model
                    .sensors
                    .iter()
                    .position(|s| {
                        matches!(&s.kind, sensors::SensorKind::Encoders(e) if e.robot.index() == i)
                    })
                    .unwrap_or(usize::MAX)
            })
            .collect();
        Self {
            model: Arc::clone(&shared),
            world,
            state: State {
                tick: 0,
                servos,
                sensors: model
                    .sensors
                    .iter()
                    .map(|s| SensorState::initial(s, model.seed))
                    .collect(),
                inbox: vec![None; model.sensors.len()],
                tool_seen_at: vec![Vec::new(); model.sensors.len()],
                tasks: model
                    .tasks
                    .iter()
                    .map(|t| TaskSlot::initial(t, model.sim.dt_s()))
                    .collect(),
                stages: model
                    .stages
                    .iter()
                    .map(crate::navigation::initial)
                    .collect(),
                touching: Vec::new(),
                sources: model
                    .sources
                    .iter()
                    .map(|k| k.initial(&model.hands))
                    .collect(),
                inputs: vec![None; model.input_channels.len()],
                outputs: vec![None; model.tasks.len()],
                devices: model
                    .robots
                    .iter()
                    .map(|r| DeviceState::initial(&r.initial_q))
                    .collect(),
                loads: vec![Default::default(); model.robots.len()],
                bones: model
                    .bodies
                    .iter()
                    .map(|b| b.removable.as_deref().cloned())
                    .collect(),
            },
            link_poses,
            commands,
            encoder_of,
            contacts: Vec::new(),
            touching_now: Vec::new(),
            report: StepReport {
                saturated: vec![false; model.robots.len()],
                ..StepReport::default()
            },
            profile: None,
            moves: Vec::new(),
            switches: vec![None; model.input_channels.len()],
            targets: vec![None; model.input_channels.len()],
            input_log: None,
        }
    }

    /// Writes an external input channel (a test, a replayed log, a network client) for the
    /// next step: an error if the channel does not exist, is written by a hand of the scene,
    /// carries another kind, or the value is not finite.
    pub fn set_input(&mut self, channel: usize, value: InputValue) -> Result<(), String> {
        let Some(c) = self.model.input_channels.get(channel) else {
            return Err(format!("the scene has no input channel {channel}"));
        };
        if c.writer != InputWriter::External {
            return Err(format!("input `{}` is written by the scene's hand", c.id));
        }
        if c.kind != value.kind() {
            return Err(format!(
                "input `{}` carries a {}, not a {}",
                c.id,
                c.kind.name(),
                value.kind().name()
            ));
        }
        if !value.is_valid() {
            return Err(format!(
                "input `{}`: the value {:?} is not finite or is beyond the room (positions within {} m, forces and moments within {})",
                c.id,
                value.numbers(),
                crate::inputs::MAX_POSITION_M,
                crate::inputs::MAX_WRENCH
            ));
        }
        self.state.inputs[channel] = Some(value);
        Ok(())
    }

    /// Starts logging every change of every input (what a replay needs).
    pub fn log_inputs(&mut self) {
        let n = self.model.input_channels.len();
        self.input_log
            .get_or_insert_with(|| (InputLog::default(), vec![None; n]));
    }

    /// The inputs logged so far.
    pub fn input_log(&self) -> Option<&InputLog> {
        self.input_log.as_ref().map(|(l, _)| l)
    }

    /// The room at the current tick, read-only (for sensors, probes and the recorder).
    pub fn view(&self) -> Observation<'_> {
        Observation {
            room: self.room(),
            model: &self.model,
            contacts: &self.contacts,
            events: &self.report.events,
            inbox: &self.state.inbox,
            tool_seen_at: &self.state.tool_seen_at,
            tasks: &self.state.tasks,
            stages: &self.state.stages,
            devices: &self.state.devices,
            inputs: &self.state.inputs,
            outputs: &self.state.outputs,
            removed_voxels: &self.report.removed_voxels,
        }
    }

    /// The room at the current tick as the sensors sample it.
    fn room(&self) -> RoomView<'_> {
        room_view(
            &self.model,
            self.state.tick,
            &self.world,
            &self.link_poses,
            &self.state.servos,
            &self.state.loads,
            &self.state.bones,
        )
    }

    /// Advances from tick n to n + 1, in this order (style.md §6 "One tick"):
    /// 1. motion sources set the kinematic targets for t[n+1] (scripted bodies);
    /// 2. due sensors sample the view at n into their latency queues;
    /// 3. samples with `available_at ≤ n` reach the inbox (latency 0: the same tick);
    /// 4. calibration stages, then due tasks, run on their inbox; the tasks' set-points enter
    ///    the servo latency queues;
    /// 5. each robot's servo integrates q[n] → q[n+1] and its links are posed by forward
    ///    kinematics at q[n+1] (kinematic bodies);
    /// 6. rapier steps (contacts, dynamic bodies pushed by the links);
    /// 7. the touching pairs are collected and their changes become events; probes and the
    ///    recorder (in the driver) only read.
    pub fn step(&mut self) -> &StepReport {
        let model = &*self.model;
        let n = self.state.tick;
        let dt = model.sim.dt_s();
        let t_next = (n + 1) as f64 * dt;
        let mut clock = self.profile.is_some().then(Instant::now);
        self.report.events.clear();
        self.report.removed_voxels.clear();
        self.moves.clear();
        {
            let world = &self.world;
            let body_pose = |b: crate::ids::BodyId| world.body_pose(b.index());
            let room = crate::sources::Moved {
                bodies: &model.bodies,
                patient: model.patient.as_ref(),
                hands: &model.hands,
                robots: &model.robots,
                link_poses: &self.link_poses,
                body_pose: &body_pose,
            };
            let mut out = Moves {
                poses: &mut self.moves,
                inputs: &mut self.state.inputs,
            };
            for (source, st) in model.sources.iter().zip(self.state.sources.iter_mut()) {
                source.advance(st, room, n as f64 * dt, t_next, &mut out);
            }
        }
        for (b, pose) in &self.moves {
            self.world.set_body_next_pose(b.index(), pose);
        }
        if let Some((log, last)) = self.input_log.as_mut() {
            for (k, v) in self.state.inputs.iter().enumerate() {
                if let Some(v) = v {
                    log.note(n, k, v, &mut last[k]);
                }
            }
        }
        for h in &model.hands {
            if let crate::sources::hand::HandRole::Pushes { robot, .. } = h.role {
                let load = &mut self.state.loads[robot.index()];
                (load.hand_force, load.hand_moment) = match self.state.inputs.get(h.channel) {
                    Some(Some(InputValue::Wrench { force, moment })) => (*force, *moment),
                    _ => Default::default(),
                };
            }
        }
        for (sw, v) in self.switches.iter_mut().zip(&self.state.inputs) {
            *sw = match v {
                Some(InputValue::Switch(b)) => Some(*b),
                _ => None,
            };
        }
        for ((t, v), c) in self
            .targets
            .iter_mut()
            .zip(&self.state.inputs)
            .zip(&model.input_channels)
        {
            *t = match v {
                Some(InputValue::Pose(p)) if c.command => Some(*p),
                _ => None,
            };
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.motion_ns);
        {
            let view = room_view(
                model,
                n,
                &self.world,
                &self.link_poses,
                &self.state.servos,
                &self.state.loads,
                &self.state.bones,
            );
            for (k, (sm, st)) in model
                .sensors
                .iter()
                .zip(self.state.sensors.iter_mut())
                .enumerate()
            {
                sensors::sample_if_due(
                    SensorId::from_index(k),
                    sm,
                    st,
                    &view,
                    n,
                    &mut self.report.events,
                );
            }
        }
        for (((sm, st), latest), seen) in model
            .sensors
            .iter()
            .zip(self.state.sensors.iter_mut())
            .zip(self.state.inbox.iter_mut())
            .zip(self.state.tool_seen_at.iter_mut())
        {
            sensors::deliver(sm, st, n, latest, seen);
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.sensors_ns);
        let now = control::TaskTime {
            tick: n,
            t_s: n as f64 * dt,
        };
        // Each stage sees the stages before it (a digitiser, the pivot calibration of its
        // pointer); the tasks see them all, as updated in this tick.
        for k in 0..self.state.stages.len() {
            let (done, rest) = self.state.stages.split_at_mut(k);
            let inbox = Inbox {
                latest: &self.state.inbox,
                encoder_of: &self.encoder_of,
                tool_seen_at: &self.state.tool_seen_at,
                stages: done,
                outputs: &self.state.outputs,
                switches: &self.switches,
                targets: &self.targets,
            };
            crate::navigation::update(
                crate::ids::StageId::from_index(k),
                &model.stages[k],
                &mut rest[0],
                &inbox,
                &model.robots,
                now,
                &mut self.report.events,
            );
        }
        let inbox = Inbox {
            latest: &self.state.inbox,
            encoder_of: &self.encoder_of,
            tool_seen_at: &self.state.tool_seen_at,
            stages: &self.state.stages,
            outputs: &self.state.outputs,
            switches: &self.switches,
            targets: &self.targets,
        };
        self.report.controller_ran = false;
        for (k, ((task, slot), cmd)) in model
            .tasks
            .iter()
            .zip(self.state.tasks.iter_mut())
            .zip(self.commands.iter_mut())
            .enumerate()
        {
            let ran = control::update(
                TaskId::from_index(k),
                task,
                &model.robots,
                slot,
                &inbox,
                now,
                cmd,
            );
            self.report.controller_ran |= ran;
            self.report.events.append(&mut cmd.events);
            for s in &cmd.acquire {
                if let Some(st) = self.state.sensors.get_mut(s.index()) {
                    sensors::request(st);
                }
            }
        }
        // Published after every task ran: a task reads the others' outputs of earlier ticks.
        for (out, cmd) in self.state.outputs.iter_mut().zip(self.commands.iter_mut()) {
            if let Some(o) = cmd.output.take() {
                *out = Some(o);
            }
        }
        for (task, cmd) in model.tasks.iter().zip(&self.commands) {
            let i = task.device.index();
            devices::apply(
                task.device,
                &model.robots[i],
                &mut self.state.devices[i],
                &mut self.state.servos[i],
                cmd,
                n,
                &mut self.report.events,
            );
        }
        for (i, r) in model.robots.iter().enumerate() {
            if let Some(ch) = r.guided_by {
                devices::guide(
                    RobotId::from_index(i),
                    r,
                    &mut self.state.devices[i],
                    &mut self.state.servos[i],
                    self.state.inputs.get(ch).and_then(|v| v.as_ref()),
                    n,
                    &mut self.report.events,
                );
            }
            devices::tick(&mut self.state.devices[i]);
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.control_ns);
        for (i, r) in model.robots.iter().enumerate() {
            let servo = &mut self.state.servos[i];
            self.report.saturated[i] = r.servo.step(servo, n);
            let poses = &mut self.link_poses[i];
            match r.description.tree.link_poses_into(&servo.q, poses) {
                Ok(()) => {
                    for p in poses.iter_mut() {
                        *p = r.world_from_base * *p;
                    }
                    self.world.set_robot_next_poses(i, poses);
                }
                // The links keep their last poses; the run says why instead of going on silently.
                Err(error) => self.report.events.push(RunEvent::FkFailed {
                    robot: RobotId::from_index(i),
                    error,
                }),
            }
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.servo_fk_ns);
        self.world.step();
        lap(&mut self.profile, &mut clock, |p| &mut p.physics_ns);
        self.state.tick = n + 1;
        self.world.contacts_into(&mut self.contacts);
        self.contact_events();
        self.tool_contacts();
        self.report.non_finite = self.world.has_non_finite();
        if self.report.non_finite {
            self.report.events.push(RunEvent::NonFinite);
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.contacts_ns);
        if let Some(p) = self.profile.as_mut() {
            p.steps += 1;
        }
        &self.report
    }

    /// Turns the touching pairs into contact started/ended events, one per pair and episode
    /// (a robot touching another robot is one pair, reported for the lower id).
    fn contact_events(&mut self) {
        let now = &mut self.touching_now;
        now.clear();
        for c in &self.contacts {
            let other = touched(c.other);
            now.push(match other {
                Touched::Robot(r) if r < c.robot => (r, Touched::Robot(c.robot)),
                _ => (c.robot, other),
            });
        }
        now.sort();
        now.dedup();
        let prev = &self.state.touching;
        for &(robot, other) in now.iter() {
            if prev.binary_search(&(robot, other)).is_err() {
                self.report
                    .events
                    .push(RunEvent::ContactStarted { robot, other });
            }
        }
        for &(robot, other) in prev {
            if now.binary_search(&(robot, other)).is_err() {
                self.report
                    .events
                    .push(RunEvent::ContactEnded { robot, other });
            }
        }
        std::mem::swap(&mut self.state.touching, &mut self.touching_now);
    }

    /// The contact force on each tool tip (a robot with an effector) from the bodies that
    /// resist it ([`crate::room::load`]): the deepest penetration of the tip's sphere.
    fn tool_contacts(&mut self) {
        let model = &*self.model;
        let dt = model.sim.dt_s();
        for (i, r) in model.robots.iter().enumerate() {
            let Some(radius) = r.effector.map(|e| e.radius_m()) else {
                continue;
            };
            let Some(flange) = self.link_poses[i].get(r.description.flange) else {
                continue;
            };
            let tip = crate::room::load::tip_centre(&(flange * r.flange_from_tool));
            let mut deepest = None;
            for (b, body) in model.bodies.iter().enumerate() {
                let Some(k) = body.stiffness else { continue };
                let id = crate::ids::BodyId::from_index(b);
                if let Some(sp) = self
                    .world
                    .signed_distance(crate::sim::Entity::Body(id), &tip)
                {
                    let depth = radius - sp.distance;
                    if depth > 0.0 && deepest.is_none_or(|(_, d, _, _)| depth > d) {
                        deepest = Some((id, depth, sp.normal, k));
                    }
                }
            }
            self.state.loads[i].update_contact(deepest, dt);
            if r.effector.is_some_and(|e| e.cuts()) && self.state.devices[i].tool_on {
                for (b, bone) in self.state.bones.iter_mut().enumerate() {
                    let Some(bone) = bone else { continue };
                    let body = self.world.body_pose(b);
                    let p_mm = (body.inverse_transform_point(&tip).coords * 1e3).into();
                    let id = crate::ids::BodyId::from_index(b);
                    let removed = &mut self.report.removed_voxels;
                    bone.remove_sphere(&p_mm, radius * 1e3, &mut |c| removed.push((id, *c)));
                }
            }
        }
    }

    /// Asks an on-request sensor for a sample at the next tick, as a controller's
    /// `Command::acquire` does.
    pub fn request(&mut self, sensor: SensorId) {
        if let Some(st) = self.state.sensors.get_mut(sensor.index()) {
            sensors::request(st);
        }
    }

    /// Turns on the measurement of wall time per phase (see [`PhaseTimes`]).
    pub fn profile_phases(&mut self) {
        self.profile.get_or_insert_with(PhaseTimes::default);
    }

    /// The phase times measured so far, if profiling is on.
    pub fn phase_times(&self) -> Option<PhaseTimes> {
        self.profile
    }

    /// The model being run.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The run state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The last step's report.
    pub fn last_report(&self) -> &StepReport {
        &self.report
    }

    /// A stable digest of everything that changes in a run: the whole [`State`] (see
    /// [`State::digest`]) and every rapier body's pose, next pose and velocities. Two
    /// simulations with equal digests step on alike.
    pub fn digest(&self) -> u64 {
        let mut h = crate::math::Fnv1a::new();
        h.update(&self.state.digest().to_le_bytes());
        h.update(&self.world.digest().to_le_bytes());
        h.finish()
    }
}

impl State {
    /// A stable digest of the state: FNV-1a over the `Debug` form of its parts, which shows
    /// every number exactly (Rust prints an f64 so that it reads back to the same bits). It
    /// covers the joints and velocities, the sensors' latency queues and random streams, the
    /// inbox, the tasks' and stages' states, the inputs, the devices, the loads and the
    /// bones; large arrays (images, bone voxels) print as the hash of their contents. The
    /// motion sources are left out: a hand is the operator, outside the room, and what it
    /// does enters through the inputs, so a run replayed from its input log (the hand taken
    /// out) reaches the live run's digest.
    pub fn digest(&self) -> u64 {
        use std::fmt::Write;
        // Every field named, so that a new one is a decision here.
        let State {
            tick,
            servos,
            sensors,
            inbox,
            tool_seen_at,
            tasks,
            stages,
            touching,
            sources: _,
            inputs,
            outputs,
            devices,
            loads,
            bones,
        } = self;
        let mut h = crate::math::Fnv1a::new();
        // Writing into a hasher cannot fail.
        let _ = write!(
            h,
            "{tick:?}{servos:?}{sensors:?}{inbox:?}{tool_seen_at:?}{tasks:?}{stages:?}\
             {touching:?}{inputs:?}{outputs:?}{devices:?}{loads:?}{bones:?}"
        );
        h.finish()
    }
}

/// The room of `model` at `tick`, from the parts of the engine that hold it (fields
/// borrowed one by one, so that the sensors' states stay free to change).
fn room_view<'a>(
    model: &'a Model,
    tick: Tick,
    world: &'a World,
    link_poses: &'a [Vec<Isometry3<f64>>],
    servos: &'a [ServoState],
    loads: &'a [crate::room::load::ToolLoad],
    bones: &'a [Option<crate::imaging::removal::BoneVoxels>],
) -> RoomView<'a> {
    RoomView {
        tick,
        dt_s: model.sim.dt_s(),
        robots: &model.robots,
        tools: &model.tools,
        patient: model.patient.as_ref(),
        world,
        link_poses,
        servos,
        loads,
        bones,
    }
}
