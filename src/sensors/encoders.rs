//! Joint encoders of a device: the drive's joint positions, noise-free, every tick by
//! default (the servo's own latency models the command path).

use crate::clock::Tick;
use crate::ids::RobotId;
use crate::room::view::RoomView;

use super::{Reading, Sample, Sensor, SensorRngs};

/// The encoders of one robot.
#[derive(Clone, Debug, PartialEq)]
pub struct Encoders {
    /// The device read.
    pub robot: RobotId,
}

impl Sensor for Encoders {
    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        _rngs: &mut SensorRngs,
        spare: Option<Reading>,
    ) -> Sample<Reading> {
        let q = view.joints(self.robot);
        let mut buf = match spare {
            Some(Reading::Joints(v)) => v,
            _ => Vec::with_capacity(q.len()),
        };
        buf.clear();
        buf.extend_from_slice(q);
        Sample::Ok(Reading::Joints(buf))
    }
}
