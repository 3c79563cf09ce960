//! Needle-guiding mechanisms: the center-of-arc mechanism (§3.6, Ex. 3.7), the stereotaxic
//! needle frame (§1.1.3, Ex. 1.1, eq. 1.3) and two concentric needles (§11.3, Ex. 11.1).
//! The book gives no DH tables for the first two (figures missing); the models are those of
//! spec kinematics.md §3.8–3.9 [A], which reproduce eq. 1.3 and make the revolute axes
//! intersect at the arc centre.

use nalgebra::Vector3;

use crate::kinematics::dh::{DhChain, DhRow};
use crate::kinematics::ik::IkError;

/// Radial unit vector of the arc, `e = R(x,r1) R(y,−r2) e_x = (cos r2, −sin r1 sin r2, cos r1 sin r2)`.
pub fn arc_direction(r1: f64, r2: f64) -> Vector3<f64> {
    let (s1, c1) = r1.sin_cos();
    let (s2, c2) = r2.sin_cos();
    Vector3::new(c2, -s1 * s2, c1 * s2)
}

/// The center-of-arc mechanism: translations (t1, t2, t3) place the arc centre C, r1 and r2
/// orient the arc, t4 advances the instrument along −e. Tip = `C + (R_arc − t4)·e`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CenterOfArc {
    /// Arc radius.
    pub r_arc: f64,
}

/// Joint values `[t1, t2, t3, r1, r2, t4]` of a [`CenterOfArc`].
pub type ArcJoints = [f64; 6];

impl CenterOfArc {
    /// Tool tip and insertion direction (tool z = −e).
    pub fn fk(&self, j: &ArcJoints) -> (Vector3<f64>, Vector3<f64>) {
        let e = arc_direction(j[3], j[4]);
        (Vector3::new(j[0], j[1], j[2]) + (self.r_arc - j[5]) * e, -e)
    }

    /// The DH table of spec §3.8 [A]; its joint order is (t3, t1, t2, r1, r2, t4).
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::prismatic_deg(90.0, 0.0, 0.0, 90.0),
            DhRow::prismatic_deg(90.0, 0.0, 0.0, 90.0),
            DhRow::prismatic_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 180.0),
            DhRow::prismatic_deg(0.0, 0.0, -self.r_arc, 0.0),
        ])
    }

    /// Joints putting the tip at `g` with insertion direction `w` (unit, into the patient)
    /// and the tip `depth` before the arc centre (t4 = R_arc − depth; 0 puts it at C).
    /// e = ±e_x leaves r1 free: `r1_pref` (Ex. 3.7c, spec §4.9). The other branch is
    /// `(r1 + π, −r2)`.
    pub fn ik(
        &self,
        g: &Vector3<f64>,
        w: &Vector3<f64>,
        depth: f64,
        r1_pref: f64,
    ) -> Result<ArcJoints, IkError> {
        let n = w.norm();
        if !(n > 0.0) {
            return Err(IkError::Degenerate("zero insertion direction"));
        }
        let e = -w / n;
        let r2 = e.x.clamp(-1.0, 1.0).acos();
        let r1 = if r2.sin().abs() < 1e-12 {
            r1_pref
        } else {
            (-e.y).atan2(e.z)
        };
        let t4 = self.r_arc - depth;
        let c = g - (self.r_arc - t4) * e;
        Ok([c.x, c.y, c.z, r1, r2, t4])
    }
}

/// The stereotaxic needle frame of Ex. 1.1 (eq. 1.3): tip `p = t + R·(cos θ5, −sin θ4 sin θ5,
/// cos θ4 sin θ5)` with R = 100 mm in the book, t the prismatic offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StereotaxicFrame {
    /// Needle length (distance of the tip from the revolute centre).
    pub radius: f64,
}

impl StereotaxicFrame {
    /// Tip position for offset t and angles θ4, θ5.
    pub fn tip(&self, t: &Vector3<f64>, theta4: f64, theta5: f64) -> Vector3<f64> {
        t + self.radius * arc_direction(theta4, theta5)
    }

