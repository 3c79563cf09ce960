//! Procedural CT phantoms (spec registration.md §2.2): label volumes built from solids of
//! tissue classes, painted in order (a later solid overwrites an earlier one, so shells are
//! a solid of bone with a smaller solid of marrow inside), then turned into HU by the
//! default table ([`super::attenuation::ct_of_labels`]) or into the MR-like twin.
//!
//! - [`head`]: an ellipsoidal scalp (semi-axes 75 × 95 × 85 mm) over a skull of an outer
//!   cortical table (2.5 mm), a diploë of cancellous bone (3 mm) and an inner table
//!   (2.5 mm), brain inside, a spherical tumour and a nose, so the head is not symmetric.
//! - [`femur`]: a cortical shaft (r = 14 mm, wall 4 mm, cancellous core), a neck, and a
//!   spherical head (R = 24 mm, cortical shell 2 mm around cancellous bone), in soft tissue.
//! - A thorax is built the same way from the room's chest phantom at any breathing phase
//!   (`sources::patient_ct`), so it matches the bodies the robots meet.
//!
//! Frames and lengths: world mm; each phantom is given in its own frame, centred at the
//! origin.

use nalgebra::{Isometry3, Point3, Vector3};

use super::attenuation::Tissue;
use super::volume::{Volume, VolumeError};

/// A solid in its own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solid {
    /// Semi-axes along x, y, z (mm).
    Ellipsoid(Vector3<f64>),
    /// Half extents along x, y, z (mm).
    Box(Vector3<f64>),
    /// A cylinder along z: radius and half length (mm).
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half its length.
        half_length: f64,
    },
    /// A capsule along z: radius and the half length of its axis segment (mm).
    Capsule {
        /// Radius.
        radius: f64,
        /// Half the axis segment.
        half_length: f64,
    },
}

impl Solid {
    /// A sphere of radius `r`.
    pub fn sphere(r: f64) -> Self {
        Solid::Ellipsoid(Vector3::repeat(r))
    }

    /// Whether local point `p` is inside.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        match *self {
            Solid::Ellipsoid(a) => {
                (p.x / a.x).powi(2) + (p.y / a.y).powi(2) + (p.z / a.z).powi(2) <= 1.0
            }
            Solid::Box(h) => p.x.abs() <= h.x && p.y.abs() <= h.y && p.z.abs() <= h.z,
            Solid::Cylinder {
                radius,
                half_length,
            } => p.z.abs() <= half_length && p.x * p.x + p.y * p.y <= radius * radius,
            Solid::Capsule {
                radius,
                half_length,
            } => {
                let z = p.z.clamp(-half_length, half_length);
                p.x * p.x + p.y * p.y + (p.z - z).powi(2) <= radius * radius
            }
        }
    }

    /// Half the extent of a box around it in its own frame (mm).
    pub fn half_extent(&self) -> Vector3<f64> {
        match *self {
            Solid::Ellipsoid(a) | Solid::Box(a) => a,
            Solid::Cylinder {
                radius,
                half_length,
            } => Vector3::new(radius, radius, half_length),
            Solid::Capsule {
                radius,
                half_length,
            } => Vector3::new(radius, radius, half_length + radius),
        }
    }
}

/// A solid of one tissue, posed in the phantom's frame (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Part {
    /// The shape.
    pub solid: Solid,
    /// `phantom_from_solid`.
    pub pose: Isometry3<f64>,
    /// What it is made of.
    pub tissue: Tissue,
}

impl Part {
    /// A part at `pose`.
    pub fn new(solid: Solid, pose: Isometry3<f64>, tissue: Tissue) -> Self {
        Self {
            solid,
            pose,
            tissue,
        }
    }

    /// A part centred at `xyz` (mm), unrotated.
    pub fn at(solid: Solid, xyz: [f64; 3], tissue: Tissue) -> Self {
        Self::new(
            solid,
            Isometry3::translation(xyz[0], xyz[1], xyz[2]),
            tissue,
        )
    }
}

