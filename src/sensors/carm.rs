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
