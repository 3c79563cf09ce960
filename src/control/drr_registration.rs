//! `correctors = ["drr_registration"]`: control mode 2 without fiducials (book §5.1, the
//! frameless radiosurgery set-up of §10.6; control spec §4.4; spec registration.md §2.4).
//! Each stereo x-ray acquisition's two live images are registered to the patient's CT: first
//! against the library of DRRs rendered before the run's first tick (the run's offline
//! preparation, timed in the report's `performance.prepare_s`; kept per process, and
//! `medrob validate` renders nothing) for rotations about the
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
//! With a C-arm and a tracked reference base instead (radiologic navigation, book §1.1.2),
//! the corrector collects `shots` single images, each with the base's pose in the tracker
//! reading nearest its exposure, so that every view is known in the base's frame however
//! the bone moved between the shots. The view itself comes from the C-arm's tracked marker
//! in that same reading and the marker's calibration (`reference ← marker ← S5`), or,
//! without a marker, from where the C-arm's kinematics put the beam. It then registers the
//! CT to all of them at once in the base's frame, refining from where the plan assumes the
//! CT (no library: the C-arm's views are wherever it was), and anchors the plan on the base
//! (`reference_from_plan`) for a `follow_reference` corrector to carry.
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
use crate::imaging::drr::{DrrVolume, Projection};
use crate::imaging::image::Image;
use crate::math::isometry_mm as mm;
use crate::registration::drr_registration::{
    DrrLibrary, match_library, projection_in_volume, projection_moved, refine,
};
use crate::sensors::Reading;
use crate::sensors::xray_image::XrayImage;

use super::contract::{Anchor, Corrector, Inbox, PlanCorrection, TaskTime};

/// How far from a shot's exposure the base's pose may have been measured (s).
pub const MAX_REFERENCE_SKEW_S: f64 = 0.1;
/// Base poses remembered, to find the one nearest each shot.
const REFERENCE_HISTORY: usize = 64;

/// What a DRR registration renders before its first image.
#[derive(Clone, Debug, PartialEq)]
pub struct DrrInputs {
    /// The CT's phantom (its name), solids (mm), scanned box (mm) and voxel size (mm).
    pub phantom: String,
    /// See `phantom`.
    pub parts: Vec<crate::imaging::phantom::Part>,
    /// See `phantom`.
    pub extent_mm: [f64; 3],
    /// See `phantom`.
    pub spacing_mm: f64,
    /// A user's CT (HU, the body frame in mm), used instead of voxelising `parts`.
    pub volume: Option<Arc<crate::imaging::volume::Volume<f32>>>,
    /// A stereo imager's views (world mm); none for a C-arm (no library).
    pub views: Vec<Projection>,
    /// The planned CT pose (world mm).
    pub planned_mm: Isometry3<f64>,
    /// The library's centre of rotation, the target (the CT frame, mm).
    pub target_mm: Point3<f64>,
    /// The library's range and step (deg).
    pub range_deg: f64,
    /// See `range_deg`.
    pub step_deg: f64,
}

type Rendered = (Option<Arc<DrrLibrary>>, Arc<DrrVolume>);

/// The CT's attenuation volume and the DRR library, rendered once when first asked for
/// (before a run's first tick; by the corrector's first tick when a driver did not prepare
/// it) and kept per process by their inputs' exact bits, so
/// that a sweep or a fuzz loop over one scene renders them once.
#[derive(Debug)]
pub struct DrrPrepared {
    /// What is rendered.
    pub inputs: DrrInputs,
    cell: std::sync::OnceLock<Result<Rendered, String>>,
}

/// Preparations kept per process (each tens of megabytes).
const CACHED_PREPARATIONS: usize = 4;

impl DrrPrepared {
    /// Nothing rendered yet.
    pub fn new(inputs: DrrInputs) -> Self {
        Self {
            inputs,
            cell: std::sync::OnceLock::new(),
        }
    }

    /// The library (None for a C-arm) and the CT's volume, rendered on the first call.
    pub fn get(&self) -> Result<(Option<&DrrLibrary>, &DrrVolume), &str> {
        match self.cell.get_or_init(|| render(&self.inputs)) {
            Ok((library, volume)) => Ok((library.as_deref(), volume)),
            Err(e) => Err(e),
        }
    }
}

