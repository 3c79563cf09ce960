//! `correctors = ["drr_registration"]`: control mode 2 without fiducials (book §5.1, the
//! frameless radiosurgery set-up of §10.6; control spec §4.4; spec registration.md §2.4).
//! Each stereo x-ray acquisition's two live images are registered to the patient's CT: first
//! against the library of DRRs the scene prepared at compile time for rotations about the
//! isocentre (in-plane shifts by SSD, the translation from both views' shifts), then, if
//! asked, by a continuous refinement that re-renders DRRs of the CT under the acquisition's
//! own projections. The result is the CT's measured pose `T_meas,k`; the plan was made on
//! the CT where the scene placed it (`world_from_image_planned`), so
//! `world_from_plan_measured = T_meas,k · image_from_world_planned`, and the deviation from
//! what the plan assumes, `Δ_k = world_from_plan_measured · world_from_plan⁻¹`, gives `e_t`
//! (the target's displacement under Δ_k) and `e_r` (its angle). As for fiducials (control
//! spec §4.4 steps 2–4): above ε_t or ε_r the plan follows, below both nothing changes,
//! beyond ε_stop the plan halts for an operator.
//!
//! A registration takes time the control tick does not have: each one runs in a pause of
//! `pause_ticks` after its images arrive, during which the plan waits (the device holds, the
//! plan's clock stands still, a beam gate keeps the beam off) and its decision applies when
//! the pause ends. The plan waits for the first registration too.
//!
//! Inputs: the imager's readings only.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3};

use crate::clock::Tick;
use crate::events::{CorrectionSkip, RunEvent};
use crate::ids::{BodyId, SensorId, TaskId};
use crate::imaging::drr::DrrVolume;
use crate::imaging::image::Image;
use crate::registration::drr_registration::{DrrLibrary, match_library, refine};
use crate::sensors::Reading;

use super::contract::{Corrector, Inbox, PlanCorrection, TaskTime};

/// Parameters of a DRR registration.
#[derive(Clone, Debug)]
pub struct DrrRegistration {
    /// The stereo x-ray imager read.
    pub imager: SensorId,
    /// The DRR library of the CT under the imager's views (world mm), about the planned
    /// pose.
    pub library: Arc<DrrLibrary>,
    /// The CT's attenuation, for the refinement.
    pub ct: Arc<DrrVolume>,
    /// In-plane shifts searched per library entry (± px).
    pub search_px: i64,
    /// DRRs the refinement may render per registration (0: the library's answer).
    pub refine_renders: usize,
    /// ε_t (m).
    pub threshold_m: f64,
    /// ε_r (rad).
    pub threshold_rad: f64,
    /// ε_stop (m).
    pub stop_m: f64,
    /// How long a registration takes (ticks): the plan waits this long after the images
    /// arrive.
    pub pause_ticks: Tick,
    /// The same in seconds, as configured.
    pub pause_s: f64,
    /// Where the plan was made: the CT as the scene places it in the room (m).
    pub world_from_image_planned: Isometry3<f64>,
    /// The point whose displacement is `e_t` (the CT frame, m): the treatment target.
    pub centre: Point3<f64>,
    /// The body whose CT this is: for the probes, which compare with where it truly is
    /// (the corrector never looks it up).
    pub on: BodyId,
    /// Targets in the CT (m) where the probes measure the registration's error.
    pub targets: Vec<Point3<f64>>,
}

/// Two registrations are the same if they share their library and CT (compiled once per
/// scene) and every parameter.
impl PartialEq for DrrRegistration {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.library, &o.library)
            && Arc::ptr_eq(&self.ct, &o.ct)
            && self.imager == o.imager
            && self.search_px == o.search_px
            && self.refine_renders == o.refine_renders
            && self.threshold_m == o.threshold_m
            && self.threshold_rad == o.threshold_rad
            && self.stop_m == o.stop_m
            && self.pause_ticks == o.pause_ticks
            && self.pause_s == o.pause_s
            && self.world_from_image_planned == o.world_from_image_planned
            && self.centre == o.centre
            && self.on == o.on
            && self.targets == o.targets
    }
}

/// One registration of an acquisition.
#[derive(Clone, Debug, PartialEq)]
pub struct DrrResult {
    /// The exposure's tick.
    pub measured_at: Tick,
    /// The CT's measured pose, `T_meas,k` (m).
    pub world_from_image: Isometry3<f64>,
    /// The library entry's rotation (deg, about the isocentre).
    pub library_angles_deg: [f64; 3],
    /// DRRs rendered by the refinement.
    pub renders: usize,
}

