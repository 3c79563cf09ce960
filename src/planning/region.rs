//! The allowed region Ω of a virtual wall (book §10.2; spec planning-replication-control.md
//! §4.6 "Planned data"), in bone coordinates: an intersection of pieces, each with a signed
//! distance (negative inside) and an outward normal. Pieces are primitives (half-spaces,
//! boxes and cylinders as their faces, spheres) or a sampled signed-distance grid, built
//! from a triangle mesh or from a label volume. Ω for the bur's centre is the planned cut
//! eroded by the bur radius: each piece's distance plus the radius (exact for the
//! primitives, whose inside distance is exact).
//!
//! A piece near the query point is one constraint of the wall; at an edge or a corner of a
//! pocket several are, which is what the wall's small QP resolves. Lengths in the caller's
//! unit.

use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// One convex piece of Ω (or a sampled one).
#[derive(Clone, Debug, PartialEq)]
pub enum Piece {
    /// `{p : n·p ≤ offset}`.
    HalfSpace {
        /// Outward unit normal.
        normal: Unit<Vector3<f64>>,
        /// Offset along it.
        offset: f64,
    },
    /// A ball.
    Sphere {
        /// Centre.
        centre: Point3<f64>,
        /// Radius.
        radius: f64,
    },
    /// An infinite cylinder about the z axis of `frame` (caps are half-spaces).
    Cylinder {
        /// `bone_from_cylinder`.
        frame: Isometry3<f64>,
        /// Radius.
        radius: f64,
    },
    /// A sampled signed-distance field.
    Grid(SdfGrid),
}

/// One piece's signed distance and outward normal at a point: a wall constraint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constraint {
    /// Signed distance (negative inside).
    pub distance: f64,
    /// Outward unit normal.
    pub normal: Vector3<f64>,
}

impl Piece {
    /// The signed distance and the outward normal at `p`.
    pub fn query(&self, p: &Point3<f64>) -> Constraint {
        match self {
            Piece::HalfSpace { normal, offset } => Constraint {
                distance: normal.dot(&p.coords) - offset,
                normal: normal.into_inner(),
            },
            Piece::Sphere { centre, radius } => {
                let d = p - centre;
                let n = d.norm();
                Constraint {
                    distance: n - radius,
                    normal: if n > 0.0 { d / n } else { Vector3::z() },
                }
            }
            Piece::Cylinder { frame, radius } => {
                let local = frame.inverse_transform_point(p);
                let radial = Vector3::new(local.x, local.y, 0.0);
                let n = radial.norm();
                Constraint {
                    distance: n - radius,
                    normal: frame.rotation * if n > 0.0 { radial / n } else { Vector3::x() },
                }
            }
            Piece::Grid(g) => g.query(p),
        }
    }
}

/// Ω = the intersection of its pieces, eroded by `erosion` (the bur radius).
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// The pieces.
    pub pieces: Vec<Piece>,
    /// How much Ω is shrunk (every distance grows by it).
    pub erosion: f64,
}

/// Errors of building a region.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RegionError {
    /// A size or a distance out of range.
    #[error("{what} = {value} {why}")]
    Parameter {
        /// What.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
    /// A mesh or a mask with nothing in it.
    #[error("{0}")]
    Empty(&'static str),
}

fn positive(what: &'static str, v: f64) -> Result<f64, RegionError> {
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(RegionError::Parameter {
            what,
            value: v,
            why: "must be positive and finite",
        })
    }
}

