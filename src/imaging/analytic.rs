//! X-ray images of a phantom's solids without voxels (spec registration.md §2.3, "a live image
//! is rendered from the moved phantom"; book §5.1): each ray's line integral of attenuation
//! is summed exactly over the chords it cuts through the phantom's parts, with the parts'
//! painting order (a later part replaces what it overlaps, as [`super::phantom::voxelise`]
//! paints labels). The label volume the CT is made from is a sampling of the same parts, so
//! the DRR of that CT converges to this image as the voxels shrink; unlike it, a 1 mm
//! fiducial is imaged exactly at any detector resolution, and the room's moving anatomy
//! needs no new volume per exposure.

use nalgebra::{Isometry3, Point3, Vector3};

use super::drr::{Projection, render_tiles};
use super::image::Image;
use super::phantom::{Part, Solid};

/// The parameters `s` where the line `p + s d` (local frame) is inside `solid`, as one
/// interval (every solid is convex); None when it misses or only grazes it, or when the line
/// is not one (a zero or non-finite direction).
pub fn chord(solid: &Solid, p: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, f64)> {
    let finite = p.iter().chain(d.iter()).all(|v| v.is_finite());
    if !finite || d.norm_squared() == 0.0 {
        return None;
    }
    match *solid {
        Solid::Ellipsoid(a) => sphere_chord(&p.component_div(&a), &d.component_div(&a), 1.0),
        Solid::Box(h) => {
            let mut lo = f64::NEG_INFINITY;
            let mut hi = f64::INFINITY;
            for k in 0..3 {
                let (a, b) = slab(p[k], d[k], h[k])?;
                lo = lo.max(a);
                hi = hi.min(b);
            }
            (lo < hi).then_some((lo, hi))
        }
        Solid::Cylinder {
            radius,
            half_length,
        } => {
            let (a, b) = slab(p.z, d.z, half_length)?;
            let (c, e) = disc_chord(p, d, radius)?;
            let (lo, hi) = (a.max(c), b.min(e));
            (lo < hi).then_some((lo, hi))
        }
        Solid::Capsule {
            radius,
            half_length,
        } => {
            // The hull of the side's chord and the two end spheres' (the union is convex).
            let side = slab(p.z, d.z, half_length)
                .zip(disc_chord(p, d, radius))
                .map(|((a, b), (c, e))| (a.max(c), b.min(e)))
                .filter(|(lo, hi)| lo < hi);
            let ends = [half_length, -half_length].map(|z| {
                let q = p - Vector3::z() * z;
                sphere_chord(&q, d, radius)
            });
            [side, ends[0], ends[1]]
                .into_iter()
                .flatten()
                .reduce(|(a, b), (c, e)| (a.min(c), b.max(e)))
        }
    }
}

/// `|p + s d| ≤ r`.
fn sphere_chord(p: &Vector3<f64>, d: &Vector3<f64>, r: f64) -> Option<(f64, f64)> {
    let a = d.norm_squared();
    if !(a > 0.0) {
        return None;
    }
    let b = p.dot(d);
    let c = p.norm_squared() - r * r;
    let disc = b * b - a * c;
    if !(disc > 0.0) {
        return None;
    }
    // The stable pair of roots.
    let q = -(b + b.signum() * disc.sqrt());
    let (s0, s1) = if q == 0.0 { (0.0, 0.0) } else { (q / a, c / q) };
    Some((s0.min(s1), s0.max(s1)))
}

