//! `correctors = ["point_registration"]`: the plan registered to the patient from points a
//! tracked pointer digitised (book §5.2–5.3, Example 5.1; spec registration.md §3.3, §4).
//! The plan was made on the patient's CT placed in the room as the scene puts it
//! (`world_from_image_planned`). When every landmark pedal of the digitiser has been
//! pressed, the CT's landmarks are registered onto the digitised ones by SVD (≥ 3 of
//! them); once enough surface points have been swiped, ICP (point-to-plane) refines that
//! on the CT's outer surface, and again each time the swiped points have grown by a
//! quarter and when the swipes end. The result is `reference_from_image`; the plan's
//! poses then map by
//! `world_from_plan = world_from_tracker · tracker_from_reference · reference_from_image ·
//! image_from_world_planned`, with `world_from_tracker` the room's calibration of the
//! tracker and `tracker_from_reference` the base's pose in the reading that last saw it
//! before the registration (a `follow_reference` corrector after this one keeps it live).
//!
//! Until the registration is complete the plan waits (the device holds, the plan's clock
//! stands still): the landmarks', or with a CT surface the ICP after the last swipe. A registration whose FRE exceeds `max_fre_m` is refused and reported; a
//! landmark order that fits much better than the protocol's is reported as a swap, as
//! `medrob register landmark` does.
//!
//! Inputs: the digitiser's points (the inbox's stages) and the tracker's readings.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3};

use crate::clock::Tick;
use crate::events::RunEvent;
use crate::ids::{SensorId, StageId, TaskId};
use crate::imaging::surface::CtSurface;
use crate::registration::icp::{IcpOptions, icp};
use crate::registration::landmark::best_order;
use crate::registration::rigid::kabsch;
use crate::sensors::Reading;

use super::contract::{Anchor, Corrector, Inbox, PlanCorrection, TaskTime};

/// How far ICP may move the landmarks from their own registration, in FREs (or at least
/// [`MIN_ICP_SHIFT_M`]): further, and the surface did not pin the registration.
const MAX_ICP_SHIFT_FRE: f64 = 4.0;
/// The least such bound (m).
const MIN_ICP_SHIFT_M: f64 = 3e-3;

/// Parameters of a point registration.
#[derive(Clone, Debug, PartialEq)]
pub struct PointRegistration {
    /// The digitiser whose points are registered.
    pub digitiser: StageId,
    /// The digitiser's tracker.
    pub tracker: SensorId,
    /// The digitiser's reference base (its index among the tracker's tools).
    pub reference: Option<usize>,
    /// The CT's landmarks (image frame, m), in the digitiser's order.
    pub landmarks: Vec<Point3<f64>>,
    /// The CT's outer surface (empty: landmarks only).
    pub surface: Arc<CtSurface>,
    /// Surface points needed before the first ICP.
    pub min_surface_points: usize,
    /// The ICP's settings.
    pub icp: IcpOptions,
    /// The room's calibration of the tracker: where the robot's world has it.
    pub world_from_tracker: Isometry3<f64>,
    /// Where the plan was made: the CT as the scene places it in the room.
    pub world_from_image_planned: Isometry3<f64>,
    /// A larger landmark FRE (m) refuses the registration.
    pub max_fre_m: f64,
    /// How long one registration (the landmarks', each ICP) takes on the room's computer
    /// (ticks): the plan waits that long after each (issue 19 item 6: an ICP on 10k points
    /// takes seconds of wall time here, and sim time would not see it otherwise).
    pub pause_ticks: Tick,
    /// The body whose CT this is: for the probes, which compare with where it truly is
    /// (the corrector never looks it up).
    pub on: crate::ids::BodyId,
    /// Targets in the CT (m) where the probes measure the TRE; not used to register.
    pub targets: Vec<Point3<f64>>,
}

