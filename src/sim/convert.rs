//! The one place where medrob's f64 nalgebra meets rapier's f32 glam (shared/design.md §4).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rapier3d::math::{Pose, Rotation, Vector};

/// f64 pose → rapier pose.
pub fn to_rapier(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// rapier pose → f64 pose.
pub fn from_rapier(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::from_quaternion(Quaternion::new(
            f64::from(r.w),
            f64::from(r.x),
            f64::from(r.y),
            f64::from(r.z),
        )),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::pose_from_xyz_rpy;
    use approx::assert_relative_eq;

    #[test]
    fn round_trip_is_f32_exact() {
        let p = pose_from_xyz_rpy([0.3, -1.2, 0.75], [0.1, -0.7, 2.9]);
        let back = from_rapier(&to_rapier(&p));
        assert_relative_eq!(
            back.translation.vector,
            p.translation.vector,
            epsilon = 1e-6
        );
        assert!(back.rotation.angle_to(&p.rotation) < 1e-6);
    }
}
