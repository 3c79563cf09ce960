//! A CT scanner's axial slices of the room (book §1.1.3 step 2, "CT/MR with 30–50
//! slices"; spec registration.md §9.3): what the room's solids (the patient's CT solids and
//! the radiopaque bodies, a stereotaxic frame's localizer rods among them) are at each pixel
//! of each slice, in HU. A slice is a slab of `thickness_mm` about its plane; each pixel
//! averages a 3 × 3 × 3 grid of points over its square and the slab (the partial-volume
//! effect that gives a rod's dot its sub-pixel centroid), and the scanner adds Gaussian
//! noise. One scan, at tick 0: the images a stereotaxic plan is made on.
//!
//! Image coordinates (what a plan on the slices is written in): pixel (u, v) of the slice at
//! offset z is the point `((u − (n−1)/2)·s, (v − (n−1)/2)·s, z)` mm of the scanner's frame,
//! u along its x (columns), v along its y (rows).

use nalgebra::{Isometry3, Point3, Vector3};
use rand_distr::{Distribution, StandardNormal};

use crate::clock::Tick;
use crate::imaging::phantom::{Part, Solid};
use crate::room::view::RoomView;

use super::xray_image::{RadiopaqueBody, room_scene};
use super::{Reading, Sample, Sensor, SensorRngs};

/// The most HU a pixel reports (metal saturates the scale, spec §9.2 "+3000 HU (clamped)").
pub const MAX_HU: f32 = 3000.0;

/// A CT scanner's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct CtScanner {
    /// `world_from_scanner` (m): slice k is the plane z = `offsets_mm[k]` of this frame.
    pub world_from_scanner: Isometry3<f64>,
    /// The slices' offsets along the scanner's z (mm).
    pub offsets_mm: Vec<f64>,
    /// Pixel side (mm).
    pub pixel_mm: f64,
    /// Pixels along each side of the square slice.
    pub size_px: usize,
    /// Slab thickness (mm).
    pub thickness_mm: f64,
    /// Noise σ per pixel (HU).
    pub noise_hu: f64,
    /// The room's radiopaque bodies.
    pub bodies: Vec<RadiopaqueBody>,
}

/// One scan: its slices, each `size_px²` HU row-major (v rows of u columns).
#[derive(Clone, Debug, PartialEq)]
pub struct CtScan {
    /// Pixels along each side.
    pub size_px: usize,
    /// Pixel side (mm).
    pub pixel_mm: f64,
    /// (offset mm, HU per pixel) per slice.
    pub slices: Vec<(f64, Vec<f32>)>,
}

impl CtScan {
    /// The scanner-frame point (mm) of pixel (u, v) of the slice at `offset_mm` (module doc).
    pub fn image_point(&self, u: f64, v: f64, offset_mm: f64) -> Point3<f64> {
        image_point(self.size_px, self.pixel_mm, u, v, offset_mm)
    }
}

/// The scanner-frame point (mm) of pixel (u, v) at `offset_mm` for `n` pixels of `s` mm.
pub fn image_point(n: usize, s: f64, u: f64, v: f64, offset_mm: f64) -> Point3<f64> {
    let c = (n as f64 - 1.0) / 2.0;
    Point3::new((u - c) * s, (v - c) * s, offset_mm)
}

/// A solid placed in the scanner frame, with its bounding sphere.
struct Placed {
    solid: Solid,
    local_from_scanner: Isometry3<f64>,
    hu: f32,
    centre: Point3<f64>,
    radius: f64,
}

