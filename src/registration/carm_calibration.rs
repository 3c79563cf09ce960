//! C-arm calibration (book Ex. 5.9 and Example 5.7; spec registration.md §2.6–§2.7): the
//! focal length (source–detector distance) from the images of known sphere centres, and
//! the image-intensifier distortion model with its calibration disk, corrected by the
//! deformation methods of [`super::deformation`].

use nalgebra::{Vector2, Vector3};

/// The focal length f from sphere centres `p` in the detector frame S0 (z toward the source,
/// spec §2.5) and their image positions `uv_mm` relative to the principal point (mm): the
/// least-squares solution of `f (ũ − X) = ũ Z`, `f (ṽ − Y) = ṽ Z` (spec §2.6 step 3). None
/// without a usable point.
pub fn focal_length(p: &[Vector3<f64>], uv_mm: &[Vector2<f64>]) -> Option<f64> {
    if p.len() != uv_mm.len() || p.is_empty() {
        return None;
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (q, m) in p.iter().zip(uv_mm) {
        let (du, dv) = (m.x - q.x, m.y - q.y);
        num += du * m.x * q.z + dv * m.y * q.z;
        den += du * du + dv * dv;
    }
    let f = num / den;
    (den > 0.0 && f.is_finite()).then_some(f)
}

/// The projection of a point of S0 onto the detector (mm): `f/(f − Z) · (X, Y)` (spec §2.5).
pub fn project(f: f64, p: &Vector3<f64>) -> Vector2<f64> {
    p.xy() * (f / (f - p.z))
}

/// The simulator's image-intensifier distortion (spec §2.7 [A]): pincushion `k1 x r²` plus
/// an S-distortion rotation `s (−y, x) r / r_max` whose amount follows the C-arm's orbital
/// angle, `s = s_max sin θ5`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Distortion {
    /// The pincushion coefficient (mm⁻²).
    pub k1: f64,
    /// The S-distortion amount at this pose.
    pub s: f64,
    /// The radius that normalises the S term (mm).
    pub r_max: f64,
}

impl Distortion {
    /// The radius that normalises the S term: the calibration disk's corner (mm).
    pub const R_MAX_MM: f64 = 141.42;

    /// The distortion of an intensifier of pincushion `k1` (mm⁻²) and S-distortion
    /// `s_max` at C-arm orbital angle θ5 (rad): `s = s_max sin θ5`.
    pub fn of_intensifier(k1: f64, s_max: f64, theta5: f64) -> Self {
        Self {
            k1,
            s: s_max * theta5.sin(),
            r_max: Self::R_MAX_MM,
        }
    }

    /// The distortion at C-arm orbital angle θ5 (rad): k1 = 2e-7 mm⁻², s = 0.01 sin θ5.
    pub fn at_orbital_angle(theta5: f64) -> Self {
        Self::of_intensifier(2e-7, 0.01, theta5)
    }

    /// Where the undistorted detector point x appears (mm).
    pub fn apply(&self, x: &Vector2<f64>) -> Vector2<f64> {
        let r = x.norm();
        x + x * (self.k1 * r * r) + Vector2::new(-x.y, x.x) * (self.s * r / self.r_max)
    }

    /// The undistorted point that appears at `x_d` (mm): the fixed point of
    /// `x = x_d − (D(x) − x)`, which contracts for the percent-level distortions of an
    /// image intensifier (each step gains about a factor of the distortion's size; it stops
    /// when a step moves less than 1e-12 mm, or after 50).
    pub fn invert(&self, x_d: &Vector2<f64>) -> Vector2<f64> {
        let mut x = *x_d;
        for _ in 0..50 {
            let next = x_d - (self.apply(&x) - x);
            let step = (next - x).norm();
            x = next;
            if !(step > 1e-12) {
                break;
            }
        }
        x
    }
}

