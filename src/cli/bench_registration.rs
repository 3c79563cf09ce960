//! `medrob bench registration`: the imaging and registration methods' speed and accuracy,
//! each against a baseline measured in the same run (spec registration.md §2–§6).
//!
//! - **DRR.** The head phantom on a 256³ grid rendered to a 256² image by a C-arm
//!   (SID 1 m, 1.2 mm pitch) with Siddon's exact line integrals, pixel tiles in parallel,
//!   against a straightforward fixed-step ray marcher (nearest voxel, half a voxel per
//!   step, over the volume's box, tiles in parallel too): images per second of each, their
//!   ratio, Siddon without its empty-space skipping, and how far the marcher's image is
//!   from the exact one.
//!
//! The costs are wall-clock figures of this machine; compare the ratios.

use std::time::Instant;

use nalgebra::{Point3, Unit, Vector3};
use serde::Serialize;

use crate::imaging::attenuation::{MU_WATER_PER_MM, attenuation, ct_of_labels};
use crate::imaging::drr::{DrrVolume, Projection, render_marched, render_whole_box};
use crate::imaging::phantom::{grid_about_origin, head_parts, voxelise};

/// The DRR figures.
#[derive(Clone, Debug, Serialize)]
pub struct DrrBench {
    /// Volume dimensions.
    pub volume: [usize; 3],
    /// Voxel spacing (mm).
    pub spacing_mm: f64,
    /// Image size (px).
    pub image: [usize; 2],
    /// Threads rayon used.
    pub threads: usize,
    /// Siddon DRRs per second (best of the runs).
    pub siddon_images_per_s: f64,
    /// Siddon DRRs per second walking the whole volume box (no empty-space skipping).
    pub siddon_whole_box_images_per_s: f64,
    /// Fixed-step DRRs per second (best of the runs).
    pub marched_images_per_s: f64,
    /// The marcher's step (mm).
    pub marched_step_mm: f64,
    /// `siddon_images_per_s / marched_images_per_s`.
    pub siddon_over_marched_speed: f64,
    /// Largest |marched − exact| over the image, relative to the exact image's maximum.
    pub marched_max_error_relative: f64,
    /// Aim: ≥ 20 Siddon images per second on this 2-core machine.
    pub aim_images_per_s: f64,
}

/// The benchmark's JSON.
#[derive(Clone, Debug, Serialize)]
pub struct RegistrationBench {
    /// DRR rendering.
    pub drr: DrrBench,
    /// What is not measured yet.
    pub not_yet: Vec<&'static str>,
}

/// Runs the bench with `repeats` renders per method (the fastest counts).
pub fn run(repeats: usize) -> Result<RegistrationBench, String> {
    let n = 256;
    let spacing = 0.9;
    let labels = voxelise(
        &head_parts(),
        grid_about_origin(Vector3::repeat(n as f64 * spacing), spacing)
            .map_err(|e| e.to_string())?,
    );
    let mu = attenuation(&ct_of_labels(&labels), MU_WATER_PER_MM);
    let proj = Projection::c_arm(
        Point3::origin(),
        Unit::new_normalize(Vector3::new(0.2, -0.1, 1.0)),
        Unit::new_normalize(Vector3::x()),
        1000.0,
        [256, 256],
        1.2,
    );
    let best = |f: &dyn Fn() -> Result<crate::imaging::image::Image, String>| -> Result<(f64, crate::imaging::image::Image), String> {
        let mut fastest = f64::INFINITY;
        let mut img = None;
        for _ in 0..repeats.max(1) {
            let t = Instant::now();
            let i = f()?;
            fastest = fastest.min(t.elapsed().as_secs_f64());
            img = Some(i);
        }
        Ok((fastest, img.unwrap_or_else(|| crate::imaging::image::Image::zeros(0, 0))))
    };
    let step = spacing / 2.0;
    let prepared = DrrVolume::new(mu.clone());
    let (t_siddon, exact) = best(&|| prepared.render(&proj))?;
    let (t_whole, _) = best(&|| render_whole_box(&mu, &proj))?;
    let (t_marched, marched) = best(&|| render_marched(&mu, &proj, step))?;
    let (_, hi) = exact.range();
    let err = exact
        .data
        .iter()
        .zip(&marched.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    Ok(RegistrationBench {
        drr: DrrBench {
            volume: [n; 3],
            spacing_mm: spacing,
            image: [256, 256],
            threads: rayon::current_num_threads(),
            siddon_images_per_s: 1.0 / t_siddon,
            siddon_whole_box_images_per_s: 1.0 / t_whole,
            marched_images_per_s: 1.0 / t_marched,
            marched_step_mm: step,
            siddon_over_marched_speed: t_marched / t_siddon,
            marched_max_error_relative: if hi > 0.0 { (err / hi) as f64 } else { 0.0 },
            aim_images_per_s: 20.0,
        },
        not_yet: vec![
            "ICP at 10k and 100k points against brute-force matching",
            "MI rigid registration on a 128³ volume",
            "landmark registration per call",
        ],
    })
}
