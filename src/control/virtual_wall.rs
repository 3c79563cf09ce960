//! `executor = "virtual_wall"`: control mode 4 (book §10.2, L6369; spec
//! planning-replication-control.md §4.6). The surgeon pushes the bur's handle; the arm
//! moves by admittance, `v_s = K_v f_op`, with `f_op` the handle's force/torque reading less
//! the tool's weight (spec §3.3); the bur's centre in the bone's frame — the bone tracked by
//! its marker fixture — gives the constraints of the allowed region Ω (the planned cut eroded
//! by the bur radius) within the margin, and the wall law ([`crate::planning::wall`]: the
//! ramp and the return term for one constraint, the QP at an edge or a corner) turns `v_s`
//! into the velocity sent, as a twist the device resolves by the arm's Jacobian. The tool's
//! orientation is held. The bur runs only while its centre is within ε_pen of Ω, and only
//! while the bone's last measurement is recent (`max_age`): a hidden fixture stops the bur
//! and holds the arm.
//!
//! Inputs: the arm's encoders (the bur by forward kinematics), the tracker's reading of the
//! bone's markers, the handle's force/torque sensor. Output: a twist, the bur enable. With
//! `enabled = false` the wall is gone: the arm follows the hand and the bur always runs
//! (what the scene's failing variant shows).

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::ids::{RobotId, SensorId, TaskId};
use crate::kinematics::statics::{Wrench, payload_gravity_wrench};
use crate::motion::replication::Admittance;
use crate::planning::region::{Constraint, Region};
use crate::planning::wall::WallLaw;
use crate::room::robot::RobotModel;
use crate::sensors::Reading;

use super::contract::{CartesianSetpoint, Command, ExecInput, Executor};

/// A virtual wall's plan and parameters (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct WallPlan {
    /// The bone cut (its frame is the plan's; the probes score its voxels).
    pub bone: crate::ids::BodyId,
    /// Ω for the bur's centre, in the bone's frame (m): the planned cut eroded by the bur.
    pub region: Region,
    /// Margin, return gain, ε_pen.
    pub law: WallLaw,
    /// The wall is on (false: the hand moves the bur freely and it always runs).
    pub enabled: bool,
    /// The tracker that follows the bone.
    pub tracker: SensorId,
    /// The bone's marker fixture, as an index among the tracker's tools.
    pub bone_tool: usize,
    /// `tool_from_bone` of the fixture (its mount on the bone).
    pub fixture_from_bone: Isometry3<f64>,
    /// `world_from_tracker`.
    pub world_from_tracker: Isometry3<f64>,
    /// The oldest bone measurement (ticks) the wall may rely on: older, the arm holds and the
    /// bur stops (a bone that moved while hidden would be cut where it no longer is).
    pub max_age_ticks: crate::clock::Tick,
    /// The handle's force/torque sensor.
    pub force_sensor: SensorId,
    /// The tool beyond the sensor: mass (kg) and centre of mass in the flange frame (m).
    pub payload: (f64, Point3<f64>),
    /// Gravity (world, m/s²).
    pub gravity: Vector3<f64>,
    /// v = K_v f_op.
    pub admittance: Admittance,
    /// The fastest the bur is moved (m/s).
    pub max_speed_m_s: f64,
    /// Gain (1/s) that holds the tool's orientation.
    pub orientation_gain: f64,
    /// The task's period (s).
    pub period_s: f64,
}

/// What a virtual wall remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WallState {
    /// The tool orientation held (from the first update).
    pub hold: Option<UnitQuaternion<f64>>,
    /// The bone's pose as last tracked.
    pub world_from_bone: Option<Isometry3<f64>>,
    /// The bur's distance to Ω by the controller's belief (m).
    pub distance_m: f64,
    /// The bur is allowed on.
    pub bur_on: bool,
    /// Updates at which the QP resolved several constraints.
    pub qp_updates: u64,
    /// The speed commanded and sent at the last update (m/s), for the tangential ratio.
    pub last_commanded: Vector3<f64>,
    /// The velocity sent at the last update (m/s).
    pub last_sent: Vector3<f64>,
    /// Updates held because the bone's measurement was too old.
    pub stale_updates: u64,
    /// The constraints near the bur at the last update (kept: no allocation per tick).
    pub constraints: Vec<Constraint>,
}

