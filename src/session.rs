//! A session: one run of a model, stepped by a driver and observed as it goes. It owns its
//! model (shared), the engine's simulation, the probes and the recorder, and finishes into
//! the report. The drivers are thin loops over it: [`crate::run::run`] (a scene to its end,
//! also what each point of a study runs) and `medrob serve` (the live room over
//! OpenIGTLink); none has its own copy of the loop's order (step, observe, record).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use crate::clock::{Schedule, ScheduleCursor, Tick};
use crate::engine::{Observation, PhaseTimes, Simulation, StepReport};
use crate::inputs::InputValue;
use crate::model::Model;
use crate::output::probes::Probes;
use crate::output::record::{RecordError, Recorder};
use crate::output::report::Report;

/// What a session keeps besides the report.
#[derive(Clone, Debug, Default)]
pub struct SessionOptions {
    /// Write a rerun recording here (buffered in memory, written by [`Session::finish`]).
    pub record: Option<PathBuf>,
    /// Measure the wall time of each phase of the loop into the report's
    /// `performance.phases`.
    pub profile: bool,
    /// Log every change of every input (what `--inputs-out` writes and a replay reads).
    pub log_inputs: bool,
}

/// A run that could not be carried out (as opposed to one whose expectations failed).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The recording could not be written.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A replayed input does not fit the scene's channel, or the input log cannot be written.
    #[error("{0}")]
    Inputs(String),
}

/// One run of a model, from tick 0 to its end or until stopped.
pub struct Session {
    model: Arc<Model>,
    sim: Simulation,
    probes: Probes,
    recorder: Option<Recorder>,
    record_schedule: Schedule,
    record_cursor: ScheduleCursor,
    started: Instant,
    prepare_s: f64,
    profile: bool,
    probes_ns: u64,
    recording_ns: u64,
    stop_reason: Option<String>,
}

impl Session {
    /// Builds the room of `model` at tick 0, prepares what its correctors render offline,
    /// and observes tick 0 (probes, and the recorder when asked for).
    pub fn start(model: impl Into<Arc<Model>>, opts: &SessionOptions) -> Result<Self, RunError> {
        let started = Instant::now();
        let model: Arc<Model> = model.into();
        let mut probes = Probes::for_model(&model);
        let mut recorder = opts
            .record
            .as_deref()
            .map(|p| Recorder::create(&model, &probes, p))
            .transpose()?;
        let prepare_started = Instant::now();
        prepare_offline(&model);
        let prepare_s = prepare_started.elapsed().as_secs_f64();
        let mut sim = Simulation::new(Arc::clone(&model));
        if opts.profile {
            sim.profile_phases();
        }
        if opts.log_inputs {
            sim.log_inputs();
        }
        probes.observe(&sim.view());
        let record_schedule = Schedule::new(model.record_hz, model.sim.physics_hz);
        let mut record_cursor = ScheduleCursor::default();
        if let Some(r) = recorder.as_mut()
            && record_cursor.due(&record_schedule, 0)
        {
            r.observe(&sim.view(), &probes)?;
        }
        Ok(Self {
            model,
            sim,
            probes,
            recorder,
            record_schedule,
            record_cursor,
            started,
            prepare_s,
            profile: opts.profile,
            probes_ns: 0,
            recording_ns: 0,
            stop_reason: None,
        })
    }

    /// The model being run.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// Ticks done.
    pub fn tick(&self) -> Tick {
        self.sim.state().tick
    }

    /// Whether the run is over: it reached the scene's end, or was stopped.
    pub fn is_over(&self) -> bool {
        self.stop_reason.is_some() || self.tick() >= self.model.n_ticks
    }

    /// Why the run stopped before its end, if it did.
    pub fn stop_reason(&self) -> Option<&str> {
        self.stop_reason.as_deref()
    }

    /// The room at the current tick, read-only.
    pub fn view(&self) -> Observation<'_> {
        self.sim.view()
    }

    /// The simulation (its state and digest), read-only.
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// What the last step produced (its events, the voxels it removed).
    pub fn last_step(&self) -> &StepReport {
        self.sim.last_report()
    }

    /// Writes an external input channel for the next step (see [`Simulation::set_input`]).
    pub fn set_input(&mut self, channel: usize, value: InputValue) -> Result<(), String> {
        self.sim.set_input(channel, value)
    }

    /// Stops the run before its end (`interrupted`, a client's `stop`): the report says why
    /// and the recording keeps the ticks so far. The first reason given is kept.
    pub fn stop(&mut self, reason: &str) {
        self.stop_reason.get_or_insert_with(|| reason.to_string());
    }

    /// Advances one tick and observes it: the probes every tick, the recorder at its rate
    /// (and at the last tick of a run that stops). Non-finite physics stop the run. A
    /// session that is over does not step.
    pub fn step(&mut self) -> Result<(), RunError> {
        if self.is_over() {
            return Ok(());
        }
        self.sim.step();
        let timed = |on: bool| on.then(Instant::now);
        let t0 = timed(self.profile);
        self.probes.observe(&self.sim.view());
        if let Some(t) = t0 {
            self.probes_ns += t.elapsed().as_nanos() as u64;
        }
        if self.sim.last_report().non_finite {
            self.stop("non-finite physics");
        }
        let tick = self.tick();
        let last = self.stop_reason.is_some();
        if let Some(r) = self.recorder.as_mut()
            && (self.record_cursor.due(&self.record_schedule, tick) || last)
        {
            let t0 = timed(self.profile);
            r.observe(&self.sim.view(), &self.probes)?;
            if let Some(t) = t0 {
                self.recording_ns += t.elapsed().as_nanos() as u64;
            }
        }
        Ok(())
    }

    /// The inputs logged so far as JSON lines, if logging (see
    /// [`SessionOptions::log_inputs`]).
    pub fn input_log_json_lines(&self) -> Option<String> {
        self.sim
            .input_log()
            .map(|log| log.to_json_lines(&self.model.input_channels))
    }

    /// Ends the run: the probes' metrics and expectations, the recording written, and the
    /// report (completed only if the run reached its end without being stopped).
    pub fn finish(self) -> Result<Report, RunError> {
        let completed = self.stop_reason.is_none() && self.tick() >= self.model.n_ticks;
        let stop_reason = match (&self.stop_reason, completed) {
            (Some(r), _) => Some(r.clone()),
            (None, false) => Some("stopped".to_string()),
            (None, true) => None,
        };
        let simulated = self.probes.finish(&self.sim.view(), completed);
        if let Some(r) = self.recorder {
            r.finish(&simulated)?;
        }
        let wall_s = self.started.elapsed().as_secs_f64();
        let mut report = Report::new(
            &self.model,
            simulated,
            self.sim.digest(),
            wall_s,
            self.sim.state().tick,
        );
        report.stop_reason = stop_reason;
        report.performance.prepare_s = self.prepare_s;
        report.performance.phases = self.sim.phase_times().map(|p| PhaseTimes {
            probes_ns: self.probes_ns,
            recording_ns: self.recording_ns,
            ..p
        });
        Ok(report)
    }
}

/// Renders, before the first tick, what the scene's correctors prepare offline: each DRR
/// registration's CT volume and library (spec registration.md §2.4 step 1). A preparation
/// that fails is reported by its corrector at its first tick.
fn prepare_offline(model: &Model) {
    for task in &model.tasks {
        for c in &task.correctors {
            if let crate::control::stack::CorrectorKind::DrrRegistration(d) = c {
                let _ = d.prepared.get();
            }
        }
    }
}
