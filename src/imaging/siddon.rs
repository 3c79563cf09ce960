//! Line integrals through a voxel volume (book Ex. 1.3, §5.1; spec registration.md §2.3):
//! `L = Σ_v μ_v ℓ_v` along the segment from p1 to p2, with ℓ_v the exact length of the
//! segment inside voxel v (Siddon's algorithm). The planes are crossed in order by the
//! incremental form (Jacobs et al.): the next crossing of each axis is one step of α away,
//! so no α list is sorted, and the voxel of each segment is the one its midpoint lies in
//! (the spec's floor rule; a ray lying in a boundary plane belongs to the voxel above it).
//! The ray is carried into index space, where voxels are unit cubes: the parameter α of a
//! point is the same in both spaces under any affine map, so any voxel-to-world affine
//! (flips, shears) is exact, and lengths are taken in the world.
//!
//! A fixed-step ray marcher ([`marched_line_integral`]) is the straightforward baseline the
//! benchmark compares with.

use nalgebra::Point3;

use super::volume::Volume;

/// The line integral of `mu` (per mm) from `p1` to `p2` (world mm): Siddon's exact sum.
/// 0 for a segment that misses the volume; non-finite input gives NaN.
///
/// The walk goes slab by slab along the axis the ray runs most along (in index space): a
/// slab is one voxel thick along that axis, and the ray crosses at most one plane of each
/// other axis inside it, so the common case is one segment per slab with no choice to make.
pub fn line_integral(mu: &Volume<f32>, p1: &Point3<f64>, p2: &Point3<f64>) -> f64 {
    let [nx, ny, nz] = mu.dims();
    line_integral_within(mu, &[0..nx, 0..ny, 0..nz], p1, p2)
}

/// The voxel index box (per axis, a range) outside which `mu` is 0; None when it is 0
/// everywhere. Rays clipped to it skip the empty space around a body.
pub fn occupied(mu: &Volume<f32>) -> Option<[std::ops::Range<usize>; 3]> {
    let [nx, ny, _] = mu.dims();
    let mut lo = [usize::MAX; 3];
    let mut hi = [0usize; 3];
    for (n, &v) in mu.data().iter().enumerate() {
        if v != 0.0 {
            let idx = [n % nx, (n / nx) % ny, n / (nx * ny)];
            for a in 0..3 {
                lo[a] = lo[a].min(idx[a]);
                hi[a] = hi[a].max(idx[a] + 1);
            }
        }
    }
    (lo[0] < hi[0]).then(|| [lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]])
}

