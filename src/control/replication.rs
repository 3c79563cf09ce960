//! Control mode 5, motion replication (book ch. 9, §10.3, L6370; spec
//! planning-replication-control.md §3.1–3.3, §4.7), as two tasks that talk through a typed
//! output:
//!
//! - `executor = "master_console"` on the master arm the surgeon's hand moves: it measures
//!   the master's tool pose by its encoders, filters the tremor out of its position (TF-B on
//!   the à trous bands by default, TF-A as an option, §3.2.2), applies the safety clamp (the
//!   filtered position never more than δ_safe from the raw one), reads the clutch pedal, and
//!   publishes a [`MasterMotion`]. With force feedback it reads the replicator's force/torque
//!   sensor and drives the master's joints with `τ = J_mᵀ(−k_f R_mapᵀ f_tool; 0)` plus the
//!   torques that hold the master's own weight (§3.3, §4.7 step 5).
//! - `executor = "replication"` on the replicator: at each update it reads the console's last
//!   output; when the clutch engages it stores the filtered master pose and its tool pose
//!   (the anchor), then commands `p = p_t0 + s R_map (F[p_m] − F[p_m0])` with the orientation
//!   1:1 incremental (§3.1), moved by its correctors' plan correction since the anchor (mode 3
//!   keeps the tool on the moving tissue, §4.8), the tool speed limited; released, the tool
//!   stays where it is.
//!
//! Inputs: encoders, the console's output, the pedal, the force sensor. Outputs: a pose
//! set-point the device resolves by IK (replicator), joint torques (master).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::{RobotId, SensorId, TaskId};
use crate::motion::replication::{ClutchAnchor, Scaling, slew_limit};
use crate::motion::tremor::{BandFilter, RegressionFilter, Regressor, clamp_to_raw};
use crate::room::robot::RobotModel;
use crate::sensors::Reading;

use super::contract::{CartesianSetpoint, Command, ExecInput, Executor, MasterMotion, TaskOutput};

/// Which tremor filter the console runs (spec §3.2.2).
#[derive(Clone, Debug, PartialEq)]
pub enum TremorFilterKind {
    /// TF-B: the à trous bands, each kept by its gain.
    Bands(Vec<f64>),
    /// TF-A: regression over a window, intended motion beyond `delta` passes.
    Regression {
        /// Window (samples).
        window: usize,
        /// δ (m).
        delta: f64,
        /// The regressor.
        regressor: Regressor,
    },
    /// No filter (the unfiltered variant).
    Off,
}

/// Force feedback from the replicator's tool to the master's joints.
#[derive(Clone, Debug)]
pub struct Feedback {
    /// The replicator's force/torque sensor.
    pub sensor: SensorId,
    /// The replicator (its flange orients the sensor's reading).
    pub replicator: RobotId,
    /// Its model, for its flange by forward kinematics.
    pub replicator_model: std::sync::Arc<RobotModel>,
    /// k_f: the force at the master per newton at the tool.
    pub gain: f64,
    /// The tool's weight the sensor reads with the contact (world, N), taken out.
    pub payload_weight: Vector3<f64>,
}

impl PartialEq for Feedback {
    fn eq(&self, other: &Self) -> bool {
        self.sensor == other.sensor
            && self.replicator == other.replicator
            && self.gain == other.gain
            && self.payload_weight == other.payload_weight
            && std::sync::Arc::ptr_eq(&self.replicator_model, &other.replicator_model)
    }
}

/// A master console's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ConsolePlan {
    /// The tremor filter.
    pub filter: TremorFilterKind,
    /// δ_safe (m): the filtered position is kept this close to the raw one.
    pub delta_safe_m: f64,
    /// The clutch pedal's input channel (None: always engaged).
    pub clutch: Option<usize>,
    /// Force feedback, if any.
    pub feedback: Option<Feedback>,
    /// R_map (to bring the tool's force back into the master's frame).
    pub tool_from_master: UnitQuaternion<f64>,
    /// Gravity (world) for the master's gravity compensation (None: not compensated).
    pub gravity: Option<Vector3<f64>>,
}

