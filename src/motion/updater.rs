//! The correlation model's training set and its online update (book §7.1, Example 7.1; spec
//! motion.md §3.1): a FIFO of the most recent (surrogate feature, x-ray target) pairs; each
//! new pair is first scored against the current model (the model residual, a diagnostic
//! logged at every x-ray), then appended, the oldest dropped beyond capacity, and the model
//! refitted. Before `min_pairs` pairs there is no model.

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::correlation::{Basis, FitError, LeastSquares, PiecewiseLinear, TwoBranch, TwoPoint};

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
    /// M2 two branches of degree d by breathing direction, blended over β of the range.
    TwoBranch(usize, f64),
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
            ModelKind::TwoBranch(d, beta) => Model::TwoBranch(TwoBranch::fit(x, p, d, beta)?),
        })
    }

    /// The target estimated from feature `x`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        match self {
            Model::TwoPoint(m) => m.predict(x),
            Model::PiecewiseLinear(m) => m.predict(x),
            Model::LeastSquares(m) => m.predict(x),
            Model::TwoBranch(m) => m.predict(x),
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
}
