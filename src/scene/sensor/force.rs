//! `[[force_sensor]]` sections → force/torque sensors at a robot's flange
//! ([`crate::sensors::force`]).

use nalgebra::{Point3, Vector3};

use crate::ids::RobotId;
use crate::model::RobotModel;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::sensors::force::ForceTorqueSensor;
use crate::sensors::{SensorKind, SensorModel};

use super::{Cadence, Timing, timing};
use crate::scene::check::Checker;

/// `[[force_sensor]]` entries → sensors.
pub(in crate::scene) fn compile_force_sensors(
    c: &mut Checker,
    file: &Parsed,
    physics_hz: f64,
    gravity_z: f64,
    robots: &[RobotModel],
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<SensorModel> {
    let mut out = Vec::new();
    for (i, f) in &file.force_sensor {
        let fp = KeyPath::root().key("force_sensor").index(*i);
        c.id(fp.key("id"), &f.id, ids);
        let timing = timing(
            c,
            &fp,
            &Timing {
                cadence: Cadence::Rate {
                    rate_hz: f.rate_hz,
                    max_hz: 10_000.0,
                },
                latency_ms: f.latency_ms,
                max_latency_ms: 1e3,
                dropout: None,
            },
            physics_hz,
            f64::INFINITY,
        );
        let mut ok = c.non_negative_max(fp.key("noise_n"), f.noise_n, 1e3, "N")
            & c.non_negative_max(fp.key("noise_nm"), f.noise_nm, 1e3, "N·m")
            & c.non_negative_max(fp.key("payload_kg"), f.payload_kg, 100.0, "kg")
            & c.within(fp.key("payload_centre_mm"), &f.payload_centre_mm, 1e4, "mm");
        let robot = robots.iter().position(|r| r.id == f.robot);
        if robot.is_none() {
            ok = false;
            if !rejected.contains(&f.robot) {
                c.problems.push(Problem::at(
                    fp.key("robot"),
                    format!("\"{}\"", f.robot),
                    "no robot has this id",
                ));
            }
        }
        match (timing, robot, ok) {
            (Some(t), Some(r), true) => out.push(t.sensor(
                f.id.clone(),
                SensorKind::ForceTorque(Box::new(ForceTorqueSensor {
                    robot: RobotId::from_index(r),
                    payload_kg: f.payload_kg,
                    payload_centre_m: Point3::from(Vector3::from(f.payload_centre_mm) * 1e-3),
                    gravity: Vector3::new(0.0, 0.0, gravity_z),
                    noise_n: f.noise_n,
                    noise_nm: f.noise_nm,
                })),
            )),
            _ => rejected.push(f.id.clone()),
        }
    }
    out
}
