//! The virtual wall's law (book §10.2, control mode 4; spec planning-replication-control.md
//! §4.6 steps 4–6): how the surgeon's desired velocity of the bur is constrained by the
//! allowed region's constraints near the bur, the force an impedance-type arm applies
//! instead, and when the bur must be off.
//!
//! One constraint uses the spec's law exactly: free deeper than the margin m, the outward
//! part of the command ramped down to zero across the margin, and beyond the wall the
//! outward part removed and a return term `−k_p d n` added. Several (an edge, a corner)
//! are the small QP of the sawConstraintController form, `min ½‖v − v_s‖²` subject to
//! `n_iᵀ v ≤ u_i` with each constraint's bound from the same law, solved by clarabel. Lengths
//! in the caller's unit, velocities per second.

use nalgebra::Vector3;

use super::region::Constraint;

/// Parameters of the wall (spec §4.6 [P]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallLaw {
    /// Margin m over which the outward command is ramped down (spec: 1 mm).
    pub margin: f64,
    /// k_p (1/s) of the return beyond the wall (spec: 20 /s).
    pub k_return: f64,
    /// ε_pen: the bur is off beyond this penetration (spec: 0.5 mm).
    pub pen_tolerance: f64,
}

impl WallLaw {
    /// The ramp k(d): 0 at d = −m, 1 at d = 0.
    pub fn ramp(&self, d: f64) -> f64 {
        if self.margin <= 0.0 {
            return if d >= 0.0 { 1.0 } else { 0.0 };
        }
        ((d + self.margin) / self.margin).clamp(0.0, 1.0)
    }

    /// The largest outward speed along a constraint's normal for the command `v_s`: the
    /// bound `u` of `nᵀ v ≤ u`.
    pub fn bound(&self, v_s: &Vector3<f64>, c: &Constraint) -> f64 {
        if c.distance > 0.0 {
            -self.k_return * c.distance
        } else {
            (1.0 - self.ramp(c.distance)) * v_s.dot(&c.normal).max(0.0)
        }
    }

    /// Spec §4.6 step 4 for one constraint.
    pub fn constrain_one(&self, v_s: &Vector3<f64>, c: &Constraint) -> Vector3<f64> {
        let n = c.normal;
        let out = v_s.dot(&n).max(0.0);
        if c.distance < -self.margin {
            *v_s
        } else if c.distance <= 0.0 {
            v_s - n * (self.ramp(c.distance) * out)
        } else {
            v_s - n * out - n * (self.k_return * c.distance)
        }
    }

    /// The constrained velocity for the command `v_s` under the constraints near the bur:
    /// none → `v_s`; one → [`Self::constrain_one`]; several → the QP ([`solve_qp`]) unless
    /// `v_s` already satisfies every bound.
    pub fn constrain(&self, v_s: &Vector3<f64>, cs: &[Constraint]) -> Constrained {
        let active: Vec<&Constraint> = cs.iter().filter(|c| c.distance >= -self.margin).collect();
        match active.as_slice() {
            [] => Constrained {
                velocity: *v_s,
                active: 0,
                qp: false,
            },
            [c] => Constrained {
                velocity: self.constrain_one(v_s, c),
                active: 1,
                qp: false,
            },
            _ => {
                let bounds: Vec<f64> = active.iter().map(|c| self.bound(v_s, c)).collect();
                if active
                    .iter()
                    .zip(&bounds)
                    .all(|(c, u)| v_s.dot(&c.normal) <= *u)
                {
                    return Constrained {
                        velocity: *v_s,
                        active: active.len(),
                        qp: false,
                    };
                }
                let normals: Vec<Vector3<f64>> = active.iter().map(|c| c.normal).collect();
                let velocity = solve_qp(v_s, &normals, &bounds).unwrap_or_else(|| {
                    // No velocity meets every bound (the bur is outside two opposed walls):
                    // the sum of the return terms takes it back.
                    active
                        .iter()
                        .filter(|c| c.distance > 0.0)
                        .map(|c| -c.normal * (self.k_return * c.distance))
                        .sum()
                });
                Constrained {
                    velocity,
                    active: active.len(),
                    qp: true,
                }
            }
        }
    }

    /// Spec §4.6 step 6: the bur may run at this distance.
    pub fn bur_allowed(&self, d: f64) -> bool {
        d <= self.pen_tolerance
    }
}

/// The constrained velocity and how it was found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constrained {
    /// The velocity to send.
    pub velocity: Vector3<f64>,
    /// Constraints within the margin.
    pub active: usize,
    /// Whether the QP solved it.
    pub qp: bool,
}