/// The console's filter state.
#[derive(Clone, Debug, PartialEq)]
pub enum FilterState {
    /// TF-B.
    Bands(BandFilter),
    /// TF-A.
    Regression(Box<RegressionFilter>),
    /// Off.
    Off,
}

/// What a console remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ConsoleState {
    /// The filter, built at the first update.
    pub filter: Option<FilterState>,
    /// Updates at which the safety clamp moved the filtered position.
    pub clamps: u64,
    /// The force rendered at the master at the last update (world, N).
    pub rendered_force: Vector3<f64>,
    /// The torques asked at the last update, less the gravity compensation.
    pub feedback_torque: Vec<f64>,
    /// The master's joints (by its encoders) those torques were computed at.
    pub feedback_q: Vec<f64>,
    /// The last update published a motion.
    pub published: bool,
}

impl ConsolePlan {
    fn new_filter(&self) -> FilterState {
        match &self.filter {
            TremorFilterKind::Bands(g) => FilterState::Bands(BandFilter::new(g.clone())),
            TremorFilterKind::Regression {
                window,
                delta,
                regressor,
            } => RegressionFilter::new(*window, *delta, regressor.clone())
                .map(|f| FilterState::Regression(Box::new(f)))
                .unwrap_or(FilterState::Off),
            TremorFilterKind::Off => FilterState::Off,
        }
    }
}

impl Executor for ConsolePlan {
    type State = ConsoleState;

    fn update(
        &self,
        _id: TaskId,
        device: (RobotId, &RobotModel),
        st: &mut ConsoleState,
        input: &ExecInput<'_>,
        out: &mut Command,
    ) {
        let (robot_id, robot) = device;
        let inbox = input.inbox;
        let Some(q) = inbox.encoders(robot_id) else {
            return;
        };
        let Some(raw) = robot.world_from_tool(q) else {
            return;
        };
        let measured_at: Tick = inbox
            .reading(SensorId::from_index(inbox.encoder_of[robot_id.index()]))
            .map_or(0, |r| r.measured_at);
        let p = raw.translation.vector;
        let filter = st.filter.get_or_insert_with(|| self.new_filter());
        let f = match filter {
            FilterState::Bands(b) => b.filter(&p),
            FilterState::Regression(r) => r.filter(&p),
            FilterState::Off => p,
        };
        let (f, clamped) = clamp_to_raw(&p, &f, self.delta_safe_m);
        st.clamps += u64::from(clamped);
        let engaged = self.clutch.is_none_or(|ch| inbox.switch(ch) == Some(true));
        out.output = Some(TaskOutput::MasterMotion(MasterMotion {
            raw,
            filtered: Isometry3::from_parts(Translation3::from(f), raw.rotation),
            engaged,
            clamped,
            measured_at,
        }));
        st.published = true;
        // Force feedback and gravity compensation (spec §3.3, §4.7 step 5).
        let mut tau = match self.gravity {
            Some(g) => robot
                .gravity_torques(q, &g)
                .map(|t| t.iter().copied().collect())
                .unwrap_or_else(|_| vec![0.0; q.len()]),
            None => vec![0.0; q.len()],
        };
        st.feedback_torque.clear();
        st.feedback_torque.resize(q.len(), 0.0);
        st.feedback_q.clear();
        st.feedback_q.extend_from_slice(q);
        if let Some(fb) = &self.feedback {
            let force = match (
                inbox.reading(fb.sensor).map(|r| &r.value),
                inbox
                    .encoders(fb.replicator)
                    .and_then(|qr| fb.replicator_model.description.flange_pose(qr).ok()),
            ) {
                (Some(Reading::Wrench(w)), Some(flange)) => {
                    let world_from_flange = fb.replicator_model.world_from_base * flange;
                    world_from_flange.rotation * w.force - fb.payload_weight
                }
                _ => Vector3::zeros(),
            };
            let at_master = self.tool_from_master.inverse() * (-force * fb.gain);
            st.rendered_force = at_master;
            if let Ok(j) = robot.world_jacobian(q) {
                for (i, t) in tau.iter_mut().enumerate() {
                    let col = j.fixed_view::<3, 1>(0, i);
                    let ti = col.dot(&at_master);
                    *t += ti;
                    st.feedback_torque[i] = ti;
                }
            }
        }
        out.torque = Some(tau);
    }
}