impl Region {
    /// A box of half extents `half` at `bone_from_box`, as its six faces.
    pub fn cuboid(
        bone_from_box: &Isometry3<f64>,
        half: &Vector3<f64>,
    ) -> Result<Self, RegionError> {
        for h in half.iter() {
            positive("a box's half extent", *h)?;
        }
        let mut pieces = Vec::with_capacity(6);
        let c = bone_from_box.translation.vector;
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                let n = bone_from_box.rotation * (Vector3::ith(axis, 1.0) * sign);
                pieces.push(Piece::HalfSpace {
                    normal: Unit::new_normalize(n),
                    offset: n.dot(&c) + half[axis],
                });
            }
        }
        Ok(Self {
            pieces,
            erosion: 0.0,
        })
    }

    /// A capped cylinder of `radius` and half height `half_height` about the z axis of
    /// `bone_from_cylinder`.
    pub fn cylinder(
        bone_from_cylinder: &Isometry3<f64>,
        radius: f64,
        half_height: f64,
    ) -> Result<Self, RegionError> {
        positive("a cylinder's radius", radius)?;
        positive("a cylinder's half height", half_height)?;
        let z = bone_from_cylinder.rotation * Vector3::z();
        let c = bone_from_cylinder.translation.vector;
        Ok(Self {
            pieces: vec![
                Piece::Cylinder {
                    frame: *bone_from_cylinder,
                    radius,
                },
                Piece::HalfSpace {
                    normal: Unit::new_normalize(z),
                    offset: z.dot(&c) + half_height,
                },
                Piece::HalfSpace {
                    normal: Unit::new_normalize(-z),
                    offset: -z.dot(&c) + half_height,
                },
            ],
            erosion: 0.0,
        })
    }

    /// A ball.
    pub fn sphere(centre: Point3<f64>, radius: f64) -> Result<Self, RegionError> {
        positive("a sphere's radius", radius)?;
        Ok(Self {
            pieces: vec![Piece::Sphere { centre, radius }],
            erosion: 0.0,
        })
    }

    /// The same region with its pieces' distances grown by `r` (Ω for the centre of a bur of
    /// radius r).
    pub fn eroded(mut self, r: f64) -> Result<Self, RegionError> {
        if !(r >= 0.0) || !r.is_finite() {
            return Err(RegionError::Parameter {
                what: "the erosion (bur radius)",
                value: r,
                why: "must be ≥ 0 and finite",
            });
        }
        self.erosion += r;
        Ok(self)
    }

    /// Ω ∩ `other` (a pocket cut by a plane, say).
    pub fn intersect(mut self, other: Region) -> Self {
        // Each piece keeps its own erosion by folding the difference into offsets would need
        // per-piece erosion; regions are intersected before they are eroded.
        self.pieces.extend(other.pieces);
        self
    }

    /// The signed distance of `p` to Ω (the largest piece distance; exact outside near a
    /// face, a lower bound near edges, exact inside).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.pieces
            .iter()
            .map(|piece| piece.query(p).distance)
            .fold(f64::NEG_INFINITY, f64::max)
            + self.erosion
    }

    /// The piece constraints within `margin` of `p` (distance ≥ −margin), eroded: what the
    /// wall must respect there. Written into `out` (cleared).
    pub fn constraints_into(&self, p: &Point3<f64>, margin: f64, out: &mut Vec<Constraint>) {
        out.clear();
        for piece in &self.pieces {
            let mut c = piece.query(p);
            c.distance += self.erosion;
            if c.distance >= -margin {
                out.push(c);
            }
        }
    }

    /// Whether `p` is in Ω.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.distance(p) <= 0.0
    }
}

/// A signed distance sampled on a regular grid (negative inside), trilinearly interpolated;
/// its normal is the interpolated gradient.
#[derive(Clone, Debug, PartialEq)]
pub struct SdfGrid {
    /// Position of voxel (0, 0, 0).
    pub origin: Point3<f64>,
    /// Voxel size.
    pub spacing: f64,
    /// Voxels per axis.
    pub dims: [usize; 3],
    /// Values, x fastest.
    pub values: Vec<f64>,
}

impl SdfGrid {
    fn at(&self, i: usize, j: usize, k: usize) -> f64 {
        self.values[i + self.dims[0] * (j + self.dims[1] * k)]
    }

