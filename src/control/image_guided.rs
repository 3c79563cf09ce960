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

use super::stack::{Corrector, PlanCorrection};
use super::{Inbox, TaskTime};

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
        let assumed = correction.world_from_plan * centroid_plan;
        let delta = world_from_plan_measured * correction.world_from_plan.inverse();
        let e_t = (delta * assumed - assumed).norm();
        let e_r = delta.rotation.angle();
        if !(e_t.is_finite() && e_r.is_finite()) {
            events.push(skip(CorrectionSkip::Degenerate));
        } else if e_t > self.stop_m {
            correction.halted = true;
            events.push(RunEvent::PlanHalted {
                task,
                deviation_m: e_t,
                limit_m: self.stop_m,
            });
        } else if e_t > self.threshold_m || e_r > self.threshold_rad {
            correction.world_from_plan = world_from_plan_measured;
            correction.revision += 1;
            events.push(RunEvent::PlanCorrected {
                task,
                translation_m: e_t,
                rotation_rad: e_r,
            });
        }
    }
}
