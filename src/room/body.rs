//! The bodies of the room (tables, instruments, boxes, the patient's structures): their
//! geometry, how each moves, and where it starts. Below the families: motion sources read
//! them, the model holds them.

use std::sync::Arc;

use crate::imaging::phantom::grid_about_origin;
use crate::imaging::surface::{CtSurface, iso_points, occupancy};
use crate::registration::icp::pca_normals;
use nalgebra::{Isometry3, Translation3, Unit, Vector3};

use crate::sim::shape::Shape;

/// How a body moves.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyKind {
    /// Fixed.
    Static,
    /// Moved by physics.
    Dynamic {
        /// Mass (kg).
        mass_kg: f64,
    },
    /// Moved by a script.
    Kinematic(BodyMotion),
    /// A structure of the phantom patient (kinematic, posed by the patient source);
    /// `world_from_body` is its pose at t = 0.
    Patient {
        /// Index into the patient's structures.
        structure: usize,
    },
}

impl BodyKind {
    /// The kind as `validate` describes it, in words and SI units.
    pub fn describe(&self) -> String {
        use crate::bounds::fmt_num;
        match self {
            BodyKind::Static => "static".into(),
            BodyKind::Dynamic { mass_kg } => format!("dynamic, {} kg", fmt_num(*mass_kg)),
            BodyKind::Kinematic(BodyMotion::Still) => "kinematic, still".into(),
            BodyKind::Kinematic(BodyMotion::Sinusoid {
                axis,
                amplitude_m,
                period_s,
                ..
            }) => format!(
                "kinematic, a sinusoid of {} mm along ({:.3}, {:.3}, {:.3}) every {} s",
                fmt_num(amplitude_m * 1e3),
                axis.x,
                axis.y,
                axis.z,
                fmt_num(*period_s)
            ),
            BodyKind::Kinematic(BodyMotion::Pivot {
                about,
                tilt_rad,
                period_s,
                ..
            }) => format!(
                "kinematic, pivoting up to {}° about ({:.3}, {:.3}, {:.3}) m every {} s",
                fmt_num(tilt_rad.to_degrees()),
                about.x,
                about.y,
                about.z,
                fmt_num(*period_s)
            ),
            BodyKind::Kinematic(
                BodyMotion::Waypoints { points } | BodyMotion::OnBody { points, .. },
            ) => format!(
                "kinematic, {} waypoints from {} s to {} s",
                points.len(),
                fmt_num(points.first().map_or(0.0, |p| p.0)),
                fmt_num(points.last().map_or(0.0, |p| p.0))
            ),
            BodyKind::Patient { structure } => format!("the patient's structure {structure}"),
        }
    }
}

/// A scripted motion of a kinematic body.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyMotion {
    /// Stays at its initial pose.
    Still,
    /// `initial pose + axis · amplitude · sin(2π t / period + phase)`.
    Sinusoid {
        /// Direction (world).
        axis: Unit<Vector3<f64>>,
        /// Amplitude (m).
        amplitude_m: f64,
        /// Period (s).
        period_s: f64,
        /// Phase (rad).
        phase_rad: f64,
    },
    /// Linear in position, slerp in rotation, between timed poses; holds before the first
    /// and after the last. Times already include the seeded start delay, positions the
    /// seeded offsets.
    Waypoints {
        /// (time s, world_from_body).
        points: Vec<(f64, Isometry3<f64>)>,
    },
    /// Turning about the fixed world point `about`: at time t (less `start_s`) the tilt
    /// swings round towards azimuth `φ = 2π t / period`, its angle
    /// `α = tilt · (1 − cos(2π t / 3 period)) / 2` rises and falls, and a twist
    /// `ψ = twist · sin(2π t / 1.7 period)` turns about the vertical, so that the poses
    /// rotate about many axes (a pivot calibration needs two at least).
    Pivot {
        /// The fixed point (world).
        about: nalgebra::Point3<f64>,
        /// Largest tilt (rad).
        tilt_rad: f64,
        /// Twist amplitude (rad).
        twist_rad: f64,
        /// One swing round (s).
        period_s: f64,
        /// When it starts (s; the seeded start delay).
        start_s: f64,
    },
    /// Timed poses in the frame of another scripted body (a hand that follows the anatomy
    /// it works on), interpolated as [`BodyMotion::Waypoints`]: `world_from_body =
    /// world_from_on(t) · on_from_body(t)`.
    OnBody {
        /// The body whose frame the poses are in (itself not moving `OnBody`).
        on: crate::ids::BodyId,
        /// (time s, on_from_body).
        points: Vec<(f64, Isometry3<f64>)>,
    },
}

