//! `medrob drr` and `medrob phantom`: the imaging module on files (spec registration.md §2).
//!
//! `drr` renders the DRR a C-arm at joint values q would take of a CT: the CT (a NIfTI file
//! in HU, or a procedural phantom) is placed with its centre at the beam's midpoint O5 (or
//! where `--ct-at` says, in the C-arm's root frame), converted to attenuation, and cast
//! from the source at O5 − (f/2)u onto the detector at O5 + (f/2)u (spec §2.5). The image
//! is written as PNG (attenuation, bone bright) and a JSON summary goes to stdout.

use std::path::Path;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use serde_json::{Value, json};

use crate::imaging::attenuation::{attenuation, ct_of_labels};
use crate::imaging::drr::{Projection, render};
use crate::imaging::nifti_io::read_volume;
use crate::imaging::phantom;
use crate::imaging::volume::Volume;
use crate::sim::urdf::{AnalyticKind, RobotDescription};

use super::kin::{parse_numbers, robot_source};

/// The procedural phantoms `--phantom` and `medrob phantom` know.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PhantomKind {
    /// The head: scalp, a three-layer skull, brain and a tumour.
    Head,
    /// The femur: a hollow shaft, the neck and a shelled head, in soft tissue.
    Femur,
}

impl PhantomKind {
    /// The phantom's voxels at `spacing_mm`.
    fn voxels(self, spacing_mm: f64) -> f64 {
        phantom::voxels_of(
            match self {
                PhantomKind::Head => phantom::HEAD_EXTENT_MM,
                PhantomKind::Femur => phantom::FEMUR_EXTENT_MM,
            },
            spacing_mm,
        )
    }

    /// The labels at `spacing_mm`, after checking that `bytes_per_voxel` (what the command
    /// holds per voxel at its peak) fits the memory budget.
    pub(super) fn labels_within_budget(
        self,
        spacing_mm: f64,
        bytes_per_voxel: f64,
    ) -> Result<Volume<u8>, String> {
        let n = self.voxels(spacing_mm);
        crate::bounds::check_memory(
            &format!(
                "--spacing-mm {spacing_mm}: the {} phantom's {} voxels",
                format!("{self:?}").to_lowercase(),
                crate::bounds::fmt_num(n.round())
            ),
            n * bytes_per_voxel,
        )?;
        self.labels(spacing_mm)
    }

    fn labels(self, spacing_mm: f64) -> Result<Volume<u8>, String> {
        match self {
            PhantomKind::Head => phantom::head(spacing_mm),
            PhantomKind::Femur => phantom::femur(spacing_mm),
        }
        .map_err(|e| format!("--spacing-mm {}: {e}", crate::bounds::fmt_num(spacing_mm)))
    }
}

/// The DRR a C-arm at joint values q takes of a CT (NIfTI in HU, or a phantom): a PNG,
/// and a JSON summary on stdout.
#[derive(clap::Args)]
pub struct Args {
    /// The CT: a NIfTI file (.nii, .nii.gz) in Hounsfield units, or `shipped:femur_ct`.
    #[arg(long, value_name = "FILE")]
    ct: Option<std::path::PathBuf>,
    /// A procedural phantom instead of a file.
    #[arg(long, value_enum)]
    phantom: Option<PhantomKind>,
    /// The phantom's voxel spacing (mm).
    #[arg(long, default_value_t = 1.0)]
    spacing_mm: f64,
    /// The C-arm: `carm` (shipped) or a URDF file that declares the C-arm model.
    #[arg(long, default_value = "carm")]
    carm: String,
    /// Joint values d1 θ2 d3 θ4 θ5 (m, deg), e.g. "0.8 0 0.6 20 0".
    #[arg(long, allow_hyphen_values = true)]
    q: String,
    /// Where the CT's centre goes: "x y z" (m, the C-arm's root frame); default the
    /// beam's midpoint O5.
    #[arg(long, allow_hyphen_values = true)]
    ct_at: Option<String>,
    /// Source–detector distance f (mm).
    #[arg(long, default_value_t = 1000.0)]
    sid_mm: f64,
    /// Detector side (pixels).
    #[arg(long, default_value_t = 256)]
    size_px: usize,
    /// Pixel pitch (mm): 256 px at 1.2 mm is a 30-cm detector.
    #[arg(long, default_value_t = 1.2)]
    pitch_mm: f64,
    /// μ of water (per mm).
    #[arg(long, default_value_t = crate::imaging::attenuation::MU_WATER_PER_MM)]
    mu_water: f64,
    /// The PNG written.
    #[arg(long, value_name = "FILE")]
    out: std::path::PathBuf,
}

