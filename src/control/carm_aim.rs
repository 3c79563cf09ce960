//! `mode = "carm_aim"`: the C-arm's beam is aimed at target points from given viewing
//! directions (book §3.5.2, spec kinematics.md §4.7): for each target the controller solves
//! the C-arm's inverse kinematics from the current configuration (θ2 searched within its
//! limits, both orientation branches), picks the solution within the joint limits nearest
//! the current joints, and drives there along a joint-space cubic (Ex. 4.8) that arrives at
//! the target time; it then holds until the target's hold ends.
//!
//! Inputs: joint encoders. Output: joint set-points. State: the current target and segment.

use nalgebra::Vector3;

use crate::kinematics::CubicTrajectory;
use crate::kinematics::Knot;
use crate::kinematics::closed_form::AnalyticKind;
use crate::kinematics::ik::NearestWithinLimits;
use crate::model::{AimPlan, RobotModel};

use super::solve::{dh_base_from_world, limits};

/// State of a C-arm aim.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AimState {
    /// Index of the target being approached or held.
    pub target: usize,
    /// The joint segment towards it, once solved.
    pub segment: Option<CubicTrajectory>,
    /// Stopped after a target could not be reached.
    pub stopped: bool,
}

/// One control update (see [`crate::control::cartesian::update`] for the contract).
pub fn update(
    plan: &AimPlan,
    robot: &RobotModel,
    st: &mut AimState,
    q: &[f64],
    t_s: f64,
    out: &mut [f64],
) -> Result<bool, String> {
    if st.stopped || plan.targets.is_empty() {
        return Ok(false);
    }
    // Move on once the current target's hold is over.
    while st.target + 1 < plan.targets.len()
        && t_s >= plan.targets[st.target].t_s + plan.targets[st.target].hold_s
    {
        st.target += 1;
        st.segment = None;
    }
    if st.segment.is_none() {
        let aim = &plan.targets[st.target];
        let sol = solve(robot, &aim.point.coords, &aim.direction.into_inner(), q).map_err(|e| {
            st.stopped = true;
            format!(
                "C-arm `{}` stops: target {} at ({:.4}, {:.4}, {:.4}) m is not reachable: {e}",
                robot.id, st.target, aim.point.x, aim.point.y, aim.point.z
            )
        })?;
        let arrive = aim.t_s.max(t_s + 1e-3);
        let segment = CubicTrajectory::new(vec![
            Knot {
                t_s,
                q: q.to_vec(),
                stop: true,
            },
            Knot {
                t_s: arrive,
                q: sol,
                stop: true,
            },
        ]);
        // A move that cannot be planned stops the C-arm and says so, as an unreachable target does.
        st.segment = Some(segment.map_err(|e| {
            st.stopped = true;
            format!(
                "C-arm `{}` stops: the move to target {} cannot be planned: {e}",
                robot.id, st.target
            )
        })?);
    }
    match &st.segment {
        Some(seg) => {
            seg.eval_into(t_s, out, None);
            Ok(true)
        }
        None => Ok(false),
    }
}

/// The C-arm joints placing the beam centre on `point` along `direction` (world), within
/// limits and nearest `current`.
pub fn solve(
    robot: &RobotModel,
    point: &Vector3<f64>,
    direction: &Vector3<f64>,
    current: &[f64],
) -> Result<Vec<f64>, String> {
    let Some(AnalyticKind::CArm(carm)) = robot.description.analytic.map(|a| a.kind) else {
        return Err("the robot's URDF declares no C-arm model".into());
    };
    let base_from_world = dh_base_from_world(robot).ok_or("no closed-form model")?;
    let p = base_from_world * nalgebra::Point3::from(*point);
    let u = base_from_world.rotation * direction;
    let lim = limits(robot);
    let range = (
        lim[1].0.max(-std::f64::consts::PI),
        lim[1].1.min(std::f64::consts::PI),
    );
    let sols = carm
        .ik(&p.coords, &u, range, current[1])
        .map_err(|e| e.to_string())?;
    let prismatic: Vec<bool> = robot
        .description
        .tree
        .moving_joints()
        .map(|j| j.kind == crate::kinematics::JointKind::Prismatic)
        .collect();
    let mut pick = NearestWithinLimits::with_limits(current, &lim, &prismatic);
    let mut best = None;
    for s in &sols {
        if pick.offer(s) {
            best = Some(s.to_vec());
        }
    }
    best.ok_or_else(|| "every solution violates the joint limits".to_string())
}
