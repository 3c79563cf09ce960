//! `[[task]] executor = "master_console"` and `"replication"` → mode 5's two tasks
//! ([`crate::control::replication`]): the console's tremor filter, clutch pedal and force
//! feedback, the replicator's scaling and mapping, resolved once the sensors and the inputs
//! exist (placeholders until then, as for the virtual wall).

use nalgebra::{UnitQuaternion, Vector3};

use crate::control::TaskKind;
use crate::control::replication::{ConsolePlan, Feedback, ReplicationPlan, TremorFilterKind};
use crate::ids::{SensorId, TaskId};
use crate::inputs::{InputKind, InputModel};
use crate::model::{RobotModel, TaskModel};
use crate::motion::replication::Scaling;
use crate::motion::tremor::{Regressor, default_gains};
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{RegressorSpec, TaskSection, TremorFilterSpec};
use crate::sensors::{SensorKind, SensorModel};

/// A console's placeholder.
pub(super) fn console_placeholder() -> ConsolePlan {
    ConsolePlan {
        filter: TremorFilterKind::Off,
        delta_safe_m: 5e-4,
        clutch: None,
        feedback: None,
        tool_from_master: UnitQuaternion::identity(),
        gravity: None,
    }
}

/// A replicator's placeholder.
pub(super) fn replication_placeholder(period_s: f64) -> ReplicationPlan {
    ReplicationPlan {
        master: TaskId(0),
        scaling: Scaling {
            scale: 0.1,
            tool_from_master: UnitQuaternion::identity(),
        },
        max_speed_m_s: 0.05,
        period_s,
        compensate: true,
    }
}

fn rotation(deg: [f64; 3]) -> UnitQuaternion<f64> {
    let r = deg.map(f64::to_radians);
    UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
}