/// Runs `medrob drr`.
pub fn main(a: Args) -> std::process::ExitCode {
    let inputs: Vec<(&str, &Path)> = a.ct.iter().map(|p| ("--ct", p.as_path())).collect();
    if let Err(m) = crate::files::check_outputs(
        &inputs,
        &[crate::files::Output {
            flag: "--out",
            path: &a.out,
        }],
    ) {
        return super::answer::bad_input(m);
    }
    super::answer::json_answer(drr(&DrrRequest {
        ct: a.ct.as_deref(),
        phantom: a.phantom,
        spacing_mm: a.spacing_mm,
        carm: &a.carm,
        q: &a.q,
        ct_at: a.ct_at.as_deref(),
        sid_mm: a.sid_mm,
        size_px: a.size_px,
        pitch_mm: a.pitch_mm,
        mu_water_per_mm: a.mu_water,
        out: &a.out,
    }))
}

/// A `drr` request, as given on the command line.
#[derive(Clone, Debug)]
pub struct DrrRequest<'a> {
    /// `--ct FILE` (NIfTI, HU).
    pub ct: Option<&'a Path>,
    /// `--phantom KIND` instead of a file.
    pub phantom: Option<PhantomKind>,
    /// `--spacing-mm` of the phantom.
    pub spacing_mm: f64,
    /// `--carm`: the C-arm (shipped `carm` or a URDF declaring the C-arm model).
    pub carm: &'a str,
    /// `--q`: d1 θ2 d3 θ4 θ5 (m, deg).
    pub q: &'a str,
    /// `--ct-at "x y z"` (m, the C-arm's root frame); default the beam's midpoint.
    pub ct_at: Option<&'a str>,
    /// `--sid-mm`: source–detector distance.
    pub sid_mm: f64,
    /// `--size-px`: detector side in pixels.
    pub size_px: usize,
    /// `--pitch-mm`: pixel pitch.
    pub pitch_mm: f64,
    /// `--mu-water` (per mm).
    pub mu_water_per_mm: f64,
    /// `--out FILE.png`.
    pub out: &'a Path,
}

pub(super) fn positive(flag: &str, v: f64, max: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(v)
    } else {
        Err(format!(
            "{flag} {}: must be a positive number up to {}",
            crate::bounds::fmt_num(v),
            crate::bounds::fmt_num(max)
        ))
    }
}

