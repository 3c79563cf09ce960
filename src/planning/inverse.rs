//! The inverse-planning loop (book §6.2, "useful to iterate" between the phases; §10.1;
//! spec planning §2.5.5 and §2.7): constraint points and their dose rows for a set of beams,
//! the weights, then resampling: beams of (near) zero weight are dropped, new random beams
//! drawn until the count is back, and the weights solved again, until the objective stops
//! improving.

use nalgebra::Point3;

use super::beam::Beam;
use super::weights::{DoseRow, Family, Solver, Weights, dedupe, solve_weights};

/// The dose bounds (cGy).
#[derive(Clone, Debug, PartialEq)]
pub struct Prescription {
    /// The target's minimum (t_lo).
    pub target_min_cgy: f64,
    /// The target's maximum (t_hi, homogeneity).
    pub target_max_cgy: f64,
    /// Each critical structure's maximum, in the order of [`Points::critical`].
    pub critical_max_cgy: Vec<f64>,
    /// The healthy shell's maximum (None: no shell rows).
    pub shell_max_cgy: Option<f64>,
}

/// The constraint points (mm).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Points {
    /// Inside the target.
    pub target: Vec<Point3<f64>>,
    /// Inside each critical structure.
    pub critical: Vec<Vec<Point3<f64>>>,
    /// In the healthy shell around the target.
    pub shell: Vec<Point3<f64>>,
}

/// The dose factor a_ji of a beam at a constraint point of a family (0 outside the beam).
/// The family says which region the point belongs to, for a coefficient that moves each
/// region's points over the breathing cycle (4-D planning, book §6.3).
pub type Coefficient<'a> = dyn Fn(&Beam, Family, &Point3<f64>) -> f64 + Sync + 'a;

/// The rows of `points` for `beams`, deduplicated.
pub fn rows_for(
    points: &Points,
    prescription: &Prescription,
    beams: &[Beam],
    coefficient: &Coefficient<'_>,
) -> Vec<DoseRow> {
    let row_of = |family: Family, p: &Point3<f64>| -> Vec<(usize, f64)> {
        beams
            .iter()
            .enumerate()
            .filter_map(|(i, b)| {
                let a = coefficient(b, family, p);
                (a > 0.0 && a.is_finite()).then_some((i, a))
            })
            .collect()
    };
    use rayon::prelude::*;
    // (family, bound, point) in a fixed order; the rows computed in parallel, collected in
    // that order.
    let mut wanted: Vec<(Family, f64, &Point3<f64>)> = Vec::new();
    for p in &points.target {
        wanted.push((Family::TargetMin, prescription.target_min_cgy, p));
        wanted.push((Family::TargetMax, prescription.target_max_cgy, p));
    }
    for (k, (pts, max)) in points
        .critical
        .iter()
        .zip(&prescription.critical_max_cgy)
        .enumerate()
    {
        wanted.extend(pts.iter().map(|p| (Family::Critical(k), *max, p)));
    }
    if let Some(max) = prescription.shell_max_cgy {
        wanted.extend(points.shell.iter().map(|p| (Family::Shell, max, p)));
    }
    let mut rows: Vec<DoseRow> = wanted
        .par_iter()
        .map(|&(family, bound_cgy, p)| DoseRow {
            family,
            bound_cgy,
            row: row_of(family, p),
            points: 1,
        })
        .collect();
    // An upper row no beam reaches holds for any weights.
    rows.retain(|r| !(r.row.is_empty() && r.family != Family::TargetMin && r.bound_cgy >= 0.0));
    dedupe(rows)
}