/// A registration the corrector made.
#[derive(Clone, Debug, PartialEq)]
pub struct Registered {
    /// The landmarks' registration, `reference_from_image`.
    pub landmarks: Isometry3<f64>,
    /// The landmarks' FRE (m).
    pub fre_m: f64,
    /// Landmarks used.
    pub landmarks_used: usize,
    /// After the ICP, `reference_from_image` (the landmarks' until then).
    pub reference_from_image: Isometry3<f64>,
    /// The ICP's RMS distance (m), once it ran.
    pub icp_rms_m: Option<f64>,
    /// Surface points used by the last ICP.
    pub surface_used: usize,
    /// When the first registration was made.
    pub first_at: Tick,
    /// When the last one was made.
    pub last_at: Tick,
    /// The base's pose in the tracker when it was made: where the plan is put (a
    /// `follow_reference` corrector moves it with the base from then on).
    pub tracker_from_reference: Option<Isometry3<f64>>,
}

/// What a point registration remembers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointRegistrationState {
    /// The digitiser's revision last looked at.
    seen_revision: Option<u32>,
    /// The landmarks registered, once.
    pub registered: Option<Registered>,
    /// The landmarks were refused (an FRE above the bound, a degenerate set).
    pub refused: bool,
    /// A better landmark order was found.
    pub swapped: bool,
    /// The tracker's last pose of the reference base: (measurement tick, tracker_from_reference).
    last_reference: Option<(Tick, Isometry3<f64>)>,
    /// The swipes had ended at the last ICP.
    icp_after_swipes: bool,
    /// The registration last written into the plan correction (its tick): later ticks
    /// leave the correction to the correctors after this one.
    applied_at: Option<Tick>,
    /// The registration whose pause was last started (its tick), and when the pause ends.
    paused_for: Option<Tick>,
    pause_until: Tick,
    /// The modelled time of all registrations so far (ticks).
    pub paused_ticks: Tick,
}

impl PointRegistration {
    fn register_landmarks(
        &self,
        task: TaskId,
        st: &mut PointRegistrationState,
        digitised: &crate::navigation::state::DigitiseState,
        now: TaskTime,
        events: &mut Vec<RunEvent>,
    ) {
        let (mut image, mut reference) = (Vec::new(), Vec::new());
        for (k, p) in digitised.landmarks_done() {
            if let Some(l) = self.landmarks.get(k) {
                image.push(*l);
                reference.push(p.at);
            }
        }
        let fail = |st: &mut PointRegistrationState, events: &mut Vec<RunEvent>, why: String| {
            st.refused = true;
            events.push(RunEvent::RegistrationFailed { task, why });
        };
        let fit = match kabsch(&reference, &image) {
            Ok(f) => f,
            Err(e) => return fail(st, events, format!("landmarks: {e}")),
        };
        if image.len() <= 6
            && let Some((order, best)) = best_order(&image, &reference, 3)
            && best < 0.5 * fit.fre
            && fit.fre - best > 1e-9
        {
            st.swapped = true;
            events.push(RunEvent::LandmarksSwapped {
                task,
                fre_m: fit.fre,
                better_fre_m: best,
                order: order.iter().map(|i| i + 1).collect(),
            });
        }
        if !(fit.fre <= self.max_fre_m) {
            return fail(
                st,
                events,
                format!(
                    "landmark FRE {:.2} mm is above the bound of {:.2} mm",
                    fit.fre * 1e3,
                    self.max_fre_m * 1e3
                ),
            );
        }
        let pose = fit.isometry();
        st.registered = Some(Registered {
            landmarks: pose,
            fre_m: fit.fre,
            landmarks_used: image.len(),
            reference_from_image: pose,
            icp_rms_m: None,
            surface_used: 0,
            first_at: now.tick,
            last_at: now.tick,
            tracker_from_reference: None,
        });
        events.push(RunEvent::PointsRegistered {
            task,
            landmarks: image.len(),
            fre_m: fit.fre,
            surface_points: 0,
            icp_rms_m: None,
        });
    }

