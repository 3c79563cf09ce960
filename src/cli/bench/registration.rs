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
//!   The same phantom imaged from its solids (the room imagers' exact line integrals,
//!   [`crate::imaging::analytic`]): images per second, the ratio to Siddon, and the
//!   voxel DRR's mean difference from it.
//!
//! - **ICP.** A head-like surface of 10k and 100k points and as many noisy digitised
//!   points (σ 0.3 mm) 6° and 5 mm away, point-to-plane with the kiddo k-d tree, against
//!   brute-force matching: in full at 10k, and at 100k from one brute-force matching pass
//!   of 1000 points scaled to the k-d tree run's passes. Rotation and translation errors.
//! - **MI.** The head CT/MR pair of TV-MI-REG-2 on 128³ voxels of 1.5 mm, the MR moved by
//!   (7°, −5°, 4°, 6, −4, 8 mm): the registration's time, its TRE over a 100 mm cube, and
//!   the time in units of one full-resolution MI evaluation (the baseline).
//! - **Landmarks.** Four and 100 landmarks: the SVD closed form per call, against Horn's
//!   quaternion and the book's linearised method (iterated).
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
    /// The room's x-ray of the same phantom from its solids (no voxels, the imagers' way):
    /// images per second.
    pub solids_images_per_s: f64,
    /// `solids_images_per_s / siddon_images_per_s`.
    pub solids_over_siddon_speed: f64,
    /// Mean |Siddon − solids| over the image, relative to the solids image's mean: the
    /// voxelisation's share.
    pub siddon_vs_solids_mean_error_relative: f64,
}

/// One ICP size.
#[derive(Clone, Debug, Serialize)]
pub struct IcpBench {
    /// Points in each set.
    pub points: usize,
    /// Seconds of the k-d tree run (normals included), and its iterations.
    pub kdtree_s: f64,
    /// See `kdtree_s`.
    pub iterations: usize,
    /// Seconds of the brute-force run (measured at 10k, scaled at 100k).
    pub brute_force_s: f64,
    /// Whether `brute_force_s` is scaled from a subset.
    pub brute_force_scaled: bool,
    /// `brute_force_s / kdtree_s`.
    pub brute_over_kdtree: f64,
    /// The answer's rotation error (deg) and translation error (mm).
    pub rotation_error_deg: f64,
    /// See `rotation_error_deg`.
    pub translation_error_mm: f64,
    /// The final point-to-plane RMS (mm).
    pub plane_rms_mm: f64,
}

/// MI registration on 128³.
#[derive(Clone, Debug, Serialize)]
pub struct MiBench {
    /// Volume dimensions.
    pub volume: [usize; 3],
    /// Voxel spacing (mm).
    pub spacing_mm: f64,
    /// The interpolation and criterion.
    pub method: String,
    /// Seconds of the registration.
    pub seconds: f64,
    /// MI evaluations made (all levels).
    pub evaluations: usize,
    /// Seconds of one full-resolution MI evaluation.
    pub full_evaluation_s: f64,
    /// `seconds / full_evaluation_s`.
    pub seconds_in_full_evaluations: f64,
    /// The worst displacement error over the corners of a 100 mm cube (mm).
    pub tre_mm: f64,
    /// Rotation (deg) and translation (mm) errors.
    pub rotation_error_deg: f64,
    /// See `rotation_error_deg`.
    pub translation_error_mm: f64,
    /// MI at the start and at the answer (bits).
    pub mi_start: f64,
    /// See `mi_start`.
    pub mi: f64,
}

/// Landmark registration per call.
#[derive(Clone, Debug, Serialize)]
pub struct LandmarkBench {
    /// Landmarks.
    pub points: usize,
    /// µs per SVD call.
    pub svd_us: f64,
    /// µs per Horn call.
    pub horn_us: f64,
    /// µs per iterated linearised call, and its solves.
    pub linearised_us: f64,
    /// `horn_us / svd_us`.
    pub horn_over_svd: f64,
    /// `linearised_us / svd_us`.
    pub linearised_over_svd: f64,
}

