//! The command line: one module per command, each owning its flags (clap `Args`) and its
//! work; `main.rs` only calls [`main`].

pub mod answer;
pub mod bench;
pub mod drr;
pub mod kin;
pub mod list;
pub mod nlocalizer;
pub mod phantom;
pub mod plan;
pub mod predict;
pub mod register;
pub mod run;
pub mod schema;
pub mod serve;
pub mod sweep;
pub mod trace;
pub mod validate;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// The `medrob` command line.
#[derive(Parser)]
#[command(
    name = "medrob",
    version,
    about = "Physics-simulated surgical robotics testbed: run scene files headless, check expectations, record to rerun"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene: print a summary, check its expectations (exit 0/1), optionally record.
    Run(run::Args),
    /// Run a study: a scene over axes of overrides and seeds, by local workers, one point
    /// (`--index`), or as a Slurm / Kubernetes job array (`--emit`); `sweep collect` merges
    /// the runs into one table (Parquet, CSV, per-group summaries).
    Sweep(sweep::Args),
    /// Serve a scene as a live room over OpenIGTLink (3D Slicer, PLUS clients): tracked
    /// tools and x-rays out, targets and start/pause/stop in.
    Serve(serve::Args),
    /// Check a scene without running it.
    Validate(validate::Args),
    /// Print the JSON Schema of scene files, for editors (completion, checks as you type).
    Schema(schema::Args),
    /// List the shipped scenes and robot models (carried in the binary), or the scenes and
    /// URDFs of folders.
    List(list::Args),
    /// Forward and inverse kinematics of a robot, as JSON.
    Kin {
        #[command(subcommand)]
        which: kin::Command,
    },
    /// Run a motion predictor (book ch. 8) on a trace: the predicted series as CSV, the
    /// measures (RMS, relative RMS, max error, jitter) as JSON.
    Predict(predict::Args),
    /// Generate a breathing trace from generator G (spec motion §2.2) as CSV on stdout: a
    /// preset with any of its parameters changed (irregular breathing on demand).
    Trace(trace::Args),
    /// The DRR a C-arm at joint values q takes of a CT (NIfTI in HU, or a phantom): a PNG,
    /// and a JSON summary on stdout.
    Drr(drr::Args),
    /// A stereotaxic slice registered to the frame by its N-localizer dots (book §1.1.3):
    /// the pixel → frame map, the check on the parallel rods, and the targets' frame
    /// coordinates, as JSON. Exit 1 when the parallel-rod check fails (a detection error or
    /// a swapped rod).
    Nlocalizer(nlocalizer::Args),
    /// Write a procedural CT phantom (head, femur) as NIfTI: the CT in HU, optionally its
    /// labels and its MR-like twin.
    Phantom(phantom::Args),
    /// Registration on files: point sets (CSV, PLY) and volumes (NIfTI); JSON on stdout.
    Register {
        #[command(subcommand)]
        which: register::Command,
    },
    /// Radiosurgery inverse planning on a scene's [plan]: nodes the robot reaches, LP beam
    /// weights, DVH and conformity; the plan file (--out) and a recording (--record). Exit 1
    /// when the constraints cannot all hold (the violated groups are listed).
    Plan(plan::Args),
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        which: bench::Command,
    },
}

/// Parses the command line and runs the command. Exit codes: 0 done (every expectation
/// met), 1 an expectation or a gate failed (or the run stopped early), 2 bad input.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Run(a) => run::main(a),
        Command::Sweep(a) => sweep::main(a),
        Command::Serve(a) => serve::main(a),
        Command::Validate(a) => validate::main(a),
        Command::Schema(a) => schema::main(a),
        Command::List(a) => list::main(a),
        Command::Kin { which } => kin::main(which),
        Command::Predict(a) => predict::main(a),
        Command::Trace(a) => trace::main(a),
        Command::Drr(a) => drr::main(a),
        Command::Nlocalizer(a) => nlocalizer::main(a),
        Command::Phantom(a) => phantom::main(a),
        Command::Register { which } => register::main(which),
        Command::Plan(a) => plan::main(a),
        Command::Bench { which } => bench::main(which),
    }
}

/// Splits a `--param key=value` flag into its key and finite number; the error names the
/// flag.
pub fn param_assignment(assignment: &str) -> Result<(&str, f64), String> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| format!("--param {assignment}: write key=value"))?;
    let v: f64 = value
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .ok_or_else(|| format!("--param {assignment}: not a finite number"))?;
    Ok((key.trim(), v))
}

/// Parses `n` finite numbers separated by spaces or commas, each within ±`max`; `what`
/// says what the range is (`"pixel coordinates"`). Errors name the flag and the text.
pub fn parse_numbers(
    flag: &str,
    text: &str,
    n: usize,
    max: f64,
    what: &str,
) -> Result<Vec<f64>, String> {
    let shown = crate::text::escape_capped(text);
    let mut v = Vec::with_capacity(n);
    for w in text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
    {
        match w.parse::<f64>() {
            Ok(x) if x.is_finite() => v.push(x),
            Ok(_) => {
                return Err(format!(
                    "{flag} \"{shown}\": {} is not a finite number",
                    crate::text::escape_capped(w)
                ));
            }
            Err(_) => {
                return Err(format!(
                    "{flag} \"{shown}\": `{}` is not a number",
                    crate::text::escape_capped(w)
                ));
            }
        }
    }
    if v.len() != n {
        return Err(format!(
            "{flag} \"{shown}\": expected {n} numbers, got {}",
            v.len()
        ));
    }
    if let Some(x) = v.iter().find(|x| x.abs() > max) {
        return Err(format!(
            "{flag} \"{shown}\": {} is outside ±{}, the range of {what}",
            crate::bounds::fmt_num(*x),
            crate::bounds::fmt_num(max)
        ));
    }
    Ok(v)
}
