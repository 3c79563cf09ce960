//! The CT phantom of the room's patient (spec registration.md §2.2, the thorax for 4-D): the
//! anatomy's body structures at time t as solids of their tissue, in world millimetres, so
//! the CT matches the bodies the robots meet and breathes with them (one volume per phase
//! of a 4D CT). Skin is soft tissue, organs lung, bone a cortical shell (2 mm) over
//! cancellous bone, the target tumour, fiducials metal spheres of 1 mm; the couch is left
//! out (it is not the patient's).

use nalgebra::{Isometry3, Point3, Vector3};

use crate::imaging::attenuation::Tissue;
use crate::imaging::phantom::{Part, Solid, voxelise};
use crate::imaging::volume::{Volume, VolumeError};
use crate::sim::shape::Shape;

use super::patient::{PatientModel, Role};

/// The cortical shell of a bone (mm).
const CORTEX_MM: f64 = 2.0;
/// The radius of a fiducial in the CT (mm).
pub const FIDUCIAL_MM: f64 = 1.0;

/// A body shape (m) as a CT solid (mm), shrunk by `shrink_mm` (None when nothing is left).
pub fn solid_of(shape: &Shape, shrink_mm: f64) -> Option<Solid> {
    let mm = |m: f64| m * 1e3 - shrink_mm;
    let s = match *shape {
        Shape::Box { half_extents_m } => Solid::Box(Vector3::from(half_extents_m.map(mm))),
        Shape::Sphere { radius_m } => Solid::sphere(mm(radius_m)),
        Shape::Capsule {
            half_length_m,
            radius_m,
        } => Solid::Capsule {
            radius: mm(radius_m),
            half_length: half_length_m * 1e3,
        },
        Shape::Cylinder {
            half_length_m,
            radius_m,
        } => Solid::Cylinder {
            radius: mm(radius_m),
            half_length: mm(half_length_m),
        },
    };
    let positive = match s {
        Solid::Ellipsoid(a) | Solid::Box(a) => a.min() > 0.0,
        Solid::Cylinder {
            radius,
            half_length,
        } => radius > 0.0 && half_length > 0.0,
        Solid::Capsule { radius, .. } => radius > 0.0,
    };
    positive.then_some(s)
}

impl PatientModel {
    /// The patient's CT parts at t (world mm), in painting order: skin, organs, bones,
    /// target, fiducials.
    pub fn ct_parts(&self, t: f64) -> Vec<Part> {
        let order = [
            Role::Skin,
            Role::Organ,
            Role::Bone,
            Role::Target,
            Role::Fiducial,
        ];
        let mut parts = Vec::new();
        for role in order {
            for i in self.of_role(role) {
                let s = &self.structures[i];
                let pose = self.world_from_structure(i, t);
                let pose_mm = crate::math::isometry_mm(&pose);
                match (role, &s.shape) {
                    (Role::Fiducial, _) => parts.push(Part::new(
                        Solid::sphere(FIDUCIAL_MM),
                        pose_mm,
                        Tissue::Metal,
                    )),
                    (Role::Bone, Some(shape)) => {
                        parts.extend(
                            solid_of(shape, 0.0).map(|s| Part::new(s, pose_mm, Tissue::Cortical)),
                        );
                        parts.extend(
                            solid_of(shape, CORTEX_MM)
                                .map(|s| Part::new(s, pose_mm, Tissue::Cancellous)),
                        );
                    }
                    (_, Some(shape)) => {
                        let tissue = s.tissue.unwrap_or(match role {
                            Role::Skin => Tissue::SoftTissue,
                            Role::Organ => Tissue::Lung,
                            _ => Tissue::Tumour,
                        });
                        parts.extend(solid_of(shape, 0.0).map(|s| Part::new(s, pose_mm, tissue)));
                    }
                    _ => {}
                }
            }
        }
        parts
    }

    /// The patient's CT label volume at t: world-aligned cubic voxels of `spacing_mm` over
    /// the patient's bounding box at rest, widened by `margin_mm` (breathing stays inside).
    pub fn ct_labels(
        &self,
        t: f64,
        spacing_mm: f64,
        margin_mm: f64,
    ) -> Result<Volume<u8>, VolumeError> {
        if !(spacing_mm > 0.0 && spacing_mm.is_finite()) {
            return Err(VolumeError::Affine(format!(
                "spacing {spacing_mm} mm must be positive"
            )));
        }
        let (lo, hi) = self.ct_bounds_mm(margin_mm);
        let n = (hi - lo).map(|e| ((e / spacing_mm).ceil() as usize).max(1));
        let grid = Volume::filled(
            [n.x, n.y, n.z],
            Vector3::repeat(spacing_mm),
            Isometry3::translation(
                lo.x + spacing_mm / 2.0,
                lo.y + spacing_mm / 2.0,
                lo.z + spacing_mm / 2.0,
            ),
            Tissue::Air as u8,
        )?;
        Ok(voxelise(&self.ct_parts(t), grid))
    }

    /// The world box (mm) around the patient's parts at rest, widened by `margin_mm`.
    fn ct_bounds_mm(&self, margin_mm: f64) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for i in 0..self.structures.len() {
            let s = &self.structures[i];
            if s.role == Role::Couch {
                continue;
            }
            let r = match &s.shape {
                Some(Shape::Box { half_extents_m }) => Vector3::from(*half_extents_m).norm(),
                Some(Shape::Sphere { radius_m }) => *radius_m,
                Some(Shape::Capsule {
                    half_length_m,
                    radius_m,
                }) => half_length_m + radius_m,
                Some(Shape::Cylinder {
                    half_length_m,
                    radius_m,
                }) => half_length_m.hypot(*radius_m),
                None => 0.0,
            } * 1e3;
            let c = (self.world_from_patient * s.patient_from_rest)
                .translation
                .vector
                * 1e3;
            lo = lo.inf(&(c - Vector3::repeat(r)));
            hi = hi.sup(&(c + Vector3::repeat(r)));
        }
        if !lo.iter().all(|v| v.is_finite()) {
            return (Point3::origin(), Point3::new(1.0, 1.0, 1.0));
        }
        let m = Vector3::repeat(margin_mm.max(0.0));
        (Point3::from(lo - m), Point3::from(hi + m))
    }
}