    /// The 5-row DH alternative of spec §3.9 [A] (joints t3, t1, t2, θ4, θ5); frame 5 is at the tip.
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::prismatic_deg(90.0, 0.0, 0.0, 90.0),
            DhRow::prismatic_deg(90.0, 0.0, 0.0, 90.0),
            DhRow::prismatic_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(0.0, self.radius, 0.0, -90.0),
        ])
    }

    /// (θ4, θ5) putting the tip at `p` for offset `t` (Ex. 1.1b). Requires ‖p − t‖ = radius;
    /// θ5 ∈ {0, π} leaves θ4 free (`theta4_pref`).
    pub fn ik(
        &self,
        t: &Vector3<f64>,
        p: &Vector3<f64>,
        theta4_pref: f64,
    ) -> Result<(f64, f64), IkError> {
        let d = p - t;
        let rel = (d.norm() - self.radius) / self.radius;
        if rel.abs() > 1e-9 {
            return Err(IkError::Unreachable {
                what: "|p − t| / radius",
                value: d.norm() / self.radius,
            });
        }
        let t5 = (d.x / self.radius).clamp(-1.0, 1.0).acos();
        let t4 = if t5.sin().abs() < 1e-12 {
            theta4_pref
        } else {
            (-d.y).atan2(d.z)
        };
        Ok((t4, t5))
    }
}

/// The needle mechanism of a stereotaxic frame as a robot (book §1.1.3, Ex. 1.1, eq. 1.3):
/// joints `[t1, t2, t3, θ4, θ5]`, three translations of the revolute centre along the
/// frame's x, y, z, then `R(x, θ4) R(y, −θ5)`; the needle runs along the rotated x from the
/// centre to its tip at `radius`. The flange is the tip with its z along the needle (the
/// direction of insertion), `R(x,θ4) R(y,−θ5) R(y, 90°)`. A needle has no roll: poses that
/// differ only by a turn about its axis are the same pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeedleMechanism {
    /// The frame's kinematics (its needle length, m in a room).
    pub frame: StereotaxicFrame,
}

impl NeedleMechanism {
    /// `base_from_flange` at `q = [t1, t2, t3, θ4, θ5]`.
    pub fn fk(&self, q: &[f64; 5]) -> nalgebra::Isometry3<f64> {
        use nalgebra::{Isometry3, Translation3, UnitQuaternion};
        let rotation = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), q[3])
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -q[4])
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let tip = self.frame.tip(&Vector3::new(q[0], q[1], q[2]), q[3], q[4]);
        Isometry3::from_parts(Translation3::from(tip), rotation)
    }

    /// The joints placing the tip at `base_from_needle`'s origin with the needle along its
    /// z (eqs. 1.3–1.6 with the prismatic offset: θ5 = acos(e_x), θ4 = atan2(−e_y, e_z),
    /// `t = p − R·e`). On the axis of θ4 (e = ±x) θ4 is free and `theta4_pref` is kept.
    pub fn ik(
        &self,
        base_from_needle: &nalgebra::Isometry3<f64>,
        theta4_pref: f64,
    ) -> Result<[f64; 5], IkError> {
        let p = base_from_needle.translation.vector;
        let e = base_from_needle.rotation * Vector3::z();
        if !(p.iter().chain(e.iter()).all(|x| x.is_finite())) {
            return Err(IkError::Degenerate("the needle pose is not finite"));
        }
        let t5 = e.x.clamp(-1.0, 1.0).acos();
        // Within 1e-7 rad of θ4's axis its angle is round-off (and moves the tip by less
        // than 1e-7 needle lengths): keep the preference.
        let t4 = if e.y.hypot(e.z) < 1e-7 {
            theta4_pref
        } else {
            (-e.y).atan2(e.z)
        };
        let t = p - self.frame.radius * arc_direction(t4, t5);
        Ok([t.x, t.y, t.z, t4, t5])
    }
}

/// Two concentric needles (§11.3, Ex. 11.1; spec planning-replication-control.md §5.5.1): a
/// straight outer needle inserted to depth l1 along −z, a pre-curved inner needle (a half
/// circle of radius `radius`) advanced by arc length l2, the pair turned by θ about z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConcentricNeedles {
    /// Radius of the inner needle's curve (1 in the book).
    pub radius: f64,
}

impl ConcentricNeedles {
    /// Tip `R_z(θ) · (R(1 − cos(l2/R)), 0, −l1 − R sin(l2/R))`.
    pub fn tip(&self, theta: f64, l1: f64, l2: f64) -> Vector3<f64> {
        let r = self.radius;
        let (s, c) = theta.sin_cos();
        let x = r * (1.0 - (l2 / r).cos());
        Vector3::new(c * x, s * x, -l1 - r * (l2 / r).sin())
    }

