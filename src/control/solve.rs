//! Closed-form IK of a robot in the room: world targets are taken into the model's DH base
//! frame, solved with the model the URDF declares, and the solution nearest the current
//! configuration within the joint limits is returned.

use nalgebra::Isometry3;

use crate::kinematics::arm6::Prefs6;
use crate::kinematics::arm7::{Config7, Prefs7};
use crate::kinematics::closed_form::AnalyticKind;
use crate::kinematics::ik::{IkError, NearestWithinLimits, joint_margin};
use crate::room::robot::RobotModel;

/// `dh_base_from_world` of a robot (None if its URDF declares no closed-form model).
pub fn dh_base_from_world(robot: &RobotModel) -> Option<Isometry3<f64>> {
    let a = robot.description.analytic?;
    Some((robot.world_from_base * a.root_from_dh_base).inverse())
}

/// Joint limits as (lower, upper) pairs.
pub fn limits(robot: &RobotModel) -> Vec<(f64, f64)> {
    robot
        .servo
        .limits
        .iter()
        .map(|l| (l.lower, l.upper))
        .collect()
}

/// Joints placing the tool at `world_from_tool`, written to `out`: every branch of the
/// closed-form IK (for the seven-joint arm at redundancy `delta` with the flags `flags7`, or
/// all flags if None), the one within limits nearest `current`. Allocation-free: it runs at
/// every control tick.
pub fn tool_ik(
    robot: &RobotModel,
    world_from_tool: &Isometry3<f64>,
    current: &[f64],
    delta: f64,
    flags7: Option<Config7>,
    out: &mut [f64],
) -> Result<(), IkError> {
    let Some(a) = robot.description.analytic else {
        return Err(IkError::Degenerate(
            "the robot's URDF declares no closed-form model",
        ));
    };
    let target = (robot.world_from_base * a.root_from_dh_base).inverse()
        * world_from_tool
        * robot.flange_from_tool.inverse();
    let within = |q: &[f64]| {
        q.iter()
            .zip(&robot.servo.limits)
            .all(|(v, l)| *v >= l.lower && *v <= l.upper)
    };
    // The arms' joints are all revolute; the needle mechanism's first three slide.
    const NEEDLE_PRISMATIC: [bool; 5] = [true, true, true, false, false];
    let prismatic: &[bool] = if matches!(a.kind, AnalyticKind::Needle(_)) {
        &NEEDLE_PRISMATIC
    } else {
        &[]
    };
    let mut pick = NearestWithinLimits::new(current, within, prismatic);
    let mut consider = |q: &[f64]| {
        if pick.offer(q) {
            out.copy_from_slice(q);
        }
    };
    match a.kind {
        AnalyticKind::Elbow6(r) => {
            let prefs = Prefs6 {
                theta1: current[0],
                theta4: current[3],
            };
            for q in r.ik_all_array(&target, prefs).iter().flatten() {
                consider(q);
            }
        }
        AnalyticKind::Lbr7(r) => {
            let prefs = Prefs7 {
                theta3: current[2],
                theta5: current[4],
            };
            match flags7 {
                Some(c) => consider(&r.ik(&target, delta, c, prefs)?),
                None => {
                    for q in r.ik_all_array(&target, delta, prefs).iter().flatten() {
                        consider(q);
                    }
                }
            }
        }
        AnalyticKind::CArm(_) => {
            return Err(IkError::Degenerate(
                "a C-arm is aimed, not given tool poses",
            ));
        }
        AnalyticKind::Needle(n) => {
            let pref = current.get(3).copied().unwrap_or(0.0);
            let q = n.ik(&target, pref)?;
            // θ4 is an angle: its turns either way are the same needle.
            for turn in [0.0, -std::f64::consts::TAU, std::f64::consts::TAU] {
                let mut w = q;
                w[3] += turn;
                consider(&w);
            }
        }
    }
    match pick.outcome() {
        Some(r) => r,
        // No branch exists: one branch solved alone gives the real reason, with its data
        // (which cosine left [−1, 1] and by how much, or the infeasible Δ).
        None => Err(match a.kind {
            AnalyticKind::Elbow6(r) => r
                .ik(
                    &target,
                    crate::kinematics::Config::all()[0],
                    Prefs6::default(),
                )
                .err(),
            AnalyticKind::Lbr7(r) => {
                let cfg = flags7.unwrap_or(crate::kinematics::arm7::Lbr7::configs()[0]);
                r.ik(&target, delta, cfg, Prefs7::default()).err()
            }
            AnalyticKind::CArm(_) | AnalyticKind::Needle(_) => None,
        }
        .unwrap_or(IkError::Degenerate(
            "no closed-form branch reaches the pose",
        ))),
    }
}

/// Every closed-form branch placing the tool at `world_from_tool` within the joint limits,
/// as (branch index, joints): the configuration classes of a treatment node (book §6.2.4;
/// spec planning §2.8). The index is the slot of `Config::all()` (six-joint) or of
/// `Lbr7::configs()` at redundancy `delta` (seven-joint), so equal indices are one class
/// across nodes. A joint outside its limits is tried a turn either way. Empty when nothing
/// reaches; an error when the robot has no closed-form model for tool poses.
pub fn tool_ik_branches(
    robot: &RobotModel,
    world_from_tool: &Isometry3<f64>,
    delta: f64,
) -> Result<Vec<(usize, Vec<f64>)>, IkError> {
    let Some(a) = robot.description.analytic else {
        return Err(IkError::Degenerate(
            "the robot's URDF declares no closed-form model",
        ));
    };
    let target = (robot.world_from_base * a.root_from_dh_base).inverse()
        * world_from_tool
        * robot.flange_from_tool.inverse();
    let limits = limits(robot);
    let fit = |q: &[f64]| -> Option<Vec<f64>> {
        let mut out = q.to_vec();
        for (v, (lo, hi)) in out.iter_mut().zip(&limits) {
            if *v < *lo {
                *v += std::f64::consts::TAU;
            } else if *v > *hi {
                *v -= std::f64::consts::TAU;
            }
            if !(*v >= *lo && *v <= *hi) {
                return None;
            }
        }
        Some(out)
    };
    let mut out = Vec::new();
    match a.kind {
        AnalyticKind::Elbow6(r) => {
            for (i, q) in r
                .ik_all_array(&target, Prefs6::default())
                .iter()
                .enumerate()
            {
                if let Some(q) = q.as_ref().and_then(|q| fit(q)) {
                    out.push((i, q));
                }
            }
        }
        AnalyticKind::Lbr7(r) => {
            for (i, q) in r
                .ik_all_array(&target, delta, Prefs7::default())
                .iter()
                .enumerate()
            {
                if let Some(q) = q.as_ref().and_then(|q| fit(q)) {
                    out.push((i, q));
                }
            }
        }
        AnalyticKind::CArm(_) | AnalyticKind::Needle(_) => {
            return Err(IkError::Degenerate(
                "only an arm carries a beam from a node (a C-arm is aimed, a needle mechanism is not an arm)",
            ));
        }
    }
    Ok(out)
}

/// Smallest normalised distance of any joint from its limits (1 at mid-range, 0 at a limit).
pub fn limit_margin(q: &[f64], limits: &[(f64, f64)]) -> f64 {
    q.iter()
        .zip(limits)
        .map(|(v, (lo, hi))| joint_margin(*v, *lo, *hi))
        .fold(1.0, f64::min)
}
