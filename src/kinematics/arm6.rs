//! The three-joint elbow robot (§2.4, Table 2.2) and the six-joint elbow manipulator with a
//! spherical wrist (§3.2, Table C.1): forward kinematics, closed-form inverse kinematics
//! with all eight branches, configuration flags (spec kinematics.md §3.3–3.4, §4.2–4.4).

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::kinematics::dh::{DhChain, DhRow};
use crate::kinematics::ik::{Config, IkError, SINGULAR_EPS, cos_from_sin, unit_range, wrap_all};

/// The three-joint elbow robot with link lengths a2 (upper arm) and d4 (forearm to gripper).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elbow3 {
    /// Upper arm length.
    pub a2: f64,
    /// Forearm length (elbow axis to gripper centre).
    pub d4: f64,
}

impl Elbow3 {
    /// Table 2.2 with the constant gripper row G.
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::revolute_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(0.0, self.a2, 0.0, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 0.0),
            DhRow::fixed_deg(0.0, 0.0, self.d4, 0.0),
        ])
    }

    /// IK from a full target matrix T = ⁰M_G(θ) (§3.1, eq. 3.1–3.17); T must be reachable by
    /// the three joints (spec K-A35).
    pub fn ik_from_matrix(&self, t: &Isometry3<f64>) -> [f64; 3] {
        let r = t.rotation.to_rotation_matrix();
        let (n, o, a) = (
            r.matrix().column(0),
            r.matrix().column(1),
            r.matrix().column(2),
        );
        let th1 = (-o.x).atan2(o.y);
        let (s1, c1) = th1.sin_cos();
        let p = t.translation.vector - self.d4 * a.into_owned();
        let th2 = (-p.z / self.a2).atan2((c1 * p.x + s1 * p.y) / self.a2);
        let th3 = (-n.z).atan2(a.z) - th2;
        wrap_all([th1, th2, th3])
    }

    /// θ1, θ2, θ3 placing the tool centre (or, for the six-joint robot, the wrist centre) at
    /// point `q` (§3.2 "solving for θ1/θ3/θ2", eq. 3.21–3.50, division-free θ2 of 3.43).
    /// `theta1_pref` is used when q lies on the base axis.
    pub fn ik_point(
        &self,
        q: &Vector3<f64>,
        shoulder: i8,
        elbow: i8,
        theta1_pref: f64,
    ) -> Result<[f64; 3], IkError> {
        arm_point(self.a2, self.d4, q, shoulder, elbow, theta1_pref)
    }
}

fn arm_point(
    a2: f64,
    d4: f64,
    q: &Vector3<f64>,
    shoulder: i8,
    elbow: i8,
    theta1_pref: f64,
) -> Result<[f64; 3], IkError> {
    let arm = ArmAngles::solve(a2, d4, q, shoulder, elbow, theta1_pref)?;
    Ok(wrap_all([arm.th1, arm.th2, arm.th3]))
}

/// θ1, θ2, θ3 of the arm sub-problem (spec §4.3) with the sines and cosines the wrist needs.
struct ArmAngles {
    th1: f64,
    th2: f64,
    th3: f64,
    s1: f64,
    c1: f64,
    /// sin(θ2 + θ3), cos(θ2 + θ3).
    s23: f64,
    c23: f64,
}

