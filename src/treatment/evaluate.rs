//! A plan's dose on the evaluation grid (book §6.2.2.3; spec planning §2.6): per structure
//! the cumulative DVH, the dose statistics (D95, D2, max, mean), the share at the
//! prescription and at its own limit; the conformity and homogeneity indices; and the dose
//! on three slices through the target's centre, for isodose lines. The whole-body figures
//! (PIV for the RTOG index, V50 % for the gradient index) are taken in a box about the
//! target `MARGIN_MM` wider than it, where every beam's dose that can reach the prescription
//! lies: beams overlap only near their aim points.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::planning::dvh::{Conformity, DoseStats, Dvh, conformity, volume_at_least};
use crate::planning::weights::Family;

use super::regions::{Region, lattice_points};

/// The body box's margin about the target (mm).
pub const MARGIN_MM: f64 = 40.0;
/// DVH bins (cGy; spec §2.6).
pub const BIN_CGY: f64 = 10.0;

/// What a structure is in the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// The target (PTV).
    Target,
    /// An organ at risk.
    Critical,
    /// A structure evaluated without a constraint.
    Evaluated,
    /// The body near the target, outside the target and the organs at risk.
    Rest,
}

/// One structure's dose.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StructureDose {
    /// Its id.
    pub id: String,
    /// What it is.
    pub kind: Kind,
    /// Evaluation points.
    pub points: usize,
    /// Greatest dose (cGy).
    pub max_cgy: f64,
    /// Least dose (cGy).
    pub min_cgy: f64,
    /// Mean dose (cGy).
    pub mean_cgy: f64,
    /// The least dose of the hottest 95 % (cGy).
    pub d95_cgy: f64,
    /// The least dose of the hottest 2 % (cGy).
    pub d2_cgy: f64,
    /// Share (%) at or above the prescription.
    pub v_presc_pct: f64,
    /// Its limit (cGy): the organ's maximum, the target's minimum.
    pub limit_cgy: Option<f64>,
    /// Share (%) above the organ's maximum (the target: below its minimum).
    pub beyond_limit_pct: Option<f64>,
    /// Cumulative DVH: volume (%) at or above `k · BIN_CGY`.
    pub dvh_pct: Vec<f64>,
}

/// One dose slice.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Slice {
    /// `xy`, `xz` or `yz` (world axes).
    pub plane: &'static str,
    /// The world point of pixel (0, 0) (mm).
    pub origin_mm: [f64; 3],
    /// The world directions of columns and rows.
    pub axes: [[f64; 3]; 2],
    /// Pixel pitch (mm).
    pub pitch_mm: f64,
    /// Columns, rows.
    pub size: [usize; 2],
    /// Dose per pixel (cGy), row-major; 0 outside the body.
    #[serde(skip)]
    pub dose_cgy: Vec<f64>,
}

/// The plan's evaluation.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// The prescription (cGy): the target's minimum.
    pub presc_cgy: f64,
    /// Evaluation grid spacing (mm).
    pub grid_mm: f64,
    /// Each structure: the target, the organs at risk, the rest.
    pub structures: Vec<StructureDose>,
    /// Coverage, HI, RTOG CI, Paddick CN, GI.
    pub conformity: ConformityOut,
    /// The isodose (% of the maximum) that covers the target: D_min,T / D_max.
    pub isodose_covering_pct: f64,
    /// Dose slices through the target's centre.
    pub slices: Vec<Slice>,
}

/// [`Conformity`] as reported.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ConformityOut {
    /// V_T(D_presc) (%).
    pub coverage_pct: f64,
    /// D_max,T / D_presc.
    pub homogeneity_index: f64,
    /// PIV / TV.
    pub rtog_ci: f64,
    /// TV_PIV² / (TV · PIV).
    pub paddick_cn: f64,
    /// V(D_presc / 2) / V(D_presc).
    pub gradient_index: f64,
}

impl From<Conformity> for ConformityOut {
    fn from(c: Conformity) -> Self {
        Self {
            coverage_pct: c.coverage_pct,
            homogeneity_index: c.homogeneity,
            rtog_ci: c.rtog,
            paddick_cn: c.paddick,
            gradient_index: c.gradient,
        }
    }
}

/// The regions evaluated.
pub struct Regions<'a> {
    /// The target, its id.
    pub target: (&'a Region, &'a str),
    /// The organs at risk, their ids and maxima.
    pub critical: Vec<(&'a Region, &'a str, f64)>,
    /// Structures evaluated without a constraint, their ids (their points move with the
    /// target's neighbourhood in a 4-D plan: the shell's family).
    pub evaluated: Vec<(&'a Region, &'a str)>,
    /// The body (skin) regions.
    pub body: Vec<&'a Region>,
}

impl Regions<'_> {
    /// The family whose motion a point moves with, None outside the body.
    pub fn family_of(&self, p: &Point3<f64>) -> Option<Family> {
        if self.target.0.contains(p) {
            return Some(Family::TargetMin);
        }
        if let Some(k) = self.critical.iter().position(|(r, _, _)| r.contains(p)) {
            return Some(Family::Critical(k));
        }
        (self.body.is_empty() || self.body.iter().any(|b| b.contains(p))).then_some(Family::Shell)
    }
}

