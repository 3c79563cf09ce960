//! Motion correlation, surrogate → target (book §7.1–7.2; spec motion.md §3.2–3.3): the
//! two-point and piecewise-linear models (M0) and least squares by the normal equations (M1:
//! linear, polynomial, multivariate affine). Every model maps a feature vector `x` (the
//! surrogate, e.g. `(s_a, v_a)`) to a 3-D target position; the fits are per output
//! coordinate. Units are the caller's (the spec works in mm).

use nalgebra::{DMatrix, DVector, Vector3};

/// A training set that does not determine a model.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Features and targets differ in number.
    #[error("{features} feature rows but {targets} targets")]
    Mismatch {
        /// Feature rows.
        features: usize,
        /// Targets.
        targets: usize,
    },
    /// Fewer training pairs than unknowns.
    #[error("{points} training pairs for {unknowns} unknowns")]
    TooFewPoints {
        /// Pairs given.
        points: usize,
        /// Unknowns of the model.
        unknowns: usize,
    },
    /// A feature row of the wrong length.
    #[error("feature row {row} has {got} values, {want} expected")]
    RowLength {
        /// Index of the row.
        row: usize,
        /// Its length.
        got: usize,
        /// The first row's length.
        want: usize,
    },
    /// A NaN or infinite input.
    #[error("training pair {0} has a value that is not finite")]
    NonFinite(usize),
    /// The normal equations are singular (e.g. all features equal).
    #[error("the normal equations are singular: the features do not vary enough")]
    Singular,
}

/// Spec §3.2, M0 two-point model: on the surrogate coordinate `a` of largest range, the
/// training pairs at its minimum and maximum define a line through 3-D, extrapolated
/// linearly (no clamping).
#[derive(Clone, Debug, PartialEq)]
pub struct TwoPoint {
    /// The surrogate coordinate used.
    pub axis: usize,
    lo: (f64, Vector3<f64>),
    hi: (f64, Vector3<f64>),
}

impl TwoPoint {
    /// Fits from feature rows `x` and targets `p`.
    pub fn fit(x: &[Vec<f64>], p: &[Vector3<f64>]) -> Result<Self, FitError> {
        let width = check_rows(x, p, 2)?;
        let range = |a: usize| {
            let (lo, hi) = feature_range(x, a);
            hi - lo
        };
        let axis = (0..width)
            .max_by(|&a, &b| range(a).total_cmp(&range(b)))
            .unwrap_or(0);
        let i_lo = (0..x.len())
            .min_by(|&i, &j| x[i][axis].total_cmp(&x[j][axis]))
            .unwrap_or(0);
        let i_hi = (0..x.len())
            .max_by(|&i, &j| x[i][axis].total_cmp(&x[j][axis]))
            .unwrap_or(0);
        if !(x[i_hi][axis] > x[i_lo][axis]) {
            return Err(FitError::Singular);
        }
        Ok(Self {
            axis,
            lo: (x[i_lo][axis], p[i_lo]),
            hi: (x[i_hi][axis], p[i_hi]),
        })
    }

    /// `p̂ = p_lo + λ (p_hi − p_lo)`, `λ = (s_a − s_lo)/(s_hi − s_lo)`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        let s = x.get(self.axis).copied().unwrap_or(f64::NAN);
        let l = (s - self.lo.0) / (self.hi.0 - self.lo.0);
        self.lo.1 + (self.hi.1 - self.lo.1) * l
    }
}

/// Spec §3.2, piecewise-linear ("a series of line segments"): training pairs sorted by the
/// surrogate coordinate of largest range, interpolated linearly between neighbours and
/// clamped at the ends.
#[derive(Clone, Debug, PartialEq)]
pub struct PiecewiseLinear {
    /// The surrogate coordinate used.
    pub axis: usize,
    knots: Vec<(f64, Vector3<f64>)>,
}

impl PiecewiseLinear {
    /// Fits from feature rows `x` and targets `p`; pairs with equal surrogate values are
    /// averaged into one knot.
    pub fn fit(x: &[Vec<f64>], p: &[Vector3<f64>]) -> Result<Self, FitError> {
        let axis = TwoPoint::fit(x, p)?.axis;
        let mut pairs: Vec<(f64, Vector3<f64>)> =
            x.iter().map(|r| r[axis]).zip(p.iter().copied()).collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut knots: Vec<(f64, Vector3<f64>, usize)> = Vec::new();
        for (s, q) in pairs {
            match knots.last_mut() {
                Some((ls, sum, n)) if *ls == s => {
                    *sum += q;
                    *n += 1;
                }
                _ => knots.push((s, q, 1)),
            }
        }
        Ok(Self {
            axis,
            knots: knots
                .into_iter()
                .map(|(s, sum, n)| (s, sum / n as f64))
                .collect(),
        })
    }