impl ArmAngles {
    /// Places the point `q` (wrist centre or tool centre) with flags shoulder, elbow; θ1 =
    /// `theta1_pref` when q lies on the base axis.
    fn solve(
        a2: f64,
        d4: f64,
        q: &Vector3<f64>,
        shoulder: i8,
        elbow: i8,
        theta1_pref: f64,
    ) -> Result<Self, IkError> {
        let sh = f64::from(shoulder);
        if !q.iter().all(|x| x.is_finite()) {
            return Err(IkError::Degenerate("non-finite target"));
        }
        let nq2 = q.norm_squared();
        if nq2.sqrt() < 1e-12 * (a2 + d4) {
            return Err(IkError::Degenerate("target at the shoulder: θ2 undefined"));
        }
        let rho = q.x.hypot(q.y);
        let (th1, s1, c1) = if rho < 1e-12 * (a2 + d4) {
            let (s, c) = theta1_pref.sin_cos();
            (theta1_pref, s, c)
        } else {
            let (c, s) = (sh * q.x / rho, sh * q.y / rho);
            (s.atan2(c), s, c)
        };
        let s3 = unit_range("s3", (nq2 - a2 * a2 - d4 * d4) / (2.0 * a2 * d4))?;
        let c3 = -sh * f64::from(elbow) * cos_from_sin(s3);
        let th3 = s3.atan2(c3);
        // θ2 = atan2(X, Z) − atan2(u, v) (eq. 3.43) as one atan2 of the rotated vector.
        let x = c1 * q.x + s1 * q.y;
        let (u, v) = (a2 + d4 * s3, d4 * c3);
        let (yy, xx) = (x * v - q.z * u, q.z * v + x * u);
        let th2 = yy.atan2(xx);
        let r = (yy * yy + xx * xx).sqrt();
        let (s2, c2) = if r > 0.0 {
            (yy / r, xx / r)
        } else {
            th2.sin_cos()
        };
        Ok(Self {
            th1,
            th2,
            th3,
            s1,
            c1,
            s23: s2 * c3 + c2 * s3,
            c23: c2 * c3 - s2 * s3,
        })
    }
}

/// The six-joint elbow manipulator with spherical wrist (Table C.1): a2, d4, d6.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elbow6 {
    /// Upper arm length.
    pub a2: f64,
    /// Forearm length (elbow axis to wrist centre).
    pub d4: f64,
    /// Wrist centre to flange.
    pub d6: f64,
}

/// Preferred values for joints that singular targets leave free.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Prefs6 {
    /// θ1 when the wrist centre is on the base axis.
    pub theta1: f64,
    /// θ4 when the wrist is singular (s5 = 0).
    pub theta4: f64,
}

