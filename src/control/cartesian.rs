//! `mode = "cartesian_path"`: the tool follows timed poses (straight lines, slerp, cubic time
//! scaling), solved by closed-form IK at every control tick (book ch. 3; spec kinematics.md
//! §4.4–4.5). The branch nearest the current configuration is kept; for the seven-joint arm
//! the redundancy parameter Δ is chosen once for the path as the one that keeps the joints
//! furthest from their limits along it, and approached smoothly from the Δ of the initial
//! configuration during the first segment.
//!
//! With `target.input`, a pose commanded from outside (a navigation system over
//! OpenIGTLink, a replayed log) takes over from the waypoints once it arrives: the tool moves
//! from where it was asked to be to the target on a straight line and a slerp, with cubic
//! time scaling at bounded speed and turn rate, and holds there until the next one. The
//! target is in the waypoints' frame, so the task's correctors move it as they move the
//! path (a registration, following a reference).
//!
//! Inputs: joint encoders, the commanded target. Output: joint set-points. State: the Δ
//! schedule, the transit to the last target, the stop flag. An unreachable pose of the path
//! stops the robot (no further set-points) and is reported once; an unreachable target (or a
//! live-corrected pose) holds the robot until a reachable one arrives.

use nalgebra::Isometry3;

use crate::events::{IkTarget, RunEvent};
use crate::ids::{RobotId, TaskId};
use crate::kinematics::arm7::Config7;
use crate::kinematics::closed_form::AnalyticKind;
use crate::room::robot::RobotModel;

use super::contract::{Command, ExecInput, Executor};
use super::solve::{limit_margin, limits, tool_ik};

/// A timed tool path: poses `world_from_tool` that the tool reaches at rest (cubic time
/// scaling `s = 3τ² − 2τ³` between consecutive poses, straight lines and slerp between them).
#[derive(Clone, Debug, PartialEq)]
pub struct CartesianPlan {
    /// (time s, world_from_tool), strictly increasing times; the first is the initial pose at 0.
    pub poses: Vec<(f64, Isometry3<f64>)>,
    /// The first pose is where the robot starts in the room, not a pose on the anatomy: the
    /// plan correction leaves it alone (a registered plan moves the robot from where it is
    /// to the corrected poses).
    pub start_fixed: bool,
    /// Targets commanded from outside, if the task takes them.
    pub target: Option<PathTarget>,
}

/// Where a path task's commanded targets come from and how fast it goes to them.
#[derive(Clone, Debug, PartialEq)]
pub struct PathTarget {
    /// The input channel (a command channel of poses).
    pub channel: usize,
    /// `plan_from_frame`: the frame targets are given in, placed as the waypoints' frame is
    /// (a body's CT where the scene places the body; the identity for the room).
    pub plan_from_frame: Isometry3<f64>,
    /// Top tool speed on the way to a target (m/s).
    pub speed_m_s: f64,
    /// Top turn rate on the way to a target (rad/s).
    pub turn_rad_s: f64,
}

/// The way to the last commanded target, in the plan's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transit {
    /// The target as commanded (in its frame): a new value starts a new transit.
    pub commanded: Isometry3<f64>,
    /// Where the tool was asked to be when it arrived.
    pub from: Isometry3<f64>,
    /// The target.
    pub to: Isometry3<f64>,
    /// When the transit started (s).
    pub start_s: f64,
    /// How long it takes (s).
    pub duration_s: f64,
}

impl Transit {
    /// The transit's pose at `t_s` (cubic time scaling).
    pub fn pose_at(&self, t_s: f64) -> Isometry3<f64> {
        let tau = ((t_s - self.start_s) / self.duration_s).clamp(0.0, 1.0);
        self.from
            .lerp_slerp(&self.to, tau * tau * (3.0 - 2.0 * tau))
    }

    /// Whether the tool is still on its way at `t_s`.
    pub fn moving_at(&self, t_s: f64) -> bool {
        t_s < self.start_s + self.duration_s
    }
}

impl PathTarget {
    /// The transit from `from` to the commanded target `commanded` starting at `now_s`:
    /// cubic time scaling peaks at 1.5× the mean speed, so the duration keeps both the
    /// speed and the turn rate within their bounds.
    pub fn transit(&self, commanded: Isometry3<f64>, from: Isometry3<f64>, now_s: f64) -> Transit {
        let to = self.plan_from_frame * commanded;
        let dist = (to.translation.vector - from.translation.vector).norm();
        let turn = from.rotation.angle_to(&to.rotation);
        // Bounded, so that even a crawling speed leaves a finite transit.
        let duration_s =
            (1.5 * (dist / self.speed_m_s).max(turn / self.turn_rad_s)).clamp(1e-3, 1e7);
        Transit {
            commanded,
            from,
            to,
            start_s: now_s,
            duration_s,
        }
    }
}

