//! `safety = ["hold_when_stale"]`: the device holds while a tracked tool's last delivered
//! measurement is older than `max_age` (or the tool was never measured), and moves on when
//! a fresh one arrives. Navigation on stale tracking is the failure this prevents: a robot
//! must not act on where a hidden reference used to be (control spec §4.5 "beam off when a
//! surrogate tool is lost or stale"; style.md §6, safety runs last and only takes motion
//! away).
//!
//! Inputs: the tracker's staleness for the tool, from the inbox.

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::{SensorId, TaskId};

use super::contract::{Command, Inbox, TaskTime};
use super::contract::{Safety, Verdict};

/// Parameters of a staleness hold.
#[derive(Clone, Debug, PartialEq)]
pub struct HoldWhenStale {
    /// The optical tracker.
    pub tracker: SensorId,
    /// The tool, as an index among the tracker's tools.
    pub tool: usize,
    /// The oldest measurement (ticks) the device may act on.
    pub max_age_ticks: Tick,
    /// The physics step (s), for the age the events report.
    pub tick_s: f64,
}

/// Whether the hold is on.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HoldState {
    /// Holding now.
    pub holding: bool,
}

impl Safety for HoldWhenStale {
    type State = HoldState;

    fn check(
        &self,
        task: TaskId,
        st: &mut HoldState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        _cmd: &Command,
        events: &mut Vec<RunEvent>,
    ) -> Verdict {
        let age = inbox.tool_age(self.tracker, self.tool, now.tick);
        let stale = age.is_none_or(|a| a > self.max_age_ticks);
        if stale != st.holding {
            st.holding = stale;
            events.push(if stale {
                RunEvent::SafetyHold {
                    task,
                    sensor: self.tracker,
                    tool: self.tool,
                    age_s: age.map(|a| a as f64 * self.tick_s),
                }
            } else {
                RunEvent::SafetyReleased { task }
            });
        }
        if stale { Verdict::Hold } else { Verdict::Pass }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_from_the_first_tick_past_the_age_until_a_fresh_measurement() {
        let check = HoldWhenStale {
            tracker: SensorId(1),
            tool: 0,
            max_age_ticks: 100,
            tick_s: 1e-3,
        };
        let mut st = HoldState::default();
        let cmd = Command::default();
        let mut events = Vec::new();
        // (tick, last seen) → verdict.
        let table = [
            (0, None, Verdict::Hold),
            (5, Some(5), Verdict::Pass),
            (105, Some(5), Verdict::Pass),
            (106, Some(5), Verdict::Hold),
            (300, Some(5), Verdict::Hold),
            (301, Some(290), Verdict::Pass),
        ];
        for (tick, seen, want) in table {
            let seen_at = [Vec::new(), vec![seen]];
            let inbox = Inbox {
                latest: &[],
                encoder_of: &[],
                tool_seen_at: &seen_at,
                stages: &[],
                outputs: &[],
                switches: &[],
                targets: &[],
            };
            let now = TaskTime {
                tick,
                t_s: tick as f64 * 1e-3,
            };
            let v = check.check(TaskId(0), &mut st, &inbox, now, &cmd, &mut events);
            assert_eq!(v, want, "tick {tick}");
        }
        let kinds: Vec<&str> = events.iter().map(RunEvent::kind).collect();
        assert_eq!(
            kinds,
            [
                "safety_hold",
                "safety_released",
                "safety_hold",
                "safety_released"
            ]
        );
        let RunEvent::SafetyHold { age_s: Some(a), .. } = events[2] else {
            panic!("{events:?}");
        };
        assert!((a - 0.101).abs() < 1e-12);
    }
}
