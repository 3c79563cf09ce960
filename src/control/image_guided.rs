//! `correctors = ["image_guided"]`: control mode 2, image-guided with intermittent imaging
//! (book §10.6, L6364–6366; control spec §4.4). The first x-ray acquisition registers the
//! plan: the fiducial positions it reports are where the plan was made. At each later
//! acquisition k the corrector registers those reference positions onto the new ones
//! (Kabsch, spec registration §3.3), `T_meas,k`, and takes the deviation from what it
//! assumes, `Δ_k = T_meas,k · T_assumed⁻¹`: `e_t`, the displacement of the fiducials'
//! centroid under Δ_k, and `e_r`, its rotation angle. If `e_t > ε_t` or `e_r > ε_r` the plan
//! follows (`T_assumed ← T_meas,k`); below both nothing changes; beyond `ε_stop` the plan is
//! halted for an operator. Between acquisitions the correction is held. With
//! `rotation = false` only the centroid's translation is estimated and corrected.
//!
//! Inputs: the imager's readings only.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::clock::Tick;
use crate::events::{CorrectionSkip, RunEvent};
use crate::ids::{SensorId, TaskId};
use crate::registration::rigid::kabsch;
use crate::sensors::Reading;

use super::contract::{Corrector, PlanCorrection};
use super::contract::{Inbox, TaskTime};

/// Parameters of an image-guided corrector.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageGuided {
    /// The x-ray imager read.
    pub imager: SensorId,
    /// ε_t (m): a larger centroid deviation corrects the plan.
    pub threshold_m: f64,
    /// ε_r (rad): a larger rotation corrects the plan.
    pub threshold_rad: f64,
    /// ε_stop (m): a larger deviation halts the plan.
    pub stop_m: f64,
    /// Whether the rotation is estimated and corrected; without it the correction is the
    /// translation of the fiducials' centroid (for constellations too small to give the
    /// rotation precisely).
    pub correct_rotation: bool,
}

/// What an image-guided corrector remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImageGuidedState {
    /// The acquisition last used (its measurement tick).
    pub last_measured_at: Option<Tick>,
    /// Fiducial positions at registration (the first acquisition with ≥ 3 of them).
    pub reference: Option<Vec<Option<Point3<f64>>>>,
}

impl Corrector for ImageGuided {
    type State = ImageGuidedState;

    fn correct(
        &self,
        task: TaskId,
        st: &mut ImageGuidedState,
        inbox: &Inbox<'_>,
        _now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        let Some(stamped) = inbox.reading(self.imager) else {
            return;
        };
        if correction.halted || st.last_measured_at == Some(stamped.measured_at) {
            return;
        }
        st.last_measured_at = Some(stamped.measured_at);
        let Reading::Xray(shot) = &stamped.value else {
            return;
        };
        let skip = |why| RunEvent::CorrectionSkipped {
            task,
            sensor: self.imager,
            why,
        };
        let Some(reference) = &st.reference else {
            let located = shot.fiducials.iter().flatten().count();
            if located >= 3 {
                st.reference = Some(shot.fiducials.clone());
                events.push(RunEvent::PlanRegistered {
                    task,
                    sensor: self.imager,
                    fiducials: located,
                });
            } else {
                events.push(skip(CorrectionSkip::TooFewFiducials { located }));
            }
            return;
        };
        let (mut fixed, mut floating) = (Vec::with_capacity(4), Vec::with_capacity(4));
        for (r, f) in reference.iter().zip(&shot.fiducials) {
            if let (Some(r), Some(f)) = (r, f) {
                floating.push(*r);
                fixed.push(*f);
            }
        }
        if fixed.len() < 3 {
            events.push(skip(CorrectionSkip::TooFewFiducials {
                located: fixed.len(),
            }));
            return;
        }
        let centroid = |ps: &[Point3<f64>]| {
            Point3::from(ps.iter().map(|p| p.coords).sum::<Vector3<f64>>() / ps.len() as f64)
        };
        let centroid_plan = centroid(&floating);
        let world_from_plan_measured = if self.correct_rotation {
            match kabsch(&fixed, &floating) {
                Ok(r) => r.isometry(),
                Err(_) => {
                    events.push(skip(CorrectionSkip::Degenerate));
                    return;
                }
            }
        } else {
            {
                let d = centroid(&fixed) - centroid_plan;
                Isometry3::translation(d.x, d.y, d.z)
            }
        };
        follow_or_halt(
            task,
            self.imager,
            &world_from_plan_measured,
            &centroid_plan,
            (self.threshold_m, self.threshold_rad, self.stop_m),
            correction,
            events,
        );
    }
}