impl CartesianPlan {
    /// The planned tool pose at `t_s`.
    pub fn pose_at(&self, t_s: f64) -> Isometry3<f64> {
        let Some(first) = self.poses.first() else {
            return Isometry3::identity();
        };
        if t_s <= first.0 {
            return first.1;
        }
        let i = self.poses.partition_point(|p| p.0 <= t_s);
        if i >= self.poses.len() {
            return self.poses[self.poses.len() - 1].1;
        }
        let (t0, p0) = self.poses[i - 1];
        let (t1, p1) = self.poses[i];
        let tau = (t_s - t0) / (t1 - t0);
        p0.lerp_slerp(&p1, tau * tau * (3.0 - 2.0 * tau))
    }

    /// The tool pose the plan asks for at `t_s` under the correction `world_from_plan`:
    /// every pose moved by it, except a fixed start, which is blended into the corrected
    /// second pose along the first segment.
    pub fn target_at(&self, world_from_plan: &Isometry3<f64>, t_s: f64) -> Isometry3<f64> {
        match (self.start_fixed, self.poses.as_slice()) {
            (true, [(_, start), (t1, p1), ..]) if t_s < *t1 => {
                let tau = (t_s / t1).clamp(0.0, 1.0);
                start.lerp_slerp(&(world_from_plan * p1), tau * tau * (3.0 - 2.0 * tau))
            }
            _ => world_from_plan * self.pose_at(t_s),
        }
    }

    /// Whether the tool dwells at `t_s`: the plan holds one pose there (or has ended), as
    /// opposed to moving between poses.
    pub fn dwells_at(&self, t_s: f64) -> bool {
        let i = self.poses.partition_point(|p| p.0 <= t_s);
        if i == 0 {
            return self.poses.len() <= 1;
        }
        if i >= self.poses.len() {
            return true;
        }
        self.poses[i - 1].1 == self.poses[i].1
    }

    /// What the task asks for at plan time `t_s`, in the plan's frame, and whether it
    /// dwells there: the way to the last commanded target once one has arrived, else the
    /// path.
    pub fn asked_at(&self, state: &CartesianState, t_s: f64) -> (Isometry3<f64>, bool) {
        match &state.transit {
            Some(t) => (t.pose_at(t_s), !t.moving_at(t_s)),
            None => (self.pose_at(t_s), self.dwells_at(t_s)),
        }
    }

    /// The tool pose the task asks for in the world at plan time `t_s` under the correction
    /// `world_from_plan` ([`Self::target_at`] of the path, or the transit to the last
    /// commanded target moved by the correction), and whether the tool is to move there.
    pub fn world_target(
        &self,
        state: &CartesianState,
        world_from_plan: &Isometry3<f64>,
        t_s: f64,
    ) -> (Isometry3<f64>, bool) {
        match &state.transit {
            Some(t) => (world_from_plan * t.pose_at(t_s), t.moving_at(t_s)),
            None => (self.target_at(world_from_plan, t_s), !self.dwells_at(t_s)),
        }
    }

    /// Time of the last pose (s).
    pub fn end_s(&self) -> f64 {
        self.poses.last().map_or(0.0, |p| p.0)
    }
}

/// State of a tool path.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CartesianState {
    /// (Δ at the start, chosen Δ, time by which it is reached, flags), once planned.
    pub delta_plan: Option<(f64, f64, f64, Option<Config7>)>,
    /// The robot has stopped after an IK failure.
    pub stopped: bool,
    /// A live-corrected target is out of reach (the device holds until it is back).
    pub unreachable: bool,
    /// The way to the last commanded target, once one has arrived.
    pub transit: Option<Transit>,
}

/// Samples of Δ and of the path used to choose Δ.
const DELTA_SAMPLES: usize = 72;
const PATH_SAMPLES: usize = 60;