    /// (θ, l1, l2) reaching `p` with the branch-free ρ form [P]: `l2 = R·acos(1 − ρ/R)`,
    /// `l1 = −R sin(l2/R) − p_z`; needs ρ ≤ 2R and l1 ≥ 0. On the axis (ρ = 0) θ = 0.
    pub fn ik(&self, p: &Vector3<f64>) -> Result<(f64, f64, f64), IkError> {
        let r = self.radius;
        let rho = p.x.hypot(p.y);
        if rho > 2.0 * r * (1.0 + 1e-12) {
            return Err(IkError::Unreachable {
                what: "ρ / 2R",
                value: rho / (2.0 * r),
            });
        }
        let theta = if rho < 1e-12 * r { 0.0 } else { p.y.atan2(p.x) };
        let l2 = r * (1.0 - rho / r).clamp(-1.0, 1.0).acos();
        let l1 = -r * (l2 / r).sin() - p.z;
        if l1 < -1e-12 * r {
            return Err(IkError::Unreachable {
                what: "outer needle depth l1",
                value: l1,
            });
        }
        Ok((theta, l1.max(0.0), l2))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_4, PI};

    #[test]
    fn tv_k38_stereotaxic_frame_eq_1_3() {
        let f = StereotaxicFrame { radius: 100.0 };
        let chain = f.chain();
        let cases = [
            (-90.0, 0.0, [100.0, 0.0, 0.0]),
            (-90.0, 90.0, [0.0, 100.0, 0.0]),
            (-90.0, 180.0, [-100.0, 0.0, 0.0]),
            (0.0, 0.0, [100.0, 0.0, 0.0]),
            (0.0, 90.0, [0.0, 0.0, 100.0]),
            (0.0, 180.0, [-100.0, 0.0, 0.0]),
            (90.0, 0.0, [100.0, 0.0, 0.0]),
            (90.0, 90.0, [0.0, -100.0, 0.0]),
            (90.0, 180.0, [-100.0, 0.0, 0.0]),
        ];
        for (t4, t5, p) in cases {
            let want = Vector3::from(p);
            let (a, b) = (f64::to_radians(t4), f64::to_radians(t5));
            assert_relative_eq!(f.tip(&Vector3::zeros(), a, b), want, epsilon = 1e-12);
            assert_relative_eq!(
                chain.fk(&[0.0, 0.0, 0.0, a, b]).unwrap().translation.vector,
                want,
                epsilon = 1e-12
            );
            let arc = CenterOfArc { r_arc: 100.0 };
            assert_relative_eq!(arc.fk(&[0.0, 0.0, 0.0, a, b, 0.0]).0, want, epsilon = 1e-12);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        for _ in 0..200 {
            let t = Vector3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
            );
            let (a, b) = (rng.random_range(-PI..PI), rng.random_range(0.01..PI - 0.01));
            let p = f.tip(&t, a, b);
            // DH joint order (t3, t1, t2, θ4, θ5).
            assert_relative_eq!(
                chain.fk(&[t.z, t.x, t.y, a, b]).unwrap().translation.vector,
                p,
                epsilon = 1e-9
            );
            let (ia, ib) = f.ik(&t, &p, 0.0).unwrap();
            assert_relative_eq!(f.tip(&t, ia, ib), p, epsilon = 1e-9);
        }
        assert!(
            f.ik(&Vector3::zeros(), &Vector3::new(50.0, 0.0, 0.0), 0.0)
                .is_err()
        );
    }

