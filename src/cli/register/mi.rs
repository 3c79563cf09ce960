//! `medrob register mi`: rigid registration of two NIfTI volumes by mutual information
//! (book §5.4, spec §6), budgeted before anything is read.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use nalgebra::Point3;
use serde_json::{Value, json};

use crate::registration::mutual_information as mi;

use super::transform_json;

/// How the fixed volume is read at a moving voxel.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum MiInterpolation {
    /// Nearest neighbour.
    Nearest,
    /// The level of the trilinearly interpolated value (TI).
    Trilinear,
    /// Trilinear partial volume (PV).
    PartialVolume,
}

/// What is maximised.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum MiCriterion {
    /// Mutual information (eq. 5.11).
    Mi,
    /// Normalised mutual information (H(A) + H(B)) / H(A, B).
    Nmi,
    /// χ² (eq. 5.42).
    ChiSquare,
}

/// The flags of `register mi`.
#[derive(clap::Args)]
pub struct Args {
    /// The fixed volume (.nii, .nii.gz).
    #[arg(long, value_name = "FILE")]
    fixed: PathBuf,
    /// The moving volume (.nii, .nii.gz).
    #[arg(long, value_name = "FILE")]
    moving: PathBuf,
    /// The start: "tx ty tz rz ry rx" (mm, deg), a 4 × 4 matrix, or a JSON answer; else
    /// the volumes' centres aligned.
    #[arg(long, allow_hyphen_values = true)]
    init: Option<String>,
    /// How the fixed volume is read at a moving voxel.
    #[arg(long, value_enum, default_value = "trilinear")]
    interpolation: MiInterpolation,
    /// What is maximised.
    #[arg(long, value_enum, default_value = "mi")]
    criterion: MiCriterion,
    /// Gray-level bins of the fixed volume (default 64 in 3-D, 32 in 2-D).
    #[arg(long)]
    bins: Option<usize>,
    /// Bins of the moving volume (default: as the fixed).
    #[arg(long)]
    bins_moving: Option<usize>,
    /// The fixed volume's gray window "low high" (default: its range).
    #[arg(long, allow_hyphen_values = true)]
    fixed_window: Option<String>,
    /// The moving volume's gray window "low high".
    #[arg(long, allow_hyphen_values = true)]
    moving_window: Option<String>,
    /// Pyramid levels (1 = full resolution only).
    #[arg(long, default_value_t = 3)]
    levels: usize,
    /// Write the moving volume resampled on the fixed grid (NIfTI) here.
    #[arg(long, value_name = "FILE")]
    moved_out: Option<PathBuf>,
    /// Write the three middle slices of the fixed volume and of the moving one before
    /// and after, as a rerun recording.
    #[arg(long, value_name = "FILE.rrd")]
    record: Option<PathBuf>,
}

fn parse_window(flag: &str, text: &str) -> Result<(f64, f64), String> {
    let v = super::super::parse_numbers(flag, text, 2, 1e30, "gray values")?;
    if v[0] < v[1] {
        Ok((v[0], v[1]))
    } else {
        Err(format!(
            "{flag} \"{}\": give two finite numbers, low < high",
            crate::text::escape_capped(text)
        ))
    }
}

