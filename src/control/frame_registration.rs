//! `correctors = ["frame_registration"]`: stereotaxy's registration (control mode 1, book
//! §1.1.3 and §10.6; control spec §4.3 "image → frame via fiducials (the frame's localiser
//! rods) and frame → robot by the rigid mount"; spec registration.md §9.3). The plan is
//! written in the CT's image coordinates (a target and an entry picked on the slices). When
//! the scan arrives, each slice's nine rod dots are found in its pixels, grouped into their
//! N's, and the slice is registered to the frame by the ratios along the N's (each
//! diagonal rod's dot is then a fiducial known in both systems: its pixel in the image, its
//! point on the rod in the frame), and one rigid fit over the diagonal dots of all slices
//! gives `frame_from_image`, its FRE over them. The plan's poses go to the room once,
//! through the frame base's mount: `world_from_plan = world_from_frame · frame_from_image`.
//! Nothing is re-planned afterwards (mode 1 never looks at the anatomy again).
//!
//! The dots are grouped with the frame's layout as the prior: the frame's x and y run along
//! the slices' columns and rows, and the box of the dots found is the box of the rods. A
//! slice whose parallel-rod dots land more than `tolerance_mm` from their rods (a
//! mis-detection, a swapped layout) is not used. With no usable slice the registration
//! fails: the plan never starts.
//!
//! Inputs: the scanner's slices (pixels and their offsets; nothing about where the head or
//! the frame truly is). State: the registration, once.

use nalgebra::{Isometry3, Point3, Vector2};

use crate::events::RunEvent;
use crate::ids::{SensorId, TaskId};
use crate::registration::nlocalizer::{NLocalizer, find_dots, group_dots, register_slice};
use crate::sensors::Reading;
use crate::sensors::ct_slice::{CtScan, image_point};

use super::contract::{Corrector, Inbox, PlanCorrection, TaskTime};

/// Parameters of a frame registration.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRegistration {
    /// The CT scanner.
    pub imager: SensorId,
    /// The body with the frame (for the probes; the registration reads only the slices).
    pub body: crate::ids::BodyId,
    /// The localizer's N's (frame mm).
    pub localizers: Vec<NLocalizer>,
    /// `world_from_frame` of the frame base as mounted (m): the mount's calibration.
    pub world_from_frame: Isometry3<f64>,
    /// Pixels above this are rod (HU).
    pub threshold_hu: f32,
    /// The fewest pixels of a dot.
    pub min_pixels: usize,
    /// The parallel-rod check (mm; spec 0.5).
    pub tolerance_mm: f64,
    /// How far from its face's line in the prior a dot may lie (mm).
    pub max_off_mm: f64,
}

/// What a frame registration found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameRegistrationState {
    /// `frame_from_image` (m), once registered.
    pub frame_from_image: Option<Isometry3<f64>>,
    /// The measurement tick of the scan used (registered or not): once set, the scan was
    /// processed.
    pub measured_at: Option<crate::clock::Tick>,
    /// Slices registered.
    pub slices_used: usize,
    /// Slices refused (too few dots, no grouping, the parallel-rod check).
    pub slices_refused: usize,
    /// The largest parallel-rod residual of a used slice (mm).
    pub rod_residual_max_mm: f64,
    /// The fiducials of the fit: each used slice's diagonal-rod points (frame mm).
    pub fiducials_mm: Vec<Point3<f64>>,
    /// FRE of the rigid fit over them (mm).
    pub fre_mm: f64,
}

