//! Small linear-algebra methods the book discusses by name: the Kaczmarz projection sweep
//! (ART, book Ex. 1.2 and §7.2's "intersection of planes"), the stationary point of a quadratic
//! under linear equality constraints by Lagrange multipliers (book Ex. 7.4/7.5, eqs. 7.37–7.42),
//! and the linear program of Ex. 6.1/6.2 with its dual, by vertex enumeration (small
//! problems only: the book's examples and tests).

use nalgebra::{DMatrix, DVector};

/// One cyclic Kaczmarz sweep over the rows of `a x = b`: x is projected onto each row's
/// hyperplane in turn (book Ex. 1.2, ART; §7.2 notes it does not yield the least-squares
/// solution of an inconsistent system, spec TV-C4). Rows of zero norm are skipped.
pub fn kaczmarz_sweep(a: &DMatrix<f64>, b: &DVector<f64>, x: &mut DVector<f64>, order: &[usize]) {
    for &i in order {
        if i >= a.nrows() {
            continue;
        }
        let row = a.row(i);
        let norm2 = row.norm_squared();
        if norm2 > 0.0 {
            let r = (b[i] - (row * &*x)[0]) / norm2;
            *x += row.transpose() * r;
        }
    }
}

/// The stationary point of `f(x) = ½ xᵀHx + gᵀx` subject to `A x = c` with the book's
/// Lagrangian `Λ = f − αᵀ(Ax − c)` (book Ex. 7.4, eqs. 7.37–7.39, 7.42): solves `Hx + g = Aᵀα`, `Ax = c`.
/// Returns `(x, α)`, or None if the KKT matrix is singular.
pub fn lagrange_stationary_point(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    a: &DMatrix<f64>,
    c: &DVector<f64>,
) -> Option<(DVector<f64>, DVector<f64>)> {
    let (n, m) = (h.nrows(), a.nrows());
    if h.ncols() != n || g.len() != n || a.ncols() != n || c.len() != m {
        return None;
    }
    let mut kkt = DMatrix::zeros(n + m, n + m);
    kkt.view_mut((0, 0), (n, n)).copy_from(h);
    kkt.view_mut((0, n), (n, m)).copy_from(&(-a.transpose()));
    kkt.view_mut((n, 0), (m, n)).copy_from(a);
    let mut rhs = DVector::zeros(n + m);
    rhs.rows_mut(0, n).copy_from(&(-g));
    rhs.rows_mut(n, m).copy_from(c);
    let sol = kkt.lu().solve(&rhs)?;
    sol.iter()
        .all(|v| v.is_finite())
        .then(|| (sol.rows(0, n).into_owned(), sol.rows(n, m).into_owned()))
}

/// The optimum of a small linear program and its dual (book Ex. 6.1/6.2).
#[derive(Clone, Debug, PartialEq)]
pub struct LpSolution {
    /// The optimal vertex x₀.
    pub x: DVector<f64>,
    /// `cᵀx₀`.
    pub value: f64,
    /// The dual variables α ≥ 0 (one per constraint, zero off the carrier lines).
    pub dual: DVector<f64>,
}