/// The benchmark's JSON.
#[derive(Clone, Debug, Serialize)]
pub struct RegistrationBench {
    /// DRR rendering.
    pub drr: DrrBench,
    /// ICP at 10k and 100k points.
    pub icp: Vec<IcpBench>,
    /// MI on 128³.
    pub mi: MiBench,
    /// Landmarks at 4 and 100 points.
    pub landmark: Vec<LandmarkBench>,
}

fn icp_bench(n: usize) -> Result<IcpBench, String> {
    use crate::registration::icp::{IcpOptions, Matcher, head_like_surface, icp};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use rand_distr::{Distribution, Normal};
    let mut rng = crate::rng::rng_for(n as u64, "bench/registration/icp");
    let fixed = head_like_surface(n, &mut rng);
    let truth = Isometry3::from_parts(
        Translation3::new(3.0, -2.0, 3.5),
        UnitQuaternion::from_euler_angles(
            3.0f64.to_radians(),
            -3.6f64.to_radians(),
            6.0f64.to_radians(),
        ),
    );
    let noise = Normal::new(0.0, 0.3).map_err(|e| e.to_string())?;
    let floating: Vec<Point3<f64>> = head_like_surface(n, &mut rng)
        .into_iter()
        .map(|p| {
            let j = Vector3::new(
                noise.sample(&mut rng),
                noise.sample(&mut rng),
                noise.sample(&mut rng),
            );
            truth.inverse() * (p + j)
        })
        .collect();
    let opts = IcpOptions::default();
    let t = Instant::now();
    let r =
        icp(&fixed, None, &floating, &Isometry3::identity(), &opts).map_err(|e| e.to_string())?;
    let kdtree_s = t.elapsed().as_secs_f64();
    let (brute_force_s, scaled) = if n <= 10_000 {
        let t = Instant::now();
        icp(
            &fixed,
            None,
            &floating,
            &Isometry3::identity(),
            &IcpOptions {
                matcher: Matcher::BruteForce,
                ..opts
            },
        )
        .map_err(|e| e.to_string())?;
        (t.elapsed().as_secs_f64(), false)
    } else {
        // One brute-force matching pass of 1000 points, scaled to n points and the passes made.
        let sample = &floating[..1000.min(floating.len())];
        let t = Instant::now();
        let mut sink = 0.0;
        for p in sample {
            sink += fixed
                .iter()
                .map(|q| (p - q).norm_squared())
                .fold(f64::INFINITY, f64::min);
        }
        let per_point = t.elapsed().as_secs_f64() / sample.len() as f64;
        std::hint::black_box(sink);
        (per_point * n as f64 * (r.iterations + 1) as f64, true)
    };
    let rotation_error_deg = r
        .rotation
        .angle_to(&truth.rotation.to_rotation_matrix())
        .to_degrees();
    Ok(IcpBench {
        points: n,
        kdtree_s,
        iterations: r.iterations,
        brute_force_s,
        brute_force_scaled: scaled,
        brute_over_kdtree: brute_force_s / kdtree_s,
        rotation_error_deg,
        translation_error_mm: (r.translation - truth.translation.vector).norm(),
        plane_rms_mm: r.plane_rms.unwrap_or(r.rms),
    })
}

fn mi_bench(quick: bool) -> Result<MiBench, String> {
    use crate::registration::mutual_information::{
        MiOptions, PoseParams, binnings, head_ct_mr_pair, mutual_information_at, register,
    };
    let truth = PoseParams {
        values: [7.0, -5.0, 4.0, 6.0, -4.0, 8.0],
        centre: Point3::origin(),
    }
    .isometry();
    let (n, spacing) = if quick { (64, 3.0) } else { (128, 1.5) };
    let (ct, mr) = head_ct_mr_pair(n, spacing, &truth, 3).map_err(|e| e.to_string())?;
    let opts = MiOptions::default();
    let (bf, bm) = binnings(&ct, &mr, &opts).map_err(|e| e.to_string())?;
    let t = Instant::now();
    let h = mutual_information_at(&ct, &mr, &truth, &bf, &bm, opts.interpolation, opts.jitter);
    std::hint::black_box(h.mutual_information());
    let full_evaluation_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let r = register(&ct, &mr, None, &opts).map_err(|e| e.to_string())?;
    let seconds = t.elapsed().as_secs_f64();
    let tre = (0..8)
        .map(|c| {
            let s = |bit: usize| if c & bit != 0 { 50.0 } else { -50.0 };
            let p = Point3::new(s(1), s(2), s(4));
            (r.fixed_from_floating * p - truth * p).norm()
        })
        .fold(0.0, f64::max);
    Ok(MiBench {
        volume: [n; 3],
        spacing_mm: spacing,
        method: format!(
            "{:?}, {:?}, {} levels, jitter {}",
            opts.interpolation, opts.criterion, opts.levels, opts.jitter
        ),
        seconds,
        evaluations: r.evaluations,
        full_evaluation_s,
        seconds_in_full_evaluations: seconds / full_evaluation_s,
        tre_mm: tre,
        rotation_error_deg: r
            .fixed_from_floating
            .rotation
            .angle_to(&truth.rotation)
            .to_degrees(),
        translation_error_mm: (r.fixed_from_floating.translation.vector - truth.translation.vector)
            .norm(),
        mi_start: r.mi_start,
        mi: r.mi,
    })
}

