//! `medrob bench core`: speed of the core loop on a scene, with recording off and on, as
//! ratios measured in the same process (these machines are shared and noisy, so only
//! ratios within one run are meaningful; shared/design.md §7).

use std::path::{Path, PathBuf};

use std::time::Instant;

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
    /// Where a step's time goes, recording on: per phase, µs per step and share of the loop
    /// (fastest of the profiled runs; the timers add about 0.2 µs a step).
    pub phases_recording_on: std::collections::BTreeMap<String, PhaseShare>,
    /// The shipped breathing phantom (patient, tracker, imager), benchmarked alongside the
    /// scene given, when that is another scene.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phantom: Option<Box<PhantomBench>>,
}

/// The phantom scene's figures in [`CoreBench::phantom`].
#[derive(Clone, Debug, Serialize)]
pub struct PhantomBench {
    /// The core figures of the phantom scene.
    pub core: CoreBench,
    /// One optical sample of one marker (µs): working volume, facing, two ray casts through
    /// the room, noise; averaged over every watched marker and tool marker.
    pub optical_sample_us_per_marker: f64,
    /// One physics step of the same room (µs), measured in the same process.
    pub physics_step_us: f64,
    /// `optical_sample_us_per_marker / physics_step_us`.
    pub optical_marker_per_physics_step: f64,
}

/// One phase of the loop in [`CoreBench::phases_recording_on`].
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PhaseShare {
    /// Microseconds per physics step.
    pub us_per_step: f64,
    /// Fraction of the loop's measured time.
    pub share: f64,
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

/// The shipped phantom scene.
pub fn phantom_scene() -> PathBuf {
    PathBuf::from(format!("{}breathing_phantom", crate::assets::PREFIX))
}

/// [`scene_core`] of `scene_path`, and of the phantom scene when it is another one.
pub fn core(scene_path: &Path, repeats: usize) -> Result<CoreBench, BenchError> {
    let mut main = scene_core(scene_path, repeats)?;
    let phantom = phantom_scene();
    if scene_path != phantom.as_path() {
        main.phantom = Some(Box::new(phantom_bench(&phantom, repeats.clamp(1, 3))?));
    }
    Ok(main)
}

/// The phantom's core figures, and one optical marker sample against one physics step,
/// both timed on the room at t = 21 s (the arm in the sight lines), fastest of 5 batches.
fn phantom_bench(path: &Path, repeats: usize) -> Result<PhantomBench, BenchError> {
    use crate::engine::Simulation;
    use crate::sensors::{Sensor, SensorKind, SensorRngs};
    let core = scene_core(path, repeats)?;
    let model = std::sync::Arc::new(scene::load(path, &[])?);
    let mut sim = Simulation::new(model.clone());
    for _ in 0..21_000.min(model.n_ticks) {
        sim.step();
    }
    let Some(tracker) = model.sensors.iter().find_map(|s| match &s.kind {
        SensorKind::Optical(o) => Some(o),
        _ => None,
    }) else {
        return Ok(PhantomBench {
            core,
            optical_sample_us_per_marker: f64::NAN,
            physics_step_us: f64::NAN,
            optical_marker_per_physics_step: f64::NAN,
        });
    };
    let markers = tracker.markers.len()
        + tracker
            .tools
            .iter()
            .map(|t| model.tools[t.index()].markers_in_tool.len())
            .sum::<usize>();
    let mut rngs = SensorRngs {
        noise: crate::rng::rng_for(0, "bench/noise"),
        dropout: crate::rng::rng_for(0, "bench/dropout"),
        image: crate::rng::rng_for(0, "bench/image"),
    };
    let n = 2000;
    let mut sample_s = f64::INFINITY;
    let mut step_s = f64::INFINITY;
    for _ in 0..5 {
        let view = sim.view();
        let t = Instant::now();
        for k in 0..n {
            std::hint::black_box(tracker.sample(&view, k, &mut rngs, None));
        }
        sample_s = sample_s.min(t.elapsed().as_secs_f64() / n as f64);
        sim.profile_phases();
        let before = sim.phase_times().unwrap_or_default();
        for _ in 0..n / 4 {
            if sim.state().tick >= model.n_ticks {
                break;
            }
            sim.step();
        }
        let after = sim.phase_times().unwrap_or_default();
        let steps = (after.steps - before.steps).max(1);
        step_s = step_s.min((after.physics_ns - before.physics_ns) as f64 * 1e-9 / steps as f64);
    }
    let per_marker_us = sample_s * 1e6 / markers.max(1) as f64;
    Ok(PhantomBench {
        core,
        optical_sample_us_per_marker: per_marker_us,
        physics_step_us: step_s * 1e6,
        optical_marker_per_physics_step: per_marker_us / (step_s * 1e6),
    })
}

/// Runs `scene` `repeats` times with recording off and on, alternating, after one warm-up.
pub fn scene_core(scene_path: &Path, repeats: usize) -> Result<CoreBench, BenchError> {
    let model = std::sync::Arc::new(scene::load(scene_path, &[])?);
    let repeats = repeats.max(1);
    let rrd = std::env::temp_dir().join(format!("medrob-bench-{}.rrd", std::process::id()));
    run(model.clone(), &RunOptions::default())?;
    let (mut off, mut on) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        off.push(
            run(model.clone(), &RunOptions::default())?
                .performance
                .wall_time_s,
        );
        on.push(
            run(
                model.clone(),
                &RunOptions {
                    record: Some(rrd.clone()),
                    ..RunOptions::default()
                },
            )?
            .performance
            .wall_time_s,
        );
    }
    // Phases: profiled runs with recording on, each phase its fastest over the runs.
    let mut best: Option<crate::engine::PhaseTimes> = None;
    for _ in 0..repeats.min(5) {
        let r = run(
            model.clone(),
            &RunOptions {
                record: Some(rrd.clone()),
                profile: true,
                ..RunOptions::default()
            },
        )?;
        if let Some(p) = r.performance.phases {
            best = Some(match best {
                None => p,
                Some(b) => crate::engine::PhaseTimes {
                    steps: b.steps.max(p.steps),
                    motion_ns: b.motion_ns.min(p.motion_ns),
                    sensors_ns: b.sensors_ns.min(p.sensors_ns),
                    control_ns: b.control_ns.min(p.control_ns),
                    servo_fk_ns: b.servo_fk_ns.min(p.servo_fk_ns),
                    physics_ns: b.physics_ns.min(p.physics_ns),
                    contacts_ns: b.contacts_ns.min(p.contacts_ns),
                    probes_ns: b.probes_ns.min(p.probes_ns),
                    recording_ns: b.recording_ns.min(p.recording_ns),
                },
            });
        }
    }
    let phases_recording_on = best
        .map(|p| {
            let total: u64 = p.phases().iter().map(|(_, ns)| ns).sum();
            p.phases()
                .iter()
                .map(|(name, ns)| {
                    (
                        name.to_string(),
                        PhaseShare {
                            us_per_step: *ns as f64 * 1e-3 / p.steps.max(1) as f64,
                            share: *ns as f64 / total.max(1) as f64,
                        },
                    )
                })
                .collect()
        })
        .unwrap_or_default();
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
        phases_recording_on,
        phantom: None,
    })
}
