//! `medrob bench …`: speed as ratios within one run (these machines are shared and noisy;
//! shared/design.md §7), printed as JSON.

pub mod control;
pub mod core;
pub mod kinematics;
pub mod planning;
pub mod prediction;
pub mod registration;

use std::path::PathBuf;
use std::process::ExitCode;

use super::answer::json_answer;

/// Benchmarks (JSON on stdout).
#[derive(clap::Subcommand)]
pub enum Command {
    /// Core loop speed with recording off and on.
    Core {
        /// Scene to run (default: the shipped arm_trajectory, `shipped:arm_trajectory`).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Runs per variant; the fastest is reported (1–1000).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=1000))]
        repeats: u16,
    },
    /// Every predictor on the R1 breathing preset at a 115 ms horizon: relative RMS, jitter
    /// and µs per sample.
    Prediction {
        /// Seeds (1–100).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=100))]
        seeds: u64,
        /// Seconds of breathing per seed (60–3600).
        #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(60..=3600))]
        duration_s: u64,
    },
    /// Imaging and registration: DRRs per second (Siddon against a fixed-step marcher).
    Registration {
        /// Renders per method; the fastest counts (1–100).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=100))]
        repeats: u16,
        /// Small sizes (ICP 2k/20k points, MI 64³): the code paths, not the figures.
        #[arg(long)]
        quick: bool,
    },
    /// Control modes 4 and 5: their control ticks, the wall's QP, the signed-distance query,
    /// bone removal, the knee scene's real-time factor.
    Control,
    /// Radiosurgery inverse planning: 1200 beams, the dose rows, the LP by simplex and by
    /// interior point, end to end.
    Planning {
        /// Random beams of the plan (10–5000).
        #[arg(long, default_value_t = 1200, value_parser = clap::value_parser!(u16).range(10..=5000))]
        beams: u16,
    },
    /// Closed-form IK against FK and against rapier's numerical multibody IK.
    Kinematics {
        /// Random poses per robot (10–1000000).
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(10..=1_000_000))]
        poses: u32,
    },
}

/// Runs `medrob bench …`.
pub fn main(c: Command) -> ExitCode {
    match c {
        Command::Prediction { seeds, duration_s } => {
            json_answer(prediction::run(seeds, duration_s as f64))
        }
        Command::Core { scene, repeats } => {
            let scene = scene.unwrap_or_else(core::default_core_scene);
            json_answer(core::core(&scene, usize::from(repeats)).map_err(|e| e.to_string()))
        }
        Command::Registration { repeats, quick } => {
            json_answer(registration::run(usize::from(repeats), quick))
        }
        Command::Control => json_answer(control::run()),
        Command::Planning { beams } => json_answer(planning::run(usize::from(beams))),
        Command::Kinematics { poses } => {
            json_answer(kinematics::kinematics(poses as usize).map_err(|e| e.to_string()))
        }
    }
}