/// Renders (or finds in the process's cache) the volume and library of `inputs`.
fn render(inputs: &DrrInputs) -> Result<Rendered, String> {
    use crate::imaging::attenuation::{MU_WATER_PER_MM, attenuation, ct_of_labels};
    use crate::imaging::phantom::{grid_about_origin, voxelise};
    type Cache = std::sync::Mutex<Vec<(DrrInputs, Rendered)>>;
    static CACHE: std::sync::LazyLock<Cache> = std::sync::LazyLock::new(Default::default);
    if let Ok(cache) = CACHE.lock()
        && let Some((_, r)) = cache.iter().find(|(k, _)| k == inputs)
    {
        return Ok(r.clone());
    }
    let mu = match &inputs.volume {
        Some(hu) => attenuation(hu, MU_WATER_PER_MM),
        None => {
            let grid =
                grid_about_origin(nalgebra::Vector3::from(inputs.extent_mm), inputs.spacing_mm)
                    .map_err(|e| e.to_string())?;
            attenuation(
                &ct_of_labels(&voxelise(&inputs.parts, grid)),
                MU_WATER_PER_MM,
            )
        }
    };
    let volume = Arc::new(DrrVolume::new(mu));
    let library = if inputs.views.is_empty() {
        None
    } else {
        let centre = inputs.planned_mm * inputs.target_mm;
        Some(Arc::new(DrrLibrary::build(
            &volume,
            &inputs.views,
            centre,
            inputs.planned_mm,
            inputs.range_deg,
            inputs.step_deg,
        )?))
    };
    let rendered = (library, volume);
    if let Ok(mut cache) = CACHE.lock() {
        if cache.len() >= CACHED_PREPARATIONS {
            cache.remove(0);
        }
        cache.push((inputs.clone(), rendered.clone()));
    }
    Ok(rendered)
}

/// The marker on a C-arm's detector that places its shots (book §1.1.2).
#[derive(Clone, Debug, PartialEq)]
pub struct CArmMarker {
    /// Its index among the tracker's tools.
    pub tool: usize,
    /// The detector in the marker's frame (its calibration `^Marker T_S0`, spec §2.5), its
    /// pixels and the nominal focal length.
    pub detector: crate::sensors::carm::CArmDetector,
    /// The `carm_focal` calibration whose focal length places the sources, and the last
    /// exposure tick of its window (shots until then are its, not the registration's);
    /// None: the nominal focal length.
    pub focal: Option<(crate::ids::StageId, Tick)>,
}

/// A C-arm registration on a tracked reference base.
#[derive(Clone, Debug, PartialEq)]
pub struct DrrAnchor {
    /// The tracker that sees the base.
    pub tracker: SensorId,
    /// The base: its index among the tracker's tools.
    pub reference: usize,
    /// The C-arm's tracked marker; None places each view by the C-arm's kinematics.
    pub carm_marker: Option<CArmMarker>,
    /// The room's calibration of the tracker.
    pub world_from_tracker: Isometry3<f64>,
    /// Shots registered together.
    pub shots: usize,
    /// The skew allowed between a shot and the base's pose (ticks).
    pub max_skew_ticks: Tick,
}

/// Parameters of a DRR registration.
#[derive(Clone, Debug)]
pub struct DrrRegistration {
    /// The x-ray imager read (a stereo pair, or a C-arm with `anchor`).
    pub imager: SensorId,
    /// The CT's attenuation volume and, for a stereo imager, the library of its DRRs under
    /// the imager's views (world mm) about the planned pose.
    pub prepared: Arc<DrrPrepared>,
    /// Registers C-arm shots on a tracked reference base.
    pub anchor: Option<DrrAnchor>,
    /// In-plane shifts searched per library entry (± px).
    pub search_px: i64,
    /// DRRs the refinement may render per registration (0: the library's answer).
    pub refine_renders: usize,
    /// A registration whose DRRs match the images less (normalised cross-correlation) is
    /// refused: the search ended in a wrong pose.
    pub min_similarity: f64,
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
    /// Correct a C-arm shot's distortion from its calibration disk before registering
    /// (spec §2.7): a cubic polynomial fitted from the disk's crosses to where they were
    /// detected, the image resampled through it.
    pub undistort: bool,
}

