//! A removable bone (control mode 4; spec planning-replication-control.md §4.6 (d)): voxels
//! on a grid in bone coordinates, each bone or not and removed or not. A running bur removes
//! the bone voxels whose centres lie in its sphere; the cut is then scored against the plan:
//! Dice of removed against planned, and the voxels removed outside the plan with how far
//! outside. Lengths in the caller's unit.

use nalgebra::{Point3, Vector3};

const BONE: u8 = 1;
const REMOVED: u8 = 2;

/// The voxels of a removable bone.
#[derive(Clone, PartialEq)]
pub struct BoneVoxels {
    origin: Point3<f64>,
    spacing: f64,
    dims: [usize; 3],
    flags: Vec<u8>,
    removed: usize,
}

/// The flags as their hash (a bone has millions): enough for the run's digest, which is
/// taken over the state's `Debug` form.
impl std::fmt::Debug for BoneVoxels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoneVoxels")
            .field("origin", &self.origin)
            .field("spacing", &self.spacing)
            .field("dims", &self.dims)
            .field("flags_fnv1a", &crate::math::fnv1a64(&self.flags))
            .field("removed", &self.removed)
            .finish()
    }
}

/// How a cut compares with its plan.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct CutScore {
    /// Bone voxels removed.
    pub removed: usize,
    /// Bone voxels the plan removes.
    pub planned: usize,
    /// Removed and planned.
    pub overlap: usize,
    /// `2 |R ∩ P| / (|R| + |P|)` (1 when both are empty).
    pub dice: f64,
    /// Removed voxels whose centre is farther than the tolerance outside the plan.
    pub outside: usize,
    /// The largest distance outside the plan of a removed voxel's centre (0 if none).
    pub max_outside: f64,
}

/// Errors of building a bone.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BoneError {
    /// Grid sizes out of range.
    #[error("bone grid: {0}")]
    Grid(String),
}