impl FrameRegistration {
    /// `frame_from_pixel` of one slice, with its parallel-rod residual (mm), or why not.
    fn slice(
        &self,
        scan: &CtScan,
        hu: &[f32],
    ) -> Result<
        (
            crate::registration::nlocalizer::SliceToFrame,
            Vec<crate::registration::nlocalizer::NDots>,
        ),
        String,
    > {
        let n = scan.size_px;
        let s = scan.pixel_mm;
        let dots = find_dots(hu, n, self.threshold_hu, self.min_pixels);
        let want = 3 * self.localizers.len();
        if dots.len() < want {
            return Err(format!(
                "{} dots above {} HU, {want} rods",
                dots.len(),
                self.threshold_hu
            ));
        }
        // The prior: the rods' box in the frame is the dots' box in the slice.
        let mut lo = Vector2::repeat(f64::INFINITY);
        for d in &dots {
            lo = lo.inf(&d.centre);
        }
        let mut frame_lo = Vector2::repeat(f64::INFINITY);
        for l in &self.localizers {
            frame_lo = frame_lo.inf(&l.rod1).inf(&l.rod3);
        }
        let px = |x: Vector2<f64>| lo + (x - frame_lo) / s;
        let faces: Vec<(Vector2<f64>, Vector2<f64>)> = self
            .localizers
            .iter()
            .map(|l| (px(l.rod1), px(l.rod3)))
            .collect();
        let grouped = group_dots(&dots, &faces, self.max_off_mm / s)
            .ok_or_else(|| "the dots do not group into the frame's N's".to_string())?;
        let map = register_slice(&self.localizers, &grouped, (s, s), self.tolerance_mm)
            .map_err(|e| e.to_string())?;
        if !map.consistent {
            return Err(format!(
                "a parallel-rod dot is {:.2} mm from its rod (at most {} mm)",
                map.rod_residual_mm, self.tolerance_mm
            ));
        }
        Ok((map, grouped))
    }

    /// Registers a scan: `frame_from_image` (m) and the state's figures, or why not.
    pub fn register(
        &self,
        scan: &CtScan,
        st: &mut FrameRegistrationState,
    ) -> Result<Isometry3<f64>, String> {
        let mut frame_pts = Vec::new();
        let mut image_pts = Vec::new();
        let mut why = Vec::new();
        for (k, (z, hu)) in scan.slices.iter().enumerate() {
            match self.slice(scan, hu) {
                Ok((map, dots)) => {
                    st.slices_used += 1;
                    st.rod_residual_max_mm = st.rod_residual_max_mm.max(map.rod_residual_mm);
                    for (f, d) in map.diagonal_points.iter().zip(&dots) {
                        frame_pts.push(Point3::from(*f));
                        image_pts.push(image_point(
                            scan.size_px,
                            scan.pixel_mm,
                            d.diagonal.x,
                            d.diagonal.y,
                            *z,
                        ));
                    }
                }
                Err(e) => {
                    st.slices_refused += 1;
                    why.push(format!("slice {k}: {e}"));
                }
            }
        }
        if st.slices_used == 0 {
            return Err(format!(
                "no slice registers to the frame ({})",
                why.join("; ")
            ));
        }
        let fit = crate::registration::rigid::kabsch(&frame_pts, &image_pts)
            .map_err(|e| format!("the slices' maps give no rigid image frame: {e}"))?;
        st.fre_mm = fit.fre;
        st.fiducials_mm = frame_pts;
        let mm = fit.isometry();
        Ok(Isometry3::from_parts(
            nalgebra::Translation3::from(mm.translation.vector * 1e-3),
            mm.rotation,
        ))
    }
}

impl Corrector for FrameRegistration {
    type State = FrameRegistrationState;

    fn correct(
        &self,
        task: TaskId,
        st: &mut FrameRegistrationState,
        inbox: &Inbox<'_>,
        _now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        if st.measured_at.is_some() {
            return;
        }
        // Until the scan is registered there is no plan in the room.
        correction.awaiting = true;
        let Some(reading) = inbox.reading(self.imager) else {
            return;
        };
        let Reading::CtScan(scan) = &reading.value else {
            return;
        };
        st.measured_at = Some(reading.measured_at);
        match self.register(scan, st) {
            Ok(frame_from_image) => {
                st.frame_from_image = Some(frame_from_image);
                correction.world_from_plan = self.world_from_frame * frame_from_image;
                correction.revision += 1;
                correction.awaiting = false;
                events.push(RunEvent::FrameRegistered {
                    task,
                    sensor: self.imager,
                    slices: st.slices_used,
                    refused: st.slices_refused,
                    fre_m: st.fre_mm * 1e-3,
                });
            }
            Err(why) => {
                // No registration, no plan: the device holds for good.
                correction.awaiting = false;
                correction.halted = true;
                events.push(RunEvent::RegistrationFailed { task, why });
            }
        }
    }
}
