//! The C-arm's x-ray imager (book §3.5 and §5.1; spec registration.md §2.5): its source and
//! detector ride on the C-arm robot, so each exposure images along the beam where the C-arm
//! actually is. The beam frame S5 (the flange) gives O5, the midpoint of source and
//! detector, and the beam axis u (its z); the source is at `O5 − (f/2)u`, the detector's
//! centre at `O5 + (f/2)u`, its columns along x5. A single view localises nothing in 3-D:
//! a shot carries its image only.

use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::clock::Tick;
use crate::ids::RobotId;
use crate::imaging::drr::Projection;
use crate::room::view::RoomView;

use super::xray::XrayShot;
use super::xray_image::{ImageSpec, RadiopaqueBody, image_scene, room_scene};
use super::{Reading, Sample, Sensor, SensorRngs};

/// A C-arm imager's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct CArmImager {
    /// The C-arm robot.
    pub robot: RobotId,
    /// Source–detector distance f (m).
    pub sid_m: f64,
    /// Square detector side (m).
    pub detector_m: f64,
    /// How it images.
    pub image: ImageSpec,
    /// The room's radiopaque bodies.
    pub bodies: Vec<RadiopaqueBody>,
    /// Its image intensifier's distortion and calibration disk, if modelled.
    pub distortion: Option<IntensifierDistortion>,
}

/// An image intensifier's distortion (spec registration.md §2.7 [A], book Example 5.7):
/// pincushion `k1 x r²` and an S-distortion `s (−y, x) r / r_max` with
/// `s = s_max sin θ5`, which changes as the C turns; a calibration disk of 11 × 11 crosses
/// at 20 mm pitch on the detector, detected with Gaussian noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntensifierDistortion {
    /// k1 (mm⁻²).
    pub k1_per_mm2: f64,
    /// s_max.
    pub s_max: f64,
    /// σ of each cross's detection (px).
    pub disk_noise_px: f64,
}

impl CArmImager {
    /// The projection (world mm) of the beam frame `world_from_beam` (S5).
    pub fn projection(&self, world_from_beam: &Isometry3<f64>) -> Projection {
        let n = self.image.size_px;
        Projection::c_arm(
            Point3::from(world_from_beam.translation.vector * 1e3),
            Unit::new_normalize(world_from_beam.rotation * Vector3::z()),
            Unit::new_normalize(world_from_beam.rotation * Vector3::x()),
            self.sid_m * 1e3,
            [n, n],
            self.detector_m * 1e3 / n as f64,
        )
    }
}

/// What the intensifier makes of an exact image: the image seen through the distortion at
/// orbital angle `theta5`, and the disk's crosses where they appear, detected with noise.
fn distort(
    image: &mut super::xray_image::XrayImage,
    d: &IntensifierDistortion,
    theta5: f64,
    noise: &mut impl rand::Rng,
) {
    use crate::registration::carm_calibration::{
        Distortion, calibration_grid, warp_detector_image,
    };
    use rand_distr::{Distribution, StandardNormal};
    let field = Distortion::of_intensifier(d.k1_per_mm2, d.s_max, theta5);
    let p = &image.projection;
    image.attenuation = warp_detector_image(&image.attenuation, p.principal_px, p.pitch_mm, |x| {
        field.invert(x)
    });
    let half = [
        p.principal_px[0] * p.pitch_mm[0],
        p.principal_px[1] * p.pitch_mm[1],
    ];
    image.disk = calibration_grid()
        .into_iter()
        .filter_map(|g| {
            let seen = field.apply(&g);
            let (a, b): (f64, f64) = (StandardNormal.sample(noise), StandardNormal.sample(noise));
            let detected = seen
                + nalgebra::Vector2::new(a * p.pitch_mm[0], b * p.pitch_mm[1]) * d.disk_noise_px;
            // Crosses beyond the detector's edge are not seen.
            (detected.x.abs() < half[0] && detected.y.abs() < half[1]).then_some((g, detected))
        })
        .collect();
}

impl Sensor for CArmImager {
    fn capabilities(&self) -> super::Capabilities {
        super::Capabilities {
            tracks: false,
            localises: false,
            images: Some(super::Images {
                views: 1,
                spec: self.image,
            }),
        }
    }

    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        rngs: &mut SensorRngs,
        spare: Option<Reading>,
    ) -> Sample<Reading> {
        let mut shot = XrayShot::emptied(spare);
        let scene = room_scene(view, &self.bodies);
        if !scene.is_empty() {
            let projection = self.projection(&view.world_from_flange(self.robot));
            image_scene(
                &scene,
                [projection],
                &self.image,
                &mut rngs.image,
                &mut shot.images,
            );
            if let Some(d) = &self.distortion {
                // The orbital joint (θ5) sets the S-distortion.
                let theta5 = view.joints(self.robot).get(4).copied().unwrap_or(0.0);
                for image in &mut shot.images {
                    distort(image, d, theta5, &mut rngs.noise);
                }
            }
        }
        Sample::Ok(Reading::Xray(shot))
    }

    /// Each acquisition is an exposure.
    fn report(
        &self,
        id: crate::ids::SensorId,
        reading: &Reading,
        _seen: &mut Vec<bool>,
        events: &mut Vec<crate::events::RunEvent>,
    ) {
        if let Reading::Xray(shot) = reading {
            events.push(crate::events::RunEvent::XrayTaken {
                sensor: id,
                fiducials_seen: None,
                phase: None,
                images: shot.images.len(),
            });
        }
    }
}
