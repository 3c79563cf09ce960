//! A force/torque sensor between a robot's flange and its tool (book §9.2; spec
//! planning-replication-control.md §3.3): it measures every load beyond it — the tissue's
//! contact force at the tip, the hand's push on the handle, the tool's own weight — as one
//! wrench about the sensor's origin (the flange), in the sensor's frame, with Gaussian noise
//! per axis. The contact force follows the documented model of [`crate::room::load`].
//! Controllers subtract the payload's weight themselves (spec §3.3, TV-31).

use nalgebra::{Point3, Vector3};
use rand_distr::{Distribution, StandardNormal};

use crate::clock::Tick;
use crate::ids::RobotId;
use crate::room::view::RoomView;

use super::{Reading, Sample, Sensor, SensorRngs};

/// A force/torque sensor's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceTorqueSensor {
    /// The robot it is mounted on (between its flange and its tool).
    pub robot: RobotId,
    /// The mass beyond it (kg): the tool.
    pub payload_kg: f64,
    /// The tool's centre of mass in the flange frame (m).
    pub payload_centre_m: Point3<f64>,
    /// Gravity (world, m/s²).
    pub gravity: Vector3<f64>,
    /// Force noise σ per axis (N).
    pub noise_n: f64,
    /// Moment noise σ per axis (N·m).
    pub noise_nm: f64,
}

/// What a force/torque sensor reads: the wrench about its origin, in its frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchReading {
    /// Force (N).
    pub force: Vector3<f64>,
    /// Moment about the sensor origin (N·m).
    pub moment: Vector3<f64>,
}

impl ForceTorqueSensor {
    /// The true wrench on the sensor now (world frame, about the flange origin): the tip's
    /// contact, the hand's push at the tool point, the payload's weight.
    pub fn true_wrench(&self, view: &RoomView<'_>) -> (Vector3<f64>, Vector3<f64>) {
        let flange = view.world_from_flange(self.robot);
        let tool = view.world_from_tool(self.robot);
        let o = Point3::from(flange.translation.vector);
        let tip = Point3::from(tool.translation.vector);
        let load = view.load(self.robot);
        let weight = self.gravity * self.payload_kg;
        let com = flange * self.payload_centre_m;
        let contact = load.contact_force();
        let force = contact + load.hand_force + weight;
        let moment = (tip - o).cross(&contact)
            + (tip - o).cross(&load.hand_force)
            + load.hand_moment
            + (com - o).cross(&weight);
        (force, moment)
    }
}

impl Sensor for ForceTorqueSensor {
    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        rngs: &mut SensorRngs,
        _spare: Option<Reading>,
    ) -> Sample<Reading> {
        let (f, m) = self.true_wrench(view);
        let r = view.world_from_flange(self.robot).rotation.inverse();
        let mut force = r * f;
        let mut moment = r * m;
        for (v, s) in [(&mut force, self.noise_n), (&mut moment, self.noise_nm)] {
            if s > 0.0 {
                for x in v.iter_mut() {
                    let g: f64 = StandardNormal.sample(&mut rngs.noise);
                    *x += s * g;
                }
            }
        }
        Sample::Ok(Reading::Wrench(WrenchReading { force, moment }))
    }
}