/// Runs `drr`: writes the PNG and returns the JSON summary.
pub fn drr(req: &DrrRequest<'_>) -> Result<Value, String> {
    let sid = positive("--sid-mm", req.sid_mm, 1e5)?;
    let pitch = positive("--pitch-mm", req.pitch_mm, 100.0)?;
    let mu_water = positive("--mu-water", req.mu_water_per_mm, 10.0)?;
    if !(1..=4096).contains(&req.size_px) {
        return Err(format!("--size-px {}: must be from 1 to 4096", req.size_px));
    }
    let source = robot_source(req.carm).map_err(|e| e.to_string().replace("--robot", "--carm"))?;
    let desc =
        RobotDescription::from_source(&source).map_err(|e| format!("--carm {}: {e}", req.carm))?;
    if !matches!(desc.analytic.map(|a| a.kind), Some(AnalyticKind::CArm(_))) {
        return Err(format!(
            "--carm {}: `{}` is not a C-arm (its URDF declares no C-arm model)",
            req.carm, desc.name
        ));
    }
    let q = desc
        .q_from_scene_units(&parse_numbers("--q", req.q, desc.dof()).map_err(|e| e.to_string())?);
    let beam = desc.flange_pose(&q).map_err(|e| format!("--q: {e}"))?;
    let centre_mm = Point3::from(beam.translation.vector * 1e3);
    let axis = Unit::new_normalize(beam.rotation * Vector3::z());
    let x5 = Unit::new_normalize(beam.rotation * Vector3::x());
    // At its peak the command holds the CT and its attenuation (4 + 4 bytes a voxel), and
    // for a phantom its labels (1 more) while the CT is made.
    let (ct_hu, source_name) = match (req.ct, req.phantom) {
        (Some(path), None)
            if path
                .to_str()
                .and_then(crate::assets::shipped_name)
                .is_some() =>
        {
            let name = path
                .to_str()
                .and_then(crate::assets::shipped_name)
                .unwrap_or("");
            let shipped = crate::assets::volume(name).ok_or_else(|| {
                format!(
                    "--ct {}: no shipped volume `{name}` (shipped: {})",
                    path.display(),
                    crate::assets::VOLUMES
                        .iter()
                        .map(|v| v.name)
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?;
            (
                crate::imaging::nifti_io::read_volume_bytes(shipped.path, shipped.bytes)
                    .map_err(|e| format!("--ct {e}"))?,
                format!("{}{}", crate::assets::PREFIX, shipped.path),
            )
        }
        (Some(path), None) => {
            let dims =
                crate::imaging::nifti_io::read_dims(path).map_err(|e| format!("--ct {e}"))?;
            crate::bounds::check_memory(
                &format!("--ct {}: a volume of {dims:?} voxels", path.display()),
                8.0 * dims.iter().map(|&d| d as f64).product::<f64>(),
            )?;
            (
                read_volume(path).map_err(|e| format!("--ct {e}"))?,
                path.display().to_string(),
            )
        }
        (None, Some(kind)) => {
            positive("--spacing-mm", req.spacing_mm, 50.0)?;
            (
                ct_of_labels(&kind.labels_within_budget(req.spacing_mm, 9.0)?),
                format!("phantom {kind:?}").to_lowercase(),
            )
        }
        (Some(_), Some(_)) => return Err("give --ct FILE or --phantom KIND, not both".into()),
        (None, None) => {
            return Err("give the CT: --ct FILE.nii[.gz] or --phantom head|femur".into());
        }
    };
    let at_mm = match req.ct_at {
        Some(text) => {
            let v = super::parse_numbers("--ct-at", text, 3, 1e3, "positions in the room (m)")?;
            Point3::new(v[0], v[1], v[2]) * 1e3
        }
        None => centre_mm,
    };
    let placed = {
        let c = ct_hu.centre_mm();
        ct_hu.moved(&Isometry3::translation(
            at_mm.x - c.x,
            at_mm.y - c.y,
            at_mm.z - c.z,
        ))
    };
    let mu = attenuation(&placed, mu_water);
    let proj = Projection::c_arm(centre_mm, axis, x5, sid, [req.size_px; 2], pitch);
    let started = Instant::now();
    let img = render(&mu, &proj)?;
    let render_ms = started.elapsed().as_secs_f64() * 1e3;
    let (lo, hi) = img.range();
    img.write_png(req.out, Some((0.0, hi.max(1e-6))))
        .map_err(|e| e.to_string())?;
    let mean = img.data.iter().map(|&v| v as f64).sum::<f64>() / img.data.len() as f64;
    let p = |p: Point3<f64>| [p.x, p.y, p.z];
    Ok(json!({
        "ct": source_name,
        "dims": mu.dims(),
        "spacing_mm": mu.spacing_mm().as_slice(),
        "ct_centre_mm": p(mu.centre_mm()),
        "carm": desc.name,
        "q": desc.q_to_scene_units(&q),
        "source_mm": p(proj.source_mm),
        "detector_centre_mm": p(proj.detector_centre_mm),
        "beam_axis": axis.as_slice(),
        "size_px": [req.size_px, req.size_px],
        "pitch_mm": pitch,
        "mu_water_per_mm": mu_water,
        "attenuation": { "min": lo, "max": hi, "mean": mean },
        "render_ms": render_ms,
        "out": req.out.display().to_string(),
    }))
}