impl BodyMotion {
    /// `world_from_body` at time `t_s`, for a body that starts at `initial`.
    pub fn pose_at(&self, initial: &Isometry3<f64>, t_s: f64) -> Isometry3<f64> {
        match self {
            BodyMotion::Still => *initial,
            BodyMotion::Sinusoid {
                axis,
                amplitude_m,
                period_s,
                phase_rad,
            } => {
                let s = (std::f64::consts::TAU * t_s / period_s + phase_rad).sin();
                Translation3::from(axis.into_inner() * (amplitude_m * s)) * initial
            }
            // For `OnBody`, the pose in the other body's frame: [`BodyModel::pose_at`]
            // composes it.
            BodyMotion::Waypoints { points } | BodyMotion::OnBody { points, .. } => {
                let Some(first) = points.first() else {
                    return *initial;
                };
                if t_s <= first.0 {
                    return first.1;
                }
                let i = points.partition_point(|p| p.0 <= t_s);
                if i >= points.len() {
                    return points[points.len() - 1].1;
                }
                let (t0, p0) = points[i - 1];
                let (t1, p1) = points[i];
                p0.lerp_slerp(&p1, (t_s - t0) / (t1 - t0))
            }
            BodyMotion::Pivot {
                about,
                tilt_rad,
                twist_rad,
                period_s,
                start_s,
            } => {
                use std::f64::consts::TAU;
                let t = (t_s - start_s).max(0.0);
                let phi = TAU * t / period_s;
                let alpha = tilt_rad * (1.0 - (TAU * t / (3.0 * period_s)).cos()) / 2.0;
                let psi = twist_rad * (TAU * t / (1.7 * period_s)).sin();
                let tilt_axis = Unit::new_unchecked(Vector3::new(phi.cos(), phi.sin(), 0.0));
                let r = nalgebra::UnitQuaternion::from_axis_angle(&tilt_axis, alpha)
                    * nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi);
                let to = Translation3::from(about.coords);
                to * r * to.inverse() * initial
            }
        }
    }
}

/// A body in the room.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// Scene id.
    pub id: String,
    /// Geometry (body frame = shape frame).
    pub shape: Shape,
    /// Initial `world_from_body`.
    pub world_from_body: Isometry3<f64>,
    /// Static, dynamic or kinematic.
    pub kind: BodyKind,
    /// Coulomb friction.
    pub friction: f64,
    /// It is metal, distorting a magnetic tracker's field (spec registration §10.3).
    pub metal: Option<Metal>,
    /// Its CT: the solids a scanner images, in the body frame (mm), for navigation on it.
    pub ct: Option<BodyCt>,
    /// What x-rays see of a body without a CT (a frame's rods, an instrument): its shape,
    /// made of this tissue. None: x-rays pass through it.
    pub radiopaque: Option<crate::imaging::attenuation::Tissue>,
    /// `start_from_planned`: where the plan assumes the body, from where it truly starts (the
    /// patient's set-up error; identity without one).
    pub start_from_planned: Isometry3<f64>,
    /// A stereotaxic frame screwed to it (its localizer rods are in its images).
    pub stereotaxic_frame: Option<crate::room::frame::StereotaxicFrameModel>,
    /// Metal spheres in it (a calibration phantom's): centre (body frame, mm) and radius (mm).
    pub xray_spheres: Vec<(nalgebra::Point3<f64>, f64)>,
    /// How it resists a tool tip pressed into it (soft tissue); None: tools pass through.
    pub stiffness: Option<crate::room::load::Stiffness>,
    /// The bone a bur can remove: voxels in the body frame (mm), as at the start.
    pub removable: Option<Arc<crate::imaging::removal::BoneVoxels>>,
}