fn landmark_bench(n: usize, repeats: usize) -> Result<LandmarkBench, String> {
    use crate::registration::landmark::linearised_3d;
    use crate::registration::{horn, kabsch};
    use rand::RngExt;
    let mut rng = crate::rng::rng_for(n as u64, "bench/registration/landmark");
    let a: Vec<Point3<f64>> = (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(-80.0..80.0),
                rng.random_range(-80.0..80.0),
                rng.random_range(-80.0..80.0),
            )
        })
        .collect();
    let r = nalgebra::Rotation3::from_euler_angles(0.1, -0.2, 0.15);
    let b: Vec<Point3<f64>> = a
        .iter()
        .map(|p| r * p + Vector3::new(1.0, 2.0, 3.0))
        .collect();
    let calls = (200_000 / n).max(100) * repeats.max(1);
    let time = |f: &dyn Fn() -> bool| {
        let t = Instant::now();
        let mut ok = 0usize;
        for _ in 0..calls {
            ok += usize::from(std::hint::black_box(f()));
        }
        std::hint::black_box(ok);
        t.elapsed().as_secs_f64() * 1e6 / calls as f64
    };
    let svd_us = time(&|| kabsch(&a, &b).is_ok());
    let horn_us = time(&|| horn(&a, &b).is_ok());
    let linearised_us = time(&|| linearised_3d(&a, &b, 100).is_ok());
    Ok(LandmarkBench {
        points: n,
        svd_us,
        horn_us,
        linearised_us,
        horn_over_svd: horn_us / svd_us,
        linearised_over_svd: linearised_us / svd_us,
    })
}

/// Runs the bench with `repeats` renders per method (the fastest counts). `quick` shrinks
/// ICP to 2k and 20k points (brute force scaled at 20k) and MI to 64³ of 3 mm: the same
/// code paths for a test, not the figures to quote.
pub fn run(repeats: usize, quick: bool) -> Result<RegistrationBench, String> {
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
    let solids = crate::imaging::analytic::PartsPhantom::new(&head_parts(), MU_WATER_PER_MM);
    let (t_solids, solid_img) = best(&|| solids.render(&proj))?;
    let mean = |img: &crate::imaging::image::Image| {
        img.data.iter().map(|&v| v as f64).sum::<f64>() / img.data.len().max(1) as f64
    };
    let solids_diff = exact
        .data
        .iter()
        .zip(&solid_img.data)
        .map(|(a, b)| (a - b).abs() as f64)
        .sum::<f64>()
        / exact.data.len().max(1) as f64;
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
            solids_images_per_s: 1.0 / t_solids,
            solids_over_siddon_speed: t_siddon / t_solids,
            siddon_vs_solids_mean_error_relative: solids_diff / mean(&solid_img).max(1e-12),
        },
        icp: if quick {
            vec![icp_bench(2_000)?, icp_bench(20_000)?]
        } else {
            vec![icp_bench(10_000)?, icp_bench(100_000)?]
        },
        mi: mi_bench(quick)?,
        landmark: vec![landmark_bench(4, repeats)?, landmark_bench(100, repeats)?],
    })
}