/// Runs `medrob register mi`.
pub fn main(a: Args) -> ExitCode {
    use super::super::answer::{bad_input, json_answer};
    for (flag, b) in [("--bins", a.bins), ("--bins-moving", a.bins_moving)] {
        if let Some(b) = b
            && !(2..=4096).contains(&b)
        {
            return bad_input(format!("{flag} {b}: must be 2..=4096"));
        }
    }
    if !(1..=6).contains(&a.levels) {
        return bad_input(format!("--levels {}: must be 1..=6", a.levels));
    }
    let outputs = crate::files::given(&[
        ("--moved-out", a.moved_out.as_deref()),
        ("--record", a.record.as_deref()),
    ]);
    if let Err(m) =
        crate::files::check_outputs(&[("--fixed", &a.fixed), ("--moving", &a.moving)], &outputs)
    {
        return bad_input(m);
    }
    if let Some(p) = &a.moved_out
        && crate::imaging::nifti_io::nifti_suffix(p).is_none()
    {
        return bad_input(format!(
            "--moved-out {}: a NIfTI file's name ends in .nii or .nii.gz",
            p.display()
        ));
    }
    let window =
        |flag: &str, w: &Option<String>| w.as_deref().map(|t| parse_window(flag, t)).transpose();
    let (window_fixed, window_floating) = match (
        window("--fixed-window", &a.fixed_window),
        window("--moving-window", &a.moving_window),
    ) {
        (Ok(x), Ok(y)) => (x, y),
        (Err(e), _) | (_, Err(e)) => return bad_input(e),
    };
    let options = mi::MiOptions {
        interpolation: match a.interpolation {
            MiInterpolation::Nearest => mi::Interpolation::Nearest,
            MiInterpolation::Trilinear => mi::Interpolation::Trilinear,
            MiInterpolation::PartialVolume => mi::Interpolation::PartialVolume,
        },
        criterion: match a.criterion {
            MiCriterion::Mi => mi::Criterion::MutualInformation,
            MiCriterion::Nmi => mi::Criterion::NormalisedMutualInformation,
            MiCriterion::ChiSquare => mi::Criterion::ChiSquare,
        },
        bins_fixed: a.bins,
        bins_floating: a.bins_moving,
        window_fixed,
        window_floating,
        levels: a.levels,
        ..Default::default()
    };
    json_answer(run_mi(&MiRequest {
        fixed: &a.fixed,
        moving: &a.moving,
        init: a.init.as_deref(),
        options,
        moved_out: a.moved_out.as_deref(),
        record: a.record.as_deref(),
    }))
}

/// What `register mi` is asked.
pub struct MiRequest<'a> {
    /// The fixed volume (NIfTI), e.g. the CT.
    pub fixed: &'a Path,
    /// The moving (floating) volume (NIfTI), e.g. the MR.
    pub moving: &'a Path,
    /// The start transform (`--init`), else centres aligned.
    pub init: Option<&'a str>,
    /// The search's options.
    pub options: mi::MiOptions,
    /// Write the moving volume resampled on the fixed grid here (NIfTI).
    pub moved_out: Option<&'a Path>,
    /// `--record`: the middle slices before and after, as a rerun recording.
    pub record: Option<&'a Path>,
}

fn read_volume_checked(
    flag: &str,
    path: &Path,
) -> Result<crate::imaging::volume::Volume<f32>, String> {
    let v = crate::imaging::nifti_io::read_volume(path).map_err(|e| format!("{flag} {e}"))?;
    let bad = v.data().iter().filter(|x| !x.is_finite()).count();
    if bad > 0 {
        return Err(format!(
            "{flag} {}: {bad} voxels are not finite numbers (NaN or infinite); replace them (e.g. by the background value) first",
            path.display()
        ));
    }
    Ok(v)
}

