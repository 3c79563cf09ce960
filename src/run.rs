//! The run: one step function shared by the CLI, the tests and the benchmarks
//! (style.md §2.2), and the loop around it.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nalgebra::Isometry3;

use crate::clock::{Schedule, ScheduleCursor, Tick};
use crate::control::{self, Commands, ControllerState, Inbox};
use crate::math::fnv1a64;
use crate::metrics::Metrics;
use crate::model::{BodyKind, Model};
use crate::record::{RecordError, Recorder};
use crate::report::Report;
use crate::sim::servo::ServoState;
use crate::sim::{Contact, World};

/// Everything of a run that changes per step, apart from the rapier world (style.md §2.1).
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Ticks done.
    pub tick: Tick,
    /// One servo state per robot.
    pub servos: Vec<ServoState>,
    /// The controller's state.
    pub controller: ControllerState,
}

/// What one step produced, for metrics and the recorder.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Whether the controller ran in this step.
    pub controller_ran: bool,
    /// Robots whose drives hit a limit in this step.
    pub saturated: Vec<bool>,
    /// rapier quarantined a body with non-finite numbers.
    pub non_finite: bool,
    /// Controller events of this step: (robot, kind, message).
    pub events: Vec<(usize, &'static str, String)>,
}

/// Wall time (ns) spent in each phase of the loop over `steps` steps, measured only when
/// profiling is on (`medrob bench core`): it never feeds back into the simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Steps measured.
    pub steps: u64,
    /// Scripted (kinematic) bodies posed for the next tick.
    pub motion_ns: u64,
    /// Encoders read and the controller run.
    pub control_ns: u64,
    /// Servo models integrated and the links posed by forward kinematics.
    pub servo_fk_ns: u64,
    /// rapier's step.
    pub physics_ns: u64,
    /// Touching pairs collected (exact distances).
    pub contacts_ns: u64,
    /// Metrics observing the step.
    pub metrics_ns: u64,
    /// The recorder observing the step (when recording).
    pub recording_ns: u64,
}

