//! X-ray projection and digitally reconstructed radiographs (book §5.1; spec registration.md
//! §2.3, §2.5). A [`Projection`] is a point source and a flat detector of `size_px` pixels at
//! `pitch_mm`; each pixel's value is the line integral `L` of the attenuation from the source
//! to the pixel centre (Siddon), the DRR. A rendered x-ray is `I = I0 exp(−L)`; images are
//! kept and compared as attenuation `L` (spec §2.3). Square tiles of pixels are rendered in
//! parallel (rayon).

use nalgebra::{Point3, Unit, Vector3};
use rayon::prelude::*;

use super::image::Image;
use super::siddon::{line_integral_within, marched_line_integral, occupied};
use super::volume::Volume;

/// A point-source projection onto a flat detector (world mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    /// The focal spot.
    pub source_mm: Point3<f64>,
    /// The detector's centre.
    pub detector_centre_mm: Point3<f64>,
    /// The detector's column (u) and row (v) directions (unit, orthogonal).
    pub axes: [Unit<Vector3<f64>>; 2],
    /// Pixel pitch along u and v (mm).
    pub pitch_mm: [f64; 2],
    /// Columns and rows.
    pub size_px: [usize; 2],
    /// The pixel coordinates (col, row) of the detector centre (spec §2.5's c0); by default
    /// the image's centre.
    pub principal_px: [f64; 2],
}

/// The largest image rendered (16 Mpx).
pub const MAX_PIXELS: usize = 1 << 24;

/// The detector geometry every imager shares: where the ray from `source` through `p`
/// meets the plane through `centre` spanned by the unit, orthogonal `axes`. Returns the
/// hit's in-plane coordinates (from `centre` along the axes, in the points' unit) and s, the
/// hit's multiple of `p − source` (s > 1: the plane lies beyond `p`; 0 < s ≤ 1: between the
/// source and `p`). None when the ray runs parallel to the plane or away from it (s ≤ 0).
pub fn ray_plane_hit(
    source: &Point3<f64>,
    centre: &Point3<f64>,
    axes: &[Unit<Vector3<f64>>; 2],
    p: &Point3<f64>,
) -> Option<([f64; 2], f64)> {
    let normal = axes[0].cross(&axes[1]);
    let d = p - source;
    let denom = normal.dot(&d);
    if !(denom.abs() > 1e-12) {
        return None;
    }
    let s = normal.dot(&(centre - source)) / denom;
    if !(s > 0.0) {
        return None;
    }
    let hit = source + d * s - centre;
    Some(([hit.dot(&axes[0]), hit.dot(&axes[1])], s))
}

impl Projection {
    /// The C-arm's projection (spec §2.5): source at `O5 − (f/2)u`, detector centre at
    /// `O5 + (f/2)u`, rays along +u; the detector's columns along x5 and rows along
    /// u × x5. `focal_mm` is the source–detector distance f.
    pub fn c_arm(
        center_mm: Point3<f64>,
        axis: Unit<Vector3<f64>>,
        x5: Unit<Vector3<f64>>,
        focal_mm: f64,
        size_px: [usize; 2],
        pitch_mm: f64,
    ) -> Self {
        let u = *axis;
        // x5 made exactly orthogonal to the beam.
        let col = Unit::new_normalize(x5.into_inner() - u * u.dot(&x5));
        let row = Unit::new_normalize(u.cross(&col));
        Self {
            source_mm: center_mm - u * (focal_mm / 2.0),
            detector_centre_mm: center_mm + u * (focal_mm / 2.0),
            axes: [col, row],
            pitch_mm: [pitch_mm; 2],
            size_px,
            principal_px: [size_px[0] as f64 / 2.0, size_px[1] as f64 / 2.0],
        }
    }

    /// Whether the geometry can be rendered: finite, positive pitch, 1 to [`MAX_PIXELS`]
    /// pixels, the source off the detector plane.
    pub fn check(&self) -> Result<(), String> {
        let [w, h] = self.size_px;
        if w == 0 || h == 0 || w.checked_mul(h).is_none_or(|n| n > MAX_PIXELS) {
            return Err(format!(
                "{w} × {h} pixels: each side at least 1 and at most {MAX_PIXELS} pixels in all"
            ));
        }
        if !self.pitch_mm.iter().all(|p| p.is_finite() && *p > 0.0) {
            return Err(format!(
                "pixel pitch {:?} mm must be positive",
                self.pitch_mm
            ));
        }
        let finite = self
            .source_mm
            .iter()
            .chain(self.detector_centre_mm.iter())
            .all(|v| v.is_finite())
            && self.principal_px.iter().all(|v| v.is_finite());
        if !finite {
            return Err("the source, detector or principal point is not finite".into());
        }
        let normal = self.axes[0].cross(&self.axes[1]);
        if !((self.detector_centre_mm - self.source_mm)
            .dot(&normal)
            .abs()
            > 1e-9)
        {
            return Err("the source lies in the detector's plane".into());
        }
        Ok(())
    }