impl Elbow6 {
    /// Table C.1 as a DH chain (base frame at the shoulder, spec §3.4).
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::revolute_deg(-90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(0.0, self.a2, 0.0, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, self.d4, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(0.0, 0.0, self.d6, 0.0),
        ])
    }

    /// Flange pose as the product of the six DH rows of Table C.1 (the same construction as
    /// [`crate::kinematics::arm7::Lbr7::fk`]).
    pub fn fk_dh(&self, q: &[f64; 6]) -> Isometry3<f64> {
        use crate::kinematics::dh::dh_transform;
        use std::f64::consts::FRAC_PI_2;
        let rows = [
            (-FRAC_PI_2, 0.0, 0.0),
            (0.0, self.a2, 0.0),
            (FRAC_PI_2, 0.0, 0.0),
            (-FRAC_PI_2, 0.0, self.d4),
            (FRAC_PI_2, 0.0, 0.0),
            (0.0, 0.0, self.d6),
        ];
        let mut m = Isometry3::identity();
        for (i, (alpha, a, d)) in rows.iter().enumerate() {
            m *= dh_transform(*alpha, *a, *d, q[i]);
        }
        m
    }

    /// Flange pose in closed form (spec §3.4: R06 = R03·R(z,θ4)R(y,θ5)R(z,θ6), p6 = w + d6·a).
    pub fn fk(&self, q: &[f64; 6]) -> Isometry3<f64> {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        let (s4, c4) = q[3].sin_cos();
        let (s5, c5) = q[4].sin_cos();
        let (s6, c6) = q[5].sin_cos();
        let r03 = Matrix3::new(
            c1 * c23,
            -s1,
            c1 * s23,
            s1 * c23,
            c1,
            s1 * s23,
            -s23,
            0.0,
            c23,
        );
        let r36 = Matrix3::new(
            c4 * c5 * c6 - s4 * s6,
            -c4 * c5 * s6 - s4 * c6,
            c4 * s5,
            s4 * c5 * c6 + c4 * s6,
            -s4 * c5 * s6 + c4 * c6,
            s4 * s5,
            -s5 * c6,
            s5 * s6,
            c5,
        );
        let r = r03 * r36;
        let x = self.a2 * c2 + self.d4 * s23;
        let w = Vector3::new(c1 * x, s1 * x, -self.a2 * s2 + self.d4 * c23);
        let p = w + self.d6 * r.column(2).into_owned();
        let [w, i, j, k] = crate::math::rotation::Quat::from_matrix(&r).0;
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, i, j, k)),
        )
    }

    /// The configuration flags of a joint vector (Ex. 3.5, spec §4.4).
    pub fn config(&self, q: &[f64; 6]) -> Config {
        let sgn = |v: f64| if v >= 0.0 { 1 } else { -1 };
        let shoulder = sgn(self.a2 * q[1].cos() + self.d4 * (q[1] + q[2]).sin());
        Config {
            shoulder,
            elbow: -shoulder * sgn(q[2].cos()),
            hand: sgn(q[4].sin()),
        }
    }

    /// Closed-form IK for the flange pose `t` (in the base frame) and flags `cfg`
    /// (§3.2, eq. 3.18–3.74; spec §4.4). At the wrist singularity s5 = 0 only θ4 + θ6 is
    /// determined (Remark 3.3): θ4 = `prefs.theta4`.
    pub fn ik(&self, t: &Isometry3<f64>, cfg: Config, prefs: Prefs6) -> Result<[f64; 6], IkError> {
        let tgt = Target::new(t, self.d6);
        let [up, down] = self.branch(&tgt, cfg.shoulder, cfg.elbow, prefs)?;
        Ok(if cfg.hand >= 0 { up } else { down })
    }

    /// All eight branches (fewer where the target is out of reach for some), in the order
    /// of [`Config::all`]. The arm solution of each (shoulder, elbow) pair is shared by its
    /// two hands, which differ by the wrist flip (θ4 + π, −θ5, θ6 + π).
    pub fn ik_all(&self, t: &Isometry3<f64>, prefs: Prefs6) -> Vec<(Config, [f64; 6])> {
        Config::all()
            .into_iter()
            .zip(self.ik_all_array(t, prefs))
            .filter_map(|(c, q)| q.map(|q| (c, q)))
            .collect()
    }

    /// As [`Self::ik_all`] without allocating: slot i holds the solution of `Config::all()[i]`.
    pub fn ik_all_array(&self, t: &Isometry3<f64>, prefs: Prefs6) -> [Option<[f64; 6]>; 8] {
        let tgt = Target::new(t, self.d6);
        let mut out = [None; 8];
        let mut i = 0;
        for shoulder in [1, -1] {
            for elbow in [1, -1] {
                if let Ok([up, down]) = self.branch(&tgt, shoulder, elbow, prefs) {
                    out[i] = Some(up);
                    out[i + 1] = Some(down);
                }
                i += 2;
            }
        }
        out
    }

    /// Both hand solutions of one (shoulder, elbow) arm branch.
    fn branch(
        &self,
        tgt: &Target,
        shoulder: i8,
        elbow: i8,
        prefs: Prefs6,
    ) -> Result<[[f64; 6]; 2], IkError> {
        let ArmAngles {
            th1,
            th2,
            th3,
            s1,
            c1,
            s23,
            c23,
        } = ArmAngles::solve(self.a2, self.d4, &tgt.wrist, shoulder, elbow, prefs.theta1)?;
        let [th4, th5, th6] = wrist(s1, c1, s23, c23, tgt, prefs.theta4);
        let up = wrap_all([th1, th2, th3, th4, th5, th6]);
        let down = if th5 == 0.0 || th5 == std::f64::consts::PI {
            up
        } else {
            let pi = std::f64::consts::PI;
            wrap_all([th1, th2, th3, th4 + pi, -th5, th6 + pi])
        };
        Ok([up, down])
    }
}

/// The target split into the columns of its rotation and the wrist centre `q = p − d6·a`.
struct Target {
    n: Vector3<f64>,
    o: Vector3<f64>,
    a: Vector3<f64>,
    wrist: Vector3<f64>,
}

impl Target {
    fn new(t: &Isometry3<f64>, d6: f64) -> Self {
        let r = t.rotation.to_rotation_matrix();
        let m = r.matrix();
        let a = m.column(2).into_owned();
        Self {
            n: m.column(0).into_owned(),
            o: m.column(1).into_owned(),
            a,
            wrist: t.translation.vector - d6 * a,
        }
    }
}

