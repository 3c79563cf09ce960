//! What happened in a run, typed (replacing `(robot, &str, String)` tuples): each event
//! carries the ids and the data of its cause, and is turned into words only at the report
//! and the recording, where [`RunEvent::describe`] names the parts.

use crate::ids::{BodyId, RobotId, SensorId, StageId, TaskId};
use crate::kinematics::{IkError, KinError, TrajectoryError};

/// What a robot link touched or stopped touching.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Touched {
    /// A scene body.
    Body(BodyId),
    /// The floor.
    Floor,
    /// A link of another robot.
    Robot(RobotId),
}

/// What an inverse-kinematics request asked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkTarget {
    /// The tool pose of a path at time `t_s`, at `position_m` (world).
    ToolPose {
        /// Path time (s).
        t_s: f64,
        /// Tool position (world, m).
        position_m: [f64; 3],
    },
    /// Beam target `index` of a C-arm, at `point_m` (world).
    Aim {
        /// Index of the target in the task.
        index: usize,
        /// Target point (world, m).
        point_m: [f64; 3],
    },
}

/// Why a corrector left its plan as it was at an acquisition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CorrectionSkip {
    /// Fewer than three fiducials were located in both the reference and the image.
    TooFewFiducials {
        /// How many were.
        located: usize,
    },
    /// The located fiducials do not determine a rigid transform (collinear, say).
    Degenerate,
    /// A marker-less acquisition matched no phase of the 4D CT (the reference structure or
    /// every other one off the detectors).
    NoPhaseMatch,
    /// The acquisition has not the images a DRR registration compares (one per view).
    NoImages,
    /// The DRR registration found no pose (the images match no library entry, or the
    /// answer is not finite).
    NoDrrMatch,
    /// The reference base was not seen near the shot's exposure.
    NoReference,
}

/// Why a LINAC's beam is off (control spec §4.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BeamOffReason {
    /// The correlation model is not trained yet.
    Training,
    /// A surrogate marker is missing from the tracker's latest reading (index among its
    /// watched markers).
    SurrogateLost {
        /// The tracker.
        sensor: SensorId,
        /// The marker.
        marker: usize,
    },
    /// The tracker's latest reading is (or would be before the next check) too old; None if
    /// there has been none.
    SurrogateStale {
        /// Its age (s).
        age_s: Option<f64>,
    },
    /// The model residual at the last x-ray exceeds ε_model.
    ModelResidual {
        /// The residual (m).
        residual_m: f64,
    },
    /// The model has not been checked against an x-ray for too long.
    ModelOld {
        /// Time since that x-ray (s); None if never.
        age_s: Option<f64>,
    },
    /// The target is outside the reachable workspace.
    Unreachable,
    /// The arm moves between beam nodes.
    BetweenNodes,
    /// The predictor is still warming up.
    PredictorWarmUp,
    /// The surrogate is outside the range the model was trained on.
    OutOfModelRange,
    /// The tool is not at the pose asked yet.
    NotSettled {
        /// Its distance from it (m).
        error_m: f64,
    },
    /// Another safety check holds the device.
    DeviceHeld,
    /// The executor sent no set-point.
    NoSetpoint,
    /// A corrector halted the plan.
    PlanHalted,
    /// The plan waits for its registration (or a registration is being computed).
    Registering,
}

impl BeamOffReason {
    /// The reason as the report names it.
    pub fn kind(&self) -> &'static str {
        match self {
            BeamOffReason::Training => "training",
            BeamOffReason::SurrogateLost { .. } => "surrogate_lost",
            BeamOffReason::SurrogateStale { .. } => "surrogate_stale",
            BeamOffReason::ModelResidual { .. } => "model_residual",
            BeamOffReason::ModelOld { .. } => "model_old",
            BeamOffReason::Unreachable => "unreachable",
            BeamOffReason::BetweenNodes => "between_nodes",
            BeamOffReason::PredictorWarmUp => "predictor_warm_up",
            BeamOffReason::OutOfModelRange => "out_of_model_range",
            BeamOffReason::NotSettled { .. } => "not_settled",
            BeamOffReason::DeviceHeld => "device_held",
            BeamOffReason::NoSetpoint => "no_setpoint",
            BeamOffReason::PlanHalted => "plan_halted",
            BeamOffReason::Registering => "registering",
        }
    }
}

