//! `medrob run`: a scene headless, with its summary, its expectations (exit 0/1), and
//! optionally a recording and a JSON report.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use super::answer::{bad_input, say};
use crate::files::check_outputs;
use crate::run::{RunOptions, run};

/// Run a scene: print a summary, check its expectations (exit 0/1), optionally record.
#[derive(clap::Args)]
pub struct Args {
    /// The scene file (TOML), or `shipped:NAME` for a shipped scene (`medrob list`).
    scene: PathBuf,
    /// Write a rerun recording (.rrd) here.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Write the expectations as JUnit XML here (one testcase each), for CI.
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// Override a scene value, e.g. --set scene.seed=8 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the run's inputs (its hands' poses, pushes and pedals) here, as JSON lines.
    #[arg(long, value_name = "FILE")]
    inputs_out: Option<PathBuf>,
    /// Replay inputs written by --inputs-out: the scene's hands are taken out and their
    /// channels fed from the file, tick by tick (the same seed gives the same run, bit for bit).
    #[arg(long, value_name = "FILE")]
    inputs: Option<PathBuf>,
    /// No progress bar and no summary (the exit code and --report still tell).
    #[arg(long, short)]
    quiet: bool,
}

/// SIGINT and SIGTERM set the flag the run loop polls, so an interrupted run still writes
/// its report and a recording that opens; a second SIGINT ends the process at once.
pub fn stop_on_signals() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop));
        let _ = signal_hook::flag::register(sig, Arc::clone(&stop));
    }
    stop
}

/// Runs `medrob run`.
pub fn main(a: Args) -> ExitCode {
    let outputs = crate::files::given(&[
        ("--record", a.record.as_deref()),
        ("--report", a.report.as_deref()),
        ("--junit", a.junit.as_deref()),
        ("--inputs-out", a.inputs_out.as_deref()),
    ]);
    // The paths first (a missing folder is said before a long load), then against every
    // file the scene read.
    let replayed: Vec<(&str, &std::path::Path)> =
        a.inputs.iter().map(|p| ("--inputs", p.as_path())).collect();
    if let Err(m) = check_outputs(&replayed, &outputs) {
        return bad_input(m);
    }
    let mut model = match crate::scene::load(&a.scene, &a.set) {
        Ok(m) => m,
        Err(e) => return bad_input(e),
    };
    let replay = match &a.inputs {
        None => None,
        Some(path) => match read_inputs(path, &model) {
            Ok(log) => {
                model = model.with_external_inputs();
                Some(log)
            }
            Err(e) => return bad_input(e),
        },
    };
    let inputs: Vec<(&str, &std::path::Path)> = model
        .inputs
        .iter()
        .map(|p| ("(read by the scene)", p.as_path()))
        .chain(replayed.iter().copied())
        .collect();
    if let Err(m) = check_outputs(&inputs, &outputs) {
        return bad_input(m);
    }
    let result = match run(
        model,
        &RunOptions {
            record: a.record,
            progress: !a.quiet,
            stop: Some(stop_on_signals()),
            profile: false,
            inputs_out: a.inputs_out,
            replay,
        },
    ) {
        Ok(r) => r,
        Err(e) => return bad_input(e),
    };
    if !a.quiet {
        say(&result.summary());
    }
    if let Some(path) = a.report
        && let Err(e) = crate::files::write(&path, result.to_json())
    {
        return bad_input(format!("--report {e}"));
    }
    if let Some(path) = a.junit
        && let Err(e) = crate::files::write(&path, result.to_junit())
    {
        return bad_input(format!("--junit {e}"));
    }
    ExitCode::from(result.exit_code())
}

/// The largest input log read (bytes).
const MAX_INPUT_LOG_BYTES: u64 = 1 << 30;

/// An input log for `model`'s channels, read from `path`; the error names the file and line.
fn read_inputs(
    path: &std::path::Path,
    model: &crate::model::Model,
) -> Result<crate::inputs::InputLog, String> {
    let shown = path.display();
    if model.input_channels.is_empty() {
        return Err(format!(
            "--inputs {shown}: the scene has no inputs to replay (no [[hand]])"
        ));
    }
    let bytes = crate::assets::read_data_file(path, MAX_INPUT_LOG_BYTES)
        .map_err(|e| format!("--inputs {shown}: {e}"))?;
    let text =
        String::from_utf8(bytes).map_err(|e| format!("--inputs {shown}: not UTF-8 text ({e})"))?;
    crate::inputs::InputLog::from_json_lines(&text, &model.input_channels)
        .map_err(|e| format!("--inputs {shown}: {e}"))
}
