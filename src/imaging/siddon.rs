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
pub fn line_integral(mu: &Volume<f32>, p1: &Point3<f64>, p2: &Point3<f64>) -> f64 {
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
    }) = clip(mu, p1, p2)
    else {
        return 0.0;
    };
    let dims = mu.dims();
    // The voxel of the first segment: the one its start lies in, entered in the direction
    // of travel.
    let mut idx = [0i64; 3];
    let mut next = [f64::INFINITY; 3];
    let mut step = [f64::INFINITY; 3];
    let mut dir = [0i64; 3];
    for a in 0..3 {
        let x = q1[a] + a_min * d[a];
        let mut i = x.floor();
        if d[a] < 0.0 && x == i {
            i -= 1.0;
        }
        let i = (i as i64).clamp(0, dims[a] as i64 - 1);
        idx[a] = i;
        if d[a] > 0.0 {
            dir[a] = 1;
            step[a] = 1.0 / d[a];
            next[a] = (i as f64 + 1.0 - q1[a]) / d[a];
        } else if d[a] < 0.0 {
            dir[a] = -1;
            step[a] = -1.0 / d[a];
            next[a] = (i as f64 - q1[a]) / d[a];
        }
    }
    let data = mu.data();
    let (nx, ny) = (dims[0] as i64, dims[1] as i64);
    let mut sum = 0.0f64;
    let mut alpha = a_min;
    // At most one crossing per plane, plus the start: the loop is bounded.
    let max_steps = dims[0] + dims[1] + dims[2] + 3;
    for _ in 0..max_steps {
        let a = if next[0] <= next[1] && next[0] <= next[2] {
            0
        } else if next[1] <= next[2] {
            1
        } else {
            2
        };
        let end = next[a].min(a_max);
        if end > alpha {
            let v = data[(idx[0] + nx * (idx[1] + ny * idx[2])) as usize];
            sum += v as f64 * (end - alpha);
            alpha = end;
        }
        if alpha >= a_max {
            break;
        }
        idx[a] += dir[a];
        if idx[a] < 0 || idx[a] >= dims[a] as i64 {
            break;
        }
        next[a] += step[a];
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

fn clip(mu: &Volume<f32>, p1: &Point3<f64>, p2: &Point3<f64>) -> Option<Clip> {
    let shift = nalgebra::Vector3::repeat(0.5);
    let q1 = mu.index_of(p1) + shift;
    let d = mu.index_of(p2) + shift - q1;
    let dims = mu.dims();
    let (mut a_min, mut a_max) = (0.0f64, 1.0f64);
    for a in 0..3 {
        let n = dims[a] as f64;
        if d[a] != 0.0 {
            let (t0, t1) = ((0.0 - q1[a]) / d[a], (n - q1[a]) / d[a]);
            a_min = a_min.max(t0.min(t1));
            a_max = a_max.min(t0.max(t1));
        } else if !(q1[a] >= 0.0 && q1[a] < n) {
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
    let Some(c) = clip(mu, p1, p2) else {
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
            assert!(
                (exact - fine).abs() < 2e-2 * (1.0 + exact.abs()),
                "{exact} vs {fine}"
            );
        }
        // Bad input: NaN, a point at infinity; a zero-length segment.
        let nan = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(line_integral(&v, &nan, &centre).is_nan());
        assert!(line_integral(&v, &Point3::new(f64::INFINITY, 0.0, 0.0), &centre).is_nan());
        assert_eq!(line_integral(&v, &centre, &centre), 0.0);
    }
}