    #[test]
    fn tv_k39_center_of_arc_ik() {
        let arc = CenterOfArc { r_arc: 160.0 };
        let g = Vector3::new(12.0, -7.0, 33.0);
        let w = Vector3::new(0.2, -0.5, -0.84).normalize();
        assert_relative_eq!(
            w,
            Vector3::new(0.20044146, -0.50110364, -0.84185412),
            epsilon = 1e-8
        );
        let j = arc.ik(&g, &w, 0.0, 0.0).unwrap();
        assert_relative_eq!(Vector3::new(j[0], j[1], j[2]), g, epsilon = 1e-12);
        assert_relative_eq!(j[3], -0.5369107427, epsilon = 1e-9);
        assert_relative_eq!(j[4], 1.7726048288, epsilon = 1e-9);
        assert_relative_eq!(j[5], 160.0);
        let (tip, z) = arc.fk(&j);
        assert_relative_eq!(tip, g, epsilon = 1e-12);
        assert_relative_eq!(z, w, epsilon = 1e-12);
        // The DH model (joint order t3, t1, t2, r1, r2, t4) agrees, tool z = −e.
        let m = arc
            .chain()
            .fk(&[j[2], j[0], j[1], j[3], j[4], j[5]])
            .unwrap();
        assert_relative_eq!(m.translation.vector, g, epsilon = 1e-9);
        assert_relative_eq!(m.rotation * Vector3::z(), w, epsilon = 1e-9);
        // Other branch (r1 + π, −r2) reaches the same tip; a tip 20 before the centre too.
        let (tip2, _) = arc.fk(&[j[0], j[1], j[2], j[3] + PI, -j[4], j[5]]);
        assert_relative_eq!(tip2, g, epsilon = 1e-9);
        let j = arc.ik(&g, &w, 20.0, 0.0).unwrap();
        assert_relative_eq!(arc.fk(&j).0, g, epsilon = 1e-12);
    }

    #[test]
    fn needle_mechanism_ik_inverts_fk_and_matches_eq_1_3() {
        use rand::{RngExt, SeedableRng};
        let m = NeedleMechanism {
            frame: StereotaxicFrame { radius: 0.1 },
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(39);
        for _ in 0..500 {
            let q = [
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-3.0..3.0),
                rng.random_range(0.05..3.09),
            ];
            let pose = m.fk(&q);
            // The tip is eq. 1.3's, the flange's z the needle's direction.
            let tip = m.frame.tip(&Vector3::new(q[0], q[1], q[2]), q[3], q[4]);
            assert!((pose.translation.vector - tip).norm() < 1e-12);
            let e = arc_direction(q[3], q[4]);
            assert!((pose.rotation * Vector3::z() - e).norm() < 1e-12);
            let back = m.ik(&pose, 0.0).unwrap();
            for (a, b) in q.iter().zip(&back) {
                assert!((a - b).abs() < 1e-9, "{q:?} -> {back:?}");
            }
        }
        // A turn about the needle is the same pose: the same joints.
        let q = [0.01, -0.02, 0.03, 0.4, 1.2];
        let turned = m.fk(&q) * nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7);
        let back = m.ik(&turned, 0.0).unwrap();
        assert!(back.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-9));
        // On θ4's axis θ4 is free: the preference is kept.
        let along_x = m.fk(&[0.0, 0.0, 0.0, 0.3, 0.0]);
        assert_eq!(m.ik(&along_x, 0.3).unwrap()[3], 0.3);
        let bad = nalgebra::Isometry3::translation(f64::NAN, 0.0, 0.0);
        assert!(m.ik(&bad, 0.0).is_err());
    }

    #[test]
    fn tv_46_concentric_needles_round_trip() {
        let n = ConcentricNeedles { radius: 1.0 };
        let cases = [
            ((0.0, 0.0, PI), [2.0, 0.0, 0.0]),
            ((0.0, 0.0, 0.0), [0.0, 0.0, 0.0]),
            ((0.0, 2.0, FRAC_PI_2), [1.0, 0.0, -3.0]),
            ((FRAC_PI_2, 1.0, FRAC_PI_2), [0.0, 1.0, -2.0]),
            ((FRAC_PI_4, 3.0, FRAC_PI_3), [0.353553, 0.353553, -3.866025]),
            ((-2.5, 0.5, 2.0), [-1.134537, -0.847524, -1.409297]),
            ((PI, 1.0, 1.0), [-0.459698, 0.0, -1.841471]),
        ];
        for ((t, l1, l2), p) in cases {
            let tip = n.tip(t, l1, l2);
            assert_relative_eq!(tip, Vector3::from(p), epsilon = 5e-6);
            let (it, il1, il2) = n.ik(&tip).unwrap();
            assert_relative_eq!(n.tip(it, il1, il2), tip, epsilon = 1e-9);
            assert_relative_eq!(il1, l1, epsilon = 1e-9);
            assert_relative_eq!(il2, l2, epsilon = 1e-9);
        }
        assert!(n.ik(&Vector3::new(3.0, 0.0, -1.0)).is_err());
    }
}
