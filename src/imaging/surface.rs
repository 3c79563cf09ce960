//! The outer surface of an imaged solid, two ways (spec registration.md §4 "surface from the
//! patient's CT", §11): as the CT shows it — the partial-volume occupancy of each voxel, and
//! the points where it crosses one half, interpolated along the grid's edges (the point set
//! of a marching-cubes surface, without its triangles) with normals from the occupancy
//! gradient — and as it is, by bisection on the solid's membership along a ray, for what
//! touches the anatomy in the room. ICP registers digitised points onto the first; a
//! pointer's tip rests on the second, so the CT's own error enters the registration as it
//! does in a clinic.

use nalgebra::{Point3, Vector3};

use super::phantom::Part;
use super::volume::{Volume, VolumeError};

/// Sub-samples per voxel axis for the partial-volume occupancy (4³ = 64 per voxel).
const SUBSAMPLES: usize = 4;

/// The most surface points returned: a denser cloud adds nothing to an ICP but time.
pub const MAX_SURFACE_POINTS: usize = 200_000;

/// Whether `p` (the parts' frame, mm) is inside any of `parts`.
pub fn inside_any(parts: &[Part], p: &Point3<f64>) -> bool {
    parts.iter().any(|part| {
        part.solid
            .contains(&part.pose.inverse_transform_point(p).coords)
    })
}

/// The fraction of each voxel of `grid`'s geometry that lies inside any of `parts` (4³
/// sub-samples per voxel), the partial-volume effect of a CT at that spacing. Only the
/// voxels near the parts' boundary are sub-sampled.
pub fn occupancy(parts: &[Part], grid: &Volume<u8>) -> Result<Volume<f32>, VolumeError> {
    let [nx, ny, nz] = grid.dims();
    let mut out = Volume::from_affine(
        grid.dims(),
        *grid.world_from_index(),
        vec![0f32; nx * ny * nz],
    )?;
    let step = 1.0 / SUBSAMPLES as f64;
    let offsets: Vec<f64> = (0..SUBSAMPLES)
        .map(|s| -0.5 + step * (s as f64 + 0.5))
        .collect();
    let total = (SUBSAMPLES * SUBSAMPLES * SUBSAMPLES) as f32;
    let centre_in = |i: usize, j: usize, k: usize| {
        inside_any(
            parts,
            &grid.world_of(&Point3::new(i as f64, j as f64, k as f64)),
        )
    };
    // The centres first, then only voxels with a neighbour on the other side are refined.
    let mut centres = vec![false; nx * ny * nz];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                centres[i + nx * (j + ny * k)] = centre_in(i, j, k);
            }
        }
    }
    let at = |i: isize, j: isize, k: isize| -> Option<bool> {
        if i < 0 || j < 0 || k < 0 || i >= nx as isize || j >= ny as isize || k >= nz as isize {
            return Some(false);
        }
        Some(centres[i as usize + nx * (j as usize + ny * k as usize)])
    };
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let c = centres[i + nx * (j + ny * k)];
                let (ii, jj, kk) = (i as isize, j as isize, k as isize);
                let boundary = [
                    (1, 0, 0),
                    (-1, 0, 0),
                    (0, 1, 0),
                    (0, -1, 0),
                    (0, 0, 1),
                    (0, 0, -1),
                ]
                .iter()
                .any(|(a, b, d)| at(ii + a, jj + b, kk + d) != Some(c));
                let value = if boundary {
                    let mut n = 0usize;
                    for dz in &offsets {
                        for dy in &offsets {
                            for dx in &offsets {
                                let q = Point3::new(i as f64 + dx, j as f64 + dy, k as f64 + dz);
                                if inside_any(parts, &grid.world_of(&q)) {
                                    n += 1;
                                }
                            }
                        }
                    }
                    n as f32 / total
                } else if c {
                    1.0
                } else {
                    0.0
                };
                out.set(i, j, k, value);
            }
        }
    }
    Ok(out)
}

/// A surface from a patient's CT as a point cloud, in the image frame (m), with unit
/// normals (empty: none known).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CtSurface {
    /// The points (m).
    pub points: Vec<Point3<f64>>,
    /// Their normals.
    pub normals: Vec<Vector3<f64>>,
}

/// A point of a surface with its outward unit normal (the volume's world frame, mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Where (mm).
    pub at: Point3<f64>,
    /// Outward unit normal.
    pub normal: Vector3<f64>,
}

