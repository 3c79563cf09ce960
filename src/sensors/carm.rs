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

/// The C-arm's detector as the software knows it: the marker's calibration and the pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct CArmDetector {
    /// `marker_from_detector` (mm): the detector frame S0 has its origin at the detector's
    /// centre, x along the columns, y along the rows, z = x × y away from the source.
    pub marker_from_detector_mm: Isometry3<f64>,
    /// Pixels per side.
    pub size_px: [usize; 2],
    /// Pixel pitch (mm).
    pub pitch_mm: f64,
    /// The focal length the C-arm's data give (mm).
    pub nominal_focal_mm: f64,
}

impl CArmDetector {
    /// The C-arm's projection in the marker's frame (mm) for focal length `f_mm`: the
    /// detector where the calibration puts it, the source `f_mm` in front of it.
    pub fn view_in_marker(&self, f_mm: f64) -> Projection {
        let d = &self.marker_from_detector_mm;
        let u = d.rotation * Vector3::z_axis();
        let col = d.rotation * Vector3::x_axis();
        let centre = d * Point3::origin();
        Projection::c_arm(
            centre - u.into_inner() * (f_mm / 2.0),
            u,
            col,
            f_mm,
            self.size_px,
            self.pitch_mm,
        )
    }
}

/// A C-arm imager's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct CArmImager {
    /// The C-arm robot.
    pub robot: RobotId,
    /// Source–detector distance f (m).
    pub sid_m: f64,
    /// The source–detector distance the C-arm's data give (m): what the software assumes
    /// until a calibration measures it.
    pub sid_nominal_m: f64,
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
    /// The detector as the software knows it through a marker mounted on the flange at
    /// `beam_from_marker` (its calibration `^Marker T_S0`, spec §2.5, known exactly): the
    /// detector frame S0 at the detector's centre, x along the columns, y along the rows,
    /// z away from the source; the nominal focal length.
    pub fn detector(&self, beam_from_marker: &Isometry3<f64>) -> CArmDetector {
        let truth = self.projection(&Isometry3::identity());
        let [col, row] = truth.axes;
        let rotation = nalgebra::UnitQuaternion::from_basis_unchecked(&[
            col.into_inner(),
            row.into_inner(),
            col.cross(&row),
        ]);
        let beam_from_detector_mm = Isometry3::from_parts(
            nalgebra::Translation3::from(truth.detector_centre_mm.coords),
            rotation,
        );
        let marker_from_beam_mm = crate::math::isometry_mm(beam_from_marker).inverse();
        CArmDetector {
            marker_from_detector_mm: marker_from_beam_mm * beam_from_detector_mm,
            size_px: truth.size_px,
            pitch_mm: truth.pitch_mm[0],
            nominal_focal_mm: self.sid_nominal_m * 1e3,
        }
    }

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

/// A shot's image corrected by its calibration disk (spec §2.7, Example 5.7): the cubic
/// polynomial D̂ with D̂(cross on the disk) ≈ where it was detected, and the image resampled
/// at D̂ of each pixel, so that it is the exact projection again. Fewer than 10 crosses, or
/// crosses that fit no polynomial, leave the image as it is.
pub fn undistort(image: &mut super::xray_image::XrayImage) {
    use crate::registration::carm_calibration::warp_detector_image;
    use crate::registration::deformation::Poly3LeastSquares;
    if image.disk.len() < 10 {
        return;
    }
    let (nominal, detected): (Vec<_>, Vec<_>) = image.disk.iter().copied().unzip();
    let Ok(field) = Poly3LeastSquares::fit(&nominal, &detected) else {
        return;
    };
    let p = &image.projection;
    image.attenuation = warp_detector_image(&image.attenuation, p.principal_px, p.pitch_mm, |x| {
        field.apply(x)
    });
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The detector a marker's calibration gives, with the true focal length, is the
    /// imager's own projection wherever the C-arm is; with another focal length the
    /// detector stays and only the source moves.
    #[test]
    fn the_marker_calibrated_detector_reproduces_the_imagers_projection() {
        let imager = CArmImager {
            robot: RobotId::from_index(0),
            sid_m: 1.0,
            sid_nominal_m: 0.98,
            detector_m: 0.3,
            image: ImageSpec {
                size_px: 128,
                photons_per_px: 0.0,
                blur_px: 0.0,
                mu_water_per_mm: 0.02,
            },
            bodies: Vec::new(),
            distortion: None,
        };
        let beam_from_marker = crate::math::pose_from_xyz_rpy([0.05, -0.2, 0.6], [0.3, -0.2, 1.1]);
        let world_from_beam = crate::math::pose_from_xyz_rpy([0.1, 0.4, 0.9], [2.0, 0.5, -1.0]);
        let d = imager.detector(&beam_from_marker);
        assert_eq!(d.nominal_focal_mm, 980.0);
        let world_from_marker_mm = crate::math::isometry_mm(&(world_from_beam * beam_from_marker));
        let moved = |f: f64| {
            crate::registration::drr_registration::projection_moved(
                &d.view_in_marker(f),
                &world_from_marker_mm,
            )
        };
        let truth = imager.projection(&world_from_beam);
        let p = moved(1000.0);
        assert!((p.source_mm - truth.source_mm).norm() < 1e-9);
        assert!((p.detector_centre_mm - truth.detector_centre_mm).norm() < 1e-9);
        for k in 0..2 {
            assert!((p.axes[k].into_inner() - truth.axes[k].into_inner()).norm() < 1e-12);
        }
        let short = moved(980.0);
        assert!((short.detector_centre_mm - truth.detector_centre_mm).norm() < 1e-9);
        assert!(((short.source_mm - truth.source_mm).norm() - 20.0).abs() < 1e-9);
    }
}
