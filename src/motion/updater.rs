//! The correlation model's training set and its online update (book §7.1, Example 7.1; spec
//! motion.md §3.1): a FIFO of the most recent (surrogate feature, x-ray target) pairs; each
//! new pair is first scored against the current model (the model residual, a diagnostic
//! logged at every x-ray), then appended, the oldest dropped beyond capacity, and the model
//! refitted. Before `min_pairs` pairs there is no model.

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::correlation::{Basis, FitError, LeastSquares, PiecewiseLinear, TwoBranch, TwoPoint};
use super::svr::{Kernel, Svr, SvrError};

/// The correlation model kinds (spec §9 `correlation.model`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelKind {
    /// M0 two-point.
    TwoPoint,
    /// M0 piecewise-linear.
    PiecewiseLinear,
    /// M1 polynomial of degree d in the first feature.
    Polynomial(usize),
    /// M1 affine in every feature.
    Affine,
    /// M1 polynomial of degree d in the first feature plus the others linearly.
    PolynomialPlus(usize),
    /// M2 two branches of degree d by breathing direction, blended over β of the range.
    TwoBranch(usize, f64),
    /// M3 ε-SVR per output coordinate on standardised features (spec §3.6.7: RBF γ,
    /// C, ε in the target's unit).
    Svr {
        /// RBF γ on the standardised features.
        gamma: f64,
        /// Box C.
        c: f64,
        /// Tube half-width ε.
        epsilon: f64,
    },
}

/// M3: one SVR per output coordinate, on features standardised by the training mean and
/// standard deviation.
#[derive(Clone, Debug, PartialEq)]
pub struct SvrModel {
    mean: Vec<f64>,
    std: Vec<f64>,
    axes: [Svr; 3],
}

impl SvrModel {
    fn standardise(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(self.mean.iter().zip(&self.std))
            .map(|(v, (m, s))| (v - m) / s)
            .collect()
    }

    /// Fits one SVR per coordinate.
    pub fn fit(
        x: &[Vec<f64>],
        p: &[Vector3<f64>],
        kernel: Kernel,
        c: f64,
        epsilon: f64,
    ) -> Result<Self, FitError> {
        let width = x.first().map_or(0, Vec::len);
        if x.len() != p.len() || x.len() < 2 || width == 0 {
            return Err(FitError::TooFewPoints {
                points: x.len().min(p.len()),
                unknowns: 2,
            });
        }
        let n = x.len() as f64;
        let mean: Vec<f64> = (0..width)
            .map(|a| x.iter().map(|r| r[a]).sum::<f64>() / n)
            .collect();
        let std: Vec<f64> = (0..width)
            .map(|a| {
                let v = x.iter().map(|r| (r[a] - mean[a]).powi(2)).sum::<f64>() / n;
                if v > 0.0 { v.sqrt() } else { 1.0 }
            })
            .collect();
        let mut model = Self {
            mean,
            std,
            axes: std::array::from_fn(|_| Svr::empty(kernel)),
        };
        let xs: Vec<Vec<f64>> = x.iter().map(|r| model.standardise(r)).collect();
        for k in 0..3 {
            let y: Vec<f64> = p.iter().map(|q| q[k]).collect();
            model.axes[k] = Svr::fit(&xs, &y, kernel, c, epsilon, 1e-3).map_err(|e| match e {
                SvrError::NonFinite(i) => FitError::NonFinite(i),
                _ => FitError::Singular,
            })?;
        }
        Ok(model)
    }

    /// The target at feature `x`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        let z = self.standardise(x);
        Vector3::new(
            self.axes[0].predict(&z),
            self.axes[1].predict(&z),
            self.axes[2].predict(&z),
        )
    }
}

/// A fitted model of any kind.
#[derive(Clone, Debug, PartialEq)]
pub enum Model {
    /// M0 two-point.
    TwoPoint(TwoPoint),
    /// M0 piecewise-linear.
    PiecewiseLinear(PiecewiseLinear),
    /// M1 least squares.
    LeastSquares(LeastSquares),
    /// M2 two branches.
    TwoBranch(TwoBranch),
    /// M3 SVR.
    Svr(Box<SvrModel>),
}

