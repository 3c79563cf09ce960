//! `medrob drr` and `medrob phantom`: the imaging module on files (spec registration.md §2).
//!
//! `drr` renders the DRR a C-arm at joint values q would take of a CT: the CT (a NIfTI file
//! in HU, or a procedural phantom) is placed with its centre at the beam's midpoint O5 (or
//! where `--ct-at` says, in the C-arm's root frame), converted to attenuation, and cast
//! from the source at O5 − (f/2)u onto the detector at O5 + (f/2)u (spec §2.5). The image
//! is written as PNG (attenuation, bone bright) and a JSON summary goes to stdout.
//!
//! `phantom` writes a procedural phantom (head, femur) as NIfTI: the CT in HU, and
//! optionally its label volume and its MR-like twin.

use std::path::Path;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use serde_json::{Value, json};

use crate::imaging::attenuation::{attenuation, ct_of_labels};
use crate::imaging::drr::{Projection, render};
use crate::imaging::nifti_io::{read_volume, write_volume};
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
    fn labels(self, spacing_mm: f64) -> Result<Volume<u8>, String> {
        match self {
            PhantomKind::Head => phantom::head(spacing_mm),
            PhantomKind::Femur => phantom::femur(spacing_mm),
        }
        .map_err(|e| format!("--spacing-mm {spacing_mm}: {e}"))
    }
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

fn positive(flag: &str, v: f64, max: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(v)
    } else {
        Err(format!("{flag} {v}: must be a positive number up to {max}"))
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
    let (ct_hu, source_name) = match (req.ct, req.phantom) {
        (Some(path), None) => (
            read_volume(path).map_err(|e| e.to_string())?,
            path.display().to_string(),
        ),
        (None, Some(kind)) => {
            positive("--spacing-mm", req.spacing_mm, 50.0)?;
            (
                ct_of_labels(&kind.labels(req.spacing_mm)?),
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
            let v = parse_numbers("--ct-at", text, 3).map_err(|e| e.to_string())?;
            if v.iter().any(|x| x.abs() > 1e3) {
                return Err(format!(
                    "--ct-at \"{text}\": each coordinate must be within ±1000 m"
                ));
            }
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

/// Runs `phantom`: writes the CT (HU) to `out`, the labels and the MR twin where asked.
pub fn phantom(
    kind: PhantomKind,
    spacing_mm: f64,
    out: &Path,
    labels_out: Option<&Path>,
    mr_out: Option<&Path>,
    seed: u64,
) -> Result<Value, String> {
    positive("--spacing-mm", spacing_mm, 50.0)?;
    let labels = kind.labels(spacing_mm)?;
    let ct = ct_of_labels(&labels);
    write_volume(out, &ct).map_err(|e| e.to_string())?;
    if let Some(p) = labels_out {
        write_volume(p, &labels.map(|l| l as f32)).map_err(|e| e.to_string())?;
    }
    if let Some(p) = mr_out {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        write_volume(p, &phantom::mr_twin(&labels, 5.0, &mut rng)).map_err(|e| e.to_string())?;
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
