/// Coefficients `[c0, c1, c2, c3]` of the cubic from a to b in time `tf` with end velocities
/// u and v (Ex. 4.8c, spec §5.9): `c0 = a, c1 = u, c2 = (3(b−a) − (2u+v)T)/T²,
/// c3 = (−2(b−a) + (u+v)T)/T³`. With u = v = 0 and T = 1 this is B.26.
pub fn cubic_coefficients(a: f64, b: f64, u: f64, v: f64, tf: f64) -> [f64; 4] {
    [
        a,
        u,
        (3.0 * (b - a) - (2.0 * u + v) * tf) / (tf * tf),
        (-2.0 * (b - a) + (u + v) * tf) / (tf * tf * tf),
    ]
}

/// A timed joint-space waypoint of a [`CubicTrajectory`].
#[derive(Clone, Debug, PartialEq)]
pub struct Knot {
    /// Time of the knot (s).
    pub t_s: f64,
    /// Joint values at the knot (rad or m).
    pub q: Vec<f64>,
    /// Whether the trajectory comes to rest at this knot (zero velocity), as at the start,
    /// the end and before a hold.
    pub stop: bool,
}

/// Why a trajectory cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Fewer than one knot.
    #[error("a trajectory needs at least one knot")]
    Empty,
    /// Knot times must increase strictly.
    #[error("knot {index} at t = {t_s} s is not after the previous knot at {previous_s} s")]
    NotIncreasing {
        /// Index of the offending knot.
        index: usize,
        /// Its time.
        t_s: f64,
        /// Time of the knot before it.
        previous_s: f64,
    },
    /// Knots disagree in length.
    #[error("knot {index} has {got} joint values, the first knot has {expected}")]
    Dof {
        /// Index of the offending knot.
        index: usize,
        /// Its length.
        got: usize,
        /// Length of knot 0.
        expected: usize,
    },
}

/// Piecewise-cubic joint trajectory through timed via points, each joint independently.
///
/// Book Ex. 4.8 / Sol. 4.8 (eq. B.15–B.26), spec kinematics.md §5.9: on a segment of
/// duration T from a to b with end velocities u, v the cubic is
/// `c0 = a, c1 = u, c2 = (3(b−a) − (2u+v)T)/T², c3 = (−2(b−a) + (u+v)T)/T³`.
/// Velocities are zero at the first and last knot and at `stop` knots. At other interior
/// knots the spec's default [A] (the average of the adjacent slopes, 0 if they change sign)
/// is additionally limited to 3× the smaller slope (Fritsch–Carlson), so that each segment
/// is monotone and the path never leaves the range spanned by its waypoints — which makes
/// a check of the waypoints against joint limits a check of the whole path.
#[derive(Clone, Debug, PartialEq)]
pub struct CubicTrajectory {
    times: Vec<f64>,
    q: Vec<Vec<f64>>,
    v: Vec<Vec<f64>>,
}

impl CubicTrajectory {
    /// Builds the trajectory through `knots` (times strictly increasing).
    pub fn new(knots: Vec<Knot>) -> Result<Self, TrajectoryError> {
        let first = knots.first().ok_or(TrajectoryError::Empty)?;
        let dof = first.q.len();
        for (i, k) in knots.iter().enumerate().skip(1) {
            if k.q.len() != dof {
                return Err(TrajectoryError::Dof {
                    index: i,
                    got: k.q.len(),
                    expected: dof,
                });
            }
            let previous_s = knots[i - 1].t_s;
            if !(k.t_s > previous_s) {
                return Err(TrajectoryError::NotIncreasing {
                    index: i,
                    t_s: k.t_s,
                    previous_s,
                });
            }
        }
        let n = knots.len();
        let mut v = vec![vec![0.0; dof]; n];
        for i in 1..n.saturating_sub(1) {
            if knots[i].stop {
                continue;
            }
            for j in 0..dof {
                let s_prev =
                    (knots[i].q[j] - knots[i - 1].q[j]) / (knots[i].t_s - knots[i - 1].t_s);
                let s_next =
                    (knots[i + 1].q[j] - knots[i].q[j]) / (knots[i + 1].t_s - knots[i].t_s);
                if s_prev * s_next > 0.0 {
                    let avg = 0.5 * (s_prev + s_next);
                    let cap = 3.0 * s_prev.abs().min(s_next.abs());
                    v[i][j] = avg.signum() * avg.abs().min(cap);
                }
            }
        }
        Ok(Self {
            times: knots.iter().map(|k| k.t_s).collect(),
            q: knots.into_iter().map(|k| k.q).collect(),
            v,
        })
    }