/// Paints `parts` in order into the label grid `grid` (its values are the background):
/// each voxel whose centre lies in a part takes its tissue.
pub fn voxelise(parts: &[Part], mut grid: Volume<u8>) -> Volume<u8> {
    let [nx, ny, nz] = grid.dims();
    for part in parts {
        // Only the voxels in the part's bounding box are visited.
        let h = part.solid.half_extent();
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for corner in 0..8 {
            let c = Vector3::new(
                if corner & 1 == 0 { -h.x } else { h.x },
                if corner & 2 == 0 { -h.y } else { h.y },
                if corner & 4 == 0 { -h.z } else { h.z },
            );
            let q = grid.index_of(&(part.pose * Point3::from(c)));
            lo = lo.inf(&q.coords);
            hi = hi.sup(&q.coords);
        }
        let range = |a: usize, n: usize| {
            let from = lo[a].floor().max(0.0);
            let to = hi[a].ceil().min(n as f64 - 1.0);
            if !(from <= to) {
                return 0..0;
            }
            from as usize..to as usize + 1
        };
        let inverse = part.pose.inverse();
        let label = part.tissue as u8;
        for k in range(2, nz) {
            for j in range(1, ny) {
                for i in range(0, nx) {
                    let p = grid.world_of(&Point3::new(i as f64, j as f64, k as f64));
                    if part.solid.contains(&(inverse * p).coords) {
                        grid.set(i, j, k, label);
                    }
                }
            }
        }
    }
    grid
}

/// An empty (air) grid of cubic voxels of `spacing_mm`, centred on the origin, spanning
/// `extent_mm` along each axis.
pub fn grid_about_origin(
    extent_mm: Vector3<f64>,
    spacing_mm: f64,
) -> Result<Volume<u8>, VolumeError> {
    let valid = spacing_mm > 0.0
        && spacing_mm.is_finite()
        && extent_mm.iter().all(|e| *e > 0.0 && e.is_finite());
    if !valid {
        return Err(VolumeError::Affine(format!(
            "spacing {spacing_mm} mm and extent {:?} mm must be positive",
            extent_mm.as_slice()
        )));
    }
    let n = extent_mm.map(|e| ((e / spacing_mm).ceil() as usize).max(1));
    let half = n.map(|v| (v as f64 - 1.0) / 2.0 * spacing_mm);
    Volume::filled(
        [n.x, n.y, n.z],
        Vector3::repeat(spacing_mm),
        Isometry3::translation(-half.x, -half.y, -half.z),
        Tissue::Air as u8,
    )
}

/// The head phantom's parts (mm; x to the patient's left, y anterior, z superior). The
/// tumour is at (20, 25, 15) mm, radius 10 mm.
pub fn head_parts() -> Vec<Part> {
    let scalp = Vector3::new(75.0, 95.0, 85.0);
    let shell = |inset: f64| Solid::Ellipsoid(scalp.map(|a| a - inset));
    vec![
        Part::at(Solid::Ellipsoid(scalp), [0.0; 3], Tissue::SoftTissue),
        // The nose: forward and below the centre.
        Part::at(
            Solid::Ellipsoid(Vector3::new(12.0, 20.0, 22.0)),
            [0.0, 92.0, -25.0],
            Tissue::SoftTissue,
        ),
        // Skull: outer table, diploë, inner table (4 mm of scalp above it).
        Part::at(shell(4.0), [0.0; 3], Tissue::Cortical),
        Part::at(shell(6.5), [0.0; 3], Tissue::Cancellous),
        Part::at(shell(9.5), [0.0; 3], Tissue::Cortical),
        Part::at(shell(12.0), [0.0; 3], Tissue::Brain),
        Part::at(Solid::sphere(10.0), HEAD_TUMOUR_MM, Tissue::Tumour),
    ]
}

/// Where the head phantom's tumour is (mm).
pub const HEAD_TUMOUR_MM: [f64; 3] = [20.0, 25.0, 15.0];

/// The head phantom's box (mm).
pub const HEAD_EXTENT_MM: [f64; 3] = [180.0, 220.0, 200.0];
/// The femur phantom's box (mm).
pub const FEMUR_EXTENT_MM: [f64; 3] = [160.0, 200.0, 150.0];