impl BoneVoxels {
    /// A grid of `dims` voxels of size `spacing` from `origin` (the centre of voxel 0), with
    /// bone where `is_bone(centre)`.
    pub fn new(
        origin: Point3<f64>,
        spacing: f64,
        dims: [usize; 3],
        is_bone: impl Fn(&Point3<f64>) -> bool,
    ) -> Result<Self, BoneError> {
        if !(spacing > 0.0) || !spacing.is_finite() {
            return Err(BoneError::Grid(format!(
                "spacing {spacing} must be positive"
            )));
        }
        if !origin.coords.iter().all(|v| v.is_finite()) {
            return Err(BoneError::Grid("origin must be finite".into()));
        }
        let n = dims.iter().try_fold(1usize, |a, d| a.checked_mul(*d));
        let n = match n {
            Some(n) if n > 0 && n <= 64_000_000 => n,
            _ => {
                return Err(BoneError::Grid(format!(
                    "{dims:?} voxels: between 1 and 64 million allowed"
                )));
            }
        };
        let mut flags = Vec::with_capacity(n);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let c = origin + Vector3::new(i as f64, j as f64, k as f64) * spacing;
                    flags.push(if is_bone(&c) { BONE } else { 0 });
                }
            }
        }
        Ok(Self {
            origin,
            spacing,
            dims,
            flags,
            removed: 0,
        })
    }

    /// Voxels per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Voxel size.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// Centre of voxel (0, 0, 0).
    pub fn origin(&self) -> Point3<f64> {
        self.origin
    }

    /// Centre of voxel `(i, j, k)`.
    pub fn centre(&self, i: usize, j: usize, k: usize) -> Point3<f64> {
        self.origin + Vector3::new(i as f64, j as f64, k as f64) * self.spacing
    }

    /// Bone voxels at the start (removed or not).
    pub fn bone_count(&self) -> usize {
        self.flags.iter().filter(|f| **f & BONE != 0).count()
    }

    /// Bone voxels removed so far.
    pub fn removed_count(&self) -> usize {
        self.removed
    }

    /// Whether voxel `(i, j, k)` is bone that is still there.
    pub fn is_bone_left(&self, i: usize, j: usize, k: usize) -> bool {
        self.flags[self.index(i, j, k)] == BONE
    }

    /// Whether voxel `(i, j, k)` was bone and is removed.
    pub fn is_removed(&self, i: usize, j: usize, k: usize) -> bool {
        self.flags[self.index(i, j, k)] == BONE | REMOVED
    }

    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Removes the bone voxels whose centres lie within `radius` of `centre`; calls
    /// `each(centre_of_voxel)` for every voxel newly removed and returns how many there were.
    pub fn remove_sphere(
        &mut self,
        centre: &Point3<f64>,
        radius: f64,
        each: &mut dyn FnMut(&Point3<f64>),
    ) -> usize {
        if !(radius > 0.0) || !centre.coords.iter().all(|v| v.is_finite()) {
            return 0;
        }
        let g = (centre - self.origin) / self.spacing;
        let r = radius / self.spacing;
        let span = |a: usize| -> Option<(usize, usize)> {
            let lo = (g[a] - r).ceil().max(0.0);
            let hi = (g[a] + r).floor().min(self.dims[a] as f64 - 1.0);
            (lo <= hi).then_some((lo as usize, hi as usize))
        };
        let (Some((i0, i1)), Some((j0, j1)), Some((k0, k1))) = (span(0), span(1), span(2)) else {
            return 0;
        };
        let r2 = radius * radius;
        let mut n = 0;
        for k in k0..=k1 {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let idx = self.index(i, j, k);
                    if self.flags[idx] != BONE {
                        continue;
                    }
                    let c = self.centre(i, j, k);
                    if (c - centre).norm_squared() <= r2 {
                        self.flags[idx] |= REMOVED;
                        n += 1;
                        each(&c);
                    }
                }
            }
        }
        self.removed += n;
        n
    }

    /// The removed voxels merged into boxes (body frame, mm): runs along x, runs of equal
    /// runs along y: `(centre, half extents)`. What x-rays see of the cut (a few hundred boxes
    /// for a pocket instead of tens of thousands of voxels).
    pub fn removed_boxes(&self) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let [nx, ny, nz] = self.dims;
        let mut out = Vec::new();
        for k in 0..nz {
            // Runs of each row: (i0, i1) inclusive.
            let mut rows: Vec<Vec<(usize, usize)>> = Vec::with_capacity(ny);
            for j in 0..ny {
                let mut runs = Vec::new();
                let mut i = 0;
                while i < nx {
                    if self.flags[self.index(i, j, k)] == BONE | REMOVED {
                        let start = i;
                        while i + 1 < nx && self.flags[self.index(i + 1, j, k)] == BONE | REMOVED {
                            i += 1;
                        }
                        runs.push((start, i));
                    }
                    i += 1;
                }
                rows.push(runs);
            }
            // Merge equal runs of consecutive rows.
            let mut open: Vec<((usize, usize), usize)> = Vec::new();
            for (j, runs) in rows.iter().enumerate() {
                let mut next = Vec::new();
                for r in runs {
                    match open.iter().position(|(o, _)| o == r) {
                        Some(p) => next.push(open.swap_remove(p)),
                        None => next.push((*r, j)),
                    }
                }
                for ((i0, i1), j0) in open.drain(..) {
                    out.push(self.run_box(i0, i1, j0, j - 1, k));
                }
                open = next;
            }
            for ((i0, i1), j0) in open {
                out.push(self.run_box(i0, i1, j0, ny - 1, k));
            }
        }
        out
    }

    fn run_box(
        &self,
        i0: usize,
        i1: usize,
        j0: usize,
        j1: usize,
        k: usize,
    ) -> (Point3<f64>, Vector3<f64>) {
        let a = self.centre(i0, j0, k);
        let b = self.centre(i1, j1, k);
        let h = self.spacing * 0.5;
        (
            Point3::from((a.coords + b.coords) * 0.5),
            Vector3::new((b.x - a.x) * 0.5 + h, (b.y - a.y) * 0.5 + h, h),
        )
    }

    /// Scores the cut against a plan given as its signed distance (negative inside the
    /// planned cut), counting removed voxels more than `tolerance` outside it.
    pub fn score(&self, plan_distance: impl Fn(&Point3<f64>) -> f64, tolerance: f64) -> CutScore {
        let mut s = CutScore::default();
        for k in 0..self.dims[2] {
            for j in 0..self.dims[1] {
                for i in 0..self.dims[0] {
                    let f = self.flags[self.index(i, j, k)];
                    if f & BONE == 0 {
                        continue;
                    }
                    let d = plan_distance(&self.centre(i, j, k));
                    let planned = d <= 0.0;
                    let removed = f & REMOVED != 0;
                    s.planned += planned as usize;
                    s.removed += removed as usize;
                    s.overlap += (planned && removed) as usize;
                    if removed && d > 0.0 {
                        s.max_outside = s.max_outside.max(d);
                        if d > tolerance {
                            s.outside += 1;
                        }
                    }
                }
            }
        }
        s.dice = if s.removed + s.planned == 0 {
            1.0
        } else {
            2.0 * s.overlap as f64 / (s.removed + s.planned) as f64
        };
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block() -> BoneVoxels {
        BoneVoxels::new(Point3::origin(), 0.5, [40, 40, 20], |c| c.z < 8.0).unwrap()
    }

    #[test]
    fn a_sphere_removes_the_bone_voxels_inside_it_once() {
        let mut b = block();
        let mut seen = 0;
        let n = b.remove_sphere(&Point3::new(10.0, 10.0, 8.0), 2.0, &mut |_| seen += 1);
        assert_eq!(n, seen);
        // Half a ball of radius 4 voxels below z = 8 (z < 8 is bone): about (2/3)π 4³ ≈ 134.
        assert!((100..=160).contains(&n), "{n}");
        assert_eq!(
            b.remove_sphere(&Point3::new(10.0, 10.0, 8.0), 2.0, &mut |_| {}),
            0
        );
        assert_eq!(b.removed_count(), n);
        assert!(b.is_removed(20, 20, 15));
        assert!(!b.is_bone_left(20, 20, 15));
        assert!(b.is_bone_left(0, 0, 0));
        // Outside the grid, NaN, or a zero radius removes nothing.
        assert_eq!(
            b.remove_sphere(&Point3::new(-50.0, 0.0, 0.0), 2.0, &mut |_| {}),
            0
        );
        assert_eq!(
            b.remove_sphere(&Point3::new(f64::NAN, 0.0, 0.0), 2.0, &mut |_| {}),
            0
        );
        assert_eq!(
            b.remove_sphere(&Point3::new(5.0, 5.0, 5.0), 0.0, &mut |_| {}),
            0
        );
    }

    #[test]
    fn removed_boxes_cover_the_removed_voxels_exactly() {
        let mut b = block();
        b.remove_sphere(&Point3::new(10.0, 10.0, 8.0), 3.0, &mut |_| {});
        b.remove_sphere(&Point3::new(14.0, 9.0, 7.0), 2.0, &mut |_| {});
        let boxes = b.removed_boxes();
        let volume: f64 = boxes.iter().map(|(_, h)| 8.0 * h.x * h.y * h.z).sum();
        let voxel = 0.5f64.powi(3);
        assert!((volume / voxel - b.removed_count() as f64).abs() < 1e-6);
        assert!(
            boxes.len() * 10 < b.removed_count(),
            "{} boxes",
            boxes.len()
        );
        // Every removed voxel's centre is in exactly one box.
        let d = b.dims();
        for k in 0..d[2] {
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let c = b.centre(i, j, k);
                    let inside = boxes
                        .iter()
                        .filter(|(m, h)| (c - m).iter().zip(h.iter()).all(|(x, hh)| x.abs() < *hh))
                        .count();
                    assert_eq!(inside, usize::from(b.is_removed(i, j, k)), "{i} {j} {k}");
                }
            }
        }
    }

    #[test]
    fn score_counts_dice_and_voxels_outside() {
        let mut b = block();
        // Plan: a 4 × 4 × 2 box under the surface; cut it exactly with small spheres.
        let plan = |p: &Point3<f64>| {
            let q = p - Point3::new(10.0, 10.0, 7.0);
            (q.x.abs() - 2.0).max(q.y.abs() - 2.0).max(q.z.abs() - 1.0)
        };
        for k in 0..20 {
            for j in 0..40 {
                for i in 0..40 {
                    let c = b.centre(i, j, k);
                    if plan(&c) <= 0.0 {
                        b.remove_sphere(&c, 0.01, &mut |_| {});
                    }
                }
            }
        }
        let s = b.score(plan, 0.5);
        assert_eq!(s.removed, s.planned);
        assert_eq!(s.dice, 1.0);
        assert_eq!(s.outside, 0);
        // A stray sphere 2 mm outside counts.
        b.remove_sphere(&Point3::new(15.0, 10.0, 7.0), 0.6, &mut |_| {});
        let s = b.score(plan, 0.5);
        assert!(s.outside > 0 && s.max_outside > 2.0 && s.dice < 1.0);
        assert!(BoneVoxels::new(Point3::origin(), 0.0, [2, 2, 2], |_| true).is_err());
        assert!(BoneVoxels::new(Point3::origin(), 1.0, [0, 2, 2], |_| true).is_err());
        assert!(BoneVoxels::new(Point3::origin(), 1.0, [usize::MAX, 2, 2], |_| true).is_err());
    }
}
