//! Devices (style.md §6 "Device"; design.md §2.1): what turns a task's typed set-point into
//! the drive's joint set-point, and holds what a device does besides moving: its tool (a
//! bur, a LINAC's beam) on or off, the torques of a torque drive. Kinds of set-point:
//!
//! - joints: to the position servo as they are (today's drive);
//! - a Cartesian pose: by the arm's closed-form IK, the branch nearest its last set-point;
//! - a Cartesian twist: by the arm's Jacobian (any URDF tree, damped least squares),
//!   integrated over the task's period from its last set-point, within the joint limits;
//! - torques: cut to each joint's effort limit, a `torque_saturated` event when they are;
//! - a tool enable: the safety checks ran before it, so what arrives is what is allowed.
//!
//! A robot held by the hand (`guided_by`, a master arm) follows the hand's pose input by IK
//! at every tick: the hand moves it, its motors only push back (the torques).

use nalgebra::{DMatrix, DVector, Isometry3};

use crate::clock::Tick;
use crate::control::contract::{CartesianSetpoint, Command};
use crate::events::RunEvent;
use crate::ids::RobotId;
use crate::inputs::InputValue;
pub use crate::room::robot::Effector;
use crate::room::robot::RobotModel;
use crate::sim::servo::ServoState;

/// The changing state of one device.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceState {
    /// The last joint set-point sent to the drive (what a twist integrates from).
    pub setpoint: Vec<f64>,
    /// The tool is on.
    pub tool_on: bool,
    /// Ticks with the tool on.
    pub tool_on_ticks: u64,
    /// The torques the drive applies (after its limits).
    pub torque: Vec<f64>,
    /// Whether the last torque set-point was cut.
    pub torque_saturated: bool,
    /// Ticks in which a torque was cut.
    pub torque_saturated_ticks: u64,
    /// A guided robot's hand is out of its reach (reported once per episode).
    pub guide_lost: bool,
}

impl DeviceState {
    /// At rest at `q0`, tool off, no torque.
    pub fn initial(q0: &[f64]) -> Self {
        Self {
            setpoint: q0.to_vec(),
            tool_on: false,
            tool_on_ticks: 0,
            torque: vec![0.0; q0.len()],
            torque_saturated: false,
            torque_saturated_ticks: 0,
            guide_lost: false,
        }
    }
}

/// Damping λ of the twist's least squares (m or rad): keeps the step bounded near a
/// singularity at the cost of a small error there.
const TWIST_DAMPING: f64 = 1e-3;

/// Applies a task's command to its device at tick `n`: resolves the set-point, queues it on
/// the servo, sets the torques and the tool.
pub fn apply(
    id: RobotId,
    robot: &RobotModel,
    dev: &mut DeviceState,
    servo: &mut ServoState,
    cmd: &Command,
    n: Tick,
    events: &mut Vec<RunEvent>,
) {
    if cmd.fresh {
        // Joints go to the servo as they are (no copy: this runs at every control tick);
        // a Cartesian set-point is resolved into joints first.
        let resolved = match &cmd.cartesian {
            None => Ok(None),
            Some(CartesianSetpoint::Pose(target)) => {
                resolve_pose(robot, target, &dev.setpoint).map(Some)
            }
            Some(CartesianSetpoint::Twist {
                linear,
                angular,
                period_s,
            }) => resolve_twist(robot, linear, angular, *period_s, &dev.setpoint).map(Some),
        };
        match resolved {
            Ok(q) => {
                let q = q.as_deref().unwrap_or(&cmd.joint);
                if q.len() == dev.setpoint.len() && q.iter().all(|v| v.is_finite()) {
                    robot.servo.command(servo, n, q);
                    dev.setpoint.copy_from_slice(q);
                } else {
                    events.push(RunEvent::SetpointUnresolved {
                        robot: id,
                        why: "the joints are not finite or not one per joint".into(),
                    });
                }
            }
            Err(why) => events.push(RunEvent::SetpointUnresolved { robot: id, why }),
        }
    }
    if let Some(tau) = &cmd.torque {
        set_torque(id, robot, dev, tau, events);
    }
    if let Some(on) = cmd.tool_enable
        && on != dev.tool_on
    {
        dev.tool_on = on;
        if robot.effector.is_some() {
            events.push(RunEvent::ToolSwitched { robot: id, on });
        }
    }
}

