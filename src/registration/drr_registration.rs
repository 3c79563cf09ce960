//! 2-D/3-D registration of stereo x-rays against a library of DRRs (book §5.1, the
//! CyberKnife-style set-up; spec registration.md §2.4, errata §13 item 21): DRRs of the CT
//! are rendered offline for a grid of rotations about the isocentre; online, each live
//! image is compared with each library DRR over in-plane shifts (SSD), the rotation with
//! the least summed error wins, and the translation comes from the two views' shifts by
//! least squares with each view's magnification. An optional continuous refinement
//! re-renders DRRs.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rayon::prelude::*;

use crate::imaging::drr::{DrrVolume, Projection};
use crate::imaging::image::Image;

/// The projection `proj` seen from a volume moved by `world_from_volume`: rendering the
/// moved volume under `proj` equals rendering the unmoved one under this.
pub fn projection_in_volume(proj: &Projection, world_from_volume: &Isometry3<f64>) -> Projection {
    projection_moved(proj, &world_from_volume.inverse())
}

/// The projection `proj`, given in a frame b, in frame a: its source, detector and axes
/// carried by `a_from_b`.
pub fn projection_moved(proj: &Projection, a_from_b: &Isometry3<f64>) -> Projection {
    Projection {
        source_mm: a_from_b * proj.source_mm,
        detector_centre_mm: a_from_b * proj.detector_centre_mm,
        axes: [
            nalgebra::Unit::new_unchecked(a_from_b.rotation * proj.axes[0].into_inner()),
            nalgebra::Unit::new_unchecked(a_from_b.rotation * proj.axes[1].into_inner()),
        ],
        ..proj.clone()
    }
}

/// The DRRs of the CT at `world_from_ct` under each view.
pub fn render_views(
    ct: &DrrVolume,
    views: &[Projection],
    world_from_ct: &Isometry3<f64>,
) -> Result<Vec<Image>, String> {
    views
        .iter()
        .map(|v| ct.render(&projection_in_volume(v, world_from_ct)))
        .collect()
}

/// `Trans(c) R Trans(−c)`: a rotation about the isocentre c.
pub fn about(c: &Point3<f64>, r: &UnitQuaternion<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(c.coords - r * c.coords), *r)
}

/// The offline library: DRRs for a grid of rotations about the isocentre.
#[derive(Clone, Debug)]
pub struct DrrLibrary {
    /// The views.
    pub views: Vec<Projection>,
    /// The isocentre (world mm).
    pub centre: Point3<f64>,
    /// The planned CT pose.
    pub planned: Isometry3<f64>,
    /// Per entry: (α, β, γ) in degrees and the rotation, and its DRR per view.
    pub entries: Vec<([f64; 3], UnitQuaternion<f64>, Vec<Image>)>,
}