/// A replicator's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplicationPlan {
    /// The console task it follows.
    pub master: TaskId,
    /// s and R_map.
    pub scaling: Scaling,
    /// The tool's speed limit (m/s).
    pub max_speed_m_s: f64,
    /// The task's period (s).
    pub period_s: f64,
    /// Whether the tool moves with the corrector's target (mode 5 + 3).
    pub compensate: bool,
}

/// What a replicator remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplicationState {
    /// The clutch's anchor while engaged.
    pub anchor: Option<ClutchAnchor>,
    /// The plan correction when the clutch engaged, or when the compensator first placed
    /// the target after that (mode 3 moves the tool from there).
    pub correction_at_anchor: Option<Isometry3<f64>>,
    /// The tool pose last commanded.
    pub last_target: Option<Isometry3<f64>>,
    /// The tool pose the scaled master motion asks, before the target's motion is added.
    pub last_scaled: Option<Isometry3<f64>>,
    /// The tool pose the scaling asked before the speed limit, at the last update.
    pub last_asked: Option<Isometry3<f64>>,
    /// Updates cut by the speed limit.
    pub speed_limited: u64,
}

impl Executor for ReplicationPlan {
    type State = ReplicationState;

    fn update(
        &self,
        id: TaskId,
        device: (RobotId, &RobotModel),
        st: &mut ReplicationState,
        input: &ExecInput<'_>,
        out: &mut Command,
    ) {
        let (robot_id, robot) = device;
        let inbox = input.inbox;
        let Some(TaskOutput::MasterMotion(m)) = inbox.output(self.master) else {
            return;
        };
        let Some(tool_now) = inbox
            .encoders(robot_id)
            .and_then(|q| robot.world_from_tool(q))
        else {
            return;
        };
        // A motion compensator places the target only once its model is fitted: until then
        // its correction is not a position, and the tool starts riding the target from the
        // first one that is (no jump when the model arrives after the clutch).
        let placed = input
            .correction
            .tracking
            .as_ref()
            .is_none_or(|t| t.predicted_m.is_some());
        match (m.engaged, st.anchor.is_some()) {
            (true, false) => {
                st.anchor = Some(ClutchAnchor {
                    master: m.filtered,
                    tool: st.last_target.unwrap_or(tool_now),
                });
                st.correction_at_anchor = placed.then_some(input.correction.world_from_plan);
                out.events.push(RunEvent::Clutch {
                    task: id,
                    engaged: true,
                });
            }
            (false, true) => {
                st.anchor = None;
                out.events.push(RunEvent::Clutch {
                    task: id,
                    engaged: false,
                });
            }
            _ => {}
        }
        let Some(anchor) = st.anchor else {
            // Released: the tool stays where it is (no new set-point).
            return;
        };
        if st.correction_at_anchor.is_none() && placed {
            st.correction_at_anchor = Some(input.correction.world_from_plan);
        }
        let mut target = self.scaling.tool_pose(&anchor, &m.filtered);
        st.last_scaled = Some(target);
        if let Some(c0) = st.correction_at_anchor
            && self.compensate
        {
            target = input.correction.world_from_plan * c0.inverse() * target;
        }
        st.last_asked = Some(target);
        let from = st.last_target.unwrap_or(tool_now).translation.vector;
        let (p, cut) = slew_limit(
            &from,
            &target.translation.vector,
            self.max_speed_m_s,
            self.period_s,
        );
        st.speed_limited += u64::from(cut);
        let target = Isometry3::from_parts(Translation3::from(p), target.rotation);
        st.last_target = Some(target);
        out.cartesian = Some(CartesianSetpoint::Pose(target));
        out.fresh = true;
        out.pose_error = Some((
            (tool_now.translation.vector - p).norm(),
            tool_now.rotation.angle_to(&target.rotation),
        ));
    }
}
