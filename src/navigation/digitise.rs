//! `[[digitise]]`: a tracked pointer digitises points in the room (spec registration.md §1
//! "navigation context", §11). A foot pedal is pressed while the tip rests on each landmark:
//! the readings measured in the press's window are averaged into one point. While the tip
//! swipes over the surface, a point is taken at the stage's rate. Each point is the tip in
//! the reference base's frame (`reference_from_tip`, from one reading, so a moving patient
//! does not move it) or in the tracker's frame without a reference. The tip is where the
//! tool's configuration puts it, or where a pivot calibration of the scene found it.
//! Inputs: the tracker's readings, and the pivot stage's result.

use nalgebra::{Point3, Vector3};

use crate::clock::Tick;
use crate::control::{Inbox, TaskTime};
use crate::events::RunEvent;
use crate::ids::{SensorId, StageId};
use crate::sensors::Reading;
use crate::sensors::tracked::TrackerFrame;

pub use super::state::{DigitiseState, DigitisedPoint};

/// The most surface points a digitiser keeps.
pub const MAX_SURFACE_POINTS: usize = 100_000;

/// Where the digitiser takes the pointer's tip from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TipSource {
    /// The tool's configured tip, as the tracker reports it.
    Configured,
    /// The tip offset a pivot calibration stage found (the tool frame); points wait for it.
    Pivot(StageId),
}

/// One pedal press: the readings measured in `[from_tick, to_tick]` are averaged into
/// landmark `landmark`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pedal {
    /// The landmark's index in the protocol.
    pub landmark: usize,
    /// The first measurement tick averaged.
    pub from_tick: Tick,
    /// The last measurement tick averaged.
    pub to_tick: Tick,
}

/// Parameters of a digitiser.
#[derive(Clone, Debug, PartialEq)]
pub struct DigitiseStage {
    /// The tracker read.
    pub tracker: SensorId,
    /// The pointer: its index among the tracker's tools.
    pub tool: usize,
    /// The reference base: its index among the tracker's tools.
    pub reference: Option<usize>,
    /// Where the tip comes from.
    pub tip: TipSource,
    /// The landmarks' pedal presses, in time order.
    pub pedals: Vec<Pedal>,
    /// How many landmarks the protocol has.
    pub landmarks: usize,
    /// The swipes' windows of measurement ticks, in time order.
    pub swipes: Vec<(Tick, Tick)>,
    /// Least ticks between two surface points.
    pub every_ticks: Tick,
    /// Ticks after a window's end by which it is closed even if no later reading arrived.
    pub grace_ticks: Tick,
}

impl DigitiseStage {
    /// The tip in the reference's (or tracker's) frame in `frame`, if the pointer (and the
    /// reference) are in it and the tip is known.
    fn tip_in_reference(&self, frame: &TrackerFrame, inbox: &Inbox<'_>) -> Option<Point3<f64>> {
        let pointer = frame.tools.get(self.tool)?.as_ref()?;
        let tip = match self.tip {
            TipSource::Configured => pointer.tip,
            TipSource::Pivot(s) => {
                let c = inbox.stages.get(s.index())?.pivot()?;
                pointer.tracker_from_tool * c.tip_in_tool
            }
        };
        match self.reference {
            None => Some(tip),
            Some(r) => {
                let base = frame.tools.get(r)?.as_ref()?;
                Some(base.tracker_from_tool.inverse_transform_point(&tip))
            }
        }
    }

    fn close_pedal(&self, st: &mut DigitiseState, id: StageId, events: &mut Vec<RunEvent>) {
        let Some(pedal) = self.pedals.get(st.next_pedal) else {
            return;
        };
        st.next_pedal += 1;
        let landmark = pedal.landmark;
        match st.pending.take() {
            Some((k, sum, n)) if k == landmark && n > 0 => {
                if let Some(slot) = st.landmarks.get_mut(landmark) {
                    *slot = Some(DigitisedPoint {
                        at: Point3::from(sum / n as f64),
                        measured_at: st.pending_last,
                        samples: n,
                    });
                }
                st.revision += 1;
                events.push(RunEvent::LandmarkDigitised {
                    stage: id,
                    landmark,
                    samples: n,
                });
            }
            _ => {
                st.failed_landmarks += 1;
                events.push(RunEvent::LandmarkMissed {
                    stage: id,
                    landmark,
                });
            }
        }
    }

