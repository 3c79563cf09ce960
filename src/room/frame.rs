//! A stereotaxic frame on a body (book §1.1.3, Fig. 1.13–1.14; spec registration.md §9.2):
//! the frame is screwed to the skull, so it moves with the head; its localizer box carries
//! the three N-shaped rod sets that every axial CT slice cuts in nine dots, and its base is
//! clamped to the couch at the pose the body starts in. Frame coordinates: origin at the
//! frame base's centroid, z along the rods (mm in the localizer's geometry, m in the room).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::imaging::attenuation::Tissue;
use crate::imaging::phantom::{Part, Solid};
use crate::registration::nlocalizer::NLocalizer;

/// A stereotaxic frame fixed to a body.
#[derive(Clone, Debug, PartialEq)]
pub struct StereotaxicFrameModel {
    /// `body_from_frame` (m).
    pub body_from_frame: Isometry3<f64>,
    /// The localizer's N's (frame mm).
    pub localizers: Vec<NLocalizer>,
    /// The rods' radius (mm).
    pub rod_radius_mm: f64,
    /// The frame-contact sensor's rate (Hz).
    pub contact_rate_hz: f64,
    /// Its noise σ per axis at each clamp (m).
    pub contact_noise_m: f64,
}

impl StereotaxicFrameModel {
    /// The nine rods as metal cylinders in the body's frame (mm): per N the two parallel
    /// rods along z over `[z0, z0 + L]` and the diagonal from rod 1's bottom to rod 3's top.
    pub fn rod_parts(&self) -> Vec<Part> {
        let body_from_frame_mm = crate::math::isometry_mm(&self.body_from_frame);
        let r = self.rod_radius_mm;
        let mut out = Vec::with_capacity(3 * self.localizers.len());
        for n in &self.localizers {
            let bottom = |x: nalgebra::Vector2<f64>| Vector3::new(x.x, x.y, n.z0);
            let top = |x: nalgebra::Vector2<f64>| Vector3::new(x.x, x.y, n.z0 + n.length);
            for (a, b) in [
                (bottom(n.rod1), top(n.rod1)),
                (bottom(n.rod1), top(n.rod3)),
                (bottom(n.rod3), top(n.rod3)),
            ] {
                let axis = b - a;
                let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
                    .unwrap_or_else(UnitQuaternion::identity);
                let pose = Isometry3::from_parts(Translation3::from((a + b) / 2.0), rotation);
                out.push(Part::new(
                    Solid::Cylinder {
                        radius: r,
                        half_length: axis.norm() / 2.0,
                    },
                    body_from_frame_mm * pose,
                    Tissue::Metal,
                ));
            }
        }
        out
    }

    /// Where the frame base is clamped to the couch (frame m): the bottoms of its parallel
    /// rods, which the frame-contact sensor watches ([`clamp_displacements`]).
    pub fn clamp_points_m(&self) -> Vec<Vector3<f64>> {
        self.localizers
            .iter()
            .flat_map(|n| [n.rod1, n.rod3])
            .map(|x| Vector3::new(x.x, x.y, 0.0) * 1e-3)
            .collect()
    }
}

/// How far each clamp point (`points_m`, frame m) has moved (world m) from where it was
/// clamped (`world_from_clamped`) to where the frame is now (`world_from_frame`): what the
/// frame-contact sensor measures and the probes compare it with.
pub fn clamp_displacements<'a>(
    points_m: &'a [Vector3<f64>],
    world_from_clamped: &'a Isometry3<f64>,
    world_from_frame: &'a Isometry3<f64>,
) -> impl Iterator<Item = Vector3<f64>> + 'a {
    points_m.iter().map(move |p| {
        let at = nalgebra::Point3::from(*p);
        world_from_frame * at - world_from_clamped * at
    })
}