/// One event of a run.
#[derive(Clone, Debug, PartialEq)]
pub enum RunEvent {
    /// A robot started touching something (one per pair and episode).
    ContactStarted {
        /// The robot.
        robot: RobotId,
        /// What it touches.
        other: Touched,
    },
    /// A robot stopped touching something.
    ContactEnded {
        /// The robot.
        robot: RobotId,
        /// What it touched.
        other: Touched,
    },
    /// A task's inverse kinematics found no configuration; the device keeps its last
    /// set-point.
    IkFailed {
        /// The task.
        task: TaskId,
        /// Its device.
        robot: RobotId,
        /// What was asked.
        target: IkTarget,
        /// Why, with the data of the failing quantity.
        error: IkError,
    },
    /// A task could not plan its motion to a solved configuration; the device holds.
    PlanFailed {
        /// The task.
        task: TaskId,
        /// Its device.
        robot: RobotId,
        /// The target it was moving to.
        aim: usize,
        /// Why.
        error: TrajectoryError,
    },
    /// Forward kinematics failed, so the robot's links were not posed this step.
    FkFailed {
        /// The robot.
        robot: RobotId,
        /// Why.
        error: KinError,
    },
    /// A tracker stopped seeing a marker (occluded, out of the volume, or turned away).
    MarkerOccluded {
        /// The tracker.
        sensor: SensorId,
        /// Index among the tracker's watched markers.
        marker: usize,
    },
    /// A tracker sees a marker again.
    MarkerVisible {
        /// The tracker.
        sensor: SensorId,
        /// Index among the tracker's watched markers.
        marker: usize,
    },
    /// A tracker lost a tool (fewer than 3 markers seen).
    ToolLost {
        /// The tracker.
        sensor: SensorId,
        /// Index among the tracker's tools.
        tool: usize,
    },
    /// A tracker located a tool again.
    ToolFound {
        /// The tracker.
        sensor: SensorId,
        /// Index among the tracker's tools.
        tool: usize,
    },
    /// A sensor's dropout burst started: its next `samples` samples are lost.
    SampleDropped {
        /// The sensor.
        sensor: SensorId,
        /// Length of the burst (samples).
        samples: u64,
    },
    /// An x-ray acquisition (one exposure of both pairs).
    XrayTaken {
        /// The imager.
        sensor: SensorId,
        /// Fiducials localised (None for an imager that localises none: a C-arm's single
        /// view).
        fiducials_seen: Option<usize>,
        /// The 4D-CT phase a marker-less imager matched (None for fiducial imaging or no
        /// match).
        phase: Option<f64>,
        /// Pixel images taken.
        images: usize,
    },
    /// A corrector registered its plan on its first acquisition.
    PlanRegistered {
        /// The task.
        task: TaskId,
        /// The imager.
        sensor: SensorId,
        /// Fiducials located.
        fiducials: usize,
    },
    /// A corrector moved its plan: the deviation exceeded its threshold.
    PlanCorrected {
        /// The task.
        task: TaskId,
        /// Centroid deviation corrected (m).
        translation_m: f64,
        /// Rotation corrected (rad).
        rotation_rad: f64,
    },
    /// A corrector halted its plan: the deviation exceeded its hard limit, which needs an
    /// operator.
    PlanHalted {
        /// The task.
        task: TaskId,
        /// Centroid deviation (m).
        deviation_m: f64,
        /// The limit (m).
        limit_m: f64,
    },
    /// A corrector could not use an acquisition.
    CorrectionSkipped {
        /// The task.
        task: TaskId,
        /// The imager.
        sensor: SensorId,
        /// Why.
        why: CorrectionSkip,
    },
    /// A safety check holds the task's device: a tracked tool's measurement is stale.
    SafetyHold {
        /// The task.
        task: TaskId,
        /// The tracker.
        sensor: SensorId,
        /// Index among the tracker's tools.
        tool: usize,
        /// Age of the last measurement (s); None if never measured.
        age_s: Option<f64>,
    },
    /// The task's safety checks let its device move again.
    SafetyReleased {
        /// The task.
        task: TaskId,
    },
    /// A motion-compensation corrector took an x-ray pair: the model residual against it
    /// (None while training), and whether the model was refitted.
    CorrelationUpdated {
        /// The task.
        task: TaskId,
        /// Pairs in the model's window (or collected for the first fit).
        pairs: usize,
        /// `‖f(x_i) − p_i‖` with the model before the pair (m).
        residual_m: Option<f64>,
        /// The model was (re)fitted.
        refitted: bool,
        /// The target the x-ray shows (world, m): the pair's `p_i`.
        target_m: [f64; 3],
        /// The model's estimate for the pair before the refit, `f(x_i)` (world, m).
        model_m: Option<[f64; 3]>,
    },
    /// A model residual beyond the alarm marked the model outdated: it is retrained from the
    /// new pairs.
    CorrelationRestarted {
        /// The task.
        task: TaskId,
        /// The residual (m).
        residual_m: f64,
    },
    /// The device latency was measured (motion spec §1.3): the delay of the tracked tool
    /// behind the commanded correction now sets the prediction horizon.
    LatencyCalibrated {
        /// The task.
        task: TaskId,
        /// The measured delay (ms).
        delay_ms: f64,
        /// The latency assumed before (ms).
        assumed_ms: f64,
    },
    /// A latency calibration window gave no estimate (too little motion, or the best shift
    /// at the edge of the search); another window follows.
    LatencyCalibrationFailed {
        /// The task.
        task: TaskId,
        /// Why.
        why: String,
    },
    /// An x-ray could not be paired: no surrogate sample around its acquisition time.
    CorrelationSkipped {
        /// The task.
        task: TaskId,
    },
    /// The beam of a task was switched on.
    BeamOn {
        /// The task.
        task: TaskId,
    },
    /// The beam of a task was switched off.
    BeamOff {
        /// The task.
        task: TaskId,
        /// Why.
        why: BeamOffReason,
    },
    /// A tracking task's target left the reachable workspace: the device holds its pose.
    TargetUnreachable {
        /// The task.
        task: TaskId,
        /// The tool position asked for (world, m).
        position_m: [f64; 3],
    },
    /// A tracking task's target is reachable again.
    TargetReachable {
        /// The task.
        task: TaskId,
    },
    /// A path task took a new commanded target (`target.input`).
    TargetCommanded {
        /// The task.
        task: TaskId,
        /// The target's position in the plan's frame (m).
        position_m: [f64; 3],
        /// The time the tool takes to get there (s).
        transit_s: f64,
    },
    /// A pivot calibration was solved.
    PivotCalibrated {
        /// The stage.
        calibration: StageId,
        /// Poses used.
        poses: usize,
        /// RMS residual (m).
        rms_m: f64,
        /// The tip in the tool frame (m).
        tip_m: [f64; 3],
    },
    /// A hand-eye calibration solved `A X = Y B`.
    HandEyeCalibrated {
        /// The stage.
        calibration: StageId,
        /// Pose pairs used.
        poses: usize,
        /// The largest position residual of the direct solution (m).
        residual_m: f64,
    },
    /// A C-arm's focal length was calibrated from a sphere phantom's images.
    FocalCalibrated {
        /// The stage.
        calibration: StageId,
        /// Shots used.
        shots: usize,
        /// The mean f̂ (mm).
        focal_mm: f64,
        /// The largest RMS reprojection residual of a shot (px).
        residual_px: f64,
    },
    /// A calibration stage could not solve (too few poses, no rotation).
    CalibrationFailed {
        /// The stage.
        calibration: StageId,
        /// Why.
        why: String,
    },
    /// A digitiser's pedal press gave a landmark.
    LandmarkDigitised {
        /// The stage.
        stage: StageId,
        /// The landmark's index in the protocol.
        landmark: usize,
        /// Readings averaged.
        samples: u32,
    },
    /// A pedal press's window passed without a reading that located the pointer (and the
    /// reference): the landmark is missing.
    LandmarkMissed {
        /// The stage.
        stage: StageId,
        /// The landmark's index in the protocol.
        landmark: usize,
    },
    /// A digitiser's swipes ended.
    SurfaceDigitised {
        /// The stage.
        stage: StageId,
        /// Points taken.
        points: usize,
        /// Readings in the swipes that lacked the pointer or the reference.
        missed: u64,
    },
    /// A DRR registration registered an acquisition's images to the CT; its decision
    /// applies after the pause.
    ImagesRegistered {
        /// The task.
        task: TaskId,
        /// The imager.
        sensor: SensorId,
        /// The CT's measured displacement from where the plan assumes it, at the target (m).
        deviation_m: f64,
        /// DRRs the refinement rendered.
        renders: usize,
        /// The pause the plan waits for it (s).
        pause_s: f64,
    },
    /// A registering corrector registered the plan (or registered it again on new points).
    PointsRegistered {
        /// The task.
        task: TaskId,
        /// Landmarks used.
        landmarks: usize,
        /// Their FRE (m).
        fre_m: f64,
        /// Surface points used by the ICP (0 before the swipes).
        surface_points: usize,
        /// The ICP's RMS distance (m), with surface points.
        icp_rms_m: Option<f64>,
    },
    /// The landmarks fit much better in another order: a landmark was likely touched out of
    /// turn (book Example 5.1). The registration keeps the protocol's order.
    LandmarksSwapped {
        /// The task.
        task: TaskId,
        /// The protocol's FRE (m).
        fre_m: f64,
        /// The better order's FRE (m).
        better_fre_m: f64,
        /// The better order: which digitised point (1-based) pairs with each landmark.
        order: Vec<usize>,
    },
    /// A registering corrector could not register (too few landmarks, degenerate, ICP
    /// refused).
    RegistrationFailed {
        /// The task.
        task: TaskId,
        /// Why.
        why: String,
    },
    /// A CT scanner took its slices.
    CtScanned {
        /// The scanner.
        sensor: SensorId,
        /// Slices taken.
        slices: usize,
    },
    /// A stereotaxic plan was registered to the frame from the N-localizer's dots in the
    /// CT slices (mode 1).
    FrameRegistered {
        /// The task.
        task: TaskId,
        /// The scanner.
        sensor: SensorId,
        /// Slices used.
        slices: usize,
        /// Slices refused.
        refused: usize,
        /// FRE of the rigid fit over the slices' diagonal-rod dots (m).
        fre_m: f64,
    },
    /// The fixation watchdog saw the frame move beyond ε_fix: the device holds for good.
    FixationLost {
        /// The task.
        task: TaskId,
        /// The frame-contact sensor.
        sensor: SensorId,
        /// The displacement read (m).
        displacement_m: f64,
        /// ε_fix (m).
        limit_m: f64,
    },
    /// The fixation watchdog has no recent reading: the device holds until one comes.
    FixationUnwatched {
        /// The task.
        task: TaskId,
        /// The frame-contact sensor.
        sensor: SensorId,
    },
    /// A drive's torque set-point exceeded a joint's effort limit and was cut to it (the
    /// first joint to saturate in an episode).
    TorqueSaturated {
        /// The robot.
        robot: RobotId,
        /// The joint (in q order).
        joint: usize,
        /// The torque asked (N·m, or N for a prismatic joint).
        asked: f64,
        /// The limit.
        limit: f64,
    },
    /// A robot's tool (a bur) was switched on or off.
    ToolSwitched {
        /// The robot.
        robot: RobotId,
        /// On now.
        on: bool,
    },
    /// A Cartesian set-point could not be resolved into joints (no IK solution, a singular
    /// Jacobian): the device keeps its last set-point.
    SetpointUnresolved {
        /// The robot.
        robot: RobotId,
        /// Why.
        why: String,
    },
    /// A replication task's clutch engaged or released.
    Clutch {
        /// The task.
        task: TaskId,
        /// Engaged now.
        engaged: bool,
    },
    /// rapier quarantined a body with non-finite numbers: the run stops.
    NonFinite,
}

