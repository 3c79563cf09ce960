//! The five-joint C-arm (§3.5, Fig. 1.10, Table 3.2, eq. 3.126–3.142, §4.1): forward
//! kinematics of the beam, geometric inverse kinematics, four-axis line targeting and the
//! compensating motion for CT acquisition (spec kinematics.md §3.7, §4.7–4.8, §5.1).

use nalgebra::{Matrix3, Vector3};

use crate::kinematics::dh::{DhChain, DhRow};
use crate::kinematics::ik::IkError;

/// A C-arm with offsets a4 = |O3O4| and a5 = |O4O5| (isocentric: both 0). Joints
/// (d1, θ2, d3, θ4, θ5): lift, wig-wag, horizontal arm, angulation, orbital rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CArm {
    /// Offset a4.
    pub a4: f64,
    /// Offset a5.
    pub a5: f64,
}

/// Beam geometry of a C-arm pose (frame 5 of Table 3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// O5, the midpoint between source and detector (the beam target point).
    pub center: Vector3<f64>,
    /// u = z5, the beam axis (unit; the detector lies at +u [A], spec K-A27).
    pub axis: Vector3<f64>,
    /// x5.
    pub x5: Vector3<f64>,
    /// y5 = z4, the orbital axis.
    pub orbital_axis: Vector3<f64>,
}

impl Beam {
    /// The x-ray source, `distance` before the beam centre along −u (the book does not say
    /// which end is which; medrob puts the detector at +u [A], spec K-A27).
    pub fn source(&self, distance: f64) -> Vector3<f64> {
        self.center - distance * self.axis
    }

    /// The detector centre, `distance` beyond the beam centre along +u.
    pub fn detector(&self, distance: f64) -> Vector3<f64> {
        self.center + distance * self.axis
    }

    /// Distance of a point from the beam axis (the line through O5 along u).
    pub fn axis_distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.center).cross(&self.axis).norm()
    }
}

/// One inverse solution `[d1, θ2, d3, θ4, θ5]`.
pub type CArmJoints = [f64; 5];

