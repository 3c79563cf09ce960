//! Linear programs in the book's standard form (§6.2.2.1, eq. 6.7–6.8): maximise `c·x`
//! subject to rows `a·x ≤ b` or `a·x ≥ b` and `x ≥ 0`. Three solvers of the same program:
//! a sparse simplex (microlp), an interior-point method (clarabel), and the book's naive
//! vertex enumeration, exponential and kept as the oracle the tests hold the others to
//! (n ≤ 4). The dual of eq. 6.10–6.11 is formed here too.

use nalgebra::{DMatrix, DVector};

/// Which side of a row's bound the row keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cmp {
    /// `a·x ≤ b`.
    Le,
    /// `a·x ≥ b`.
    Ge,
}

/// One row: sparse coefficients (variable, value), the comparison and the bound.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The non-zero coefficients, by variable index.
    pub coeffs: Vec<(usize, f64)>,
    /// `≤` or `≥`.
    pub cmp: Cmp,
    /// The bound.
    pub rhs: f64,
}

/// `max c·x` subject to the rows and `x ≥ 0`.
#[derive(Clone, Debug, PartialEq)]
pub struct Lp {
    /// The objective's coefficients, one per variable (its length is the variable count).
    pub objective: Vec<f64>,
    /// The constraints.
    pub rows: Vec<Row>,
}

/// What a solve found.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// An optimum `x` with its objective value.
    Optimal {
        /// The variables.
        x: Vec<f64>,
        /// `c·x`.
        value: f64,
    },
    /// No `x ≥ 0` meets every row.
    Infeasible,
    /// The objective grows without bound.
    Unbounded,
}

impl Outcome {
    /// The optimum's value, if there is one.
    pub fn value(&self) -> Option<f64> {
        match self {
            Outcome::Optimal { value, .. } => Some(*value),
            _ => None,
        }
    }
}

impl Lp {
    /// The number of variables.
    pub fn n(&self) -> usize {
        self.objective.len()
    }

    /// A problem of the program itself, said before any solver sees it: a coefficient,
    /// bound or objective that is not finite, or a variable index out of range.
    pub fn check(&self) -> Result<(), String> {
        if let Some(k) = self.objective.iter().position(|c| !c.is_finite()) {
            return Err(format!("objective coefficient {k} is not finite"));
        }
        for (j, r) in self.rows.iter().enumerate() {
            if !r.rhs.is_finite() {
                return Err(format!("row {j}: the bound {} is not finite", r.rhs));
            }
            if let Some(&(i, v)) = r
                .coeffs
                .iter()
                .find(|(i, v)| *i >= self.n() || !v.is_finite())
            {
                return Err(format!("row {j}: coefficient ({i}, {v}) is out of range"));
            }
        }
        Ok(())
    }

    /// `a·x` of row `j`.
    pub fn row_value(&self, j: usize, x: &[f64]) -> f64 {
        self.rows[j].coeffs.iter().map(|&(i, v)| v * x[i]).sum()
    }

    /// Whether `x ≥ 0` meets every row within `tol` (absolute, scaled by the bound's size).
    pub fn is_feasible(&self, x: &[f64], tol: f64) -> bool {
        x.len() == self.n()
            && x.iter().all(|v| *v >= -tol)
            && self.rows.iter().enumerate().all(|(j, r)| {
                let d = self.row_value(j, x);
                let t = tol * r.rhs.abs().max(1.0);
                match r.cmp {
                    Cmp::Le => d <= r.rhs + t,
                    Cmp::Ge => d >= r.rhs - t,
                }
            })
    }

    /// The rows as `A x ≤ b` (a `≥` row times −1, eq. 6.6): dense, for the small programs
    /// of the dual and the oracle.
    pub fn le_form(&self) -> (DMatrix<f64>, DVector<f64>) {
        let mut a = DMatrix::zeros(self.rows.len(), self.n());
        let mut b = DVector::zeros(self.rows.len());
        for (j, r) in self.rows.iter().enumerate() {
            let s = if r.cmp == Cmp::Le { 1.0 } else { -1.0 };
            for &(i, v) in &r.coeffs {
                a[(j, i)] += s * v;
            }
            b[j] = s * r.rhs;
        }
        (a, b)
    }

