//! `correctors = [.., "follow_reference"]`: the plan rides on a tracked reference base
//! (book §1.1.2 "dynamic reference", §1.1.4 head tracking for robotic TMS; spec
//! registration.md §1). After a registering corrector has fixed the plan in the base's
//! frame (its [`Anchor`]), each new tracker reading that locates the base moves the plan
//! with it: `world_from_plan = world_from_tracker · tracker_from_reference(reading) ·
//! reference_from_plan`. The plan is as late as the tracker's latency; while the base is
//! not seen, it stays where it was last seen (a `hold_when_stale` check decides whether the
//! robot may go on). A base that jumps by more than `stop_m` in one reading halts the plan
//! for an operator (the base has slipped on the bone, or the patient was moved).
//!
//! Inputs: the tracker's readings, and the anchor written by the corrector before it.

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::TaskId;
use crate::sensors::Reading;

use super::contract::{Corrector, Inbox, PlanCorrection, TaskTime};

/// Parameters of a reference follower.
#[derive(Clone, Debug, PartialEq)]
pub struct FollowReference {
    /// A larger move of the plan's origin between two readings (m) halts the plan.
    pub stop_m: f64,
}

/// What a reference follower remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FollowState {
    /// The measurement tick of the reading last used.
    pub last_measured_at: Option<Tick>,
    /// Readings that moved the plan.
    pub updates: u64,
}

impl Corrector for FollowReference {
    type State = FollowState;

    fn correct(
        &self,
        task: TaskId,
        st: &mut FollowState,
        inbox: &Inbox<'_>,
        _now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        let Some(anchor) = correction.anchor.clone() else {
            return;
        };
        if correction.halted || correction.awaiting {
            return;
        }
        let Some(reading) = inbox.reading(anchor.tracker) else {
            return;
        };
        if st.last_measured_at == Some(reading.measured_at) {
            return;
        }
        st.last_measured_at = Some(reading.measured_at);
        let Reading::Tracked(frame) = &reading.value else {
            return;
        };
        let Some(base) = frame.tools.get(anchor.reference).and_then(Option::as_ref) else {
            return;
        };
        let world_from_plan =
            anchor.world_from_tracker * base.tracker_from_tool * anchor.reference_from_plan;
        let jump = (world_from_plan.translation.vector
            - correction.world_from_plan.translation.vector)
            .norm();
        if jump > self.stop_m {
            correction.halted = true;
            events.push(RunEvent::PlanHalted {
                task,
                deviation_m: jump,
                limit_m: self.stop_m,
            });
            return;
        }
        if world_from_plan != correction.world_from_plan {
            correction.world_from_plan = world_from_plan;
            correction.revision += 1;
            st.updates += 1;
        }
        correction.live = true;
    }
}
