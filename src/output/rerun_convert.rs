//! The recorder's one f64 → f32 place (as `sim::convert` is rapier's): poses and points of
//! the room as rerun's f32 arrays.

use nalgebra::{Isometry3, Point3};
use rerun::RecordingStream;

/// A point as rerun's `[f32; 3]`.
pub fn p32(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// Logs a pose that never changes.
pub fn log_static_pose(
    rec: &RecordingStream,
    entity: &str,
    p: &Isometry3<f64>,
) -> rerun::RecordingStreamResult<()> {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    rec.log_static(
        entity,
        &rerun::Transform3D::from_translation_rotation(
            [t.x as f32, t.y as f32, t.z as f32],
            rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
        ),
    )
}