    /// The interpolated distance and gradient at `p`; outside the grid, the value at the
    /// nearest grid point plus the distance to it (so the wall still pushes back).
    pub fn query(&self, p: &Point3<f64>) -> Constraint {
        let g = (p - self.origin) / self.spacing;
        let hi = |a: usize| (self.dims[a] as f64 - 1.0).max(0.0);
        let c = Vector3::new(
            g.x.clamp(0.0, hi(0)),
            g.y.clamp(0.0, hi(1)),
            g.z.clamp(0.0, hi(2)),
        );
        let outside = (g - c) * self.spacing;
        let base = [0, 1, 2].map(|a| (c[a].floor() as usize).min(self.dims[a].saturating_sub(2)));
        let f = [0, 1, 2].map(|a| c[a] - base[a] as f64);
        let idx = |a: usize, o: usize| (base[a] + o).min(self.dims[a] - 1);
        let mut v = 0.0;
        let mut grad = Vector3::zeros();
        for dk in 0..2 {
            for dj in 0..2 {
                for di in 0..2 {
                    let s = self.at(idx(0, di), idx(1, dj), idx(2, dk));
                    let w = [di, dj, dk].map(|o| o as f64);
                    let wx = if di == 1 { f[0] } else { 1.0 - f[0] };
                    let wy = if dj == 1 { f[1] } else { 1.0 - f[1] };
                    let wz = if dk == 1 { f[2] } else { 1.0 - f[2] };
                    v += s * wx * wy * wz;
                    let sx = if w[0] == 1.0 { 1.0 } else { -1.0 };
                    let sy = if w[1] == 1.0 { 1.0 } else { -1.0 };
                    let sz = if w[2] == 1.0 { 1.0 } else { -1.0 };
                    grad += Vector3::new(sx * wy * wz, wx * sy * wz, wx * wy * sz) * s;
                }
            }
        }
        let out_n = outside.norm();
        let normal = if out_n > 0.0 {
            outside / out_n
        } else if grad.norm() > 0.0 {
            grad.normalize()
        } else {
            Vector3::z()
        };
        Constraint {
            distance: v + out_n,
            normal,
        }
    }

    /// The grid of a binary mask (`inside[i]`, x fastest) by exact Euclidean distance
    /// transforms of the inside and the outside (Felzenszwalb–Huttenlocher, separable):
    /// `d = dist_to_inside − dist_to_outside`, each measured between voxel centres and less
    /// half a voxel, so the zero level lies on the voxel faces.
    pub fn from_mask(
        inside: &[bool],
        dims: [usize; 3],
        origin: Point3<f64>,
        spacing: f64,
    ) -> Result<Self, RegionError> {
        positive("the grid spacing", spacing)?;
        if inside.len() != dims[0] * dims[1] * dims[2] || inside.is_empty() {
            return Err(RegionError::Empty("the mask does not fill its grid"));
        }
        if !inside.iter().any(|b| *b) {
            return Err(RegionError::Empty("the mask has no voxel inside"));
        }
        let to_in = edt(inside, dims);
        let outside: Vec<bool> = inside.iter().map(|b| !b).collect();
        let to_out = if outside.iter().any(|b| *b) {
            edt(&outside, dims)
        } else {
            vec![f64::INFINITY; inside.len()]
        };
        let values = to_in
            .iter()
            .zip(&to_out)
            .zip(inside)
            .map(|((a, b), inn)| {
                if *inn {
                    -(b.sqrt() - 0.5).min(1e9) * spacing
                } else {
                    (a.sqrt() - 0.5) * spacing
                }
            })
            .collect();
        Ok(Self {
            origin,
            spacing,
            dims,
            values,
        })
    }

    /// The grid of a closed triangle mesh (vertices, triangles by index) over its bounding
    /// box grown by `pad`: the distance to the nearest triangle, negative where a ray along
    /// +x crosses the mesh an odd number of times. O(voxels × triangles): for planning, not
    /// for a control loop.
    pub fn from_mesh(
        vertices: &[Point3<f64>],
        triangles: &[[usize; 3]],
        spacing: f64,
        pad: f64,
    ) -> Result<Self, RegionError> {
        positive("the grid spacing", spacing)?;
        if triangles.is_empty() || vertices.is_empty() {
            return Err(RegionError::Empty("the mesh has no triangles"));
        }
        if triangles.iter().flatten().any(|&i| i >= vertices.len())
            || vertices
                .iter()
                .any(|v| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(RegionError::Empty(
                "the mesh names a vertex it does not have, or a vertex is not finite",
            ));
        }
        let mut lo = vertices[0].coords;
        let mut hi = lo;
        for v in vertices {
            lo = lo.inf(&v.coords);
            hi = hi.sup(&v.coords);
        }
        lo -= Vector3::repeat(pad);
        hi += Vector3::repeat(pad);
        let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / spacing).ceil() as usize + 1);
        if dims.iter().product::<usize>() > 16_000_000 {
            return Err(RegionError::Parameter {
                what: "the mesh grid's voxel count",
                value: dims.iter().product::<usize>() as f64,
                why: "must be at most 16 million (choose a coarser spacing)",
            });
        }
        let origin = Point3::from(lo);
        let mut values = Vec::with_capacity(dims.iter().product());
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let p = origin + Vector3::new(i as f64, j as f64, k as f64) * spacing;
                    let mut best = f64::INFINITY;
                    let mut crossings = 0;
                    for t in triangles {
                        let [a, b, c] = t.map(|i| vertices[i]);
                        best = best.min((closest_on_triangle(&p, &a, &b, &c) - p).norm_squared());
                        if ray_x_crosses(&p, &a, &b, &c) {
                            crossings += 1;
                        }
                    }
                    let d = best.sqrt();
                    values.push(if crossings % 2 == 1 { -d } else { d });
                }
            }
        }
        Ok(Self {
            origin,
            spacing,
            dims,
            values,
        })
    }
}