    /// The trajectory that stays at `q` forever.
    pub fn hold(q: Vec<f64>) -> Self {
        let dof = q.len();
        Self {
            times: vec![0.0],
            q: vec![q],
            v: vec![vec![0.0; dof]],
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.q[0].len()
    }

    /// Time of the last knot (s); the trajectory holds its last value after it.
    pub fn end_time_s(&self) -> f64 {
        *self.times.last().unwrap_or(&0.0)
    }

    /// Knot times (s).
    pub fn knot_times_s(&self) -> &[f64] {
        &self.times
    }

    /// Joint values at knot `i`.
    pub fn knot_q(&self, i: usize) -> &[f64] {
        &self.q[i]
    }

    /// Position (and, if asked, velocity) at time `t_s`; before the first knot and after the
    /// last the trajectory holds still. `q` and `qd` must have [`Self::dof`] entries.
    pub fn eval_into(&self, t_s: f64, q: &mut [f64], mut qd: Option<&mut [f64]>) {
        let n = self.times.len();
        let seg = if t_s <= self.times[0] || n == 1 || t_s >= self.times[n - 1] {
            None
        } else {
            // Last knot with time ≤ t.
            Some(self.times.partition_point(|&k| k <= t_s) - 1)
        };
        match seg {
            None => {
                let k = if t_s <= self.times[0] { 0 } else { n - 1 };
                q.copy_from_slice(&self.q[k]);
                if let Some(qd) = qd.as_deref_mut() {
                    qd.fill(0.0);
                }
            }
            Some(i) => {
                let big_t = self.times[i + 1] - self.times[i];
                let tau = t_s - self.times[i];
                for j in 0..q.len() {
                    let [a, u, c2, c3] = cubic_coefficients(
                        self.q[i][j],
                        self.q[i + 1][j],
                        self.v[i][j],
                        self.v[i + 1][j],
                        big_t,
                    );
                    q[j] = a + tau * (u + tau * (c2 + tau * c3));
                    if let Some(qd) = qd.as_deref_mut() {
                        qd[j] = u + tau * (2.0 * c2 + 3.0 * tau * c3);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn knot(t_s: f64, q: &[f64], stop: bool) -> Knot {
        Knot {
            t_s,
            q: q.to_vec(),
            stop,
        }
    }

    #[test]
    fn tv_k36_cubic_unit_time() {
        let tr =
            CubicTrajectory::new(vec![knot(0.0, &[0.2], true), knot(1.0, &[1.4], true)]).unwrap();
        let (mut q, mut qd) = ([0.0], [0.0]);
        tr.eval_into(0.0, &mut q, Some(&mut qd));
        assert_relative_eq!(q[0], 0.2);
        assert_relative_eq!(qd[0], 0.0);
        tr.eval_into(1.0, &mut q, Some(&mut qd));
        assert_relative_eq!(q[0], 1.4);
        assert_relative_eq!(qd[0], 0.0);
        tr.eval_into(0.5, &mut q, Some(&mut qd));
        assert_relative_eq!(q[0], 0.8, epsilon = 1e-12);
        assert_relative_eq!(qd[0], 1.8, epsilon = 1e-12);
    }

    #[test]
    fn duration_scales_coefficients_ex_4_8b() {
        // Over T = 2 s the midpoint velocity is 1.5 (b − a) / T.
        let tr =
            CubicTrajectory::new(vec![knot(1.0, &[0.0], true), knot(3.0, &[1.0], true)]).unwrap();
        let (mut q, mut qd) = ([0.0], [0.0]);
        tr.eval_into(2.0, &mut q, Some(&mut qd));
        assert_relative_eq!(q[0], 0.5, epsilon = 1e-12);
        assert_relative_eq!(qd[0], 0.75, epsilon = 1e-12);
    }

    #[test]
    fn via_points_are_continuous_in_velocity_and_stay_in_range() {
        let tr = CubicTrajectory::new(vec![
            knot(0.0, &[0.0], true),
            knot(1.0, &[0.1], false),
            knot(2.0, &[2.0], false),
            knot(3.0, &[1.0], false),
            knot(4.0, &[1.0], true),
        ])
        .unwrap();
        let (mut q, mut qd) = ([0.0], [0.0]);
        let (mut ql, mut qdl) = ([0.0], [0.0]);
        for i in 1..4 {
            let t = i as f64;
            tr.eval_into(t - 1e-9, &mut ql, Some(&mut qdl));
            tr.eval_into(t + 1e-9, &mut q, Some(&mut qd));
            assert_relative_eq!(ql[0], q[0], epsilon = 1e-7);
            assert_relative_eq!(qdl[0], qd[0], epsilon = 1e-6);
        }
        // Monotone segments: never above the highest waypoint nor below the lowest.
        for k in 0..=4000 {
            tr.eval_into(k as f64 * 1e-3, &mut q, None);
            assert!(
                q[0] >= -1e-12 && q[0] <= 2.0 + 1e-12,
                "q = {} at {}",
                q[0],
                k
            );
        }
    }

    #[test]
    fn bad_knots_are_typed_errors() {
        assert_eq!(
            CubicTrajectory::new(vec![]).unwrap_err(),
            TrajectoryError::Empty
        );
        let e = CubicTrajectory::new(vec![knot(1.0, &[0.0], true), knot(1.0, &[1.0], true)])
            .unwrap_err();
        assert!(matches!(e, TrajectoryError::NotIncreasing { index: 1, .. }));
        let e = CubicTrajectory::new(vec![knot(0.0, &[0.0], true), knot(1.0, &[1.0, 2.0], true)])
            .unwrap_err();
        assert!(matches!(
            e,
            TrajectoryError::Dof {
                index: 1,
                got: 2,
                expected: 1
            }
        ));
    }
}