/// `argmin ½‖v − v_s‖²` subject to `n_iᵀ v ≤ u_i` by clarabel's interior-point method; None if
/// it reports anything but solved (an infeasible set, non-finite data).
pub fn solve_qp(
    v_s: &Vector3<f64>,
    normals: &[Vector3<f64>],
    bounds: &[f64],
) -> Option<Vector3<f64>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    if normals.len() != bounds.len()
        || !v_s.iter().all(|v| v.is_finite())
        || normals
            .iter()
            .flatten()
            .chain(bounds)
            .any(|v| !v.is_finite())
    {
        return None;
    }
    let p = CscMatrix::identity(3);
    let q = [-v_s.x, -v_s.y, -v_s.z];
    let rows: Vec<[f64; 3]> = normals.iter().map(|n| [n.x, n.y, n.z]).collect();
    let a = CscMatrix::from(&rows);
    let cones = [NonnegativeConeT(normals.len())];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, bounds, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            Some(Vector3::new(x[0], x[1], x[2]))
        }
        _ => None,
    }
}

/// Spec §4.6 step 5: the force an impedance-type arm applies at the wall,
/// `F = −(k_w max(0, d + m) + b_w max(0, ẋ·n)) n`.
pub fn impedance_force(
    c: &Constraint,
    velocity: &Vector3<f64>,
    stiffness: f64,
    damping: f64,
    margin: f64,
) -> Vector3<f64> {
    let k = stiffness * (c.distance + margin).max(0.0) + damping * velocity.dot(&c.normal).max(0.0);
    -c.normal * k
}

