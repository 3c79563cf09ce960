use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Rotation from roll-pitch-yaw angles (rad): `R(z, yaw) · R(y, pitch) · R(x, roll)`.
///
/// This is the URDF `rpy` convention and the book's yaw-pitch-roll order (§2.2, eq. 2.5–2.6;
/// spec kinematics.md §2 "URDF rpy = (r, p, y) means R(z,y)R(y,p)R(x,r)").
pub fn rotation_from_rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    UnitQuaternion::from_rotation_matrix(&r)
}

/// The pose `T(xyz) · R(rpy)` (metres, radians), i.e. a URDF `<origin xyz rpy>`.
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        rotation_from_rpy(rpy[0], rpy[1], rpy[2]),
    )
}

/// Wraps an angle to (−π, π] (spec kinematics.md §0, atan2 convention).
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // Fast path: IK outputs are atan2 sums, within a turn of the range.
    if a > -PI && a <= PI {
        return a;
    }
    if a > -3.0 * PI && a <= 3.0 * PI {
        let w = if a > PI { a - TAU } else { a + TAU };
        if w > -PI && w <= PI {
            return w;
        }
    }
    let two_pi = TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// The angle between two vectors (rad, in [0, π]) as `atan2(‖a × b‖, a·b)`: exact to
/// round-off at every angle, where nalgebra's `angle` (arccos of the cosine) cannot resolve
/// less than 1.5e-8 rad and answers 0 for a zero vector.
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// `v / ‖v‖`, computed after scaling by the largest component so that neither huge
/// (1e200) nor tiny (1e-200) vectors overflow or underflow; None for a zero or non-finite v.
pub fn unit_direction(v: &Vector3<f64>) -> Option<Vector3<f64>> {
    let m = v.amax();
    if !(m > 0.0 && m.is_finite()) || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some((v / m).normalize())
}

/// A pose in metres as the same pose in millimetres.
pub fn isometry_mm(t: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(t.translation.vector * 1e3), t.rotation)
}

/// The mean of nearby poses: translations averaged, rotations by the normalised sum of
/// their quaternions turned to the first one's hemisphere (the chordal L2 mean, accurate
/// for the small spreads of repeated measurements of one pose). None for no poses or a
/// sum that cancels.
pub fn mean_pose(poses: &[Isometry3<f64>]) -> Option<Isometry3<f64>> {
    let first = poses.first()?;
    let mut t = Vector3::zeros();
    let mut q = nalgebra::Vector4::zeros();
    for p in poses {
        t += p.translation.vector;
        let c = p.rotation.coords;
        q += if c.dot(&first.rotation.coords) < 0.0 {
            -c
        } else {
            c
        };
    }
    let n = poses.len() as f64;
    let rotation = UnitQuaternion::try_new(nalgebra::Quaternion::from(q), 1e-12)?;
    let t = t / n;
    t.iter()
        .all(|v| v.is_finite())
        .then(|| Isometry3::from_parts(Translation3::from(t), rotation))
}

/// The mean ([`mean_pose`]) of timed poses `(tick, pose)` around tick `at`: those within a
/// window centred on `at`, as wide as `max_skew` allows and as the samples after `at` reach
/// (so that a drifting pose leaves no lag), and at least wide enough for the nearest sample.
/// None when no sample is within `max_skew`.
pub fn mean_pose_around(
    samples: impl Iterator<Item = (u64, Isometry3<f64>)> + Clone,
    at: u64,
    max_skew: u64,
) -> Option<Isometry3<f64>> {
    let nearest = samples
        .clone()
        .map(|(t, _)| t.abs_diff(at))
        .min()
        .filter(|&d| d <= max_skew)?;
    let after = samples
        .clone()
        .filter(|(t, _)| *t >= at)
        .map(|(t, _)| t - at)
        .max()
        .unwrap_or(0);
    let half = max_skew.min(after).max(nearest);
    let window: Vec<Isometry3<f64>> = samples
        .filter(|(t, _)| t.abs_diff(at) <= half)
        .map(|(_, p)| p)
        .collect();
    mean_pose(&window)
}

/// 64-bit FNV-1a hash: a stable hash for seeds, digests and scene hashes (std's
/// `DefaultHasher` promises no stability across releases; style.md §6 "Determinism").
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a::new();
    h.update(bytes);
    h.finish()
}