impl CArm {
    /// Table 3.2 as a DH chain: P R P R R, with θ3 = −90° constant and θ5 offset by +90°.
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::prismatic_deg(0.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::prismatic_deg(0.0, 0.0, 0.0, -90.0),
            DhRow::revolute_deg(90.0, self.a4, 0.0, 0.0),
            DhRow::revolute_deg(90.0, self.a5, 0.0, 90.0),
        ])
    }

    /// Beam frame in closed form (eq. 3.126).
    pub fn beam(&self, q: &CArmJoints) -> Beam {
        let [d1, t2, d3, t4, t5] = *q;
        let (s2, c2) = t2.sin_cos();
        let (s4, c4) = t4.sin_cos();
        let (s5, c5) = t5.sin_cos();
        let (a4, a5) = (self.a4, self.a5);
        Beam {
            center: Vector3::new(
                -a5 * c2 * s4 * s5 - a5 * s2 * c5 + a4 * c2 * s4 - s2 * d3,
                -a5 * s2 * s4 * s5 + a5 * c2 * c5 + a4 * s2 * s4 + c2 * d3,
                -a5 * c4 * s5 + a4 * c4 + d1,
            ),
            axis: Vector3::new(c2 * s4 * c5 - s2 * s5, s2 * s4 * c5 + c2 * s5, c4 * c5),
            x5: Vector3::new(-c2 * s4 * s5 - s2 * c5, -s2 * s4 * s5 + c2 * c5, -c4 * s5),
            orbital_axis: Vector3::new(-c2 * c4, -s2 * c4, s4),
        }
    }

    /// θ4, θ5 pointing the beam along `u` for a given θ2 (eq. 3.131–3.133 in the robust atan2
    /// form [X]). `branch = +1` is the book's c5 > 0 branch, −1 gives (θ4 + π, π − θ5), the
    /// same axis (spec K-A26/K-A37). u ∥ v (θ5 = ±90°) leaves θ4 free: `theta4_pref`.
    pub fn orientation(
        &self,
        theta2: f64,
        u: &Vector3<f64>,
        branch: i8,
        theta4_pref: f64,
    ) -> (f64, f64, bool) {
        let (s2, c2) = theta2.sin_cos();
        let v = Vector3::new(-s2, c2, 0.0);
        let w = Vector3::new(c2, s2, 0.0);
        let uv = u.dot(&v);
        let perp = (u - uv * v).norm();
        let degenerate = perp < 1e-12;
        let t4 = if degenerate {
            theta4_pref
        } else {
            u.dot(&w).atan2(u.z)
        };
        let t5 = uv.atan2(perp);
        if branch >= 0 {
            (t4, t5, degenerate)
        } else {
            (
                crate::math::wrap_angle(t4 + std::f64::consts::PI),
                crate::math::wrap_angle(std::f64::consts::PI - t5),
                degenerate,
            )
        }
    }

    /// The remaining joints for a given θ2 and orientation, and the residual
    /// `f(θ2) = O3·w` (zero for the right θ2): §4.7 with the signed d3 of K-A26.
    pub fn given_theta2(
        &self,
        p: &Vector3<f64>,
        u: &Vector3<f64>,
        theta2: f64,
        branch: i8,
        theta4_pref: f64,
    ) -> (CArmJoints, f64) {
        let (t4, t5, _) = self.orientation(theta2, u, branch, theta4_pref);
        let (s2, c2) = theta2.sin_cos();
        let (s4, c4) = t4.sin_cos();
        let (s5, c5) = t5.sin_cos();
        let v = Vector3::new(-s2, c2, 0.0);
        let w = Vector3::new(c2, s2, 0.0);
        let x4 = Vector3::new(c2 * s4, s2 * s4, c4);
        let x5 = Vector3::new(-c2 * s4 * s5 - s2 * c5, -s2 * s4 * s5 + c2 * c5, -c4 * s5);
        let o3 = p - self.a5 * x5 - self.a4 * x4;
        let d1 = o3.z;
        let d3 = (o3 - Vector3::new(0.0, 0.0, d1)).dot(&v);
        ([d1, theta2, d3, t4, t5], o3.dot(&w))
    }

    /// Inverse kinematics: joints placing the beam centre O5 at `p` with axis `u` (unit),
    /// θ2 searched in `theta2_range` (rad; typically ±10°, the wig-wag range) as a root of
    /// f(θ2) = O3·w: scan at 0.5°, refine by bisection (spec §4.7). Returns every root of
    /// both orientation branches, nearest to `theta2_near` first.
    pub fn ik(
        &self,
        p: &Vector3<f64>,
        u: &Vector3<f64>,
        theta2_range: (f64, f64),
        theta2_near: f64,
    ) -> Result<Vec<CArmJoints>, IkError> {
        let n = u.norm();
        if !(n > 0.0) {
            return Err(IkError::Degenerate("zero beam direction"));
        }
        let u = u / n;
        if self.a4 == 0.0 && self.a5 == 0.0 {
            // Isocentric closed form [X].
            let t2 = (-p.x).atan2(p.y);
            if t2 < theta2_range.0 || t2 > theta2_range.1 {
                return Err(IkError::NoRoot("θ2 outside its range"));
            }
            let mut out = Vec::new();
            for branch in [1, -1] {
                let (j, _) = self.given_theta2(p, &u, t2, branch, 0.0);
                out.push(j);
            }
            return Ok(out);
        }
        let step = 0.5f64.to_radians();
        let mut roots = Vec::new();
        for branch in [1i8, -1] {
            let f = |t: f64| self.given_theta2(p, &u, t, branch, 0.0).1;
            let mut a = theta2_range.0;
            let mut fa = f(a);
            while a < theta2_range.1 {
                let b = (a + step).min(theta2_range.1);
                let fb = f(b);
                if fa == 0.0 {
                    roots.push((a, branch));
                } else if fa * fb < 0.0 {
                    let (mut lo, mut hi, mut flo) = (a, b, fa);
                    for _ in 0..200 {
                        let mid = 0.5 * (lo + hi);
                        let fm = f(mid);
                        if fm == 0.0 || (hi - lo) < 1e-15 {
                            lo = mid;
                            hi = mid;
                            break;
                        }
                        if (fm < 0.0) == (flo < 0.0) {
                            lo = mid;
                            flo = fm;
                        } else {
                            hi = mid;
                        }
                    }
                    roots.push((0.5 * (lo + hi), branch));
                }
                a = b;
                fa = fb;
            }
            if fa == 0.0 {
                roots.push((theta2_range.1, branch));
            }
        }
        if roots.is_empty() {
            return Err(IkError::NoRoot("no θ2 in range places the beam centre"));
        }
        roots.sort_by(|x, y| {
            (x.0 - theta2_near)
                .abs()
                .total_cmp(&(y.0 - theta2_near).abs())
                .then(y.1.cmp(&x.1))
        });
        Ok(roots
            .into_iter()
            .map(|(t, b)| self.given_theta2(p, &u, t, b, 0.0).0)
            .collect())
    }

    /// Four-axis line targeting (Example 3.1, eq. 3.142): with θ2 fixed, (d1, d3, θ4, θ5) and
    /// λ such that the beam axis lies on the line through `q` (a point with z = 0) along `u`;
    /// the beam centre is then `q − λu`. Singular when s4·c5 = 0 (det[e_z, v, u] = −s4c5,
    /// spec K-A25), which includes the ordinary vertical C.
    pub fn line_targeting(
        &self,
        u: &Vector3<f64>,
        q: &Vector3<f64>,
        theta2: f64,
    ) -> Result<(CArmJoints, f64), IkError> {
        let u = u.normalize();
        let (t4, t5, deg) = self.orientation(theta2, &u, 1, 0.0);
        if deg {
            return Err(IkError::Degenerate("beam parallel to the angulation axis"));
        }
        let (s2, c2) = theta2.sin_cos();
        let (s4, c4) = t4.sin_cos();
        let (s5, c5) = t5.sin_cos();
        if (s4 * c5).abs() < 1e-9 {
            return Err(IkError::Degenerate(
                "line parallel to the reachable plane (s4·c5 = 0)",
            ));
        }
        let v = Vector3::new(-s2, c2, 0.0);
        let x4 = Vector3::new(c2 * s4, s2 * s4, c4);
        let x5 = Vector3::new(-c2 * s4 * s5 - s2 * c5, -s2 * s4 * s5 + c2 * c5, -c4 * s5);
        let m = Matrix3::from_columns(&[Vector3::z(), v, u]);
        let rhs = q - self.a4 * x4 - self.a5 * x5;
        let sol = m
            .lu()
            .solve(&rhs)
            .ok_or(IkError::Degenerate("singular line system"))?;
        Ok(([sol.x, theta2, sol.y, t4, t5], sol.z))
    }

    /// Compensating lift and arm motion that keeps O5 at (0, y_p, z_p) while the orbital
    /// joint turns to θ5 = t with angulation α (eq. 4.2, 4.4): returns (d1, d3). For α ≠ 0
    /// the beam centre still drifts along x: see [`Self::isocenter_drift`] (spec K-A24).
    pub fn ct_compensation(&self, t: f64, alpha: f64, y_p: f64, z_p: f64) -> (f64, f64) {
        (
            alpha.cos() * (self.a5 * t.sin() - self.a4) + z_p,
            -self.a5 * t.cos() + y_p,
        )
    }

    /// x-coordinate of O5 during the compensated tilted rotation of [`Self::ct_compensation`]:
    /// `sin α (a4 − a5 sin t)`, which d1 and d3 cannot remove when θ2 = 0 (spec K-A24).
    pub fn isocenter_drift(&self, t: f64, alpha: f64) -> f64 {
        alpha.sin() * (self.a4 - self.a5 * t.sin())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};

    fn carm() -> CArm {
        CArm {
            a4: 200.0,
            a5: 150.0,
        }
    }

    fn ten() -> (f64, f64) {
        (-10f64.to_radians(), 10f64.to_radians())
    }

    #[test]
    fn tv_k22_case_a_fk_inverse_and_line() {
        let c = carm();
        let q = [120.0, 0.0, 450.0, 0.35, -0.6];
        let b = c.beam(&q);
        let m = c.chain().fk(&q).unwrap();
        assert_relative_eq!(
            m.translation.vector,
            Vector3::new(97.6217614096, 573.8003422365, 387.4360023728),
            epsilon = 1e-9
        );
        assert_relative_eq!(b.center, m.translation.vector, epsilon = 1e-9);
        assert_relative_eq!(
            b.axis,
            Vector3::new(0.2830057728, -0.5646424734, 0.7752977556),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            b.x5,
            Vector3::new(0.1936146661, 0.8253356149, 0.530409732),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            b.orbital_axis,
            Vector3::new(-0.9393727128, 0.0, 0.3428978075),
            epsilon = 1e-9
        );
        let (j, f) = c.given_theta2(&b.center, &b.axis, 0.0, 1, 0.0);
        assert!(f.abs() < 1e-9);
        for (x, y) in j.iter().zip(q) {
            assert_relative_eq!(*x, y, epsilon = 1e-9);
        }
        let lambda0 = -b.center.z / b.axis.z;
        let qline = b.center + lambda0 * b.axis;
        assert_relative_eq!(
            qline,
            Vector3::new(-43.8034193797, 855.9665436546, 0.0),
            epsilon = 1e-8
        );
        let (jl, lambda) = c.line_targeting(&b.axis, &qline, 0.0).unwrap();
        assert_relative_eq!(jl[0], 120.0, epsilon = 1e-9);
        assert_relative_eq!(jl[2], 450.0, epsilon = 1e-9);
        assert_relative_eq!(lambda, -499.7254275285, epsilon = 1e-8);
        assert_relative_eq!(lambda, lambda0, epsilon = 1e-9);
    }

    #[test]
    fn tv_k23_case_b_theta2_root() {
        let c = carm();
        let q = [-80.0, 0.12, 520.0, -0.9, 0.45];
        let b = c.beam(&q);
        assert_relative_eq!(
            b.center,
            Vector3::new(-183.2177737489, 637.7197360882, 3.7651568755),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            b.axis,
            Vector3::new(-0.7523427414, 0.347399198, 0.5597268947),
            epsilon = 1e-9
        );
        let f = |t: f64| c.given_theta2(&b.center, &b.axis, t, 1, 0.0).1;
        assert_relative_eq!(f(-10f64.to_radians()), -153.222122809, epsilon = 1e-8);
        assert_relative_eq!(f(0.0), -64.563617988, epsilon = 1e-8);
        assert!(f(0.12).abs() < 1e-9);
        assert_relative_eq!(f(10f64.to_radians()), 30.003870351, epsilon = 1e-8);
        let sols = c.ik(&b.center, &b.axis, ten(), 0.0).unwrap();
        let s = sols[0];
        assert_relative_eq!(s[1], 0.12, epsilon = 1e-12);
        for (x, y) in s.iter().zip(q) {
            assert_relative_eq!(*x, y, epsilon = 1e-9);
        }
        let lambda0 = -b.center.z / b.axis.z;
        let qline = b.center + lambda0 * b.axis;
        assert_relative_eq!(
            qline,
            Vector3::new(-178.1569334138, 635.3828598521, 0.0),
            epsilon = 1e-8
        );
        let (jl, lambda) = c.line_targeting(&b.axis, &qline, 0.12).unwrap();
        assert_relative_eq!(jl[0], -80.0, epsilon = 1e-9);
        assert_relative_eq!(jl[2], 520.0, epsilon = 1e-9);
        assert_relative_eq!(lambda, -6.7267749879, epsilon = 1e-8);
    }

    #[test]
    fn source_detector_and_axis_distance() {
        let b = carm().beam(&[120.0, 0.0, 450.0, 0.35, -0.6]);
        assert_relative_eq!(
            (b.detector(500.0) - b.source(500.0)).norm(),
            1000.0,
            epsilon = 1e-9
        );
        assert_relative_eq!(
            (b.detector(500.0) - b.source(500.0)).normalize(),
            b.axis,
            epsilon = 1e-12
        );
        assert!(b.axis_distance(&b.source(300.0)) < 1e-9);
        assert_relative_eq!(
            b.axis_distance(&(b.center + 7.0 * b.x5)),
            7.0,
            epsilon = 1e-9
        );
    }

    #[test]
    fn pt_out_of_reach_targets_are_typed_errors() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(33);
        let c = carm();
        for _ in 0..1000 {
            // Beam centres 5–10 m away cannot be reached with d3 ∈ any range inside ±10° wig-wag.
            let ang: f64 = rng.random_range(-3.1..3.1);
            let r: f64 = rng.random_range(5000.0..10000.0);
            let p = Vector3::new(r * ang.cos(), r * ang.sin(), 100.0);
            match c.ik(&p, &Vector3::z(), ten(), 0.0) {
                Ok(sols) => {
                    // Any root found must really place the beam there (the C-arm has no range limit on d3 here).
                    for s in sols {
                        assert!(c.beam(&s).axis_distance(&p) < 1e-6);
                    }
                }
                Err(e) => assert!(matches!(e, IkError::NoRoot(_))),
            }
        }
    }

    #[test]
    fn tv_k23b_orientation_branch() {
        let c = carm();
        let a = c.beam(&[0.0, 0.1, 400.0, 0.5, 0.3]).axis;
        let b = c
            .beam(&[
                0.0,
                0.1,
                400.0,
                0.5 + std::f64::consts::PI,
                std::f64::consts::PI - 0.3,
            ])
            .axis;
        assert_relative_eq!(a, b, epsilon = 1e-12);
        let (t4, t5, _) = c.orientation(0.1, &a, -1, 0.0);
        assert_relative_eq!(c.beam(&[0.0, 0.1, 400.0, t4, t5]).axis, a, epsilon = 1e-12);
    }

    #[test]
    fn tv_k23c_line_system_determinant() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let c = carm();
        for _ in 0..100 {
            let (t2, t4, t5) = (
                rng.random_range(-0.2..0.2),
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.4..1.4),
            );
            let u = c.beam(&[0.0, t2, 400.0, t4, t5]).axis;
            let m =
                Matrix3::from_columns(&[Vector3::z(), Vector3::new(-t2.sin(), t2.cos(), 0.0), u]);
            assert_relative_eq!(m.determinant(), -t4.sin() * t5.cos(), epsilon = 3e-15);
        }
        let u = c.beam(&[0.0, 0.0, 400.0, 0.0, 0.3]).axis;
        assert!(matches!(
            c.line_targeting(&u, &Vector3::new(0.0, 500.0, 0.0), 0.0),
            Err(IkError::Degenerate(_))
        ));
    }

    #[test]
    fn tv_k24_tv_k25_ct_motion() {
        let c = carm();
        for k in 0..=36 {
            let t = (10.0 * k as f64).to_radians();
            let (d1, d3) = c.ct_compensation(t, 0.0, 500.0, 300.0);
            assert_relative_eq!(
                c.beam(&[d1, 0.0, d3, 0.0, t]).center,
                Vector3::new(0.0, 500.0, 300.0),
                epsilon = 1e-12
            );
            let alpha = 0.4;
            let (d1, d3) = c.ct_compensation(t, alpha, 500.0, 300.0);
            let o = c.beam(&[d1, 0.0, d3, alpha, t]).center;
            assert_relative_eq!(
                o,
                Vector3::new(c.isocenter_drift(t, alpha), 500.0, 300.0),
                epsilon = 1e-12
            );
            assert_relative_eq!(
                o.x,
                alpha.sin() * (200.0 - 150.0 * t.sin()),
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn tv_k40_imaging_directions() {
        let c = CArm { a4: 0.0, a5: 0.0 };
        let u = |t4: f64, t5: f64| c.beam(&[0.0, 0.0, 0.0, t4, t5]).axis;
        let r90 = std::f64::consts::FRAC_PI_2;
        assert_relative_eq!(u(0.0, 0.0), Vector3::z(), epsilon = 1e-15);
        assert_relative_eq!(u(0.0, r90), Vector3::y(), epsilon = 1e-15);
        assert_relative_eq!(u(r90, 0.0), Vector3::x(), epsilon = 1e-15);
        // The lateral view is the u ∥ v degenerate case of the inverse.
        assert!(c.orientation(0.0, &Vector3::y(), 1, 0.0).2);
    }

    #[test]
    fn pt_k11_pt_k12_carm_round_trips() {
        let c = carm();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..1000 {
            let q = [
                rng.random_range(-200.0..200.0),
                rng.random_range(-10f64..10.0).to_radians(),
                rng.random_range(300.0..800.0),
                rng.random_range(-3.1..3.1),
                rng.random_range(-80f64..80.0).to_radians(),
            ];
            let b = c.beam(&q);
            let sols = c.ik(&b.center, &b.axis, ten(), q[1]).unwrap();
            let s = sols[0];
            for (x, y) in s.iter().zip(q) {
                assert!(
                    (x - y).abs() < 1e-7 || (crate::math::wrap_angle(x - y)).abs() < 1e-9,
                    "{s:?} vs {q:?}"
                );
            }
            if (q[3].sin() * q[4].cos()).abs() > 0.05 {
                let l0 = -b.center.z / b.axis.z;
                if l0.is_finite() {
                    let (j, l) = c
                        .line_targeting(&b.axis, &(b.center + l0 * b.axis), q[1])
                        .unwrap();
                    assert!(
                        (j[0] - q[0]).abs() < 1e-6
                            && (j[2] - q[2]).abs() < 1e-6
                            && (l - l0).abs() < 1e-6
                    );
                }
            }
        }
        // Isocentric closed form.
        let iso = CArm { a4: 0.0, a5: 0.0 };
        let q = [50.0, 0.05, 600.0, 0.7, -0.4];
        let b = iso.beam(&q);
        let s = iso.ik(&b.center, &b.axis, ten(), 0.0).unwrap()[0];
        for (x, y) in s.iter().zip(q) {
            assert_relative_eq!(*x, y, epsilon = 1e-9);
        }
    }
}
