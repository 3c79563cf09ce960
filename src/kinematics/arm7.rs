//! The seven-joint DLR/KUKA-type arm (§3.3, Tables 3.1/3.3, App. D): forward kinematics and
//! closed-form inverse kinematics with the redundancy parameter Δ, following spec
//! kinematics.md §4.5 — with the book's θ2 sign corrected (K-A01), the wrist-singular
//! fallback corrected (K-A02), the second θ3 branch added (K-A03) and infeasible Δ reported
//! (K-A04).

use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::kinematics::dh::{DhChain, DhRow, dh_transform};
use crate::kinematics::ik::{Config, IkError, SINGULAR_EPS, cos_from_sin, unit_range, wrap_all};

/// The seven-joint arm: d1 (base to shoulder), d3 (upper arm), d5 (forearm), d7 (wrist to
/// flange); all a_i = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lbr7 {
    /// Base to shoulder.
    pub d1: f64,
    /// Shoulder to elbow.
    pub d3: f64,
    /// Elbow to wrist.
    pub d5: f64,
    /// Wrist to flange.
    pub d7: f64,
}

/// Flags of one seven-joint solution: the six-joint flags plus the θ3 branch `b3` (sign of
/// cos θ3; the book generates only +1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Config7 {
    /// Shoulder, elbow (k = shoulder·elbow = sign sin θ4) and hand (sign sin θ6).
    pub flags: Config,
    /// Sign of cos θ3.
    pub b3: i8,
}

/// Preferred values for joints a singular target leaves free.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Prefs7 {
    /// θ3 when the elbow is stretched (sin θ4 = 0, spec K-A34).
    pub theta3: f64,
    /// θ5 when the wrist is singular (sin θ6 = 0).
    pub theta5: f64,
}

impl Lbr7 {
    /// The lengths of Table 3.3 in metres (d1 = 0.340, d3 = d5 = 0.400, d7 = 0.111).
    pub const TABLE_3_3_M: Lbr7 = Lbr7 {
        d1: 0.340,
        d3: 0.400,
        d5: 0.400,
        d7: 0.111,
    };