/// Spec §4.6 [P]: the wall stiffness that keeps the steady penetration of a push of
/// `push_max` within `pen_tolerance`: `k_w ≥ F/(ε_pen + m)`.
pub fn wall_stiffness_for(push_max: f64, pen_tolerance: f64, margin: f64) -> f64 {
    push_max / (pen_tolerance + margin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::region::{Piece, Region};
    use nalgebra::{Isometry3, Point3, Unit};
    use rand::{RngExt, SeedableRng};

    fn law() -> WallLaw {
        WallLaw {
            margin: 1.0,
            k_return: 20.0,
            pen_tolerance: 0.5,
        }
    }

    fn plane(offset: f64) -> Region {
        Region {
            pieces: vec![Piece::HalfSpace {
                normal: Unit::new_normalize(Vector3::z()),
                offset,
            }],
            erosion: 0.0,
        }
    }

    /// Integrates a point under the wall at 1 kHz; the region may move (`wall_at(t)`), and
    /// the controller sees it `lag_s` late. Returns the track and the worst true distance.
    fn drive(
        mut p: Point3<f64>,
        seconds: f64,
        command: &mut dyn FnMut(f64, &Point3<f64>) -> Vector3<f64>,
        wall_at: &dyn Fn(f64) -> Region,
        lag_s: f64,
    ) -> (Point3<f64>, f64) {
        let dt = 1e-3;
        let mut worst = f64::NEG_INFINITY;
        let mut cs = Vec::new();
        let steps = (seconds / dt).round() as usize;
        for k in 0..steps {
            let t = k as f64 * dt;
            let seen = wall_at((t - lag_s).max(0.0));
            seen.constraints_into(&p, 1.0, &mut cs);
            let v = law().constrain(&command(t, &p), &cs).velocity;
            p += v * dt;
            worst = worst.max(wall_at(t + dt).distance(&p));
        }
        (p, worst)
    }

    #[test]
    fn tv_42_i_plane() {
        let mut zmax = f64::NEG_INFINITY;
        let mut track = |_: f64, p: &Point3<f64>| {
            zmax = zmax.max(p.z);
            Vector3::new(10.0, 0.0, 5.0)
        };
        let (end, worst) = drive(
            Point3::new(0.0, 0.0, -2.0),
            2.0,
            &mut track,
            &|_| plane(0.0),
            0.0,
        );
        assert!(worst <= 0.5 && zmax <= 0.5);
        assert!(end.x >= 18.0, "{end}");
        assert!((-0.05..=0.5).contains(&end.z), "{end}");
    }

    #[test]
    fn tv_42_ii_ball_with_an_outward_drift() {
        let ball = Region::sphere(Point3::origin(), 20.0).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        let mut walk = Vector3::zeros();
        let mut cmd = |_: f64, p: &Point3<f64>| {
            walk += Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            walk *= 0.99;
            let out = if p.coords.norm() > 0.0 {
                p.coords.normalize()
            } else {
                Vector3::x()
            };
            walk + out * 5.0
        };
        let (_, worst) = drive(Point3::origin(), 60.0, &mut cmd, &|_| ball.clone(), 0.0);
        assert!(worst <= 0.5, "{worst}");
    }

    #[test]
    fn tv_42_iii_advancing_wall_with_tracking_latency() {
        let wall = |t: f64| plane(-2.0 * t);
        let mut cmd = |_: f64, _: &Point3<f64>| Vector3::new(10.0, 0.0, 5.0);
        let (_, worst) = drive(Point3::new(0.0, 0.0, -0.5), 3.0, &mut cmd, &wall, 0.020);
        assert!(worst <= 0.5 + 0.04 + 1e-9, "{worst}");
        // Steady: 2/20 = 0.1 mm behind plus the latency's 0.04 mm.
        assert!((worst - 0.14).abs() < 0.01, "{worst}");
    }

    /// TV-42 (iv): an impedance arm pushed outward with 20 N by an admittance: with m = 0 the
    /// penetration settles at 20/13.3 = 1.5 mm (the k_w rule broken), with m = 1 mm at 0.5.
    #[test]
    fn tv_42_iv_impedance_stiffness_rule() {
        let k_w = wall_stiffness_for(20.0, 0.5, 1.0);
        assert!((k_w - 13.333).abs() < 1e-3);
        for (margin, expect) in [(0.0, 1.5), (1.0, 0.5)] {
            let mut z = -2.0;
            let dt = 1e-4;
            for _ in 0..200_000 {
                let c = Constraint {
                    distance: z,
                    normal: Vector3::z(),
                };
                let f = 20.0 + impedance_force(&c, &Vector3::zeros(), k_w, 0.0, margin).z;
                z += 0.5 * f * dt;
            }
            assert!((z - expect).abs() < 1e-3, "m = {margin}: {z}");
        }
    }

    #[test]
    fn corner_qp_meets_every_face_and_agrees_with_the_law_on_one() {
        let pocket =
            Region::cuboid(&Isometry3::identity(), &Vector3::new(10.0, 10.0, 5.0)).unwrap();
        let mut cs = Vec::new();
        // At a corner, pushing out through all three faces: no outward motion on any.
        let p = Point3::new(9.999, 9.999, 4.999);
        pocket.constraints_into(&p, 1.0, &mut cs);
        assert_eq!(cs.len(), 3);
        let v_s = Vector3::new(3.0, 4.0, 5.0);
        let got = law().constrain(&v_s, &cs);
        assert!(got.qp && got.active == 3);
        for c in &cs {
            assert!(got.velocity.dot(&c.normal) <= law().bound(&v_s, c) + 1e-6);
        }
        // Along an edge (two faces) it slides along the edge: the tangential part stays.
        let p = Point3::new(9.999, 0.0, 4.999);
        pocket.constraints_into(&p, 1.0, &mut cs);
        assert_eq!(cs.len(), 2);
        let got = law().constrain(&Vector3::new(5.0, 7.0, 5.0), &cs);
        assert!((got.velocity.y - 7.0).abs() < 1e-6, "{:?}", got.velocity);
        assert!(got.velocity.x < 0.01 && got.velocity.z < 0.01);
        // The QP with one constraint pushing outward is the law.
        let c = Constraint {
            distance: -0.4,
            normal: Vector3::new(0.0, 0.6, 0.8),
        };
        let v_s = Vector3::new(1.0, 2.0, 3.0);
        let u = law().bound(&v_s, &c);
        let qp = solve_qp(&v_s, &[c.normal], &[u]).unwrap();
        assert!((qp - law().constrain_one(&v_s, &c)).norm() < 1e-6);
        let c_out = Constraint { distance: 0.3, ..c };
        let qp = solve_qp(&v_s, &[c_out.normal], &[law().bound(&v_s, &c_out)]).unwrap();
        assert!((qp - law().constrain_one(&v_s, &c_out)).norm() < 1e-6);
        assert!(solve_qp(&Vector3::new(f64::NAN, 0.0, 0.0), &[c.normal], &[u]).is_none());
    }

    /// Spec §4.6 (a)–(c) over 20 seeds in a box pocket: containment while the command pushes
    /// out with tremor-like noise, no sticking (≥ 90 % of the tangential speed along a face),
    /// free retreat (an inward command passes unchanged).
    #[test]
    fn containment_no_sticking_and_free_retreat_over_twenty_seeds() {
        let pocket = Region::cuboid(&Isometry3::identity(), &Vector3::new(12.0, 8.0, 4.0))
            .unwrap()
            .eroded(1.5)
            .unwrap();
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let dir = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(0.2..1.0),
            )
            .normalize();
            let mut cmd = |t: f64, _: &Point3<f64>| {
                dir * 8.0
                    + Vector3::new(
                        (62.8 * t).sin() * 0.6,
                        (62.8 * t + 1.0).cos() * 0.6,
                        rng.random_range(-0.5..0.5),
                    )
            };
            let (_, worst) = drive(Point3::origin(), 5.0, &mut cmd, &|_| pocket.clone(), 0.0);
            assert!(worst <= 0.5, "seed {seed}: {worst}");
        }
        // No sticking: pressed against the top face and moving along it.
        let mut cs = Vec::new();
        let at = Point3::new(0.0, 0.0, 2.5);
        pocket.constraints_into(&at, 1.0, &mut cs);
        let v = law().constrain(&Vector3::new(10.0, 0.0, 3.0), &cs).velocity;
        assert!(v.x >= 9.0, "{v}");
        // Free retreat: an inward command at and beyond the wall is never reduced.
        for d in [-0.5, 0.0, 0.3] {
            let c = Constraint {
                distance: d,
                normal: Vector3::z(),
            };
            let v = law().constrain_one(&Vector3::new(1.0, 0.0, -4.0), &c);
            assert!(v.z <= -4.0 && (v.x - 1.0).abs() < 1e-12);
        }
        assert!(law().bur_allowed(0.5) && !law().bur_allowed(0.5001));
    }
}