/// [`line_integral`] with `mu` known to be 0 outside the index box `within` (see
/// [`occupied`]): the walk covers only the box. A box beyond the volume is cut to it.
pub fn line_integral_within(
    mu: &Volume<f32>,
    within: &[std::ops::Range<usize>; 3],
    p1: &Point3<f64>,
    p2: &Point3<f64>,
) -> f64 {
    let length = (p2 - p1).norm();
    if !length.is_finite() {
        return f64::NAN;
    }
    if length == 0.0 {
        return 0.0;
    }
    let Some(Clip {
        q1,
        d,
        a_min,
        a_max,
    }) = clip(mu, within, p1, p2)
    else {
        return 0.0;
    };
    let dims = mu.dims();
    let (lo, hi) = bounds(mu, within);
    let unit = [1i64, dims[0] as i64, dims[0] as i64 * dims[1] as i64];
    // Per axis: the α of the next plane, the α between planes, the index stride of a
    // crossing, and the planes left before the volume's face.
    let mut next = [f64::INFINITY; 3];
    let mut step = [0.0f64; 3];
    let mut stride = [0i64; 3];
    let mut left = [i64::MAX; 3];
    let mut lin = 0i64;
    for a in 0..3 {
        // The voxel of the first segment: the one its start lies in, entered in the
        // direction of travel.
        let x = q1[a] + a_min * d[a];
        let mut i = x.floor();
        if d[a] < 0.0 && x == i {
            i -= 1.0;
        }
        let i = (i as i64).clamp(lo[a] as i64, hi[a] as i64 - 1);
        lin += i * unit[a];
        if d[a] > 0.0 {
            stride[a] = unit[a];
            step[a] = 1.0 / d[a];
            next[a] = (i as f64 + 1.0 - q1[a]) / d[a];
            left[a] = hi[a] as i64 - 1 - i;
        } else if d[a] < 0.0 {
            stride[a] = -unit[a];
            step[a] = -1.0 / d[a];
            next[a] = (i as f64 - q1[a]) / d[a];
            left[a] = i - lo[a] as i64;
        }
    }
    // The slab axis s and the two others.
    let s = if d[0].abs() >= d[1].abs() && d[0].abs() >= d[2].abs() {
        0
    } else if d[1].abs() >= d[2].abs() {
        1
    } else {
        2
    };
    let (o1, o2) = ((s + 1) % 3, (s + 2) % 3);
    let data = mu.data();
    let value = |lin: i64| data.get(lin as usize).copied().unwrap_or(0.0) as f64;
    let (mut n1, mut n2, mut ns) = (next[o1], next[o2], next[s]);
    let (mut left1, mut left2, mut left_s) = (left[o1], left[o2], left[s]);
    let mut alpha = a_min;
    let mut sum = 0.0f64;
    // Each slab or crossing moves one plane on: the walk is bounded.
    let mut budget = dims[0] + dims[1] + dims[2] + 3;
    'walk: loop {
        let end = ns.min(a_max);
        // The other axes' crossings inside this slab, in order (rare for a ray close to
        // the slab axis, at most one each).
        while n1 < end || n2 < end {
            let (first, cross) = if n1 <= n2 { (1, n1) } else { (2, n2) };
            sum += value(lin) * (cross - alpha);
            alpha = cross;
            budget = budget.saturating_sub(1);
            if first == 1 {
                left1 -= 1;
                if left1 < 0 {
                    break 'walk;
                }
                lin += stride[o1];
                n1 += step[o1];
            } else {
                left2 -= 1;
                if left2 < 0 {
                    break 'walk;
                }
                lin += stride[o2];
                n2 += step[o2];
            }
            if budget == 0 {
                break 'walk;
            }
        }
        sum += value(lin) * (end - alpha);
        alpha = end;
        left_s -= 1;
        budget = budget.saturating_sub(1);
        if ns >= a_max || left_s < 0 || budget == 0 {
            break;
        }
        lin += stride[s];
        ns += step[s];
    }
    sum * length
}

/// The segment in index space (voxel faces on whole numbers: voxel i spans [i, i + 1)) and
/// the range of α inside the volume; None when it misses.
struct Clip {
    q1: Point3<f64>,
    d: nalgebra::Vector3<f64>,
    a_min: f64,
    a_max: f64,
}

/// The index box `within` cut to the volume, as (lo, hi) with hi exclusive.
fn bounds(mu: &Volume<f32>, within: &[std::ops::Range<usize>; 3]) -> ([usize; 3], [usize; 3]) {
    let dims = mu.dims();
    let hi = [0, 1, 2].map(|a| within[a].end.min(dims[a]));
    let lo = [0, 1, 2].map(|a| within[a].start.min(hi[a]));
    (lo, hi)
}

