//! `mode = "carm_aim"`: the C-arm's beam is aimed at target points from given viewing
//! directions (book §3.5.2, spec kinematics.md §4.7): for each target the controller solves
//! the C-arm's inverse kinematics from the current configuration (θ2 searched within its
//! limits, both orientation branches), picks the solution within the joint limits nearest
//! the current joints, and drives there along a joint-space cubic (Ex. 4.8) that arrives at
//! the target time; it then holds until the target's hold ends.
//!
//! With an imager (a `c_arm` imager on this C-arm) it asks for one image at the end of
//! each target's hold, where the beam is measured.
//!
//! Inputs: joint encoders. Output: joint set-points and image requests. State: the current
//! target and segment, the images asked for.

use nalgebra::{Point3, Unit, Vector3};

use crate::events::{IkTarget, RunEvent};
use crate::ids::{RobotId, TaskId};
use crate::kinematics::closed_form::AnalyticKind;
use crate::kinematics::ik::NearestWithinLimits;
use crate::kinematics::{CubicTrajectory, IkError, Knot};
use crate::room::robot::RobotModel;

use super::contract::{Command, ExecInput, Executor};
use super::solve::{dh_base_from_world, limits};

/// C-arm beam targets.
#[derive(Clone, Debug, PartialEq)]
pub struct AimPlan {
    /// Targets in time order.
    pub targets: Vec<Aim>,
    /// The C-arm's imager, asked for one image at the end of each target's hold.
    pub imager: Option<crate::ids::SensorId>,
}

/// Place the beam centre on `point` with the beam along `direction` by `t_s`, and hold.
#[derive(Clone, Debug, PartialEq)]
pub struct Aim {
    /// Arrival time (s).
    pub t_s: f64,
    /// Target point (world, m).
    pub point: Point3<f64>,
    /// Beam direction, source → detector (world, unit).
    pub direction: Unit<Vector3<f64>>,
    /// Hold time (s); the beam is measured at its end.
    pub hold_s: f64,
}

/// State of a C-arm aim.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AimState {
    /// Index of the target being approached or held.
    pub target: usize,
    /// The joint segment towards it, once solved.
    pub segment: Option<CubicTrajectory>,
    /// Stopped after a target could not be reached.
    pub stopped: bool,
    /// The correction revision the segment was solved for.
    pub revision: u32,
    /// How many targets' images were asked for.
    pub imaged: usize,
}

impl Executor for AimPlan {
    type State = AimState;

    /// One update: solves the current target, moved by the plan correction, once per target
    /// and correction (IK from the encoder reading, nearest solution within limits), then follows the joint cubic to it and holds. A target that
    /// cannot be solved or planned stops the C-arm with an event.
    fn update(
        &self,
        task: TaskId,
        (robot_id, robot): (RobotId, &RobotModel),
        st: &mut AimState,
        input: &ExecInput<'_>,
        out: &mut Command,
    ) {
        let ExecInput {
            inbox,
            now,
            correction,
        } = *input;
        let Some(q) = inbox.encoders(robot_id) else {
            return;
        };
        if st.stopped || self.targets.is_empty() {
            return;
        }
        let t_s = now.t_s;
        // An image at the end of each hold (the C-arm is there, settled): asked once, at
        // the first update after it.
        if let Some(imager) = self.imager {
            while st.imaged < self.targets.len()
                && st.imaged <= st.target
                && t_s >= self.targets[st.imaged].t_s + self.targets[st.imaged].hold_s
            {
                if !out.acquire.contains(&imager) {
                    out.acquire.push(imager);
                }
                st.imaged += 1;
            }
        }
        // Move on once the current target's hold is over.
        while st.target + 1 < self.targets.len()
            && t_s >= self.targets[st.target].t_s + self.targets[st.target].hold_s
        {
            st.target += 1;
            st.segment = None;
        }
        // A corrected plan moves the target: solve again from where the C-arm is.
        if st.revision != correction.revision {
            st.revision = correction.revision;
            st.segment = None;
        }
        if st.segment.is_none() {
            let aim = &self.targets[st.target];
            let point = correction.world_from_plan * aim.point;
            let direction = correction.world_from_plan.rotation * aim.direction.into_inner();
            let sol = match solve(robot, &point.coords, &direction, q) {
                Ok(s) => s,
                Err(error) => {
                    st.stopped = true;
                    out.events.push(RunEvent::IkFailed {
                        task,
                        robot: robot_id,
                        target: IkTarget::Aim {
                            index: st.target,
                            point_m: [point.x, point.y, point.z],
                        },
                        error,
                    });
                    return;
                }
            };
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
            // A move that cannot be planned stops the C-arm and says so, as an unreachable
            // target does.
            match segment {
                Ok(s) => st.segment = Some(s),
                Err(error) => {
                    st.stopped = true;
                    out.events.push(RunEvent::PlanFailed {
                        task,
                        robot: robot_id,
                        aim: st.target,
                        error,
                    });
                    return;
                }
            }
        }
        if let Some(seg) = &st.segment {
            seg.eval_into(t_s, &mut out.joint, None);
            out.fresh = true;
        }
    }
}

/// The C-arm joints placing the beam centre on `point` along `direction` (world), within
/// limits and nearest `current`.
pub fn solve(
    robot: &RobotModel,
    point: &Vector3<f64>,
    direction: &Vector3<f64>,
    current: &[f64],
) -> Result<Vec<f64>, IkError> {
    let Some(AnalyticKind::CArm(carm)) = robot.description.analytic.map(|a| a.kind) else {
        return Err(IkError::Degenerate(
            "the robot's URDF declares no C-arm model",
        ));
    };
    let base_from_world =
        dh_base_from_world(robot).ok_or(IkError::Degenerate("no closed-form model"))?;
    let p = base_from_world * Point3::from(*point);
    let u = base_from_world.rotation * direction;
    let lim = limits(robot);
    let range = (
        lim[1].0.max(-std::f64::consts::PI),
        lim[1].1.min(std::f64::consts::PI),
    );
    let sols = carm.ik(&p.coords, &u, range, current[1])?;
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
    best.ok_or(IkError::OutsideLimits)
}
