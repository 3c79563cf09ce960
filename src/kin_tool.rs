//! `medrob kin`: forward and inverse kinematics of the shipped robots (or any URDF that
//! declares its closed-form model) as JSON, for a researcher's quick check. Poses are in the
//! robot's URDF root frame, metres and degrees (roll-pitch-yaw).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector3};
use serde_json::{Value, json};

use crate::kinematics::arm6::Prefs6;
use crate::kinematics::arm7::Prefs7;
use crate::kinematics::ik::within_limits;
use crate::math::pose_from_xyz_rpy;
use crate::math::rotation::Ypr;
use crate::sim::urdf::{AnalyticKind, RobotDescription};

/// A `kin` request that cannot be answered.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct KinToolError(pub String);

/// Resolves `lbr7`, `elbow6`, `carm` to the shipped URDFs, anything else as a path.
pub fn robot_file(name: &str) -> PathBuf {
    let shipped = |f: &str| {
        let local = Path::new("assets/robots").join(f);
        if local.is_file() {
            local
        } else {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("assets/robots")
                .join(f)
        }
    };
    match name {
        "lbr7" | "elbow6" | "carm" => shipped(&format!("{name}.urdf")),
        other => PathBuf::from(other),
    }
}

fn load(name: &str) -> Result<RobotDescription, KinToolError> {
    let file = robot_file(name);
    if !file.is_file() {
        return Err(KinToolError(format!(
            "--robot {name}: no such robot (lbr7, elbow6, carm, or a URDF file)"
        )));
    }
    RobotDescription::from_file(&file).map_err(|e| KinToolError(e.to_string()))
}

/// Parses `n` numbers separated by spaces or commas (`flag` names the option in errors).
pub fn parse_numbers(flag: &str, text: &str, n: usize) -> Result<Vec<f64>, KinToolError> {
    let v: Result<Vec<f64>, _> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .map(str::parse::<f64>)
        .collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        Ok(v) => Err(KinToolError(format!(
            "{flag} \"{text}\": expected {n} numbers, got {}",
            v.len()
        ))),
        Err(_) => Err(KinToolError(format!(
            "{flag} \"{text}\": not a list of numbers"
        ))),
    }
}

fn pose_json(p: &Isometry3<f64>) -> Value {
    let t = p.translation.vector;
    let (ypr, _) = Ypr::from_matrix(p.rotation.to_rotation_matrix().matrix(), 1.0, 0.0);
    let q = p.rotation.quaternion();
    json!({
        "xyz_m": [t.x, t.y, t.z],
        "rpy_deg": [ypr.alpha_x.to_degrees(), ypr.beta_y.to_degrees(), ypr.gamma_z.to_degrees()],
        "quaternion_wxyz": [q.w, q.i, q.j, q.k],
    })
}

/// `kin fk`: the flange pose for joint values in scene units (deg, m for prismatic).
pub fn fk(robot: &str, q_text: &str) -> Result<Value, KinToolError> {
    let desc = load(robot)?;
    let q = desc.q_from_scene_units(&parse_numbers("--q", q_text, desc.dof())?);
    let pose = desc
        .flange_pose(&q)
        .map_err(|e| KinToolError(e.to_string()))?;
    let lim: Vec<(f64, f64)> = desc.limits.iter().map(|l| (l.lower, l.upper)).collect();
    let mut out = json!({
        "robot": desc.name,
        "file": desc.file.display().to_string(),
        "joints": desc.joint_names,
        "q": desc.q_to_scene_units(&q),
        "within_limits": within_limits(&q, &lim),
        "flange": pose_json(&pose),
    });
    if let Some(AnalyticKind::CArm(_)) = desc.analytic.map(|a| a.kind) {
        let u = pose.rotation * Vector3::z();
        out["beam"] = json!({ "center_m": [pose.translation.x, pose.translation.y, pose.translation.z], "axis": [u.x, u.y, u.z] });
    }
    Ok(out)
}

