//! `medrob kin`: forward and inverse kinematics of the shipped robots (or any URDF that
//! declares its closed-form model) as JSON, for a researcher's quick check. Poses are in the
//! robot's URDF root frame, metres and degrees (roll-pitch-yaw).
//!
//! The contract of `kin ik` (README "kin"): bad input (a flag that does not parse, is not
//! finite, or does not apply to the robot) is an error and exit code 2; a valid request
//! always prints its JSON answer, with `status` `solved` (exit 0: at least one solution
//! within the joint limits), `outside_limits` (exit 1: solutions exist, none within the
//! limits) or `unreachable` (exit 1: no solution).

use std::path::PathBuf;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use crate::assets::{self, Source};
use crate::kinematics::arm6::Prefs6;
use crate::kinematics::arm7::{Lbr7, Prefs7};
use crate::kinematics::ik::within_limits;
use crate::math::pose_from_xyz_rpy;
use crate::math::rotation::Ypr;
use crate::sim::urdf::{AnalyticKind, RobotDescription};

/// Forward and inverse kinematics of a robot, as JSON.
#[derive(clap::Subcommand)]
pub enum Command {
    /// Flange pose (and beam, for the C-arm) for joint values.
    Fk {
        /// lbr7, elbow6, carm, or a URDF file that declares its closed-form model.
        #[arg(long)]
        robot: String,
        /// Joint values, deg (m for prismatic joints), e.g. "0 30 0 -60 0 45 0".
        #[arg(long, allow_hyphen_values = true)]
        q: String,
    },
    /// Every closed-form IK solution.
    Ik {
        /// lbr7, elbow6, carm, or a URDF file that declares its closed-form model.
        #[arg(long)]
        robot: String,
        /// Flange pose in the robot's root frame: "x y z roll pitch yaw" (m, deg). Arms only.
        #[arg(long, allow_hyphen_values = true)]
        pose: Option<String>,
        /// Redundancy parameter Δ of the seven-joint arm (book §3.3: offset of joint 1 from
        /// the wrist-centre azimuth), deg; default 0. Seven-joint arms only.
        #[arg(long = "elbow-deg", allow_hyphen_values = true)]
        elbow_deg: Option<f64>,
        /// C-arm: beam target point "x y z" (m, root frame).
        #[arg(long, allow_hyphen_values = true)]
        target: Option<String>,
        /// C-arm: beam direction "x y z" (root frame).
        #[arg(long, allow_hyphen_values = true)]
        direction: Option<String>,
    },
}

/// Runs `medrob kin fk|ik`.
pub fn main(c: Command) -> std::process::ExitCode {
    use super::answer::{bad_input, json_text, say, say_err};
    let result = match c {
        Command::Fk { robot, q } => fk(&robot, &q),
        Command::Ik {
            robot,
            pose,
            elbow_deg,
            target,
            direction,
        } => ik(&IkRequest {
            robot: &robot,
            pose: pose.as_deref(),
            elbow_deg,
            target: target.as_deref(),
            direction: direction.as_deref(),
        }),
    };
    match result {
        Ok(a) => {
            say(&json_text(&a.json));
            if let Some(m) = &a.message {
                say_err(m);
            }
            std::process::ExitCode::from(a.exit_code)
        }
        Err(e) => bad_input(e),
    }
}

/// A `kin` request that cannot be answered: bad input (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct KinToolError(pub String);

/// The answer to a `kin` request and the exit code it carries (0 solved, 1 no solution).
#[derive(Debug)]
pub struct KinAnswer {
    /// The JSON printed on stdout.
    pub json: Value,
    /// 0, or 1 when `kin ik` found no solution within the joint limits.
    pub exit_code: u8,
    /// Said on stderr when the exit code is 1.
    pub message: Option<String>,
}

