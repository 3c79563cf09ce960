//! `[task.motion_compensation]` → the mode-3 corrector
//! ([`crate::control::motion_compensation`]): the target, the correlation model, the
//! predictor, the latency calibration and the sensors they read.

use crate::bounds::{self, fmt_num};
use crate::control::motion_compensation::{
    Correlation, LatencyCalibration, MotionCompensation, Surrogate,
};
use crate::model::{Carrier, TaskKind, TaskModel};
use crate::motion::double_correlation::PhaseTargets;
use crate::motion::predictors::Params;
use crate::motion::updater::ModelKind;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::{CorrelationModelSpec, MotionCompensationSection, SurrogateSpec};
use crate::sensors::SensorKind;

use super::{StackInputs, sensor_of, tracked_tool};

/// The mode-3 corrector of a task's `[task.motion_compensation]` table at `at`; None,
/// with the problems, when it cannot run.
pub(super) fn motion_compensation(
    c: &mut Checker,
    at: &KeyPath,
    m: &MotionCompensationSection,
    task: &TaskModel,
    inputs: &StackInputs<'_>,
) -> Option<MotionCompensation> {
    let tracker = sensor_of(
        c,
        at.key("tracker"),
        m.tracker.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Optical(_)),
        ("a", "tracker"),
    );
    let imager = sensor_of(
        c,
        at.key("imager"),
        m.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Xray(_)),
        ("an", "imager"),
    );
    let mut ok = c.within(
        at.key("target_xyz_m"),
        &m.target_xyz_m,
        bounds::MAX_LENGTH_M,
        "m",
    );
    let degree_ok = c.count_within(at.key("degree"), m.degree, 1..=5, "must be from 1 to 5");
    ok &= degree_ok;
    let buffer = m.buffer.unwrap_or(if m.model == CorrelationModelSpec::Svr {
        40
    } else {
        15
    });
    ok &= c.count_within(
        at.key("buffer"),
        buffer,
        2..=500,
        "must be from 2 to 500 pairs",
    );
    ok &= c.count_within(
        at.key("min_pairs"),
        m.min_pairs,
        1..=buffer,
        format!("must be from 1 to buffer = {buffer}"),
    );
    let position = m.surrogate == SurrogateSpec::Position;
    let model = match m.model {
        CorrelationModelSpec::TwoPoint => ModelKind::TwoPoint,
        CorrelationModelSpec::PiecewiseLinear => ModelKind::PiecewiseLinear,
        // The position's other coordinates enter linearly, as the velocity does.
        CorrelationModelSpec::Poly if m.velocity || position => ModelKind::PolynomialPlus(m.degree),
        CorrelationModelSpec::Poly => ModelKind::Polynomial(m.degree),
        CorrelationModelSpec::Affine => ModelKind::Affine,
        CorrelationModelSpec::TwoPoly => ModelKind::TwoBranch(m.degree, 0.1),
        CorrelationModelSpec::Svr => ModelKind::Svr {
            gamma: m.svr_gamma,
            c: m.svr_c,
            epsilon: m.svr_epsilon_mm,
        },
        // The targets come from the imager's 4D CT, below.
        CorrelationModelSpec::Double => ModelKind::Affine,
    };
    if position
        && matches!(
            m.model,
            CorrelationModelSpec::TwoPoint
                | CorrelationModelSpec::PiecewiseLinear
                | CorrelationModelSpec::TwoPoly
                | CorrelationModelSpec::Double
        )
    {
        c.problems.push(Problem::at(
            at.key("surrogate"),
            "\"position\"",
            format!(
                "needs a model of several features (poly, affine or svr); `{}` reads the principal coordinate only",
                serde_json::to_value(m.model)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default()
            ),
        ));
        ok = false;
    }
    if m.model == CorrelationModelSpec::TwoPoly && !m.velocity {
        c.problems.push(Problem::at(
            at.key("velocity"),
            "false",
            "two_poly chooses its branch by the breathing direction: it needs velocity = true",
        ));
        ok = false;
    }
    if m.model == CorrelationModelSpec::Svr {
        ok &= c.positive_max(at.key("svr_gamma"), m.svr_gamma, 1e6, "")
            & c.positive_max(at.key("svr_c"), m.svr_c, 1e9, "")
            & c.positive_max(at.key("svr_epsilon_mm"), m.svr_epsilon_mm, 1e3, "mm");
    }
    let mut params = Params::defaults(m.prediction.method);
    for (key, value) in m.prediction.given() {
        if let Some(v) = value
            && let Err(e) = params.set_for(m.prediction.method, key, v)
        {
            c.problems
                .push(Problem::num(at.key("prediction").key(key), v, e));
            ok = false;
        }
    }
    ok &= c.positive_max(at.key("residual_alarm_mm"), m.residual_alarm_mm, 1e3, "mm");
    let period_s = 1.0 / task.rate_hz;
    let robot = &inputs.robots[task.device.index()];
    let device_lag_s = match m.device_latency_ms {
        Some(ms) => {
            ok &= c.non_negative_max(at.key("device_latency_ms"), ms, 1e4, "ms");
            ms * 1e-3
        }
        None => {
            period_s
                + robot.servo.latency_ticks as f64 / inputs.physics_hz
                + 1.0 / robot.servo.omega_rad_s.max(1e-9)
        }
    };
    let calibration_tool = m.latency_calibration.as_ref().and_then(|l| {
        let key = at.key("latency_calibration");
        let window_ok = if (5.0..=600.0).contains(&l.window_s) {
            true
        } else {
            c.problems.push(Problem::num(
                key.key("window_s"),
                l.window_s,
                "must be from 5 to 600 s",
            ));
            false
        };
        let among = tracked_tool(c, &key.key("tool"), &l.tool, tracker, inputs)?;
        let carried = inputs
            .tools
            .iter()
            .find(|t| t.id == l.tool)
            .is_some_and(|t| t.carrier == Carrier::Flange(task.device));
        if !carried {
            c.problems.push(Problem::at(
                key.key("tool"),
                format!("\"{}\"", l.tool),
                format!(
                    "is not carried by the task's robot `{}`: the calibration compares the device's commanded and tracked motion",
                    inputs.robot_ids.get(task.device.index()).copied().unwrap_or("?")
                ),
            ));
        }
        (window_ok && carried).then_some(LatencyCalibration {
            tool: among,
            window_s: l.window_s,
        })
    });
    if m.latency_calibration.is_some() && calibration_tool.is_none() {
        ok = false;
    }
    let (tracker, imager) = (tracker?, imager?);
    let SensorKind::Optical(o) = &inputs.sensors[tracker.index()].kind else {
        return None;
    };
    let structure_id = |i: usize| {
        inputs
            .patient
            .and_then(|p| p.structures.get(i))
            .map_or("?", |s| s.id.as_str())
    };
    let markers: Vec<usize> = match &m.markers {
        None => (0..o.markers.len()).collect(),
        Some(names) => {
            let mut out = Vec::new();
            for (k, name) in names.iter().enumerate() {
                match o.markers.iter().position(|&i| structure_id(i) == name) {
                    Some(j) => out.push(j),
                    None => {
                        let watched: Vec<&str> =
                            o.markers.iter().map(|&i| structure_id(i)).collect();
                        c.problems.push(Problem::at(
                            at.key("markers").index(k),
                            format!("\"{name}\""),
                            format!(
                                "is not a marker tracker `{}` watches (markers: {})",
                                inputs.sensors[tracker.index()].id,
                                if watched.is_empty() {
                                    "none".to_string()
                                } else {
                                    watched.join(", ")
                                }
                            ),
                        ));
                        ok = false;
                    }
                }
            }
            out
        }
    };
    if markers.is_empty() && ok {
        let why = if m.markers.is_some() {
            "is empty: the surrogate needs at least one of the tracker's markers".to_string()
        } else {
            format!(
                "tracker `{}` watches no patient marker: the surrogate needs at least one (a [patient] with skin markers)",
                inputs.sensors[tracker.index()].id
            )
        };
        c.problems.push(Problem::missing(at.key("markers"), why));
        ok = false;
    }
    let tracker_model = &inputs.sensors[tracker.index()];
    // A reading is on average half a tracker period old when a control tick reads it, plus
    // the tracker's latency.
    let nominal_age_s = (tracker_model.latency_ticks as f64
        + 0.5 * tracker_model.schedule.period_ticks())
        / inputs.physics_hz;
    let target = nalgebra::Point3::from(m.target_xyz_m);
    // A replicator carries the surgeon's motion, not beams: the target is the tissue point
    // it moves with (mode 5 + 3).
    if ok && let TaskKind::Cartesian(plan) = &task.kind {
        // Every beam of the plan must pass through the planned target (the tool's z axis).
        // (The first pose is the initial one, where the arm starts, not a beam.)
        for (t_s, pose) in plan.poses.iter().skip(1) {
            let axis = pose.rotation * nalgebra::Vector3::z();
            let d = target - nalgebra::Point3::from(pose.translation.vector);
            let miss = (d - axis * d.dot(&axis)).norm();
            if miss > 1e-3 {
                c.problems.push(Problem::at(
                    at.key("target_xyz_m"),
                    format!("{:?}", m.target_xyz_m),
                    format!(
                        "is {:.2} mm off the beam axis (the tool's z axis) of the waypoint at t = {} s: every planned beam must pass through the target",
                        miss * 1e3,
                        fmt_num(*t_s)
                    ),
                ));
                ok = false;
                break;
            }
        }
    }
    let imager_model = &inputs.sensors[imager.index()];
    let xray = match &imager_model.kind {
        SensorKind::Xray(x) => Some(x.as_ref()),
        _ => None,
    };
    let four_d_ct = xray.and_then(|x| x.four_d_ct.as_ref());
    let mut target_from_fiducials = nalgebra::Vector3::zeros();
    let correlation = match (m.model, four_d_ct) {
        (CorrelationModelSpec::Double, Some(ct)) => {
            let marked = ct
                .marked_targets(target)
                .into_iter()
                .map(|p| p * 1e3)
                .collect();
            match PhaseTargets::new(marked) {
                Ok(t) => Some(Correlation::Double(t)),
                Err(e) => {
                    c.problems.push(Problem::missing(
                        at.key("model"),
                        format!("the 4D CT's marked targets cannot be interpolated: {e}"),
                    ));
                    None
                }
            }
        }
        (CorrelationModelSpec::Double, None) => {
            c.problems.push(Problem::at(
                at.key("model"),
                "\"double\"",
                format!(
                    "needs a marker-less imager: imager `{}` has no four_d_ct to match its images with",
                    imager_model.id
                ),
            ));
            None
        }
        (_, Some(_)) => {
            c.problems.push(Problem::at(
                at.key("model"),
                serde_json::to_string(&m.model).unwrap_or_default(),
                format!(
                    "needs the target from fiducials, but imager `{}` is marker-less (four_d_ct): use model = \"double\"",
                    imager_model.id
                ),
            ));
            None
        }
        (_, None) => {
            // The fiducials where the plan (the anatomy at rest) has them.
            let fiducials: Vec<nalgebra::Vector3<f64>> = match (xray, inputs.patient) {
                (Some(x), Some(p)) => x
                    .fiducials
                    .iter()
                    .map(|&i| {
                        (p.world_from_patient * p.structures[i].patient_from_rest)
                            .translation
                            .vector
                    })
                    .collect(),
                _ => Vec::new(),
            };
            if fiducials.is_empty() {
                c.problems.push(Problem::missing(
                    at.key("imager"),
                    format!(
                        "imager `{}` locates no fiducial: the correlation model needs the target from x-ray images (a [patient] whose anatomy has fiducials)",
                        imager_model.id
                    ),
                ));
                None
            } else {
                let centroid =
                    fiducials.iter().sum::<nalgebra::Vector3<f64>>() / fiducials.len() as f64;
                target_from_fiducials = target.coords - centroid;
                Some(Correlation::Direct(model))
            }
        }
    };
    let correlation = correlation?;
    ok.then(|| MotionCompensation {
        tracker,
        markers,
        imager,
        plan_target: target,
        target_from_fiducials,
        model: correlation,
        velocity: m.velocity,
        buffer,
        min_pairs: m.min_pairs,
        update: m.update,
        alarm_mm: m.residual_alarm_mm,
        method: m.prediction.method,
        params,
        period_s,
        device_lag_s,
        nominal_age_s,
        tick_s: 1.0 / inputs.physics_hz,
        calibration: calibration_tool,
        surrogate: if position {
            Surrogate::Position
        } else {
            Surrogate::Principal
        },
    })
}
