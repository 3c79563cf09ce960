//! The pixel images an x-ray imager takes of the patient (spec registration.md §2.3, book
//! §5.1): at the exposure's time the patient's CT phantom (its structures as solids of their
//! tissue, breathing and shifts included, [`PatientModel::ct_parts`]) is projected exactly
//! onto each detector ([`PartsPhantom`]), then the detector's quantum noise and blur are
//! added. Images are attenuation `L = −ln(I/I0)`: bone and metal bright.

use rand::Rng;

use crate::imaging::analytic::PartsPhantom;
use crate::imaging::drr::Projection;
use crate::imaging::exposure::{blur, photon_noise};
use crate::imaging::image::Image;
use crate::sources::patient::PatientModel;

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

/// Images the patient at `t` under each of `projections`, into `out` (cleared first). The
/// noise draws come from `noise`, one per pixel when there is noise, none otherwise. A
/// projection that cannot be rendered (the compiled scene prevents it) yields no image.
/// `noise` is the imager's image stream.
pub fn image_patient(
    patient: &PatientModel,
    t: f64,
    projections: impl IntoIterator<Item = Projection>,
    spec: &ImageSpec,
    noise: &mut impl Rng,
    out: &mut Vec<XrayImage>,
) {
    out.clear();
    let phantom = PartsPhantom::new(&patient.ct_parts(t), spec.mu_water_per_mm);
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