    fn refine(
        &self,
        task: TaskId,
        reg: &mut Registered,
        surface: &[Point3<f64>],
        now: TaskTime,
        events: &mut Vec<RunEvent>,
    ) {
        // ICP moves the floating set onto the fixed one: the digitised points (reference
        // frame) onto the CT's surface, from the landmarks' registration.
        let init = reg.landmarks.inverse();
        match icp(
            &self.surface.points,
            (!self.surface.normals.is_empty()).then_some(&self.surface.normals[..]),
            surface,
            &init,
            &self.icp,
        ) {
            Ok(r) => {
                let found = r.isometry().inverse();
                // A patch of surface too small or too smooth lets ICP slide: a result that
                // moves the landmarks further than they can be off is refused.
                let moved = (self.landmarks.iter())
                    .map(|l| (found * l - reg.landmarks * l).norm_squared())
                    .sum::<f64>()
                    / self.landmarks.len().max(1) as f64;
                let bound = (MAX_ICP_SHIFT_FRE * reg.fre_m).max(MIN_ICP_SHIFT_M);
                if !(moved.sqrt() <= bound) {
                    reg.surface_used = surface.len();
                    events.push(RunEvent::RegistrationFailed {
                        task,
                        why: format!(
                            "surface ICP on {} points moved the landmarks by {:.1} mm RMS from their registration, more than {:.1} mm: the surface does not pin it; kept the previous one",
                            surface.len(),
                            moved.sqrt() * 1e3,
                            bound * 1e3
                        ),
                    });
                    return;
                }
                reg.reference_from_image = found;
                reg.icp_rms_m = Some(r.rms);
                reg.surface_used = surface.len();
                reg.last_at = now.tick;
                events.push(RunEvent::PointsRegistered {
                    task,
                    landmarks: reg.landmarks_used,
                    fre_m: reg.fre_m,
                    surface_points: surface.len(),
                    icp_rms_m: Some(r.rms),
                });
            }
            Err(e) => {
                reg.surface_used = surface.len();
                events.push(RunEvent::RegistrationFailed {
                    task,
                    why: format!("surface ICP on {} points: {e}", surface.len()),
                });
            }
        }
    }

    /// The base's pose in the newest reading that has it.
    fn watch_reference(&self, st: &mut PointRegistrationState, inbox: &Inbox<'_>) {
        let Some(reading) = inbox.reading(self.tracker) else {
            return;
        };
        if st
            .last_reference
            .is_some_and(|(at, _)| at == reading.measured_at)
        {
            return;
        }
        let pose = match (&reading.value, self.reference) {
            (Reading::Tracked(f), Some(r)) => f
                .tools
                .get(r)
                .and_then(Option::as_ref)
                .map(|t| t.tracker_from_tool),
            // Without a base the points are in the tracker's frame.
            (_, None) => Some(Isometry3::identity()),
            _ => None,
        };
        if let Some(p) = pose {
            st.last_reference = Some((reading.measured_at, p));
        }
    }
}

impl Corrector for PointRegistration {
    type State = PointRegistrationState;