    /// The dual of eq. 6.10–6.11: the primal `max c·x, A x ≤ b, x ≥ 0` gives
    /// `min b·α, Aᵀα ≥ c, α ≥ 0`, written here as `max −b·α` so that it is an [`Lp`] too
    /// (its optimum value is the negative of the dual's minimum).
    pub fn dual(&self) -> Lp {
        let (a, b) = self.le_form();
        Lp {
            objective: b.iter().map(|v| -v).collect(),
            rows: (0..self.n())
                .map(|i| Row {
                    coeffs: (0..self.rows.len())
                        .filter(|&j| a[(j, i)] != 0.0)
                        .map(|j| (j, a[(j, i)]))
                        .collect(),
                    cmp: Cmp::Ge,
                    rhs: self.objective[i],
                })
                .collect(),
        }
    }
}

/// Solves `lp` by microlp's sparse simplex.
pub fn solve_simplex(lp: &Lp) -> Result<Outcome, String> {
    use microlp::{ComparisonOp, OptimizationDirection, Problem};
    lp.check()?;
    let mut p = Problem::new(OptimizationDirection::Maximize);
    let vars: Vec<_> = lp
        .objective
        .iter()
        .map(|&c| p.add_var(c, (0.0, f64::INFINITY)))
        .collect();
    for r in &lp.rows {
        let terms: Vec<_> = r.coeffs.iter().map(|&(i, v)| (vars[i], v)).collect();
        let op = match r.cmp {
            Cmp::Le => ComparisonOp::Le,
            Cmp::Ge => ComparisonOp::Ge,
        };
        p.add_constraint(terms.as_slice(), op, r.rhs);
    }
    match p.solve() {
        Ok(outcome) => match outcome.into_solution() {
            Ok(s) => Ok(Outcome::Optimal {
                x: vars.iter().map(|v| s.var_value(*v).max(0.0)).collect(),
                value: s.objective(),
            }),
            Err(e) => Err(format!(
                "the simplex stopped early: {:?}",
                e.termination_reason()
            )),
        },
        Err(microlp::Error::Infeasible) => Ok(Outcome::Infeasible),
        Err(microlp::Error::Unbounded) => Ok(Outcome::Unbounded),
        Err(e) => Err(format!("the simplex failed: {e}")),
    }
}