    /// Table 3.1 (= D.1) as a DH chain.
    pub fn chain(&self) -> DhChain {
        DhChain::new(vec![
            DhRow::revolute_deg(-90.0, 0.0, self.d1, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, self.d3, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(-90.0, 0.0, self.d5, 0.0),
            DhRow::revolute_deg(90.0, 0.0, 0.0, 0.0),
            DhRow::revolute_deg(0.0, 0.0, self.d7, 0.0),
        ])
    }

    /// Flange pose: the product of the seven DH rows.
    pub fn fk(&self, q: &[f64; 7]) -> Isometry3<f64> {
        let alphas = [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 0.0];
        let ds = [self.d1, 0.0, self.d3, 0.0, self.d5, 0.0, self.d7];
        let mut m = Isometry3::identity();
        for i in 0..7 {
            m *= dh_transform(alphas[i] * std::f64::consts::FRAC_PI_2, 0.0, ds[i], q[i]);
        }
        m
    }

    /// The Δ that reproduces a joint vector (spec §4.5): `Δ = θ1 − atan2(q_y, q_x)` of the
    /// wrist centre, with the flags shoulder = +1, elbow = sign sin θ4, hand = sign sin θ6,
    /// b3 = sign cos θ3.
    pub fn delta_of(&self, q: &[f64; 7]) -> (f64, Config7) {
        let t = self.fk(q);
        let a = t.rotation * Vector3::z();
        let w = t.translation.vector - self.d7 * a;
        let sgn = |v: f64| if v >= 0.0 { 1 } else { -1 };
        (
            crate::math::wrap_angle(q[0] - w.y.atan2(w.x)),
            Config7 {
                flags: Config {
                    shoulder: 1,
                    elbow: sgn(q[3].sin()),
                    hand: sgn(q[5].sin()),
                },
                b3: sgn(q[2].cos()),
            },
        )
    }

    /// Closed-form IK of the flange pose `t` for redundancy parameter `delta` (offset of
    /// joint 1 from the wrist-centre azimuth, Fig. 3.16) and flags `cfg`.
    pub fn ik(
        &self,
        t: &Isometry3<f64>,
        delta: f64,
        cfg: Config7,
        prefs: Prefs7,
    ) -> Result<[f64; 7], IkError> {
        let tgt = Target7::new(t, self.d7);
        // Δ enters θ1 both through its sine and cosine and added to an angle: wrapped first,
        // a huge Δ (1e300°) cannot lose the small angle it is added to.
        let delta = crate::math::wrap_angle(delta);
        let (sd, cd) = delta.sin_cos();
        let [up, down] = self.branch(
            &tgt,
            delta,
            sd,
            cd,
            cfg.flags.shoulder,
            cfg.flags.elbow,
            cfg.b3,
            prefs,
        )?;
        Ok(if cfg.flags.hand >= 0 { up } else { down })
    }

    /// Every solution for one Δ: shoulder × elbow × b3 × hand (up to 16; spec §4.5 notes that
    /// shoulder = −1 at Δ equals shoulder = +1 at Δ + π). Each arm branch is solved once and
    /// gives both hands by the wrist flip (θ5 + π, −θ6, θ7 + π).
    pub fn ik_all(
        &self,
        t: &Isometry3<f64>,
        delta: f64,
        prefs: Prefs7,
    ) -> Vec<(Config7, [f64; 7])> {
        Self::configs()
            .into_iter()
            .zip(self.ik_all_array(t, delta, prefs))
            .filter_map(|(c, q)| q.map(|q| (c, q)))
            .collect()
    }

    /// The 16 flag combinations in the order of [`Self::ik_all_array`]: shoulder, elbow, b3,
    /// hand (outermost first).
    pub fn configs() -> [Config7; 16] {
        let mut out = [Config7 {
            flags: Config {
                shoulder: 1,
                elbow: 1,
                hand: 1,
            },
            b3: 1,
        }; 16];
        let mut i = 0;
        for shoulder in [1, -1] {
            for elbow in [1, -1] {
                for b3 in [1, -1] {
                    for hand in [1, -1] {
                        out[i] = Config7 {
                            flags: Config {
                                shoulder,
                                elbow,
                                hand,
                            },
                            b3,
                        };
                        i += 1;
                    }
                }
            }
        }
        out
    }

    /// As [`Self::ik_all`] without allocating: slot i holds the solution of `Self::configs()[i]`.
    pub fn ik_all_array(
        &self,
        t: &Isometry3<f64>,
        delta: f64,
        prefs: Prefs7,
    ) -> [Option<[f64; 7]>; 16] {
        let tgt = Target7::new(t, self.d7);
        // Δ enters θ1 both through its sine and cosine and added to an angle: wrapped first,
        // a huge Δ (1e300°) cannot lose the small angle it is added to.
        let delta = crate::math::wrap_angle(delta);
        let (sd, cd) = delta.sin_cos();
        let mut out = [None; 16];
        for (si, shoulder) in [1i8, -1].into_iter().enumerate() {
            let Ok(part) = self.shoulder_part(&tgt, delta, sd, cd, shoulder) else {
                continue;
            };
            for (ei, elbow) in [1i8, -1].into_iter().enumerate() {
                let s4 = f64::from(shoulder * elbow) * cos_from_sin(part.4);
                let th4 = s4.atan2(part.4);
                for (bi, b3) in [1i8, -1].into_iter().enumerate() {
                    if let Ok([up, down]) = self.finish(&tgt, part, s4, th4, b3, prefs) {
                        let i = 8 * si + 4 * ei + 2 * bi;
                        out[i] = Some(up);
                        out[i + 1] = Some(down);
                    }
                }
            }
        }
        out
    }

    /// Steps 2–3 of spec §4.5 for one shoulder flag: θ1 (with sin, cos), q′ = (⁰M₁)⁻¹ q and
    /// cos θ4 (unreachable if |c4| > 1).
    fn shoulder_part(
        &self,
        tgt: &Target7,
        delta: f64,
        sd: f64,
        cd: f64,
        shoulder: i8,
    ) -> Result<(f64, f64, f64, Vector3<f64>, f64), IkError> {
        let (d1, d3, d5) = (self.d1, self.d3, self.d5);
        let sh = f64::from(shoulder);
        let q = &tgt.wrist;
        if !q.iter().all(|x| x.is_finite()) || !delta.is_finite() {
            return Err(IkError::Degenerate(
                "non-finite target or redundancy parameter",
            ));
        }
        // hypot: (q_x² + q_y²) overflows for a target 1e155 away and gave θ1 from 0/∞.
        let rho = q.x.hypot(q.y);
        // θ1 = atan2(sh q_y, sh q_x) + Δ, with its sine and cosine by the addition formula.
        let on_axis = rho < 1e-12 * (d1 + d3 + d5);
        let (sa, ca) = if on_axis {
            (0.0, 1.0)
        } else {
            (sh * q.y / rho, sh * q.x / rho)
        };
        let (s1, c1) = (sa * cd + ca * sd, ca * cd - sa * sd);
        let th1 = if on_axis { delta } else { sa.atan2(ca) + delta };
        let qp = Vector3::new(c1 * q.x + s1 * q.y, d1 - q.z, -s1 * q.x + c1 * q.y);
        let c4 = unit_range(
            "c4",
            (qp.norm_squared() - d3 * d3 - d5 * d5) / (2.0 * d3 * d5),
        )?;
        Ok((th1, s1, c1, qp, c4))
    }

    /// Both hand solutions of one (shoulder, elbow, b3) arm branch (spec §4.5 steps 2–8).
    #[allow(clippy::too_many_arguments)]
    fn branch(
        &self,
        tgt: &Target7,
        delta: f64,
        sd: f64,
        cd: f64,
        shoulder: i8,
        elbow: i8,
        b3: i8,
        prefs: Prefs7,
    ) -> Result<[[f64; 7]; 2], IkError> {
        let part = self.shoulder_part(tgt, delta, sd, cd, shoulder)?;
        let k = f64::from(shoulder * elbow);
        let s4 = k * cos_from_sin(part.4);
        self.finish(tgt, part, s4, s4.atan2(part.4), b3, prefs)
    }

    /// Steps 6–8 of spec §4.5: θ3 for the branch b3, the corrected θ2, and the wrist.
    fn finish(
        &self,
        tgt: &Target7,
        part: (f64, f64, f64, Vector3<f64>, f64),
        s4: f64,
        th4: f64,
        b3: i8,
        prefs: Prefs7,
    ) -> Result<[[f64; 7]; 2], IkError> {
        let (d3, d5) = (self.d3, self.d5);
        let (th1, s1, c1, qp, c4) = part;
        // Stretched elbow (K-A34) when |c4| = 1 up to round-off: √(1 − c4²) would turn the
        // round-off of c4 into a spurious sin θ4 of 1e-8.
        let stretched = 1.0 - c4.abs() < 1e-13 || s4.abs() <= SINGULAR_EPS;
        let (s4, th4) = if stretched {
            (0.0, if c4 > 0.0 { 0.0 } else { std::f64::consts::PI })
        } else {
            (s4, th4)
        };
        let (th3, s3, c3) = if !stretched {
            let s3 = qp.z / (s4 * d5);
            if !s3.is_finite() || s3.abs() > 1.0 + 1e-12 {
                return Err(IkError::InfeasibleDelta { s3 });
            }
            let s3 = s3.clamp(-1.0, 1.0);
            let c3 = f64::from(b3) * cos_from_sin(s3);
            (s3.atan2(c3), s3, c3)
        } else {
            let (s, c) = prefs.theta3.sin_cos();
            (prefs.theta3, s, c)
        };
        // Corrected θ2 (K-A01): θ2 = atan2(q′_y, q′_x) + atan2(v, u), as one atan2.
        let (u, v) = (c3 * s4 * d5, c4 * d5 + d3);
        let (yy, xx) = (qp.y * u + qp.x * v, qp.x * u - qp.y * v);
        let th2 = yy.atan2(xx);
        let r = (yy * yy + xx * xx).sqrt();
        let (s2, c2) = if r > 0.0 {
            (yy / r, xx / r)
        } else {
            th2.sin_cos()
        };
        // R04 = Π R(z, θi) R(x, ±90°), then M = R04ᵀ R.
        let a_minus = |s: f64, c: f64| Matrix3::new(c, 0.0, -s, s, 0.0, c, 0.0, -1.0, 0.0);
        let a_plus = |s: f64, c: f64| Matrix3::new(c, 0.0, s, s, 0.0, -c, 0.0, 1.0, 0.0);
        let r04 = a_minus(s1, c1) * a_plus(s2, c2) * a_minus(s3, c3) * a_plus(s4, c4);
        let m = r04.transpose() * tgt.rotation;
        let hyp = m[(0, 2)].hypot(m[(1, 2)]);
        let (th5, th6, th7) = if hyp > SINGULAR_EPS {
            // θ7 from the second row of R(z,θ5)ᵀ M = R(y,θ6) R(z,θ7), (s7, c7, 0): exact near
            // s6 = 0, where atan2(m32, −m31) divides two round-off-sized numbers.
            let th5 = m[(1, 2)].atan2(m[(0, 2)]);
            let (s5, c5) = th5.sin_cos();
            (
                th5,
                hyp.atan2(m[(2, 2)]),
                (c5 * m[(1, 0)] - s5 * m[(0, 0)]).atan2(c5 * m[(1, 1)] - s5 * m[(0, 1)]),
            )
        } else if m[(2, 2)] > 0.0 {
            // K-A02: θ5 + θ7 = atan2(m21, m11), not θ5 = θ7 = 0.
            (prefs.theta5, 0.0, m[(1, 0)].atan2(m[(0, 0)]) - prefs.theta5)
        } else {
            (
                prefs.theta5,
                std::f64::consts::PI,
                prefs.theta5 - (-m[(1, 0)]).atan2(-m[(0, 0)]),
            )
        };
        let up = wrap_all([th1, th2, th3, th4, th5, th6, th7]);
        let down = if hyp > SINGULAR_EPS {
            let pi = std::f64::consts::PI;
            wrap_all([th1, th2, th3, th4, th5 + pi, -th6, th7 + pi])
        } else {
            up
        };
        Ok([up, down])
    }

    /// The intervals of Δ ∈ [−π, π] for which flags `cfg` give a solution within `limits`
    /// (Remark 3.5: the null-space can be fragmented). Δ is sampled every `step` rad and each
    /// interval edge refined by bisection to 1e-9 rad (spec §4.5 API [A]).
    pub fn feasible_delta_intervals(
        &self,
        t: &Isometry3<f64>,
        cfg: Config7,
        limits: &[(f64, f64); 7],
        step: f64,
    ) -> Vec<(f64, f64)> {
        use std::f64::consts::PI;
        let ok = |d: f64| {
            self.ik(t, d, cfg, Prefs7::default())
                .map(|q| {
                    q.iter()
                        .zip(limits)
                        .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
                })
                .unwrap_or(false)
        };
        let refine = |mut good: f64, mut bad: f64| {
            for _ in 0..60 {
                let mid = 0.5 * (good + bad);
                if ok(mid) {
                    good = mid
                } else {
                    bad = mid
                }
                if (good - bad).abs() < 1e-9 {
                    break;
                }
            }
            good
        };
        let n = ((2.0 * PI) / step).ceil().max(1.0) as usize;
        let samples: Vec<(f64, bool)> = (0..=n)
            .map(|i| {
                let d = -PI + 2.0 * PI * i as f64 / n as f64;
                (d, ok(d))
            })
            .collect();
        let mut out = Vec::new();
        let mut start: Option<f64> = None;
        for w in 0..samples.len() {
            let (d, good) = samples[w];
            match (start, good) {
                (None, true) => {
                    start = Some(if w == 0 {
                        d
                    } else {
                        refine(d, samples[w - 1].0)
                    })
                }
                (Some(s), false) => {
                    out.push((s, refine(samples[w - 1].0, d)));
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            out.push((s, PI));
        }
        out
    }
}

/// The target's rotation and wrist centre `q = p − d7·a`.
struct Target7 {
    rotation: Matrix3<f64>,
    wrist: Vector3<f64>,
}

impl Target7 {
    fn new(t: &Isometry3<f64>, d7: f64) -> Self {
        let rotation = t.rotation.to_rotation_matrix().into_inner();
        let a = rotation.column(2).into_owned();
        Self {
            rotation,
            wrist: t.translation.vector - d7 * a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::arm6::tests::assert_angles_eq;
    use crate::kinematics::ik::IkError;
    use crate::math::wrap_angle;
    use approx::assert_relative_eq;
    use rand::{RngExt, SeedableRng};
    use std::f64::consts::PI;

    fn robot() -> Lbr7 {
        Lbr7 {
            d1: 340.0,
            d3: 400.0,
            d5: 400.0,
            d7: 111.0,
        }
    }

    fn q7() -> [f64; 7] {
        [0.3, -0.5, 0.4, 0.9, 0.2, 0.7, 0.1]
    }

    fn close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol: f64) -> bool {
        (a.translation.vector - b.translation.vector).norm() < tol
            && a.rotation.angle_to(&b.rotation) < 1e-9
    }

    fn c7(shoulder: i8, elbow: i8, hand: i8) -> Config7 {
        Config7 {
            flags: Config {
                shoulder,
                elbow,
                hand,
            },
            b3: 1,
        }
    }

    #[test]
    fn tv_k17_seven_joint_generic_pose_at_the_reproducing_delta_and_at_zero() {
        let r = robot();
        let t = r.fk(&q7());
        assert_relative_eq!(
            t.rotation.to_rotation_matrix().into_inner(),
            Matrix3::new(
                0.260490847,
                -0.769017982,
                0.583742976,
                0.299967065,
                0.639158518,
                0.708163928,
                -0.91769509,
                -0.009366554,
                0.39717501
            ),
            epsilon = 5e-9
        );
        assert_relative_eq!(
            t.translation.vector,
            Vector3::new(-26.394478581, 178.119064148, 1091.685728103),
            epsilon = 5e-9
        );
        let a = t.rotation * Vector3::z();
        assert_relative_eq!(
            t.translation.vector - 111.0 * a,
            Vector3::new(-91.18994896, 99.51286816, 1047.599301954),
            epsilon = 5e-8
        );
        let (delta, cfg) = r.delta_of(&q7());
        assert_relative_eq!(delta, -2.012578769110393, epsilon = 1e-12);
        assert_eq!(cfg, c7(1, 1, 1));

        let at_delta: [(Config7, [f64; 7]); 8] = [
            (c7(1, 1, 1), [0.3, -0.5, 0.4, 0.9, 0.2, 0.7, 0.1]),
            (
                c7(1, 1, -1),
                [0.3, -0.5, 0.4, 0.9, -2.941592654, -0.7, -3.041592654],
            ),
            (
                c7(1, -1, 1),
                [
                    0.3,
                    0.337248053,
                    -0.4,
                    -0.9,
                    0.775001155,
                    1.453403248,
                    0.536008884,
                ],
            ),
            (
                c7(1, -1, -1),
                [
                    0.3,
                    0.337248053,
                    -0.4,
                    -0.9,
                    -2.366591498,
                    -1.453403248,
                    -2.605583769,
                ],
            ),
            (
                c7(-1, 1, 1),
                [-2.841592654, 0.5, 0.4, -0.9, -2.941592654, 0.7, 0.1],
            ),
            (
                c7(-1, 1, -1),
                [-2.841592654, 0.5, 0.4, -0.9, 0.2, -0.7, -3.041592654],
            ),
            (
                c7(-1, -1, 1),
                [
                    -2.841592654,
                    -0.337248053,
                    -0.4,
                    0.9,
                    -2.366591498,
                    1.453403248,
                    0.536008884,
                ],
            ),
            (
                c7(-1, -1, -1),
                [
                    -2.841592654,
                    -0.337248053,
                    -0.4,
                    0.9,
                    0.775001155,
                    -1.453403248,
                    -2.605583769,
                ],
            ),
        ];
        for (cfg, want) in at_delta {
            let q = r.ik(&t, delta, cfg, Prefs7::default()).unwrap();
            assert_angles_eq(&q, &want, 5e-9);
            assert!(close(&r.fk(&q), &t, 1e-9));
        }
        let at_zero: [(Config7, [f64; 6]); 8] = [
            (
                c7(1, 1, 1),
                [
                    2.312578769,
                    -0.26151285,
                    0.9,
                    -1.717342958,
                    1.164670429,
                    0.687469471,
                ],
            ),
            (
                c7(1, 1, -1),
                [
                    2.312578769,
                    -0.26151285,
                    0.9,
                    1.424249696,
                    -1.164670429,
                    -2.454123183,
                ],
            ),
            (
                c7(1, -1, 1),
                [
                    2.312578769,
                    0.63848715,
                    -0.9,
                    -1.326991089,
                    1.21253295,
                    -0.287115577,
                ],
            ),
            (
                c7(1, -1, -1),
                [
                    2.312578769,
                    0.63848715,
                    -0.9,
                    1.814601565,
                    -1.21253295,
                    2.854477076,
                ],
            ),
            (
                c7(-1, 1, 1),
                [
                    -0.829013884,
                    0.26151285,
                    -0.9,
                    1.424249696,
                    1.164670429,
                    0.687469471,
                ],
            ),
            (
                c7(-1, 1, -1),
                [
                    -0.829013884,
                    0.26151285,
                    -0.9,
                    -1.717342958,
                    -1.164670429,
                    -2.454123183,
                ],
            ),
            (
                c7(-1, -1, 1),
                [
                    -0.829013884,
                    -0.63848715,
                    0.9,
                    1.814601565,
                    1.21253295,
                    -0.287115577,
                ],
            ),
            (
                c7(-1, -1, -1),
                [
                    -0.829013884,
                    -0.63848715,
                    0.9,
                    -1.326991089,
                    -1.21253295,
                    2.854477076,
                ],
            ),
        ];
        for (cfg, w) in at_zero {
            let q = r.ik(&t, 0.0, cfg, Prefs7::default()).unwrap();
            assert_angles_eq(&q, &[w[0], w[1], 0.0, w[2], w[3], w[4], w[5]], 5e-9);
            assert!(close(&r.fk(&q), &t, 1e-9));
        }
    }

    #[test]
    fn tv_k17_the_books_theta2_sign_misses_by_a_metre() {
        // Spec K-A01: eq. 3.120 as printed, θ2 = atan2(k q′_y, k q′_x) − atan2(k v, u_book)
        // with u_book = c3 |S4| d5, puts the flange 1042–1253 mm away for this T.
        let r = robot();
        let t = r.fk(&q7());
        let (d1, d3, d5) = (r.d1, r.d3, r.d5);
        let mut worst: f64 = 0.0;
        let mut best = f64::INFINITY;
        for delta in [-2.012578769110393, 0.0] {
            for (cfg, q) in r
                .ik_all(&t, delta, Prefs7::default())
                .into_iter()
                .filter(|(c, _)| c.b3 == 1)
            {
                let k = f64::from(cfg.flags.shoulder * cfg.flags.elbow);
                let w = t.translation.vector - r.d7 * (t.rotation * Vector3::z());
                let (s1, c1) = q[0].sin_cos();
                let qp = Vector3::new(c1 * w.x + s1 * w.y, d1 - w.z, -s1 * w.x + c1 * w.y);
                let (s4, c4) = q[3].sin_cos();
                let (u_book, v) = (q[2].cos() * s4.abs() * d5, c4 * d5 + d3);
                let mut book = q;
                book[1] = (k * qp.y).atan2(k * qp.x) - (k * v).atan2(u_book);
                // Re-solve the wrist for the book's θ2, as the book's algorithm would.
                let m04 = r
                    .chain()
                    .frames(&[book[0], book[1], book[2], book[3], 0.0, 0.0, 0.0])
                    .unwrap()[4];
                let m = (m04.rotation.inverse() * t.rotation)
                    .to_rotation_matrix()
                    .into_inner();
                let h = f64::from(cfg.flags.hand);
                book[5] = (h * m[(0, 2)].hypot(m[(1, 2)])).atan2(m[(2, 2)]);
                book[4] = (h * m[(1, 2)]).atan2(h * m[(0, 2)]);
                book[6] = (h * m[(2, 1)]).atan2(-h * m[(2, 0)]);
                let err = (r.fk(&book).translation.vector - t.translation.vector).norm();
                worst = worst.max(err);
                best = best.min(err);
            }
        }
        assert!(
            best > 1000.0 && worst < 1300.0,
            "book errors {best}..{worst} mm"
        );
    }

    #[test]
    fn pt_k05_stretched_elbow_honours_the_preferred_theta3() {
        let r = robot();
        // θ4 = 0: the elbow is stretched and θ3 is free (K-A34).
        let q = [0.4, 0.6, 0.3, 0.0, -0.5, 0.8, 0.2];
        let t = r.fk(&q);
        let (delta, cfg) = r.delta_of(&q);
        let s = r
            .ik(
                &t,
                delta,
                cfg,
                Prefs7 {
                    theta3: 0.3,
                    theta5: 0.0,
                },
            )
            .unwrap();
        assert!((s[2] - 0.3).abs() < 1e-12);
        assert!(close(&r.fk(&s), &t, 1e-9));
    }

    #[test]
    fn tv_k18_null_pose() {
        assert_relative_eq!(
            robot().fk(&[0.0; 7]).translation.vector,
            Vector3::new(0.0, 0.0, 1251.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn tv_k19_wrist_singular_pose() {
        let r = robot();
        let q = [0.3, -0.5, 0.0, 0.9, 0.25, 0.0, 0.35];
        let t = r.fk(&q);
        let (delta, cfg) = r.delta_of(&q);
        let s = r.ik(&t, delta, cfg, Prefs7::default()).unwrap();
        assert_angles_eq(&s, &[0.3, -0.5, 0.0, 0.9, 0.0, 0.0, 0.6], 1e-9);
        let fk = r.fk(&s).to_homogeneous();
        assert!((fk - t.to_homogeneous()).abs().max() < 1e-12);
        // The book's fallback θ5 = θ7 = 0 misses by 0.49 in the largest matrix entry.
        let mut book = s;
        book[6] = 0.0;
        assert_relative_eq!(
            (r.fk(&book).to_homogeneous() - t.to_homogeneous())
                .abs()
                .max(),
            0.49188,
            epsilon = 1e-4
        );
    }

    #[test]
    fn pt_k04_seven_joint_round_trips_and_self_motion() {
        let r = robot();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut solved = 0;
        for _ in 0..1000 {
            let q: [f64; 7] = std::array::from_fn(|_| rng.random_range(-PI..PI));
            let t = r.fk(&q);
            let (d, cfg) = r.delta_of(&q);
            let back = r.ik(&t, d, cfg, Prefs7::default()).unwrap();
            assert_angles_eq(&back, &q, 1e-7);
            let delta = rng.random_range(-PI..PI);
            for (c, s) in r.ik_all(&t, delta, Prefs7::default()) {
                assert!(close(&r.fk(&s), &t, 1e-9 * 1251.0), "{c:?}");
                solved += 1;
            }
            if let Ok(s) = r.ik(&t, 0.0, c7(1, 1, 1), Prefs7::default()) {
                assert!(s[2].abs() < 1e-9);
            }
        }
        assert!(solved > 4000, "{solved}");
    }

    #[test]
    fn pt_out_of_reach_poses_are_typed_errors() {
        let r = robot();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(41);
        for _ in 0..1000 {
            let q: [f64; 7] = std::array::from_fn(|_| rng.random_range(-PI..PI));
            let mut t = r.fk(&q);
            // Push the flange out beyond the arm's reach (d3 + d5 + d7 = 911 from the shoulder).
            let dir = (t.translation.vector - Vector3::new(0.0, 0.0, 340.0)).normalize();
            t.translation.vector =
                Vector3::new(0.0, 0.0, 340.0) + dir * rng.random_range(1000.0..5000.0);
            for (c, _) in [(c7(1, 1, 1), 0), (c7(-1, -1, -1), 1)] {
                match r.ik(&t, rng.random_range(-PI..PI), c, Prefs7::default()) {
                    Err(IkError::Unreachable { what: "c4", value }) => assert!(value.abs() > 1.0),
                    other => panic!("{other:?}"),
                }
            }
            assert!(r.ik_all(&t, 0.3, Prefs7::default()).is_empty());
        }
    }

    #[test]
    fn elbow_self_motion_keeps_the_flange_and_traces_a_circle() {
        let r = robot();
        let t = r.fk(&q7());
        let cfg = r.delta_of(&q7()).1;
        let s = Vector3::new(0.0, 0.0, 340.0);
        let w = t.translation.vector - 111.0 * (t.rotation * Vector3::z());
        let axis = (w - s).normalize();
        let mut radius = None;
        for i in 0..36 {
            let d = -PI + i as f64 * PI / 18.0;
            let q = r.ik(&t, d, cfg, Prefs7::default()).unwrap();
            assert!(close(&r.fk(&q), &t, 1e-9));
            let frames = r.chain().frames(&q).unwrap();
            let e = frames[3].translation.vector - s;
            let rho = (e - axis * e.dot(&axis)).norm();
            let r0 = *radius.get_or_insert(rho);
            assert_relative_eq!(rho, r0, epsilon = 1e-9);
        }
    }

    #[test]
    fn feasible_delta_intervals_cover_the_generic_pose_and_shrink_with_limits() {
        let r = robot();
        let t = r.fk(&q7());
        let cfg = r.delta_of(&q7()).1;
        let wide = [(-PI, PI); 7];
        let all = r.feasible_delta_intervals(&t, cfg, &wide, 1f64.to_radians());
        assert_eq!(all.len(), 1);
        assert!(all[0].0 <= -PI + 1e-9 && all[0].1 >= PI - 1e-9);
        let lim = 170f64.to_radians();
        let p = 120f64.to_radians();
        let limits = [
            (-lim, lim),
            (-p, p),
            (-lim, lim),
            (-p, p),
            (-lim, lim),
            (-p, p),
            (-lim, lim),
        ];
        let ints = r.feasible_delta_intervals(&t, cfg, &limits, 1f64.to_radians());
        let total: f64 = ints.iter().map(|(a, b)| b - a).sum();
        assert!(total > 0.1 && total < 2.0 * PI, "{ints:?}");
        // The reproducing Δ is inside one of them.
        let d = r.delta_of(&q7()).0;
        assert!(ints.iter().any(|(a, b)| d >= *a && d <= *b));
        let _ = wrap_angle(0.0);
    }

    /// Issue 6 sibling: near the wrist singularity (|θ6| from 1e-12 to 1e-3) θ7 came from
    /// the ratio of two round-off-sized entries; every pose must still be reproduced.
    #[test]
    fn pt_near_singular_wrist_is_reproduced() {
        let r = robot();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(66);
        for i in 0..2000 {
            let mut q: [f64; 7] = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
            let tiny = 10f64.powf(rng.random_range(-12.0..-3.0));
            q[5] = if i % 2 == 0 { tiny } else { -tiny };
            q[3] = rng.random_range(0.3..2.5);
            let t = r.fk(&q);
            let (delta, _) = r.delta_of(&q);
            let sols = r.ik_all(&t, delta, Prefs7::default());
            assert!(!sols.is_empty(), "{q:?}");
            for (_, s) in sols {
                // Below |θ6| = 1e-10 the wrist counts as singular: the flange moves by d7·θ6.
                assert!(close(&r.fk(&s), &t, 1e-7), "{q:?} -> {s:?}");
            }
        }
    }
}
