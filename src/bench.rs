//! `medrob bench core`: speed of the core loop on a scene, with recording off and on, as
//! ratios measured in the same process (these machines are shared and noisy, so only
//! ratios within one run are meaningful; shared/design.md §7).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::run::{RunError, RunOptions, run};
use crate::scene::{self, SceneError};

/// Result of the core benchmark (the JSON printed by `medrob bench core`).
#[derive(Clone, Debug, Serialize)]
pub struct CoreBench {
    /// Scene benchmarked.
    pub scene: String,
    /// Physics rate (Hz).
    pub physics_hz: f64,
    /// Simulated time per run (s).
    pub duration_s: f64,
    /// Runs per variant (the fastest is reported).
    pub repeats: usize,
    /// Physics steps per wall-clock second, recording off.
    pub steps_per_second_recording_off: f64,
    /// Physics steps per wall-clock second, recording on.
    pub steps_per_second_recording_on: f64,
    /// Real-time factor, recording off.
    pub rtf_recording_off: f64,
    /// Real-time factor, recording on (file written and flushed).
    pub rtf_recording_on: f64,
    /// Share of the recording-on run time spent on recording: `1 − t_off / t_on`.
    pub recording_cost_ratio: f64,
    /// Fastest wall time per run, recording off (s).
    pub wall_s_recording_off: f64,
    /// Fastest wall time per run, recording on (s).
    pub wall_s_recording_on: f64,
}

/// A benchmark that could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The scene is bad.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A run failed.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// The shipped scene the core benchmark uses by default (carried in the binary).
pub fn default_core_scene() -> PathBuf {
    PathBuf::from(format!("{}arm_trajectory", crate::assets::PREFIX))
}

/// The fastest of the runs: on a shared machine the slow ones measure the neighbours.
fn fastest(v: Vec<f64>) -> f64 {
    v.into_iter().fold(f64::INFINITY, f64::min)
}

/// Runs `scene` `repeats` times with recording off and on, alternating, after one warm-up.
pub fn core(scene_path: &Path, repeats: usize) -> Result<CoreBench, BenchError> {
    let model = scene::load(scene_path, &[])?;
    let repeats = repeats.max(1);
    let rrd = std::env::temp_dir().join(format!("medrob-bench-{}.rrd", std::process::id()));
    run(&model, &RunOptions::default())?;
    let (mut off, mut on) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        off.push(run(&model, &RunOptions::default())?.performance.wall_time_s);
        on.push(
            run(
                &model,
                &RunOptions {
                    record: Some(rrd.clone()),
                    progress: false,
                    stop: None,
                },
            )?
            .performance
            .wall_time_s,
        );
    }
    let _ = std::fs::remove_file(&rrd);
    let (t_off, t_on) = (fastest(off), fastest(on));
    let ticks = model.n_ticks as f64;
    Ok(CoreBench {
        scene: scene_path.display().to_string(),
        physics_hz: model.sim.physics_hz,
        duration_s: model.duration_s,
        repeats,
        steps_per_second_recording_off: ticks / t_off,
        steps_per_second_recording_on: ticks / t_on,
        rtf_recording_off: model.duration_s / t_off,
        rtf_recording_on: model.duration_s / t_on,
        recording_cost_ratio: (1.0 - t_off / t_on).max(0.0),
        wall_s_recording_off: t_off,
        wall_s_recording_on: t_on,
    })
}
