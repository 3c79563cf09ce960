//! Voxel volumes (spec registration.md §0 "Image index conventions", §2.2): a grid of
//! N_x × N_y × N_z values (CT in Hounsfield units, labels, attenuation) with the affine that
//! carries voxel indices to world millimetres, `world_from_index`: voxel (i, j, k) has its
//! centre at `world_from_index · (i, j, k, 1)`. The affine is a rigid pose times the
//! spacing (what medrob builds) or any invertible affine (what a NIfTI sform may hold:
//! flips and shears included). Index order: i fastest, `data[i + N_x (j + N_y k)]`.

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};

/// The largest volume medrob holds (2³⁰ voxels: 4 GiB of f32), so a header's dimensions
/// can never ask for more memory than a machine has.
pub const MAX_VOXELS: usize = 1 << 30;

/// Why a volume cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum VolumeError {
    /// A dimension is 0, or the product is beyond [`MAX_VOXELS`].
    #[error("dimensions {0:?} must each be at least 1 and hold at most 2^30 voxels")]
    Dims([usize; 3]),
    /// The data's length is not the product of the dimensions.
    #[error("{got} values for dimensions {dims:?} ({want} voxels)")]
    Length {
        /// Given.
        got: usize,
        /// Product of the dimensions.
        want: usize,
        /// The dimensions.
        dims: [usize; 3],
    },
    /// The spacing or affine is not finite and invertible.
    #[error("the voxel-to-world affine is not finite and invertible: {0}")]
    Affine(String),
}

/// A voxel volume of `T`.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume<T> {
    dims: [usize; 3],
    world_from_index: Matrix4<f64>,
    index_from_world: Matrix4<f64>,
    data: Vec<T>,
}

impl<T: Copy> Volume<T> {
    /// A volume of `dims` filled with `value`, voxel spacing `spacing_mm`, its index frame
    /// posed at `world_from_volume` (the centre of voxel (0, 0, 0) at its origin, the axes
    /// along i, j, k).
    pub fn filled(
        dims: [usize; 3],
        spacing_mm: Vector3<f64>,
        world_from_volume: Isometry3<f64>,
        value: T,
    ) -> Result<Self, VolumeError> {
        let n = voxel_count(dims)?;
        let affine =
            world_from_volume.to_homogeneous() * Matrix4::new_nonuniform_scaling(&spacing_mm);
        Self::from_affine(dims, affine, vec![value; n])
    }

    /// A volume from its values (i fastest) and any invertible voxel-to-world affine.
    pub fn from_affine(
        dims: [usize; 3],
        world_from_index: Matrix4<f64>,
        data: Vec<T>,
    ) -> Result<Self, VolumeError> {
        let want = voxel_count(dims)?;
        if data.len() != want {
            return Err(VolumeError::Length {
                got: data.len(),
                want,
                dims,
            });
        }
        if !world_from_index.iter().all(|v| v.is_finite()) {
            return Err(VolumeError::Affine("a non-finite entry".into()));
        }
        let last = world_from_index.row(3);
        if last[0] != 0.0 || last[1] != 0.0 || last[2] != 0.0 || last[3] != 1.0 {
            return Err(VolumeError::Affine(
                "its last row is not (0, 0, 0, 1)".into(),
            ));
        }
        let linear = world_from_index.fixed_view::<3, 3>(0, 0).into_owned();
        let scale = linear.column_iter().map(|c| c.norm()).fold(0.0, f64::max);
        let det = linear.determinant();
        if !(scale > 0.0) || !(det.abs() > 1e-12 * scale.powi(3)) {
            return Err(VolumeError::Affine(format!(
                "its 3 × 3 part is singular (determinant {det:e})"
            )));
        }
        let index_from_world = world_from_index
            .try_inverse()
            .ok_or_else(|| VolumeError::Affine("it has no inverse".into()))?;
        Ok(Self {
            dims,
            world_from_index,
            index_from_world,
            data,
        })
    }

