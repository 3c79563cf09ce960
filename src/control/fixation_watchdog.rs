//! `safety = ["fixation_watchdog", …]`: mode 1's fixation watchdog (control spec §4.3,
//! ε_fix; TV-39). Stereotaxy trusts that the anatomy stays where it was registered; the
//! frame-contact sensor says whether it does. Once the frame has moved more than `limit_m`
//! from where it was clamped, the device holds for good (the tool or beam goes off with it,
//! within the control period) and the run reports it: the patient must be re-fixed and
//! re-imaged, which needs an operator. No reading for longer than `max_age` holds it too,
//! since a silent sensor cannot vouch for the fixation. Mode 1 never compensates: the
//! watchdog only takes motion away.
//!
//! Inputs: the frame-contact sensor's readings.

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::{SensorId, TaskId};
use crate::sensors::Reading;

use super::contract::{Command, Inbox, Safety, TaskTime, Verdict};

/// Parameters of a fixation watchdog.
#[derive(Clone, Debug, PartialEq)]
pub struct FixationWatchdog {
    /// The frame-contact sensor.
    pub sensor: SensorId,
    /// ε_fix (m).
    pub limit_m: f64,
    /// The oldest reading (ticks) that vouches for the fixation.
    pub max_age_ticks: Tick,
}

/// What a fixation watchdog saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FixationState {
    /// When the fixation was lost (the tick of the check that saw it), for good.
    pub tripped_at: Option<Tick>,
    /// The sensor is silent or stale now.
    pub stale: bool,
    /// The largest displacement read (m).
    pub max_displacement_m: f64,
}

impl Safety for FixationWatchdog {
    type State = FixationState;

    fn check(
        &self,
        task: TaskId,
        st: &mut FixationState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        _cmd: &Command,
        events: &mut Vec<RunEvent>,
    ) -> Verdict {
        if st.tripped_at.is_some() {
            return Verdict::Hold;
        }
        let reading = inbox.reading(self.sensor).and_then(|r| match r.value {
            Reading::FrameContact { displacement_m } => Some((r.measured_at, displacement_m)),
            _ => None,
        });
        let stale = reading.is_none_or(|(at, _)| now.tick.saturating_sub(at) > self.max_age_ticks);
        if let Some((_, d)) = reading {
            st.max_displacement_m =
                st.max_displacement_m
                    .max(if d.is_finite() { d } else { f64::INFINITY });
            // A non-finite reading vouches for nothing.
            if !(d <= self.limit_m) {
                st.tripped_at = Some(now.tick);
                events.push(RunEvent::FixationLost {
                    task,
                    sensor: self.sensor,
                    displacement_m: d,
                    limit_m: self.limit_m,
                });
                return Verdict::Hold;
            }
        }
        if stale != st.stale {
            st.stale = stale;
            events.push(if stale {
                RunEvent::FixationUnwatched {
                    task,
                    sensor: self.sensor,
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
    use crate::clock::Stamped;

    /// An inbox holding only the frame-contact sensor's latest reading.
    fn inbox_of(latest: &[Option<Stamped<Reading>>]) -> Inbox<'_> {
        Inbox {
            latest,
            encoder_of: &[],
            tool_seen_at: &[],
            stages: &[],
            outputs: &[],
            switches: &[],
            targets: &[],
        }
    }

    /// TV-39 at the watchdog: the frame moves 2 mm in x over 0.2 s from t = 5 s, read at
    /// 1 kHz, checked at 100 Hz with ε_fix = 0.5 mm. The watchdog holds at the first check
    /// at or after the crossing (t = 5.05 s), within one control period, and for good.
    #[test]
    fn tv_39_the_watchdog_holds_within_one_period_of_the_crossing_and_for_good() {
        let dog = FixationWatchdog {
            sensor: SensorId(0),
            limit_m: 0.5e-3,
            max_age_ticks: 20,
        };
        let displacement = |tick: u64| {
            let t = tick as f64 * 1e-3;
            (2e-3 * ((t - 5.0) / 0.2).clamp(0.0, 1.0)).max(0.0)
        };
        let crossing = (0..20_000u64).find(|&n| displacement(n) > 0.5e-3).unwrap();
        let mut st = FixationState::default();
        let mut events = Vec::new();
        let mut first_hold = None;
        for tick in (0..10_000u64).step_by(10) {
            let latest = [Some(Stamped {
                measured_at: tick,
                available_at: tick,
                value: Reading::FrameContact {
                    displacement_m: displacement(tick),
                },
            })];
            let inbox = inbox_of(&latest);
            let now = TaskTime {
                tick,
                t_s: tick as f64 * 1e-3,
            };
            let v = dog.check(
                TaskId(0),
                &mut st,
                &inbox,
                now,
                &Command::default(),
                &mut events,
            );
            if v == Verdict::Hold && first_hold.is_none() {
                first_hold = Some(tick);
            }
            if tick >= crossing {
                assert_eq!(v, Verdict::Hold, "tick {tick}");
            } else {
                assert_eq!(v, Verdict::Pass, "tick {tick}");
            }
        }
        let held = first_hold.unwrap();
        assert!(
            held >= crossing && held - crossing < 10,
            "{held} vs {crossing}"
        );
        assert_eq!(st.tripped_at, Some(held));
        let kinds: Vec<&str> = events.iter().map(RunEvent::kind).collect();
        assert_eq!(kinds, ["fixation_lost"]);
    }

    #[test]
    fn a_silent_or_non_finite_sensor_holds() {
        let dog = FixationWatchdog {
            sensor: SensorId(0),
            limit_m: 0.5e-3,
            max_age_ticks: 20,
        };
        let mut st = FixationState::default();
        let mut events = Vec::new();
        let now = |tick| TaskTime {
            tick,
            t_s: tick as f64 * 1e-3,
        };
        let none: [Option<Stamped<Reading>>; 1] = [None];
        let inbox = inbox_of(&none);
        assert_eq!(
            dog.check(
                TaskId(0),
                &mut st,
                &inbox,
                now(0),
                &Command::default(),
                &mut events
            ),
            Verdict::Hold
        );
        let nan = [Some(Stamped {
            measured_at: 10,
            available_at: 10,
            value: Reading::FrameContact {
                displacement_m: f64::NAN,
            },
        })];
        let inbox = inbox_of(&nan);
        assert_eq!(
            dog.check(
                TaskId(0),
                &mut st,
                &inbox,
                now(10),
                &Command::default(),
                &mut events
            ),
            Verdict::Hold
        );
        assert!(st.tripped_at.is_some());
    }
}
