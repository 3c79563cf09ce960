//! The pixel images an x-ray imager takes of the patient (spec registration.md §2.3, book
//! §5.1): at the exposure's time the patient's CT phantom (its structures as solids of their
//! tissue, breathing and shifts included, [`PatientModel::ct_parts`]) is projected exactly
//! onto each detector ([`PartsPhantom`]), then the detector's quantum noise and blur are
//! added. Images are attenuation `L = −ln(I/I0)`: bone and metal bright. The room's
//! radiopaque bodies (a bone with a CT, a frame's rods, an instrument) are imaged with the
//! patient, where they are at the exposure.

use rand::Rng;

use crate::imaging::analytic::PartsPhantom;
use crate::imaging::drr::Projection;
use crate::imaging::exposure::{blur, photon_noise};
use crate::room::tool::Carrier;
use std::sync::Arc;

use nalgebra::Isometry3;

use crate::imaging::drr::DrrVolume;
use crate::imaging::image::Image;
use crate::imaging::phantom::Part;
use crate::registration::drr_registration::projection_in_volume;
use crate::room::view::RoomView;
use crate::sources::patient::PatientModel;

/// A body of the room that x-rays see, or a robot's instrument: its solids in its frame
/// (mm), or its CT volume.
#[derive(Clone, Debug)]
pub struct RadiopaqueBody {
    /// What carries it: a body, or a robot's flange (an instrument).
    pub carrier: Carrier,
    /// Its solids ([`crate::room::body::BodyModel::xray_parts`],
    /// [`crate::room::robot::Instrument::xray_parts`]).
    pub parts: Vec<Part>,
    /// A user's CT as attenuation (per mm, the body frame in mm), rendered like a DRR.
    pub volume: Option<Arc<DrrVolume>>,
}

impl PartialEq for RadiopaqueBody {
    fn eq(&self, o: &Self) -> bool {
        self.carrier == o.carrier
            && self.parts == o.parts
            && match (&self.volume, &o.volume) {
                (Some(a), Some(b)) => Arc::ptr_eq(a, b),
                (None, None) => true,
                _ => false,
            }
    }
}

/// What an imager sees at the view's tick (world mm): the patient's CT solids, then the
/// radiopaque bodies' where they are (later solids replace what they overlap), and the CT
/// volumes of bodies that have one, each with `world_from_volume`.
pub struct RoomScene {
    /// The solids.
    pub parts: Vec<Part>,
    /// The volumes.
    pub volumes: Vec<(Isometry3<f64>, Arc<DrrVolume>)>,
}

impl RoomScene {
    /// Nothing to image.
    pub fn is_empty(&self) -> bool {
        self.parts.is_empty() && self.volumes.is_empty()
    }
}

/// The room as an imager sees it at the view's tick.
pub fn room_scene(view: &RoomView<'_>, bodies: &[RadiopaqueBody]) -> RoomScene {
    let t = view.t_s();
    let mut parts = view.patient().map_or_else(Vec::new, |p| p.ct_parts(t));
    let mut volumes = Vec::new();
    for b in bodies {
        let pose = match b.carrier {
            Carrier::Body(body) => view.body_pose(body),
            Carrier::Flange(robot) => view.world_from_flange(robot),
        };
        let world_from_body_mm = crate::math::isometry_mm(&pose);
        parts.extend(b.parts.iter().map(|p| Part {
            pose: world_from_body_mm * p.pose,
            ..*p
        }));
        // A bur's cut: the removed bone is air, painted over the bone.
        if let Carrier::Body(body) = b.carrier
            && let Some(bone) = view.bone(body)
            && bone.removed_count() > 0
        {
            for (c, h) in bone.removed_boxes() {
                parts.push(Part::new(
                    crate::imaging::phantom::Solid::Box(h),
                    world_from_body_mm * Isometry3::translation(c.x, c.y, c.z),
                    crate::imaging::attenuation::Tissue::Air,
                ));
            }
        }
        if let Some(v) = &b.volume {
            volumes.push((world_from_body_mm, v.clone()));
        }
    }
    RoomScene { parts, volumes }
}

/// How an imager's detector images (checked when the scene is compiled).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageSpec {
    /// Pixels along each side of the square detector.
    pub size_px: usize,
    /// I0 for Poisson noise; 0 is noise-free.
    pub photons_per_px: f64,
    /// Detector blur σ (px); 0 is none.
    pub blur_px: f64,
    /// μ of water (per mm).
    pub mu_water_per_mm: f64,
}

/// One view of an acquisition: the projection it was taken with (world mm, at the
/// exposure) and its attenuation image.
#[derive(Clone, Debug, PartialEq)]
pub struct XrayImage {
    /// Source, detector and pixels.
    pub projection: Projection,
    /// `L` per pixel (`img[row][col]`).
    pub attenuation: Image,
    /// A C-arm's calibration disk (spec §2.7): each cross's place on the disk and where
    /// it was detected in this image (detector mm about the principal point); empty
    /// without a disk.
    pub disk: Vec<(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)>,
}

/// Images the patient at `t` under each of `projections`, into `out` (cleared first): see
/// [`image_parts`].
pub fn image_patient(
    patient: &PatientModel,
    t: f64,
    projections: impl IntoIterator<Item = Projection>,
    spec: &ImageSpec,
    noise: &mut impl Rng,
    out: &mut Vec<XrayImage>,
) {
    let scene = RoomScene {
        parts: patient.ct_parts(t),
        volumes: Vec::new(),
    };
    image_scene(&scene, projections, spec, noise, out);
}

/// Images `scene` (world mm) under each of `projections`, into `out` (cleared first): the
/// solids' exact line integrals plus each volume's (Siddon through its voxels). The noise
/// draws come from `noise`, one per pixel when there is noise, none otherwise. A projection
/// that cannot be rendered (the compiled scene prevents it) yields no image. `noise` is the
/// imager's image stream.
pub fn image_scene(
    scene: &RoomScene,
    projections: impl IntoIterator<Item = Projection>,
    spec: &ImageSpec,
    noise: &mut impl Rng,
    out: &mut Vec<XrayImage>,
) {
    out.clear();
    let phantom = PartsPhantom::new(&scene.parts, spec.mu_water_per_mm);
    'views: for projection in projections {
        let Ok(mut attenuation) = phantom.render(&projection) else {
            continue;
        };
        for (world_from_volume, volume) in &scene.volumes {
            let seen = projection_in_volume(&projection, world_from_volume);
            let Ok(drr) = volume.render(&seen) else {
                continue 'views;
            };
            for (a, d) in attenuation.data.iter_mut().zip(&drr.data) {
                *a += *d;
            }
        }
        if spec.photons_per_px > 0.0 {
            // Checked at compile time; a failure leaves the image noise-free.
            let _ = photon_noise(&mut attenuation, spec.photons_per_px, noise);
        }
        blur(&mut attenuation, spec.blur_px);
        out.push(XrayImage {
            projection,
            attenuation,
            disk: Vec::new(),
        });
    }
}