/// `medrob register mi`: rigid registration of two volumes by mutual information (book
/// §5.4, spec §6): the transform `fixed ≈ T · moving` in world mm, the MI before and after,
/// the joint histogram's gray-level correspondence (Fig. 5.11).
pub fn run_mi(req: &MiRequest<'_>) -> Result<Value, String> {
    use mi::{register, resample_onto};
    // The budget before anything is read: both volumes, the moving volume's pyramid (a
    // copy and its halvings, 1.15 of it), and the fixed grid's resamplings for --moved-out
    // and --record.
    let voxels = |flag: &str, p: &Path| -> Result<f64, String> {
        let d = crate::imaging::nifti_io::read_dims(p).map_err(|e| format!("{flag} {e}"))?;
        Ok(d.iter().map(|&n| n as f64).product())
    };
    let (n_fixed, n_moving) = (
        voxels("--fixed", req.fixed)?,
        voxels("--moving", req.moving)?,
    );
    let resampled = req.moved_out.is_some() as u8 as f64 + req.record.is_some() as u8 as f64;
    crate::bounds::check_memory(
        &format!(
            "register mi on {} and {} voxels",
            crate::bounds::fmt_num(n_fixed),
            crate::bounds::fmt_num(n_moving)
        ),
        4.0 * (n_fixed * (1.0 + resampled) + n_moving * 2.15),
    )?;
    let fixed = read_volume_checked("--fixed", req.fixed)?;
    let moving = read_volume_checked("--moving", req.moving)?;
    let init = req.init.map(super::parse_init).transpose()?;
    let start = Instant::now();
    let r =
        register(&fixed, &moving, init.as_ref(), &req.options).map_err(|e| format!("mi: {e}"))?;
    let secs = start.elapsed().as_secs_f64();
    if req.moved_out.is_some() || req.record.is_some() {
        let moved = resample_onto(&fixed, &moving, &r.fixed_from_floating, 0.0)
            .map_err(|e| format!("--moved-out: {e}"))?;
        if let Some(out) = req.moved_out {
            crate::imaging::nifti_io::write_volume(out, &moved)
                .map_err(|e| format!("--moved-out {e}"))?;
        }
        if let Some(path) = req.record {
            let before = resample_onto(&fixed, &moving, &r.start, 0.0)
                .map_err(|e| format!("--record: {e}"))?;
            super::record::write_volumes(
                path,
                &super::record::VolumeView {
                    title: format!(
                        "register mi {} ← {}",
                        req.fixed.display(),
                        req.moving.display()
                    ),
                    fixed: &fixed,
                    before: &before,
                    after: &moved,
                },
            )?;
        }
    }
    let centre = |b: &mi::Binning, k: usize| b.min + (k as f64 + 0.5) * b.width;
    let table: Vec<Value> = r
        .histogram
        .correspondence()
        .iter()
        .enumerate()
        .filter_map(|(a, b)| {
            b.map(|b| json!([centre(&r.binning_fixed, a), centre(&r.binning_floating, b)]))
        })
        .collect();
    let [alpha, beta, gamma, tx, ty, tz] = r.params.values;
    Ok(json!({
        "transform": transform_json(&r.fixed_from_floating.rotation.to_rotation_matrix(), &r.fixed_from_floating.translation.vector),
        "parameters": {
            "alpha_x_deg": alpha, "beta_y_deg": beta, "gamma_z_deg": gamma,
            "t_mm": [tx, ty, tz],
            "centre_mm": [r.params.centre.x, r.params.centre.y, r.params.centre.z],
            "what": "T(x) = Rz(γ) Ry(β) Rx(α) (x − centre) + centre + t, moving world → fixed world (spec §6.6)",
        },
        "interpolation": format!("{:?}", req.options.interpolation).to_lowercase(),
        "criterion": format!("{:?}", req.options.criterion).to_lowercase(),
        "mi_start_bits": r.mi_start,
        "mi_bits": r.mi,
        "chi_square": r.chi_square,
        "samples": r.samples,
        "evaluations": r.evaluations,
        "bins": [r.binning_fixed.bins, r.binning_floating.bins],
        "windows": [[r.binning_fixed.min, r.binning_fixed.min + r.binning_fixed.width * r.binning_fixed.bins as f64], [r.binning_floating.min, r.binning_floating.min + r.binning_floating.width * r.binning_floating.bins as f64]],
        "gray_correspondence": table,
        "fixed_dims": fixed.dims(),
        "moving_dims": moving.dims(),
        "seconds": secs,
    }))
}

/// The MI part of `register example`: the head phantom's CT and its MR twin, 64³ at 2 mm,
/// the MR moved by a known transform (spec TV-MI-REG-2).
pub(super) fn mi_example(dir: &Path, seed: u64) -> Result<Value, String> {
    use mi::{PoseParams, head_ct_mr_pair};
    let truth = PoseParams {
        values: [7.0, -5.0, 4.0, 6.0, -4.0, 8.0],
        centre: Point3::origin(),
    }
    .isometry();
    let (ct, mr) = head_ct_mr_pair(64, 2.0, &truth, seed).map_err(|e| e.to_string())?;
    for (name, v) in [("ct.nii.gz", &ct), ("mr.nii.gz", &mr)] {
        crate::imaging::nifti_io::write_volume(&dir.join(name), v)
            .map_err(|e| format!("--out {e}"))?;
    }
    Ok(transform_json(
        &truth.rotation.to_rotation_matrix(),
        &truth.translation.vector,
    ))
}