impl Executor for WallPlan {
    type State = WallState;

    fn update(
        &self,
        _id: TaskId,
        device: (RobotId, &RobotModel),
        st: &mut WallState,
        input: &ExecInput<'_>,
        out: &mut Command,
    ) {
        let (robot_id, robot) = device;
        let inbox = input.inbox;
        let Some(q) = inbox.encoders(robot_id) else {
            return;
        };
        let Some(world_from_tool) = robot.world_from_tool(q) else {
            return;
        };
        let Some(world_from_flange) = robot
            .description
            .flange_pose(q)
            .ok()
            .map(|f| robot.world_from_base * f)
        else {
            return;
        };
        if let Some(Reading::Tracked(frame)) = inbox.reading(self.tracker).map(|r| &r.value)
            && let Some(Some(bone)) = frame.tools.get(self.bone_tool)
        {
            st.world_from_bone =
                Some(self.world_from_tracker * bone.tracker_from_tool * self.fixture_from_bone);
        }
        let hold = *st.hold.get_or_insert(world_from_tool.rotation);
        let stale = inbox
            .tool_age(self.tracker, self.bone_tool, input.now.tick)
            .is_none_or(|age| age > self.max_age_ticks);
        st.stale_updates += u64::from(stale && self.enabled);
        // The operator's push: the handle's reading, in the world, less the tool's weight.
        let v_s = match inbox.reading(self.force_sensor).map(|r| &r.value) {
            Some(Reading::Wrench(w)) => {
                let r = world_from_flange.rotation;
                let measured = Wrench {
                    force: r * w.force,
                    moment: r * w.moment,
                };
                let com = world_from_flange * self.payload.1;
                let o = Point3::from(world_from_flange.translation.vector);
                let weight = payload_gravity_wrench(self.payload.0, &com, &o, &self.gravity);
                self.admittance
                    .velocity(&Admittance::operator(&measured, &weight))
                    .0
            }
            _ => Vector3::zeros(),
        };
        let v_s = cap(v_s, self.max_speed_m_s);
        let tip = Point3::from(world_from_tool.translation.vector);
        let v = match (self.enabled, st.world_from_bone) {
            (true, Some(world_from_bone)) if !stale => {
                let p_b = world_from_bone.inverse_transform_point(&tip);
                let r = world_from_bone.rotation;
                let cs = &mut st.constraints;
                self.region.constraints_into(&p_b, self.law.margin, cs);
                st.distance_m = self.region.distance(&p_b);
                let c = self.law.constrain(&(r.inverse() * v_s), cs);
                st.qp_updates += u64::from(c.qp);
                st.bur_on = self.law.bur_allowed(st.distance_m);
                r * c.velocity
            }
            // Without a recent bone pose there is no wall to respect: the bur stays still and
            // off until the fixture is seen again.
            (true, _) => {
                st.bur_on = false;
                Vector3::zeros()
            }
            (false, _) => {
                st.bur_on = true;
                v_s
            }
        };
        st.last_commanded = v_s;
        st.last_sent = v;
        let w = (hold * world_from_tool.rotation.inverse()).scaled_axis() * self.orientation_gain;
        out.cartesian = Some(CartesianSetpoint::Twist {
            linear: v,
            angular: w,
            period_s: self.period_s,
        });
        out.fresh = true;
        out.tool_enable = Some(st.bur_on);
    }
}

fn cap(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n.is_finite() {
        v * (max / n)
    } else if !n.is_finite() {
        Vector3::zeros()
    } else {
        v
    }
}