    /// A volume of the same grid with other values.
    pub fn map<U: Copy>(&self, f: impl Fn(T) -> U) -> Volume<U> {
        Volume {
            dims: self.dims,
            world_from_index: self.world_from_index,
            index_from_world: self.index_from_world,
            data: self.data.iter().map(|&v| f(v)).collect(),
        }
    }

    /// The value of voxel (i, j, k); None outside.
    pub fn get(&self, i: usize, j: usize, k: usize) -> Option<T> {
        let [nx, ny, nz] = self.dims;
        (i < nx && j < ny && k < nz).then(|| self.data[i + nx * (j + ny * k)])
    }

    /// Sets voxel (i, j, k) (ignored outside).
    pub fn set(&mut self, i: usize, j: usize, k: usize, v: T) {
        let [nx, ny, nz] = self.dims;
        if i < nx && j < ny && k < nz {
            self.data[i + nx * (j + ny * k)] = v;
        }
    }

    /// The same volume with its index axes reordered: new axis a is old axis `order[a]`
    /// (a permutation of 0, 1, 2). The world is unchanged; only the memory order differs,
    /// so the axis a ray mostly runs along can be made the contiguous one.
    pub fn permuted(&self, order: [usize; 3]) -> Self {
        let mut seen = [false; 3];
        for &o in &order {
            if o < 3 {
                seen[o] = true;
            }
        }
        if seen != [true; 3] || order == [0, 1, 2] {
            return self.clone();
        }
        let old = self.dims;
        let dims = order.map(|o| old[o]);
        let mut world_from_index = self.world_from_index;
        for a in 0..3 {
            world_from_index
                .column_mut(a)
                .copy_from(&self.world_from_index.column(order[a]));
        }
        let stride_old = [1, old[0], old[0] * old[1]];
        let s = order.map(|o| stride_old[o]);
        let mut data = Vec::with_capacity(self.data.len());
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                let base = j * s[1] + k * s[2];
                data.extend((0..dims[0]).map(|i| self.data[base + i * s[0]]));
            }
        }
        let index_from_world = world_from_index
            .try_inverse()
            .unwrap_or(self.index_from_world);
        Self {
            dims,
            world_from_index,
            index_from_world,
            data,
        }
    }

    /// The value at the voxel containing world point `p` (nearest voxel centre); None
    /// outside.
    pub fn at_world(&self, p: &Point3<f64>) -> Option<T> {
        let q = self.index_of(p);
        let idx = |x: f64, n: usize| {
            let r = (x + 0.5).floor();
            (r >= 0.0 && r < n as f64).then_some(r as usize)
        };
        self.get(
            idx(q.x, self.dims[0])?,
            idx(q.y, self.dims[1])?,
            idx(q.z, self.dims[2])?,
        )
    }
}

impl Volume<f32> {
    /// The least and greatest finite value, None when there is no finite value.
    pub fn finite_range(&self) -> Option<(f32, f32)> {
        let (lo, hi) = self
            .data()
            .iter()
            .filter(|x| x.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        (lo <= hi).then_some((lo, hi))
    }
}

impl<T> Volume<T> {
    /// N_x, N_y, N_z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The values, i fastest.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The values, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Voxel index → world mm (voxel centres at whole indices).
    pub fn world_from_index(&self) -> &Matrix4<f64> {
        &self.world_from_index
    }

    /// World mm → voxel index.
    pub fn index_from_world(&self) -> &Matrix4<f64> {
        &self.index_from_world
    }

    /// The spacing: the lengths of the affine's columns (mm).
    pub fn spacing_mm(&self) -> Vector3<f64> {
        let m = &self.world_from_index;
        Vector3::new(
            m.fixed_view::<3, 1>(0, 0).norm(),
            m.fixed_view::<3, 1>(0, 1).norm(),
            m.fixed_view::<3, 1>(0, 2).norm(),
        )
    }

    /// The index coordinates of world point `p`.
    pub fn index_of(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from_homogeneous(self.index_from_world * p.to_homogeneous()).unwrap_or(*p)
    }

    /// The world point of index coordinates `q`.
    pub fn world_of(&self, q: &Point3<f64>) -> Point3<f64> {
        Point3::from_homogeneous(self.world_from_index * q.to_homogeneous()).unwrap_or(*q)
    }