    /// The world position of the centre of pixel (col, row).
    pub fn pixel_mm(&self, col: f64, row: f64) -> Point3<f64> {
        self.detector_centre_mm
            + self.axes[0].into_inner() * ((col - self.principal_px[0]) * self.pitch_mm[0])
            + self.axes[1].into_inner() * ((row - self.principal_px[1]) * self.pitch_mm[1])
    }

    /// Where the ray from the source through `p` meets the detector, in pixel coordinates
    /// (col, row); None when `p` is not between the source and the detector plane's side.
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        let (uv, _) = ray_plane_hit(&self.source_mm, &self.detector_centre_mm, &self.axes, p)?;
        Some([
            self.principal_px[0] + uv[0] / self.pitch_mm[0],
            self.principal_px[1] + uv[1] / self.pitch_mm[1],
        ])
    }

    /// Source–detector distance f (mm).
    pub fn focal_mm(&self) -> f64 {
        let normal = self.axes[0].cross(&self.axes[1]);
        (self.detector_centre_mm - self.source_mm)
            .dot(&normal)
            .abs()
    }
}

/// The DRR of `mu` (per mm) under `proj`: each pixel the exact line integral from the source
/// to the pixel centre. Rows in parallel.
pub fn render(mu: &Volume<f32>, proj: &Projection) -> Result<Image, String> {
    render_occupied(mu, occupied(mu).as_ref(), proj)
}

fn render_occupied(
    mu: &Volume<f32>,
    occupied: Option<&[std::ops::Range<usize>; 3]>,
    proj: &Projection,
) -> Result<Image, String> {
    let Some(within) = occupied else {
        proj.check()?;
        return Ok(Image::zeros(proj.size_px[0], proj.size_px[1]));
    };
    render_tiles(proj, |source, targets, out| {
        for (t, o) in targets.iter().zip(out.iter_mut()) {
            *o = line_integral_within(mu, within, source, t);
        }
    })
}

/// An attenuation volume prepared for many DRRs: the box of its non-zero voxels is found
/// once, and every ray walks only that box (the air around a body adds nothing).
#[derive(Clone, Debug)]
pub struct DrrVolume {
    mu: Volume<f32>,
    occupied: Option<[std::ops::Range<usize>; 3]>,
}

impl DrrVolume {
    /// Prepares `mu` (per mm).
    pub fn new(mu: Volume<f32>) -> Self {
        let occupied = occupied(&mu);
        Self { mu, occupied }
    }

    /// The attenuation volume.
    pub fn volume(&self) -> &Volume<f32> {
        &self.mu
    }

    /// The DRR under `proj` (see [`render`]).
    pub fn render(&self, proj: &Projection) -> Result<Image, String> {
        render_occupied(&self.mu, self.occupied.as_ref(), proj)
    }
}

/// The DRR with every ray walking the whole volume box (no empty-space skipping), for
/// comparison.
pub fn render_whole_box(mu: &Volume<f32>, proj: &Projection) -> Result<Image, String> {
    let [nx, ny, nz] = mu.dims();
    let within = [0..nx, 0..ny, 0..nz];
    render_tiles(proj, |source, targets, out| {
        for (t, o) in targets.iter().zip(out.iter_mut()) {
            *o = line_integral_within(mu, &within, source, t);
        }
    })
}

/// The baseline DRR: fixed steps of `step_mm` along each ray, nearest-voxel samples.
pub fn render_marched(mu: &Volume<f32>, proj: &Projection, step_mm: f64) -> Result<Image, String> {
    if !(step_mm > 0.0 && step_mm.is_finite()) {
        return Err(format!("step {step_mm} mm must be positive"));
    }
    render_tiles(proj, |source, targets, out| {
        for (t, o) in targets.iter().zip(out.iter_mut()) {
            *o = marched_line_integral(mu, source, t, step_mm);
        }
    })
}

/// The side of the square pixel tiles rendered as one task: neighbouring rays cross
/// neighbouring voxels, so a tile's rays share the cache lines a single ray brought in.
const TILE_PX: usize = 8;

pub(crate) fn render_tiles(
    proj: &Projection,
    integrals: impl Fn(&Point3<f64>, &[Point3<f64>], &mut [f64]) + Sync,
) -> Result<Image, String> {
    proj.check()?;
    let [w, h] = proj.size_px;
    let (tw, th) = (w.div_ceil(TILE_PX), h.div_ceil(TILE_PX));
    let tiles: Vec<Vec<f64>> = (0..tw * th)
        .into_par_iter()
        .map(|t| {
            let (c0, r0) = ((t % tw) * TILE_PX, (t / tw) * TILE_PX);
            let mut targets = Vec::with_capacity(TILE_PX * TILE_PX);
            for row in r0..(r0 + TILE_PX).min(h) {
                for col in c0..(c0 + TILE_PX).min(w) {
                    targets.push(proj.pixel_mm(col as f64, row as f64));
                }
            }
            let mut out = vec![0.0; targets.len()];
            integrals(&proj.source_mm, &targets, &mut out);
            out
        })
        .collect();
    let mut img = Image::zeros(w, h);
    for (t, values) in tiles.iter().enumerate() {
        let (c0, r0) = ((t % tw) * TILE_PX, (t / tw) * TILE_PX);
        let cols = (c0 + TILE_PX).min(w) - c0;
        for (k, v) in values.iter().enumerate() {
            img.data[(r0 + k / cols) * w + c0 + k % cols] = *v as f32;
        }
    }
    Ok(img)
}