    /// The interpolated target at the feature's surrogate coordinate.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        let s = x.get(self.axis).copied().unwrap_or(f64::NAN);
        let (first, last) = (self.knots[0], self.knots[self.knots.len() - 1]);
        if !(s > first.0) {
            return first.1;
        }
        if s >= last.0 {
            return last.1;
        }
        let k = self.knots.partition_point(|k| k.0 <= s);
        let (a, b) = (self.knots[k - 1], self.knots[k]);
        a.1 + (b.1 - a.1) * ((s - a.0) / (b.0 - a.0))
    }
}

/// Spec §3.3, M1 least squares by the normal equations (book eqs. 7.1–7.5): rows
/// `B_i = (1, x_i)` (affine in every feature) or `(1, t, t², …, t^d)` of one feature (a
/// polynomial of degree d), weights minimising `Σ (B_i·w − p_i)²` per output coordinate.
/// Each feature is centred and scaled to unit range before the powers are built (spec
/// numerics), and `BᵀB w = Bᵀp` is solved by Cholesky with an optional ridge `λ`.
#[derive(Clone, Debug, PartialEq)]
pub struct LeastSquares {
    basis: Basis,
    centre: Vec<f64>,
    scale: Vec<f64>,
    /// Weights per output coordinate, in the scaled basis.
    weights: [DVector<f64>; 3],
}

/// The rows a [`LeastSquares`] fit is built from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// `(1, x_1, …, x_k)`: affine in every feature (degree 1 in one feature: the book's line).
    Affine,
    /// `(1, t, …, t^d)` of feature 0.
    Polynomial(usize),
    /// `(1, t, …, t^d, x_1, …, x_k)`: a polynomial of feature 0 plus the other features
    /// linearly (a surrogate polynomial with a velocity term, for hysteresis).
    PolynomialPlus(usize),
}

impl LeastSquares {
    /// Fits `p ≈ f(x)` with the given basis and ridge `lambda` (0 reproduces the book).
    pub fn fit(
        x: &[Vec<f64>],
        p: &[Vector3<f64>],
        basis: Basis,
        lambda: f64,
    ) -> Result<Self, FitError> {
        let width = check_rows(x, p, 1)?;
        let used = match basis {
            Basis::Affine | Basis::PolynomialPlus(_) => width,
            Basis::Polynomial(_) => 1,
        };
        let mut centre = vec![0.0; used];
        let mut scale = vec![1.0; used];
        for a in 0..used {
            let (lo, hi) = feature_range(x, a);
            centre[a] = 0.5 * (lo + hi);
            scale[a] = if hi > lo { 0.5 * (hi - lo) } else { 1.0 };
        }
        let mut fit = Self {
            basis,
            centre,
            scale,
            weights: [DVector::zeros(0), DVector::zeros(0), DVector::zeros(0)],
        };
        let unknowns = fit.row(&x[0]).len();
        if x.len() < unknowns {
            return Err(FitError::TooFewPoints {
                points: x.len(),
                unknowns,
            });
        }
        let b = DMatrix::from_fn(x.len(), unknowns, |i, j| fit.row(&x[i])[j]);
        let mut btb = b.transpose() * &b;
        for k in 0..unknowns {
            btb[(k, k)] += lambda.max(0.0);
        }
        let chol = btb.cholesky().ok_or(FitError::Singular)?;
        for (c, w) in fit.weights.iter_mut().enumerate() {
            let y = DVector::from_iterator(p.len(), p.iter().map(|q| q[c]));
            *w = chol.solve(&(b.transpose() * y));
            if w.iter().any(|v| !v.is_finite()) {
                return Err(FitError::Singular);
            }
        }
        Ok(fit)
    }