    /// The world position of the centre of the volume.
    pub fn centre_mm(&self) -> Point3<f64> {
        let [nx, ny, nz] = self.dims;
        self.world_of(&Point3::new(
            (nx as f64 - 1.0) / 2.0,
            (ny as f64 - 1.0) / 2.0,
            (nz as f64 - 1.0) / 2.0,
        ))
    }

    /// The same values re-posed: `world_from_index` replaced by `world_from_new_world ·
    /// world_from_index` (the volume moved rigidly in the world).
    pub fn moved(mut self, new_from_old: &Isometry3<f64>) -> Self {
        self.world_from_index = new_from_old.to_homogeneous() * self.world_from_index;
        self.index_from_world *= new_from_old.inverse().to_homogeneous();
        self
    }
}

fn voxel_count(dims: [usize; 3]) -> Result<usize, VolumeError> {
    if dims.contains(&0) {
        return Err(VolumeError::Dims(dims));
    }
    dims.iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .filter(|&n| n <= MAX_VOXELS)
        .ok_or(VolumeError::Dims(dims))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_and_world_points_round_trip_and_bad_grids_are_refused() {
        let pose = Isometry3::new(Vector3::new(10.0, -5.0, 2.0), Vector3::new(0.1, 0.2, -0.3));
        let mut v = Volume::filled([4, 5, 6], Vector3::new(0.5, 1.0, 2.0), pose, 0.0f32).unwrap();
        v.set(3, 4, 5, 7.0);
        assert_eq!(v.get(3, 4, 5), Some(7.0));
        assert_eq!(v.get(4, 0, 0), None);
        let p = v.world_of(&Point3::new(3.0, 4.0, 5.0));
        assert_eq!(v.at_world(&p), Some(7.0));
        assert!((v.index_of(&p) - Point3::new(3.0, 4.0, 5.0)).norm() < 1e-12);
        assert!((v.spacing_mm() - Vector3::new(0.5, 1.0, 2.0)).norm() < 1e-12);
        let moved = v.clone().moved(&Isometry3::translation(1.0, 0.0, 0.0));
        assert!(
            (moved.world_of(&Point3::origin()) - (v.world_of(&Point3::origin()) + Vector3::x()))
                .norm()
                < 1e-12
        );
        assert!(moved.at_world(&(p + Vector3::x())).is_some());
        assert_eq!(
            Volume::filled([0, 1, 1], Vector3::repeat(1.0), Isometry3::identity(), 0u8),
            Err(VolumeError::Dims([0, 1, 1]))
        );
        assert!(
            Volume::filled(
                [1 << 11, 1 << 11, 1 << 11],
                Vector3::repeat(1.0),
                Isometry3::identity(),
                0u8
            )
            .is_err()
        );
        assert!(
            Volume::filled(
                [2, 2, 2],
                Vector3::new(1.0, 0.0, 1.0),
                Isometry3::identity(),
                0u8
            )
            .is_err()
        );
        assert!(
            Volume::filled(
                [2, 2, 2],
                Vector3::new(1.0, f64::NAN, 1.0),
                Isometry3::identity(),
                0u8
            )
            .is_err()
        );
        assert!(Volume::from_affine([2, 2, 2], Matrix4::identity(), vec![0u8; 7]).is_err());
        // A permuted copy holds the same value at every world point.
        let mut w = v.clone();
        for (n, x) in w.data_mut().iter_mut().enumerate() {
            *x = n as f32;
        }
        for order in [[2, 0, 1], [1, 2, 0], [2, 1, 0], [0, 2, 1]] {
            let p = w.permuted(order);
            assert_eq!(p.dims(), order.map(|o| w.dims()[o]));
            for (i, j, k) in [(0, 0, 0), (3, 4, 5), (1, 2, 3), (3, 0, 5)] {
                let x = w.world_of(&Point3::new(i as f64, j as f64, k as f64));
                assert_eq!(p.at_world(&x), w.get(i, j, k), "{order:?} {i} {j} {k}");
            }
        }
    }
}