impl BodyModel {
    /// The solids an x-ray image shows of this body, in its frame (mm): its CT's, else its
    /// shape in its radiopaque tissue, else none.
    pub fn xray_parts(&self) -> Vec<crate::imaging::phantom::Part> {
        let mut parts = self.own_xray_parts();
        // The frame's rods are painted last: metal over the tissue they pass.
        if let Some(frame) = &self.stereotaxic_frame {
            parts.extend(frame.rod_parts());
        }
        parts.extend(self.xray_spheres.iter().map(|(c, r)| {
            crate::imaging::phantom::Part::new(
                crate::imaging::phantom::Solid::sphere(*r),
                Isometry3::translation(c.x, c.y, c.z),
                crate::imaging::attenuation::Tissue::Metal,
            )
        }));
        parts
    }

    fn own_xray_parts(&self) -> Vec<crate::imaging::phantom::Part> {
        use crate::imaging::phantom::Part;
        if let Some(ct) = &self.ct {
            return ct.parts.clone();
        }
        let Some(tissue) = self.radiopaque else {
            return Vec::new();
        };
        vec![Part::new(
            self.shape.solid_mm(),
            Isometry3::identity(),
            tissue,
        )]
    }
}

impl Shape {
    /// The shape as an x-ray solid (mm), in the same frame.
    pub fn solid_mm(&self) -> crate::imaging::phantom::Solid {
        use crate::imaging::phantom::Solid;
        match *self {
            Shape::Box { half_extents_m: h } => Solid::Box(Vector3::new(h[0], h[1], h[2]) * 1e3),
            Shape::Sphere { radius_m } => Solid::sphere(radius_m * 1e3),
            Shape::Capsule {
                half_length_m,
                radius_m,
            } => Solid::Capsule {
                radius: radius_m * 1e3,
                half_length: half_length_m * 1e3,
            },
            Shape::Cylinder {
                half_length_m,
                radius_m,
            } => Solid::Cylinder {
                radius: radius_m * 1e3,
                half_length: half_length_m * 1e3,
            },
        }
    }
}

/// The CT of a body (spec registration.md §2.2): a procedural phantom whose frame is the
/// body's, imaged on a grid of `spacing_mm`, or a user's CT volume (NIfTI) whose world
/// frame is the body's.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyCt {
    /// The phantom's name (`head`, `femur`), or the volume's file as the scene wrote it.
    pub phantom: String,
    /// Its solids, in the body frame (mm); none for a volume.
    pub parts: Vec<crate::imaging::phantom::Part>,
    /// A user's CT (HU, the body frame in mm): x-rays and DRRs are rendered through it.
    pub volume: Option<Arc<crate::imaging::volume::Volume<f32>>>,
    /// The scanned box, centred on the body's origin (mm; a volume's own box otherwise).
    pub extent_mm: [f64; 3],
    /// The voxel size (mm; a volume's smallest).
    pub spacing_mm: f64,
}

/// The CT number of the skin's surface in a user's CT (HU): halfway between air and water.
pub const SKIN_HU: f32 = -500.0;

impl BodyCt {
    /// The outer surface as this CT shows it (the body's frame, m): the points where the
    /// partial-volume occupancy crosses one half, with PCA normals of the dense cloud (the
    /// occupancy gradient's are rougher, up to 30° off at 1.5 mm, which biases a
    /// point-to-plane ICP along the scalp). Computed once per phantom and voxel size in a
    /// process: a sweep or a fuzz loads the same scene many times, and the surface is a
    /// pure function of the two.
    pub fn surface(&self) -> Option<Arc<CtSurface>> {
        type Cache = std::sync::Mutex<Vec<((String, u64), Arc<CtSurface>)>>;
        static CACHE: std::sync::LazyLock<Cache> = std::sync::LazyLock::new(Default::default);
        // A volume's file may be rewritten between two loads: its dimensions and first voxels
        // join the key.
        let key = (
            match &self.volume {
                Some(v) => format!(
                    "{}|{:?}|{:?}",
                    self.phantom,
                    v.dims(),
                    &v.data()[..v.data().len().min(64)]
                ),
                None => self.phantom.clone(),
            },
            self.spacing_mm.to_bits(),
        );
        if let Ok(cache) = CACHE.lock()
            && let Some((_, s)) = cache.iter().find(|(k, _)| *k == key)
        {
            return Some(s.clone());
        }
        let occ = match &self.volume {
            // Air 0, water 1: the half crossing is the skin at SKIN_HU.
            Some(v) => v.map(|hu| ((hu + 1000.0) / (2.0 * (SKIN_HU + 1000.0))).clamp(0.0, 1.0)),
            None => {
                let grid =
                    grid_about_origin(Vector3::from(self.extent_mm), self.spacing_mm).ok()?;
                occupancy(&self.parts, &grid).ok()?
            }
        };
        let points: Vec<nalgebra::Point3<f64>> = iso_points(&occ, 0.5)
            .iter()
            .map(|p| nalgebra::Point3::from(p.at.coords * 1e-3))
            .collect();
        let normals = pca_normals(&points, 12, None);
        let surface = Arc::new(CtSurface { points, normals });
        if let Ok(mut cache) = CACHE.lock() {
            cache.push((key, surface.clone()));
        }
        Some(surface)
    }
}

