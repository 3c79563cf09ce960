//! The N-localizer of a stereotaxic frame (book §1.1.3, Fig. 1.14; spec registration.md §9):
//! each axial CT/MR slice cuts the three N-shaped rod sets of the localizer box in nine
//! dots; the ratio along each N of the diagonal rod's dot between the two parallel rods'
//! dots gives where the slice cuts that diagonal in frame coordinates (exact for any tilt:
//! ratios along a line survive the slice's affine map), and the three diagonal points fix
//! the affine map from the slice's pixels to frame coordinates (spec §9.3, errata §13 item
//! 24). The parallel rods check the answer. Also here: finding the dots in a slice image
//! (threshold, connected components, intensity-weighted centroids) and grouping them.

use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};

/// One N: two parallel rods along frame z at `rod1` and `rod3` (frame x, y in mm), the
/// diagonal from (rod1, z0) to (rod3, z0 + length) (spec §9.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NLocalizer {
    /// The parallel rod where the diagonal starts (frame x, y, mm).
    pub rod1: Vector2<f64>,
    /// The parallel rod where the diagonal ends.
    pub rod3: Vector2<f64>,
    /// The height of the diagonal's start (mm).
    pub z0: f64,
    /// The rods' length along z (mm).
    pub length: f64,
}

impl NLocalizer {
    /// The frame point of the diagonal at ratio s along it.
    pub fn diagonal_at(&self, s: f64) -> Vector3<f64> {
        let start = Vector3::new(self.rod1.x, self.rod1.y, self.z0);
        let end = Vector3::new(self.rod3.x, self.rod3.y, self.z0 + self.length);
        start + s * (end - start)
    }
}

/// The Leksell-like default box of spec §9.2: L = W = 120 mm, faces at x = ∓100 and
/// y = +120, z0 = 0.
pub fn leksell_box() -> [NLocalizer; 3] {
    let n = |r1: (f64, f64), r3: (f64, f64)| NLocalizer {
        rod1: Vector2::new(r1.0, r1.1),
        rod3: Vector2::new(r3.0, r3.1),
        z0: 0.0,
        length: 120.0,
    };
    [
        n((-100.0, -60.0), (-100.0, 60.0)),
        n((100.0, 60.0), (100.0, -60.0)),
        n((-60.0, 120.0), (60.0, 120.0)),
    ]
}

/// The three dots of one N in a slice (pixel coordinates u, v).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NDots {
    /// The dot of rod 1.
    pub rod1: Vector2<f64>,
    /// The diagonal's dot.
    pub diagonal: Vector2<f64>,
    /// The dot of rod 3.
    pub rod3: Vector2<f64>,
}

/// A slice registered to the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceToFrame {
    /// M: frame point = M · (u, v, 1) (spec §9.3 step 4).
    pub frame_from_pixel: Matrix3<f64>,
    /// s_k per N.
    pub ratios: Vec<f64>,
    /// F_k per N (frame mm).
    pub diagonal_points: Vec<Vector3<f64>>,
    /// The largest distance of a parallel-rod dot, mapped by M, from its rod (mm).
    pub rod_residual_mm: f64,
    /// Whether `rod_residual_mm` is within the tolerance given.
    pub consistent: bool,
}

impl SliceToFrame {
    /// The frame point of pixel (u, v) of this slice.
    pub fn frame_point(&self, u: f64, v: f64) -> Vector3<f64> {
        self.frame_from_pixel * Vector3::new(u, v, 1.0)
    }
}

/// Why a slice cannot be registered.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NLocalizerError {
    /// Fewer than three N's, or a count mismatch.
    #[error("{dots} dot triples for {localizers} N-localizers; at least 3 of each, paired")]
    Count {
        /// Triples given.
        dots: usize,
        /// Localizers.
        localizers: usize,
    },
    /// A value is not finite, or a pixel size not positive.
    #[error("{0}")]
    Input(String),
    /// A triple is not on one line, or its outer dots coincide.
    #[error("N {index}: the dots are not three points on a line (off by {off_mm:.3} mm)")]
    NotCollinear {
        /// The N (0-based).
        index: usize,
        /// The middle dot's distance from the outer dots' line (mm).
        off_mm: f64,
    },
    /// The diagonal dots, or their frame points, are (nearly) collinear: no affine map.
    #[error(
        "the diagonal dots or the diagonal points they give in the frame are collinear: the slice map is undetermined"
    )]
    Degenerate,
}