/// Squared Euclidean distance (in voxels²) of every voxel to the nearest `target` voxel.
fn edt(target: &[bool], dims: [usize; 3]) -> Vec<f64> {
    const BIG: f64 = 1e20;
    let mut d: Vec<f64> = target.iter().map(|t| if *t { 0.0 } else { BIG }).collect();
    let stride = [1, dims[0], dims[0] * dims[1]];
    for axis in 0..3 {
        let n = dims[axis];
        let mut line = vec![0.0; n];
        let mut out = vec![0.0; n];
        let (a, b) = match axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        for u in 0..dims[a] {
            for w in 0..dims[b] {
                let start = u * stride[a] + w * stride[b];
                for x in 0..n {
                    line[x] = d[start + x * stride[axis]];
                }
                edt_1d(&line, &mut out);
                for x in 0..n {
                    d[start + x * stride[axis]] = out[x];
                }
            }
        }
    }
    d
}

/// The lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012), one line.
fn edt_1d(f: &[f64], out: &mut [f64]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let meet = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    for q in 1..n {
        let mut s = meet(q, v[k]);
        // z[0] = −∞, so k never goes below 0.
        while s <= z[k] {
            k -= 1;
            s = meet(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *o = (q as f64 - p as f64).powi(2) + f[p];
    }
}

/// The point of triangle abc nearest to p (Ericson, Real-Time Collision Detection §5.1.5).
pub fn closest_on_triangle(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Point3<f64> {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Whether the ray from p along +x crosses triangle abc (Möller–Trumbore, half-open so that
/// a ray through a shared edge counts once).
fn ray_x_crosses(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> bool {
    // Project on the yz plane: the ray hits iff (p.y, p.z) is inside the projected triangle
    // and the hit lies at x > p.x. A slightly perturbed ray direction breaks ties on edges.
    let dir = Vector3::new(1.0, 1e-7, 1.3e-7);
    let e1 = b - a;
    let e2 = c - a;
    let h = dir.cross(&e2);
    let det = e1.dot(&h);
    if det.abs() < 1e-300 {
        return false;
    }
    let inv = 1.0 / det;
    let s = p - a;
    let u = inv * s.dot(&h);
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = s.cross(&e1);
    let v = inv * dir.dot(&q);
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    inv * e2.dot(&q) > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_box_is_its_six_faces_and_erodes_exactly() {
        let r = Region::cuboid(
            &Isometry3::translation(1.0, 2.0, 3.0),
            &Vector3::new(4.0, 3.0, 2.0),
        )
        .unwrap();
        assert_eq!(r.pieces.len(), 6);
        assert_relative_eq!(
            r.distance(&Point3::new(1.0, 2.0, 3.0)),
            -2.0,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            r.distance(&Point3::new(1.0, 2.0, 6.0)),
            1.0,
            epsilon = 1e-12
        );
        let e = r.clone().eroded(0.5).unwrap();
        assert_relative_eq!(
            e.distance(&Point3::new(1.0, 2.0, 3.0)),
            -1.5,
            epsilon = 1e-12
        );
        // Near a corner three faces are constraints.
        let mut cs = Vec::new();
        e.constraints_into(&Point3::new(4.8, 4.8, 4.8), 1.0, &mut cs);
        assert_eq!(cs.len(), 3);
        assert!(Region::cuboid(&Isometry3::identity(), &Vector3::new(1.0, f64::NAN, 1.0)).is_err());
        assert!(r.eroded(-1.0).is_err());
    }

    #[test]
    fn cylinder_and_sphere_distances() {
        let c = Region::cylinder(&Isometry3::identity(), 2.0, 1.0).unwrap();
        assert_relative_eq!(c.distance(&Point3::origin()), -1.0, epsilon = 1e-12);
        assert_relative_eq!(
            c.distance(&Point3::new(3.0, 0.0, 0.0)),
            1.0,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            c.distance(&Point3::new(0.0, 0.0, 1.5)),
            0.5,
            epsilon = 1e-12
        );
        let s = Region::sphere(Point3::new(0.0, 0.0, 1.0), 20.0).unwrap();
        assert_relative_eq!(
            s.distance(&Point3::new(0.0, 0.0, 22.0)),
            1.0,
            epsilon = 1e-12
        );
        let q = s.pieces[0].query(&Point3::new(0.0, 3.0, 1.0));
        assert_relative_eq!(q.normal, Vector3::y(), epsilon = 1e-12);
    }

    fn cube_mesh(h: f64) -> (Vec<Point3<f64>>, Vec<[usize; 3]>) {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { -h } else { h },
                    if i & 2 == 0 { -h } else { h },
                    if i & 4 == 0 { -h } else { h },
                )
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        (v, t)
    }

    #[test]
    fn mesh_grid_matches_the_box() {
        let (v, t) = cube_mesh(5.0);
        let g = SdfGrid::from_mesh(&v, &t, 0.5, 2.0).unwrap();
        let exact = Region::cuboid(&Isometry3::identity(), &Vector3::repeat(5.0)).unwrap();
        for p in [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(4.0, 1.0, -2.0),
            Point3::new(5.6, 0.3, 0.2),
            Point3::new(-1.1, 4.4, 3.3),
        ] {
            let q = g.query(&p);
            assert!(
                (q.distance - exact.distance(&p)).abs() < 0.3,
                "{p}: {}",
                q.distance
            );
        }
        let q = g.query(&Point3::new(4.6, 0.1, 0.2));
        assert!(q.normal.x > 0.9, "{:?}", q.normal);
        assert!(SdfGrid::from_mesh(&v, &[], 0.5, 1.0).is_err());
        assert!(SdfGrid::from_mesh(&v, &[[0, 1, 99]], 0.5, 1.0).is_err());
    }

    #[test]
    fn mask_grid_is_the_exact_distance() {
        let dims = [30, 30, 30];
        let c = Point3::new(14.5, 14.5, 14.5);
        let r = 8.0;
        let mut inside = vec![false; 27_000];
        for k in 0..30 {
            for j in 0..30 {
                for i in 0..30 {
                    inside[i + 30 * (j + 30 * k)] =
                        (Point3::new(i as f64, j as f64, k as f64) - c).norm() <= r;
                }
            }
        }
        let g = SdfGrid::from_mask(&inside, dims, Point3::origin(), 1.0).unwrap();
        // Away from the centre, where the true distance has its cusp (which trilinear
        // interpolation of samples rounds off).
        for p in [
            Point3::new(18.5, 14.5, 14.5),
            Point3::new(20.0, 14.5, 14.5),
            Point3::new(25.0, 20.0, 14.5),
            Point3::new(2.0, 3.0, 4.0),
        ] {
            let want = (p - c).norm() - r;
            assert!(
                (g.query(&p).distance - want).abs() < 0.75,
                "{p}: {}",
                g.query(&p).distance
            );
        }
        assert!(SdfGrid::from_mask(&vec![false; 27_000], dims, Point3::origin(), 1.0).is_err());
        assert!(SdfGrid::from_mask(&inside, [3, 3, 3], Point3::origin(), 1.0).is_err());
        // Outside the grid the distance keeps growing.
        let far = g.query(&Point3::new(60.0, 14.5, 14.5));
        assert!(
            (far.distance - 37.5).abs() < 1.0 && far.normal.x > 0.99,
            "{far:?}"
        );
    }

    #[test]
    fn edt_1d_is_the_brute_force_one() {
        let f = [1e20, 0.0, 1e20, 1e20, 1e20, 0.0, 1e20];
        let mut out = [0.0; 7];
        edt_1d(&f, &mut out);
        assert_eq!(out, [1.0, 0.0, 1.0, 4.0, 1.0, 0.0, 1.0]);
        let f = [1e20, 1e20, 3.0];
        edt_1d(&f, &mut out[..3]);
        assert_eq!(&out[..3], &[7.0, 4.0, 3.0]);
    }
}
