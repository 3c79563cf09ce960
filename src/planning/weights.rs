//! Beam weights by linear programming (book §6.2.2, eq. 6.1–6.9; spec planning §2.5): the
//! rows of the constraint points (the target's lower and upper dose, each critical
//! structure's maximum, a shell of healthy tissue around the target), deduplicated by
//! label and pruned by dominance (the book's maximal and minimal cells, generalised), then
//! feasibility, the least total weight, or, when infeasible, the least weighted slack with
//! the violated rows reported by family.

use std::collections::BTreeMap;

use super::lp::{self, Cmp, Lp, Outcome, Row};

/// What a constraint point belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Family {
    /// The target's minimum dose (T-lo).
    TargetMin,
    /// The target's homogeneity bound (T-hi).
    TargetMax,
    /// Critical structure k's maximum (C).
    Critical(usize),
    /// The ring of healthy tissue around the target (H).
    Shell,
}

impl Family {
    /// `≥` for the target's minimum, `≤` for the rest.
    pub fn cmp(self) -> Cmp {
        match self {
            Family::TargetMin => Cmp::Ge,
            _ => Cmp::Le,
        }
    }
}

/// One dose constraint: a point's dose row (beam index, coefficient) against a bound.
#[derive(Clone, Debug, PartialEq)]
pub struct DoseRow {
    /// The family.
    pub family: Family,
    /// The bound (cGy).
    pub bound_cgy: f64,
    /// `a_ji` per beam i, sorted by beam, zeros left out.
    pub row: Vec<(usize, f64)>,
    /// How many grid points share it (after deduplication).
    pub points: usize,
}

/// A row's identity for deduplication: family, bound bits, the row quantised to 1e-6.
type RowKey = (Family, u64, Vec<(usize, i64)>);

/// Merges rows with the same family, bound and label (the row quantised to 1e-6): one
/// inequality per cell (book §6.2.2, "constraint reduction").
pub fn dedupe(rows: Vec<DoseRow>) -> Vec<DoseRow> {
    let mut seen: BTreeMap<RowKey, usize> = BTreeMap::new();
    let mut out: Vec<DoseRow> = Vec::new();
    for r in rows {
        let key = (
            r.family,
            r.bound_cgy.to_bits(),
            r.row
                .iter()
                .map(|&(i, v)| (i, (v * 1e6).round() as i64))
                .collect(),
        );
        match seen.get(&key) {
            Some(&k) => out[k].points += r.points,
            None => {
                seen.insert(key, out.len());
                out.push(r);
            }
        }
    }
    out
}

/// Whether `a ≥ b` componentwise over beams (sparse rows sorted by beam, absent = 0).
fn dominates(a: &[(usize, f64)], b: &[(usize, f64)]) -> bool {
    let mut ia = a.iter().peekable();
    for &(j, vb) in b {
        while ia.peek().is_some_and(|(i, _)| *i < j) {
            ia.next();
        }
        match ia.peek() {
            Some(&&(i, va)) if i == j => {
                if va < vb {
                    return false;
                }
            }
            _ => {
                if vb > 0.0 {
                    return false;
                }
            }
        }
    }
    // Coefficients of a absent from b are ≥ 0 = b's there only if they are non-negative.
    a.iter()
        .all(|(i, v)| *v >= 0.0 || b.iter().any(|(j, _)| j == i))
}