/// Registers one slice from its dot triples (spec §9.3 steps 3–5). `pixel_mm` is the
/// (u, v) pixel size, `tolerance_mm` the parallel-rod check (spec: 0.5 mm).
pub fn register_slice(
    localizers: &[NLocalizer],
    dots: &[NDots],
    pixel_mm: (f64, f64),
    tolerance_mm: f64,
) -> Result<SliceToFrame, NLocalizerError> {
    if dots.len() != localizers.len() || dots.len() < 3 {
        return Err(NLocalizerError::Count {
            dots: dots.len(),
            localizers: localizers.len(),
        });
    }
    if !(pixel_mm.0 > 0.0 && pixel_mm.1 > 0.0 && pixel_mm.0.is_finite() && pixel_mm.1.is_finite()) {
        return Err(NLocalizerError::Input(format!(
            "pixel size {pixel_mm:?} mm must be positive"
        )));
    }
    let finite = dots.iter().all(|d| {
        [d.rod1, d.diagonal, d.rod3]
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite()))
    });
    if !finite {
        return Err(NLocalizerError::Input(
            "a dot has a non-finite coordinate".into(),
        ));
    }
    for (k, n) in localizers.iter().enumerate() {
        let finite = [n.rod1.x, n.rod1.y, n.rod3.x, n.rod3.y, n.z0, n.length]
            .iter()
            .all(|v| v.is_finite());
        if !finite || !(n.length > 0.0) {
            return Err(NLocalizerError::Input(format!(
                "N {k} of the box: its coordinates must be finite and its length positive"
            )));
        }
        // An N whose rods coincide has a vertical diagonal: its dot's position along it
        // says nothing of the height, and the map degenerates.
        if (n.rod3 - n.rod1).norm() < 1e-6 * n.length {
            return Err(NLocalizerError::Input(format!(
                "N {k} of the box: rod 1 and rod 3 are at the same place ({}, {}) mm; an N needs two distinct rods",
                n.rod1.x, n.rod1.y
            )));
        }
    }
    let mm = |p: &Vector2<f64>| Vector2::new(p.x * pixel_mm.0, p.y * pixel_mm.1);
    let mut ratios = Vec::with_capacity(dots.len());
    let mut points = Vec::with_capacity(dots.len());
    for (k, (n, d)) in localizers.iter().zip(dots).enumerate() {
        let (q1, q2, q3) = (mm(&d.rod1), mm(&d.diagonal), mm(&d.rod3));
        let span = q3 - q1;
        let len = span.norm();
        if len < 1e-9 {
            return Err(NLocalizerError::NotCollinear {
                index: k,
                off_mm: 0.0,
            });
        }
        let rel = q2 - q1;
        let off = (span.x * rel.y - span.y * rel.x).abs() / len;
        if off > 0.05 * len {
            return Err(NLocalizerError::NotCollinear {
                index: k,
                off_mm: off,
            });
        }
        let s = rel.norm() / len;
        ratios.push(s);
        points.push(n.diagonal_at(s));
    }
    // M from the diagonal correspondences: exact for three, least squares for more.
    let rows = dots.len();
    let mut p = DMatrix::zeros(rows, 3);
    for (k, d) in dots.iter().enumerate() {
        p.row_mut(k)
            .copy_from_slice(&[d.diagonal.x, d.diagonal.y, 1.0]);
    }
    let svd = p.clone().svd(true, true);
    let smax = svd.singular_values.max();
    if !(svd.singular_values.min() > 1e-9 * smax) {
        return Err(NLocalizerError::Degenerate);
    }
    let mut m = Matrix3::zeros();
    for axis in 0..3 {
        let rhs = DVector::from_iterator(rows, points.iter().map(|f| f[axis]));
        let qr = p.clone().qr();
        let x = qr
            .r()
            .solve_upper_triangular(&(qr.q().transpose() * rhs))
            .ok_or(NLocalizerError::Degenerate)?;
        m.row_mut(axis).copy_from_slice(x.as_slice());
    }
    // The map's two pixel directions must span a plane in the frame: diagonal points on
    // one line (a box whose N's are in one plane, or dots that put them there) leave the
    // slice's tilt undetermined.
    let linear = m.fixed_view::<3, 2>(0, 0).into_owned().svd(false, false);
    if !(linear.singular_values.min() > 1e-9 * linear.singular_values.max()) {
        return Err(NLocalizerError::Degenerate);
    }
    let mut worst = 0.0f64;
    for (n, d) in localizers.iter().zip(dots) {
        for (rod, dot) in [(n.rod1, d.rod1), (n.rod3, d.rod3)] {
            let f = m * Vector3::new(dot.x, dot.y, 1.0);
            worst = worst.max((f.xy() - rod).norm());
        }
    }
    Ok(SliceToFrame {
        frame_from_pixel: m,
        ratios,
        diagonal_points: points,
        rod_residual_mm: worst,
        consistent: worst <= tolerance_mm,
    })
}

