//! The plan's regions (spec planning §2.2: synthetic phantoms define regions analytically):
//! each structure of the anatomy as its solid, posed where the planning CT sees it, and its
//! points on a grid anchored at the target's centre (so every region's points fall on one
//! lattice). The healthy shell is the ring of grid points at a distance from the target.
//! World millimetres throughout, as the planning grid is.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use crate::imaging::phantom::Solid;
use crate::sim::shape::Shape;
use crate::sources::patient::PatientModel;
use crate::sources::patient_ct::solid_of;

/// Half the extent (mm) of a shape's box in its own frame.
pub fn half_extent_mm(shape: &Shape) -> Vector3<f64> {
    solid_of(shape, 0.0).map_or_else(Vector3::zeros, |s| s.half_extent())
}

/// One structure as a region.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// Its solid.
    pub solid: Solid,
    /// `world_from_solid` (mm).
    pub world_from_solid: Isometry3<f64>,
}

impl Region {
    /// Structure `i` of `patient` at time `t` (None for a point or a vanishing shape).
    pub fn of(patient: &PatientModel, i: usize, t: f64) -> Option<Region> {
        let solid = solid_of(patient.structures[i].shape.as_ref()?, 0.0)?;
        Some(Region {
            solid,
            world_from_solid: crate::math::isometry_mm(&patient.world_from_structure(i, t)),
        })
    }

    /// Whether world point `p` (mm) is inside.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.solid
            .contains(&(self.world_from_solid.inverse_transform_point(p)).coords)
    }

    /// The world box (mm) around it.
    pub fn world_box(&self) -> (Point3<f64>, Point3<f64>) {
        let e = self.solid.half_extent();
        let r = self.world_from_solid.rotation.to_rotation_matrix();
        let half = r.matrix().abs() * e;
        let c = Point3::from(self.world_from_solid.translation.vector);
        (c - half, c + half)
    }

    /// Its points on the lattice `anchor + h·(i, j, k)`, in lattice order.
    pub fn points(&self, anchor: &Point3<f64>, h: f64) -> Vec<Point3<f64>> {
        let (lo, hi) = self.world_box();
        lattice_points(anchor, h, &lo, &hi, |p| self.contains(p))
    }

    /// Where the segment `from → to` first enters it, as a distance from `from` (mm); 0 when
    /// `from` is inside, None when the segment misses it. Exact for boxes and balls, else
    /// found by 0.5-mm steps refined by bisection.
    pub fn entry(&self, from: &Point3<f64>, to: &Point3<f64>) -> Option<f64> {
        let a = self.world_from_solid.inverse_transform_point(from).coords;
        let b = self.world_from_solid.inverse_transform_point(to).coords;
        let len = (b - a).norm();
        if !(len > 0.0 && len.is_finite()) {
            return self.solid.contains(&a).then_some(0.0);
        }
        let d = (b - a) / len;
        match self.solid {
            Solid::Box(h) => {
                let (mut t0, mut t1) = (0.0f64, len);
                for k in 0..3 {
                    if d[k].abs() < 1e-15 {
                        if a[k].abs() > h[k] {
                            return None;
                        }
                        continue;
                    }
                    let (u, v) = ((-h[k] - a[k]) / d[k], (h[k] - a[k]) / d[k]);
                    t0 = t0.max(u.min(v));
                    t1 = t1.min(u.max(v));
                }
                (t0 <= t1).then_some(t0)
            }
            Solid::Ellipsoid(r) if (r.x - r.y).abs() < 1e-12 && (r.x - r.z).abs() < 1e-12 => {
                let (bq, cq) = (a.dot(&d), a.norm_squared() - r.x * r.x);
                if cq <= 0.0 {
                    return Some(0.0);
                }
                let disc = bq * bq - cq;
                let t = -bq - disc.max(0.0).sqrt();
                (disc >= 0.0 && t >= 0.0 && t <= len).then_some(t)
            }
            _ => {
                if self.solid.contains(&a) {
                    return Some(0.0);
                }
                let step = 0.5;
                let n = (len / step).ceil() as usize;
                let mut prev = 0.0;
                for k in 1..=n.min(1_000_000) {
                    let t = (k as f64 * step).min(len);
                    if self.solid.contains(&(a + d * t)) {
                        let (mut lo, mut hi) = (prev, t);
                        for _ in 0..30 {
                            let m = 0.5 * (lo + hi);
                            if self.solid.contains(&(a + d * m)) {
                                hi = m;
                            } else {
                                lo = m;
                            }
                        }
                        return Some(hi);
                    }
                    prev = t;
                }
                None
            }
        }
    }
}