/// The points where `volume` crosses `level` along each grid edge (linear interpolation
/// between the two voxel centres), with the outward normal `−∇v/‖∇v‖` by central
/// differences, for values that rise inward. Edges with a non-finite end are skipped; at
/// most [`MAX_SURFACE_POINTS`] are kept, evenly thinned.
pub fn iso_points(volume: &Volume<f32>, level: f32) -> Vec<SurfacePoint> {
    let [nx, ny, nz] = volume.dims();
    let v = |i: usize, j: usize, k: usize| volume.get(i, j, k).unwrap_or(0.0);
    let gradient = |q: &Point3<f64>| -> Vector3<f64> {
        // Trilinear would be smoother; the nearest voxel's central difference suffices for a
        // normal used by point-to-plane ICP.
        let (i, j, k) = (
            q.x.round().clamp(0.0, (nx - 1) as f64) as usize,
            q.y.round().clamp(0.0, (ny - 1) as f64) as usize,
            q.z.round().clamp(0.0, (nz - 1) as f64) as usize,
        );
        let d = |a: usize, b: usize, lo: usize, hi: usize| (a.min(hi), b.max(lo));
        let (xi, xo) = d(i + 1, i.saturating_sub(1), 0, nx - 1);
        let (yi, yo) = d(j + 1, j.saturating_sub(1), 0, ny - 1);
        let (zi, zo) = d(k + 1, k.saturating_sub(1), 0, nz - 1);
        Vector3::new(
            (v(xi, j, k) - v(xo, j, k)) as f64,
            (v(i, yi, k) - v(i, yo, k)) as f64,
            (v(i, j, zi) - v(i, j, zo)) as f64,
        )
    };
    let mut out = Vec::new();
    let w = volume.world_from_index();
    let to_world_dir = |g: &Vector3<f64>| {
        // A gradient in index space becomes a world direction through the inverse
        // transpose of the linear part.
        let m = w.fixed_view::<3, 3>(0, 0).into_owned();
        m.try_inverse().map(|inv| inv.transpose() * g)
    };
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let a = v(i, j, k);
                for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                    let (i2, j2, k2) = (i + di, j + dj, k + dk);
                    if i2 >= nx || j2 >= ny || k2 >= nz {
                        continue;
                    }
                    let b = v(i2, j2, k2);
                    if !(a.is_finite() && b.is_finite()) || (a >= level) == (b >= level) {
                        continue;
                    }
                    let f = ((level - a) / (b - a)) as f64;
                    let q = Point3::new(
                        i as f64 + f * di as f64,
                        j as f64 + f * dj as f64,
                        k as f64 + f * dk as f64,
                    );
                    let g = gradient(&q);
                    let Some(n) = to_world_dir(&(-g)).and_then(|n| n.try_normalize(1e-12)) else {
                        continue;
                    };
                    out.push(SurfacePoint {
                        at: volume.world_of(&q),
                        normal: n,
                    });
                }
            }
        }
    }
    if out.len() > MAX_SURFACE_POINTS {
        let keep = out.len().div_ceil(MAX_SURFACE_POINTS);
        out = out.into_iter().step_by(keep).collect();
    }
    out
}