/// A bright dot found in a slice: its intensity-weighted centroid (pixels) and its pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dot {
    /// The centroid (u, v), pixels.
    pub centre: Vector2<f64>,
    /// Its pixel count.
    pub pixels: usize,
}

/// The dots of a slice (spec §9.3 step 1): pixels above `threshold`, 4-connected into
/// components of at least `min_pixels`, each reduced to its centroid weighted by the
/// intensity above the threshold. `image` is row-major, `width` pixels per row.
pub fn find_dots(image: &[f32], width: usize, threshold: f32, min_pixels: usize) -> Vec<Dot> {
    if width == 0 || !image.len().is_multiple_of(width) {
        return Vec::new();
    }
    let height = image.len() / width;
    let mut seen = vec![false; image.len()];
    let mut dots = Vec::new();
    let mut stack = Vec::new();
    for start in 0..image.len() {
        if seen[start] || !(image[start] > threshold) {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (mut su, mut sv, mut sw, mut count) = (0.0, 0.0, 0.0, 0usize);
        while let Some(i) = stack.pop() {
            let (u, v) = (i % width, i / width);
            let w = (image[i] - threshold) as f64;
            su += w * u as f64;
            sv += w * v as f64;
            sw += w;
            count += 1;
            let mut visit = |j: usize| {
                if !seen[j] && image[j] > threshold {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if u > 0 {
                visit(i - 1);
            }
            if u + 1 < width {
                visit(i + 1);
            }
            if v > 0 {
                visit(i - width);
            }
            if v + 1 < height {
                visit(i + width);
            }
        }
        if count >= min_pixels && sw > 0.0 {
            dots.push(Dot {
                centre: Vector2::new(su / sw, sv / sw),
                pixels: count,
            });
        }
    }
    dots
}

/// Groups found dots into one triple per N (spec §9.3 step 2) with the prior of where each
/// N's face lies in the slice: `face_pixels[k]` = the pixel positions of rod 1 and rod 3
/// for an untilted slice. Each N takes the three dots nearest its face's line within
/// `max_off_px`; the outer ones are ordered by the prior (rod 1 nearer the prior's rod 1).
pub fn group_dots(
    dots: &[Dot],
    face_pixels: &[(Vector2<f64>, Vector2<f64>)],
    max_off_px: f64,
) -> Option<Vec<NDots>> {
    let mut used = vec![false; dots.len()];
    let mut out = Vec::with_capacity(face_pixels.len());
    for (r1, r3) in face_pixels {
        let dir = (r3 - r1).try_normalize(1e-12)?;
        let normal = Vector2::new(-dir.y, dir.x);
        let mut near: Vec<(usize, f64)> = dots
            .iter()
            .enumerate()
            .filter(|(i, d)| !used[*i] && (d.centre - r1).dot(&normal).abs() <= max_off_px)
            .map(|(i, d)| (i, (d.centre - r1).dot(&dir)))
            .collect();
        if near.len() < 3 {
            return None;
        }
        // The three whose positions along the face best span the prior's rods.
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        let len = (r3 - r1).norm();
        let lo = near
            .iter()
            .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?
            .0;
        let hi = near
            .iter()
            .min_by(|a, b| (a.1 - len).abs().total_cmp(&(b.1 - len).abs()))?
            .0;
        let along = |i: usize| (dots[i].centre - r1).dot(&dir);
        let (a, b) = (along(lo).min(along(hi)), along(lo).max(along(hi)));
        let mid = near
            .iter()
            .filter(|(i, t)| *i != lo && *i != hi && *t > a && *t < b)
            .min_by(|x, y| {
                (x.1 - 0.5 * (a + b))
                    .abs()
                    .total_cmp(&(y.1 - 0.5 * (a + b)).abs())
            })?
            .0;
        for i in [lo, hi, mid] {
            used[i] = true;
        }
        out.push(NDots {
            rod1: dots[lo].centre,
            diagonal: dots[mid].centre,
            rod3: dots[hi].centre,
        });
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rotation::{rot_x, rot_y};
    use rand::RngExt;

    fn v2(u: f64, v: f64) -> Vector2<f64> {
        Vector2::new(u, v)
    }

    fn matrix_close(m: &Matrix3<f64>, rows: [[f64; 3]; 3], tol: f64) {
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (m[(i, j)] - rows[i][j]).abs() < tol,
                    "({i},{j}) {} vs {}",
                    m[(i, j)],
                    rows[i][j]
                );
            }
        }
    }

    #[test]
    fn tv_nloc_1_an_axial_slice() {
        let dots = [
            NDots {
                rod1: v2(56.0, 136.0),
                diagonal: v2(56.0, 216.0),
                rod3: v2(56.0, 376.0),
            },
            NDots {
                rod1: v2(456.0, 376.0),
                diagonal: v2(456.0, 296.0),
                rod3: v2(456.0, 136.0),
            },
            NDots {
                rod1: v2(136.0, 496.0),
                diagonal: v2(216.0, 496.0),
                rod3: v2(376.0, 496.0),
            },
        ];
        let r = register_slice(&leksell_box(), &dots, (0.5, 0.5), 0.5).unwrap();
        for s in &r.ratios {
            assert!((s - 1.0 / 3.0).abs() < 1e-12);
        }
        let want = [
            Vector3::new(-100.0, -20.0, 40.0),
            Vector3::new(100.0, 20.0, 40.0),
            Vector3::new(-20.0, 120.0, 40.0),
        ];
        for (f, w) in r.diagonal_points.iter().zip(&want) {
            assert!((f - w).norm() < 1e-9);
        }
        matrix_close(
            &r.frame_from_pixel,
            [[0.5, 0.0, -128.0], [0.0, 0.5, -128.0], [0.0, 0.0, 40.0]],
            1e-9,
        );
        assert!((r.frame_point(302.0, 194.0) - Vector3::new(23.0, -31.0, 40.0)).norm() < 1e-9);
        assert!(r.consistent && r.rod_residual_mm < 1e-9);
    }

    #[test]
    fn tv_nloc_2_a_tilted_slice() {
        let dots = [
            NDots {
                rod1: v2(53.760545, 134.820691),
                diagonal: v2(54.842394, 223.671153),
                rod3: v2(56.711520, 377.179309),
            },
            NDots {
                rod1: v2(458.239455, 377.179309),
                diagonal: v2(456.683175, 249.364679),
                rod3: v2(455.288480, 134.820691),
            },
            NDots {
                rod1: v2(138.492595, 498.358617),
                diagonal: v2(285.196982, 498.358617),
                rod3: v2(379.409356, 498.358617),
            },
        ];
        let r = register_slice(&leksell_box(), &dots, (0.5, 0.5), 0.5).unwrap();
        for (s, w) in r.ratios.iter().zip([0.366607, 0.527378, 0.608942]) {
            assert!((s - w).abs() < 2e-6, "{s} vs {w}");
        }
        let want = [
            Vector3::new(-100.0, -16.007113, 43.992887),
            Vector3::new(100.0, -3.285373, 63.285373),
            Vector3::new(13.073066, 120.0, 73.073066),
        ];
        for (f, w) in r.diagonal_points.iter().zip(&want) {
            assert!((f - w).norm() < 1e-4, "{f} vs {w}");
        }
        matrix_close(
            &r.frame_from_pixel,
            [
                [0.498097, -0.006065, -125.960315],
                [0.0, 0.495134, -126.754313],
                [0.043578, 0.069322, 26.097696],
            ],
            1e-5,
        );
        assert!(
            (r.frame_point(302.0, 194.0) - Vector3::new(23.288500, -30.698310, 52.706633)).norm()
                < 1e-4
        );
        // The exact plane: every diagonal point is on it (spec: to 1e-9 with exact dots).
        let e = rot_y((-5.0f64).to_radians()) * rot_x(8.0f64.to_radians());
        let normal = e.column(2).into_owned();
        for f in &r.diagonal_points {
            assert!(((f - Vector3::new(0.0, 0.0, 55.0)).dot(&normal)).abs() < 1e-4);
        }
        assert!(r.consistent, "{}", r.rod_residual_mm);
    }

    /// Renders the localizer's rods (radius 1.5 mm, +3000 HU on 0 HU) in a slice through
    /// `origin` with in-plane axes `e1`, `e2` (0.5 mm pixels, 512², (256, 256) at the
    /// origin), 1 mm thick, supersampled.
    fn render_slice(origin: Vector3<f64>, rot: &Matrix3<f64>) -> Vec<f32> {
        let (e1, e2, n) = (
            rot.column(0).into_owned(),
            rot.column(1).into_owned(),
            rot.column(2).into_owned(),
        );
        let mut rods: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
        for l in leksell_box() {
            let a = |p: Vector2<f64>, z: f64| Vector3::new(p.x, p.y, z);
            rods.push((a(l.rod1, l.z0), a(l.rod1, l.z0 + l.length)));
            rods.push((a(l.rod3, l.z0), a(l.rod3, l.z0 + l.length)));
            rods.push((a(l.rod1, l.z0), a(l.rod3, l.z0 + l.length)));
        }
        let dist = |p: &Vector3<f64>, (a, b): &(Vector3<f64>, Vector3<f64>)| {
            let d = b - a;
            let t = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            (p - (a + d * t)).norm()
        };
        let mut img = vec![0.0f32; 512 * 512];
        for v in 0..512usize {
            for u in 0..512usize {
                // Only pixels near a rod need the supersampling.
                let centre =
                    origin + e1 * ((u as f64 - 256.0) * 0.5) + e2 * ((v as f64 - 256.0) * 0.5);
                if rods.iter().all(|r| dist(&centre, r) > 3.0) {
                    continue;
                }
                let mut hits = 0;
                for a in 0..4 {
                    for b in 0..4 {
                        for c in 0..3 {
                            let p = centre
                                + e1 * ((a as f64 - 1.5) * 0.125)
                                + e2 * ((b as f64 - 1.5) * 0.125)
                                + n * ((c as f64 - 1.0) / 3.0);
                            if rods.iter().any(|r| dist(&p, r) <= 1.5) {
                                hits += 1;
                            }
                        }
                    }
                }
                img[u + 512 * v] = 3000.0 * hits as f32 / 48.0;
            }
        }
        img
    }

    fn prior_faces() -> Vec<(Vector2<f64>, Vector2<f64>)> {
        leksell_box()
            .iter()
            .map(|l| {
                (
                    l.rod1 * 2.0 + v2(256.0, 256.0),
                    l.rod3 * 2.0 + v2(256.0, 256.0),
                )
            })
            .collect()
    }

    #[test]
    fn tv_nloc_3_rendered_tilted_slices_found_grouped_and_registered() {
        let mut rng = crate::rng::rng_for(3, "tv_nloc_3");
        let mut sq = Vec::new();
        for _ in 0..6 {
            let rot = rot_y(rng.random_range(-10.0f64..10.0).to_radians())
                * rot_x(rng.random_range(-10.0f64..10.0).to_radians());
            let origin = Vector3::new(0.0, 0.0, rng.random_range(35.0..85.0));
            let img = render_slice(origin, &rot);
            let dots = find_dots(&img, 512, 500.0, 4);
            assert_eq!(dots.len(), 9, "nine dots");
            let triples = group_dots(&dots, &prior_faces(), 40.0).expect("grouped");
            let r = register_slice(&leksell_box(), &triples, (0.5, 0.5), 0.5).unwrap();
            assert!(r.consistent, "rod residual {} mm", r.rod_residual_mm);
            // Targets inside the head: pixels within 80 mm of the centre.
            for _ in 0..20 {
                let (u, v) = (rng.random_range(96.0..416.0), rng.random_range(96.0..416.0));
                let truth = origin
                    + rot.column(0) * ((u - 256.0) * 0.5)
                    + rot.column(1) * ((v - 256.0) * 0.5);
                sq.push((r.frame_point(u, v) - truth).norm_squared());
            }
            // The swapped rod1/rod3 prior is caught by the parallel-rod check.
            let swapped: Vec<NDots> = triples
                .iter()
                .map(|t| NDots {
                    rod1: t.rod3,
                    diagonal: t.diagonal,
                    rod3: t.rod1,
                })
                .collect();
            let bad = register_slice(&leksell_box(), &swapped, (0.5, 0.5), 0.5).unwrap();
            assert!(
                !bad.consistent,
                "swapped prior: residual {} mm",
                bad.rod_residual_mm
            );
        }
        let rms = (sq.iter().sum::<f64>() / sq.len() as f64).sqrt();
        eprintln!(
            "TV-NLOC-3: target RMS {rms:.4} mm over {} targets",
            sq.len()
        );
        assert!(rms < 0.5, "{rms}");
    }

    #[test]
    fn tv_frame_1_the_needle_tip_of_ex_1_1_and_its_round_trip() {
        use crate::kinematics::arc::StereotaxicFrame;
        let f = StereotaxicFrame { radius: 100.0 };
        let t0 = Vector3::zeros();
        let table = [
            ((-90.0, 0.0), (100.0, 0.0, 0.0)),
            ((-90.0, 90.0), (0.0, 100.0, 0.0)),
            ((-90.0, 180.0), (-100.0, 0.0, 0.0)),
            ((0.0, 0.0), (100.0, 0.0, 0.0)),
            ((0.0, 90.0), (0.0, 0.0, 100.0)),
            ((0.0, 180.0), (-100.0, 0.0, 0.0)),
            ((90.0, 0.0), (100.0, 0.0, 0.0)),
            ((90.0, 90.0), (0.0, -100.0, 0.0)),
            ((90.0, 180.0), (-100.0, 0.0, 0.0)),
        ];
        for ((t4, t5), p) in table {
            let tip = f.tip(&t0, f64::to_radians(t4), f64::to_radians(t5));
            assert!(
                (tip - Vector3::new(p.0, p.1, p.2)).norm() < 1e-9,
                "({t4}, {t5})"
            );
        }
        let mut rng = crate::rng::rng_for(1, "tv_frame_1");
        for _ in 0..1000 {
            let d = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let Some(d) = d.try_normalize(1e-6) else {
                continue;
            };
            let p = d * 100.0;
            let (t4, t5) = f.ik(&t0, &p, 0.0).unwrap();
            assert!((f.tip(&t0, t4, t5) - p).norm() < 1e-9);
        }
    }

    #[test]
    fn bad_slices_are_errors() {
        let l = leksell_box();
        let d = NDots {
            rod1: v2(0.0, 0.0),
            diagonal: v2(1.0, 0.0),
            rod3: v2(2.0, 0.0),
        };
        assert!(matches!(
            register_slice(&l, &[d, d], (0.5, 0.5), 0.5),
            Err(NLocalizerError::Count { .. })
        ));
        let bent = NDots {
            rod1: v2(0.0, 0.0),
            diagonal: v2(1.0, 5.0),
            rod3: v2(2.0, 0.0),
        };
        assert!(matches!(
            register_slice(&l, &[bent, d, d], (0.5, 0.5), 0.5),
            Err(NLocalizerError::NotCollinear { index: 0, .. })
        ));
        assert!(matches!(
            register_slice(&l, &[d, d, d], (0.5, 0.5), 0.5),
            Err(NLocalizerError::Degenerate)
        ));
        let nan = NDots {
            rod1: v2(f64::NAN, 0.0),
            ..d
        };
        assert!(register_slice(&l, &[nan, d, d], (0.5, 0.5), 0.5).is_err());
        assert!(register_slice(&l, &[d, d, d], (0.0, 0.5), 0.5).is_err());
        assert!(find_dots(&[1.0; 7], 2, 0.5, 1).is_empty());
        assert!(group_dots(&[], &prior_faces(), 10.0).is_none());
    }
}