/// The lattice points `anchor + h·(i, j, k)` inside the box `[lo, hi]` for which `keep`
/// holds, in lattice order (x slowest). Parallel over x, collected in order.
pub fn lattice_points(
    anchor: &Point3<f64>,
    h: f64,
    lo: &Point3<f64>,
    hi: &Point3<f64>,
    keep: impl Fn(&Point3<f64>) -> bool + Sync,
) -> Vec<Point3<f64>> {
    if !(h > 0.0) {
        return Vec::new();
    }
    let range = |k: usize| {
        let a = ((lo[k] - anchor[k]) / h).floor() as i64;
        let b = ((hi[k] - anchor[k]) / h).ceil() as i64;
        a..=b
    };
    let (ry, rz) = (range(1), range(2));
    let xs: Vec<i64> = range(0).collect();
    xs.par_iter()
        .map(|&i| {
            let mut out = Vec::new();
            for j in ry.clone() {
                for k in rz.clone() {
                    let p = anchor + Vector3::new(i as f64, j as f64, k as f64) * h;
                    if keep(&p) {
                        out.push(p);
                    }
                }
            }
            out
        })
        .flatten()
        .collect()
}

/// The ring of lattice points outside `target` whose distance from it is in
/// `[gap, gap + width]` (mm), the distance measured to the nearest of `target_points` less
/// half a grid step (their cells' faces).
pub fn shell_points(
    target: &Region,
    target_points: &[Point3<f64>],
    anchor: &Point3<f64>,
    h: f64,
    gap: f64,
    width: f64,
) -> Vec<Point3<f64>> {
    // The target's boundary points are the only ones that can be nearest to a point outside.
    let inside: std::collections::HashSet<[i64; 3]> =
        target_points.iter().map(|p| cell(anchor, h, p)).collect();
    let boundary: Vec<Point3<f64>> = target_points
        .iter()
        .filter(|p| {
            let c = cell(anchor, h, p);
            [
                [1, 0, 0],
                [-1, 0, 0],
                [0, 1, 0],
                [0, -1, 0],
                [0, 0, 1],
                [0, 0, -1],
            ]
            .iter()
            .any(|d| !inside.contains(&[c[0] + d[0], c[1] + d[1], c[2] + d[2]]))
        })
        .copied()
        .collect();
    let (lo, hi) = target.world_box();
    let grow = Vector3::repeat(gap + width + h);
    lattice_points(anchor, h, &(lo - grow), &(hi + grow), |p| {
        if target.contains(p) {
            return false;
        }
        let d = boundary
            .iter()
            .map(|q| (p - q).norm_squared())
            .fold(f64::INFINITY, f64::min)
            .sqrt()
            - 0.5 * h;
        d >= gap && d <= gap + width
    })
}

/// The lattice cell of `p`.
fn cell(anchor: &Point3<f64>, h: f64, p: &Point3<f64>) -> [i64; 3] {
    let v = (p - anchor) / h;
    [v.x.round() as i64, v.y.round() as i64, v.z.round() as i64]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ball's points, its entry along a ray, and a box's, against the closed forms.
    #[test]
    fn a_ball_and_a_box_give_their_points_and_entries() {
        let ball = Region {
            solid: Solid::sphere(10.0),
            world_from_solid: Isometry3::translation(5.0, 0.0, 0.0),
        };
        let pts = ball.points(&Point3::new(5.0, 0.0, 0.0), 1.0);
        // 4/3 π 10³ = 4189 mm³ at 1 mm³ per point.
        assert!((pts.len() as f64 - 4188.8).abs() < 60.0, "{}", pts.len());
        let e = ball
            .entry(&Point3::new(5.0, 0.0, 50.0), &Point3::new(5.0, 0.0, 0.0))
            .unwrap();
        assert!((e - 40.0).abs() < 1e-9, "{e}");
        let slab = Region {
            solid: Solid::Box(Vector3::new(10.0, 10.0, 5.0)),
            world_from_solid: Isometry3::identity(),
        };
        let e = slab
            .entry(&Point3::new(0.0, 0.0, 25.0), &Point3::new(0.0, 0.0, -25.0))
            .unwrap();
        assert!((e - 20.0).abs() < 1e-9, "{e}");
        assert_eq!(
            slab.entry(
                &Point3::new(20.0, 0.0, 25.0),
                &Point3::new(20.0, 0.0, -25.0)
            ),
            None
        );
        let capsule = Region {
            solid: Solid::Capsule {
                radius: 5.0,
                half_length: 10.0,
            },
            world_from_solid: Isometry3::identity(),
        };
        let e = capsule
            .entry(&Point3::new(0.0, 30.0, 0.0), &Point3::new(0.0, -30.0, 0.0))
            .unwrap();
        assert!((e - 25.0).abs() < 1e-6, "{e}");
        let shell = shell_points(&ball, &pts, &Point3::new(5.0, 0.0, 0.0), 1.0, 3.0, 3.0);
        for p in &shell {
            let r = (p - Point3::new(5.0, 0.0, 0.0)).norm();
            assert!(r > 12.0 && r < 17.0, "{r}");
        }
        assert!(shell.len() > 3000, "{}", shell.len());
    }
}