/// The voxels of a phantom box of `extent_mm` at `spacing_mm` (as [`grid_about_origin`]
/// lays them), for budgeting before anything is allocated; infinite for a bad spacing.
pub fn voxels_of(extent_mm: [f64; 3], spacing_mm: f64) -> f64 {
    if !(spacing_mm > 0.0 && spacing_mm.is_finite()) {
        return f64::INFINITY;
    }
    extent_mm
        .iter()
        .map(|e| (e / spacing_mm).ceil().max(1.0))
        .product()
}

/// The head phantom as a label volume at `spacing_mm` (a 180 × 220 × 200 mm box).
pub fn head(spacing_mm: f64) -> Result<Volume<u8>, VolumeError> {
    Ok(voxelise(
        &head_parts(),
        grid_about_origin(Vector3::from(HEAD_EXTENT_MM), spacing_mm)?,
    ))
}

/// The femur phantom's parts (mm; x to the patient's left, y superior, z anterior, as for a
/// supine patient): the shaft along −y from the origin, the head's centre at
/// [`FEMUR_HEAD_MM`], the neck between them at 130° to the shaft, all in a thigh of soft
/// tissue.
pub fn femur_parts() -> Vec<Part> {
    // Built with the shaft along z, then turned so z becomes y.
    let turn = Isometry3::rotation(Vector3::x() * -std::f64::consts::FRAC_PI_2);
    let head = turn.inverse_transform_vector(&Vector3::from(FEMUR_HEAD_MM));
    // The neck runs from the top of the shaft (the origin) to the head.
    let neck_pose = Isometry3::face_towards(
        &Point3::from(head * 0.5),
        &Point3::from(head),
        &Vector3::y(),
    );
    let neck_half = head.norm() / 2.0;
    let shaft_pose = Isometry3::translation(0.0, 0.0, -100.0);
    let parts = vec![
        Part::new(
            Solid::Cylinder {
                radius: 70.0,
                half_length: 140.0,
            },
            Isometry3::translation(15.0, 0.0, -60.0),
            Tissue::SoftTissue,
        ),
        Part::new(
            Solid::Cylinder {
                radius: 14.0,
                half_length: 100.0,
            },
            shaft_pose,
            Tissue::Cortical,
        ),
        Part::new(
            Solid::Cylinder {
                radius: 10.0,
                half_length: 100.0,
            },
            shaft_pose,
            Tissue::Cancellous,
        ),
        Part::new(
            Solid::Capsule {
                radius: 12.0,
                half_length: neck_half,
            },
            neck_pose,
            Tissue::Cortical,
        ),
        Part::new(
            Solid::Capsule {
                radius: 8.0,
                half_length: neck_half,
            },
            neck_pose,
            Tissue::Cancellous,
        ),
        Part::at(Solid::sphere(24.0), head.into(), Tissue::Cortical),
        Part::at(Solid::sphere(22.0), head.into(), Tissue::Cancellous),
    ];
    parts
        .into_iter()
        .map(|p| Part {
            pose: turn * p.pose,
            ..p
        })
        .collect()
}

/// The femur head's centre (mm): 50 mm from the shaft's top along a neck at 130° to the
/// shaft, in the x–y plane.
pub const FEMUR_HEAD_MM: [f64; 3] = [38.302222, 32.139380, 0.0];

/// The femur phantom as a label volume at `spacing_mm`: a 160 × 200 × 150 mm box over the
/// proximal femur (the head, the neck and 120 mm of shaft), as a hip CT would hold.
pub fn femur(spacing_mm: f64) -> Result<Volume<u8>, VolumeError> {
    let grid = grid_about_origin(Vector3::from(FEMUR_EXTENT_MM), spacing_mm)?;
    // The box's centre is 20 mm below the shaft's top.
    let grid = grid.moved(&Isometry3::translation(15.0, -20.0, 0.0));
    Ok(voxelise(&femur_parts(), grid))
}