/// Control spec §4.4 steps 2–4, shared by the mode-2 correctors: the deviation
/// `Δ = world_from_plan_measured · world_from_plan⁻¹`, its displacement `e_t` of the plan's
/// point `plan_point` and its angle `e_r`; beyond `stop_m` the plan halts, above
/// `threshold_m` or `threshold_rad` it follows the measurement, below both nothing changes.
pub(super) fn follow_or_halt(
    task: TaskId,
    sensor: SensorId,
    world_from_plan_measured: &Isometry3<f64>,
    plan_point: &Point3<f64>,
    (threshold_m, threshold_rad, stop_m): (f64, f64, f64),
    correction: &mut PlanCorrection,
    events: &mut Vec<RunEvent>,
) {
    let assumed = correction.world_from_plan * plan_point;
    let delta = world_from_plan_measured * correction.world_from_plan.inverse();
    let e_t = (delta * assumed - assumed).norm();
    let e_r = delta.rotation.angle();
    if !(e_t.is_finite() && e_r.is_finite()) {
        events.push(RunEvent::CorrectionSkipped {
            task,
            sensor,
            why: CorrectionSkip::Degenerate,
        });
    } else if e_t > stop_m {
        correction.halted = true;
        events.push(RunEvent::PlanHalted {
            task,
            deviation_m: e_t,
            limit_m: stop_m,
        });
    } else if e_t > threshold_m || e_r > threshold_rad {
        correction.world_from_plan = *world_from_plan_measured;
        correction.revision += 1;
        events.push(RunEvent::PlanCorrected {
            task,
            translation_m: e_t,
            rotation_rad: e_r,
        });
    }
}

#[cfg(test)]
mod tests {
    //! Control spec TV-40 (noise-free, L_img = 0): drift, step and threshold scenarios, with
    //! the acquisitions handed to the corrector in a hand-filled inbox.
    use super::*;
    use crate::clock::Stamped;
    use crate::sensors::xray::XrayShot;

    /// Fiducials around (0.1, 0, 0) m, spread as the chest phantom's.
    fn fiducials(offset_x_m: f64) -> Vec<Option<Point3<f64>>> {
        [
            [0.108, 0.006, 0.004],
            [0.092, -0.004, 0.008],
            [0.102, -0.010, -0.008],
        ]
        .iter()
        .map(|p| Some(Point3::new(p[0] + offset_x_m, p[1], p[2])))
        .collect()
    }

    struct Run {
        corrector: ImageGuided,
        st: ImageGuidedState,
        correction: PlanCorrection,
        events: Vec<(f64, RunEvent)>,
    }

    impl Run {
        fn new(rotation: bool) -> Self {
            Self {
                corrector: ImageGuided {
                    imager: SensorId(0),
                    threshold_m: 1e-3,
                    threshold_rad: 1f64.to_radians(),
                    stop_m: 5e-3,
                    correct_rotation: rotation,
                },
                st: ImageGuidedState::default(),
                correction: PlanCorrection::default(),
                events: Vec::new(),
            }
        }