impl PhaseTimes {
    /// Phase names and their total times, in loop order.
    pub fn phases(&self) -> [(&'static str, u64); 7] {
        [
            ("motion", self.motion_ns),
            ("control", self.control_ns),
            ("servo_fk", self.servo_fk_ns),
            ("physics", self.physics_ns),
            ("contacts", self.contacts_ns),
            ("metrics", self.metrics_ns),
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
pub struct Simulation<'m> {
    model: &'m Model,
    world: World,
    state: State,
    /// `world_from_link` of every link of every robot, after the last step (f64 ground truth).
    link_poses: Vec<Vec<Isometry3<f64>>>,
    commands: Commands,
    encoders: Vec<Vec<f64>>,
    contacts: Vec<Contact>,
    report: StepReport,
    profile: Option<PhaseTimes>,
}

impl<'m> Simulation<'m> {
    /// Builds the world of `model` at tick 0: robots at their initial joint values, bodies
    /// at their initial poses.
    pub fn new(model: &'m Model) -> Self {
        let mut world = World::new(model.sim);
        if model.floor {
            world.add_floor();
        }
        let mut link_poses = Vec::with_capacity(model.robots.len());
        let mut servos = Vec::with_capacity(model.robots.len());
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
            servos.push(r.servo.initial_state(&r.initial_q));
        }
        for b in &model.bodies {
            let (kinematic, mass) = match &b.kind {
                BodyKind::Static => (false, None),
                BodyKind::Dynamic { mass_kg } => (false, Some(*mass_kg)),
                BodyKind::Kinematic(_) => (true, None),
            };
            let start = match &b.kind {
                BodyKind::Kinematic(m) => m.pose_at(&b.world_from_body, 0.0),
                _ => b.world_from_body,
            };
            world.add_body(&b.shape, &start, kinematic, mass, b.friction);
        }
        let commands = Commands::for_robots(model.robots.iter().map(|r| r.description.dof()));
        let encoders = servos.iter().map(|s| s.q.clone()).collect();
        Self {
            model,
            world,
            state: State {
                tick: 0,
                servos,
                controller: ControllerState::initial(&model.controller),
            },
            link_poses,
            commands,
            encoders,
            contacts: Vec::new(),
            report: StepReport {
                saturated: vec![false; model.robots.len()],
                ..StepReport::default()
            },
            profile: None,
        }
    }

    /// Advances from tick n to n + 1, in this order (style.md §6 "One tick"):
    /// 1. kinematic bodies get their scripted poses for t[n+1];
    /// 2. (sensors sample — none yet);
    /// 3. the controller runs if due at n, and its set-points enter the servo latency queues;
    /// 4. each robot's servo integrates q[n] → q[n+1] and the links are posed by forward
    ///    kinematics at q[n+1] (kinematic bodies);
    /// 5. rapier steps (contacts, dynamic bodies pushed by the links);
    /// 6. the touching pairs are collected for metrics, which (with the recorder) only read.
    pub fn step(&mut self) -> &StepReport {
        let model = self.model;
        let n = self.state.tick;
        let dt = model.sim.dt_s();
        let t_next = (n + 1) as f64 * dt;
        let mut clock = self.profile.is_some().then(Instant::now);
        for (i, b) in model.bodies.iter().enumerate() {
            if let BodyKind::Kinematic(m) = &b.kind {
                self.world
                    .set_body_next_pose(i, &m.pose_at(&b.world_from_body, t_next));
            }
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.motion_ns);
        // The encoders read the drives' joint positions (noise-free for now).
        for (enc, servo) in self.encoders.iter_mut().zip(&self.state.servos) {
            enc.copy_from_slice(&servo.q);
        }
        self.report.controller_ran = control::update(
            &model.controller,
            &model.robots,
            &mut self.state.controller,
            &Inbox {
                encoders: &self.encoders,
            },
            n,
            dt,
            &mut self.commands,
        );
        self.report.events.clear();
        self.report.events.append(&mut self.commands.events);
        lap(&mut self.profile, &mut clock, |p| &mut p.control_ns);
        for (i, r) in model.robots.iter().enumerate() {
            let servo = &mut self.state.servos[i];
            if self.commands.fresh[i] {
                r.servo.command(servo, n, &self.commands.joint[i]);
            }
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
                Err(e) => self.report.events.push((
                    i,
                    "fk_failure",
                    format!("robot `{}`: links not posed: {e}", r.id),
                )),
            }
        }
        lap(&mut self.profile, &mut clock, |p| &mut p.servo_fk_ns);
        self.world.step();
        lap(&mut self.profile, &mut clock, |p| &mut p.physics_ns);
        self.state.tick = n + 1;
        self.world.contacts_into(&mut self.contacts);
        self.report.non_finite = self.world.has_non_finite();
        lap(&mut self.profile, &mut clock, |p| &mut p.contacts_ns);
        if let Some(p) = self.profile.as_mut() {
            p.steps += 1;
        }
        &self.report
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
    pub fn model(&self) -> &'m Model {
        self.model
    }

    /// The run state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The rapier world (ground truth: for metrics and the recorder only).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// `world_from_link` of every link of robot `i` (ground truth).
    pub fn link_poses(&self, i: usize) -> &[Isometry3<f64>] {
        &self.link_poses[i]
    }

    /// Robot links touching something after the last step.
    pub fn contacts(&self) -> &[Contact] {
        &self.contacts
    }

    /// The last step's report.
    pub fn last_report(&self) -> &StepReport {
        &self.report
    }

    /// A stable digest of the state: tick, every joint position and velocity (bitwise), and
    /// every rapier body pose.
    pub fn digest(&self) -> u64 {
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&self.state.tick.to_le_bytes());
        for s in &self.state.servos {
            for v in s.q.iter().chain(&s.v) {
                bytes.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
        bytes.extend_from_slice(&self.world.digest().to_le_bytes());
        fnv1a64(&bytes)
    }
}

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Write a rerun recording here.
    pub record: Option<PathBuf>,
    /// Show a progress bar (only honoured on a terminal).
    pub progress: bool,
    /// Set by a signal handler (or another thread) to stop the run early; the report and the
    /// recording of the ticks so far are still written.
    pub stop: Option<Arc<AtomicBool>>,
    /// Measure the wall time of each phase of the loop into the report's `performance.phases`.
    pub profile: bool,
}

/// A run that could not be carried out (as opposed to one whose expectations failed).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The recording could not be written.
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// Runs `model` to its end (or until the physics produce non-finite numbers), returning
/// the report. Recording, when asked for, is buffered in memory and written at the end.
pub fn run(model: &Model, opts: &RunOptions) -> Result<Report, RunError> {
    let started = Instant::now();
    let mut recorder = opts
        .record
        .as_deref()
        .map(|p| Recorder::create(model, p))
        .transpose()?;
    let mut sim = Simulation::new(model);
    if opts.profile {
        sim.profile_phases();
    }
    let (mut metrics_ns, mut recording_ns) = (0u64, 0u64);
    let timed = |on: bool| on.then(Instant::now);
    let mut metrics = Metrics::new(model);
    metrics.observe(&sim);
    let record_schedule = Schedule::new(model.record_hz, model.sim.physics_hz);
    let mut record_cursor = ScheduleCursor::default();
    if let Some(r) = recorder.as_mut()
        && record_cursor.due(&record_schedule, 0)
    {
        r.observe(&sim, &metrics)?;
    }
    let bar = progress_bar(opts.progress, model.n_ticks);
    let mut completed = true;
    let mut stop_reason = None;
    while sim.state().tick < model.n_ticks {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            completed = false;
            stop_reason = Some("interrupted");
            break;
        }
        sim.step();
        let t0 = timed(opts.profile);
        metrics.observe(&sim);
        if let Some(t) = t0 {
            metrics_ns += t.elapsed().as_nanos() as u64;
        }
        if sim.last_report().non_finite {
            completed = false;
            stop_reason = Some("non-finite physics");
        }
        let tick = sim.state().tick;
        if let Some(r) = recorder.as_mut()
            && (record_cursor.due(&record_schedule, tick) || !completed)
        {
            let t0 = timed(opts.profile);
            r.observe(&sim, &metrics)?;
            if let Some(t) = t0 {
                recording_ns += t.elapsed().as_nanos() as u64;
            }
        }
        if let Some(b) = &bar
            && tick.is_multiple_of(1000)
        {
            b.set_position(tick);
        }
        if !completed {
            break;
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let simulated = metrics.finish(&sim, completed);
    if let Some(r) = recorder {
        r.finish(&simulated)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut report = Report::new(model, simulated, sim.digest(), wall_s, sim.state().tick);
    report.stop_reason = stop_reason.map(str::to_string);
    report.performance.phases = sim.phase_times().map(|p| PhaseTimes {
        metrics_ns,
        recording_ns,
        ..p
    });
    Ok(report)
}

fn progress_bar(wanted: bool, n: u64) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !wanted || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(n);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ticks  {elapsed} ~{eta} left")
    {
        bar.set_style(style);
    }
    Some(bar)
}