/// Drops the rows that others imply (x ≥ 0): an upper row whose row another upper row
/// dominates with a bound no larger, a lower row that dominates another lower row with a
/// bound no smaller. The feasible set is unchanged (spec §2.5.4, the book's maximal and
/// minimal cells). Of two identical rows the first is kept.
pub fn prune(rows: Vec<DoseRow>) -> Vec<DoseRow> {
    let n = rows.len();
    let mut keep = vec![true; n];
    for j in 0..n {
        for k in 0..n {
            if j == k || !keep[k] {
                continue;
            }
            let (rj, rk) = (&rows[j], &rows[k]);
            let implied = match (rj.family.cmp(), rk.family.cmp()) {
                (Cmp::Le, Cmp::Le) => rk.bound_cgy <= rj.bound_cgy && dominates(&rk.row, &rj.row),
                (Cmp::Ge, Cmp::Ge) => rk.bound_cgy >= rj.bound_cgy && dominates(&rj.row, &rk.row),
                _ => false,
            };
            // Of two rows that imply each other, the later one goes.
            if implied && (k < j || !implies_back(rj, rk)) {
                keep[j] = false;
                break;
            }
        }
    }
    rows.into_iter()
        .zip(keep)
        .filter_map(|(r, k)| k.then_some(r))
        .collect()
}

fn implies_back(rj: &DoseRow, rk: &DoseRow) -> bool {
    match rj.family.cmp() {
        Cmp::Le => rj.bound_cgy <= rk.bound_cgy && dominates(&rj.row, &rk.row),
        Cmp::Ge => rj.bound_cgy >= rk.bound_cgy && dominates(&rk.row, &rj.row),
    }
}

/// Which solver solves the weights' programs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Solver {
    /// microlp's simplex.
    Simplex,
    /// clarabel's interior point.
    InteriorPoint,
}

fn solve(lp: &Lp, solver: Solver) -> Result<Outcome, String> {
    match solver {
        Solver::Simplex => lp::solve_simplex(lp),
        Solver::InteriorPoint => lp::solve_interior(lp),
    }
}

/// A family's violation in an infeasible plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The family.
    pub family: Family,
    /// Rows (cells) violated, and the grid points they stand for.
    pub rows: usize,
    /// Grid points in those rows.
    pub points: usize,
    /// The largest violation (cGy).
    pub worst_cgy: f64,
}

/// The weights found.
#[derive(Clone, Debug, PartialEq)]
pub enum Weights {
    /// Every row holds: the least total weight.
    Feasible {
        /// Weight per beam (cGy at a point with a = 1).
        x: Vec<f64>,
    },
    /// No weights meet every row: the least weighted slack, and what it violates.
    Infeasible {
        /// The weights of the least slack.
        x: Vec<f64>,
        /// The total weighted slack (cGy).
        slack_cgy: f64,
        /// Per family, what is violated.
        violations: Vec<Violation>,
    },
}