/// Maximises `cᵀx` subject to `A x ≤ b` (n variables) by enumerating the vertices, the
/// points where n constraints hold with equality (the book's geometric argument of
/// Ex. 6.1: an optimum is attained at a vertex). The dual `min bᵀα, Aᵀα = c, α ≥ 0` is
/// read off the optimum's carrier constraints. None if no vertex is feasible, or the
/// optimum's dual is not non-negative (an unbounded direction). Cost C(m, n) solves: for
/// the small problems of the book and the tests.
pub fn maximise_small_lp(
    c: &DVector<f64>,
    a: &DMatrix<f64>,
    b: &DVector<f64>,
) -> Option<LpSolution> {
    let (m, n) = (a.nrows(), a.ncols());
    if c.len() != n || b.len() != m || n == 0 || m < n || m > 24 {
        return None;
    }
    let tol = 1e-9 * (1.0 + b.amax());
    let mut best: Option<(f64, DVector<f64>, Vec<usize>)> = None;
    let mut subset: Vec<usize> = (0..n).collect();
    loop {
        let sub = DMatrix::from_fn(n, n, |i, j| a[(subset[i], j)]);
        let rhs = DVector::from_fn(n, |i, _| b[subset[i]]);
        if let Some(x) = sub
            .lu()
            .solve(&rhs)
            .filter(|x| x.iter().all(|v| v.is_finite()))
        {
            let feasible = (0..m).all(|i| (a.row(i) * &x)[0] <= b[i] + tol);
            let value = c.dot(&x);
            if feasible && best.as_ref().is_none_or(|(v, _, _)| value > *v + tol) {
                best = Some((value, x, subset.clone()));
            }
        }
        // Next n-subset of 0..m in lexicographic order.
        let mut k = n;
        while k > 0 && subset[k - 1] == m - n + k - 1 {
            k -= 1;
        }
        if k == 0 {
            break;
        }
        subset[k - 1] += 1;
        for i in k..n {
            subset[i] = subset[i - 1] + 1;
        }
    }
    let (value, x, carriers) = best?;
    // Aᵀ_S α_S = c on the carrier constraints.
    let at = DMatrix::from_fn(n, n, |i, j| a[(carriers[j], i)]);
    let alpha_s = at.lu().solve(c)?;
    if alpha_s.iter().any(|&v| v < -1e-9) {
        return None;
    }
    let mut dual = DVector::zeros(m);
    for (j, &i) in carriers.iter().enumerate() {
        dual[i] = alpha_s[j].max(0.0);
    }
    Some(LpSolution { x, value, dual })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TV-C4: cyclic Kaczmarz on the five TV-C1 equations b + m x_i = y_i settles into a
    /// limit cycle whose end-of-sweep point (−0.426, 10.085) is not the least-squares line
    /// (0.4, 10).
    #[test]
    fn tv_c4_kaczmarz_does_not_reach_the_least_squares_line() {
        let a = DMatrix::from_row_slice(5, 2, &[1., 1., 1., 2., 1., 3., 1., 4., 1., 5.]);
        let b = DVector::from_vec(vec![9., 21., 33., 39., 50.]);
        let mut x = DVector::zeros(2);
        for _ in 0..2000 {
            kaczmarz_sweep(&a, &b, &mut x, &[0, 1, 2, 3, 4]);
        }
        assert!(
            (x[0] + 0.426).abs() < 1e-3 && (x[1] - 10.085).abs() < 1e-3,
            "{x}"
        );
        let before = x.clone();
        kaczmarz_sweep(&a, &b, &mut x, &[0, 1, 2, 3, 4]);
        assert!((&x - &before).norm() < 1e-9, "a limit cycle of one sweep");
        assert!((x[0] - 0.4).abs() > 0.5);
        // The ten intersections of two of the lines (the book's "2 lines chosen at random").
        let pairs = [
            ((0, 1), (-3.0, 12.0)),
            ((0, 2), (-3.0, 12.0)),
            ((0, 3), (-1.0, 10.0)),
            ((0, 4), (-1.25, 10.25)),
            ((1, 2), (-3.0, 12.0)),
            ((1, 3), (3.0, 9.0)),
            ((1, 4), (5.0 / 3.0, 29.0 / 3.0)),
            ((2, 3), (15.0, 6.0)),
            ((2, 4), (7.5, 8.5)),
            ((3, 4), (-5.0, 11.0)),
        ];
        for ((i, j), (bw, mw)) in pairs {
            let m2 = nalgebra::Matrix2::new(a[(i, 0)], a[(i, 1)], a[(j, 0)], a[(j, 1)]);
            let s = m2.lu().solve(&nalgebra::Vector2::new(b[i], b[j])).unwrap();
            assert!(
                (s[0] - bw).abs() < 1e-12 && (s[1] - mw).abs() < 1e-12,
                "({i}, {j}): {s}"
            );
        }
        // In random order it wanders about the least-squares line (spec: std ≈ (0.42, 0.51)).
        use rand::{SeedableRng, seq::SliceRandom};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut order = [0, 1, 2, 3, 4];
        let mut ends = Vec::new();
        for k in 0..4000 {
            order.shuffle(&mut rng);
            kaczmarz_sweep(&a, &b, &mut x, &order);
            if k >= 1000 {
                ends.push((x[0], x[1]));
            }
        }
        let n = ends.len() as f64;
        let mean = ends
            .iter()
            .fold((0.0, 0.0), |s, e| (s.0 + e.0 / n, s.1 + e.1 / n));
        let sd = ends.iter().fold((0.0f64, 0.0f64), |s, e| {
            (
                s.0 + (e.0 - mean.0).powi(2) / n,
                s.1 + (e.1 - mean.1).powi(2) / n,
            )
        });
        let sd = (sd.0.sqrt(), sd.1.sqrt());
        assert!(
            (sd.0 - 0.42).abs() < 0.1 && (sd.1 - 0.51).abs() < 0.12,
            "random-order spread {sd:?}"
        );
    }

    /// TV-C14: min x² + y² s.t. x + y = 2 → (1, 1), α = 2, f = 2.
    #[test]
    fn tv_c14_lagrange_minimum_on_a_line() {
        let (x, al) = lagrange_stationary_point(
            &(DMatrix::identity(2, 2) * 2.0),
            &DVector::zeros(2),
            &DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
            &DVector::from_vec(vec![2.0]),
        )
        .unwrap();
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12);
        assert!((al[0] - 2.0).abs() < 1e-12);
        assert!((x.norm_squared() - 2.0).abs() < 1e-12);
    }

    /// TV-C15: max −x² − y² s.t. x + 2y = 5 → (1, 2), α = −2, f = −5.
    #[test]
    fn tv_c15_lagrange_level_curve_example() {
        let (x, al) = lagrange_stationary_point(
            &(DMatrix::identity(2, 2) * -2.0),
            &DVector::zeros(2),
            &DMatrix::from_row_slice(1, 2, &[1.0, 2.0]),
            &DVector::from_vec(vec![5.0]),
        )
        .unwrap();
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12);
        assert!((al[0] + 2.0).abs() < 1e-12);
        assert!((-x.norm_squared() + 5.0).abs() < 1e-12);
    }

    /// TV-C16 (Ex. 7.5a): max cᵀx s.t. Ax = b → x = (6, 4), α = A⁻ᵀc = (5, −4),
    /// Λ = bᵀα = cᵀx = 34.
    #[test]
    fn tv_c16_linear_objective_under_equalities() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        let b = DVector::from_vec(vec![10.0, 4.0]);
        let c = DVector::from_vec(vec![5.0, 1.0]);
        let (x, al) = lagrange_stationary_point(&DMatrix::zeros(2, 2), &(-&c), &a, &b).unwrap();
        assert!((x[0] - 6.0).abs() < 1e-12 && (x[1] - 4.0).abs() < 1e-12);
        // The book maximises cᵀx (Λ = cᵀx − αᵀ(Ax − b)); the helper's f is −cᵀx, so its
        // multipliers are the negated ones.
        assert!((-al[0] - 5.0).abs() < 1e-12 && (-al[1] + 4.0).abs() < 1e-12);
        assert!((b.dot(&(-&al)) - 34.0).abs() < 1e-12 && (c.dot(&x) - 34.0).abs() < 1e-12);
    }

    /// TV-C17 (Ex. 6.1/6.2): max 5x1 + x2 s.t. x1 + x2 ≤ 10, x1 ≥ 5, x2 ≥ 4 → (6, 4),
    /// value 34; dual α = (5, 0, 4), value 34, non-zero on carrier lines 1 and 3.
    #[test]
    fn tv_c17_lp_and_its_dual() {
        let a = DMatrix::from_row_slice(3, 2, &[1.0, 1.0, -1.0, 0.0, 0.0, -1.0]);
        let b = DVector::from_vec(vec![10.0, -5.0, -4.0]);
        let c = DVector::from_vec(vec![5.0, 1.0]);
        let s = maximise_small_lp(&c, &a, &b).unwrap();
        assert!((s.x[0] - 6.0).abs() < 1e-12 && (s.x[1] - 4.0).abs() < 1e-12);
        assert!((s.value - 34.0).abs() < 1e-12);
        let want = [5.0, 0.0, 4.0];
        for i in 0..3 {
            assert!((s.dual[i] - want[i]).abs() < 1e-12, "{}", s.dual);
        }
        assert!((b.dot(&s.dual) - 34.0).abs() < 1e-12);
        // Dual feasibility: Aᵀα ≥ c.
        let at_alpha = a.transpose() * &s.dual;
        assert!(at_alpha[0] >= 5.0 - 1e-12 && at_alpha[1] >= 1.0 - 1e-12);
        // Unbounded or infeasible programs give None, not a wrong vertex.
        let unbounded = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -1.0]);
        assert!(maximise_small_lp(&c, &unbounded, &DVector::zeros(2)).is_none());
        let infeasible = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
        assert!(
            maximise_small_lp(
                &DVector::from_vec(vec![1.0]),
                &infeasible,
                &DVector::from_vec(vec![-1.0, -1.0])
            )
            .is_none()
        );
    }
}