/// The 64-bit FNV-1a hash fed piece by piece (also as a [`std::fmt::Write`] target, so a
/// value's `Debug` rendering can be hashed without building the string).
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv1a {
    /// The hash of nothing (the FNV offset basis).
    pub fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    /// Feeds `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The hash of everything fed so far.
    pub fn finish(&self) -> u64 {
        self.0
    }
}

impl std::fmt::Write for Fnv1a {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.update(s.as_bytes());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn the_mean_around_a_tick_is_centred_on_it_and_needs_a_near_sample() {
        // A pose drifting 1 mm per tick along x: the centred mean is the pose at the tick.
        let at = |t: u64| Isometry3::translation(t as f64 * 1e-3, 0.0, 0.0);
        let samples: Vec<(u64, Isometry3<f64>)> = (0..20).map(|t| (t, at(t))).collect();
        let x = |m: Option<Isometry3<f64>>| m.unwrap().translation.vector.x;
        // Samples reach 9 ticks past tick 10, the skew allows 5: ticks 5–15.
        assert!((x(mean_pose_around(samples.iter().copied(), 10, 5)) - 0.010).abs() < 1e-12);
        // Only 2 ticks past tick 17: the window shrinks to 15–19, still centred.
        assert!((x(mean_pose_around(samples.iter().copied(), 17, 5)) - 0.017).abs() < 1e-12);
        // Nothing after tick 25: the nearest sample (19) alone, if within the skew.
        assert!((x(mean_pose_around(samples.iter().copied(), 22, 5)) - 0.019).abs() < 1e-12);
        assert!(mean_pose_around(samples.iter().copied(), 30, 5).is_none());
    }

    #[test]
    fn the_mean_pose_of_a_symmetric_spread_is_its_centre() {
        let centre = pose_from_xyz_rpy([0.1, -0.2, 0.3], [2.0, -1.0, 3.1]);
        // Perturbations in pairs ±, one quaternion given with the opposite sign.
        let mut poses = Vec::new();
        for (k, d) in [[1e-3, 0.0, 2e-3], [0.0, -3e-3, 1e-3], [2e-3, 1e-3, 0.0]]
            .iter()
            .enumerate()
        {
            for s in [1.0, -1.0] {
                let v = Vector3::from(*d) * s;
                let mut p = centre
                    * Isometry3::from_parts(
                        Translation3::from(v),
                        UnitQuaternion::from_scaled_axis(v),
                    );
                if k == 1 && s < 0.0 {
                    p.rotation = UnitQuaternion::new_unchecked(-p.rotation.into_inner());
                }
                poses.push(p);
            }
        }
        let m = mean_pose(&poses).unwrap();
        assert!((m.translation.vector - centre.translation.vector).norm() < 1e-9);
        assert!(m.rotation.angle_to(&centre.rotation) < 1e-5);
        assert!(mean_pose(&[]).is_none());
    }

    #[test]
    fn rpy_order_is_z_then_y_then_x() {
        // Yaw 90° alone turns x into y.
        let q = rotation_from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert_relative_eq!(q * Vector3::x(), Vector3::y(), epsilon = 1e-12);
        // Roll then yaw: x-axis unaffected by roll, then yawed to y.
        let q = rotation_from_rpy(0.3, 0.0, std::f64::consts::FRAC_PI_2);
        assert_relative_eq!(q * Vector3::x(), Vector3::y(), epsilon = 1e-12);
        // Pitch 90° turns z into x (right-hand rule about y).
        let q = rotation_from_rpy(0.0, std::f64::consts::FRAC_PI_2, 0.0);
        assert_relative_eq!(q * Vector3::z(), Vector3::x(), epsilon = 1e-12);
    }

    #[test]
    fn wrap_angle_range() {
        assert_relative_eq!(wrap_angle(3.0 * std::f64::consts::PI), std::f64::consts::PI);
        assert_relative_eq!(wrap_angle(-std::f64::consts::PI), std::f64::consts::PI);
        assert_relative_eq!(wrap_angle(0.5), 0.5);
    }

    #[test]
    fn fnv_known_value() {
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c (reference value of the algorithm).
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
