//! `kind = "pivot"`: the pivot calibration of a tracked pointer, run in the room. While the
//! pointer pivots in a divot, each delivered tracker reading of the pointer (and of the
//! reference base, when the divot is on one) inside the stage's window gives one pose,
//! `tracker_from_tool` or `reference_from_tool`, taken at most once per `every_ticks`. When
//! the window's last reading has arrived, the tip offset and the pivot are solved by least
//! squares ([`crate::registration::pivot`]) and reported with the RMS residual, as PLUS
//! does. Inputs: the tracker's readings only.

use crate::clock::Tick;
use crate::control::{Inbox, TaskTime};
use crate::events::RunEvent;
use crate::ids::{SensorId, StageId};
use crate::registration::pivot::pivot_calibration;

pub use super::state::PivotState;
use crate::sensors::Reading;

/// The most poses a stage collects; more add nothing to a six-unknown fit.
pub const MAX_POSES: usize = 5000;

/// Parameters of a pivot calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct PivotStage {
    /// The tracker read.
    pub tracker: SensorId,
    /// The pointer: its index among the tracker's tools.
    pub tool: usize,
    /// A reference base carrying the divot, by its index among the tracker's tools: the
    /// poses are then taken relative to it, so the divot may move.
    pub reference: Option<usize>,
    /// The first measurement tick used.
    pub from_tick: Tick,
    /// The last measurement tick used.
    pub to_tick: Tick,
    /// Least ticks between two poses used.
    pub every_ticks: Tick,
    /// The tick by which it solves even if no later reading arrived (the tracker may have
    /// lost the pointer at the window's end).
    pub solve_by_tick: Tick,
}

impl PivotStage {
    /// One update at `now`.
    pub fn update(
        &self,
        id: StageId,
        st: &mut PivotState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        events: &mut Vec<RunEvent>,
    ) {
        if st.outcome.is_some() {
            return;
        }
        let mut window_done = now.tick >= self.solve_by_tick;
        if let Some(reading) = inbox.reading(self.tracker)
            && st.last_measured_at != Some(reading.measured_at)
        {
            st.last_measured_at = Some(reading.measured_at);
            let at = reading.measured_at;
            window_done |= at > self.to_tick;
            let due = st
                .last_used_at
                .is_none_or(|last| at >= last + self.every_ticks);
            if (self.from_tick..=self.to_tick).contains(&at)
                && due
                && st.poses.len() < MAX_POSES
                && let Reading::Tracked(frame) = &reading.value
            {
                let tool = frame.tools.get(self.tool).and_then(Option::as_ref);
                let pose = match (tool, self.reference) {
                    (Some(t), None) => Some(t.tracker_from_tool),
                    (Some(t), Some(r)) => frame
                        .tools
                        .get(r)
                        .and_then(Option::as_ref)
                        .map(|r| r.tracker_from_tool.inverse() * t.tracker_from_tool),
                    (None, _) => None,
                };
                match pose {
                    Some(p) => {
                        st.poses.push(p);
                        st.last_used_at = Some(at);
                    }
                    None => st.missed += 1,
                }
            }
        }
        if !window_done {
            return;
        }
        let outcome = pivot_calibration(&st.poses);
        events.push(match &outcome {
            Ok(c) => RunEvent::PivotCalibrated {
                calibration: id,
                poses: st.poses.len(),
                rms_m: c.rms,
                tip_m: c.tip_in_tool.coords.into(),
            },
            Err(e) => RunEvent::CalibrationFailed {
                calibration: id,
                why: e.to_string(),
            },
        });
        st.outcome = Some(outcome);
        st.solved_at = Some(now.tick);
    }
}

#[cfg(test)]
mod tests {
    //! The stage on a hand-filled inbox: the window, the rate, a reference base that moves,
    //! and the refusals.
    use super::*;
    use crate::clock::Stamped;
    use crate::registration::pivot::PivotError;
    use crate::sensors::tracked::{ToolPose, TrackerFrame};
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

    const TIP: [f64; 3] = [0.001, -0.002, -0.19];

    /// The pointer pivoting in a divot at `divot` (tracker frame) at time `t` (s).
    fn pointer_at(t: f64, divot: &Point3<f64>) -> Isometry3<f64> {
        let r = UnitQuaternion::from_euler_angles(0.4 * (1.3 * t).sin(), 0.3 * (0.9 * t).cos(), t);
        let tip = Vector3::from(TIP);
        // R·tip + p = divot.
        Isometry3::from_parts(Translation3::from(divot.coords - r * tip), r)
    }