    /// One update at `now`.
    pub fn update(
        &self,
        id: StageId,
        st: &mut DigitiseState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        events: &mut Vec<RunEvent>,
    ) {
        if st.landmarks.len() != self.landmarks {
            st.landmarks = vec![None; self.landmarks];
        }
        if let Some(reading) = inbox.reading(self.tracker)
            && st.last_measured_at != Some(reading.measured_at)
            && let Reading::Tracked(frame) = &reading.value
        {
            let at = reading.measured_at;
            st.last_measured_at = Some(at);
            while self
                .pedals
                .get(st.next_pedal)
                .is_some_and(|p| at > p.to_tick)
            {
                self.close_pedal(st, id, events);
            }
            let tip = self.tip_in_reference(frame, inbox);
            if let Some(p) = self.pedals.get(st.next_pedal)
                && at >= p.from_tick
            {
                match tip {
                    Some(tip) => {
                        let (k, sum, n) =
                            st.pending.get_or_insert((p.landmark, Vector3::zeros(), 0));
                        if *k == p.landmark {
                            *sum += tip.coords;
                            *n += 1;
                            st.pending_last = at;
                        }
                    }
                    None => st.missed += 1,
                }
            }
            let in_swipe = self.swipes.iter().any(|(a, b)| (*a..=*b).contains(&at));
            let due = st
                .last_swipe_at
                .is_none_or(|last| at >= last + self.every_ticks);
            if in_swipe && due && st.surface.len() < MAX_SURFACE_POINTS {
                match tip {
                    Some(tip) => {
                        st.surface.push(DigitisedPoint {
                            at: tip,
                            measured_at: at,
                            samples: 1,
                        });
                        st.last_swipe_at = Some(at);
                        st.revision += 1;
                    }
                    None => st.missed += 1,
                }
            }
        }
        while self
            .pedals
            .get(st.next_pedal)
            .is_some_and(|p| now.tick > p.to_tick + self.grace_ticks)
        {
            self.close_pedal(st, id, events);
        }
        if !st.swipes_done
            && let Some(&(_, end)) = self.swipes.last()
            && (st.last_measured_at.is_some_and(|m| m > end) || now.tick > end + self.grace_ticks)
        {
            st.swipes_done = true;
            events.push(RunEvent::SurfaceDigitised {
                stage: id,
                points: st.surface.len(),
                missed: st.missed,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    //! The stage on a hand-filled inbox: pedal windows averaged in the reference's frame while
    //! the base moves, a missed press, the swipe's rate, and a tip from a pivot stage.
    use super::*;
    use crate::clock::Stamped;
    use crate::navigation::state::{PivotState, StageState};
    use crate::registration::pivot::PivotCalibration;
    use crate::sensors::tracked::ToolPose;
    use nalgebra::{Isometry3, UnitQuaternion};

    /// The tip in the base's frame at time t: landmark 0 until 1 s, landmark 1 after.
    fn tip_in_base(t: f64) -> Point3<f64> {
        if t < 1.0 {
            Point3::new(0.01, 0.02, 0.03)
        } else {
            Point3::new(-0.02, 0.01, 0.05 + 0.01 * t)
        }
    }

    fn pose(p: Isometry3<f64>, tip: Point3<f64>) -> Option<ToolPose> {
        Some(ToolPose {
            tracker_from_tool: p,
            tip,
            fit_rms_m: 0.0,
            markers_used: 4,
        })
    }

    /// Runs `stage` at 1 kHz for `ticks`, a reading every 10 ticks, the pointer lost in
    /// `lost` (measurement ticks).
    fn run(
        stage: &DigitiseStage,
        ticks: Tick,
        lost: std::ops::Range<Tick>,
        stages: &[StageState],
    ) -> (DigitiseState, Vec<RunEvent>) {
        let mut st = DigitiseState::default();
        let mut events = Vec::new();
        // The pointer's tip is 0.2 m from its frame along −z.
        let tip_in_tool = Point3::new(0.0, 0.0, -0.2);
        for tick in 0..ticks {
            let m = tick - tick % 10;
            let t = m as f64 * 1e-3;
            let base = Isometry3::from_parts(
                nalgebra::Translation3::new(0.1 * t, 0.0, 1.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3 * t),
            );
            let tip = base * tip_in_base(t);
            let pointer = Isometry3::from_parts(
                nalgebra::Translation3::from(tip.coords - Vector3::new(0.0, 0.0, -0.2)),
                UnitQuaternion::identity(),
            );
            let frame = TrackerFrame {
                markers: Vec::new(),
                tools: vec![
                    if lost.contains(&m) {
                        None
                    } else {
                        pose(pointer, pointer * tip_in_tool)
                    },
                    pose(base, base * Point3::origin()),
                ],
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
                stages,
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

    fn stage(tip: TipSource) -> DigitiseStage {
        DigitiseStage {
            tracker: SensorId(0),
            tool: 0,
            reference: Some(1),
            tip,
            pedals: vec![
                Pedal {
                    landmark: 0,
                    from_tick: 300,
                    to_tick: 600,
                },
                Pedal {
                    landmark: 1,
                    from_tick: 1200,
                    to_tick: 1200,
                },
            ],
            landmarks: 2,
            swipes: vec![(1500, 1990)],
            every_ticks: 50,
            grace_ticks: 100,
        }
    }

    /// Landmark 0 is the mean of the 31 readings in its window, in the moving base's frame;
    /// landmark 1 one reading; the swipe a point every 50 ticks.
    #[test]
    fn pedal_windows_are_averaged_in_the_reference_frame_and_swipes_keep_their_rate() {
        let (st, events) = run(&stage(TipSource::Configured), 2300, 0..0, &[]);
        let l0 = st.landmarks[0].unwrap();
        assert_eq!(l0.samples, 31);
        assert!((l0.at - tip_in_base(0.3)).norm() < 1e-12, "{:?}", l0.at);
        let l1 = st.landmarks[1].unwrap();
        assert_eq!(l1.samples, 1);
        assert!((l1.at - tip_in_base(1.2)).norm() < 1e-12);
        assert_eq!(st.surface.len(), 10, "1500, 1550, …, 1950");
        assert!((st.surface[3].at - tip_in_base(1.65)).norm() < 1e-12);
        let kinds: Vec<_> = events.iter().map(RunEvent::kind).collect();
        assert_eq!(
            kinds,
            [
                "landmark_digitised",
                "landmark_digitised",
                "surface_digitised"
            ]
        );
        assert_eq!(st.revision, 12);
    }

    /// A press during which the tracker lost the pointer is reported missed, and the others
    /// still count.
    #[test]
    fn a_press_without_the_pointer_is_missed() {
        let (st, events) = run(&stage(TipSource::Configured), 2300, 1100..1300, &[]);
        assert!(st.landmarks[0].is_some());
        assert!(st.landmarks[1].is_none());
        assert_eq!(st.failed_landmarks, 1);
        assert!(
            events
                .iter()
                .any(|e| matches!(e, RunEvent::LandmarkMissed { landmark: 1, .. }))
        );
    }

    /// With the tip from a pivot stage, the points use that tip: one 1 cm off moves them by
    /// 1 cm along the pointer; an unsolved pivot gives no point.
    #[test]
    fn the_tip_of_a_pivot_stage_is_used_when_named() {
        let solved = PivotCalibration {
            tip_in_tool: Point3::new(0.0, 0.0, -0.21),
            pivot_in_world: Point3::origin(),
            rms: 0.0,
            residuals: Vec::new(),
            condition: 1.0,
        };
        let stages = [StageState::Pivot(PivotState {
            outcome: Some(Ok(solved)),
            ..Default::default()
        })];
        let (st, _) = run(&stage(TipSource::Pivot(StageId(0))), 700, 0..0, &stages);
        let l0 = st.landmarks[0].unwrap();
        // At t = 0.3 the base has turned by 0.09 rad about z; the tip is 1 cm lower in the
        // world, which is also 1 cm lower in the base's frame.
        let want = tip_in_base(0.3) - Vector3::new(0.0, 0.0, 0.01);
        assert!((l0.at - want).norm() < 1e-9, "{:?} vs {want:?}", l0.at);
        let unsolved = [StageState::Pivot(PivotState::default())];
        let (st, events) = run(&stage(TipSource::Pivot(StageId(0))), 700, 0..0, &unsolved);
        assert!(st.landmarks[0].is_none());
        assert!(events.iter().any(|e| e.kind() == "landmark_missed"));
    }
}