/// The weights for `rows` (deduplicated, not pruned) over `n` beams: feasibility first, on
/// the pruned rows; if feasible the least total
/// weight (MinTotal), else the least `Σ w_f n_j u_j` with one slack per row in its relaxing
/// direction (`family_weight` gives w_f; `n_j` is the number of grid points the row stands
/// for, so that deduplication leaves the optimum alone), then the least total weight at
/// that slack (spec §2.5.3's lexicographic second stage).
pub fn solve_weights(
    rows: &[DoseRow],
    n: usize,
    solver: Solver,
    family_weight: impl Fn(Family) -> f64,
) -> Result<Weights, String> {
    let to_row = |r: &DoseRow| Row {
        coeffs: r.row.clone(),
        cmp: r.family.cmp(),
        rhs: r.bound_cgy,
    };
    // Pruning keeps the feasible set, so feasibility and the least total are solved on the
    // pruned rows; the slack is not (a pruned row's violation would go uncounted).
    let min_total = Lp {
        objective: vec![-1.0; n],
        rows: prune(rows.to_vec()).iter().map(to_row).collect(),
    };
    match solve(&min_total, solver)? {
        Outcome::Optimal { x, .. } => return Ok(Weights::Feasible { x }),
        Outcome::Unbounded => {
            return Err("the total weight is unbounded below (impossible with x ≥ 0)".into());
        }
        Outcome::Infeasible => {}
    }
    // Slack u_j ≥ 0 for every row: d_j + u_j ≥ lo, d_j − u_j ≤ hi.
    let m = rows.len();
    let mut objective = vec![0.0; n + m];
    let mut lp_rows = Vec::with_capacity(m);
    for (j, r) in rows.iter().enumerate() {
        objective[n + j] = -family_weight(r.family) * r.points.max(1) as f64;
        let mut coeffs = r.row.clone();
        coeffs.push((n + j, if r.family.cmp() == Cmp::Ge { 1.0 } else { -1.0 }));
        lp_rows.push(Row {
            coeffs,
            cmp: r.family.cmp(),
            rhs: r.bound_cgy,
        });
    }
    let slack_lp = Lp {
        objective,
        rows: lp_rows,
    };
    let Outcome::Optimal { value, .. } = solve(&slack_lp, solver)? else {
        return Err("the slack program has no optimum".into());
    };
    let opt = -value;
    // Second stage: the least total weight at (nearly) that slack.
    let mut second = slack_lp.clone();
    second.rows.push(Row {
        coeffs: (0..m)
            .map(|j| (n + j, -slack_lp.objective[n + j]))
            .collect(),
        cmp: Cmp::Le,
        rhs: opt + 1e-6 * opt.max(1.0),
    });
    second.objective = (0..n + m).map(|i| if i < n { -1.0 } else { 0.0 }).collect();
    let x_all = match solve(&second, solver)? {
        Outcome::Optimal { x, .. } => x,
        _ => return Err("the second stage of the slack program failed".into()),
    };
    let x = x_all[..n].to_vec();
    let mut by_family: BTreeMap<Family, Violation> = BTreeMap::new();
    for r in rows {
        let d: f64 = r.row.iter().map(|&(i, v)| v * x[i]).sum();
        let over = match r.family.cmp() {
            Cmp::Ge => r.bound_cgy - d,
            Cmp::Le => d - r.bound_cgy,
        };
        if over > 1e-6 * r.bound_cgy.abs().max(1.0) {
            let v = by_family.entry(r.family).or_insert(Violation {
                family: r.family,
                rows: 0,
                points: 0,
                worst_cgy: 0.0,
            });
            v.rows += 1;
            v.points += r.points;
            v.worst_cgy = v.worst_cgy.max(over);
        }
    }
    Ok(Weights::Infeasible {
        x,
        slack_cgy: opt,
        violations: by_family.into_values().collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn r(family: Family, bound: f64, beams: &[usize]) -> DoseRow {
        DoseRow {
            family,
            bound_cgy: bound,
            row: beams.iter().map(|&i| (i, 1.0)).collect(),
            points: 1,
        }
    }

    fn total(w: &Weights) -> f64 {
        match w {
            Weights::Feasible { x } | Weights::Infeasible { x, .. } => x.iter().sum(),
        }
    }

    /// TV-11: targets {1,2}, {2,3}, {1,3} ≥ 10 and a critical {2} ≤ 4: (6, 4, 6), Σ = 16.
    #[test]
    fn tv_11_three_beams_meet_the_target_at_the_least_total_16() {
        let rows = vec![
            r(Family::TargetMin, 10.0, &[0, 1]),
            r(Family::TargetMin, 10.0, &[1, 2]),
            r(Family::TargetMin, 10.0, &[0, 2]),
            r(Family::Critical(0), 4.0, &[1]),
        ];
        for solver in [Solver::Simplex, Solver::InteriorPoint] {
            let w = solve_weights(&rows, 3, solver, |_| 1.0).unwrap();
            let Weights::Feasible { x } = &w else {
                panic!("{w:?}");
            };
            let tol = if solver == Solver::Simplex {
                1e-9
            } else {
                1e-5
            };
            for (a, b) in x.iter().zip([6.0, 4.0, 6.0]) {
                assert!((a - b).abs() < tol, "{solver:?}: {x:?}");
            }
            assert!((total(&w) - 16.0).abs() < tol);
        }
    }

    /// TV-12: target {1} ≥ 10 and critical {1} ≤ 4 cannot both hold: the least slack is 6,
    /// and both families are reported (whichever side the slack takes, one is violated).
    #[test]
    fn tv_12_an_infeasible_plan_gives_its_least_slack_and_the_violated_families() {
        let rows = vec![
            r(Family::TargetMin, 10.0, &[0]),
            r(Family::Critical(0), 4.0, &[0]),
        ];
        let w = solve_weights(&rows, 1, Solver::Simplex, |_| 1.0).unwrap();
        let Weights::Infeasible {
            slack_cgy,
            violations,
            x,
        } = &w
        else {
            panic!("{w:?}");
        };
        assert!((slack_cgy - 6.0).abs() < 1e-9);
        // The second stage may give up 1e-6 × the slack for a smaller total (spec §2.5.3).
        assert!((4.0 - 1e-5..=10.0 + 1e-5).contains(&x[0]), "{x:?}");
        assert!(!violations.is_empty());
        let worst: f64 = violations.iter().map(|v| v.worst_cgy).sum();
        assert!((worst - 6.0).abs() < 1e-5, "{violations:?}");
        // Weighting the target's slack 10× puts the violation on the critical structure.
        let w = solve_weights(&rows, 1, Solver::Simplex, |f| {
            if f == Family::TargetMin { 10.0 } else { 1.0 }
        })
        .unwrap();
        let Weights::Infeasible { violations, x, .. } = w else {
            panic!();
        };
        assert!((x[0] - 10.0).abs() < 1e-4, "{x:?}");
        assert_eq!(violations.len(), 1);
        assert_eq!(violations[0].family, Family::Critical(0));
    }

    /// TV-14: a ball target of radius 10 mm, 50 isocentric binary beams (ρ = 11 mm), a
    /// critical ball of radius 5 mm 25 mm away held under 600 cGy: solved with the target
    /// in [2000, 2200] cGy, every grid point of the target gets a dose in that range and
    /// every point of the critical ball at most 600.
    #[test]
    fn tv_14_the_solved_weights_keep_the_target_homogeneous_and_the_organ_under_its_maximum() {
        use crate::planning::beam::{Beam, Collimator, DoseModel};
        use nalgebra::{Point3, Vector3};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        let beams: Vec<Beam> = (0..50)
            .map(|_| {
                // Uniform on the cap z ≥ −0.2 (Archimedes).
                let z: f64 = rng.random_range(-0.2..1.0);
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let d = Vector3::new(
                    (1.0 - z * z).sqrt() * phi.cos(),
                    (1.0 - z * z).sqrt() * phi.sin(),
                    z,
                );
                Beam {
                    source_mm: Point3::from(d * 800.0),
                    aim_mm: Point3::origin(),
                    radius_mm: 11.0,
                    collimator: Collimator::Cylinder,
                }
            })
            .collect();
        let organ = Point3::new(0.0, 25.0, 0.0);
        let grid = |centre, r| crate::planning::inverse::ball_points(centre, r, 2.0);
        let row_of = |p: &Point3<f64>| -> Vec<(usize, f64)> {
            beams
                .iter()
                .enumerate()
                .filter_map(|(i, b)| {
                    let a = b.factor(p, &DoseModel::Binary, 0.0);
                    (a > 0.0).then_some((i, a))
                })
                .collect()
        };
        let (target, critical) = (grid(Point3::origin(), 10.0), grid(organ, 5.0));
        let mut rows = Vec::new();
        for p in &target {
            for (family, bound) in [(Family::TargetMin, 2000.0), (Family::TargetMax, 2200.0)] {
                rows.push(DoseRow {
                    family,
                    bound_cgy: bound,
                    row: row_of(p),
                    points: 1,
                });
            }
        }
        for p in &critical {
            rows.push(DoseRow {
                family: Family::Critical(0),
                bound_cgy: 600.0,
                row: row_of(p),
                points: 1,
            });
        }
        let before = rows.len();
        let rows = prune(dedupe(rows));
        assert!(
            rows.len() * 10 < before,
            "{} rows from {before}",
            rows.len()
        );
        let Weights::Feasible { x } =
            solve_weights(&rows, beams.len(), Solver::Simplex, |_| 1.0).unwrap()
        else {
            panic!("infeasible");
        };
        let dose = |p: &Point3<f64>| -> f64 { row_of(p).iter().map(|&(i, a)| a * x[i]).sum() };
        for p in &target {
            let d = dose(p);
            assert!(
                (2000.0 * (1.0 - 1e-6)..=2200.0 * (1.0 + 1e-6)).contains(&d),
                "{p}: {d}"
            );
        }
        for p in &critical {
            assert!(dose(p) <= 600.0 * (1.0 + 1e-6), "{p}: {}", dose(p));
        }
    }

    #[test]
    fn tv_13_dominated_rows_are_pruned() {
        let upper = prune(vec![
            r(Family::Critical(0), 4.0, &[0, 1]),
            r(Family::Critical(0), 4.0, &[0]),
        ]);
        assert_eq!(upper, vec![r(Family::Critical(0), 4.0, &[0, 1])]);
        let lower = prune(vec![
            r(Family::TargetMin, 10.0, &[0, 1]),
            r(Family::TargetMin, 10.0, &[0]),
        ]);
        assert_eq!(lower, vec![r(Family::TargetMin, 10.0, &[0])]);
        // Identical rows: one stays.
        let same = prune(vec![
            r(Family::Shell, 5.0, &[1]),
            r(Family::Shell, 5.0, &[1]),
        ]);
        assert_eq!(same.len(), 1);
        let merged = dedupe(vec![
            r(Family::Shell, 5.0, &[1]),
            r(Family::Shell, 5.0, &[1]),
        ]);
        assert_eq!((merged.len(), merged[0].points), (1, 2));
    }

    /// TV-13's property: on random instances (6 beams, 40 rows), pruning changes neither
    /// feasibility nor the optimum.
    #[test]
    fn tv_13_pruning_keeps_the_optimum_on_random_instances() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        let (mut feasible, mut infeasible) = (0, 0);
        for _ in 0..100 {
            let rows: Vec<DoseRow> = (0..40)
                .map(|_| {
                    let beams: Vec<usize> = (0..6).filter(|_| rng.random_bool(0.4)).collect();
                    let beams = if beams.is_empty() {
                        vec![rng.random_range(0..6)]
                    } else {
                        beams
                    };
                    let lower = rng.random_bool(0.5);
                    if lower {
                        r(Family::TargetMin, rng.random_range(5..=15) as f64, &beams)
                    } else {
                        r(
                            Family::Critical(0),
                            rng.random_range(20..=80) as f64,
                            &beams,
                        )
                    }
                })
                .collect();
            let pruned = prune(rows.clone());
            assert!(pruned.len() <= rows.len());
            let a = solve_weights(&rows, 6, Solver::Simplex, |_| 1.0).unwrap();
            let b = solve_weights(&pruned, 6, Solver::Simplex, |_| 1.0).unwrap();
            match (&a, &b) {
                (Weights::Feasible { .. }, Weights::Feasible { .. }) => {
                    assert!(
                        (total(&a) - total(&b)).abs() <= 1e-7,
                        "{} against {}",
                        total(&a),
                        total(&b)
                    );
                    feasible += 1;
                }
                (Weights::Infeasible { .. }, Weights::Infeasible { .. }) => infeasible += 1,
                _ => panic!("pruning changed feasibility: {a:?} / {b:?}"),
            }
        }
        assert!(
            feasible > 10 && infeasible > 10,
            "{feasible} / {infeasible}"
        );
    }
}