/// Resolves `--robot`: the shipped names (`lbr7`, `elbow6`, `carm`, or `shipped:NAME`) to
/// the robots carried in the binary, anything else to a URDF file on disk. A file in the
/// current folder never stands in for a shipped robot; `NAME.urdf`, when there is no such
/// file, is the shipped robot of that file (`assets/robots/NAME.urdf`).
pub fn robot_source(name: &str) -> Result<Source, KinToolError> {
    let shipped = assets::shipped_name(name).unwrap_or(name);
    if let Some(s) = assets::robot(shipped).filter(|s| s.name == shipped) {
        return Ok(Source::Shipped(s));
    }
    if assets::shipped_name(name).is_some() {
        return Err(KinToolError(format!(
            "--robot {name}: no such shipped robot ({})",
            assets::names(assets::ROBOTS).join(", ")
        )));
    }
    let path = PathBuf::from(name);
    // `carm.urdf` with no such file here is the shipped `assets/robots/carm.urdf`.
    if !path.exists()
        && let Some(stem) = name.strip_suffix(".urdf")
        && let Some(s) = assets::robot(stem).filter(|s| s.name == stem)
    {
        return Ok(Source::Shipped(s));
    }
    if !path.exists() {
        return Err(KinToolError(format!(
            "--robot {name}: no such robot (lbr7, elbow6, carm, or a URDF file)"
        )));
    }
    Ok(Source::File(path))
}

fn load(name: &str) -> Result<RobotDescription, KinToolError> {
    RobotDescription::from_source(&robot_source(name)?).map_err(|e| KinToolError(e.to_string()))
}

/// Parses `n` finite numbers separated by spaces or commas (`flag` names the option), each
/// within [`MAX_KIN_VALUE`].
pub fn parse_numbers(flag: &str, text: &str, n: usize) -> Result<Vec<f64>, KinToolError> {
    super::parse_numbers(
        flag,
        text,
        n,
        MAX_KIN_VALUE,
        "numbers for which forward kinematics stays finite",
    )
    .map_err(KinToolError)
}

/// Largest magnitude of a number `kin` accepts (m or deg). Beyond it the products of forward
/// kinematics overflow f64; any robot's reach is some 200 orders of magnitude smaller.
pub const MAX_KIN_VALUE: f64 = 1e200;

/// The roll-pitch-yaw angles (deg) of a rotation as `kin` prints them: the robust
/// extraction of [`Ypr::from_matrix`], roll = 0 at gimbal lock.
pub fn rpy_deg(r: &UnitQuaternion<f64>) -> [f64; 3] {
    let (ypr, _) = Ypr::from_matrix(r.to_rotation_matrix().matrix(), 1.0, 0.0);
    [
        ypr.alpha_x.to_degrees(),
        ypr.beta_y.to_degrees(),
        ypr.gamma_z.to_degrees(),
    ]
}

fn pose_json(p: &Isometry3<f64>) -> Value {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    json!({
        "xyz_m": [t.x, t.y, t.z],
        "rpy_deg": rpy_deg(&p.rotation),
        "quaternion_wxyz": [q.w, q.i, q.j, q.k],
    })
}

fn limits_of(desc: &RobotDescription) -> Vec<(f64, f64)> {
    desc.limits.iter().map(|l| (l.lower, l.upper)).collect()
}

/// `kin fk`: the flange pose for joint values in scene units (deg, m for prismatic).
pub fn fk(robot: &str, q_text: &str) -> Result<KinAnswer, KinToolError> {
    let desc = load(robot)?;
    let q = desc.q_from_scene_units(&parse_numbers("--q", q_text, desc.dof())?);
    let pose = desc
        .flange_pose(&q)
        .map_err(|e| KinToolError(e.to_string()))?;
    let mut out = json!({
        "robot": desc.name,
        "file": desc.file.display().to_string(),
        "joints": desc.joint_names,
        "q": desc.q_to_scene_units(&q),
        "within_limits": within_limits(&q, &limits_of(&desc)),
        "flange": pose_json(&pose),
    });
    if let Some(AnalyticKind::CArm(_)) = desc.analytic.map(|a| a.kind) {
        let u = pose.rotation * Vector3::z();
        out["beam"] = json!({ "center_m": [pose.translation.x, pose.translation.y, pose.translation.z], "axis": [u.x, u.y, u.z] });
    }
    Ok(KinAnswer {
        json: out,
        exit_code: 0,
        message: None,
    })
}

/// The flags of a `kin ik` request, as given.
#[derive(Clone, Debug, Default)]
pub struct IkRequest<'a> {
    /// `--robot`.
    pub robot: &'a str,
    /// `--pose "x y z roll pitch yaw"` (arms).
    pub pose: Option<&'a str>,
    /// `--elbow-deg` (seven-joint arm only).
    pub elbow_deg: Option<f64>,
    /// `--target "x y z"` (C-arm).
    pub target: Option<&'a str>,
    /// `--direction "x y z"` (C-arm).
    pub direction: Option<&'a str>,
}

