//! `safety = ["beam_enable"]`: the beam of a motion-compensated LINAC (control spec §4.5
//! "beam off when …"; style.md §6: safety runs last and can only remove energy). The beam is
//! on only while every condition holds, checked at each control tick:
//!
//! - the correlation model exists (training is over), the predictor has warmed up (it
//!   predicts over the latency), the surrogate is within the range the model was trained
//!   on (a deeper breath than any trained is an extrapolation nobody checked), and the
//!   model's last residual is within
//!   `ε_model` (spec §4.5 step 5: off until a refit brings it below);
//! - the last x-ray check of the model is not older than `model_max_age`;
//! - every surrogate marker is in the tracker's latest reading, and that reading will still
//!   be younger than `max_age` at the next control tick (so the beam is never on with
//!   stale data between two checks);
//! - the executor produced a set-point (the target is reachable), the plan dwells at a beam
//!   node (the beam is off while the arm moves between nodes, control spec §4.3), the tool
//!   is, by its encoders, near the pose asked (the arm has arrived), and no other check
//!   holds the device.
//!
//! Every on/off is a `BeamOn` / `BeamOff` event with its reason. Inputs: the inbox, the
//! correctors. [`super::contract::TrackingEstimate`] and the executor's command.

use crate::clock::Tick;
use crate::events::{BeamOffReason, RunEvent};
use crate::ids::{SensorId, TaskId};
use crate::sensors::Reading;

use super::contract::PlanCorrection;
use super::contract::{Command, Inbox, TaskTime};

/// Parameters of a beam enable.
#[derive(Clone, Debug, PartialEq)]
pub struct BeamEnable {
    /// The conditions on a motion-compensation corrector's tracking (mode 3); None for an
    /// image-guided plan (mode 2), whose beam waits only for the registration and the arm.
    pub tracking: Option<TrackingGate>,
    /// The task's control period (ticks): the look-ahead to the next check.
    pub period_ticks: Tick,
    /// The largest distance of the tool (by its encoders) from the pose asked (m): the arm
    /// has arrived.
    pub max_pose_error_m: f64,
    /// The largest angle of the tool from the pose asked (rad).
    pub max_pose_error_rad: f64,
    /// The physics step (s), for the ages the events report.
    pub tick_s: f64,
}

/// The beam's conditions on the tracking of a moving target (control spec §4.5).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackingGate {
    /// The tracker of the surrogate.
    pub tracker: SensorId,
    /// The surrogate markers, as indices among the tracker's watched markers.
    pub markers: Vec<usize>,
    /// The oldest surrogate reading (ticks) the beam may rely on.
    pub max_age_ticks: Tick,
    /// ε_model (m).
    pub residual_max_m: f64,
    /// The oldest x-ray check of the model (ticks).
    pub model_max_age_ticks: Tick,
}

/// Whether the beam is on, and why it is off.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BeamState {
    /// On now.
    pub on: bool,
    /// Why it is off (None while on, or before the first check).
    pub off_because: Option<BeamOffReason>,
}

impl BeamEnable {
    /// Why the beam must be off at `now`, or None if it may be on.
    pub fn off_reason(
        &self,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &PlanCorrection,
        cmd: &Command,
        device_held: bool,
    ) -> Option<BeamOffReason> {
        if correction.halted {
            return Some(BeamOffReason::PlanHalted);
        }
        if correction.awaiting {
            return Some(BeamOffReason::Registering);
        }
        if let Some(gate) = &self.tracking
            && let Some(why) = self.tracking_off_reason(gate, inbox, now, correction)
        {
            return Some(why);
        }
        if device_held {
            return Some(BeamOffReason::DeviceHeld);
        }
        if cmd.unreachable {
            return Some(BeamOffReason::Unreachable);
        }
        if cmd.moving {
            return Some(BeamOffReason::BetweenNodes);
        }
        match cmd.pose_error {
            Some((d, a)) if d <= self.max_pose_error_m && a <= self.max_pose_error_rad => {}
            Some((d, _)) => return Some(BeamOffReason::NotSettled { error_m: d }),
            None => return Some(BeamOffReason::NoSetpoint),
        }
        if let Some(est) = &correction.tracking
            && self.tracking.is_some()
        {
            if !est.in_range {
                return Some(BeamOffReason::OutOfModelRange);
            }
            if !est.predicting {
                return Some(BeamOffReason::PredictorWarmUp);
            }
            if est.predicted_m.is_none() {
                return Some(BeamOffReason::NoSetpoint);
            }
        }
        if !cmd.fresh {
            return Some(BeamOffReason::NoSetpoint);
        }
        None
    }

    /// Why the tracking of a moving target keeps the beam off (the model, the surrogate).
    fn tracking_off_reason(
        &self,
        gate: &TrackingGate,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &PlanCorrection,
    ) -> Option<BeamOffReason> {
        let Some(est) = &correction.tracking else {
            return Some(BeamOffReason::Training);
        };
        if !est.model_ready {
            return Some(BeamOffReason::Training);
        }
        let reading = inbox.reading(gate.tracker);
        let frame = match reading.map(|r| &r.value) {
            Some(Reading::Tracked(f)) => Some(f),
            _ => None,
        };
        let Some(frame) = frame else {
            return Some(BeamOffReason::SurrogateStale { age_s: None });
        };
        if let Some(&k) = gate
            .markers
            .iter()
            .find(|&&k| frame.markers.get(k).is_none_or(Option::is_none))
        {
            return Some(BeamOffReason::SurrogateLost {
                sensor: gate.tracker,
                marker: k,
            });
        }
        let measured = reading.map_or(0, |r| r.measured_at);
        let age = now.tick.saturating_sub(measured);
        if age + self.period_ticks > gate.max_age_ticks {
            return Some(BeamOffReason::SurrogateStale {
                age_s: Some(age as f64 * self.tick_s),
            });
        }
        if let Some(r) = est.residual_m
            && !(r <= gate.residual_max_m)
        {
            return Some(BeamOffReason::ModelResidual { residual_m: r });
        }
        let model_age = est.model_at.map(|t| now.tick.saturating_sub(t));
        if model_age.is_none_or(|a| a > gate.model_max_age_ticks) {
            return Some(BeamOffReason::ModelOld {
                age_s: model_age.map(|a| a as f64 * self.tick_s),
            });
        }
        None
    }

    /// The beam's state after the check at `now`, with the transition as an event.
    #[allow(clippy::too_many_arguments)]
    pub fn check(
        &self,
        task: TaskId,
        st: &mut BeamState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &PlanCorrection,
        cmd: &Command,
        device_held: bool,
        events: &mut Vec<RunEvent>,
    ) -> bool {
        let reason = self.off_reason(inbox, now, correction, cmd, device_held);
        let on = reason.is_none();
        if on != st.on || (st.off_because.is_none() && !on) {
            events.push(match reason {
                None => RunEvent::BeamOn { task },
                Some(why) => RunEvent::BeamOff { task, why },
            });
        }
        st.on = on;
        st.off_because = reason;
        on
    }
}