/// `x² + y² ≤ r²` of `p + s d`; the whole line when it runs along z inside.
fn disc_chord(p: &Vector3<f64>, d: &Vector3<f64>, r: f64) -> Option<(f64, f64)> {
    let pxy = Vector3::new(p.x, p.y, 0.0);
    let dxy = Vector3::new(d.x, d.y, 0.0);
    if dxy.norm_squared() <= 1e-24 * d.norm_squared() {
        return (pxy.norm_squared() <= r * r).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    sphere_chord(&pxy, &dxy, r)
}

/// `|x + s v| ≤ h` along one axis.
fn slab(x: f64, v: f64, h: f64) -> Option<(f64, f64)> {
    if v == 0.0 {
        return (x.abs() <= h).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    let (a, b) = ((-h - x) / v, (h - x) / v);
    Some((a.min(b), a.max(b)))
}

/// A phantom's parts prepared for many rays: each part's inverse pose, attenuation and
/// bounding sphere (to skip the parts a ray passes by).
#[derive(Clone, Debug)]
pub struct PartsPhantom {
    parts: Vec<PreparedPart>,
}

#[derive(Clone, Debug)]
struct PreparedPart {
    solid: Solid,
    local_from_world: Isometry3<f64>,
    mu_per_mm: f64,
    centre: Point3<f64>,
    radius: f64,
}

impl PartsPhantom {
    /// `parts` (world mm, in painting order) with μ from each tissue's HU and `mu_water`
    /// (`μ_water (1 + HU/1000)`, at least 0, in f64).
    pub fn new(parts: &[Part], mu_water_per_mm: f64) -> Self {
        let parts = parts
            .iter()
            .map(|p| PreparedPart {
                solid: p.solid,
                local_from_world: p.pose.inverse(),
                mu_per_mm: (mu_water_per_mm * (1.0 + p.tissue.hu() as f64 / 1000.0)).max(0.0),
                centre: p.pose * Point3::origin(),
                radius: bounding_radius(&p.solid),
            })
            .collect();
        Self { parts }
    }

    /// The line integral of attenuation from `p1` to `p2` (world mm): Σ μ·ℓ over the pieces
    /// of the segment between the parts' chord ends, each piece of the last part painted
    /// over it (air, μ = 0, where there is none).
    pub fn line_integral(&self, p1: &Point3<f64>, p2: &Point3<f64>) -> f64 {
        self.line_integral_with(p1, p2, &mut Scratch::default())
    }

    fn line_integral_with(&self, p1: &Point3<f64>, p2: &Point3<f64>, scratch: &mut Scratch) -> f64 {
        let Scratch { hits, cuts } = scratch;
        let d = p2 - p1;
        let length = d.norm();
        if !(length > 0.0 && length.is_finite()) {
            return 0.0;
        }
        let dir = d / length;
        hits.clear();
        for (k, part) in self.parts.iter().enumerate() {
            // Rays passing farther from the centre than the bounding sphere miss.
            let to_centre = part.centre - p1;
            let along = to_centre.dot(&dir);
            if (to_centre - dir * along).norm_squared() > part.radius * part.radius {
                continue;
            }
            let p = part.local_from_world * p1;
            let v = part.local_from_world.rotation * d;
            if let Some((a, b)) = chord(&part.solid, &p.coords, &v) {
                let (a, b) = (a.max(0.0), b.min(1.0));
                if a < b {
                    hits.push((k, a, b));
                }
            }
        }
        match hits.len() {
            0 => return 0.0,
            1 => {
                let (k, a, b) = hits[0];
                return self.parts[k].mu_per_mm * (b - a) * length;
            }
            _ => {}
        }
        cuts.clear();
        cuts.extend(hits.iter().flat_map(|&(_, a, b)| [a, b]));
        cuts.sort_by(f64::total_cmp);
        let mut sum = 0.0;
        for w in cuts.windows(2) {
            if !(w[1] > w[0]) {
                continue;
            }
            let mid = 0.5 * (w[0] + w[1]);
            // Hits are in painting order: the last covering the piece is on top.
            if let Some(&(k, _, _)) = hits.iter().rev().find(|&&(_, a, b)| a <= mid && mid <= b) {
                sum += self.parts[k].mu_per_mm * (w[1] - w[0]);
            }
        }
        sum * length
    }

    /// The x-ray of the parts under `proj`: each pixel the exact line integral from the
    /// source to its centre (the attenuation image L; `I = I0 exp(−L)`).
    pub fn render(&self, proj: &Projection) -> Result<Image, String> {
        render_tiles(proj, |source, targets, out| {
            let mut scratch = Scratch::default();
            for (t, o) in targets.iter().zip(out.iter_mut()) {
                *o = self.line_integral_with(source, t, &mut scratch);
            }
        })
    }
}

/// A ray's buffers, kept across the rays of a tile: the parts it cuts (index, entry, exit)
/// and their chord ends in order.
#[derive(Default)]
struct Scratch {
    hits: Vec<(usize, f64, f64)>,
    cuts: Vec<f64>,
}

/// The radius of a sphere about the solid's centre holding it.
fn bounding_radius(s: &Solid) -> f64 {
    match *s {
        Solid::Ellipsoid(a) => a.max(),
        Solid::Box(h) => h.norm(),
        Solid::Cylinder {
            radius,
            half_length,
        } => radius.hypot(half_length),
        Solid::Capsule {
            radius,
            half_length,
        } => radius + half_length,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imaging::attenuation::{Tissue, attenuation, ct_of_labels};
    use crate::imaging::drr::DrrVolume;
    use crate::imaging::phantom::{femur_parts, grid_about_origin, head, head_parts, voxelise};
    use nalgebra::Unit;
    use rand::{RngExt, SeedableRng};

    /// Each solid's chord agrees with the points its `contains` accepts along random lines.
    #[test]
    fn chords_are_where_the_solids_contain_the_line() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let solids = [
            Solid::Ellipsoid(Vector3::new(30.0, 20.0, 10.0)),
            Solid::Box(Vector3::new(15.0, 25.0, 8.0)),
            Solid::Cylinder {
                radius: 12.0,
                half_length: 30.0,
            },
            Solid::Capsule {
                radius: 9.0,
                half_length: 20.0,
            },
        ];
        for solid in &solids {
            let mut hit = 0;
            for _ in 0..400 {
                // Lines through a point near the solid, from 50 of their units before it.
                let q = Vector3::from_fn(|_, _| rng.random_range(-30.0..30.0));
                let d = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
                let p = q - d * 50.0;
                let c = chord(solid, &p, &d);
                for k in 0..=200 {
                    let s = -150.0 + 1.5 * k as f64;
                    let inside = solid.contains(&(p + d * s));
                    let claimed = c.is_some_and(|(a, b)| a <= s && s <= b);
                    // Points on the surface may go either way.
                    let margin = c.map_or(f64::INFINITY, |(a, b)| (s - a).abs().min((s - b).abs()));
                    if margin > 1e-6 {
                        assert_eq!(inside, claimed, "{solid:?} p {p:?} d {d:?} s {s}");
                    }
                    hit += inside as usize;
                }
            }
            assert!(hit > 1000, "{solid:?}: the lines must cross it");
        }
        // Axis-parallel lines through the cylinder and the capsule.
        let cyl = Solid::Cylinder {
            radius: 5.0,
            half_length: 10.0,
        };
        assert_eq!(
            chord(&cyl, &Vector3::new(1.0, 0.0, -50.0), &Vector3::z()),
            Some((40.0, 60.0))
        );
        assert_eq!(
            chord(&cyl, &Vector3::new(6.0, 0.0, -50.0), &Vector3::z()),
            None
        );
        let cap = Solid::Capsule {
            radius: 5.0,
            half_length: 10.0,
        };
        let (a, b) = chord(&cap, &Vector3::new(0.0, 0.0, -50.0), &Vector3::z()).unwrap();
        assert!((a - 35.0).abs() < 1e-12 && (b - 65.0).abs() < 1e-12);
        assert_eq!(chord(&cap, &Vector3::zeros(), &Vector3::zeros()), None);
    }

    /// A sphere's line integral is 2μ√(R² − ρ²) (TV-DRR-2's analytic value), exactly; a
    /// smaller part painted inside replaces its chord.
    #[test]
    fn a_sphere_and_a_painted_core_integrate_exactly() {
        let mu = |t: Tissue| 0.02 * (1.0 + t.hu() as f64 / 1000.0);
        let outer = Part::at(Solid::sphere(50.0), [0.0; 3], Tissue::Water);
        let phantom = PartsPhantom::new(&[outer], 0.02);
        for rho in [0.0, 30.0, 49.0] {
            let got = phantom.line_integral(
                &Point3::new(rho, 0.0, -300.0),
                &Point3::new(rho, 0.0, 300.0),
            );
            let want = 2.0 * 0.02 * (50.0f64 * 50.0 - rho * rho).sqrt();
            assert!((got - want).abs() < 1e-12, "ρ {rho}: {got} vs {want}");
        }
        // A ray ending inside counts only up to its end.
        let half = phantom.line_integral(&Point3::new(0.0, 0.0, -300.0), &Point3::origin());
        assert!((half - 1.0).abs() < 1e-12);
        let core = Part::at(
            Solid::Box(Vector3::repeat(10.0)),
            [0.0; 3],
            Tissue::Cortical,
        );
        let painted = PartsPhantom::new(&[outer, core], 0.02);
        let got = painted.line_integral(
            &Point3::new(0.0, 0.0, -300.0),
            &Point3::new(0.0, 0.0, 300.0),
        );
        let want = mu(Tissue::Water) * 80.0 + mu(Tissue::Cortical) * 20.0;
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        // Painted under the sphere, the box is hidden.
        let hidden = PartsPhantom::new(&[core, outer], 0.02);
        let got = hidden.line_integral(
            &Point3::new(0.0, 0.0, -300.0),
            &Point3::new(0.0, 0.0, 300.0),
        );
        assert!((got - mu(Tissue::Water) * 100.0).abs() < 1e-12);
        // Degenerate rays integrate nothing.
        assert_eq!(
            painted.line_integral(&Point3::origin(), &Point3::origin()),
            0.0
        );
        let inf = Point3::new(f64::INFINITY, 0.0, 0.0);
        assert_eq!(painted.line_integral(&Point3::origin(), &inf), 0.0);
    }

    /// The analytic x-rays of the head and the femur are the limit of the DRRs of their
    /// voxelised CTs: at 1 mm voxels the two agree within a few per cent of the image's
    /// attenuation (the voxel boundaries of thin shells make the rest).
    #[test]
    fn the_analytic_image_is_the_limit_of_the_voxel_drr() {
        // The femur's bones without the thigh (which outgrows the hip CT's box).
        let bones = femur_parts()[1..].to_vec();
        let bone_grid = grid_about_origin(Vector3::new(120.0, 280.0, 90.0), 1.0)
            .unwrap()
            .moved(&Isometry3::translation(10.0, -80.0, 0.0));
        for (parts, labels) in [
            (head_parts(), head(1.0).unwrap()),
            (bones.clone(), voxelise(&bones, bone_grid)),
        ] {
            let proj = Projection::c_arm(
                Point3::new(5.0, -10.0, 0.0),
                Unit::new_normalize(Vector3::new(0.3, -0.2, 1.0)),
                Unit::new_normalize(Vector3::x()),
                1000.0,
                [64, 64],
                4.0,
            );
            let exact = PartsPhantom::new(&parts, 0.02).render(&proj).unwrap();
            let voxel = DrrVolume::new(attenuation(&ct_of_labels(&labels), 0.02))
                .render(&proj)
                .unwrap();
            let (_, peak) = exact.range();
            assert!(peak > 1.0, "the rays must cross the phantom: {peak}");
            let mean_abs = exact
                .data
                .iter()
                .zip(&voxel.data)
                .map(|(a, b)| (a - b).abs() as f64)
                .sum::<f64>()
                / exact.data.len() as f64;
            let mean = exact.data.iter().map(|&v| v as f64).sum::<f64>() / exact.data.len() as f64;
            assert!(
                mean_abs < 0.03 * mean,
                "mean |exact − voxel| {mean_abs} vs mean {mean}"
            );
        }
    }
}