impl CtScanner {
    /// The slices of `parts` (world mm, painting order: later parts replace what they
    /// overlap), noise from `noise`.
    pub fn scan(&self, parts: &[Part], noise: &mut impl rand::Rng) -> CtScan {
        let scanner_from_world_mm = crate::math::isometry_mm(&self.world_from_scanner).inverse();
        let placed: Vec<Placed> = parts
            .iter()
            .map(|p| {
                let scanner_from_local = scanner_from_world_mm * p.pose;
                Placed {
                    solid: p.solid,
                    local_from_scanner: scanner_from_local.inverse(),
                    hu: p.tissue.hu(),
                    centre: Point3::from(scanner_from_local.translation.vector),
                    radius: p.solid.half_extent().norm(),
                }
            })
            .collect();
        let (n, s, h) = (self.size_px, self.pixel_mm, self.thickness_mm);
        let slices = self
            .offsets_mm
            .iter()
            .map(|&z| {
                // The parts this slab cuts.
                let cut: Vec<&Placed> = placed
                    .iter()
                    .filter(|p| (p.centre.z - z).abs() <= p.radius + h / 2.0)
                    .collect();
                let mut hu = vec![0f32; n * n];
                let mut near: Vec<&Placed> = Vec::with_capacity(cut.len());
                for v in 0..n {
                    for u in 0..n {
                        let centre = image_point(n, s, u as f64, v as f64, z);
                        near.clear();
                        near.extend(cut.iter().copied().filter(|p| {
                            let d = centre - p.centre;
                            d.x.hypot(d.y) <= p.radius + s
                        }));
                        let mut sum = 0.0f64;
                        for dz in [-h / 3.0, 0.0, h / 3.0] {
                            for dv in [-s / 3.0, 0.0, s / 3.0] {
                                for du in [-s / 3.0, 0.0, s / 3.0] {
                                    let q = centre + Vector3::new(du, dv, dz);
                                    let mut value = crate::imaging::attenuation::Tissue::Air.hu();
                                    for p in &near {
                                        if p.solid.contains(&(p.local_from_scanner * q).coords) {
                                            value = p.hu;
                                        }
                                    }
                                    sum += f64::from(value);
                                }
                            }
                        }
                        let mut x = sum / 27.0;
                        if self.noise_hu > 0.0 {
                            let g: f64 = StandardNormal.sample(noise);
                            x += self.noise_hu * g;
                        }
                        hu[v * n + u] = (x as f32).min(MAX_HU);
                    }
                }
                (z, hu)
            })
            .collect();
        CtScan {
            size_px: n,
            pixel_mm: s,
            slices,
        }
    }
}

impl Sensor for CtScanner {
    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        rngs: &mut SensorRngs,
        _spare: Option<Reading>,
    ) -> Sample<Reading> {
        let scene = room_scene(view, &self.bodies);
        Sample::Ok(Reading::CtScan(Box::new(
            self.scan(&scene.parts, &mut rngs.image),
        )))
    }

    fn report(
        &self,
        id: crate::ids::SensorId,
        reading: &Reading,
        _seen: &mut Vec<bool>,
        events: &mut Vec<crate::events::RunEvent>,
    ) {
        if let Reading::CtScan(scan) = reading {
            events.push(crate::events::RunEvent::CtScanned {
                sensor: id,
                slices: scan.slices.len(),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imaging::attenuation::Tissue;
    use rand::SeedableRng;

    #[test]
    fn a_rod_across_a_slice_is_a_dot_at_its_crossing() {
        // A metal rod along z through (10, −5) mm, a slice at z = 2 mm of 0.5 mm pixels.
        let rod = Part::new(
            Solid::Cylinder {
                radius: 1.5,
                half_length: 50.0,
            },
            Isometry3::translation(10.0, -5.0, 0.0),
            Tissue::Metal,
        );
        let scanner = CtScanner {
            world_from_scanner: Isometry3::identity(),
            offsets_mm: vec![2.0],
            pixel_mm: 0.5,
            size_px: 64,
            thickness_mm: 1.0,
            noise_hu: 0.0,
            bodies: Vec::new(),
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let scan = scanner.scan(&[rod], &mut rng);
        let dots = crate::registration::nlocalizer::find_dots(&scan.slices[0].1, 64, 1000.0, 3);
        assert_eq!(dots.len(), 1);
        let p = scan.image_point(dots[0].centre.x, dots[0].centre.y, 2.0);
        assert!((p.x - 10.0).abs() < 0.05 && (p.y + 5.0).abs() < 0.05, "{p}");
        // Away from the rod: air.
        assert_eq!(scan.slices[0].1[0], Tissue::Air.hu());
    }
}