/// The points of a grid of spacing `h_mm` through `centre` inside the ball of radius `r_mm`
/// around it (a primitive region's constraint points).
pub fn ball_points(centre: Point3<f64>, r_mm: f64, h_mm: f64) -> Vec<Point3<f64>> {
    if !(h_mm > 0.0 && r_mm >= 0.0 && (r_mm / h_mm) < 1e4) {
        return Vec::new();
    }
    let n = (r_mm / h_mm).ceil() as i32;
    let mut out = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let p = centre + nalgebra::Vector3::new(i as f64, j as f64, k as f64) * h_mm;
                if (p - centre).norm() <= r_mm {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// One round of the loop.
#[derive(Clone, Debug, PartialEq)]
pub struct Round {
    /// Rows solved (after deduplication).
    pub rows: usize,
    /// Beams with a weight above the drop threshold.
    pub used_beams: usize,
    /// Whether every row held.
    pub feasible: bool,
    /// The total weight (feasible) or the slack (infeasible), cGy.
    pub objective: f64,
    /// Time (s) to compute and deduplicate the dose rows.
    pub rows_s: f64,
    /// Time (s) to prune and solve the LP (both stages when infeasible).
    pub lp_s: f64,
}

/// The outcome of [`plan`].
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The beams of the last round.
    pub beams: Vec<Beam>,
    /// Their weights.
    pub weights: Weights,
    /// Each round.
    pub rounds: Vec<Round>,
}

/// The weights of `beams`, then up to `max_rounds − 1` resamplings: beams whose weight is
/// at most `1e-6 ×` the largest are dropped and `draw` replaces them, the kept ones staying
/// candidates (so the objective never increases). Stops when the objective improves by
/// less than 0.1 % over three rounds.
pub fn plan(
    points: &Points,
    prescription: &Prescription,
    mut beams: Vec<Beam>,
    coefficient: &Coefficient<'_>,
    mut draw: impl FnMut() -> Beam,
    max_rounds: usize,
    solver: Solver,
) -> Result<Plan, String> {
    let n = beams.len();
    let mut rounds: Vec<Round> = Vec::new();
    let mut best: Option<(Vec<Beam>, Weights)> = None;
    for _ in 0..max_rounds.max(1) {
        let start = std::time::Instant::now();
        let rows = rows_for(points, prescription, &beams, coefficient);
        let rows_s = start.elapsed().as_secs_f64();
        let weights = solve_weights(&rows, beams.len(), solver, |_| 1.0)?;
        let lp_s = start.elapsed().as_secs_f64() - rows_s;
        let (x, feasible, objective) = match &weights {
            Weights::Feasible { x } => (x.clone(), true, x.iter().sum()),
            Weights::Infeasible { x, slack_cgy, .. } => (x.clone(), false, *slack_cgy),
        };
        let top = x.iter().copied().fold(0.0, f64::max);
        let used: Vec<bool> = x.iter().map(|w| *w > 1e-6 * top && *w > 0.0).collect();
        rounds.push(Round {
            rows: rows.len(),
            used_beams: used.iter().filter(|u| **u).count(),
            feasible,
            objective,
            rows_s,
            lp_s,
        });
        best = Some((beams.clone(), weights));
        let k = rounds.len();
        if k >= 4 {
            let old = rounds[k - 4].objective;
            let gain = (old - objective) / old.abs().max(1e-12);
            if rounds[k - 4].feasible == feasible && gain < 1e-3 {
                break;
            }
        }
        let mut next: Vec<Beam> = beams
            .iter()
            .zip(&used)
            .filter_map(|(b, u)| u.then_some(*b))
            .collect();
        while next.len() < n {
            next.push(draw());
        }
        beams = next;
    }
    let (beams, weights) = best.ok_or("no round ran")?;
    Ok(Plan {
        beams,
        weights,
        rounds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::beam::{Collimator, DoseModel};
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};

    /// TV-18: resampling a plan whose organ sits beside the target: the objective sequence
    /// never increases, and the plan returned is feasible once a round was. With a healthy
    /// shell 3 mm outside the target the 12.5-mm cones cannot meet every row (the slack
    /// falls round by round); without it the least total weight is met from the first.
    #[test]
    fn tv_18_resampling_never_makes_the_plan_worse() {
        for (shell, feasible) in [(true, false), (false, true)] {
            let rounds = resampled(shell);
            assert_eq!(rounds.iter().all(|r| r.feasible), feasible, "{rounds:?}");
        }
    }

    fn resampled(with_shell: bool) -> Vec<Round> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        let mut draw = move || {
            let z: f64 = rng.random_range(0.0..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let d = Vector3::new(
                (1.0 - z * z).sqrt() * phi.cos(),
                (1.0 - z * z).sqrt() * phi.sin(),
                z,
            );
            let aim = Vector3::new(
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
                rng.random_range(-4.0..4.0),
            );
            Beam {
                source_mm: Point3::from(d * 800.0 + aim),
                aim_mm: Point3::from(aim),
                radius_mm: 12.5,
                collimator: Collimator::Cone,
            }
        };
        let points = Points {
            target: ball_points(Point3::origin(), 10.0, 2.5),
            critical: vec![ball_points(Point3::new(0.0, 17.0, 0.0), 5.0, 2.5)],
            // The healthy ring 3–6 mm outside the target (spec §2.5.2's shell).
            shell: ball_points(Point3::origin(), 16.0, 2.5)
                .into_iter()
                .filter(|p| p.coords.norm() >= 13.0)
                .collect(),
        };
        let prescription = Prescription {
            target_min_cgy: 2000.0,
            target_max_cgy: 4000.0,
            critical_max_cgy: vec![1000.0],
            shell_max_cgy: with_shell.then_some(1000.0),
        };
        let coefficient =
            |b: &Beam, _: Family, p: &Point3<f64>| b.factor(p, &DoseModel::Binary, 0.0);
        let first: Vec<Beam> = (0..40).map(|_| draw()).collect();
        let plan = plan(
            &points,
            &prescription,
            first,
            &coefficient,
            draw,
            8,
            Solver::Simplex,
        )
        .unwrap();
        assert!(plan.rounds.len() >= 2, "{:?}", plan.rounds);
        for w in plan.rounds.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let kept = match (a.feasible, b.feasible) {
                (true, true) => b.objective <= a.objective * (1.0 + 1e-7),
                (false, false) => b.objective <= a.objective * (1.0 + 1e-7) + 1e-6,
                (false, true) => true,
                (true, false) => false,
            };
            assert!(kept, "{:?}", plan.rounds);
        }
        if plan.rounds.iter().any(|r| r.feasible) {
            assert!(matches!(plan.weights, Weights::Feasible { .. }));
        }
        plan.rounds
    }
}