/// The detector point (mm, about the principal point) of pixel (col, row).
pub fn detector_mm(col: f64, row: f64, principal_px: [f64; 2], pitch_mm: [f64; 2]) -> Vector2<f64> {
    Vector2::new(
        (col - principal_px[0]) * pitch_mm[0],
        (row - principal_px[1]) * pitch_mm[1],
    )
}

/// `img` resampled through a detector mapping: each pixel takes the value (bilinear; past
/// the edge, the edge's) of `img` at `source_of(x)`, x the pixel's detector point
/// ([`detector_mm`]). A mapping that leaves the image near its border repeats the border
/// rather than inventing a black frame the other images would not have.
/// Distorting an exact image is `source_of = D⁻¹`; correcting a distorted one is
/// `source_of = D̂`, the distortion fitted on the calibration disk.
pub fn warp_detector_image(
    img: &crate::imaging::image::Image,
    principal_px: [f64; 2],
    pitch_mm: [f64; 2],
    source_of: impl Fn(&Vector2<f64>) -> Vector2<f64>,
) -> crate::imaging::image::Image {
    let (w, h) = (img.width, img.height);
    let mut out = crate::imaging::image::Image::zeros(w, h);
    if w == 0 || h == 0 {
        return out;
    }
    let at = |c: i64, r: i64| -> f64 {
        let (c, r) = (c.clamp(0, w as i64 - 1), r.clamp(0, h as i64 - 1));
        f64::from(img.data[r as usize * w + c as usize])
    };
    for row in 0..h {
        for col in 0..w {
            let x = detector_mm(col as f64, row as f64, principal_px, pitch_mm);
            let s = source_of(&x);
            let (c, r) = (
                s.x / pitch_mm[0] + principal_px[0],
                s.y / pitch_mm[1] + principal_px[1],
            );
            // Far outside (or not finite): nothing to take.
            if !(c.abs() < 1e6 && r.abs() < 1e6) {
                continue;
            }
            let (c0, r0) = (c.floor(), r.floor());
            let (fc, fr) = (c - c0, r - r0);
            let (c0, r0) = (c0 as i64, r0 as i64);
            let v = at(c0, r0) * (1.0 - fc) * (1.0 - fr)
                + at(c0 + 1, r0) * fc * (1.0 - fr)
                + at(c0, r0 + 1) * (1.0 - fc) * fr
                + at(c0 + 1, r0 + 1) * fc * fr;
            out.data[row * w + col] = v as f32;
        }
    }
    out
}

/// The calibration disk of spec §2.7: 11 × 11 crosses at 20 mm pitch about the centre.
pub fn calibration_grid() -> Vec<Vector2<f64>> {
    (0..121)
        .map(|k| {
            Vector2::new(
                -100.0 + 20.0 * (k % 11) as f64,
                -100.0 + 20.0 * (k / 11) as f64,
            )
        })
        .collect()
}

/// Distortion corrections calibrated at several C-arm poses (orbital angle θ5) and
/// interpolated between them (spec §7.4 step 4 [A]): the book stresses that the distortion
/// changes when the C-arm moves, so one calibration does not serve every pose.
pub struct PoseCorrections<F> {
    /// (θ5 in rad, the correction: distorted → model or model → distorted), sorted by θ5.
    entries: Vec<(f64, F)>,
}

impl<F: Fn(&Vector2<f64>) -> Vector2<f64>> PoseCorrections<F> {
    /// A table from corrections at their angles (rad); None if empty or an angle is not
    /// finite.
    pub fn new(mut entries: Vec<(f64, F)>) -> Option<Self> {
        if entries.is_empty() || entries.iter().any(|(a, _)| !a.is_finite()) {
            return None;
        }
        entries.sort_by(|a, b| a.0.total_cmp(&b.0));
        Some(Self { entries })
    }