    fn row(&self, x: &[f64]) -> Vec<f64> {
        let z = |a: usize| (x.get(a).copied().unwrap_or(f64::NAN) - self.centre[a]) / self.scale[a];
        match self.basis {
            Basis::Affine => std::iter::once(1.0)
                .chain((0..self.centre.len()).map(z))
                .collect(),
            Basis::Polynomial(d) => {
                let t = z(0);
                std::iter::successors(Some(1.0), |v| Some(v * t))
                    .take(d + 1)
                    .collect()
            }
            Basis::PolynomialPlus(d) => {
                let t = z(0);
                std::iter::successors(Some(1.0), |v| Some(v * t))
                    .take(d + 1)
                    .chain((1..self.centre.len()).map(z))
                    .collect()
            }
        }
    }

    /// The fitted target at feature `x`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        let r = DVector::from_vec(self.row(x));
        Vector3::new(
            self.weights[0].dot(&r),
            self.weights[1].dot(&r),
            self.weights[2].dot(&r),
        )
    }

    /// Σ‖f(x_i) − p_i‖² over a set (the SSE of eq. 7.2, summed over the coordinates).
    pub fn sse(&self, x: &[Vec<f64>], p: &[Vector3<f64>]) -> f64 {
        x.iter()
            .zip(p)
            .map(|(r, q)| (self.predict(r) - q).norm_squared())
            .sum()
    }
}

/// Spec §3.4, M2 hysteresis-aware model (book §7.3, Fig. 7.15): feature rows `(s, v)` are
/// split by breathing direction (`v ≥ 0` inhale, else exhale), a polynomial of degree d in
/// `s` is fitted to each branch, and the current branch's is used. Near the ends of the
/// surrogate's training range the branches are blended towards their mean (`λ` ramps over
/// `β` of the range), and `s` is clamped to the range, so neither branch extrapolates.
#[derive(Clone, Debug, PartialEq)]
pub struct TwoBranch {
    inhale: LeastSquares,
    exhale: LeastSquares,
    range: (f64, f64),
    beta: f64,
}

impl TwoBranch {
    /// Fits from rows `(s, v, …)` and targets; `beta` = 0 turns the blending off (the book's
    /// two lines, with `degree` 1).
    pub fn fit(
        x: &[Vec<f64>],
        p: &[Vector3<f64>],
        degree: usize,
        beta: f64,
    ) -> Result<Self, FitError> {
        let width = check_rows(x, p, 2)?;
        if width < 2 {
            return Err(FitError::RowLength {
                row: 0,
                got: width,
                want: 2,
            });
        }
        let split = |inhale: bool| {
            let (xs, ps): (Vec<Vec<f64>>, Vec<Vector3<f64>>) = x
                .iter()
                .zip(p)
                .filter(|(r, _)| (r[1] >= 0.0) == inhale)
                .map(|(r, q)| (vec![r[0]], *q))
                .unzip();
            LeastSquares::fit(&xs, &ps, Basis::Polynomial(degree), 0.0)
        };
        let (lo, hi) = feature_range(x, 0);
        Ok(Self {
            inhale: split(true)?,
            exhale: split(false)?,
            range: (lo, hi),
            beta: beta.max(0.0),
        })
    }

    /// `p̂ = λ P_branch(s) + (1 − λ) ½ (P_in(s) + P_ex(s))`, `λ = clamp(d_end / (β range))`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        let (lo, hi) = self.range;
        let s = x.first().copied().unwrap_or(f64::NAN).clamp(lo, hi);
        let inhale = x.get(1).is_some_and(|v| *v >= 0.0);
        let (pin, pex) = (self.inhale.predict(&[s]), self.exhale.predict(&[s]));
        let branch = if inhale { pin } else { pex };
        if self.beta == 0.0 || !(hi > lo) {
            return branch;
        }
        let d_end = (s - lo).min(hi - s);
        let l = (d_end / (self.beta * (hi - lo))).clamp(0.0, 1.0);
        branch * l + (pin + pex) * (0.5 * (1.0 - l))
    }
}

/// The smallest and largest value of feature `a` over the rows.
fn feature_range(x: &[Vec<f64>], a: usize) -> (f64, f64) {
    x.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), r| {
            (l.min(r[a]), h.max(r[a]))
        })
}