impl Model {
    /// Fits a model of `kind` to the pairs.
    pub fn fit(kind: ModelKind, x: &[Vec<f64>], p: &[Vector3<f64>]) -> Result<Self, FitError> {
        Ok(match kind {
            ModelKind::TwoPoint => Model::TwoPoint(TwoPoint::fit(x, p)?),
            ModelKind::PiecewiseLinear => Model::PiecewiseLinear(PiecewiseLinear::fit(x, p)?),
            ModelKind::Polynomial(d) => {
                Model::LeastSquares(LeastSquares::fit(x, p, Basis::Polynomial(d), 0.0)?)
            }
            ModelKind::Affine => Model::LeastSquares(LeastSquares::fit(x, p, Basis::Affine, 0.0)?),
            ModelKind::PolynomialPlus(d) => {
                Model::LeastSquares(LeastSquares::fit(x, p, Basis::PolynomialPlus(d), 0.0)?)
            }
            ModelKind::TwoBranch(d, beta) => Model::TwoBranch(TwoBranch::fit(x, p, d, beta)?),
            ModelKind::Svr { gamma, c, epsilon } => Model::Svr(Box::new(SvrModel::fit(
                x,
                p,
                Kernel::Rbf { gamma },
                c,
                epsilon,
            )?)),
        })
    }

    /// The target estimated from feature `x`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        match self {
            Model::TwoPoint(m) => m.predict(x),
            Model::PiecewiseLinear(m) => m.predict(x),
            Model::LeastSquares(m) => m.predict(x),
            Model::TwoBranch(m) => m.predict(x),
            Model::Svr(m) => m.predict(x),
        }
    }
}

/// What adding a pair did.
#[derive(Clone, Debug, PartialEq)]
pub struct Update {
    /// `‖f(x_new) − p_new‖` with the model before the pair (None before the first model).
    pub residual: Option<f64>,
    /// The refit failed (the model before it is kept).
    pub refit_error: Option<FitError>,
}

/// The training FIFO and the current model.
#[derive(Clone, Debug, PartialEq)]
pub struct Updater {
    kind: ModelKind,
    capacity: usize,
    min_pairs: usize,
    pairs: VecDeque<(Vec<f64>, Vector3<f64>)>,
    model: Option<Model>,
}

