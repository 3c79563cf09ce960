//! The scenario driver: a [`Session`] stepped to the scene's end, with replayed inputs fed
//! before their ticks, a stop flag polled, and a progress bar. `medrob run` and each point
//! of a study (`medrob sweep`) run through it.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::model::Model;
use crate::output::report::Report;
pub use crate::session::RunError;
use crate::session::{Session, SessionOptions};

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

/// Runs `model` to its end (or until the physics produce non-finite numbers, or the stop
/// flag is set), returning the report. Recording, when asked for, is buffered in memory and
/// written at the end.
pub fn run(model: impl Into<Arc<Model>>, opts: &RunOptions) -> Result<Report, RunError> {
    let mut session = Session::start(
        model,
        &SessionOptions {
            record: opts.record.clone(),
            profile: opts.profile,
            log_inputs: opts.inputs_out.is_some(),
        },
    )?;
    let replay = opts
        .replay
        .as_ref()
        .map_or(&[][..], |l| l.records.as_slice());
    let mut next_input = 0;
    let bar = progress_bar(opts.progress, session.model().n_ticks, "ticks");
    while !session.is_over() {
        if opts
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            session.stop("interrupted");
            break;
        }
        let now = session.tick();
        while let Some(r) = replay.get(next_input).filter(|r| r.tick <= now) {
            session
                .set_input(r.channel, r.value)
                .map_err(|e| RunError::Inputs(format!("--inputs: tick {}: {e}", r.tick)))?;
            next_input += 1;
        }
        session.step()?;
        if let Some(b) = &bar
            && session.tick().is_multiple_of(1000)
        {
            b.set_position(session.tick());
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let (Some(path), Some(lines)) = (&opts.inputs_out, session.input_log_json_lines()) {
        crate::files::write(path, lines)
            .map_err(|e| RunError::Inputs(format!("--inputs-out {e}")))?;
    }
    session.finish()
}

/// A progress bar over `n` `unit`s on stderr, only when `wanted` and stderr is a terminal
/// (a log file gets no bar codes).
pub fn progress_bar(wanted: bool, n: u64, unit: &str) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !wanted || n == 0 || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(n);
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "{{bar:40}} {{pos}}/{{len}} {unit}  {{elapsed}} ~{{eta}} left"
    )) {
        bar.set_style(style);
    }
    Some(bar)
}