fn reject_flag(flag: &str, given: bool, robot: &str, why: &str) -> Result<(), KinToolError> {
    if given {
        Err(KinToolError(format!(
            "{flag} does not apply to --robot {}: {why}",
            crate::text::escape(robot)
        )))
    } else {
        Ok(())
    }
}

/// `kin ik`: every closed-form solution. Arms take `pose` ("x y z roll pitch yaw", m and
/// deg, flange in the root frame) and, for the seven-joint arm, the redundancy parameter Δ
/// (deg; default 0); the C-arm takes `target` and `direction` and is solved over the full
/// circle of θ2, so solutions outside the wig-wag limits are listed as such.
pub fn ik(req: &IkRequest) -> Result<KinAnswer, KinToolError> {
    let desc = load(req.robot)?;
    let Some(model) = desc.analytic else {
        return Err(KinToolError(format!(
            "{}: declares no closed-form model (<medrob_kinematics>)",
            desc.file.display()
        )));
    };
    let lim = limits_of(&desc);
    let dh_from_root = model.root_from_dh_base.inverse();
    let mut sols: Vec<(Value, Vec<f64>)> = Vec::new();
    let is_arm = !matches!(model.kind, AnalyticKind::CArm(_));
    let lbr7 = matches!(model.kind, AnalyticKind::Lbr7(_));
    if is_arm {
        for (flag, given) in [
            ("--target", req.target.is_some()),
            ("--direction", req.direction.is_some()),
        ] {
            reject_flag(flag, given, req.robot, "an arm takes --pose")?;
        }
        reject_flag(
            "--elbow-deg",
            req.elbow_deg.is_some() && !lbr7,
            req.robot,
            "only the seven-joint arm has a redundancy parameter",
        )?;
    } else {
        reject_flag(
            "--pose",
            req.pose.is_some(),
            req.robot,
            "a C-arm takes --target and --direction",
        )?;
        reject_flag(
            "--elbow-deg",
            req.elbow_deg.is_some(),
            req.robot,
            "only the seven-joint arm has a redundancy parameter",
        )?;
    }
    let delta_deg = req.elbow_deg.unwrap_or(0.0);
    if !delta_deg.is_finite() {
        return Err(KinToolError(format!(
            "--elbow-deg {delta_deg}: must be a finite number of degrees"
        )));
    }
    let mut other_delta: Option<f64> = None;
    let goal: Isometry3<f64>;
    match model.kind {
        AnalyticKind::Elbow6(_) | AnalyticKind::Lbr7(_) | AnalyticKind::Needle(_) => {
            let text = req.pose.ok_or_else(|| {
                KinToolError("--pose \"x y z roll pitch yaw\" is required for an arm".into())
            })?;
            let p = parse_numbers("--pose", text, 6)?;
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
                    if sols.is_empty() {
                        other_delta = reachable_delta_deg(&r, &local);
                    }
                }
                // One solution: the needle's roll is free, θ4 is kept at 0 on its axis.
                AnalyticKind::Needle(n) => {
                    if let Ok(q) = n.ik(&local, 0.0) {
                        sols.push((json!({}), q.to_vec()));
                    }
                }
                AnalyticKind::CArm(_) => {}
            }
        }
        AnalyticKind::CArm(c) => {
            fn need<'a>(flag: &str, v: Option<&'a str>) -> Result<&'a str, KinToolError> {
                v.ok_or_else(|| KinToolError(format!("{flag} \"x y z\" is required for a C-arm")))
            }
            let t = parse_numbers("--target", need("--target", req.target)?, 3)?;
            let d = parse_numbers("--direction", need("--direction", req.direction)?, 3)?;
            let Some(uu) = crate::math::unit_direction(&Vector3::new(d[0], d[1], d[2])) else {
                return Err(KinToolError(format!(
                    "--direction \"{}\": must be a non-zero direction",
                    crate::text::escape(req.direction.unwrap_or(""))
                )));
            };
            let (p, u) = (
                dh_from_root * Point3::new(t[0], t[1], t[2]),
                dh_from_root.rotation * uu,
            );
            let full = (-std::f64::consts::PI, std::f64::consts::PI);
            // No θ2 root anywhere on the circle is "unreachable", not bad input.
            for q in c.ik(&p.coords, &u, full, 0.0).unwrap_or_default() {
                sols.push((json!({}), q.to_vec()));
            }
            goal = Isometry3::from_parts(
                nalgebra::Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::rotation_between(&Vector3::z(), &uu).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                }),
            );
        }
    }
    let mut discarded = 0usize;
    let mut n_inside = 0usize;
    let mut solutions: Vec<Value> = Vec::new();
    for (flags, q) in sols {
        let Ok(f) = desc.flange_pose(&q) else {
            discarded += 1;
            continue;
        };
        // Largest component, not the norm: squares of a target 1e200 m away overflow.
        // A C-arm's beam and a needle have an axis, not a roll.
        let (dp, da) = match model.kind {
            AnalyticKind::CArm(_) | AnalyticKind::Needle(_) => (
                (f.translation.vector - goal.translation.vector).amax(),
                crate::math::angle_between(
                    &(f.rotation * Vector3::z()),
                    &(goal.rotation * Vector3::z()),
                ),
            ),
            _ => (
                (f.translation.vector - goal.translation.vector).amax(),
                f.rotation.angle_to(&goal.rotation),
            ),
        };
        // A closed form that misses its own target is a bug; never print it as an answer.
        let scale = 1.0 + goal.translation.vector.amax();
        if !(dp <= 1e-7 * scale && da <= 1e-7) {
            discarded += 1;
            continue;
        }
        let inside = within_limits(&q, &lim);
        n_inside += usize::from(inside);
        solutions.push(json!({
            "flags": flags,
            "q": desc.q_to_scene_units(&q),
            "within_limits": inside,
            "fk_position_error_m": dp,
            "fk_angle_error_deg": da.to_degrees(),
        }));
    }
    let (status, message) = if n_inside > 0 {
        ("solved", None)
    } else if !solutions.is_empty() {
        (
            "outside_limits",
            Some(format!(
                "the target is reachable, but none of its {} solutions is within the joint limits of {}",
                solutions.len(),
                desc.file.display()
            )),
        )
    } else {
        let mut m = "no solution: the target is out of reach".to_string();
        if let Some(d) = other_delta {
            m = format!(
                "no solution at --elbow-deg {delta_deg}; the pose is reachable with another redundancy parameter, e.g. --elbow-deg {d}"
            );
        }
        ("unreachable", Some(m))
    };
    let mut out = json!({
        "robot": desc.name,
        "file": desc.file.display().to_string(),
        "joints": desc.joint_names,
        "units": "q in deg (m for prismatic joints)",
        "status": status,
        "solutions_within_limits": n_inside,
        "solutions": solutions,
    });
    if lbr7 {
        out["delta_deg"] = json!(delta_deg);
    }
    if discarded > 0 {
        out["discarded_inaccurate"] = json!(discarded);
    }
    if let Some(m) = &message {
        out["message"] = json!(m);
    }
    Ok(KinAnswer {
        json: out,
        exit_code: if n_inside > 0 { 0 } else { 1 },
        message,
    })
}