    /// The correction at θ5: the two calibrations around it applied and their results
    /// interpolated linearly in θ5 (the nearest one outside the calibrated range).
    pub fn apply(&self, theta5: f64, x: &Vector2<f64>) -> Vector2<f64> {
        let e = &self.entries;
        let k = e.partition_point(|(a, _)| *a <= theta5);
        if k == 0 {
            return (e[0].1)(x);
        }
        if k == e.len() {
            return (e[k - 1].1)(x);
        }
        let ((a0, f0), (a1, f1)) = (&e[k - 1], &e[k]);
        let w = if a1 > a0 {
            (theta5 - a0) / (a1 - a0)
        } else {
            0.0
        };
        f0(x) * (1.0 - w) + f1(x) * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rotation::{rot_x, rot_z};
    use crate::registration::deformation::{
        BilinearGrid, Kernel, Poly3LeastSquares, ThinPlateSpline,
    };
    use nalgebra::DMatrix;
    use rand_distr::{Distribution, Normal};

    /// Spec §2.7 in the room's images: an exact image seen through the intensifier
    /// ([`Distortion::invert`] per pixel) and corrected by the cubic fitted on the disk's
    /// crosses comes back to the exact image (the corrected image's error a fraction of the
    /// distorted one's), and the inverse inverts.
    #[test]
    fn a_distorted_image_is_corrected_by_its_calibration_disk() {
        let d = Distortion {
            k1: 2e-6,
            s: 0.03,
            r_max: 141.42,
        };
        for x in calibration_grid() {
            assert!((d.apply(&d.invert(&x)) - x).norm() < 1e-9);
        }
        // A 256-px detector of 1.2 mm pixels with a smooth pattern on it.
        let n = 256;
        let (c, pitch) = ([n as f64 / 2.0; 2], [1.2; 2]);
        let mut exact = crate::imaging::image::Image::zeros(n, n);
        for row in 0..n {
            for col in 0..n {
                let x = detector_mm(col as f64, row as f64, c, pitch);
                exact.data[row * n + col] =
                    ((x.x / 9.0).sin() * (x.y / 13.0).cos() + 0.01 * x.x) as f32;
            }
        }
        let distorted = warp_detector_image(&exact, c, pitch, |x| d.invert(x));
        let (nominal, detected): (Vec<_>, Vec<_>) = calibration_grid()
            .into_iter()
            .map(|g| (g, d.apply(&g)))
            .unzip();
        let fit =
            crate::registration::deformation::Poly3LeastSquares::fit(&nominal, &detected).unwrap();
        let corrected = warp_detector_image(&distorted, c, pitch, |x| fit.apply(x));
        // Inside the disk (±100 mm), away from the border the warps repeat.
        let rms = |img: &crate::imaging::image::Image| {
            let mut sq = (0.0, 0usize);
            for row in 0..n {
                for col in 0..n {
                    let x = detector_mm(col as f64, row as f64, c, pitch);
                    if x.amax() < 100.0 {
                        let e = f64::from(img.data[row * n + col] - exact.data[row * n + col]);
                        sq = (sq.0 + e * e, sq.1 + 1);
                    }
                }
            }
            (sq.0 / sq.1 as f64).sqrt()
        };
        let (before, after) = (rms(&distorted), rms(&corrected));
        assert!(after < 0.25 * before, "{after} vs {before}");
    }

    #[test]
    fn tv_carm_1_the_focal_length_of_ex_5_9() {
        let (f, pitch, c0) = (980.0, 0.2, Vector2::new(512.0, 512.0));
        let r = rot_z(25f64.to_radians()) * rot_x(15f64.to_radians());
        let o = Vector3::new(12.0, -18.0, 350.0);
        let spheres: Vec<Vector3<f64>> = [
            Vector3::zeros(),
            Vector3::x() * 50.0,
            Vector3::y() * 50.0,
            Vector3::z() * 50.0,
        ]
        .iter()
        .map(|s| o + r * s)
        .collect();
        let want_p = [
            Vector3::new(12.0, -18.0, 350.0),
            Vector3::new(57.315389, 3.130913, 350.0),
            Vector3::new(-8.410895, 25.771305, 362.940952),
            Vector3::new(17.469083, -29.728486, 398.296291),
        ];
        let want_px = [
            (605.333333, 372.0),
            (957.786362, 536.351546),
            (445.209984, 716.647180),
            (659.151383, 261.581139),
        ];
        let mut pixels = Vec::new();
        for ((p, w), px) in spheres.iter().zip(&want_p).zip(&want_px) {
            assert!((p - w).norm() < 1e-5, "{p} vs {w}");
            let uv = c0 + project(f, p) / pitch;
            assert!((uv - Vector2::new(px.0, px.1)).norm() < 1e-5, "{uv}");
            pixels.push(uv);
        }
        let to_mm = |px: &[Vector2<f64>]| px.iter().map(|u| (u - c0) * pitch).collect::<Vec<_>>();
        let est = focal_length(&spheres, &to_mm(&pixels)).unwrap();
        assert!((est - 980.0).abs() < 1e-6, "{est}");
        let noisy: Vec<Vector2<f64>> = pixels
            .iter()
            .zip([(0.3, -0.2), (-0.4, 0.1), (0.2, 0.5), (-0.1, -0.3)])
            .map(|(p, d)| p + Vector2::new(d.0, d.1))
            .collect();
        let est = focal_length(&spheres, &to_mm(&noisy)).unwrap();
        assert!((est - 979.836565).abs() < 1e-5, "{est}");
        assert!(focal_length(&[], &[]).is_none());
        assert!(focal_length(&[Vector3::zeros()], &[Vector2::zeros()]).is_none());
    }

    /// The detected (distorted, noisy) crosses at an orbital angle; noise σ 0.1 px of 0.2 mm.
    fn detected(theta5: f64, seed: u64) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>, Distortion) {
        let d = Distortion::at_orbital_angle(theta5);
        let mut rng = crate::rng::rng_for(seed, "tv_dist_1");
        let noise = Normal::new(0.0, 0.02).unwrap();
        let grid = calibration_grid();
        let seen = grid
            .iter()
            .map(|g| d.apply(g) + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)))
            .collect();
        (grid, seen, d)
    }

    type Map = Box<dyn Fn(&Vector2<f64>) -> Vector2<f64>>;

    /// The backward maps (model → distorted) of the three methods.
    fn fits(grid: &[Vector2<f64>], seen: &[Vector2<f64>]) -> Vec<(&'static str, Map)> {
        let shift = |c: usize| BilinearGrid {
            origin: Vector2::new(-100.0, -100.0),
            spacing: Vector2::new(20.0, 20.0),
            nodes: [11, 11],
            values: grid.iter().zip(seen).map(|(g, s)| s[c] - g[c]).collect(),
        };
        let (bx, by) = (shift(0), shift(1));
        let poly = Poly3LeastSquares::fit(grid, seen).unwrap();
        let pts: Vec<[f64; 2]> = grid.iter().map(|g| [g.x, g.y]).collect();
        let tps = ThinPlateSpline::fit(
            &pts,
            &DMatrix::from_fn(grid.len(), 2, |i, c| seen[i][c]),
            Kernel::R2LnR,
            true,
            0.0,
        )
        .unwrap();
        vec![
            (
                "bilinear",
                Box::new(move |x: &Vector2<f64>| x + Vector2::new(bx.at(x), by.at(x))),
            ),
            ("cubic", Box::new(move |x: &Vector2<f64>| poly.apply(x))),
            (
                "tps",
                Box::new(move |x: &Vector2<f64>| {
                    let f = tps.eval(&[x.x, x.y]);
                    Vector2::new(f[0], f[1])
                }),
            ),
        ]
    }

    /// Deviates from the spec's bound: see the README's "Deviations from the spec's bounds".
    #[test]
    fn tv_dist_1_distortion_correction_by_each_method_and_its_pose_dependence() {
        let (grid, seen, d1) = detected(30f64.to_radians(), 1);
        let held_out: Vec<Vector2<f64>> = (0..100)
            .map(|k| {
                Vector2::new(
                    -90.0 + 20.0 * (k % 10) as f64,
                    -90.0 + 20.0 * (k / 10) as f64,
                )
            })
            .collect();
        let (_, seen2, d2) = detected(-20f64.to_radians(), 2);
        // Each angle fitted in turn (spec: "redo for a second C-arm angle"), and its
        // correction applied at the other.
        for (seen, d1, d2) in [(&seen, &d1, &d2), (&seen2, &d2, &d1)] {
            for (name, f) in fits(&grid, seen) {
                // RMS over the crosses: their detection noise (σ 0.02 mm) alone reaches 0.06 mm at
                // the worst of 121.
                let at_grid = (grid
                    .iter()
                    .zip(seen.iter())
                    .map(|(g, s)| (f(g) - s).norm_squared())
                    .sum::<f64>()
                    / grid.len() as f64)
                    .sqrt();
                let held = held_out
                    .iter()
                    .map(|x| (f(x) - d1.apply(x)).norm())
                    .fold(0.0, f64::max);
                let other_pose = held_out
                    .iter()
                    .map(|x| (f(x) - d2.apply(x)).norm())
                    .fold(0.0, f64::max);
                eprintln!(
                    "TV-DIST-1 {name}: grid residual {at_grid:.2e} mm, held-out {held:.4} mm, applied at the other angle {other_pose:.3} mm"
                );
                match name {
                    "tps" => assert!(at_grid < 1e-9 && held < 0.1),
                    "cubic" => assert!(at_grid < 0.05 && held < 0.1),
                    _ => assert!(held < 0.3),
                }
                assert!(
                    other_pose > 2.0 * held,
                    "{name}: the correction is pose-dependent"
                );
            }
        }
    }

    #[test]
    fn corrections_interpolated_between_calibrated_poses_beat_the_nearest_one() {
        let angles = [-30.0f64, 0.0, 30.0, 60.0];
        let table = PoseCorrections::new(
            angles
                .iter()
                .enumerate()
                .map(|(k, deg)| {
                    let (grid, seen, _) = detected(deg.to_radians(), 10 + k as u64);
                    let poly = Poly3LeastSquares::fit(&grid, &seen).unwrap();
                    (deg.to_radians(), move |x: &Vector2<f64>| poly.apply(x))
                })
                .collect(),
        )
        .unwrap();
        let between = Distortion::at_orbital_angle(15f64.to_radians());
        let nearest = Distortion::at_orbital_angle(0.0);
        let probe: Vec<Vector2<f64>> = (0..100)
            .map(|k| {
                Vector2::new(
                    -90.0 + 20.0 * (k % 10) as f64,
                    -90.0 + 20.0 * (k / 10) as f64,
                )
            })
            .collect();
        let worst = |f: &dyn Fn(&Vector2<f64>) -> Vector2<f64>| {
            probe
                .iter()
                .map(|x| (f(x) - between.apply(x)).norm())
                .fold(0.0, f64::max)
        };
        let interpolated = worst(&|x| table.apply(15f64.to_radians(), x));
        let one_pose = worst(&|x| nearest.apply(x));
        eprintln!(
            "distortion at 15°: interpolated table {interpolated:.3} mm, even an exact 0° correction {one_pose:.3} mm"
        );
        assert!(
            interpolated < 0.1 && one_pose > 3.0 * interpolated,
            "{interpolated} vs {one_pose}"
        );
        // Outside the table: the nearest calibration.
        assert!(
            (table.apply(2.0, &Vector2::new(50.0, 0.0))
                - table.apply(60f64.to_radians(), &Vector2::new(50.0, 0.0)))
            .norm()
                < 1e-12
        );
        assert!(PoseCorrections::<fn(&Vector2<f64>) -> Vector2<f64>>::new(vec![]).is_none());
    }
}