/// What a DRR registration remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DrrRegistrationState {
    /// The acquisition last used (its exposure tick).
    last_measured_at: Option<Tick>,
    /// Every registration made, in order.
    pub results: Vec<DrrResult>,
    /// The registration being computed: when its pause ends, and the plan it measured.
    pending: Option<(Tick, Isometry3<f64>)>,
    /// Ticks of the registration pauses begun.
    pub paused_ticks: u64,
    /// The first registration's decision has been applied: the plan runs.
    pub registered: bool,
}

impl DrrRegistration {
    /// `T_meas` from an acquisition's images, or why there is none.
    fn register(
        &self,
        images: &[crate::sensors::xray_image::XrayImage],
    ) -> Result<DrrResult, CorrectionSkip> {
        if images.len() != self.library.views.len() {
            return Err(CorrectionSkip::NoImages);
        }
        let live: Vec<Image> = images.iter().map(|x| x.attenuation.clone()).collect();
        let m = match_library(&self.library, &live, self.search_px)
            .ok_or(CorrectionSkip::NoDrrMatch)?;
        let (world_from_ct_mm, renders) = if self.refine_renders > 0 {
            let views: Vec<_> = images.iter().map(|x| x.projection.clone()).collect();
            refine(
                &self.ct,
                &views,
                &live,
                &self.library.centre,
                &m.world_from_ct,
                self.refine_renders,
            )
            .map_err(|_| CorrectionSkip::NoDrrMatch)?
        } else {
            (m.world_from_ct, 0)
        };
        let world_from_image = Isometry3::from_parts(
            Translation3::from(world_from_ct_mm.translation.vector * 1e-3),
            world_from_ct_mm.rotation,
        );
        let finite = world_from_image
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite())
            && world_from_image
                .rotation
                .coords
                .iter()
                .all(|v| v.is_finite());
        if !finite {
            return Err(CorrectionSkip::NoDrrMatch);
        }
        Ok(DrrResult {
            measured_at: 0,
            world_from_image,
            library_angles_deg: m.angles_deg,
            renders,
        })
    }

    /// Control spec §4.4 steps 2–4 on the plan measured.
    fn decide(
        &self,
        task: TaskId,
        measured: &Isometry3<f64>,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        let assumed = correction.world_from_plan * (self.world_from_image_planned * self.centre);
        let delta = measured * correction.world_from_plan.inverse();
        let e_t = (delta * assumed - assumed).norm();
        let e_r = delta.rotation.angle();
        if !(e_t.is_finite() && e_r.is_finite()) {
            events.push(RunEvent::CorrectionSkipped {
                task,
                sensor: self.imager,
                why: CorrectionSkip::Degenerate,
            });
        } else if e_t > self.stop_m {
            correction.halted = true;
            events.push(RunEvent::PlanHalted {
                task,
                deviation_m: e_t,
                limit_m: self.stop_m,
            });
        } else if e_t > self.threshold_m || e_r > self.threshold_rad {
            correction.world_from_plan = *measured;
            correction.revision += 1;
            events.push(RunEvent::PlanCorrected {
                task,
                translation_m: e_t,
                rotation_rad: e_r,
            });
        }
    }
}

impl Corrector for DrrRegistration {
    type State = DrrRegistrationState;

    fn correct(
        &self,
        task: TaskId,
        st: &mut DrrRegistrationState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        if correction.halted {
            correction.awaiting = false;
            st.pending = None;
            return;
        }
        if let Some((due, measured)) = st.pending {
            if now.tick < due {
                correction.awaiting = true;
                return;
            }
            st.pending = None;
            self.decide(task, &measured, correction, events);
            st.registered = true;
        }
        correction.awaiting = !st.registered;
        let Some(stamped) = inbox.reading(self.imager) else {
            return;
        };
        if st.last_measured_at == Some(stamped.measured_at) {
            return;
        }
        st.last_measured_at = Some(stamped.measured_at);
        let Reading::Xray(shot) = &stamped.value else {
            return;
        };
        match self.register(&shot.images) {
            Ok(mut r) => {
                r.measured_at = stamped.measured_at;
                let measured = r.world_from_image * self.world_from_image_planned.inverse();
                let assumed =
                    correction.world_from_plan * (self.world_from_image_planned * self.centre);
                let deviation_m =
                    (measured * correction.world_from_plan.inverse() * assumed - assumed).norm();
                events.push(RunEvent::ImagesRegistered {
                    task,
                    sensor: self.imager,
                    deviation_m,
                    renders: r.renders,
                    pause_s: self.pause_s,
                });
                st.paused_ticks += self.pause_ticks;
                st.results.push(r);
                if self.pause_ticks == 0 {
                    self.decide(task, &measured, correction, events);
                    st.registered = true;
                    correction.awaiting = false;
                } else {
                    st.pending = Some((now.tick + self.pause_ticks, measured));
                    correction.awaiting = true;
                }
            }
            Err(why) => events.push(RunEvent::CorrectionSkipped {
                task,
                sensor: self.imager,
                why,
            }),
        }
    }
}