/// Counts the tick's tool time and torque saturation (after the tasks ran).
pub fn tick(dev: &mut DeviceState) {
    dev.tool_on_ticks += u64::from(dev.tool_on);
    dev.torque_saturated_ticks += u64::from(dev.torque_saturated);
}

fn set_torque(
    id: RobotId,
    robot: &RobotModel,
    dev: &mut DeviceState,
    tau: &[f64],
    events: &mut Vec<RunEvent>,
) {
    let mut first_cut = None;
    for (j, t) in dev.torque.iter_mut().enumerate() {
        let asked = tau.get(j).copied().unwrap_or(0.0);
        let asked = if asked.is_finite() { asked } else { 0.0 };
        let limit = robot.servo.limits.get(j).map_or(0.0, |l| l.effort);
        *t = asked.clamp(-limit, limit);
        if asked.abs() > limit && first_cut.is_none() {
            first_cut = Some((j, asked, limit));
        }
    }
    let was = dev.torque_saturated;
    dev.torque_saturated = first_cut.is_some();
    if let (false, Some((joint, asked, limit))) = (was, first_cut) {
        events.push(RunEvent::TorqueSaturated {
            robot: id,
            joint,
            asked,
            limit,
        });
    }
}

/// The joints that put the tool at `target` (closed-form IK, nearest `current`).
pub fn resolve_pose(
    robot: &RobotModel,
    target: &Isometry3<f64>,
    current: &[f64],
) -> Result<Vec<f64>, String> {
    let delta = match robot.description.analytic.map(|a| a.kind) {
        Some(crate::kinematics::closed_form::AnalyticKind::Lbr7(r)) => {
            <[f64; 7]>::try_from(current).map_or(0.0, |q| r.delta_of(&q).0)
        }
        _ => 0.0,
    };
    let mut out = current.to_vec();
    crate::control::solve::tool_ik(robot, target, current, delta, None, &mut out)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// The joints after holding the tool twist `(v, ω)` (world) for `period_s` from `current`:
/// `q + Jᵀ(JJᵀ + λ²I)⁻¹ (v; ω) T`, within the position limits.
pub fn resolve_twist(
    robot: &RobotModel,
    v: &nalgebra::Vector3<f64>,
    w: &nalgebra::Vector3<f64>,
    period_s: f64,
    current: &[f64],
) -> Result<Vec<f64>, String> {
    if !(period_s > 0.0) || !v.iter().chain(w.iter()).all(|x| x.is_finite()) {
        return Err("the twist is not finite".into());
    }
    let j = robot.world_jacobian(current)?;
    let mut x = DVector::zeros(6);
    x.fixed_rows_mut::<3>(0).copy_from(&(v * period_s));
    x.fixed_rows_mut::<3>(3).copy_from(&(w * period_s));
    let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * (TWIST_DAMPING * TWIST_DAMPING);
    let y = jjt
        .cholesky()
        .ok_or_else(|| "the Jacobian's normal matrix is not positive definite".to_string())?
        .solve(&x);
    let dq = j.transpose() * y;
    Ok(current
        .iter()
        .zip(dq.iter())
        .zip(&robot.servo.limits)
        .map(|((q, d), l)| (q + d).clamp(l.lower, l.upper))
        .collect())
}

/// A robot held by the hand follows the hand's pose input: its tool is put there by IK, the
/// set-point queued at tick `n`. A pose it cannot reach leaves it where it was.
pub fn guide(
    id: RobotId,
    robot: &RobotModel,
    dev: &mut DeviceState,
    servo: &mut ServoState,
    input: Option<&InputValue>,
    n: Tick,
    events: &mut Vec<RunEvent>,
) {
    let Some(InputValue::Pose(hand)) = input else {
        return;
    };
    match resolve_pose(robot, hand, &dev.setpoint) {
        Ok(q) => {
            robot.servo.command(servo, n, &q);
            dev.setpoint = q;
            dev.guide_lost = false;
        }
        Err(why) => {
            // Said once per episode: the hand stays out of reach for many ticks.
            if !dev.guide_lost {
                events.push(RunEvent::SetpointUnresolved { robot: id, why });
            }
            dev.guide_lost = true;
        }
    }
}