fn clip(
    mu: &Volume<f32>,
    within: &[std::ops::Range<usize>; 3],
    p1: &Point3<f64>,
    p2: &Point3<f64>,
) -> Option<Clip> {
    let shift = nalgebra::Vector3::repeat(0.5);
    let q1 = mu.index_of(p1) + shift;
    let d = mu.index_of(p2) + shift - q1;
    let (lo, hi) = bounds(mu, within);
    let (mut a_min, mut a_max) = (0.0f64, 1.0f64);
    for a in 0..3 {
        let (l, n) = (lo[a] as f64, hi[a] as f64);
        if !(n > l) {
            return None;
        }
        if d[a] != 0.0 {
            let (t0, t1) = ((l - q1[a]) / d[a], (n - q1[a]) / d[a]);
            a_min = a_min.max(t0.min(t1));
            a_max = a_max.min(t0.max(t1));
        } else if !(q1[a] >= l && q1[a] < n) {
            // Parallel to this axis's planes and outside their slab (the far face belongs
            // to no voxel).
            return None;
        }
    }
    (a_max > a_min).then_some(Clip {
        q1,
        d,
        a_min,
        a_max,
    })
}

/// The baseline: `L ≈ Σ μ(p1 + (s + ½)h·u) h` at fixed steps of `step_mm` along the segment,
/// each sample the nearest voxel's value.
pub fn marched_line_integral(
    mu: &Volume<f32>,
    p1: &Point3<f64>,
    p2: &Point3<f64>,
    step_mm: f64,
) -> f64 {
    let length = (p2 - p1).norm();
    if !(length.is_finite() && step_mm > 0.0) {
        return f64::NAN;
    }
    // Only the part inside the volume is marched (as any marcher would).
    let [nx, ny, nz] = mu.dims();
    let Some(c) = clip(mu, &[0..nx, 0..ny, 0..nz], p1, p2) else {
        return 0.0;
    };
    let inside = length * (c.a_max - c.a_min);
    let start = p1 + (p2 - p1) * c.a_min;
    let steps = (inside / step_mm).ceil().max(1.0) as usize;
    let h = inside / steps as f64;
    let u = (p2 - p1) / length;
    (0..steps)
        .map(|s| {
            mu.at_world(&(start + u * ((s as f64 + 0.5) * h)))
                .map_or(0.0, |v| v as f64)
        })
        .sum::<f64>()
        * h
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    /// 10 × 10 × 10 voxels of 1 mm, the corner at the origin (voxel centres at 0.5 … 9.5).
    fn unit_cube(value: f32) -> Volume<f32> {
        Volume::filled(
            [10, 10, 10],
            Vector3::repeat(1.0),
            Isometry3::translation(0.5, 0.5, 0.5),
            value,
        )
        .unwrap()
    }

    fn l(v: &Volume<f32>, a: [f64; 3], b: [f64; 3]) -> f64 {
        line_integral(v, &Point3::from(a), &Point3::from(b))
    }

    #[test]
    fn tv_drr_1a_an_axis_ray_through_the_cube() {
        assert!((l(&unit_cube(1.0), [-5.0, 5.5, 5.5], [15.0, 5.5, 5.5]) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn tv_drr_1b_the_diagonal() {
        let got = l(&unit_cube(1.0), [-1.0, -1.0, -1.0], [11.0, 11.0, 11.0]);
        assert!((got - 10.0 * 3f64.sqrt()).abs() < 1e-9, "{got}");
    }

    #[test]
    fn tv_drr_1c_a_miss() {
        assert_eq!(
            l(&unit_cube(1.0), [-5.0, 20.0, 5.0], [15.0, 20.0, 5.0]),
            0.0
        );
    }

    #[test]
    fn tv_drr_1d_a_ray_in_a_boundary_plane_belongs_to_the_voxel_above() {
        let mut v = unit_cube(1.0);
        assert!((l(&v, [-5.0, 5.0, 5.5], [15.0, 5.0, 5.5]) - 10.0).abs() < 1e-12);
        // Marking row j = 5 shows which voxels the ray was assigned to.
        for i in 0..10 {
            v.set(i, 5, 5, 3.0);
        }
        assert!((l(&v, [-5.0, 5.0, 5.5], [15.0, 5.0, 5.5]) - 30.0).abs() < 1e-12);
        // The far face of the volume belongs to no voxel.
        assert_eq!(l(&v, [-5.0, 10.0, 5.5], [15.0, 10.0, 5.5]), 0.0);
    }

    #[test]
    fn tv_drr_1e_a_ray_starting_inside() {
        assert!((l(&unit_cube(1.0), [5.5, 5.5, 5.5], [20.0, 5.5, 5.5]) - 4.5).abs() < 1e-12);
        // Backwards gives the same.
        assert!((l(&unit_cube(1.0), [20.0, 5.5, 5.5], [5.5, 5.5, 5.5]) - 4.5).abs() < 1e-12);
    }

    #[test]
    fn siddon_sums_each_voxel_by_its_exact_length_on_random_rays() {
        use rand::{RngExt, SeedableRng};
        // A volume whose voxel values are their index: the exact integral of an oblique ray
        // is checked against fine midpoint sampling.
        let pose = Isometry3::new(Vector3::new(1.0, 2.0, -3.0), Vector3::new(0.3, -0.2, 0.5));
        let mut v = Volume::filled([7, 9, 5], Vector3::new(1.5, 0.7, 2.0), pose, 0.0f32).unwrap();
        for k in 0..5 {
            for j in 0..9 {
                for i in 0..7 {
                    v.set(i, j, k, (i + 7 * (j + 9 * k)) as f32 % 13.0);
                }
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let centre = v.centre_mm();
        for _ in 0..50 {
            let r = |rng: &mut rand_chacha::ChaCha8Rng| {
                centre
                    + Vector3::new(
                        rng.random_range(-15.0..15.0),
                        rng.random_range(-15.0..15.0),
                        rng.random_range(-15.0..15.0),
                    )
            };
            let (a, b) = (r(&mut rng), r(&mut rng));
            let exact = line_integral(&v, &a, &b);
            let fine = marched_line_integral(&v, &a, &b, 1e-4);
            // The marcher misplaces each voxel boundary by at most one step (1e-4 mm) and
            // the values jump by at most 12 there; a ray crosses at most 7 + 9 + 5 + 3
            // boundaries: |error| ≤ 24 · 12 · 1e-4 ≈ 0.03, and half that on average. The
            // bound is that error, not a share of the integral.
            assert!(
                (exact - fine).abs() < 24.0 * 12.0 * 1e-4,
                "{exact} vs {fine}"
            );
        }
        // Clipped to the box of its non-zero voxels, every ray gives the same integral.
        let mut sparse = v.clone();
        for (n, x) in sparse.data_mut().iter_mut().enumerate() {
            let (i, j, k) = (n % 7, (n / 7) % 9, n / 63);
            if !(2..5).contains(&i) || !(1..7).contains(&j) || k == 0 {
                *x = 0.0;
            }
        }
        let within = occupied(&sparse).unwrap();
        assert_eq!(within, [2..5, 1..7, 1..5]);
        for _ in 0..50 {
            let r = |rng: &mut rand_chacha::ChaCha8Rng| {
                centre
                    + Vector3::new(
                        rng.random_range(-15.0..15.0),
                        rng.random_range(-15.0..15.0),
                        rng.random_range(-15.0..15.0),
                    )
            };
            let (a, b) = (r(&mut rng), r(&mut rng));
            let full = line_integral(&sparse, &a, &b);
            let boxed = line_integral_within(&sparse, &within, &a, &b);
            assert!(
                (full - boxed).abs() < 1e-9 * (1.0 + full.abs()),
                "{full} vs {boxed}"
            );
        }
        let mut empty = v.clone();
        empty.data_mut().iter_mut().for_each(|x| *x = 0.0);
        assert!(occupied(&empty).is_none());
        // Bad input: NaN, a point at infinity; a zero-length segment.
        let nan = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(line_integral(&v, &nan, &centre).is_nan());
        assert!(line_integral(&v, &Point3::new(f64::INFINITY, 0.0, 0.0), &centre).is_nan());
        assert_eq!(line_integral(&v, &centre, &centre), 0.0);
    }
}
