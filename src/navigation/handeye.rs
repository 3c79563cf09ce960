//! `kind = "handeye"`: the robot calibrates the tracker to itself in the room (book §5.6,
//! eq. 5.38; spec registration.md §8). The arm carries a marker plate through rest poses;
//! at each of the stage's times, the first tracker reading measured then or after it that
//! locates the plate is paired with the encoders' reading at that tick (the arm rests, so
//! the two agree), giving `A_i = base_from_flange` by the arm's kinematics and
//! `B_i = tracker_from_plate`. After the last time, `A_i X = Y B_i` is solved twice: in the
//! book's form (`A_i X B_i⁻¹ = Y`, ART, the Euler median) and in the spec's direct form
//! (least squares, SVD polar projection), for `X = flange_from_plate` and
//! `Y = base_from_tracker`. Inputs: the tracker's readings and the arm's encoders.

use crate::clock::Tick;
use crate::control::{Inbox, TaskTime};
use crate::events::RunEvent;
use crate::ids::{RobotId, SensorId, StageId};
use crate::registration::handeye::{
    Formulation, HandEyeOptions, Orthonormalisation, Solver, hand_eye,
};
use crate::room::robot::RobotModel;
use crate::sensors::Reading;

pub use super::state::HandEyeState;

/// Parameters of a hand-eye calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct HandEyeStage {
    /// The tracker read.
    pub tracker: SensorId,
    /// The marker plate on the arm's flange: its index among the tracker's tools.
    pub plate: usize,
    /// The arm.
    pub robot: RobotId,
    /// The measurement ticks of the rest poses, increasing.
    pub at_ticks: Vec<Tick>,
    /// The tick by which it solves even if the last pose's reading never came.
    pub solve_by_tick: Tick,
}

/// ART's sweep cap: on noisy data it cycles near the least-squares solution long before.
const ART_SWEEPS: usize = 2000;

/// The book's method: its form, ART, the Euler median (book Ex. 5.11).
pub fn book_options() -> HandEyeOptions {
    HandEyeOptions {
        formulation: Formulation::Book,
        solver: Solver::Art {
            sweeps: ART_SWEEPS,
            seed: 1,
        },
        orthonormalisation: Orthonormalisation::EulerMedian,
        rotation_weight: None,
    }
}

impl HandEyeStage {
    /// One update at `now`.
    pub fn update(
        &self,
        id: StageId,
        st: &mut HandEyeState,
        inbox: &Inbox<'_>,
        robots: &[RobotModel],
        now: TaskTime,
        events: &mut Vec<RunEvent>,
    ) {
        if st.robust.is_some() || st.failed.is_some() {
            return;
        }
        if let Some(&due) = self.at_ticks.get(st.next)
            && let Some(reading) = inbox.reading(self.tracker)
            && reading.measured_at >= due
            && let Reading::Tracked(frame) = &reading.value
        {
            let plate = frame.tools.get(self.plate).and_then(Option::as_ref);
            let flange = inbox.encoders(self.robot).and_then(|q| {
                robots
                    .get(self.robot.index())
                    .and_then(|r| r.description.flange_pose(q).ok())
            });
            match (plate, flange) {
                (Some(p), Some(a)) => {
                    st.base_from_flange.push(a);
                    st.tracker_from_plate.push(p.tracker_from_tool);
                }
                _ => st.missed += 1,
            }
            st.next += 1;
        }
        if st.next < self.at_ticks.len() && now.tick < self.solve_by_tick {
            return;
        }
        let solve =
            |opts: &HandEyeOptions| hand_eye(&st.base_from_flange, &st.tracker_from_plate, opts);
        match (solve(&HandEyeOptions::default()), solve(&book_options())) {
            (Ok(robust), book) => {
                events.push(RunEvent::HandEyeCalibrated {
                    calibration: id,
                    poses: st.base_from_flange.len(),
                    residual_m: robust
                        .residuals
                        .iter()
                        .map(|r| r.position)
                        .fold(0.0, f64::max),
                });
                st.robust = Some((robust.flange_from_marker, robust.robot_from_camera));
                st.book = book
                    .ok()
                    .map(|b| (b.flange_from_marker, b.robot_from_camera));
            }
            (Err(e), _) => {
                st.failed = Some(e.to_string());
                events.push(RunEvent::CalibrationFailed {
                    calibration: id,
                    why: e.to_string(),
                });
            }
        }
        st.solved_at = Some(now.tick);
    }
}