/// `kin ik`: every closed-form solution. Arms take `pose` ("x y z roll pitch yaw", m and
/// deg, flange in the root frame) and, for the seven-joint arm, the redundancy parameter Δ
/// (deg); the C-arm takes `target` and `direction`.
pub fn ik(
    robot: &str,
    pose: Option<&str>,
    delta_deg: f64,
    target: Option<&str>,
    direction: Option<&str>,
) -> Result<Value, KinToolError> {
    let desc = load(robot)?;
    let Some(model) = desc.analytic else {
        return Err(KinToolError(format!(
            "{}: declares no closed-form model (<medrob_kinematics>)",
            desc.file.display()
        )));
    };
    let lim: Vec<(f64, f64)> = desc.limits.iter().map(|l| (l.lower, l.upper)).collect();
    let dh_from_root = model.root_from_dh_base.inverse();
    let mut sols: Vec<(Value, Vec<f64>)> = Vec::new();
    let goal: Isometry3<f64>;
    match model.kind {
        AnalyticKind::Elbow6(_) | AnalyticKind::Lbr7(_) => {
            let p = parse_numbers(
                "--pose",
                pose.ok_or_else(|| {
                    KinToolError("--pose \"x y z roll pitch yaw\" is required for an arm".into())
                })?,
                6,
            )?;
            goal = pose_from_xyz_rpy(
                [p[0], p[1], p[2]],
                [p[3].to_radians(), p[4].to_radians(), p[5].to_radians()],
            );
            let local = dh_from_root * goal;
            match model.kind {
                AnalyticKind::Elbow6(r) => {
                    for (c, q) in r.ik_all(&local, Prefs6::default()) {
                        sols.push((
                            json!({"shoulder": c.shoulder, "elbow": c.elbow, "hand": c.hand}),
                            q.to_vec(),
                        ));
                    }
                }
                AnalyticKind::Lbr7(r) => {
                    for (c, q) in r.ik_all(&local, delta_deg.to_radians(), Prefs7::default()) {
                        sols.push((json!({"shoulder": c.flags.shoulder, "elbow": c.flags.elbow, "hand": c.flags.hand, "b3": c.b3}), q.to_vec()));
                    }
                }
                AnalyticKind::CArm(_) => {}
            }
        }
        AnalyticKind::CArm(c) => {
            let t = parse_numbers(
                "--target",
                target.ok_or_else(|| {
                    KinToolError("--target \"x y z\" is required for a C-arm".into())
                })?,
                3,
            )?;
            let d = parse_numbers(
                "--direction",
                direction.ok_or_else(|| {
                    KinToolError("--direction \"x y z\" is required for a C-arm".into())
                })?,
                3,
            )?;
            let (p, u) = (
                dh_from_root * nalgebra::Point3::new(t[0], t[1], t[2]),
                dh_from_root.rotation * Vector3::new(d[0], d[1], d[2]),
            );
            let range = (
                lim[1].0.max(-std::f64::consts::PI),
                lim[1].1.min(std::f64::consts::PI),
            );
            for q in c
                .ik(&p.coords, &u, range, 0.0)
                .map_err(|e| KinToolError(e.to_string()))?
            {
                sols.push((json!({}), q.to_vec()));
            }
            let uu = Vector3::new(d[0], d[1], d[2]).normalize();
            goal = Isometry3::from_parts(
                nalgebra::Translation3::new(t[0], t[1], t[2]),
                nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &uu).unwrap_or_default(),
            );
        }
    }
    let solutions: Vec<Value> = sols
        .into_iter()
        .map(|(flags, q)| {
            let fk = desc.flange_pose(&q).ok();
            let err = fk.map(|f| match model.kind {
                AnalyticKind::CArm(_) => {
                    let u = f.rotation * Vector3::z();
                    let gu = goal.rotation * Vector3::z();
                    (
                        (f.translation.vector - goal.translation.vector).norm(),
                        u.angle(&gu),
                    )
                }
                _ => (
                    (f.translation.vector - goal.translation.vector).norm(),
                    f.rotation.angle_to(&goal.rotation),
                ),
            });
            json!({
                "flags": flags,
                "q": desc.q_to_scene_units(&q),
                "within_limits": within_limits(&q, &lim),
                "fk_position_error_m": err.map(|e| e.0),
                "fk_angle_error_deg": err.map(|e| e.1.to_degrees()),
            })
        })
        .collect();
    Ok(json!({
        "robot": desc.name,
        "file": desc.file.display().to_string(),
        "joints": desc.joint_names,
        "units": "q in deg (m for prismatic joints)",
        "delta_deg": delta_deg,
        "solutions": solutions,
    }))
}