    fn correct(
        &self,
        task: TaskId,
        st: &mut PointRegistrationState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        self.watch_reference(st, inbox);
        // Until registered (and after a refusal, which needs an operator) the plan waits;
        // with a surface to refine on, until the ICP after the last swipe.
        if st.registered.is_none() || (!self.surface.points.is_empty() && !st.icp_after_swipes) {
            correction.awaiting = true;
        }
        let Some(digitised) = inbox.stage(self.digitiser).and_then(|s| s.digitised()) else {
            return;
        };
        let fresh = st.seen_revision != Some(digitised.revision)
            || (digitised.swipes_done && !st.icp_after_swipes);
        if fresh {
            st.seen_revision = Some(digitised.revision);
            let resolved = digitised.landmarks_done().count() + digitised.failed_landmarks as usize;
            if st.registered.is_none() && !st.refused && resolved >= self.landmarks.len() {
                self.register_landmarks(task, st, digitised, now, events);
            }
            if let Some(reg) = st.registered.as_mut() {
                let points = digitised.surface.len();
                let enough = points >= self.min_surface_points && points != reg.surface_used;
                let grown = reg.surface_used == 0 || points * 4 >= reg.surface_used * 5;
                let last = digitised.swipes_done && !st.icp_after_swipes;
                if !self.surface.points.is_empty() && enough && (grown || last) {
                    let surface: Vec<Point3<f64>> =
                        digitised.surface.iter().map(|p| p.at).collect();
                    self.refine(task, reg, &surface, now, events);
                    // The base where the tracker saw it when these points were registered.
                    reg.tracker_from_reference = None;
                }
                if digitised.swipes_done && !st.icp_after_swipes {
                    st.icp_after_swipes = true;
                    if !self.surface.points.is_empty() && reg.surface_used == 0 {
                        events.push(RunEvent::RegistrationFailed {
                            task,
                            why: format!(
                                "the swipes gave {points} surface points, fewer than the {} the ICP needs: the landmarks' registration stands",
                                self.min_surface_points
                            ),
                        });
                    }
                }
            }
        }
        let Some(reg) = st.registered.as_mut() else {
            return;
        };
        // Each new registration is computed in a pause the plan waits for.
        if self.pause_ticks > 0 && st.paused_for != Some(reg.last_at) {
            st.paused_for = Some(reg.last_at);
            st.pause_until = now.tick + self.pause_ticks;
            st.paused_ticks += self.pause_ticks;
        }
        if now.tick < st.pause_until {
            correction.awaiting = true;
        }
        if reg.tracker_from_reference.is_none() {
            reg.tracker_from_reference = st.last_reference.map(|(_, p)| p);
        }
        let Some(tracker_from_reference) = reg.tracker_from_reference else {
            return;
        };
        let reference_from_plan =
            reg.reference_from_image * self.world_from_image_planned.inverse();
        if st.applied_at != Some(reg.last_at) {
            st.applied_at = Some(reg.last_at);
            correction.world_from_plan =
                self.world_from_tracker * tracker_from_reference * reference_from_plan;
            correction.revision += 1;
        }
        correction.awaiting = !self.surface.points.is_empty() && !st.icp_after_swipes;
        correction.anchor = self.reference.map(|reference| Anchor {
            tracker: self.tracker,
            reference,
            world_from_tracker: self.world_from_tracker,
            reference_from_plan,
        });
    }
}

#[cfg(test)]
mod tests {
    //! The ICP step on the head phantom's CT surface: swiped points of the true scalp,
    //! registered from a landmark registration 1 mm and 1° off, land within a fraction of a
    //! millimetre of the truth.
    use super::*;
    use crate::imaging::phantom::{HEAD_EXTENT_MM, grid_about_origin, head_parts};
    use crate::imaging::surface::{exit_point, iso_points, occupancy};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn icp_on_swiped_scalp_points_recovers_the_head_from_a_rough_start() {
        let parts = head_parts();
        let grid = grid_about_origin(Vector3::from(HEAD_EXTENT_MM), 1.5).unwrap();
        let occ = occupancy(&parts, &grid).unwrap();
        let sp = iso_points(&occ, 0.5);
        let fixed: Vec<Point3<f64>> = sp
            .iter()
            .map(|p| Point3::from(p.at.coords * 1e-3))
            .collect();
        let normals: Vec<Vector3<f64>> = sp.iter().map(|p| p.normal).collect();
        let reference_from_image = Isometry3::from_parts(
            Translation3::new(0.1, -0.05, 0.2),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let mut floating = Vec::new();
        for j in 0..=240 {
            let f = j as f64 / 240.0;
            let (theta, phi) = (80f64.to_radians() * f, std::f64::consts::TAU * 6.0 * f);
            let d = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            // The cap about the forehead: the face's relief pins the rotation.
            let d = UnitQuaternion::from_euler_angles(-1.0, 0.0, 0.0) * d;
            let p = exit_point(&parts, &Point3::origin(), &d, 500.0).unwrap();
            floating.push(reference_from_image * Point3::from(p.coords * 1e-3));
        }
        let rough = Isometry3::from_parts(
            Translation3::new(0.001, 0.0, -0.0005),
            UnitQuaternion::from_euler_angles(0.01, 0.0, 0.01),
        ) * reference_from_image;
        let opts = IcpOptions {
            trim: 0.95,
            max_iterations: 100,
            ..IcpOptions::default()
        };
        let r = icp(&fixed, Some(&normals), &floating, &rough.inverse(), &opts).unwrap();
        let found = r.isometry().inverse();
        let target = Point3::new(-0.018, 0.066, 0.027);
        let err = (found * target - reference_from_image * target).norm();
        assert!(err < 0.5e-3, "TRE {} mm, rms {} mm", err * 1e3, r.rms * 1e3);
    }
}