/// Wrist angles (hand = +1) of a ZYZ wrist from `M = (⁰M₃)⁻¹ T`, written out with the
/// closed-form entries of eq. 3.55–3.56 (m32 with `o_z`, spec K-A07).
fn wrist(s1: f64, c1: f64, s23: f64, c23: f64, t: &Target, theta4_pref: f64) -> [f64; 3] {
    let (n, o, a) = (&t.n, &t.o, &t.a);
    let m13 = c1 * c23 * a.x + s1 * c23 * a.y - s23 * a.z;
    let m23 = -s1 * a.x + c1 * a.y;
    let m33 = c1 * s23 * a.x + s1 * s23 * a.y + c23 * a.z;
    // |s5| from m13 = c4 s5, m23 = s4 s5: exact near s5 = 0, where √(1 − m33²) loses half the digits.
    let hyp = m13.hypot(m23);
    let m11 = c1 * c23 * n.x + s1 * c23 * n.y - s23 * n.z;
    let m21 = -s1 * n.x + c1 * n.y;
    if hyp > SINGULAR_EPS {
        // θ6 from the second row of R(z,θ4)ᵀ M = R(y,θ5) R(z,θ6), (s6, c6, 0): exact near
        // s5 = 0, where the book's atan2(m32, −m31) divides two round-off-sized numbers.
        let th4 = m23.atan2(m13);
        let (s4, c4) = th4.sin_cos();
        let m12 = c1 * c23 * o.x + s1 * c23 * o.y - s23 * o.z;
        let m22 = -s1 * o.x + c1 * o.y;
        [
            th4,
            hyp.atan2(m33),
            (c4 * m21 - s4 * m11).atan2(c4 * m22 - s4 * m12),
        ]
    } else {
        if m33 > 0.0 {
            // θ4 + θ6 = atan2(m21, m11).
            [theta4_pref, 0.0, m21.atan2(m11) - theta4_pref]
        } else {
            // θ5 = π [X]: θ4 − θ6 = atan2(−m21, −m11).
            [
                theta4_pref,
                std::f64::consts::PI,
                theta4_pref - (-m21).atan2(-m11),
            ]
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::math::wrap_angle;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    const A2: f64 = 400.0;
    const D4: f64 = 350.0;
    const D6: f64 = 100.0;

    fn robot() -> Elbow6 {
        Elbow6 {
            a2: A2,
            d4: D4,
            d6: D6,
        }
    }

    pub(crate) fn assert_angles_eq(a: &[f64], b: &[f64], tol: f64) {
        for (x, y) in a.iter().zip(b) {
            let d = wrap_angle(x - y).abs();
            assert!(d < tol, "{a:?} vs {b:?}");
        }
    }

    fn pose_close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol_len: f64) -> bool {
        (a.translation.vector - b.translation.vector).norm() < tol_len
            && a.rotation.angle_to(&b.rotation) < 1e-9
    }

    #[test]
    fn tv_k10_three_joint_fk() {
        let c = Elbow3 { a2: A2, d4: D4 }.chain();
        let p = |q: [f64; 3]| c.fk(&q).unwrap().translation.vector;
        assert_relative_eq!(
            p([0.0, 0.0, 0.0]),
            Vector3::new(400.0, 0.0, 350.0),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            p([FRAC_PI_2, 0.0, -FRAC_PI_2]),
            Vector3::new(0.0, 50.0, 0.0),
            epsilon = 1e-9
        );
        let r = c
            .fk(&[FRAC_PI_2, 0.0, -FRAC_PI_2])
            .unwrap()
            .rotation
            .to_rotation_matrix()
            .into_inner();
        assert_relative_eq!(
            r,
            Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            p([0.0, -FRAC_PI_2, FRAC_PI_2]),
            Vector3::new(0.0, 0.0, 750.0),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            p([0.0, -FRAC_PI_4, -FRAC_PI_4]),
            Vector3::new(-67.157287525, 0.0, 282.842712475),
            epsilon = 1e-8
        );
        assert_relative_eq!(
            p([0.3, -0.5, 0.4]),
            Vector3::new(301.973580423, 93.411374849, 540.021673289),
            epsilon = 1e-8
        );
    }

    #[test]
    fn tv_k11_three_joint_ik_from_matrix() {
        let e3 = Elbow3 { a2: A2, d4: D4 };
        let c = e3.chain();
        for q in [
            [0.0, 0.0, 0.0],
            [FRAC_PI_2, 0.0, -FRAC_PI_2],
            [0.0, -FRAC_PI_2, FRAC_PI_2],
            [0.0, -FRAC_PI_4, -FRAC_PI_4],
            [0.3, -0.5, 0.4],
        ] {
            let got = e3.ik_from_matrix(&c.fk(&q).unwrap());
            assert_angles_eq(&got, &q, 1e-9);
        }
    }

    fn q6() -> [f64; 6] {
        [0.3, -0.5, 0.4, 0.2, 0.7, 0.1]
    }

    #[test]
    fn tv_k12_six_joint_generic_pose_all_eight_branches() {
        let r = robot();
        let t = r.fk(&q6());
        let m = t.rotation.to_rotation_matrix().into_inner();
        assert_relative_eq!(
            m,
            Matrix3::new(
                0.677666135,
                -0.548873154,
                0.489394391,
                0.470304444,
                0.835095772,
                0.285357287,
                -0.565316141,
                0.036787388,
                0.824053608
            ),
            epsilon = 5e-9
        );
        assert_relative_eq!(
            t.translation.vector,
            Vector3::new(350.913019569, 121.947103529, 622.427034066),
            epsilon = 5e-9
        );
        // The chain, the DH product and the closed form agree.
        assert!(pose_close(&r.chain().fk(&q6()).unwrap(), &t, 1e-9));
        assert!(pose_close(&r.fk_dh(&q6()), &t, 1e-9));
        let expected: [[f64; 6]; 8] = [
            [
                0.3,
                -1.582465642,
                2.741592654,
                2.906518211,
                0.581762048,
                -2.690281306,
            ],
            [
                0.3,
                -1.582465642,
                2.741592654,
                -0.235074443,
                -0.581762048,
                0.451311347,
            ],
            [0.3, -0.5, 0.4, 0.2, 0.7, 0.1],
            [0.3, -0.5, 0.4, -2.941592654, -0.7, -3.041592654],
            [
                -2.841592654,
                -1.559127011,
                0.4,
                -0.235074443,
                0.581762048,
                -2.690281306,
            ],
            [
                -2.841592654,
                -1.559127011,
                0.4,
                2.906518211,
                -0.581762048,
                0.451311347,
            ],
            [
                -2.841592654,
                -2.641592654,
                2.741592654,
                -2.941592654,
                0.7,
                0.1,
            ],
            [
                -2.841592654,
                -2.641592654,
                2.741592654,
                0.2,
                -0.7,
                -3.041592654,
            ],
        ];
        let sols = r.ik_all(&t, Prefs6::default());
        assert_eq!(sols.len(), 8);
        for ((cfg, q), (want_cfg, want)) in sols.iter().zip(Config::all().iter().zip(expected)) {
            assert_eq!(cfg, want_cfg);
            assert_angles_eq(q, &want, 5e-9);
            assert!(pose_close(&r.fk(q), &t, 3e-12));
            assert_eq!(r.config(q), *cfg);
        }
        for i in 0..8 {
            for j in 0..i {
                let d: f64 = sols[i]
                    .1
                    .iter()
                    .zip(&sols[j].1)
                    .map(|(a, b)| wrap_angle(a - b).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(d > 2.5, "solutions {i} and {j} are {d} apart");
            }
        }
    }

    #[test]
    fn tv_k13_null_pose() {
        let r = robot();
        let t = r.fk(&[0.0; 6]);
        assert_relative_eq!(
            t.translation.vector,
            Vector3::new(400.0, 0.0, 450.0),
            epsilon = 1e-12
        );
        let q = r
            .ik(
                &t,
                Config {
                    shoulder: 1,
                    elbow: -1,
                    hand: 1,
                },
                Prefs6::default(),
            )
            .unwrap();
        assert_angles_eq(&q, &[0.0; 6], 1e-9);
    }

    #[test]
    fn tv_k14_wrist_singular_pose() {
        let r = robot();
        let t = r.fk(&[0.3, -0.5, 0.4, 0.25, 0.0, 0.35]);
        assert_relative_eq!(
            t.translation.vector,
            Vector3::new(292.436129847, 90.461095657, 639.522089817),
            epsilon = 5e-9
        );
        let q = r
            .ik(
                &t,
                Config {
                    shoulder: 1,
                    elbow: -1,
                    hand: 1,
                },
                Prefs6::default(),
            )
            .unwrap();
        assert_angles_eq(&q, &[0.3, -0.5, 0.4, 0.0, 0.0, 0.6], 1e-9);
        assert!(pose_close(&r.fk(&q), &t, 1e-9));
    }

    #[test]
    fn out_of_reach_is_a_typed_error() {
        let r = robot();
        let far = Isometry3::translation(2000.0, 0.0, 0.0);
        assert!(matches!(
            r.ik(&far, Config::all()[0], Prefs6::default()),
            Err(IkError::Unreachable { what: "s3", .. })
        ));
        assert!(r.ik_all(&far, Prefs6::default()).is_empty());
    }

    #[test]
    fn pt_k02_pt_k03_six_joint_round_trips() {
        let r = robot();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut tested = 0;
        while tested < 1000 {
            let q: [f64; 6] = std::array::from_fn(|_| rng.random_range(-PI..PI));
            if q[4].sin().abs() < 1e-3
                || q[2].cos().abs() < 1e-3
                || (A2 * q[1].cos() + D4 * (q[1] + q[2]).sin()).abs() < 1.0
            {
                continue;
            }
            tested += 1;
            let t = r.fk(&q);
            let sols = r.ik_all(&t, Prefs6::default());
            assert_eq!(sols.len(), 8);
            let mut found = false;
            for (cfg, s) in &sols {
                let back = r.fk(s);
                assert!((back.translation.vector - t.translation.vector).norm() < 1e-9 * 850.0);
                assert!(back.rotation.angle_to(&t.rotation) < 1e-12 * 1e3);
                assert_eq!(r.config(s), *cfg);
                found |= s
                    .iter()
                    .zip(&q)
                    .all(|(a, b)| wrap_angle(a - b).abs() < 1e-7);
            }
            assert!(found, "true q not among the solutions: {q:?}");
            for i in 0..8 {
                for j in 0..i {
                    let d = sols[i]
                        .1
                        .iter()
                        .zip(&sols[j].1)
                        .map(|(a, b)| wrap_angle(a - b).abs())
                        .fold(0.0, f64::max);
                    assert!(d > 1e-6);
                }
            }
            // Hand flip identity: (θ4+π, −θ5, θ6+π) gives the same pose.
            let flip = [q[0], q[1], q[2], q[3] + PI, -q[4], q[5] + PI];
            assert!(pose_close(&r.fk(&flip), &t, 1e-9));
            // Shoulder flip: (θ1+π, π−θ2, −π−θ3) puts the wrist centre at the same point.
            let w =
                |q: &[f64; 6]| r.fk(q).translation.vector - D6 * (r.fk(q).rotation * Vector3::z());
            let sflip = [q[0] + PI, PI - q[1], -PI - q[2], q[3], q[4], q[5]];
            assert!((w(&sflip) - w(&q)).norm() < 1e-9);
        }
    }

    #[test]
    fn pt_k05_singular_wrist_branches() {
        let r = robot();
        for th5 in [0.0, PI] {
            let q = [0.2, -0.7, 0.9, 0.4, th5, -0.3];
            let t = r.fk(&q);
            let cfg = r.config(&q);
            let s = r
                .ik(
                    &t,
                    cfg,
                    Prefs6 {
                        theta1: 0.0,
                        theta4: 0.4,
                    },
                )
                .unwrap();
            assert!(pose_close(&r.fk(&s), &t, 1e-9), "θ5 = {th5}: {s:?}");
        }
    }

    /// Issue 6 sibling: near the wrist singularity (|θ5| from 1e-12 to 1e-3) θ6 came from
    /// the ratio of two round-off-sized entries; every pose must still be reproduced.
    #[test]
    fn pt_near_singular_wrist_is_reproduced() {
        let r = robot();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(65);
        for i in 0..2000 {
            let mut q: [f64; 6] = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
            let tiny = 10f64.powf(rng.random_range(-12.0..-3.0));
            q[4] = if i % 2 == 0 { tiny } else { -tiny };
            let t = r.fk(&q);
            let sols = r.ik_all(&t, Prefs6::default());
            assert!(!sols.is_empty(), "{q:?}");
            for (_, s) in sols {
                let f = r.fk(&s);
                assert!(
                    // Below |θ5| = 1e-10 the wrist counts as singular: the flange moves by d6·θ5.
                    (f.translation.vector - t.translation.vector).norm() < 1e-7
                        && f.rotation.angle_to(&t.rotation) < 1e-9,
                    "{q:?} -> {s:?}"
                );
            }
        }
    }
}