/// Two registrations are the same if they share their preparation (made once per scene)
/// and every parameter.
impl PartialEq for DrrRegistration {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.prepared, &o.prepared)
            && self.anchor == o.anchor
            && self.imager == o.imager
            && self.search_px == o.search_px
            && self.refine_renders == o.refine_renders
            && self.min_similarity == o.min_similarity
            && self.threshold_m == o.threshold_m
            && self.threshold_rad == o.threshold_rad
            && self.stop_m == o.stop_m
            && self.pause_ticks == o.pause_ticks
            && self.pause_s == o.pause_s
            && self.world_from_image_planned == o.world_from_image_planned
            && self.centre == o.centre
            && self.on == o.on
            && self.targets == o.targets
            && self.undistort == o.undistort
    }
}

/// One registration of an acquisition.
#[derive(Clone, Debug, PartialEq)]
pub struct DrrResult {
    /// The exposure's tick.
    pub measured_at: Tick,
    /// The CT's measured pose, `T_meas,k` (m).
    pub world_from_image: Isometry3<f64>,
    /// The library entry's rotation (deg, about the isocentre); zero without a library.
    pub library_angles_deg: [f64; 3],
    /// DRRs rendered by the refinement.
    pub renders: usize,
    /// How alike the live images and the DRRs at the answer are: the least normalised
    /// cross-correlation over the views (1 is identical).
    pub similarity: f64,
    /// The views registered, in the room as they were at `measured_at` (world mm): the DRRs
    /// of the CT at `world_from_image` under them are what matched the live images.
    pub views: Vec<Projection>,
    /// For a C-arm on a base: the CT in the base's frame (m).
    pub reference_from_image: Option<Isometry3<f64>>,
}

/// Where a C-arm shot was taken from, in the base's frame at its exposure.
#[derive(Clone, Debug, PartialEq)]
pub enum ShotView {
    /// Its projection as the C-arm's kinematics placed it (mm).
    Placed(Projection),
    /// The C-arm's marker, `reference_from_marker` (mm): the projection follows once the
    /// focal length is known.
    Marker(Isometry3<f64>),
}

/// A C-arm shot waiting for the others: its image, where it was taken from and the base's
/// pose at its exposure.
#[derive(Clone, Debug, PartialEq)]
pub struct Shot {
    /// The image.
    pub image: XrayImage,
    /// Where it was taken from.
    pub view: ShotView,
    /// The exposure's tick.
    pub measured_at: Tick,
    /// `world_from_reference` at the exposure (m).
    pub world_from_reference: Isometry3<f64>,
}

/// A tracker reading's poses of the base and the C-arm's marker.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Seen {
    measured_at: Tick,
    tracker_from_reference: Isometry3<f64>,
    tracker_from_carm_marker: Option<Isometry3<f64>>,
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
    /// C-arm shots collected.
    pub shots: Vec<Shot>,
    /// The base's (and the C-arm marker's) recent poses.
    references: std::collections::VecDeque<Seen>,
    /// The base's reading last looked at.
    reference_measured_at: Option<Tick>,
    /// The anchored registration being computed: the plan in the base's frame.
    pending_anchor: Option<Isometry3<f64>>,
    /// The CT's DRRs were asked for (at the first tick).
    prepared: bool,
    /// Registrations refused for matching their images too little.
    pub refused: u32,
}