impl Updater {
    /// A model of `kind` over the latest `capacity` pairs, fitted from `min_pairs` on
    /// (spec defaults: 15 and 8 for the least-squares models).
    pub fn new(kind: ModelKind, capacity: usize, min_pairs: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            kind,
            capacity,
            min_pairs: min_pairs.clamp(1, capacity),
            pairs: VecDeque::new(),
            model: None,
        }
    }

    /// Scores the pair against the current model, appends it and refits.
    pub fn add(&mut self, x: Vec<f64>, p: Vector3<f64>) -> Update {
        let residual = self.model.as_ref().map(|m| (m.predict(&x) - p).norm());
        self.pairs.push_back((x, p));
        while self.pairs.len() > self.capacity {
            self.pairs.pop_front();
        }
        let mut refit_error = None;
        if self.pairs.len() >= self.min_pairs {
            let (xs, ps): (Vec<Vec<f64>>, Vec<Vector3<f64>>) = self.pairs.iter().cloned().unzip();
            match Model::fit(self.kind, &xs, &ps) {
                Ok(m) => self.model = Some(m),
                Err(e) => refit_error = Some(e),
            }
        }
        Update {
            residual,
            refit_error,
        }
    }

    /// The target estimated from feature `x`, once there is a model.
    pub fn predict(&self, x: &[f64]) -> Option<Vector3<f64>> {
        self.model.as_ref().map(|m| m.predict(x))
    }

    /// Whether there is a model.
    pub fn has_model(&self) -> bool {
        self.model.is_some()
    }

    /// Forgets the model and every pair but the newest: after a residual alarm the old
    /// pairs describe a patient that is no longer there (spec §3.1 "outdated model"), and
    /// a window mixing both would fit neither.
    pub fn restart(&mut self) {
        while self.pairs.len() > 1 {
            self.pairs.pop_front();
        }
        self.model = None;
    }

    /// The range of feature `a` over the pairs held.
    pub fn feature_range(&self, a: usize) -> Option<(f64, f64)> {
        let mut it = self.pairs.iter().filter_map(|(x, _)| x.get(a).copied());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v))))
    }

    /// Pairs held.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether it holds no pair.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_appears_at_min_pairs_scores_new_pairs_and_follows_a_shift() {
        // Target = 5 s + 1 (mm) on the z axis, then +3 mm from pair 30 on.
        let mut u = Updater::new(ModelKind::Affine, 15, 8);
        let target = |k: usize, s: f64| 5.0 * s + 1.0 + if k >= 30 { 3.0 } else { 0.0 };
        let s_of = |k: usize| (k as f64 * 0.9).sin();
        let mut residuals = Vec::new();
        for k in 0..60 {
            let s = s_of(k);
            assert_eq!(u.predict(&[s]).is_some(), k >= 8, "pair {k}");
            let up = u.add(vec![s], Vector3::new(0.0, 0.0, target(k, s)));
            assert!(up.refit_error.is_none());
            residuals.push(up.residual);
        }
        assert!(residuals[..8].iter().all(Option::is_none));
        // Exact data: no residual before the shift, 3 mm at the first pair after it.
        assert!(residuals[8..30].iter().all(|r| r.unwrap() < 1e-9));
        assert!((residuals[30].unwrap() - 3.0).abs() < 1e-9);
        // Once the FIFO holds only post-shift pairs, the model is exact again.
        assert!(residuals[45..].iter().all(|r| r.unwrap() < 1e-9));
        assert_eq!(u.len(), 15);
        let s = 0.3;
        assert!((u.predict(&[s]).unwrap().z - (5.0 * s + 4.0)).abs() < 1e-9);
    }

    #[test]
    fn a_failed_refit_keeps_the_last_model() {
        let mut u = Updater::new(ModelKind::Polynomial(1), 3, 2);
        u.add(vec![0.0], Vector3::new(0.0, 0.0, 1.0));
        u.add(vec![1.0], Vector3::new(0.0, 0.0, 3.0));
        u.add(vec![1.0], Vector3::new(0.0, 0.0, 3.0));
        let before = u.predict(&[0.5]).unwrap();
        assert!((before.z - 2.0).abs() < 1e-12);
        // Three equal features cannot fit a line: the earlier model stays.
        let up = u.add(vec![1.0], Vector3::new(0.0, 0.0, 3.0));
        assert_eq!(up.refit_error, Some(FitError::Singular));
        assert_eq!(u.predict(&[0.5]).unwrap(), before);
    }

    #[test]
    fn an_svr_model_learns_a_loop_from_position_and_velocity() {
        // Target z = 10 b(t − 0.4) against surrogate 2 b(t): a hysteresis loop in s alone.
        let b = |t: f64| (std::f64::consts::PI * t / 4.0).sin().powi(2);
        let row = |t: f64| {
            let s = 2.0 * b(t);
            vec![s, (s - 2.0 * b(t - 0.2)) / 0.2]
        };
        let mut u = Updater::new(
            ModelKind::Svr {
                gamma: 0.1,
                c: 100.0,
                epsilon: 0.1,
            },
            40,
            8,
        );
        for k in 0..40 {
            let t = 10.0 + 2.9 * k as f64;
            u.add(row(t), Vector3::new(0.0, 0.0, 10.0 * b(t - 0.4)));
        }
        let mut sq = 0.0;
        for k in 0..200 {
            let t = 140.0 + 0.37 * k as f64;
            sq += (u.predict(&row(t)).unwrap().z - 10.0 * b(t - 0.4)).powi(2);
        }
        let rms = (sq / 200.0).sqrt();
        assert!(rms < 0.5, "{rms}");
    }
}
