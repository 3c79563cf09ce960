//! The pixel images an x-ray imager takes of the patient (spec registration.md §2.3, book
//! §5.1): at the exposure's time the patient's CT phantom (its structures as solids of their
//! tissue, breathing and shifts included, [`PatientModel::ct_parts`]) is projected exactly
//! onto each detector ([`PartsPhantom`]), then the detector's quantum noise and blur are
//! added. Images are attenuation `L = −ln(I/I0)`: bone and metal bright. The room's
//! radiopaque bodies (a bone with a CT, a frame's rods, an instrument) are imaged with the
//! patient, where they are at the exposure.

use rand::Rng;

use crate::ids::BodyId;
use crate::imaging::analytic::PartsPhantom;
use crate::imaging::drr::Projection;
use crate::imaging::exposure::{blur, photon_noise};
use crate::imaging::image::Image;
use crate::imaging::phantom::Part;
use crate::room::view::RoomView;
use crate::sources::patient::PatientModel;

/// A body of the room that x-rays see: its solids in its frame (mm).
#[derive(Clone, Debug, PartialEq)]
pub struct RadiopaqueBody {
    /// The body.
    pub body: BodyId,
    /// Its solids ([`crate::room::body::BodyModel::xray_parts`]).
    pub parts: Vec<Part>,
}

/// What an imager sees at the view's tick: the patient's CT solids, then the radiopaque
/// bodies' where they are (world mm; later solids replace what they overlap).
pub fn room_parts(view: &RoomView<'_>, bodies: &[RadiopaqueBody]) -> Vec<Part> {
    let t = view.t_s();
    let mut parts = view.patient().map_or_else(Vec::new, |p| p.ct_parts(t));
    for b in bodies {
        let pose = view.body_pose(b.body);
        let world_from_body_mm = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(pose.translation.vector * 1e3),
            pose.rotation,
        );
        parts.extend(b.parts.iter().map(|p| Part {
            pose: world_from_body_mm * p.pose,
            ..*p
        }));
    }
    parts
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
    image_parts(&patient.ct_parts(t), projections, spec, noise, out);
}

/// Images `parts` (world mm) under each of `projections`, into `out` (cleared first). The
/// noise draws come from `noise`, one per pixel when there is noise, none otherwise. A
/// projection that cannot be rendered (the compiled scene prevents it) yields no image.
/// `noise` is the imager's image stream.
pub fn image_parts(
    parts: &[Part],
    projections: impl IntoIterator<Item = Projection>,
    spec: &ImageSpec,
    noise: &mut impl Rng,
    out: &mut Vec<XrayImage>,
) {
    out.clear();
    let phantom = PartsPhantom::new(parts, spec.mu_water_per_mm);
    for projection in projections {
        let Ok(mut attenuation) = phantom.render(&projection) else {
            continue;
        };
        if spec.photons_per_px > 0.0 {
            // Checked at compile time; a failure leaves the image noise-free.
            let _ = photon_noise(&mut attenuation, spec.photons_per_px, noise);
        }
        blur(&mut attenuation, spec.blur_px);
        out.push(XrayImage {
            projection,
            attenuation,
        });
    }
}