/// Fills every console and replicator; the devices of those that fail go to `rejected`.
#[allow(clippy::too_many_arguments)]
pub(super) fn resolve(
    c: &mut Checker,
    file: &Parsed,
    tasks: &mut [TaskModel],
    robots: &[RobotModel],
    sensors: &[SensorModel],
    inputs: &[InputModel],
    gravity_z: f64,
    rejected: &mut Vec<String>,
) {
    for (i, entry, _) in &file.task {
        let tp = KeyPath::root().key("task").index(*i);
        let device = entry.device();
        let Some(k) = tasks
            .iter()
            .position(|t| robots[t.device.index()].id == device)
        else {
            continue;
        };
        let rate = tasks[k].rate_hz;
        let dev = tasks[k].device;
        let master = match entry {
            TaskSection::Replication(t) => tasks.iter().position(|x| {
                robots[x.device.index()].id == t.replication.master
                    && matches!(x.kind, TaskKind::Console(_))
            }),
            _ => None,
        };
        let ok = match (entry, &mut tasks[k].kind) {
            (TaskSection::Console(t), TaskKind::Console(plan)) => {
                let at = tp.key("master_console");
                let s = &t.master_console;
                let mut ok = c.positive_max(at.key("delta_safe_mm"), s.delta_safe_mm, 100.0, "mm")
                    & c.within(at.key("map_rpy_deg"), &s.map_rpy_deg, 360.0, "deg");
                plan.filter = match s.filter {
                    TremorFilterSpec::Off => TremorFilterKind::Off,
                    TremorFilterSpec::Bands => {
                        ok &=
                            c.count_within(at.key("levels"), s.levels, 1..=12, "has 1 to 12 bands");
                        ok &= c.positive_max(at.key("f_lo_hz"), s.f_lo_hz, 1e4, "Hz");
                        let gains = match &s.gains {
                            Some(g) => {
                                ok &= c.count_within(
                                    at.key("gains"),
                                    g.len(),
                                    s.levels..=s.levels,
                                    format!("gives one gain per band ({} bands)", s.levels),
                                );
                                for (j, v) in g.iter().enumerate() {
                                    ok &= c.non_negative_max(at.key("gains").index(j), *v, 1.0, "");
                                }
                                g.clone()
                            }
                            None if ok => default_gains(s.levels, rate, s.f_lo_hz),
                            None => Vec::new(),
                        };
                        TremorFilterKind::Bands(gains)
                    }
                    TremorFilterSpec::Regression => {
                        ok &= c.count_within(
                            at.key("window"),
                            s.window,
                            3..=10_000,
                            "has 3 to 10000 samples",
                        );
                        ok &= c.positive_max(at.key("delta_mm"), s.delta_mm, 1e3, "mm");
                        TremorFilterKind::Regression {
                            window: s.window,
                            delta: s.delta_mm * 1e-3,
                            regressor: match s.regressor {
                                RegressorSpec::Line => Regressor::Polynomial(1),
                                RegressorSpec::Quadratic => Regressor::Polynomial(2),
                                RegressorSpec::Svr => Regressor::Svr {
                                    kernel: crate::motion::svr::Kernel::Linear,
                                    c: 100.0,
                                    epsilon: 1e-6,
                                },
                            },
                        }
                    }
                };
                plan.delta_safe_m = s.delta_safe_mm * 1e-3;
                plan.tool_from_master = rotation(s.map_rpy_deg);
                plan.gravity = s
                    .gravity_compensation
                    .then_some(Vector3::new(0.0, 0.0, gravity_z));
                plan.clutch = match &s.clutch {
                    None => None,
                    Some(id) => match inputs.iter().position(|x| &x.id == id) {
                        Some(ch) if inputs[ch].kind == InputKind::Switch => Some(ch),
                        _ => {
                            c.problems.push(Problem::at(
                                at.key("clutch"),
                                format!("\"{id}\""),
                                "no clutch pedal has this id (a [[hand]] with clutch_s has `<hand>.clutch`)",
                            ));
                            ok = false;
                            None
                        }
                    },
                };
                plan.feedback = match &s.feedback {
                    None => None,
                    Some(f) => {
                        let fp = at.key("feedback");
                        ok &= c.non_negative_max(fp.key("gain"), f.gain, 1e3, "");
                        match sensors.iter().position(|x| x.id == f.force_sensor) {
                            Some(k) => match &sensors[k].kind {
                                SensorKind::ForceTorque(ft) => Some(Feedback {
                                    sensor: SensorId::from_index(k),
                                    replicator: ft.robot,
                                    replicator_model: std::sync::Arc::new(
                                        robots[ft.robot.index()].clone(),
                                    ),
                                    gain: f.gain,
                                    payload_weight: ft.gravity * ft.payload_kg,
                                }),
                                _ => {
                                    c.problems.push(Problem::at(
                                        fp.key("force_sensor"),
                                        format!("\"{}\"", f.force_sensor),
                                        "not a force sensor",
                                    ));
                                    ok = false;
                                    None
                                }
                            },
                            None => {
                                if !rejected.contains(&f.force_sensor) {
                                    c.problems.push(Problem::at(
                                        fp.key("force_sensor"),
                                        format!("\"{}\"", f.force_sensor),
                                        "no force sensor has this id",
                                    ));
                                }
                                ok = false;
                                None
                            }
                        }
                    }
                };
                if robots[dev.index()].guided_by.is_none() {
                    c.problems.push(Problem::at(
                        tp.key("device"),
                        format!("\"{device}\""),
                        "a master console's arm is moved by a hand: give a [[hand]] holds = this robot",
                    ));
                    ok = false;
                }
                ok
            }
            (TaskSection::Replication(t), _) => {
                let _ = dev;
                let at = tp.key("replication");
                let s = &t.replication;
                let mut ok = c.positive_max(at.key("scale"), s.scale, 1.0, "")
                    & c.within(at.key("map_rpy_deg"), &s.map_rpy_deg, 360.0, "deg")
                    & c.positive_max(at.key("max_speed_mm_s"), s.max_speed_mm_s, 1e4, "mm/s");
                if master.is_none() && !rejected.contains(&s.master) {
                    c.problems.push(Problem::at(
                        at.key("master"),
                        format!("\"{}\"", s.master),
                        "no robot with a master_console task has this id",
                    ));
                }
                ok &= master.is_some();
                if let (TaskKind::Replication(plan), Some(m)) = (&mut tasks[k].kind, master) {
                    plan.master = TaskId::from_index(m);
                    plan.scaling = Scaling {
                        scale: s.scale,
                        tool_from_master: rotation(s.map_rpy_deg),
                    };
                    plan.max_speed_m_s = s.max_speed_mm_s * 1e-3;
                    plan.period_s = 1.0 / rate;
                    plan.compensate = s.compensate;
                }
                ok
            }
            _ => true,
        };
        if !ok {
            rejected.push(device.to_string());
        }
    }
}
