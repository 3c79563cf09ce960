//! The frame-contact sensor of a stereotaxic frame (control spec §4.3, "a simulated
//! frame-contact sensor"): gauges at the frame base's clamps measure how far each clamp
//! point has moved from where it was clamped (at tick 0), with Gaussian noise per axis; the
//! reading is the largest displacement. A frame that slips on the couch, or a head that
//! moves the frame with it, shows here before anything else sees it.

use nalgebra::{Isometry3, Vector3};
use rand_distr::{Distribution, StandardNormal};

use crate::clock::Tick;
use crate::ids::BodyId;
use crate::room::view::RoomView;

use super::{Reading, Sample, Sensor, SensorRngs};

/// A frame-contact sensor's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameContactSensor {
    /// The body the frame is fixed to.
    pub body: BodyId,
    /// `body_from_frame` (m).
    pub body_from_frame: Isometry3<f64>,
    /// `world_from_frame` where the frame was clamped (m).
    pub world_from_clamped: Isometry3<f64>,
    /// The clamp points (frame m).
    pub points_m: Vec<Vector3<f64>>,
    /// Noise σ per axis (m).
    pub noise_m: f64,
}

impl Sensor for FrameContactSensor {
    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        rngs: &mut SensorRngs,
        _spare: Option<Reading>,
    ) -> Sample<Reading> {
        let now = view.body_pose(self.body) * self.body_from_frame;
        let mut worst = 0.0f64;
        for mut d in
            crate::room::frame::clamp_displacements(&self.points_m, &self.world_from_clamped, &now)
        {
            if self.noise_m > 0.0 {
                for x in d.iter_mut() {
                    let g: f64 = StandardNormal.sample(&mut rngs.noise);
                    *x += self.noise_m * g;
                }
            }
            worst = worst.max(d.norm());
        }
        Sample::Ok(Reading::FrameContact {
            displacement_m: worst,
        })
    }
}