/// A redundancy parameter (deg, on a 1° grid) at which the seven-joint arm reaches `t`.
fn reachable_delta_deg(r: &Lbr7, t: &Isometry3<f64>) -> Option<f64> {
    (-180..180)
        .map(f64::from)
        .find(|d| !r.ik_all(t, d.to_radians(), Prefs7::default()).is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn nums(v: &Value) -> Vec<f64> {
        v.as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    }

    fn text(v: &[f64]) -> String {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Issue 6: at pitch ±90° `kin fk` printed angles up to 125° from the flange's. Here
    /// random in-limit configurations whose flange pitch is at, or within 1e-3 rad of,
    /// ±90° go FK → printed rpy → `kin ik`, and the solutions contain the configuration.
    #[test]
    fn pt_fk_rpy_ik_round_trip_at_and_near_pitch_90() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(90);
        for robot in ["elbow6", "lbr7"] {
            let desc = load(robot).unwrap();
            let model = desc.analytic.unwrap();
            let lim = limits_of(&desc);
            let mut checked = 0;
            let mut tries = 0;
            while checked < 300 {
                tries += 1;
                assert!(tries < 100_000, "too few in-limit configurations");
                // An in-limit configuration, then a flange pitch of ±90° (+ a small offset)
                // imposed by re-solving the IK for the rotated target.
                let q0: Vec<f64> = lim
                    .iter()
                    .map(|(lo, hi)| rng.random_range(lo.max(-3.0)..hi.min(3.0)))
                    .collect();
                let Ok(pose0) = desc.flange_pose(&q0) else {
                    continue;
                };
                let off = match checked % 3 {
                    0 => 0.0,
                    1 => 10f64.powf(rng.random_range(-12.0..-3.0)),
                    _ => -(10f64.powf(rng.random_range(-12.0..-3.0))),
                };
                let sign = if checked % 2 == 0 { 1.0 } else { -1.0 };
                let rot = Ypr {
                    alpha_x: rng.random_range(-3.1..3.1),
                    beta_y: sign * std::f64::consts::FRAC_PI_2 + off,
                    gamma_z: rng.random_range(-3.1..3.1),
                }
                .matrix();
                let goal =
                    Isometry3::from_parts(pose0.translation, UnitQuaternion::from_matrix(&rot));
                let local = model.root_from_dh_base.inverse() * goal;
                let delta = rng.random_range(-1.0..1.0);
                let candidates: Vec<Vec<f64>> = match model.kind {
                    AnalyticKind::Elbow6(r) => r
                        .ik_all(&local, Prefs6::default())
                        .into_iter()
                        .map(|(_, q)| q.to_vec())
                        .collect(),
                    AnalyticKind::Lbr7(r) => r
                        .ik_all(&local, delta, Prefs7::default())
                        .into_iter()
                        .map(|(_, q)| q.to_vec())
                        .collect(),
                    AnalyticKind::CArm(_) | AnalyticKind::Needle(_) => unreachable!(),
                };
                let Some(q) = candidates.into_iter().find(|q| within_limits(q, &lim)) else {
                    continue;
                };
                let written = desc.q_to_scene_units(&q);
                let f = fk(robot, &text(&written)).unwrap().json;
                let mut pose = nums(&f["flange"]["xyz_m"]);
                pose.extend(nums(&f["flange"]["rpy_deg"]));
                let printed = pose_from_xyz_rpy(
                    [pose[0], pose[1], pose[2]],
                    [
                        pose[3].to_radians(),
                        pose[4].to_radians(),
                        pose[5].to_radians(),
                    ],
                );
                let flange = desc.flange_pose(&q).unwrap();
                assert!(
                    printed.rotation.angle_to(&flange.rotation) < 1e-9,
                    "{robot}: rpy {:?} is {:.3e} rad from the flange",
                    &pose[3..],
                    printed.rotation.angle_to(&flange.rotation)
                );
                let lbr = robot == "lbr7";
                let answer = ik(&IkRequest {
                    robot,
                    pose: Some(&text(&pose)),
                    elbow_deg: lbr.then(|| match model.kind {
                        AnalyticKind::Lbr7(r) => {
                            let q7: [f64; 7] = q.clone().try_into().unwrap();
                            r.delta_of(&q7).0.to_degrees()
                        }
                        _ => 0.0,
                    }),
                    ..IkRequest::default()
                })
                .unwrap();
                assert_eq!(answer.exit_code, 0, "{}", answer.json);
                let found = answer.json["solutions"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|s| {
                        let sq = desc.q_from_scene_units(&nums(&s["q"]));
                        let back = desc.flange_pose(&sq).unwrap();
                        let same_q = sq
                            .iter()
                            .zip(&q)
                            .all(|(a, b)| crate::math::wrap_angle(a - b).abs() < 1e-6);
                        // At gimbal lock of the wrist only a sum of two joints is fixed.
                        same_q
                            || ((back.translation.vector - flange.translation.vector).norm() < 1e-9
                                && back.rotation.angle_to(&flange.rotation) < 1e-9
                                && sq[..3]
                                    .iter()
                                    .zip(&q[..3])
                                    .all(|(a, b)| crate::math::wrap_angle(a - b).abs() < 1e-6))
                    });
                assert!(
                    found,
                    "{robot}: {q:?} not among {}",
                    answer.json["solutions"]
                );
                checked += 1;
            }
        }
    }

    #[test]
    fn bad_numbers_are_named() {
        let e = parse_numbers("--q", "NaN 0 0 0 0 0", 6).unwrap_err();
        assert!(e.0.contains("NaN is not a finite number"), "{e}");
        let e = parse_numbers("--q", "1 2", 6).unwrap_err();
        assert!(e.0.contains("expected 6 numbers, got 2"), "{e}");
        let e = parse_numbers("--q", "1 x\r", 2).unwrap_err();
        assert!(
            e.0.contains("`x` is not a number") && !e.0.contains('\r'),
            "{e}"
        );
    }
}