/// Evaluates `dose(family, p)` (cGy) on the lattice `anchor + h·(i, j, k)`.
pub fn evaluate(
    regions: &Regions<'_>,
    anchor: &Point3<f64>,
    h: f64,
    presc_cgy: f64,
    target_min_cgy: f64,
    dose: &(dyn Fn(Family, &Point3<f64>) -> f64 + Sync),
) -> Evaluation {
    let doses_of = |family: Family, pts: &[Point3<f64>]| -> Vec<f64> {
        pts.par_iter().map(|p| dose(family, p)).collect()
    };
    let target_pts = regions.target.0.points(anchor, h);
    let target_doses = doses_of(Family::TargetMin, &target_pts);
    let mut structures = vec![structure(
        regions.target.1,
        Kind::Target,
        &target_doses,
        presc_cgy,
        Some(target_min_cgy),
    )];
    for (k, (r, id, max)) in regions.critical.iter().enumerate() {
        let mut pts = r.points(anchor, h);
        pts.retain(|p| !regions.target.0.contains(p));
        let d = doses_of(Family::Critical(k), &pts);
        structures.push(structure(id, Kind::Critical, &d, presc_cgy, Some(*max)));
    }
    for (r, id) in &regions.evaluated {
        let mut pts = r.points(anchor, h);
        pts.retain(|p| !regions.target.0.contains(p));
        let d = doses_of(Family::Shell, &pts);
        structures.push(structure(id, Kind::Evaluated, &d, presc_cgy, None));
    }
    // The body box about the target.
    let (lo, hi) = regions.target.0.world_box();
    let m = Vector3::repeat(MARGIN_MM);
    let box_pts = lattice_points(anchor, h, &(lo - m), &(hi + m), |p| {
        regions.family_of(p).is_some()
    });
    let box_doses: Vec<f64> = box_pts
        .par_iter()
        .map(|p| regions.family_of(p).map_or(0.0, |f| dose(f, p)))
        .collect();
    let rest: Vec<f64> = box_pts
        .iter()
        .zip(&box_doses)
        .filter(|(p, _)| regions.family_of(p) == Some(Family::Shell))
        .map(|(_, d)| *d)
        .collect();
    structures.push(structure("rest", Kind::Rest, &rest, presc_cgy, None));
    let c = conformity(&target_doses, &box_doses, presc_cgy);
    let t = &structures[0];
    let isodose_covering_pct = 100.0 * t.min_cgy / t.max_cgy.max(1e-12);
    let centre = regions.target.0.world_from_solid.translation.vector;
    let slices = ["xy", "xz", "yz"]
        .iter()
        .map(|plane| slice(plane, &Point3::from(centre), &(hi - lo), h, regions, dose))
        .collect();
    Evaluation {
        presc_cgy,
        grid_mm: h,
        structures,
        conformity: c.into(),
        isodose_covering_pct,
        slices,
    }
}

fn structure(
    id: &str,
    kind: Kind,
    doses: &[f64],
    presc_cgy: f64,
    limit: Option<f64>,
) -> StructureDose {
    let s = DoseStats::of(doses);
    let beyond = limit.map(|l| match kind {
        Kind::Target => 100.0 - volume_at_least(doses, l),
        _ => {
            if doses.is_empty() {
                0.0
            } else {
                100.0 * doses.iter().filter(|d| **d > l * (1.0 + 1e-9)).count() as f64
                    / doses.len() as f64
            }
        }
    });
    StructureDose {
        id: id.to_string(),
        kind,
        points: doses.len(),
        max_cgy: s.max,
        min_cgy: s.min,
        mean_cgy: s.mean,
        d95_cgy: s.d95,
        d2_cgy: s.d2,
        v_presc_pct: volume_at_least(doses, presc_cgy),
        limit_cgy: limit,
        beyond_limit_pct: beyond,
        dvh_pct: Dvh::of(doses, BIN_CGY).volume_pct,
    }
}

/// The dose on a plane through `centre`, `MARGIN_MM` beyond the target's box each way.
fn slice(
    plane: &'static str,
    centre: &Point3<f64>,
    extent: &Vector3<f64>,
    h: f64,
    regions: &Regions<'_>,
    dose: &(dyn Fn(Family, &Point3<f64>) -> f64 + Sync),
) -> Slice {
    let (a, b) = match plane {
        "xy" => (0, 1),
        "xz" => (0, 2),
        _ => (1, 2),
    };
    let axis = |k: usize| Vector3::ith(k, 1.0);
    let half = |k: usize| 0.5 * extent[k] + MARGIN_MM;
    let (w, hgt) = (
        (2.0 * half(a) / h).floor() as usize + 1,
        (2.0 * half(b) / h).floor() as usize + 1,
    );
    let origin = centre - axis(a) * half(a) - axis(b) * half(b);
    let dose_cgy: Vec<f64> = (0..w * hgt)
        .into_par_iter()
        .map(|k| {
            let (col, row) = (k % w, k / w);
            let p = origin + axis(a) * (col as f64 * h) + axis(b) * (row as f64 * h);
            regions.family_of(&p).map_or(0.0, |f| dose(f, &p))
        })
        .collect();
    Slice {
        plane,
        origin_mm: origin.coords.into(),
        axes: [axis(a).into(), axis(b).into()],
        pitch_mm: h,
        size: [w, hgt],
        dose_cgy,
    }
}
