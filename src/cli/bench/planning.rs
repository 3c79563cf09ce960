//! `medrob bench planning`: radiosurgery inverse planning on a lung-like case (issue 22):
//! a 12-mm tumour beside a spinal canal and an oesophagus, a 3–6 mm healthy shell, 1200
//! (`--beams`) random cone beams from a node sphere (seeded), binary dose rows on a 2-mm grid. It
//! reports the dose-row rate (points × beams per second), the rows before and after
//! deduplication and pruning, the LP's time by microlp's simplex against clarabel's
//! interior point on the same program (with their optima), and planning end to end. Ratios
//! within one run only (shared/design.md §7).

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::planning::beam::{Beam, Collimator, DoseModel};
use crate::planning::inverse::{Points, Prescription, ball_points, rows_for};
use crate::planning::lp::{Lp, Outcome, Row, solve_interior, solve_simplex};
use crate::planning::weights::{DoseRow, prune};

/// The JSON of `medrob bench planning`.
#[derive(Clone, Debug, Serialize)]
pub struct PlanningBench {
    /// Beams in the plan.
    pub beams: usize,
    /// Constraint points: target, critical structures, shell.
    pub points: [usize; 3],
    /// Dose rows computed per second (points × beams).
    pub dose_rows_points_beams_per_s: f64,
    /// Rows as generated (two per target point), after deduplication, after pruning.
    pub rows: [usize; 3],
    /// Non-zero coefficients of the pruned program.
    pub nonzeros: usize,
    /// Whether the program is feasible.
    pub feasible: bool,
    /// The least total weight (cGy), by the simplex and by the interior point.
    pub optimum_cgy: [f64; 2],
    /// The LP's time (s): the simplex, the interior point.
    pub lp_s: [f64; 2],
    /// `lp_s[1] / lp_s[0]`.
    pub interior_over_simplex_ratio: f64,
    /// Beams with weight (simplex).
    pub beams_used: usize,
    /// Planning end to end (s): the rows, deduplication, pruning and the simplex.
    pub end_to_end_s: f64,
}

/// Points of a z-aligned cylinder (radius, z half length) on the grid.
fn cylinder(centre: Point3<f64>, r: f64, half: f64, h: f64) -> Vec<Point3<f64>> {
    let (n, m) = ((r / h).ceil() as i32, (half / h).ceil() as i32);
    let mut out = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            for k in -m..=m {
                let d = Vector3::new(i as f64, j as f64, k as f64) * h;
                if d.xy().norm() <= r && d.z.abs() <= half {
                    out.push(centre + d);
                }
            }
        }
    }
    out
}

/// Runs the benchmark with `n_beams` random beams.
pub fn run(n_beams: usize) -> Result<PlanningBench, String> {
    let h = 2.0;
    let tumour = Point3::new(0.0, 0.0, 0.0);
    let target = ball_points(tumour, 12.0, h);
    // The spinal canal 40 mm posterior, the oesophagus 25 mm medial (patient frame: z is SI).
    let critical = vec![
        cylinder(Point3::new(0.0, -40.0, 0.0), 7.0, 60.0, h),
        cylinder(Point3::new(-25.0, -15.0, 0.0), 8.0, 60.0, h),
    ];
    let shell: Vec<Point3<f64>> = ball_points(tumour, 18.0, h)
        .into_iter()
        .filter(|p| (p - tumour).norm() >= 15.0)
        .collect();
    let points = Points {
        target,
        critical,
        shell,
    };
    let prescription = Prescription {
        target_min_cgy: 2000.0,
        target_max_cgy: 2400.0,
        critical_max_cgy: vec![800.0, 1000.0],
        shell_max_cgy: Some(1200.0),
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(22);
    let radii = [5.0, 7.5, 10.0, 12.5];
    let beams: Vec<Beam> = (0..n_beams)
        .map(|_| {
            // Sources on the anterior and lateral cap of an 800-mm sphere (the couch is below).
            let z: f64 = rng.random_range(-0.3..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let dir = Vector3::new(
                (1.0 - z * z).sqrt() * phi.cos(),
                z,
                (1.0 - z * z).sqrt() * phi.sin(),
            );
            let aim = tumour
                + Vector3::new(
                    rng.random_range(-6.0..6.0),
                    rng.random_range(-6.0..6.0),
                    rng.random_range(-6.0..6.0),
                );
            Beam {
                source_mm: aim + dir * 800.0,
                aim_mm: aim,
                radius_mm: radii[rng.random_range(0..radii.len())],
                collimator: Collimator::Cone,
            }
        })
        .collect();
    let coefficient = |b: &Beam, _: crate::planning::weights::Family, p: &Point3<f64>| {
        b.factor(p, &DoseModel::Binary, 0.0)
    };
    let n_points = points.target.len()
        + points.critical.iter().map(Vec::len).sum::<usize>()
        + points.shell.len();
    let start = Instant::now();
    let rows = rows_for(&points, &prescription, &beams, &coefficient);
    let rows_s = start.elapsed().as_secs_f64();
    let generated = 2 * points.target.len()
        + points.critical.iter().map(Vec::len).sum::<usize>()
        + points.shell.len();
    let pruned: Vec<DoseRow> = prune(rows.clone());
    let prep_s = start.elapsed().as_secs_f64();
    let lp = Lp {
        objective: vec![-1.0; beams.len()],
        rows: pruned
            .iter()
            .map(|r| Row {
                coeffs: r.row.clone(),
                cmp: r.family.cmp(),
                rhs: r.bound_cgy,
            })
            .collect(),
    };
    let nonzeros = lp.rows.iter().map(|r| r.coeffs.len()).sum();
    let t = Instant::now();
    let simplex = solve_simplex(&lp)?;
    let simplex_s = t.elapsed().as_secs_f64();
    let end_to_end_s = prep_s + simplex_s;
    let t = Instant::now();
    let interior = solve_interior(&lp)?;
    let interior_s = t.elapsed().as_secs_f64();
    let (feasible, optimum, used) = match (&simplex, &interior) {
        (Outcome::Optimal { x, value }, Outcome::Optimal { value: v2, .. }) => {
            (true, [-value, -v2], x.iter().filter(|w| **w > 1e-6).count())
        }
        (Outcome::Infeasible, Outcome::Infeasible) => (false, [f64::NAN; 2], 0),
        (a, b) => {
            return Err(format!(
                "the solvers disagree: simplex {a:?}, interior point {b:?}"
            ));
        }
    };
    Ok(PlanningBench {
        beams: beams.len(),
        points: [
            points.target.len(),
            points.critical.iter().map(Vec::len).sum(),
            points.shell.len(),
        ],
        dose_rows_points_beams_per_s: (n_points * beams.len()) as f64 / rows_s,
        rows: [generated, rows.len(), pruned.len()],
        nonzeros,
        feasible,
        optimum_cgy: optimum,
        lp_s: [simplex_s, interior_s],
        interior_over_simplex_ratio: interior_s / simplex_s,
        beams_used: used,
        end_to_end_s,
    })
}