/// Solves `lp` by clarabel's interior-point method (`min −c·x`, the rows and `−x ≤ 0` as
/// one non-negative cone).
pub fn solve_interior(lp: &Lp) -> Result<Outcome, String> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    lp.check()?;
    let n = lp.n();
    let m = lp.rows.len();
    // Columns of A (rows in ≤ form, then −I for x ≥ 0).
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    let mut b = Vec::with_capacity(m + n);
    for (j, r) in lp.rows.iter().enumerate() {
        let s = if r.cmp == Cmp::Le { 1.0 } else { -1.0 };
        for &(i, v) in &r.coeffs {
            cols[i].push((j, s * v));
        }
        b.push(s * r.rhs);
    }
    for (i, col) in cols.iter_mut().enumerate() {
        col.sort_by_key(|e| e.0);
        col.dedup_by(|a, b| {
            if a.0 == b.0 {
                b.1 += a.1;
                true
            } else {
                false
            }
        });
        col.push((m + i, -1.0));
        b.push(0.0);
    }
    let mut colptr = vec![0usize];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for col in &cols {
        for &(r, v) in col {
            rowval.push(r);
            nzval.push(v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m + n, n, colptr, rowval, nzval);
    let p = CscMatrix::zeros((n, n));
    let q: Vec<f64> = lp.objective.iter().map(|c| -c).collect();
    let cones = [NonnegativeConeT(m + n)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| format!("clarabel settings: {e:?}"))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
        .map_err(|e| format!("clarabel: {e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x: Vec<f64> = solver.solution.x.iter().map(|v| v.max(0.0)).collect();
            let value = x.iter().zip(&lp.objective).map(|(a, b)| a * b).sum();
            Ok(Outcome::Optimal { x, value })
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Ok(Outcome::Infeasible)
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => Ok(Outcome::Unbounded),
        s => Err(format!("the interior-point solve ended {s:?}")),
    }
}

/// The most variables the vertex enumeration takes (it solves C(n + m, n) systems).
pub const ORACLE_MAX_VARIABLES: usize = 4;

/// The book's naive method (§6.2.2.1): every n-subset of the n + m constraints (rows and
/// `x ≥ 0`) taken as equalities, each non-singular system solved, the feasible points kept,
/// the best objective taken. A test oracle: it cannot see unboundedness, so the program
/// must be bounded (tests box it). None for n > [`ORACLE_MAX_VARIABLES`].
pub fn solve_by_vertices(lp: &Lp, tol: f64) -> Option<Outcome> {
    let n = lp.n();
    if n == 0 || n > ORACLE_MAX_VARIABLES || lp.check().is_err() {
        return None;
    }
    let (a, b) = lp.le_form();
    // All constraints as g·x ≤ h: the rows, then −x_i ≤ 0.
    let mut g = DMatrix::zeros(a.nrows() + n, n);
    let mut h = DVector::zeros(a.nrows() + n);
    g.rows_mut(0, a.nrows()).copy_from(&a);
    h.rows_mut(0, a.nrows()).copy_from(&b);
    for i in 0..n {
        g[(a.nrows() + i, i)] = -1.0;
    }
    let total = g.nrows();
    let mut best: Option<(Vec<f64>, f64)> = None;
    let mut subset: Vec<usize> = (0..n).collect();
    loop {
        let sys = DMatrix::from_fn(n, n, |r, c| g[(subset[r], c)]);
        let rhs = DVector::from_fn(n, |r, _| h[subset[r]]);
        if let Some(x) = sys.clone().lu().solve(&rhs)
            && (&sys * &x - &rhs).amax() <= 1e-9 * rhs.amax().max(1.0)
        {
            let x: Vec<f64> = x.iter().copied().collect();
            if lp.is_feasible(&x, tol) {
                let v: f64 = x.iter().zip(&lp.objective).map(|(a, b)| a * b).sum();
                if best.as_ref().is_none_or(|(_, bv)| v > *bv) {
                    best = Some((x, v));
                }
            }
        }
        // The next n-subset of 0..total, in lexicographic order.
        let Some(k) = (0..n).rev().find(|&k| subset[k] < total - n + k) else {
            break;
        };
        subset[k] += 1;
        for l in k + 1..n {
            subset[l] = subset[l - 1] + 1;
        }
    }
    Some(match best {
        Some((x, value)) => Outcome::Optimal { x, value },
        None => Outcome::Infeasible,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn row(coeffs: &[(usize, f64)], cmp: Cmp, rhs: f64) -> Row {
        Row {
            coeffs: coeffs.to_vec(),
            cmp,
            rhs,
        }
    }

    /// Ex. 6.1: max 5x1 + x2, x1 + x2 ≤ 10, x1 ≥ 5, x2 ≥ 4.
    fn example_6_1(x2_min: f64) -> Lp {
        Lp {
            objective: vec![5.0, 1.0],
            rows: vec![
                row(&[(0, 1.0), (1, 1.0)], Cmp::Le, 10.0),
                row(&[(0, 1.0)], Cmp::Ge, 5.0),
                row(&[(1, 1.0)], Cmp::Ge, x2_min),
            ],
        }
    }

    fn assert_optimum(o: &Outcome, x: &[f64], value: f64, tol: f64) {
        let Outcome::Optimal { x: got, value: v } = o else {
            panic!("not optimal: {o:?}");
        };
        assert!((v - value).abs() <= tol, "{v} against {value}");
        for (a, b) in got.iter().zip(x) {
            assert!((a - b).abs() <= tol, "{got:?} against {x:?}");
        }
    }

    #[test]
    fn tv_05_example_6_1_has_its_optimum_at_6_4_with_value_34() {
        let lp = example_6_1(4.0);
        assert_optimum(&solve_simplex(&lp).unwrap(), &[6.0, 4.0], 34.0, 1e-9);
        assert_optimum(&solve_interior(&lp).unwrap(), &[6.0, 4.0], 34.0, 1e-6);
        assert_optimum(
            &solve_by_vertices(&lp, 1e-12).unwrap(),
            &[6.0, 4.0],
            34.0,
            1e-12,
        );
        // Carrier lines: x1 + x2 ≤ 10 and x2 ≥ 4 are tight, x1 ≥ 5 is not.
        let x = [6.0, 4.0];
        assert_eq!(lp.row_value(0, &x), 10.0);
        assert_eq!(lp.row_value(2, &x), 4.0);
        assert!(lp.row_value(1, &x) > 5.0);
    }

    #[test]
    fn tv_06_x2_at_least_6_makes_example_6_1_infeasible() {
        let lp = example_6_1(6.0);
        assert_eq!(solve_simplex(&lp).unwrap(), Outcome::Infeasible);
        assert_eq!(solve_interior(&lp).unwrap(), Outcome::Infeasible);
        assert_eq!(solve_by_vertices(&lp, 1e-12).unwrap(), Outcome::Infeasible);
        // And with no objective, the original constraints are feasible.
        let mut f = example_6_1(4.0);
        f.objective = vec![0.0, 0.0];
        assert_eq!(solve_simplex(&f).unwrap().value(), Some(0.0));
    }

    #[test]
    fn tv_07_the_dual_of_example_6_1_has_its_optimum_at_5_0_4_with_value_34() {
        let dual = example_6_1(4.0).dual();
        // min 10α1 − 5α2 − 4α3 (here max of its negative), α1 − α2 ≥ 5, α1 − α3 ≥ 1.
        assert_eq!(dual.objective, vec![-10.0, 5.0, 4.0]);
        assert_eq!(dual.rows[0].coeffs, vec![(0, 1.0), (1, -1.0)]);
        assert_eq!(dual.rows[1].coeffs, vec![(0, 1.0), (2, -1.0)]);
        assert_eq!((dual.rows[0].rhs, dual.rows[1].rhs), (5.0, 1.0));
        for o in [
            solve_simplex(&dual).unwrap(),
            solve_by_vertices(&dual, 1e-12).unwrap(),
        ] {
            assert_optimum(&o, &[5.0, 0.0, 4.0], -34.0, 1e-9);
        }
        // The other feasible vertex, (5, 0, 0), has the worse dual value 50.
        assert!(dual.is_feasible(&[5.0, 0.0, 0.0], 0.0));
        assert_eq!(dual.row_value(0, &[5.0, 0.0, 0.0]), 5.0);
    }

    #[test]
    fn tv_08_the_carrier_rows_give_the_dual_by_complementary_slackness() {
        // Rows 1 and 3 are tight at (6, 4), so α2 = 0, and α1 − α2 = 5, α1 − α3 = 1.
        let a = nalgebra::Matrix3::new(1.0, -1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let alpha = a
            .lu()
            .solve(&nalgebra::Vector3::new(5.0, 1.0, 0.0))
            .unwrap();
        assert_eq!(alpha, nalgebra::Vector3::new(5.0, 0.0, 4.0));
        let lp = example_6_1(4.0);
        let (aa, b) = lp.le_form();
        // Strong duality: b·α = c·x = 34.
        assert_eq!(b.dot(&alpha), 34.0);
        assert_eq!((aa.transpose() * alpha)[0], 5.0);
    }

    #[test]
    fn tv_09_a_free_variable_is_the_difference_of_two_nonnegative_ones() {
        // max −x s.t. −x ≤ 2, x free → x = y − y'.
        let lp = Lp {
            objective: vec![-1.0, 1.0],
            rows: vec![row(&[(0, -1.0), (1, 1.0)], Cmp::Le, 2.0)],
        };
        let Outcome::Optimal { x, value } = solve_simplex(&lp).unwrap() else {
            panic!("not optimal");
        };
        assert!((value - 2.0).abs() < 1e-9);
        assert!((x[0] - x[1] + 2.0).abs() < 1e-9, "{x:?}");
    }

    /// TV-10: random bounded programs, n = 2..3, m = 3..6: the simplex, the interior point
    /// and the vertex enumeration agree on the status and the optimum.
    #[test]
    fn tv_10_the_solvers_agree_with_the_vertex_oracle_on_random_programs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
        let (mut feasible, mut infeasible) = (0, 0);
        for _ in 0..200 {
            let n = rng.random_range(2..=3);
            let m = rng.random_range(3..=6);
            let mut rows: Vec<Row> = (0..m)
                .map(|_| {
                    let coeffs: Vec<(usize, f64)> = (0..n)
                        .map(|i| (i, rng.random_range(-5i32..=5) as f64))
                        .filter(|(_, v)| *v != 0.0)
                        .collect();
                    let cmp = if rng.random_bool(0.6) {
                        Cmp::Le
                    } else {
                        Cmp::Ge
                    };
                    row(&coeffs, cmp, rng.random_range(-10i32..=20) as f64)
                })
                .collect();
            // A box keeps the region bounded.
            rows.extend((0..n).map(|i| row(&[(i, 1.0)], Cmp::Le, 10.0)));
            let lp = Lp {
                objective: (0..n).map(|_| rng.random_range(-4i32..=4) as f64).collect(),
                rows,
            };
            let oracle = solve_by_vertices(&lp, 1e-9).unwrap();
            let simplex = solve_simplex(&lp).unwrap();
            let interior = solve_interior(&lp).unwrap();
            match (&oracle, &simplex, &interior) {
                (Outcome::Infeasible, Outcome::Infeasible, Outcome::Infeasible) => infeasible += 1,
                (
                    Outcome::Optimal { value: v, .. },
                    Outcome::Optimal { value: s, x },
                    Outcome::Optimal { value: i, .. },
                ) => {
                    assert!((v - s).abs() <= 1e-7, "{lp:?}: {v} against simplex {s}");
                    assert!(
                        (v - i).abs() <= 1e-5 * v.abs().max(1.0),
                        "{lp:?}: {v} against interior {i}"
                    );
                    assert!(lp.is_feasible(x, 1e-7));
                    feasible += 1;
                }
                _ => {
                    panic!("{lp:?}: oracle {oracle:?}, simplex {simplex:?}, interior {interior:?}")
                }
            }
        }
        assert!(
            feasible > 50 && infeasible > 10,
            "{feasible} / {infeasible}"
        );
    }

    #[test]
    fn an_unbounded_program_is_said_so_and_bad_numbers_are_refused() {
        let lp = Lp {
            objective: vec![1.0],
            rows: vec![row(&[(0, 1.0)], Cmp::Ge, 1.0)],
        };
        assert_eq!(solve_simplex(&lp).unwrap(), Outcome::Unbounded);
        assert_eq!(solve_interior(&lp).unwrap(), Outcome::Unbounded);
        let bad = Lp {
            objective: vec![f64::NAN],
            rows: vec![],
        };
        assert!(solve_simplex(&bad).unwrap_err().contains("not finite"));
        let bad = Lp {
            objective: vec![1.0],
            rows: vec![row(&[(3, 1.0)], Cmp::Le, 1.0)],
        };
        assert!(solve_interior(&bad).unwrap_err().contains("out of range"));
        assert!(solve_by_vertices(&bad, 1e-9).is_none());
    }
}