fn plan_delta(
    plan: &CartesianPlan,
    robot: &RobotModel,
    q: &[f64],
) -> (f64, f64, f64, Option<Config7>) {
    let end_first = plan.poses.get(1).map_or(0.0, |p| p.0);
    let Some(AnalyticKind::Lbr7(r)) = robot.description.analytic.map(|a| a.kind) else {
        return (0.0, 0.0, end_first, None);
    };
    let Ok(q7) = <[f64; 7]>::try_from(q) else {
        return (0.0, 0.0, end_first, None);
    };
    let (d0, flags) = r.delta_of(&q7);
    let lim = limits(robot);
    let mut best = (d0, f64::NEG_INFINITY);
    for k in 0..DELTA_SAMPLES {
        let d =
            -std::f64::consts::PI + 2.0 * std::f64::consts::PI * k as f64 / DELTA_SAMPLES as f64;
        let mut worst = f64::INFINITY;
        let mut qq = q.to_vec();
        let mut sol = q.to_vec();
        for s in 0..=PATH_SAMPLES {
            let t = plan.end_s() * s as f64 / PATH_SAMPLES as f64;
            if tool_ik(robot, &plan.pose_at(t), &qq, d, Some(flags), &mut sol).is_err() {
                worst = f64::NEG_INFINITY;
                break;
            }
            worst = worst.min(limit_margin(&sol, &lim));
            qq.copy_from_slice(&sol);
        }
        if worst > best.1 {
            best = (d, worst);
        }
    }
    (d0, best.0, end_first.max(1e-3), Some(flags))
}

impl Executor for CartesianPlan {
    type State = CartesianState;

    /// One update: the tool pose of the path at `now`, moved by the plan correction, solved
    /// from the encoder reading. An
    /// unreachable pose stops the device (no further set-points) with one `IkFailed` event.
    fn update(
        &self,
        task: TaskId,
        (robot_id, robot): (RobotId, &RobotModel),
        st: &mut CartesianState,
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
        if st.stopped {
            return;
        }
        let (d0, d1, t_reach, flags) = *st
            .delta_plan
            .get_or_insert_with(|| plan_delta(self, robot, q));
        let f = (now.t_s / t_reach).clamp(0.0, 1.0);
        let delta = d0 + crate::math::wrap_angle(d1 - d0) * f * f * (3.0 - 2.0 * f);
        let commanded = self
            .target
            .as_ref()
            .and_then(|tg| Some((tg, *inbox.target(tg.channel)?)));
        if let Some((tg, commanded)) = commanded
            && st.transit.is_none_or(|t| t.commanded != commanded)
        {
            let from = match &st.transit {
                Some(t) => t.pose_at(now.t_s),
                None => {
                    correction.world_from_plan.inverse()
                        * self.target_at(&correction.world_from_plan, now.t_s)
                }
            };
            let transit = tg.transit(commanded, from, now.t_s);
            let p = transit.to.translation.vector;
            out.events.push(RunEvent::TargetCommanded {
                task,
                position_m: [p.x, p.y, p.z],
                transit_s: transit.duration_s,
            });
            st.transit = Some(transit);
        }
        let (target, moving) = self.world_target(st, &correction.world_from_plan, now.t_s);
        out.moving = moving;
        // A needle has no roll: only its axis is served.
        let axis_only = robot
            .description
            .analytic
            .is_some_and(|a| a.kind.axis_only());
        out.pose_error = robot.world_from_tool(q).map(|at| {
            let angle = if axis_only {
                (at.rotation * nalgebra::Vector3::z())
                    .angle(&(target.rotation * nalgebra::Vector3::z()))
            } else {
                at.rotation.angle_to(&target.rotation)
            };
            (
                (at.translation.vector - target.translation.vector).norm(),
                angle,
            )
        });
        match tool_ik(robot, &target, q, delta, flags, &mut out.joint) {
            Ok(()) => {
                out.fresh = true;
                if st.unreachable {
                    st.unreachable = false;
                    out.events.push(RunEvent::TargetReachable { task });
                }
            }
            // A target that follows moving anatomy may come back into reach, and a commanded
            // one may be replaced by one in reach: hold, do not stop.
            Err(_) if correction.live || st.transit.is_some() => {
                out.unreachable = true;
                if !st.unreachable {
                    st.unreachable = true;
                    let p = target.translation.vector;
                    out.events.push(RunEvent::TargetUnreachable {
                        task,
                        position_m: [p.x, p.y, p.z],
                    });
                }
            }
            Err(error) => {
                st.stopped = true;
                let p = target.translation.vector;
                out.events.push(RunEvent::IkFailed {
                    task,
                    robot: robot_id,
                    target: IkTarget::ToolPose {
                        t_s: now.t_s,
                        position_m: [p.x, p.y, p.z],
                    },
                    error,
                });
            }
        }
    }
}
