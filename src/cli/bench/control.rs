//! `medrob bench control`: the cost of control modes 4 and 5 (issue 20). The control tick
//! of each shipped scene (its tasks' updates and the devices resolving their set-points, per
//! physics tick: the virtual wall at 1 kHz, the replication's two 160-Hz tasks at 960 Hz,
//! with and without the beating heart's motion compensation),
//! the wall's QP at an edge-free face (1 constraint, the closed form as the baseline), a
//! corner (3) and a box shrunk to a point (6), the signed-distance query (the planned
//! region's analytic one against parry's on a rapier collider), one step of bone removal
//! (a 2-mm bur on 0.5-mm voxels), and the knee scene's real-time factor with recording on.
//! Ratios within one run only (shared/design.md §7).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use crate::engine::Simulation;
use crate::imaging::removal::BoneVoxels;
use crate::planning::region::{Constraint, Region};
use crate::planning::wall::{WallLaw, solve_qp};
use crate::scene;

/// The JSON of `medrob bench control`.
#[derive(Clone, Debug, Serialize)]
pub struct ControlBench {
    /// The knee scene's control tick (its virtual wall at 1 kHz, with the twist's Jacobian
    /// solve), µs per physics tick (aim ≤ 50).
    pub wall_tick_us: f64,
    /// The replication scene's control tick (console and replicator at 160 Hz, with the
    /// replicator's IK), µs per physics tick at 960 Hz.
    pub replication_tick_us: f64,
    /// The same per task update (µs): two updates every six ticks.
    pub replication_update_us: f64,
    /// Modes 5 + 3 (`cardiac_replication`): the same two tasks, the replicator's mode-3
    /// corrector (surrogate, affine model, wLMS per axis) on top, µs per physics tick.
    pub cardiac_tick_us: f64,
    /// `cardiac_tick_us / replication_tick_us`: what the compensation adds.
    pub cardiac_over_replication_ratio: f64,
    /// The wall law's closed form for one constraint (µs per call).
    pub wall_one_closed_form_us: f64,
    /// The QP for 1, 3 and 6 active constraints (µs per solve).
    pub qp_us: [f64; 3],
    /// `qp_us[0] / wall_one_closed_form_us`: what the QP costs where the law has a closed form.
    pub qp_one_over_closed_form_ratio: f64,
    /// The planned region's signed distance and constraints (a box: six faces; µs per query).
    pub region_query_us: f64,
    /// parry's signed distance to a rapier collider (µs per query).
    pub parry_signed_distance_us: f64,
    /// One bur sphere removed from the bone voxels (µs per update, the bur moving 0.03 mm a
    /// tick through bone).
    pub bone_removal_us: f64,
    /// The knee scene's real-time factor with recording on (aim ≥ 20).
    pub knee_rtf_recording_on: f64,
    /// The same with recording off.
    pub knee_rtf_recording_off: f64,
}

fn per_call_us(n: usize, mut f: impl FnMut(usize)) -> f64 {
    // The fastest of five rounds counts (the machines are shared).
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        for k in 0..n {
            f(k);
        }
        best = best.min(t.elapsed().as_secs_f64() * 1e6 / n as f64);
    }
    best
}

/// The control phase of a shipped scene, µs per physics tick (the fastest of three runs).
fn control_tick_us(name: &str) -> Result<f64, String> {
    let model = std::sync::Arc::new(
        scene::load(&PathBuf::from(format!("shipped:{name}")), &[]).map_err(|e| e.to_string())?,
    );
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let mut sim = Simulation::new(model.clone());
        sim.profile_phases();
        while sim.state().tick < model.n_ticks {
            sim.step();
        }
        let p = sim.phase_times().unwrap_or_default();
        best = best.min(p.control_ns as f64 * 1e-3 / p.steps.max(1) as f64);
    }
    Ok(best)
}

/// Runs the benchmark.
pub fn run() -> Result<ControlBench, String> {
    let wall_tick_us = control_tick_us("knee_virtual_wall")?;
    let replication_tick_us = control_tick_us("replication_tremor")?;
    let cardiac_tick_us = control_tick_us("cardiac_replication")?;
    let law = WallLaw {
        margin: 1e-3,
        k_return: 20.0,
        pen_tolerance: 5e-4,
    };
    let v_s = Vector3::new(0.01, 0.02, 0.03);
    let face = Constraint {
        distance: -3e-4,
        normal: Vector3::z(),
    };
    let n = 20_000;
    let wall_one_closed_form_us = per_call_us(n * 10, |_| {
        black_box(law.constrain_one(black_box(&v_s), black_box(&face)));
    });
    let normals = [
        Vector3::z(),
        Vector3::x(),
        Vector3::y(),
        -Vector3::z(),
        -Vector3::x(),
        -Vector3::y(),
    ];
    let mut qp_us = [0.0; 3];
    for (slot, m) in [1usize, 3, 6].into_iter().enumerate() {
        let bounds: Vec<f64> = normals[..m]
            .iter()
            .map(|nv| {
                law.bound(
                    &v_s,
                    &Constraint {
                        distance: -3e-4,
                        normal: *nv,
                    },
                )
            })
            .collect();
        qp_us[slot] = per_call_us(2000, |_| {
            black_box(solve_qp(black_box(&v_s), &normals[..m], &bounds));
        });
    }
    let pocket = Region::cuboid(&Isometry3::identity(), &Vector3::new(0.014, 0.007, 0.008))
        .map_err(|e| e.to_string())?
        .eroded(0.002)
        .map_err(|e| e.to_string())?;
    let mut cs = Vec::with_capacity(6);
    let region_query_us = per_call_us(n * 10, |k| {
        let p = Point3::new(0.011 + 1e-7 * (k % 100) as f64, 0.0, 0.005);
        pocket.constraints_into(&p, 1e-3, &mut cs);
        black_box(pocket.distance(&p));
    });
    let model =
        scene::load(&PathBuf::from("shipped:knee_virtual_wall"), &[]).map_err(|e| e.to_string())?;
    let sim = Simulation::new(model);
    let femur = crate::sim::Entity::Body(crate::ids::BodyId(0));
    let parry_signed_distance_us = per_call_us(n, |k| {
        let p = Point3::new(0.45 + 1e-6 * (k % 100) as f64, 0.0, 0.61);
        black_box(sim.view().world().signed_distance(femur, &p));
    });
    let mut bone = BoneVoxels::new(Point3::new(-10.0, -10.0, -10.0), 0.5, [41, 41, 41], |p| {
        p.z < 5.0
    })
    .map_err(|e| e.to_string())?;
    let bone_removal_us = per_call_us(n, |k| {
        let x = -8.0 + 0.03 * (k % 500) as f64;
        black_box(bone.remove_sphere(&Point3::new(x, 0.0, 3.0), 2.0, &mut |_| {}));
    });
    let knee = super::core::scene_core(&PathBuf::from("shipped:knee_virtual_wall"), 2)
        .map_err(|e| e.to_string())?;
    Ok(ControlBench {
        wall_tick_us,
        replication_tick_us,
        replication_update_us: replication_tick_us * 6.0 / 2.0,
        cardiac_tick_us,
        cardiac_over_replication_ratio: cardiac_tick_us / replication_tick_us,
        wall_one_closed_form_us,
        qp_us,
        qp_one_over_closed_form_ratio: qp_us[0] / wall_one_closed_form_us,
        region_query_us,
        parry_signed_distance_us,
        bone_removal_us,
        knee_rtf_recording_on: knee.rtf_recording_on,
        knee_rtf_recording_off: knee.rtf_recording_off,
    })
}