/// Where the ray from `from` (inside) along `direction` leaves the union of `parts` for
/// the last time within `reach_mm` (mm, the parts' frame): marching in from `reach_mm` in
/// steps of 0.5 mm to the first inside sample, then bisection to 1e-6 mm. None if `from`
/// is outside, the direction is zero or the reach is not a positive number.
pub fn exit_point(
    parts: &[Part],
    from: &Point3<f64>,
    direction: &Vector3<f64>,
    reach_mm: f64,
) -> Option<Point3<f64>> {
    let d = direction.try_normalize(1e-12)?;
    if !(reach_mm > 0.0 && reach_mm.is_finite() && inside_any(parts, from)) {
        return None;
    }
    let step = 0.5;
    let mut r = reach_mm;
    while r > 0.0 && !inside_any(parts, &(from + d * r)) {
        r -= step;
    }
    let (mut lo, mut hi) = (r.max(0.0), (r + step).min(reach_mm.max(r + step)));
    while hi - lo > 1e-6 {
        let mid = 0.5 * (lo + hi);
        if inside_any(parts, &(from + d * mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(from + d * (0.5 * (lo + hi)))
}

/// A radius about `centre` (mm) that holds every one of `parts`: a reach for
/// [`exit_point`].
pub fn bounding_radius(parts: &[Part], centre: &Point3<f64>) -> f64 {
    parts
        .iter()
        .map(|p| {
            let h = p.solid.half_extent();
            (p.pose.translation.vector - centre.coords).norm() + h.norm()
        })
        .fold(0.0, f64::max)
        + 1.0
}

/// The outward unit normal of the union of `parts` at surface point `p`, seen from the
/// interior point `centre`: the normal of the plane through three nearby surface points
/// found along rays from `centre` (a finite difference of the surface, exact for a plane).
pub fn normal_at(
    parts: &[Part],
    centre: &Point3<f64>,
    p: &Point3<f64>,
    reach_mm: f64,
) -> Option<Vector3<f64>> {
    let radial = (p - centre).try_normalize(1e-12)?;
    let helper = if radial.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = radial.cross(&helper).normalize();
    let w = radial.cross(&u);
    let eps = 1e-3;
    let a = exit_point(parts, centre, &(radial + u * eps), reach_mm)?;
    let b = exit_point(parts, centre, &(radial + w * eps), reach_mm)?;
    let c = exit_point(parts, centre, &(radial - u * eps - w * eps), reach_mm)?;
    let n = (b - a).cross(&(c - a)).try_normalize(1e-15)?;
    Some(if n.dot(&radial) < 0.0 { -n } else { n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imaging::attenuation::Tissue;
    use crate::imaging::phantom::{Solid, grid_about_origin};

    fn ellipsoid() -> Vec<Part> {
        vec![Part::at(
            Solid::Ellipsoid(Vector3::new(40.0, 30.0, 25.0)),
            [1.3, -0.7, 0.4],
            Tissue::SoftTissue,
        )]
    }

    fn level_of(p: &Point3<f64>) -> f64 {
        let q = p.coords - Vector3::new(1.3, -0.7, 0.4);
        ((q.x / 40.0).powi(2) + (q.y / 30.0).powi(2) + (q.z / 25.0).powi(2)).sqrt()
    }

    /// The CT's surface points lie on the true ellipsoid to a fraction of the 2 mm voxel,
    /// with normals along the true ones; the partial-volume occupancy is what makes the
    /// sub-voxel accuracy (the staircase of a binary mask would be ~0.5 voxel).
    #[test]
    fn the_ct_surface_of_an_ellipsoid_lies_on_it_within_a_fraction_of_a_voxel() {
        let parts = ellipsoid();
        let grid = grid_about_origin(Vector3::new(100.0, 80.0, 70.0), 2.0).unwrap();
        let occ = occupancy(&parts, &grid).unwrap();
        let pts = iso_points(&occ, 0.5);
        assert!(pts.len() > 2000, "{}", pts.len());
        let mut worst: f64 = 0.0;
        let mut sum_sq = 0.0;
        let mut worst_angle: f64 = 0.0;
        for sp in &pts {
            // Distance along the radial scale, to first order, in mm: (level − 1) · radius.
            let r = (sp.at.coords - Vector3::new(1.3, -0.7, 0.4)).norm();
            let e = (level_of(&sp.at) - 1.0) * r;
            worst = worst.max(e.abs());
            sum_sq += e * e;
            let q = sp.at.coords - Vector3::new(1.3, -0.7, 0.4);
            let truth = Vector3::new(q.x / 1600.0, q.y / 900.0, q.z / 625.0).normalize();
            worst_angle = worst_angle.max(sp.normal.angle(&truth).to_degrees());
        }
        let rms = (sum_sq / pts.len() as f64).sqrt();
        assert!(rms < 0.15, "rms {rms} mm");
        assert!(worst < 0.6, "worst {worst} mm");
        assert!(worst_angle < 30.0, "normal off by {worst_angle}°");
    }

    /// The true surface point along a ray is on the ellipsoid to 1e-5 mm, with its normal.
    #[test]
    fn the_exit_point_and_normal_are_the_solids_own() {
        let parts = ellipsoid();
        let centre = Point3::new(1.3, -0.7, 0.4);
        for dir in [Vector3::x(), Vector3::new(0.3, -0.5, 0.8), -Vector3::z()] {
            let p = exit_point(&parts, &centre, &dir, 200.0).unwrap();
            assert!((level_of(&p) - 1.0).abs() < 1e-6, "{dir:?}");
            let n = normal_at(&parts, &centre, &p, 200.0).unwrap();
            let q = p - centre;
            let truth = Vector3::new(q.x / 1600.0, q.y / 900.0, q.z / 625.0).normalize();
            assert!(n.angle(&truth) < 1e-3, "{dir:?}: {n:?} vs {truth:?}");
        }
        assert!(exit_point(&parts, &Point3::new(100.0, 0.0, 0.0), &Vector3::x(), 50.0).is_none());
        assert!(exit_point(&parts, &centre, &Vector3::zeros(), 50.0).is_none());
        assert!(exit_point(&parts, &centre, &Vector3::x(), f64::NAN).is_none());
    }
}