/// Checks a training set: equal counts, at least `min` pairs, rows of one length, finite.
/// Returns the row length.
fn check_rows(x: &[Vec<f64>], p: &[Vector3<f64>], min: usize) -> Result<usize, FitError> {
    if x.len() != p.len() {
        return Err(FitError::Mismatch {
            features: x.len(),
            targets: p.len(),
        });
    }
    if x.len() < min {
        return Err(FitError::TooFewPoints {
            points: x.len(),
            unknowns: min,
        });
    }
    let width = x[0].len();
    for (i, (r, q)) in x.iter().zip(p).enumerate() {
        if r.len() != width || width == 0 {
            return Err(FitError::RowLength {
                row: i,
                got: r.len(),
                want: width.max(1),
            });
        }
        if r.iter().chain(q.iter()).any(|v| !v.is_finite()) {
            return Err(FitError::NonFinite(i));
        }
    }
    Ok(width)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TV-C1's points as 1-D features and targets on the z coordinate.
    fn tv_c1() -> (Vec<Vec<f64>>, Vec<Vector3<f64>>) {
        let pts = [
            (1.0, 9.0),
            (2.0, 21.0),
            (3.0, 33.0),
            (4.0, 39.0),
            (5.0, 50.0),
        ];
        (
            pts.iter().map(|p| vec![p.0]).collect(),
            pts.iter().map(|p| Vector3::new(0.0, 0.0, p.1)).collect(),
        )
    }

    #[test]
    fn tv_c1_normal_equations_give_the_line_y_10x_plus_0_4() {
        let (x, p) = tv_c1();
        let f = LeastSquares::fit(&x, &p, Basis::Polynomial(1), 0.0).unwrap();
        let line = |t: f64| 10.0 * t + 0.4;
        for t in [-3.0, 0.0, 1.0, 2.5, 5.0, 7.0] {
            assert!((f.predict(&[t]).z - line(t)).abs() < 1e-9, "{t}");
        }
        let residuals: Vec<f64> = x
            .iter()
            .zip(&p)
            .map(|(r, q)| q.z - f.predict(r).z)
            .collect();
        for (r, want) in residuals.iter().zip([-1.4, 0.6, 2.6, -1.4, -0.4]) {
            assert!((r - want).abs() < 1e-9, "{residuals:?}");
        }
        assert!((f.sse(&x, &p) - 11.2).abs() < 1e-9);
        // The affine basis in one feature is the same line.
        let g = LeastSquares::fit(&x, &p, Basis::Affine, 0.0).unwrap();
        assert!((g.predict(&[3.3]).z - line(3.3)).abs() < 1e-9);
    }

    #[test]
    fn tv_c2_the_gradient_of_the_sse_vanishes_at_the_solution() {
        // The fitted line, and the SSE's gradient at it from the data itself:
        // ∂/∂b Σ(b + m x − y)² = 2 Σ(b + m x − y), ∂/∂m = 2 Σ x (b + m x − y).
        let (x, p) = tv_c1();
        let f = LeastSquares::fit(&x, &p, Basis::Polynomial(1), 0.0).unwrap();
        let b = f.predict(&[0.0]).z;
        let m = f.predict(&[1.0]).z - b;
        let (mut gb, mut gm) = (0.0, 0.0);
        for (xi, pi) in x.iter().zip(&p) {
            let r = b + m * xi[0] - pi.z;
            gb += 2.0 * r;
            gm += 2.0 * xi[0] * r;
        }
        assert!(gb.abs() < 1e-9 && gm.abs() < 1e-9, "gradient ({gb}, {gm})");
        // A step off the solution raises the SSE: it is the minimum, not a saddle.
        let sse = |b: f64, m: f64| -> f64 {
            x.iter()
                .zip(&p)
                .map(|(xi, pi)| (b + m * xi[0] - pi.z).powi(2))
                .sum()
        };
        for (db, dm) in [(0.1, 0.0), (0.0, 0.1), (-0.1, 0.05)] {
            assert!(sse(b + db, m + dm) > sse(b, m));
        }
        // The spec's numbers: b = 0.4, m = 10.
        assert!((b - 0.4).abs() < 1e-9 && (m - 10.0).abs() < 1e-9);
    }

    #[test]
    fn tv_c3_the_two_point_model_uses_the_extremes() {
        let (x, p) = tv_c1();
        let f = TwoPoint::fit(&x, &p).unwrap();
        // Through (1, 9) and (5, 50): m = 10.25, b = −1.25, extrapolated.
        for t in [0.0, 1.0, 3.0, 6.0] {
            assert!(
                (f.predict(&[t]).z - (10.25 * t - 1.25)).abs() < 1e-12,
                "{t}"
            );
        }
    }

    #[test]
    fn tv_c5_polynomial_least_squares_of_degrees_2_3_4() {
        let (x, p) = tv_c1();
        let cases: [(usize, Vec<f64>, f64); 3] = [
            (2, vec![-18.0 / 5.0, 94.0 / 7.0, -4.0 / 7.0], 232.0 / 35.0),
            (
                3,
                vec![-53.0 / 5.0, 977.0 / 42.0, -121.0 / 28.0, 5.0 / 12.0],
                289.0 / 70.0,
            ),
            (
                4,
                vec![20.0, -413.0 / 12.0, 739.0 / 24.0, -97.0 / 12.0, 17.0 / 24.0],
                0.0,
            ),
        ];
        for (d, coef, sse) in cases {
            let f = LeastSquares::fit(&x, &p, Basis::Polynomial(d), 0.0).unwrap();
            let poly = |t: f64| coef.iter().rev().fold(0.0, |acc, c| acc * t + c);
            // A degree-d polynomial is fixed by its values at d + 1 points.
            for t in [0.0, 0.5, 1.5, 2.0, 3.7, 6.0] {
                assert!(
                    (f.predict(&[t]).z - poly(t)).abs() < 1e-8,
                    "degree {d} at {t}"
                );
            }
            assert!((f.sse(&x, &p) - sse).abs() < 1e-9, "degree {d}");
        }
    }

    #[test]
    fn a_multivariate_affine_fit_recovers_an_affine_map_in_3_d() {
        // p = A x + c exactly, for 2 features.
        let x: Vec<Vec<f64>> = (0..12)
            .map(|k| vec![(k as f64 * 0.7).sin() * 5.0, (k as f64 * 1.3).cos() * 2.0])
            .collect();
        let f = |r: &[f64]| Vector3::new(1.0 + 2.0 * r[0], -0.5 * r[1], 3.0 + r[0] - r[1]);
        let p: Vec<Vector3<f64>> = x.iter().map(|r| f(r)).collect();
        let fit = LeastSquares::fit(&x, &p, Basis::Affine, 0.0).unwrap();
        for r in [[0.3, -1.0], [4.0, 2.0]] {
            assert!((fit.predict(&r) - f(&r)).norm() < 1e-9);
        }
    }

    #[test]
    fn piecewise_linear_interpolates_between_neighbours_and_clamps() {
        let (x, p) = tv_c1();
        let f = PiecewiseLinear::fit(&x, &p).unwrap();
        assert!((f.predict(&[2.5]).z - 27.0).abs() < 1e-12);
        assert!((f.predict(&[4.0]).z - 39.0).abs() < 1e-12);
        assert_eq!(f.predict(&[-10.0]).z, 9.0);
        assert_eq!(f.predict(&[10.0]).z, 50.0);
    }

    #[test]
    fn bad_training_sets_are_typed_errors() {
        let (x, p) = tv_c1();
        assert!(matches!(
            LeastSquares::fit(&x[..2], &p[..2], Basis::Polynomial(2), 0.0),
            Err(FitError::TooFewPoints {
                points: 2,
                unknowns: 3
            })
        ));
        assert!(matches!(
            LeastSquares::fit(&x, &p[..4], Basis::Affine, 0.0),
            Err(FitError::Mismatch { .. })
        ));
        let flat = vec![vec![1.0]; 5];
        assert_eq!(
            LeastSquares::fit(&flat, &p, Basis::Polynomial(1), 0.0),
            Err(FitError::Singular)
        );
        assert_eq!(TwoPoint::fit(&flat, &p), Err(FitError::Singular));
        let mut nan = x.clone();
        nan[3][0] = f64::NAN;
        assert_eq!(TwoPoint::fit(&nan, &p), Err(FitError::NonFinite(3)));
        let ragged = vec![vec![1.0], vec![2.0, 3.0]];
        assert!(matches!(
            PiecewiseLinear::fit(&ragged, &p[..2]),
            Err(FitError::RowLength { row: 1, .. })
        ));
        assert!(matches!(
            TwoPoint::fit(&[], &[]),
            Err(FitError::TooFewPoints { .. })
        ));
    }

    #[test]
    fn st_11_least_squares_recovers_exact_models() {
        // p = 3 + 2s − 0.5s² on 30 points, and an affine 3 × 3 map.
        let x: Vec<Vec<f64>> = (0..30).map(|k| vec![-3.0 + 0.25 * k as f64]).collect();
        let quad = |s: f64| 3.0 + 2.0 * s - 0.5 * s * s;
        let p: Vec<Vector3<f64>> = x
            .iter()
            .map(|r| Vector3::new(quad(r[0]), 0.0, 0.0))
            .collect();
        let f = LeastSquares::fit(&x, &p, Basis::Polynomial(2), 0.0).unwrap();
        for s in [0.0, 1.0, -1.0] {
            assert!((f.predict(&[s]).x - quad(s)).abs() < 1e-9);
        }
        let a = nalgebra::Matrix3::new(1.0, 2.0, 0.5, -1.0, 0.3, 2.0, 0.0, 1.5, -0.7);
        let b = Vector3::new(0.2, -3.0, 1.0);
        let xs: Vec<Vec<f64>> = (0..30)
            .map(|k| {
                let t = k as f64;
                vec![(0.3 * t).sin(), (0.7 * t).cos(), 0.1 * t]
            })
            .collect();
        let ps: Vec<Vector3<f64>> = xs
            .iter()
            .map(|r| a * Vector3::new(r[0], r[1], r[2]) + b)
            .collect();
        let g = LeastSquares::fit(&xs, &ps, Basis::Affine, 0.0).unwrap();
        for r in &xs {
            assert!((g.predict(r) - (a * Vector3::new(r[0], r[1], r[2]) + b)).norm() < 1e-9);
        }
    }

    /// Spec ST-10's data: H1 surrogate and target, the feature `(s, v)` with
    /// `v = (s(t) − s(t − 0.2))/0.2`.
    fn h1(seed: u64, times: &[f64]) -> (Vec<Vec<f64>>, Vec<Vector3<f64>>) {
        use crate::motion::{Breathing, Preset};
        let mut rng = crate::rng::rng_for(seed, "st/h1");
        let g = Breathing::preset(Preset::H1, 300.0, &mut rng).unwrap();
        let mut noise = crate::rng::rng_for(seed, "st/h1/noise");
        times
            .iter()
            .map(|&t| {
                let (s, p) = g.h1_pair(t, &mut noise);
                let (s_back, _) = g.h1_pair(t - 0.2, &mut noise);
                (vec![s, (s - s_back) / 0.2], Vector3::new(0.0, 0.0, p))
            })
            .unzip()
    }

    /// ST-12: H1, the target shifted by +3 mm at 150 s, an x-ray every 5 s into a FIFO of 15
    /// (refit from 8), affine on (s, v): the first x-ray after the shift has a residual
    /// above 1.5 mm, and once the FIFO holds only post-shift pairs the model's dense RMS per
    /// 5-s segment is back within ±25 % of its pre-shift average (no segment above 1.5×).
    #[test]
    fn st_12_the_model_recovers_from_a_baseline_shift() {
        use crate::motion::updater::{ModelKind, Updater};
        for seed in 0..5 {
            let shifted = |t: f64, p: Vector3<f64>| {
                if t >= 150.0 {
                    p + Vector3::new(0.0, 0.0, 3.0)
                } else {
                    p
                }
            };
            let mut fifo = Updater::new(ModelKind::Affine, 15, 8);
            let (mut before, mut after) = (Vec::new(), Vec::new());
            let mut first_after = None;
            for k in 1..60 {
                let t = 5.0 * k as f64;
                let (x, p) = h1(seed, &[t]);
                let update = fifo.add(x[0].clone(), shifted(t, p[0]));
                if t >= 150.0 && first_after.is_none() {
                    first_after = update.residual;
                }
                if !fifo.has_model() {
                    continue;
                }
                // The dense RMS of this model over the next 5 s.
                let seg: Vec<f64> = (0..50).map(|i| t + 0.1 * i as f64).collect();
                let (xs, ps) = h1(seed, &seg);
                let e = xs
                    .iter()
                    .zip(&ps)
                    .zip(&seg)
                    .map(|((x, p), &ts)| {
                        (fifo.predict(x).unwrap() - shifted(ts, *p)).norm_squared()
                    })
                    .sum::<f64>();
                let rms = (e / seg.len() as f64).sqrt();
                if t + 5.0 <= 150.0 {
                    before.push(rms);
                } else if t >= 150.0 + 15.0 * 5.0 + 5.0 {
                    after.push(rms);
                }
            }
            let first_after = first_after.unwrap();
            assert!(
                first_after > 1.5,
                "seed {seed}: first post-shift residual {first_after}"
            );
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (b, a) = (mean(&before), mean(&after));
            assert!(
                !after.is_empty() && (a / b - 1.0).abs() <= 0.25,
                "seed {seed}: {a} vs {b}"
            );
            assert!(
                after.iter().all(|&r| r <= 1.5 * b),
                "seed {seed}: {after:?} vs {b}"
            );
        }
    }

    /// ST-10's ε-SVR (RBF γ = 0.1 on standardised (s, v), C = 100, ε = 0.1 mm, spec §3.6.7)
    /// trained on `(x, p)`, as a predictor of the target.
    fn st_10_svr(x: &[Vec<f64>], p: &[Vector3<f64>]) -> impl Fn(&[f64]) -> Vector3<f64> {
        let stats: Vec<(f64, f64)> = (0..2)
            .map(|a| {
                let m = x.iter().map(|r| r[a]).sum::<f64>() / x.len() as f64;
                let v = x.iter().map(|r| (r[a] - m).powi(2)).sum::<f64>() / x.len() as f64;
                (m, v.sqrt())
            })
            .collect();
        let std = move |r: &[f64]| -> Vec<f64> {
            (0..2).map(|a| (r[a] - stats[a].0) / stats[a].1).collect()
        };
        let xs: Vec<Vec<f64>> = x.iter().map(|r| std(r)).collect();
        let zs: Vec<f64> = p.iter().map(|q| q.z).collect();
        let svr = crate::motion::svr::Svr::fit(
            &xs,
            &zs,
            crate::motion::svr::Kernel::Rbf { gamma: 0.1 },
            100.0,
            0.1,
            1e-3,
        )
        .unwrap();
        move |r: &[f64]| Vector3::new(0.0, 0.0, svr.predict(&std(r)))
    }

    /// ST-10 with both of its training sizes: on 40 samples the line, the two-line model,
    /// the affine (s, v) model and the SVR each meet their bound, and the SVR beats the
    /// affine model on average; on 20 samples the SVR stays within 0.45 × the line.
    #[test]
    fn st_10_hysteresis_models_beat_the_line_on_h1() {
        use rand::RngExt;
        let (mut svr_sum, mut affine_sum) = (0.0, 0.0);
        for seed in 0..20 {
            let test_t: Vec<f64> = (0..=800).map(|k| 140.0 + 0.2 * k as f64).collect();
            let (xt, pt) = h1(seed, &test_t);
            let rms = |f: &dyn Fn(&[f64]) -> Vector3<f64>| {
                (xt.iter()
                    .zip(&pt)
                    .map(|(r, q)| (f(r) - q).norm_squared())
                    .sum::<f64>()
                    / xt.len() as f64)
                    .sqrt()
            };
            for n_train in [40, 20] {
                let mut pick = crate::rng::rng_for(seed, "st/h1/times");
                let train_t: Vec<f64> = (0..n_train)
                    .map(|_| 10.0 + 120.0 * pick.random::<f64>())
                    .collect();
                let (x, p) = h1(seed, &train_t);
                let s_only: Vec<Vec<f64>> = x.iter().map(|r| vec![r[0]]).collect();
                let line = LeastSquares::fit(&s_only, &p, Basis::Polynomial(1), 0.0).unwrap();
                let r_line = rms(&|r| line.predict(&r[..1]));
                let r_svr = rms(&st_10_svr(&x, &p));
                if n_train == 20 {
                    assert!(
                        r_svr <= 0.45 * r_line,
                        "seed {seed}, 20 samples: SVR {r_svr} (line {r_line})"
                    );
                    continue;
                }
                assert!((2.0..=3.0).contains(&r_line), "seed {seed}: line {r_line}");
                let two = TwoBranch::fit(&x, &p, 1, 0.0).unwrap();
                let r_two = rms(&|r| two.predict(r));
                assert!(
                    r_two <= 0.8 * r_line,
                    "seed {seed}: two lines {r_two} vs {r_line}"
                );
                let affine = LeastSquares::fit(&x, &p, Basis::Affine, 0.0).unwrap();
                let r_aff = rms(&|r| affine.predict(r));
                assert!(r_aff <= 0.6, "seed {seed}: affine (s, v) {r_aff}");
                assert!(
                    r_svr <= 0.5 && r_svr <= 0.25 * r_line,
                    "seed {seed}: SVR {r_svr} (line {r_line})"
                );
                svr_sum += r_svr;
                affine_sum += r_aff;
            }
        }
        assert!(svr_sum < affine_sum, "{svr_sum} vs {affine_sum}");
    }
}