/// Ids to names, for [`RunEvent::describe`].
pub trait Names {
    /// The scene id of a robot.
    fn robot(&self, id: RobotId) -> &str;
    /// The scene id of a body.
    fn body(&self, id: BodyId) -> &str;
    /// The scene id of a task.
    fn task(&self, id: TaskId) -> &str;
    /// The scene id of a sensor.
    fn sensor(&self, id: SensorId) -> &str;
    /// The id of watched marker `k` of a tracker.
    fn marker(&self, sensor: SensorId, k: usize) -> &str;
    /// The id of tool `k` of a tracker.
    fn tool(&self, sensor: SensorId, k: usize) -> &str;
    /// The scene id of a calibration stage.
    fn stage(&self, id: StageId) -> &str;
}

impl RunEvent {
    /// The event's kind as the report writes it (`contact_started`, `ik_failure`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            RunEvent::ContactStarted { .. } => "contact_started",
            RunEvent::ContactEnded { .. } => "contact_ended",
            RunEvent::IkFailed { .. } => "ik_failure",
            RunEvent::PlanFailed { .. } => "plan_failure",
            RunEvent::FkFailed { .. } => "fk_failure",
            RunEvent::MarkerOccluded { .. } => "marker_occluded",
            RunEvent::MarkerVisible { .. } => "marker_visible",
            RunEvent::ToolLost { .. } => "tool_lost",
            RunEvent::ToolFound { .. } => "tool_found",
            RunEvent::SampleDropped { .. } => "sample_dropped",
            RunEvent::XrayTaken { .. } => "xray_taken",
            RunEvent::PlanRegistered { .. } => "plan_registered",
            RunEvent::PlanCorrected { .. } => "plan_corrected",
            RunEvent::PlanHalted { .. } => "plan_halted",
            RunEvent::CorrectionSkipped { .. } => "correction_skipped",
            RunEvent::SafetyHold { .. } => "safety_hold",
            RunEvent::SafetyReleased { .. } => "safety_released",
            RunEvent::CorrelationUpdated { .. } => "correlation_updated",
            RunEvent::CorrelationSkipped { .. } => "correlation_skipped",
            RunEvent::LatencyCalibrated { .. } => "latency_calibrated",
            RunEvent::LatencyCalibrationFailed { .. } => "latency_calibration_failed",
            RunEvent::CorrelationRestarted { .. } => "correlation_restarted",
            RunEvent::BeamOn { .. } => "beam_on",
            RunEvent::BeamOff { .. } => "beam_off",
            RunEvent::TargetUnreachable { .. } => "target_unreachable",
            RunEvent::TargetReachable { .. } => "target_reachable",
            RunEvent::TargetCommanded { .. } => "target_commanded",
            RunEvent::PivotCalibrated { .. } => "pivot_calibrated",
            RunEvent::CalibrationFailed { .. } => "calibration_failed",
            RunEvent::HandEyeCalibrated { .. } => "handeye_calibrated",
            RunEvent::FocalCalibrated { .. } => "focal_calibrated",
            RunEvent::LandmarkDigitised { .. } => "landmark_digitised",
            RunEvent::LandmarkMissed { .. } => "landmark_missed",
            RunEvent::SurfaceDigitised { .. } => "surface_digitised",
            RunEvent::PointsRegistered { .. } => "points_registered",
            RunEvent::ImagesRegistered { .. } => "images_registered",
            RunEvent::LandmarksSwapped { .. } => "landmarks_swapped",
            RunEvent::RegistrationFailed { .. } => "registration_failed",
            RunEvent::CtScanned { .. } => "ct_scanned",
            RunEvent::FrameRegistered { .. } => "frame_registered",
            RunEvent::FixationLost { .. } => "fixation_lost",
            RunEvent::FixationUnwatched { .. } => "fixation_unwatched",
            RunEvent::TorqueSaturated { .. } => "torque_saturated",
            RunEvent::ToolSwitched { .. } => "tool_switched",
            RunEvent::SetpointUnresolved { .. } => "setpoint_unresolved",
            RunEvent::Clutch { .. } => "clutch",
            RunEvent::NonFinite => "non_finite",
        }
    }

    /// Whether the event is a warning (shown as such in the recording's log).
    pub fn is_warning(&self) -> bool {
        !matches!(
            self,
            RunEvent::ContactEnded { .. }
                | RunEvent::MarkerVisible { .. }
                | RunEvent::ToolFound { .. }
                | RunEvent::XrayTaken { .. }
                | RunEvent::PlanRegistered { .. }
                | RunEvent::PlanCorrected { .. }
                | RunEvent::SafetyReleased { .. }
                | RunEvent::CorrelationUpdated { .. }
                | RunEvent::BeamOn { .. }
                | RunEvent::TargetReachable { .. }
                | RunEvent::TargetCommanded { .. }
                | RunEvent::PivotCalibrated { .. }
                | RunEvent::HandEyeCalibrated { .. }
                | RunEvent::FocalCalibrated { .. }
                | RunEvent::LandmarkDigitised { .. }
                | RunEvent::SurfaceDigitised { .. }
                | RunEvent::PointsRegistered { .. }
                | RunEvent::ImagesRegistered { .. }
                | RunEvent::CtScanned { .. }
                | RunEvent::FrameRegistered { .. }
                | RunEvent::ToolSwitched { .. }
                | RunEvent::Clutch { .. }
        )
    }

    /// What happened, in words that name the parts.
    pub fn describe(&self, n: &dyn Names) -> String {
        let touched = |t: &Touched| match t {
            Touched::Body(b) => format!("body `{}`", n.body(*b)),
            Touched::Floor => "the floor".to_string(),
            Touched::Robot(r) => format!("robot `{}`", n.robot(*r)),
        };
        match self {
            RunEvent::ContactStarted { robot, other } => {
                format!("robot `{}` touches {}", n.robot(*robot), touched(other))
            }
            RunEvent::ContactEnded { robot, other } => {
                format!(
                    "robot `{}` no longer touches {}",
                    n.robot(*robot),
                    touched(other)
                )
            }
            RunEvent::IkFailed {
                task,
                robot,
                target,
                error,
            } => {
                let what = match target {
                    IkTarget::ToolPose { t_s, position_m: p } => format!(
                        "tool pose at t = {t_s:.3} s, ({:.4}, {:.4}, {:.4}) m, has no IK solution",
                        p[0], p[1], p[2]
                    ),
                    IkTarget::Aim { index, point_m: p } => format!(
                        "target {index} at ({:.4}, {:.4}, {:.4}) m is not reachable",
                        p[0], p[1], p[2]
                    ),
                };
                format!(
                    "task `{}`: robot `{}` stops: {what}: {error}",
                    n.task(*task),
                    n.robot(*robot)
                )
            }
            RunEvent::PlanFailed {
                task,
                robot,
                aim,
                error,
            } => format!(
                "task `{}`: robot `{}` stops: the move to target {aim} cannot be planned: {error}",
                n.task(*task),
                n.robot(*robot)
            ),
            RunEvent::FkFailed { robot, error } => {
                format!("robot `{}`: links not posed: {error}", n.robot(*robot))
            }
            RunEvent::MarkerOccluded { sensor, marker } => format!(
                "tracker `{}` lost sight of marker `{}`",
                n.sensor(*sensor),
                n.marker(*sensor, *marker)
            ),
            RunEvent::MarkerVisible { sensor, marker } => format!(
                "tracker `{}` sees marker `{}` again",
                n.sensor(*sensor),
                n.marker(*sensor, *marker)
            ),
            RunEvent::ToolLost { sensor, tool } => format!(
                "tracker `{}` lost tool `{}` (fewer than 3 markers seen)",
                n.sensor(*sensor),
                n.tool(*sensor, *tool)
            ),
            RunEvent::ToolFound { sensor, tool } => format!(
                "tracker `{}` located tool `{}` again",
                n.sensor(*sensor),
                n.tool(*sensor, *tool)
            ),
            RunEvent::SampleDropped { sensor, samples } => format!(
                "sensor `{}` drops its next {samples} samples",
                n.sensor(*sensor)
            ),
            RunEvent::XrayTaken {
                sensor,
                fiducials_seen,
                phase,
                images,
            } => {
                let mut said = Vec::new();
                match (phase, fiducials_seen) {
                    (Some(phase), _) => said.push(format!("matched 4D-CT phase {phase:.3}")),
                    (None, Some(k)) => said.push(format!("{k} fiducials localised")),
                    (None, None) => {}
                }
                if *images > 0 || said.is_empty() {
                    said.push(format!(
                        "{images} image{}",
                        if *images == 1 { "" } else { "s" }
                    ));
                }
                format!(
                    "imager `{}` exposed: {}",
                    n.sensor(*sensor),
                    said.join(", ")
                )
            }
            RunEvent::PlanRegistered {
                task,
                sensor,
                fiducials,
            } => format!(
                "task `{}`: plan registered on imager `{}` ({fiducials} fiducials)",
                n.task(*task),
                n.sensor(*sensor)
            ),
            RunEvent::PlanCorrected {
                task,
                translation_m,
                rotation_rad,
            } => format!(
                "task `{}`: plan corrected by {:.3} mm and {:.3}°",
                n.task(*task),
                translation_m * 1e3,
                rotation_rad.to_degrees()
            ),
            RunEvent::PlanHalted {
                task,
                deviation_m,
                limit_m,
            } => format!(
                "task `{}`: plan halted: the anatomy moved {:.3} mm, beyond the {:.3} mm limit; an operator must re-register",
                n.task(*task),
                deviation_m * 1e3,
                limit_m * 1e3
            ),
            RunEvent::CorrectionSkipped { task, sensor, why } => {
                let why = match why {
                    CorrectionSkip::TooFewFiducials { located } => {
                        format!("{located} fiducials located, 3 needed")
                    }
                    CorrectionSkip::Degenerate => {
                        "the fiducials do not determine a rigid motion".to_string()
                    }
                    CorrectionSkip::NoPhaseMatch => {
                        "the anatomy it saw matches no phase of the 4D CT".to_string()
                    }
                    CorrectionSkip::NoImages => {
                        "it has not one image per view of the DRR library".to_string()
                    }
                    CorrectionSkip::NoDrrMatch => {
                        "its images match no pose of the CT's DRRs".to_string()
                    }
                    CorrectionSkip::NoReference => {
                        "the tracker did not see the reference base near its exposure".to_string()
                    }
                };
                format!(
                    "task `{}`: acquisition of imager `{}` not used: {why}",
                    n.task(*task),
                    n.sensor(*sensor)
                )
            }
            RunEvent::SafetyHold {
                task,
                sensor,
                tool,
                age_s,
            } => format!(
                "task `{}`: device holds: tool `{}` of tracker `{}` is {}",
                n.task(*task),
                n.tool(*sensor, *tool),
                n.sensor(*sensor),
                age_s.map_or_else(
                    || "not measured yet".to_string(),
                    |a| format!("stale ({:.0} ms old)", a * 1e3)
                )
            ),
            RunEvent::SafetyReleased { task } => {
                format!("task `{}`: device moves again", n.task(*task))
            }
            RunEvent::CorrelationUpdated {
                task,
                pairs,
                residual_m,
                refitted,
                ..
            } => format!(
                "task `{}`: x-ray pair {}: {}{}",
                n.task(*task),
                pairs,
                residual_m.map_or_else(
                    || "training".to_string(),
                    |r| format!("model residual {:.3} mm", r * 1e3)
                ),
                if *refitted { ", model refitted" } else { "" }
            ),
            RunEvent::CorrelationRestarted { task, residual_m } => format!(
                "task `{}`: correlation model outdated (residual {:.3} mm): retraining from the new x-rays",
                n.task(*task),
                residual_m * 1e3
            ),
            RunEvent::LatencyCalibrated {
                task,
                delay_ms,
                assumed_ms,
            } => format!(
                "task `{}`: device latency measured {delay_ms:.1} ms (assumed {assumed_ms:.1} ms): predicting over it",
                n.task(*task)
            ),
            RunEvent::LatencyCalibrationFailed { task, why } => format!(
                "task `{}`: latency calibration window gave no estimate: {why}",
                n.task(*task)
            ),
            RunEvent::CorrelationSkipped { task } => format!(
                "task `{}`: x-ray not paired: no surrogate sample at its acquisition time",
                n.task(*task)
            ),
            RunEvent::BeamOn { task } => format!("task `{}`: beam on", n.task(*task)),
            RunEvent::BeamOff { task, why } => {
                let why = match why {
                    BeamOffReason::Training => "the correlation model is training".to_string(),
                    BeamOffReason::SurrogateLost { sensor, marker } => format!(
                        "tracker `{}` does not see surrogate marker `{}`",
                        n.sensor(*sensor),
                        n.marker(*sensor, *marker)
                    ),
                    BeamOffReason::SurrogateStale { age_s } => age_s.map_or_else(
                        || "no surrogate reading yet".to_string(),
                        |a| format!("the surrogate reading is stale ({:.0} ms old)", a * 1e3),
                    ),
                    BeamOffReason::ModelResidual { residual_m } => format!(
                        "the model residual {:.3} mm exceeds its limit",
                        residual_m * 1e3
                    ),
                    BeamOffReason::ModelOld { age_s } => age_s.map_or_else(
                        || "the model was never checked by an x-ray".to_string(),
                        |a| format!("the last x-ray check of the model is {a:.1} s old"),
                    ),
                    BeamOffReason::Unreachable => "the target is out of reach".to_string(),
                    BeamOffReason::BetweenNodes => {
                        "the arm moves to the next beam node".to_string()
                    }
                    BeamOffReason::PredictorWarmUp => "the predictor is warming up".to_string(),
                    BeamOffReason::OutOfModelRange => {
                        "the surrogate is outside the model's training range".to_string()
                    }
                    BeamOffReason::NotSettled { error_m } => {
                        format!("the tool is {:.1} mm from the pose asked", error_m * 1e3)
                    }
                    BeamOffReason::DeviceHeld => "the device is held".to_string(),
                    BeamOffReason::NoSetpoint => "no set-point".to_string(),
                    BeamOffReason::Registering => "registering".to_string(),
                    BeamOffReason::PlanHalted => "the plan is halted".to_string(),
                };
                format!("task `{}`: beam off: {why}", n.task(*task))
            }
            RunEvent::TargetUnreachable {
                task,
                position_m: p,
            } => format!(
                "task `{}`: target out of reach: tool pose at ({:.4}, {:.4}, {:.4}) m has no IK solution; holding",
                n.task(*task),
                p[0],
                p[1],
                p[2]
            ),
            RunEvent::TargetReachable { task } => {
                format!("task `{}`: target in reach again", n.task(*task))
            }
            RunEvent::TargetCommanded {
                task,
                position_m: p,
                transit_s,
            } => format!(
                "task `{}`: new target at ({:.4}, {:.4}, {:.4}) m in its plan's frame, reached in {:.2} s",
                n.task(*task),
                p[0],
                p[1],
                p[2],
                transit_s
            ),
            RunEvent::PivotCalibrated {
                calibration,
                poses,
                rms_m,
                tip_m,
            } => format!(
                "calibration `{}`: pivot solved from {poses} poses: tip at ({:.2}, {:.2}, {:.2}) mm in the tool frame, RMS residual {:.3} mm",
                n.stage(*calibration),
                tip_m[0] * 1e3,
                tip_m[1] * 1e3,
                tip_m[2] * 1e3,
                rms_m * 1e3
            ),
            RunEvent::HandEyeCalibrated {
                calibration,
                poses,
                residual_m,
            } => format!(
                "calibration `{}`: hand-eye solved from {poses} pose pairs, largest position residual {:.3} mm",
                n.stage(*calibration),
                residual_m * 1e3
            ),
            RunEvent::FocalCalibrated {
                calibration,
                shots,
                focal_mm,
                residual_px,
            } => format!(
                "calibration `{}`: the C-arm's focal length is {focal_mm:.2} mm from {shots} shot(s) of the sphere phantom, largest RMS residual {residual_px:.2} px",
                n.stage(*calibration)
            ),
            RunEvent::CalibrationFailed { calibration, why } => {
                format!("calibration `{}` failed: {why}", n.stage(*calibration))
            }
            RunEvent::LandmarkDigitised {
                stage,
                landmark,
                samples,
            } => format!(
                "digitiser `{}`: landmark {} digitised ({samples} readings averaged)",
                n.stage(*stage),
                landmark + 1
            ),
            RunEvent::LandmarkMissed { stage, landmark } => format!(
                "digitiser `{}`: landmark {} missed: no reading located the pointer and the reference during its pedal press",
                n.stage(*stage),
                landmark + 1
            ),
            RunEvent::SurfaceDigitised {
                stage,
                points,
                missed,
            } => format!(
                "digitiser `{}`: swipes done, {points} surface points ({missed} readings without the pointer or the reference)",
                n.stage(*stage)
            ),
            RunEvent::PointsRegistered {
                task,
                landmarks,
                fre_m,
                surface_points,
                icp_rms_m,
            } => {
                let icp = match icp_rms_m {
                    Some(r) => format!(
                        ", then ICP on {surface_points} surface points, RMS {:.3} mm",
                        r * 1e3
                    ),
                    None => String::new(),
                };
                format!(
                    "task `{}`: registered on {landmarks} landmarks, FRE {:.3} mm{icp}",
                    n.task(*task),
                    fre_m * 1e3
                )
            }
            RunEvent::ImagesRegistered {
                task,
                sensor,
                deviation_m,
                renders,
                pause_s,
            } => format!(
                "task `{}`: images of imager `{}` registered to the CT's DRRs ({renders} DRRs rendered to refine): {:.3} mm from where the plan assumes it; the plan waits {:.2} s for it",
                n.task(*task),
                n.sensor(*sensor),
                deviation_m * 1e3,
                pause_s
            ),
            RunEvent::LandmarksSwapped {
                task,
                fre_m,
                better_fre_m,
                order,
            } => format!(
                "task `{}`: the landmarks fit much better in another order (FRE {:.2} mm instead of {:.2} mm, digitised points {:?} for landmarks 1..{}): check the order they were touched in",
                n.task(*task),
                better_fre_m * 1e3,
                fre_m * 1e3,
                order,
                order.len()
            ),
            RunEvent::RegistrationFailed { task, why } => {
                format!("task `{}`: registration failed: {why}", n.task(*task))
            }
            RunEvent::CtScanned { sensor, slices } => {
                format!("CT scanner `{}` took {slices} slices", n.sensor(*sensor))
            }
            RunEvent::FrameRegistered {
                task,
                sensor,
                slices,
                refused,
                fre_m,
            } => format!(
                "task `{}`: the plan is registered to the stereotaxic frame from the localizer's dots in {slices} slices of CT scanner `{}`{} (FRE {:.3} mm over the diagonal rods' dots)",
                n.task(*task),
                n.sensor(*sensor),
                if *refused > 0 {
                    format!(", {refused} refused")
                } else {
                    String::new()
                },
                fre_m * 1e3
            ),
            RunEvent::FixationLost {
                task,
                sensor,
                displacement_m,
                limit_m,
            } => format!(
                "task `{}`: fixation lost: frame-contact sensor `{}` reads {:.3} mm (ε_fix {:.3} mm); the device holds for good and the tool is off",
                n.task(*task),
                n.sensor(*sensor),
                displacement_m * 1e3,
                limit_m * 1e3
            ),
            RunEvent::FixationUnwatched { task, sensor } => format!(
                "task `{}`: device holds: frame-contact sensor `{}` has no recent reading",
                n.task(*task),
                n.sensor(*sensor)
            ),
            RunEvent::TorqueSaturated {
                robot,
                joint,
                asked,
                limit,
            } => format!(
                "robot `{}`: joint {} asked {asked:.3} N·m, cut to its limit {limit:.3}",
                n.robot(*robot),
                joint + 1
            ),
            RunEvent::ToolSwitched { robot, on } => format!(
                "robot `{}`: tool {}",
                n.robot(*robot),
                if *on { "on" } else { "off" }
            ),
            RunEvent::SetpointUnresolved { robot, why } => format!(
                "robot `{}`: a Cartesian set-point was not resolved ({why}); it holds its last one",
                n.robot(*robot)
            ),
            RunEvent::Clutch { task, engaged } => format!(
                "task `{}`: clutch {}",
                n.task(*task),
                if *engaged { "engaged" } else { "released" }
            ),
            RunEvent::NonFinite => {
                "rapier quarantined a body with non-finite numbers; the run stops".to_string()
            }
        }
    }
}