impl DrrLibrary {
    /// Renders the library: α, β, γ each over `−half_range..=half_range` in `step` (deg),
    /// R = Rz(γ) Ry(β) Rx(α) about the isocentre, applied to the planned pose.
    pub fn build(
        ct: &DrrVolume,
        views: &[Projection],
        centre: Point3<f64>,
        planned: Isometry3<f64>,
        half_range_deg: f64,
        step_deg: f64,
    ) -> Result<Self, String> {
        if !(step_deg > 0.0 && half_range_deg >= 0.0 && (half_range_deg / step_deg) <= 20.0) {
            return Err(format!(
                "library range ±{half_range_deg}° in steps of {step_deg}°: at most 41 steps per axis"
            ));
        }
        let k = (half_range_deg / step_deg + 1e-9).floor() as i64;
        let angles: Vec<f64> = (-k..=k).map(|i| i as f64 * step_deg).collect();
        let mut grid: Vec<[f64; 3]> = Vec::with_capacity(angles.len().pow(3));
        for &a in &angles {
            for &b in &angles {
                for &g in &angles {
                    grid.push([a, b, g]);
                }
            }
        }
        let entries = grid
            .par_iter()
            .map(|&[a, b, g]| {
                let r = UnitQuaternion::from_euler_angles(
                    a.to_radians(),
                    b.to_radians(),
                    g.to_radians(),
                );
                let pose = about(&centre, &r) * planned;
                render_views(ct, views, &pose).map(|imgs| ([a, b, g], r, imgs))
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(Self {
            views: views.to_vec(),
            centre,
            planned,
            entries,
        })
    }
}

/// The mean squared difference of `live` and `drr` shifted by (du, dv) (`drr(p − δ)`) over
/// their overlap.
fn ssd(live: &Image, drr: &Image, du: i64, dv: i64) -> f64 {
    let (w, h) = (live.width as i64, live.height as i64);
    let (mut s, mut n) = (0.0f64, 0usize);
    for row in 0.max(dv)..h.min(h + dv) {
        let src_row = row - dv;
        for col in 0.max(du)..w.min(w + du) {
            let d = live.data[(col + w * row) as usize] as f64
                - drr.data[(col - du + w * src_row) as usize] as f64;
            s += d * d;
            n += 1;
        }
    }
    if n == 0 { f64::INFINITY } else { s / n as f64 }
}

/// The best in-plane shift within ±`search` px (integer, then a parabola per axis) and its
/// error.
fn best_shift(live: &Image, drr: &Image, search: i64) -> (Vector2<f64>, f64) {
    let mut best = (0i64, 0i64, f64::INFINITY);
    for dv in -search..=search {
        for du in -search..=search {
            let e = ssd(live, drr, du, dv);
            if e < best.2 {
                best = (du, dv, e);
            }
        }
    }
    let (du, dv, e) = best;
    let parabola = |m: f64, c: f64, p: f64| {
        let d = m - 2.0 * c + p;
        if d > 0.0 && m.is_finite() && p.is_finite() {
            (0.5 * (m - p) / d).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let su = parabola(ssd(live, drr, du - 1, dv), e, ssd(live, drr, du + 1, dv));
    let sv = parabola(ssd(live, drr, du, dv - 1), e, ssd(live, drr, du, dv + 1));
    (Vector2::new(du as f64 + su, dv as f64 + sv), e)
}

/// The answer of [`match_library`].
#[derive(Clone, Debug, PartialEq)]
pub struct DrrMatch {
    /// The library entry chosen and its angles (deg).
    pub entry: usize,
    /// See `entry`.
    pub angles_deg: [f64; 3],
    /// Δ, the translation from the views' shifts (world mm).
    pub translation: Vector3<f64>,
    /// The CT's pose: `Trans(Δ) · Trans(c) R Trans(−c) · planned`.
    pub world_from_ct: Isometry3<f64>,
    /// The summed SSD at the answer.
    pub error: f64,
    /// The shift found per view (px).
    pub shifts: Vec<Vector2<f64>>,
}

/// Matches live images against the library (spec §2.4 steps 2–5), shifts within ±`search` px.
pub fn match_library(lib: &DrrLibrary, live: &[Image], search: i64) -> Option<DrrMatch> {
    if live.len() != lib.views.len() || lib.entries.is_empty() {
        return None;
    }
    let scored: Vec<(usize, f64, Vec<Vector2<f64>>)> = lib
        .entries
        .par_iter()
        .enumerate()
        .map(|(i, (_, _, drrs))| {
            let (mut e, mut shifts) = (0.0, Vec::new());
            for (l, d) in live.iter().zip(drrs) {
                let (s, err) = best_shift(l, d, search);
                e += err;
                shifts.push(s);
            }
            (i, e, shifts)
        })
        .collect();
    let (entry, error, shifts) = scored.into_iter().min_by(|a, b| a.1.total_cmp(&b.1))?;
    // δ_k = m_k [e_u·Δ, e_v·Δ] / pitch: four equations in Δ.
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (v, s) in lib.views.iter().zip(&shifts) {
        let sad = (lib.centre - v.source_mm).norm();
        let m = v.focal_mm() / sad;
        for (axis, (shift, pitch)) in [
            (v.axes[0], (s.x, v.pitch_mm[0])),
            (v.axes[1], (s.y, v.pitch_mm[1])),
        ] {
            let row = axis.into_inner() * (m / pitch);
            ata += row * row.transpose();
            atb += row * shift;
        }
    }
    let translation = ata.lu().solve(&atb)?;
    let (angles, r, _) = &lib.entries[entry];
    let world_from_ct = Translation3::from(translation) * (about(&lib.centre, r) * lib.planned);
    Some(DrrMatch {
        entry,
        angles_deg: *angles,
        translation,
        world_from_ct,
        error,
        shifts,
    })
}

/// Continuous refinement (spec §2.4 step 4, optional): coordinate descent with step
/// halving on the summed mean SSD over (α, β, γ about the isocentre, t), re-rendering the
/// DRRs at each trial. Returns the refined pose and the renders made.
pub fn refine(
    ct: &DrrVolume,
    views: &[Projection],
    live: &[Image],
    centre: &Point3<f64>,
    start: &Isometry3<f64>,
    max_renders: usize,
) -> Result<(Isometry3<f64>, usize), String> {
    let cost = |p: &[f64; 6]| -> Result<f64, String> {
        let pose = pose_of(centre, start, p);
        let imgs = render_views(ct, views, &pose)?;
        Ok(imgs.iter().zip(live).map(|(d, l)| ssd(l, d, 0, 0)).sum())
    };
    let mut x = [0.0; 6];
    let mut best = cost(&x)?;
    let mut renders = 1;
    let (mut step_deg, mut step_mm) = (0.5, 0.5);
    while step_deg > 0.01 && renders < max_renders {
        let mut improved = false;
        for axis in 0..6 {
            let step = if axis < 3 { step_deg } else { step_mm };
            for sign in [1.0, -1.0] {
                let mut t = x;
                t[axis] += sign * step;
                let c = cost(&t)?;
                renders += 1;
                if c < best {
                    best = c;
                    x = t;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step_deg *= 0.5;
            step_mm *= 0.5;
        }
    }
    Ok((pose_of(centre, start, &x), renders))
}

fn pose_of(centre: &Point3<f64>, start: &Isometry3<f64>, p: &[f64; 6]) -> Isometry3<f64> {
    let r =
        UnitQuaternion::from_euler_angles(p[0].to_radians(), p[1].to_radians(), p[2].to_radians());
    Translation3::new(p[3], p[4], p[5]) * about(centre, &r) * start
}

/// The spec's stereo room (spec §2.4 "simulator needs" [A]): two sources at ±45° from
/// vertical, SAD `sad_mm`, SID `sid_mm`, square detectors of `size_px` at `pitch_mm`.
pub fn stereo_views(
    centre: Point3<f64>,
    sad_mm: f64,
    sid_mm: f64,
    size_px: usize,
    pitch_mm: f64,
) -> Vec<Projection> {
    [45f64, -45.0]
        .iter()
        .map(|deg| {
            let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), deg.to_radians());
            // Beam from above (source at +z), tilted ±45° about y.
            let beam = nalgebra::Unit::new_normalize(r * -Vector3::z());
            let source = centre - beam.into_inner() * sad_mm;
            let mid = source + beam.into_inner() * (sid_mm / 2.0);
            Projection::c_arm(
                mid,
                beam,
                nalgebra::Unit::new_normalize(r * Vector3::x()),
                sid_mm,
                [size_px, size_px],
                pitch_mm,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imaging::attenuation::{MU_WATER_PER_MM, attenuation, ct_of_labels};
    use crate::imaging::phantom::{grid_about_origin, head_parts, voxelise};

    fn head_ct() -> DrrVolume {
        let labels = voxelise(
            &head_parts(),
            grid_about_origin(Vector3::repeat(192.0), 3.0).unwrap(),
        );
        DrrVolume::new(attenuation(&ct_of_labels(&labels), MU_WATER_PER_MM))
    }

    /// TV-DRR-3 on the spec's geometry: the head at 64³ × 3 mm, two views at ±45° (SAD
    /// 1000 mm, SID 1500 mm), 200 × 200 mm detectors at 1-mm pitch, the 729-pose library.
    #[test]
    fn tv_drr_3_the_stereo_library_on_and_off_the_grid_and_the_refinement() {
        let ct = head_ct();
        let centre = Point3::origin();
        let views = stereo_views(centre, 1000.0, 1500.0, 200, 1.0);
        let planned = Isometry3::identity();
        let lib = DrrLibrary::build(&ct, &views, centre, planned, 4.0, 1.0).unwrap();
        assert_eq!(lib.entries.len(), 729);
        // (a) On the grid: rotation exact, translation within 0.5 mm.
        let r = UnitQuaternion::from_euler_angles(
            2f64.to_radians(),
            (-3f64).to_radians(),
            1f64.to_radians(),
        );
        let t = Vector3::new(2.0, -1.5, 3.0);
        let truth = Translation3::from(t) * about(&centre, &r) * planned;
        let live = render_views(&ct, &views, &truth).unwrap();
        let m = match_library(&lib, &live, 6).unwrap();
        assert_eq!(m.angles_deg, [2.0, -3.0, 1.0], "{m:?}");
        assert!(
            (m.translation - t).norm() < 0.5,
            "Δ {} vs {t}",
            m.translation
        );
        // (b) Off the grid: within half a step per axis before refinement, then close.
        let r = UnitQuaternion::from_euler_angles(
            1.6f64.to_radians(),
            (-2.3f64).to_radians(),
            0.4f64.to_radians(),
        );
        let truth = Translation3::new(-1.2, 2.2, 1.4) * about(&centre, &r) * planned;
        let live = render_views(&ct, &views, &truth).unwrap();
        let m = match_library(&lib, &live, 6).unwrap();
        let rot = m
            .world_from_ct
            .rotation
            .angle_to(&truth.rotation)
            .to_degrees();
        let shift = (m.world_from_ct * centre - truth * centre).norm();
        eprintln!(
            "TV-DRR-3 off-grid library: rotation error {rot:.3}°, isocentre error {shift:.3} mm"
        );
        assert!(
            rot <= 0.5 * 3f64.sqrt() + 1e-9 && shift <= 1.5,
            "{rot}° {shift} mm"
        );
        let (refined, renders) =
            refine(&ct, &views, &live, &centre, &m.world_from_ct, 400).unwrap();
        let rot = refined.rotation.angle_to(&truth.rotation).to_degrees();
        let shift = (refined * centre - truth * centre).norm();
        eprintln!(
            "TV-DRR-3 refined: rotation error {rot:.3}°, isocentre error {shift:.3} mm, {renders} renders"
        );
        assert!(rot < 0.2 && shift < 0.3, "{rot}° {shift} mm");
    }
}