/// How a metal body distorts a magnetic tracker's field: a sensor at distance d from the
/// body's centre is biased by `strength_m · (reach_m / d)³` away from it, with d taken as
/// at least `reach_m` (spec registration §10.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metal {
    /// c: the bias at distance `reach_m` (m).
    pub strength_m: f64,
    /// r0 (m).
    pub reach_m: f64,
}

impl BodyModel {
    /// `world_from_body` at tick 0 (a scripted body's pose at t = 0), among `bodies`.
    pub fn start_pose(&self, bodies: &[BodyModel]) -> Isometry3<f64> {
        self.pose_at(bodies, 0.0)
    }

    /// Where the plan assumes the body (its CT; waypoints in its frame): the start pose
    /// moved by the set-up error.
    pub fn planned_pose(&self, bodies: &[BodyModel]) -> Isometry3<f64> {
        self.start_pose(bodies) * self.start_from_planned
    }

    /// `world_from_body` of a static or scripted body at `t_s`, among the scene's `bodies`
    /// (for a body moving `OnBody`, the other body's pose at `t_s` times its own).
    pub fn pose_at(&self, bodies: &[BodyModel], t_s: f64) -> Isometry3<f64> {
        match &self.kind {
            BodyKind::Kinematic(m @ BodyMotion::OnBody { on, .. }) => {
                let world_from_on =
                    bodies
                        .get(on.index())
                        .map_or(Isometry3::identity(), |b| match &b.kind {
                            // The scene refuses a chain of `OnBody` motions: one level.
                            BodyKind::Kinematic(BodyMotion::OnBody { .. }) => b.world_from_body,
                            BodyKind::Kinematic(p) => p.pose_at(&b.world_from_body, t_s),
                            _ => b.world_from_body,
                        });
                world_from_on * m.pose_at(&self.world_from_body, t_s)
            }
            BodyKind::Kinematic(m) => m.pose_at(&self.world_from_body, t_s),
            _ => self.world_from_body,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    /// The body point at the pivot stays there, the tilt stays within its bound, and the
    /// poses turn about more than one axis (a pivot calibration on them is well posed).
    #[test]
    fn a_pivot_motion_turns_about_its_point_within_its_tilt() {
        let about = Point3::new(0.1, -0.2, 1.0);
        let initial = Isometry3::translation(0.1, -0.2, 1.08);
        let m = BodyMotion::Pivot {
            about,
            tilt_rad: 30f64.to_radians(),
            twist_rad: 40f64.to_radians(),
            period_s: 4.0,
            start_s: 0.5,
        };
        let in_body = initial.inverse() * about;
        let mut poses = Vec::new();
        let mut max_tilt: f64 = 0.0;
        for k in 0..=240 {
            let t = k as f64 * 0.05;
            let pose = m.pose_at(&initial, t);
            assert!((pose * in_body - about).norm() < 1e-12, "t = {t}");
            let shaft = pose.rotation * Vector3::z();
            max_tilt = max_tilt.max(shaft.angle(&Vector3::z()));
            poses.push(pose);
        }
        assert!(max_tilt <= 30f64.to_radians() + 1e-12);
        assert!(max_tilt > 29f64.to_radians(), "{}", max_tilt.to_degrees());
        assert_eq!(m.pose_at(&initial, 0.3), initial, "before its start");
        let c = crate::registration::pivot::pivot_calibration(&poses).unwrap();
        assert!(c.condition < 20.0, "{}", c.condition);
        assert!((c.pivot_in_world - about).norm() < 1e-9);
    }
}