/// The x-ray intensity of an attenuation image, `I0 exp(−L)`.
pub fn intensity(attenuation: &Image, i0: f64) -> Image {
    Image {
        width: attenuation.width,
        height: attenuation.height,
        data: attenuation
            .data
            .iter()
            .map(|&l| (i0 * (-(l as f64)).exp()) as f32)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    /// TV-DRR-2: a uniform sphere, R = 50 mm, μ = 0.02 /mm, 0.5 mm voxels. The line
    /// integral at impact parameter ρ is 2μ√(R² − ρ²) (L(0) = 2.0, L(30) = 1.6); the
    /// voxelised DRR agrees within 2 % for ρ ≤ 40 mm.
    #[test]
    fn tv_drr_2_the_drr_of_a_sphere_is_its_analytic_line_integral() {
        let (r, mu, s) = (50.0, 0.02f32, 0.5);
        let n = 208;
        let half = (n as f64 - 1.0) / 2.0 * s;
        let mut v = Volume::filled(
            [n, n, n],
            Vector3::repeat(s),
            Isometry3::translation(-half, -half, -half),
            0.0f32,
        )
        .unwrap();
        let x = |i: usize| i as f64 * s - half;
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    if x(i).powi(2) + x(j).powi(2) + x(k).powi(2) <= r * r {
                        v.set(i, j, k, mu);
                    }
                }
            }
        }
        // A parallel-like geometry: the source far away, a 1-row detector across the sphere.
        let proj = Projection {
            source_mm: Point3::new(0.0, 0.0, -1e6),
            detector_centre_mm: Point3::new(0.0, 0.0, 200.0),
            axes: [
                Unit::new_normalize(Vector3::x()),
                Unit::new_normalize(Vector3::y()),
            ],
            pitch_mm: [2.5, 1.0],
            size_px: [41, 1],
            principal_px: [0.0, 0.0],
        };
        let img = render(&v, &proj).unwrap();
        for col in 0..=16 {
            let rho = col as f64 * 2.5;
            let want = 2.0 * mu as f64 * (r * r - rho * rho).sqrt();
            let got = img.at(col, 0) as f64;
            assert!(
                (got - want).abs() <= 0.02 * want,
                "ρ {rho}: {got} vs {want}"
            );
        }
        assert!((img.at(0, 0) as f64 - 2.0).abs() < 0.02);
        assert!((img.at(12, 0) as f64 - 1.6).abs() < 0.02 * 1.6);
        // The marcher agrees at a fine step, and the x-ray of the centre ray is I0 e^{−2}.
        let marched = render_marched(&v, &proj, 0.1).unwrap();
        assert!((marched.at(0, 0) - img.at(0, 0)).abs() < 0.01);
        let xray = intensity(&img, 1e4);
        assert!((xray.at(0, 0) as f64 - 1e4 * (-(img.at(0, 0) as f64)).exp()).abs() < 1e-2);
    }

    #[test]
    fn the_c_arm_projects_a_point_where_its_ray_meets_the_detector() {
        let proj = Projection::c_arm(
            Point3::new(0.0, 0.0, 0.0),
            Unit::new_normalize(Vector3::z()),
            Unit::new_normalize(Vector3::x()),
            1000.0,
            [512, 512],
            0.5,
        );
        assert!(proj.check().is_ok());
        assert!((proj.focal_mm() - 1000.0).abs() < 1e-12);
        // The centre projects to the principal point; a point halfway is magnified 2×.
        assert_eq!(proj.project(&Point3::origin()), Some([256.0, 256.0]));
        let [c, r] = proj.project(&Point3::new(10.0, 5.0, 0.0)).unwrap();
        assert!((c - (256.0 + 40.0)).abs() < 1e-9 && (r - (256.0 + 20.0)).abs() < 1e-9);
        // The pixel's centre is on the ray: round trip.
        let p = proj.pixel_mm(c, r);
        assert!((p - Point3::new(20.0, 10.0, 500.0)).norm() < 1e-9);
        let mut bad = proj.clone();
        bad.size_px = [0, 5];
        assert!(bad.check().is_err());
        bad.size_px = [1 << 13, 1 << 13];
        assert!(bad.check().is_err());
        let mut bad = proj.clone();
        bad.pitch_mm = [f64::NAN, 1.0];
        assert!(
            render(
                &Volume::filled([1, 1, 1], Vector3::repeat(1.0), Isometry3::identity(), 1.0)
                    .unwrap(),
                &bad
            )
            .is_err()
        );
    }
}