    fn tool(pose: Isometry3<f64>) -> Option<ToolPose> {
        Some(ToolPose {
            tip: Point3::from(pose.translation.vector),
            tracker_from_tool: pose,
            fit_rms_m: 0.0,
            markers_used: 4,
        })
    }

    /// Runs `stage` over 0..=`end_tick` at 1 kHz with a reading every 10 ticks: the pointer
    /// as tool 0 and, when `moving`, a reference base as tool 1 that carries the divot.
    fn run(stage: &PivotStage, end_tick: Tick, moving: bool) -> (PivotState, Vec<RunEvent>) {
        let mut st = PivotState::default();
        let mut events = Vec::new();
        for tick in 0..=end_tick {
            let m = tick - tick % 10;
            let t = m as f64 * 1e-3;
            let base = if moving {
                Isometry3::translation(0.1 * t, 0.02 * t.sin(), 1.0)
            } else {
                Isometry3::translation(0.0, 0.0, 1.0)
            };
            let divot = base * Point3::new(0.01, 0.0, 0.0);
            let frame = TrackerFrame {
                markers: Vec::new(),
                tools: vec![tool(pointer_at(t, &divot)), tool(base)],
            };
            let latest = [Some(Stamped {
                measured_at: m,
                available_at: m,
                value: Reading::Tracked(frame),
            })];
            let inbox = Inbox {
                latest: &latest,
                encoder_of: &[],
                tool_seen_at: &[],
                stages: &[],
                outputs: &[],
                switches: &[],
                targets: &[],
            };
            stage.update(
                StageId(0),
                &mut st,
                &inbox,
                TaskTime {
                    tick,
                    t_s: tick as f64 * 1e-3,
                },
                &mut events,
            );
        }
        (st, events)
    }

    fn stage(reference: Option<usize>) -> PivotStage {
        PivotStage {
            tracker: SensorId(0),
            tool: 0,
            reference,
            from_tick: 1000,
            to_tick: 5000,
            every_ticks: 50,
            solve_by_tick: 6000,
        }
    }

    #[test]
    fn the_window_and_the_rate_pick_the_poses_and_the_tip_is_solved_once() {
        let (st, events) = run(&stage(None), 7000, false);
        // 1.00, 1.05, …, 5.00 s.
        assert_eq!(st.poses.len(), 81);
        let c = st.outcome.clone().unwrap().unwrap();
        assert!((c.tip_in_tool - Point3::from(Vector3::from(TIP))).norm() < 1e-9);
        assert!((c.pivot_in_world - Point3::new(0.01, 0.0, 1.0)).norm() < 1e-9);
        // Solved when the first reading after the window arrived.
        assert_eq!(st.solved_at, Some(5010));
        assert_eq!(events.len(), 1);
        assert!(matches!(
            events[0],
            RunEvent::PivotCalibrated { poses: 81, .. }
        ));
    }

    #[test]
    fn relative_to_a_reference_base_a_moving_divot_still_gives_the_tip() {
        // In the tracker's frame the divot moves 0.4 m: no single pivot fits.
        let (st, _) = run(&stage(None), 7000, true);
        let c = st.outcome.clone().unwrap().unwrap();
        assert!(c.rms > 0.01, "{}", c.rms);
        // Relative to the base it is still.
        let (st, _) = run(&stage(Some(1)), 7000, true);
        let c = st.outcome.clone().unwrap().unwrap();
        assert!((c.tip_in_tool - Point3::from(Vector3::from(TIP))).norm() < 1e-9);
        assert!((c.pivot_in_world - Point3::new(0.01, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn a_window_with_too_few_readings_fails_and_says_why() {
        let mut s = stage(None);
        s.to_tick = 1015;
        s.solve_by_tick = 2015;
        let (st, events) = run(&s, 3000, false);
        assert!(matches!(st.outcome, Some(Err(PivotError::TooFew(1)))));
        assert!(
            matches!(&events[..], [RunEvent::CalibrationFailed { why, .. }] if why.contains("1 poses"))
        );
        // Nothing delivered at all: it still gives up at solve_by_tick.
        let mut st = PivotState::default();
        let mut events = Vec::new();
        let inbox = Inbox {
            latest: &[None],
            encoder_of: &[],
            tool_seen_at: &[],
            stages: &[],
            outputs: &[],
            switches: &[],
            targets: &[],
        };
        for tick in 0..=6000 {
            stage(None).update(
                StageId(0),
                &mut st,
                &inbox,
                TaskTime {
                    tick,
                    t_s: tick as f64 * 1e-3,
                },
                &mut events,
            );
        }
        assert_eq!(st.solved_at, Some(6000));
        assert!(matches!(st.outcome, Some(Err(PivotError::TooFew(0)))));
    }
}