/// The normalised cross-correlation of two images of one size (0 when either is flat).
fn ncc(a: &Image, b: &Image) -> f64 {
    let n = a.data.len().min(b.data.len());
    if n == 0 {
        return 0.0;
    }
    let mean = |d: &[f32]| d[..n].iter().map(|&v| v as f64).sum::<f64>() / n as f64;
    let (ma, mb) = (mean(&a.data), mean(&b.data));
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.data[..n].iter().zip(&b.data[..n]) {
        let (x, y) = (x as f64 - ma, y as f64 - mb);
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    let r = ab / (aa * bb).sqrt();
    if r.is_finite() { r } else { 0.0 }
}

/// The least NCC over the views of `live` and the DRRs of `ct` at `world_from_ct_mm`.
fn similarity(
    ct: &DrrVolume,
    views: &[Projection],
    live: &[Image],
    world_from_ct_mm: &Isometry3<f64>,
) -> f64 {
    match crate::registration::drr_registration::render_views(ct, views, world_from_ct_mm) {
        Ok(drrs) => drrs
            .iter()
            .zip(live)
            .map(|(d, l)| ncc(l, d))
            .fold(f64::INFINITY, f64::min),
        Err(_) => 0.0,
    }
}

/// `T` in metres, if finite.
fn metres(t: &Isometry3<f64>) -> Option<Isometry3<f64>> {
    let t = Isometry3::from_parts(Translation3::from(t.translation.vector * 1e-3), t.rotation);
    let finite = t.translation.vector.iter().all(|v| v.is_finite())
        && t.rotation.coords.iter().all(|v| v.is_finite());
    finite.then_some(t)
}

impl DrrRegistration {
    /// `T_meas` from a stereo acquisition's images, or why there is none.
    fn register(&self, images: &[XrayImage]) -> Result<DrrResult, CorrectionSkip> {
        let (library, ct) = self
            .prepared
            .get()
            .map_err(|_| CorrectionSkip::NoDrrMatch)?;
        let library = library.ok_or(CorrectionSkip::NoDrrMatch)?;
        if images.len() != library.views.len() {
            return Err(CorrectionSkip::NoImages);
        }
        let live: Vec<Image> = images.iter().map(|x| x.attenuation.clone()).collect();
        let m = match_library(library, &live, self.search_px).ok_or(CorrectionSkip::NoDrrMatch)?;
        let views: Vec<Projection> = images.iter().map(|x| x.projection.clone()).collect();
        let (world_from_ct_mm, renders) = if self.refine_renders > 0 {
            refine(
                ct,
                &views,
                &live,
                &library.centre,
                &m.world_from_ct,
                self.refine_renders,
            )
            .map_err(|_| CorrectionSkip::NoDrrMatch)?
        } else {
            (m.world_from_ct, 0)
        };
        Ok(DrrResult {
            measured_at: 0,
            world_from_image: metres(&world_from_ct_mm).ok_or(CorrectionSkip::NoDrrMatch)?,
            library_angles_deg: m.angles_deg,
            renders,
            similarity: similarity(ct, &views, &live, &world_from_ct_mm),
            views,
            reference_from_image: None,
        })
    }

    /// The CT in the base's frame from the C-arm shots, refined from where the plan
    /// assumes it (`world_from_plan`) relative to the base at the last shot.
    fn register_shots(
        &self,
        shots: &[Shot],
        focal_mm: f64,
        correction: &PlanCorrection,
    ) -> Result<DrrResult, CorrectionSkip> {
        let last = shots.last().ok_or(CorrectionSkip::NoImages)?;
        let live: Vec<Image> = shots.iter().map(|s| s.image.attenuation.clone()).collect();
        let marker = self.anchor.as_ref().and_then(|a| a.carm_marker.as_ref());
        let views: Vec<Projection> = shots
            .iter()
            .filter_map(|s| match (&s.view, marker) {
                (ShotView::Placed(p), _) => Some(p.clone()),
                (ShotView::Marker(reference_from_marker), Some(m)) => Some(projection_moved(
                    &m.detector.view_in_marker(focal_mm),
                    reference_from_marker,
                )),
                (ShotView::Marker(_), None) => None,
            })
            .collect();
        if views.len() != shots.len() {
            return Err(CorrectionSkip::NoImages);
        }
        let reference_from_world = last.world_from_reference.inverse();
        let guess =
            reference_from_world * correction.world_from_plan * self.world_from_image_planned;
        let guess_mm = mm(&guess);
        let centre = guess_mm * Point3::from(self.centre.coords * 1e3);
        let (_, ct) = self
            .prepared
            .get()
            .map_err(|_| CorrectionSkip::NoDrrMatch)?;
        let (reference_from_ct_mm, renders) = refine(
            ct,
            &views,
            &live,
            &centre,
            &guess_mm,
            self.refine_renders.max(1),
        )
        .map_err(|_| CorrectionSkip::NoDrrMatch)?;
        let reference_from_image =
            metres(&reference_from_ct_mm).ok_or(CorrectionSkip::NoDrrMatch)?;
        let to_world = mm(&last.world_from_reference);
        Ok(DrrResult {
            measured_at: last.measured_at,
            world_from_image: last.world_from_reference * reference_from_image,
            library_angles_deg: [0.0; 3],
            renders,
            similarity: similarity(ct, &views, &live, &reference_from_ct_mm),
            views: views
                .iter()
                .map(|v| projection_in_volume(v, &to_world.inverse()))
                .collect(),
            reference_from_image: Some(reference_from_image),
        })
    }

    /// Whether `r` is refused for matching its images too little (reported, and counted).
    fn refuse(
        &self,
        task: TaskId,
        r: &DrrResult,
        st: &mut DrrRegistrationState,
        events: &mut Vec<RunEvent>,
    ) -> bool {
        if r.similarity >= self.min_similarity {
            return false;
        }
        st.refused += 1;
        events.push(RunEvent::RegistrationFailed {
            task,
            why: format!(
                "the DRRs at the registered pose match the images at NCC {:.3}, below {:.3}: the search ended in a wrong pose, the plan is not moved",
                r.similarity, self.min_similarity
            ),
        });
        true
    }

    /// Remembers the base's pose in a new tracker reading.
    fn watch_reference(&self, a: &DrrAnchor, st: &mut DrrRegistrationState, inbox: &Inbox<'_>) {
        let Some(reading) = inbox.reading(a.tracker) else {
            return;
        };
        if st.reference_measured_at == Some(reading.measured_at) {
            return;
        }
        st.reference_measured_at = Some(reading.measured_at);
        if let Reading::Tracked(frame) = &reading.value
            && let Some(base) = frame.tools.get(a.reference).and_then(Option::as_ref)
        {
            if st.references.len() == REFERENCE_HISTORY {
                st.references.pop_front();
            }
            let carm_marker = a.carm_marker.as_ref().and_then(|m| {
                frame
                    .tools
                    .get(m.tool)
                    .and_then(Option::as_ref)
                    .map(|t| t.tracker_from_tool)
            });
            st.references.push_back(Seen {
                measured_at: reading.measured_at,
                tracker_from_reference: base.tracker_from_tool,
                tracker_from_carm_marker: carm_marker,
            });
        }
    }

    /// A C-arm reading: its shot kept with the base's pose nearest its exposure; once there
    /// are enough, the registration, its pause begun.
    #[allow(clippy::too_many_arguments)]
    fn take_shot(
        &self,
        task: TaskId,
        a: &DrrAnchor,
        st: &mut DrrRegistrationState,
        (images, measured_at): (&[XrayImage], Tick),
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        if st.registered || st.pending_anchor.is_some() || st.shots.len() >= a.shots {
            return;
        }
        if let Some(m) = &a.carm_marker
            && let Some((_, until)) = m.focal
            && measured_at <= until
        {
            // A shot of the focal-length calibration.
            return;
        }
        let skip = |why| RunEvent::CorrectionSkipped {
            task,
            sensor: self.imager,
            why,
        };
        let [image] = images else {
            events.push(skip(CorrectionSkip::NoImages));
            return;
        };
        let Some((tracker_from_reference, reference_from_marker)) =
            around_exposure(&st.references, measured_at, a)
        else {
            events.push(skip(CorrectionSkip::NoReference));
            return;
        };
        let world_from_reference = a.world_from_tracker * tracker_from_reference;
        let view = match (&a.carm_marker, reference_from_marker) {
            (Some(_), Some(reference_from_marker)) => ShotView::Marker(mm(&reference_from_marker)),
            // Where the C-arm's kinematics put the beam, in the base's frame.
            _ => ShotView::Placed(projection_in_volume(
                &image.projection,
                &mm(&world_from_reference),
            )),
        };
        let mut image = image.clone();
        if self.undistort {
            crate::sensors::carm::undistort(&mut image);
        }
        st.shots.push(Shot {
            image,
            view,
            measured_at,
            world_from_reference,
        });
        self.register_when_ready(task, a, st, inbox, now, correction, events);
    }

    /// Once every shot is in (and the focal length, when a calibration gives it), the
    /// registration, its pause begun.
    #[allow(clippy::too_many_arguments)]
    fn register_when_ready(
        &self,
        task: TaskId,
        a: &DrrAnchor,
        st: &mut DrrRegistrationState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        if st.registered || st.pending_anchor.is_some() || st.shots.len() < a.shots {
            return;
        }
        let skip = |why| RunEvent::CorrectionSkipped {
            task,
            sensor: self.imager,
            why,
        };
        let focal_mm = match &a.carm_marker {
            Some(m) => match m.focal {
                Some((stage, _)) => match inbox.stage(stage).and_then(|s| s.focal_mm()) {
                    Some(f) => f,
                    // The calibration has not solved yet: the shots wait for it.
                    None => return,
                },
                None => m.detector.nominal_focal_mm,
            },
            None => f64::NAN,
        };
        match self.register_shots(&st.shots, focal_mm, correction) {
            Ok(r) => {
                if self.refuse(task, &r, st, events) {
                    st.shots.clear();
                    return;
                }
                let Some(reference_from_image) = r.reference_from_image else {
                    return;
                };
                let reference_from_plan =
                    reference_from_image * self.world_from_image_planned.inverse();
                let measured = r.world_from_image * self.world_from_image_planned.inverse();
                let assumed =
                    correction.world_from_plan * (self.world_from_image_planned * self.centre);
                events.push(RunEvent::ImagesRegistered {
                    task,
                    sensor: self.imager,
                    deviation_m: (measured * correction.world_from_plan.inverse() * assumed
                        - assumed)
                        .norm(),
                    renders: r.renders,
                    pause_s: self.pause_s,
                });
                st.results.push(r);
                st.paused_ticks += self.pause_ticks;
                st.pending = Some((now.tick + self.pause_ticks, measured));
                st.pending_anchor = Some(reference_from_plan);
                correction.awaiting = true;
            }
            Err(why) => {
                // Shots that do not register are dropped; later ones may.
                st.shots.clear();
                events.push(skip(why));
            }
        }
    }

    /// Control spec §4.4 steps 2–4 on the plan measured ([`super::image_guided::follow_or_halt`]).
    fn decide(
        &self,
        task: TaskId,
        measured: &Isometry3<f64>,
        correction: &mut PlanCorrection,
        events: &mut Vec<RunEvent>,
    ) {
        super::image_guided::follow_or_halt(
            task,
            self.imager,
            measured,
            &(self.world_from_image_planned * self.centre),
            (self.threshold_m, self.threshold_rad, self.stop_m),
            correction,
            events,
        );
    }
}

/// The base's pose (tracker frame) and the C-arm marker's in the base's frame at an
/// exposure: each the mean of the readings around it that saw them (the marker too, when
/// there is one; [`crate::math::mean_pose_around`]), so that the tracker's noise averages
/// out while the C-arm holds for the shot. None when no reading is near enough.
fn around_exposure(
    seen: &std::collections::VecDeque<Seen>,
    exposure: Tick,
    a: &DrrAnchor,
) -> Option<(Isometry3<f64>, Option<Isometry3<f64>>)> {
    let usable = seen
        .iter()
        .filter(|s| a.carm_marker.is_none() || s.tracker_from_carm_marker.is_some());
    let base = crate::math::mean_pose_around(
        usable
            .clone()
            .map(|s| (s.measured_at, s.tracker_from_reference)),
        exposure,
        a.max_skew_ticks,
    )?;
    let marker = crate::math::mean_pose_around(
        usable.filter_map(|s| {
            s.tracker_from_carm_marker
                .map(|m| (s.measured_at, s.tracker_from_reference.inverse() * m))
        }),
        exposure,
        a.max_skew_ticks,
    );
    Some((base, marker))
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
        if !st.prepared {
            st.prepared = true;
            if let Err(why) = self.prepared.get() {
                events.push(RunEvent::RegistrationFailed {
                    task,
                    why: format!("the CT's DRRs cannot be rendered: {why}"),
                });
            }
        }
        if let Some((due, measured)) = st.pending {
            if now.tick < due {
                correction.awaiting = true;
                return;
            }
            st.pending = None;
            match (st.pending_anchor.take(), &self.anchor) {
                (Some(reference_from_plan), Some(a)) => {
                    let delta = measured * correction.world_from_plan.inverse();
                    correction.world_from_plan = measured;
                    correction.revision += 1;
                    correction.anchor = Some(Anchor {
                        tracker: a.tracker,
                        reference: a.reference,
                        world_from_tracker: a.world_from_tracker,
                        reference_from_plan,
                    });
                    events.push(RunEvent::PlanCorrected {
                        task,
                        translation_m: delta.translation.vector.norm(),
                        rotation_rad: delta.rotation.angle(),
                    });
                }
                _ => self.decide(task, &measured, correction, events),
            }
            st.registered = true;
        }
        correction.awaiting = !st.registered;
        if let Some(a) = &self.anchor {
            self.watch_reference(a, st, inbox);
            self.register_when_ready(task, a, st, inbox, now, correction, events);
        }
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
        if let Some(a) = &self.anchor {
            let measured_at = stamped.measured_at;
            return self.take_shot(
                task,
                a,
                st,
                (&shot.images, measured_at),
                inbox,
                now,
                correction,
                events,
            );
        }
        match self.register(&shot.images) {
            Ok(mut r) => {
                r.measured_at = stamped.measured_at;
                if self.refuse(task, &r, st, events) {
                    return;
                }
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
