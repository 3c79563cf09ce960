//! `medrob phantom`: a procedural phantom (head, femur) written as NIfTI: the CT in HU,
//! and optionally its label volume and its MR-like twin.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde_json::{Value, json};

use super::drr::PhantomKind;
use crate::files::check_outputs;
use crate::imaging::attenuation::ct_of_labels;
use crate::imaging::nifti_io::write_volume;
use crate::imaging::phantom;

/// Write a procedural CT phantom (head, femur) as NIfTI: the CT in HU, optionally its
/// labels and its MR-like twin.
#[derive(clap::Args)]
pub struct Args {
    /// Which phantom.
    #[arg(long, value_enum)]
    kind: PhantomKind,
    /// Voxel spacing (mm).
    #[arg(long, default_value_t = 1.0)]
    spacing_mm: f64,
    /// The CT file (.nii or .nii.gz).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// The label volume (tissue classes 0–9; .nii or .nii.gz).
    #[arg(long, value_name = "FILE")]
    labels_out: Option<PathBuf>,
    /// The MR-like twin (noise σ 5; .nii or .nii.gz).
    #[arg(long, value_name = "FILE")]
    mr_out: Option<PathBuf>,
    /// Seed of the MR twin's noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Runs `medrob phantom`.
pub fn main(a: Args) -> ExitCode {
    let outputs = crate::files::given(&[
        ("--out", Some(a.out.as_path())),
        ("--labels-out", a.labels_out.as_deref()),
        ("--mr-out", a.mr_out.as_deref()),
    ]);
    if let Err(m) = check_outputs(&[], &outputs) {
        return super::answer::bad_input(m);
    }
    super::answer::json_answer(phantom(
        a.kind,
        a.spacing_mm,
        &a.out,
        a.labels_out.as_deref(),
        a.mr_out.as_deref(),
        a.seed,
    ))
}

/// Runs `phantom`: writes the CT (HU) to `out`, the labels and the MR twin where asked.
pub fn phantom(
    kind: PhantomKind,
    spacing_mm: f64,
    out: &Path,
    labels_out: Option<&Path>,
    mr_out: Option<&Path>,
    seed: u64,
) -> Result<Value, String> {
    super::drr::positive("--spacing-mm", spacing_mm, 50.0)?;
    for (flag, p) in [
        ("--out", Some(out)),
        ("--labels-out", labels_out),
        ("--mr-out", mr_out),
    ] {
        if let Some(p) = p
            && crate::imaging::nifti_io::nifti_suffix(p).is_none()
        {
            return Err(format!(
                "{flag} {}: a NIfTI file's name ends in .nii or .nii.gz",
                p.display()
            ));
        }
    }
    // The labels (1 byte a voxel) and one f32 volume at a time, each dropped once written.
    let labels = kind.labels_within_budget(spacing_mm, 5.0)?;
    write_volume(out, &ct_of_labels(&labels)).map_err(|e| format!("--out {e}"))?;
    if let Some(p) = labels_out {
        write_volume(p, &labels.map(|l| l as f32)).map_err(|e| format!("--labels-out {e}"))?;
    }
    if let Some(p) = mr_out {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        write_volume(p, &phantom::mr_twin(&labels, 5.0, &mut rng))
            .map_err(|e| format!("--mr-out {e}"))?;
    }
    Ok(json!({
        "phantom": format!("{kind:?}").to_lowercase(),
        "dims": labels.dims(),
        "spacing_mm": spacing_mm,
        "out": out.display().to_string(),
        "labels_out": labels_out.map(|p| p.display().to_string()),
        "mr_out": mr_out.map(|p| p.display().to_string()),
    }))
}