/// The MR-like twin of a label volume (spec §2.2): the non-monotonic table of
/// [`Tissue::mr`], with Gaussian noise of `noise_sd` from `rng`.
pub fn mr_twin(labels: &Volume<u8>, noise_sd: f32, rng: &mut impl rand::Rng) -> Volume<f32> {
    use rand_distr::{Distribution, Normal};
    let normal = Normal::new(0.0f32, noise_sd.max(0.0)).ok();
    let mut v = labels.map(|l| Tissue::from_label(l).mr());
    if let Some(n) = normal {
        for x in v.data_mut() {
            *x += n.sample(rng);
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(v: &Volume<u8>, t: Tissue) -> usize {
        v.data().iter().filter(|&&l| l == t as u8).count()
    }

    #[test]
    fn the_head_has_its_layers_and_its_tumour_where_they_belong() {
        let h = head(2.0).unwrap();
        let at =
            |x: f64, y: f64, z: f64| Tissue::from_label(h.at_world(&Point3::new(x, y, z)).unwrap());
        assert_eq!(at(0.0, 0.0, 0.0), Tissue::Brain);
        assert_eq!(at(20.0, 25.0, 15.0), Tissue::Tumour);
        assert_eq!(at(0.0, 0.0, 83.0), Tissue::SoftTissue);
        assert_eq!(at(0.0, 0.0, 79.5), Tissue::Cortical);
        assert_eq!(at(0.0, 0.0, 77.0), Tissue::Cancellous);
        assert_eq!(at(0.0, 0.0, 74.0), Tissue::Cortical);
        assert_eq!(at(0.0, 0.0, 95.0), Tissue::Air);
        assert_eq!(at(0.0, 108.0, -25.0), Tissue::SoftTissue);
        // The tumour's volume is a 10-mm sphere's, to voxelisation.
        let tumour_mm3 = count(&h, Tissue::Tumour) as f64 * 8.0;
        let sphere = 4.0 / 3.0 * std::f64::consts::PI * 1000.0;
        assert!((tumour_mm3 - sphere).abs() < 0.15 * sphere, "{tumour_mm3}");
    }

    #[test]
    fn the_femur_has_a_hollow_shaft_a_neck_and_a_shelled_head() {
        let f = femur(1.0).unwrap();
        let at =
            |x: f64, y: f64, z: f64| Tissue::from_label(f.at_world(&Point3::new(x, y, z)).unwrap());
        let [hx, hy, hz] = FEMUR_HEAD_MM;
        assert!((Vector3::from(FEMUR_HEAD_MM).norm() - 50.0).abs() < 1e-5);
        assert_eq!(at(hx, hy, hz), Tissue::Cancellous);
        assert_eq!(at(hx, hy, hz + 23.0), Tissue::Cortical);
        assert_eq!(at(hx, hy, hz + 26.0), Tissue::SoftTissue);
        assert_eq!(at(0.0, -100.0, 0.0), Tissue::Cancellous);
        assert_eq!(at(12.0, -100.0, 0.0), Tissue::Cortical);
        assert_eq!(at(16.0, -100.0, 0.0), Tissue::SoftTissue);
        assert_eq!(at(-62.0, -100.0, 0.0), Tissue::Air);
        // The neck, halfway to the head.
        assert_eq!(at(hx / 2.0, hy / 2.0, 0.0), Tissue::Cancellous);
    }

    #[test]
    fn the_mr_twin_darkens_cortical_bone_and_bad_grids_are_refused() {
        use rand::SeedableRng;
        let h = head(2.0).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mr = mr_twin(&h, 0.0, &mut rng);
        let ct = super::super::attenuation::ct_of_labels(&h);
        let p = Point3::new(0.0, 0.0, 79.5);
        assert!(ct.at_world(&p).unwrap() > 1000.0);
        assert!(mr.at_world(&p).unwrap() < 20.0);
        assert!(grid_about_origin(Vector3::new(10.0, 10.0, 10.0), 0.0).is_err());
        assert!(grid_about_origin(Vector3::new(10.0, f64::NAN, 10.0), 1.0).is_err());
        assert!(head(1e-3).is_err());
    }
}
