//! The scenario driver: the loop around the engine's step, feeding the probes and the
//! recorder and writing the report. The engine ([`crate::engine`]) knows nothing of them.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::clock::{Schedule, ScheduleCursor};
use crate::engine::{PhaseTimes, Simulation};
use crate::model::Model;
use crate::output::probes::Probes;
use crate::output::record::{RecordError, Recorder};
use crate::output::report::Report;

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
    /// Write the run's inputs (what its hands wrote, or what was replayed) here, as JSON
    /// lines ([`crate::inputs::InputLog::to_json_lines`]).
    pub inputs_out: Option<PathBuf>,
    /// Feed these inputs, each before the step of its tick: the model must take its
    /// inputs from outside ([`Model::with_external_inputs`]).
    pub replay: Option<crate::inputs::InputLog>,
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

/// Runs `model` to its end (or until the physics produce non-finite numbers), returning
/// the report. Recording, when asked for, is buffered in memory and written at the end.
pub fn run(model: &Model, opts: &RunOptions) -> Result<Report, RunError> {
    let started = Instant::now();
    let mut probes = Probes::for_model(model);
    let mut recorder = opts
        .record
        .as_deref()
        .map(|p| Recorder::create(model, &probes, p))
        .transpose()?;
    let prepare_started = Instant::now();
    prepare_offline(model);
    let prepare_s = prepare_started.elapsed().as_secs_f64();
    let mut sim = Simulation::new(model);
    if opts.profile {
        sim.profile_phases();
    }
    if opts.inputs_out.is_some() {
        sim.log_inputs();
    }
    let replay = opts
        .replay
        .as_ref()
        .map_or(&[][..], |l| l.records.as_slice());
    let mut next_input = 0;
    let (mut probes_ns, mut recording_ns) = (0u64, 0u64);
    let timed = |on: bool| on.then(Instant::now);
    probes.observe(&sim.view());
    let record_schedule = Schedule::new(model.record_hz, model.sim.physics_hz);
    let mut record_cursor = ScheduleCursor::default();
    if let Some(r) = recorder.as_mut()
        && record_cursor.due(&record_schedule, 0)
    {
        r.observe(&sim.view(), &probes)?;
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
        let now = sim.state().tick;
        while let Some(r) = replay.get(next_input).filter(|r| r.tick <= now) {
            sim.set_input(r.channel, r.value)
                .map_err(|e| RunError::Inputs(format!("--inputs: tick {}: {e}", r.tick)))?;
            next_input += 1;
        }
        sim.step();
        let t0 = timed(opts.profile);
        probes.observe(&sim.view());
        if let Some(t) = t0 {
            probes_ns += t.elapsed().as_nanos() as u64;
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
            r.observe(&sim.view(), &probes)?;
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
    let simulated = probes.finish(&sim.view(), completed);
    if let Some(r) = recorder {
        r.finish(&simulated)?;
    }
    if let (Some(path), Some(log)) = (&opts.inputs_out, sim.input_log()) {
        crate::files::write(path, log.to_json_lines(&model.input_channels))
            .map_err(|e| RunError::Inputs(format!("--inputs-out {e}")))?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let mut report = Report::new(model, simulated, sim.digest(), wall_s, sim.state().tick);
    report.stop_reason = stop_reason.map(str::to_string);
    report.performance.prepare_s = prepare_s;
    report.performance.phases = sim.phase_times().map(|p| PhaseTimes {
        probes_ns,
        recording_ns,
        ..p
    });
    Ok(report)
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