        /// An acquisition at `t_s` of the anatomy displaced by `x_m`, read at once.
        fn image(&mut self, t_s: f64, x_m: f64) {
            let tick = (t_s * 1000.0).round() as Tick;
            let latest = [Some(Stamped {
                measured_at: tick,
                available_at: tick,
                value: Reading::Xray(XrayShot {
                    fiducials: fiducials(x_m),
                    ..Default::default()
                }),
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
            let mut events = Vec::new();
            // Twice: a task runs many times between acquisitions and uses each once.
            for _ in 0..2 {
                self.corrector.correct(
                    TaskId(0),
                    &mut self.st,
                    &inbox,
                    TaskTime { tick, t_s },
                    &mut self.correction,
                    &mut events,
                );
            }
            self.events.extend(events.into_iter().map(|e| (t_s, e)));
        }

        fn corrected_at(&self) -> Vec<f64> {
            self.events
                .iter()
                .filter(|(_, e)| matches!(e, RunEvent::PlanCorrected { .. }))
                .map(|(t, _)| *t)
                .collect()
        }

        /// The true error to plan when the anatomy is displaced by `x_m`: where the plan
        /// point at the fiducials' centroid is believed to be against where it is.
        fn error_m(&self, x_m: f64) -> f64 {
            let p = Point3::new(0.100_666, -0.002_666, 0.001_333);
            (self.correction.world_from_plan * p - (p + Vector3::new(x_m, 0.0, 0.0))).norm()
        }
    }

    #[test]
    fn tv_40a_drift_is_corrected_every_20_s_with_at_most_1_2_mm_error() {
        for rotation in [true, false] {
            let mut r = Run::new(rotation);
            let mut worst: f64 = 0.0;
            for k in 0..=12 {
                let t = 5.0 * k as f64;
                let x = 0.06e-3 * t;
                worst = worst.max(r.error_m(x));
                r.image(t, x);
            }
            assert_eq!(
                r.corrected_at(),
                vec![20.0, 40.0, 60.0],
                "rotation {rotation}"
            );
            assert!((worst - 1.2e-3).abs() < 1e-9, "{worst}");
            assert!(r.error_m(0.06e-3 * 60.0) < 1e-12);
            assert!(!r.correction.halted);
        }
    }

    #[test]
    fn tv_40b_a_3_mm_step_is_fixed_at_the_first_image_after_it() {
        let mut r = Run::new(true);
        let step = |t: f64| if t >= 12.0 { 3e-3 } else { 0.0 };
        for k in 0..=6 {
            let t = 5.0 * k as f64;
            r.image(t, step(t));
            if !(12.0..15.0).contains(&t) {
                assert!(r.error_m(step(t)) < 1e-12, "t = {t}");
            } else {
                assert!((r.error_m(step(t)) - 3e-3).abs() < 1e-12);
            }
        }
        assert_eq!(r.corrected_at(), vec![15.0]);
        let RunEvent::PlanCorrected { translation_m, .. } = r.events[1].1 else {
            panic!("{:?}", r.events);
        };
        assert!((translation_m - 3e-3).abs() < 1e-12);
    }

    #[test]
    fn tv_40c_a_0_8_mm_step_is_never_corrected() {
        let mut r = Run::new(true);
        for k in 0..=12 {
            let t = 5.0 * k as f64;
            r.image(t, if t >= 12.0 { 0.8e-3 } else { 0.0 });
        }
        assert!(r.corrected_at().is_empty());
        assert!((r.error_m(0.8e-3) - 0.8e-3).abs() < 1e-12);
        assert_eq!(r.correction, PlanCorrection::default());
    }

    #[test]
    fn tv_40d_a_6_mm_step_halts_the_plan_at_the_first_image_after_it() {
        let mut r = Run::new(true);
        for k in 0..=6 {
            let t = 5.0 * k as f64;
            r.image(t, if t >= 12.0 { 6e-3 } else { 0.0 });
        }
        let halts: Vec<f64> = r
            .events
            .iter()
            .filter(|(_, e)| matches!(e, RunEvent::PlanHalted { .. }))
            .map(|(t, _)| *t)
            .collect();
        assert_eq!(halts, vec![15.0], "{:?}", r.events);
        assert!(r.correction.halted && r.corrected_at().is_empty());
    }

    #[test]
    fn a_rotation_beyond_its_threshold_is_corrected_and_hidden_fiducials_are_reported() {
        let mut r = Run::new(true);
        r.image(0.0, 0.0);
        // Rotate the constellation 2° about its centroid: the centroid does not move.
        let c = Point3::new(
            0.100_666_666_666_666_7,
            -0.002_666_666_666_666_7,
            0.001_333_333_333_333_3,
        );
        let rot = Isometry3::rotation_wrt_point(
            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 2f64.to_radians()),
            c,
        );
        let shot: Vec<_> = fiducials(0.0)
            .into_iter()
            .map(|p| p.map(|p| rot * p))
            .collect();
        let mut run_with = |t_s: f64, fiducials: Vec<Option<Point3<f64>>>| {
            let tick = (t_s * 1000.0) as Tick;
            let latest = [Some(Stamped {
                measured_at: tick,
                available_at: tick,
                value: Reading::Xray(XrayShot {
                    fiducials,
                    ..Default::default()
                }),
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
            let mut events = Vec::new();
            r.corrector.correct(
                TaskId(0),
                &mut r.st,
                &inbox,
                TaskTime { tick, t_s },
                &mut r.correction,
                &mut events,
            );
            events
        };
        let ev = run_with(5.0, shot.clone());
        let [
            RunEvent::PlanCorrected {
                translation_m,
                rotation_rad,
                ..
            },
        ] = ev[..]
        else {
            panic!("{ev:?}");
        };
        assert!(translation_m < 1e-12 && (rotation_rad - 2f64.to_radians()).abs() < 1e-9);
        let mut two = shot;
        two[1] = None;
        let ev = run_with(10.0, two);
        assert!(
            matches!(
                ev[..],
                [RunEvent::CorrectionSkipped {
                    why: CorrectionSkip::TooFewFiducials { located: 2 },
                    ..
                }]
            ),
            "{ev:?}"
        );
    }
}
