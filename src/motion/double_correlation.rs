//! Double correlation (book §7.4, Fig. 7.20, §10.1; spec motion.md §3.8): marker-less
//! tracking by two models chained at run time. Model 1 maps the external surrogate to the
//! respiratory state (in the book: the phase and shift found by matching live x-rays with the
//! DRRs of a 4D CT); model 2 maps that state to the target marked in each CT phase,
//! `p̂ = model2(model1(x))`. The state is the circular phase φ ∈ [0, 1) (spec A-33: a rib
//! position alone cannot tell inhale from exhale): model 1 is a pair of RBF ε-SVRs from the
//! standardised surrogate features to `(cos 2πφ, sin 2πφ)`, which avoids the wrap-around;
//! model 2 interpolates the K phase targets periodically. The rigid shift the DRR match
//! reports with the phase is added to the estimate ([`PhaseUpdater`]).

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::correlation::FitError;
use super::svr::{Kernel, Svr, SvrError};
use super::updater::Update;

/// Model 2: the targets marked in K equally spaced phases `φ_k = k/K` of a 4D CT.
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseTargets {
    targets: Vec<Vector3<f64>>,
}

impl PhaseTargets {
    /// From the targets of phases 0..K (K ≥ 2, finite).
    pub fn new(targets: Vec<Vector3<f64>>) -> Result<Self, FitError> {
        if targets.len() < 2 {
            return Err(FitError::TooFewPoints {
                points: targets.len(),
                unknowns: 2,
            });
        }
        if let Some(i) = targets
            .iter()
            .position(|t| t.iter().any(|v| !v.is_finite()))
        {
            return Err(FitError::NonFinite(i));
        }
        Ok(Self { targets })
    }

    fn split(&self, phase: f64) -> (usize, f64) {
        let k = self.targets.len() as f64;
        let u = phase.rem_euclid(1.0) * k;
        let i = (u.floor() as usize).min(self.targets.len() - 1);
        (i, u - i as f64)
    }

    /// Periodic piecewise-linear interpolation at `phase` (any real; taken mod 1).
    pub fn interpolate(&self, phase: f64) -> Vector3<f64> {
        if !phase.is_finite() {
            return Vector3::repeat(f64::NAN);
        }
        let (i, w) = self.split(phase);
        let j = (i + 1) % self.targets.len();
        self.targets[i] * (1.0 - w) + self.targets[j] * w
    }

    /// The target of the nearest phase (the lookup a 4D CT alone gives).
    pub fn nearest(&self, phase: f64) -> Vector3<f64> {
        if !phase.is_finite() {
            return Vector3::repeat(f64::NAN);
        }
        let (i, w) = self.split(phase);
        let k = if w < 0.5 {
            i
        } else {
            (i + 1) % self.targets.len()
        };
        self.targets[k]
    }
}

/// Model 1: surrogate features → respiratory phase.
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseModel {
    mean: Vec<f64>,
    scale: Vec<f64>,
    cos: Svr,
    sin: Svr,
}

/// The SVR settings of model 1 (ST-14: γ = 0.5, C = 100, ε = 0.02).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseSvr {
    /// RBF γ on the standardised features.
    pub gamma: f64,
    /// Box C.
    pub c: f64,
    /// Tube ε (on cos/sin, unitless).
    pub epsilon: f64,
}

impl Default for PhaseSvr {
    fn default() -> Self {
        Self {
            gamma: 0.5,
            c: 100.0,
            epsilon: 0.02,
        }
    }
}

impl PhaseModel {
    /// Trains on feature rows `x` (e.g. surrogate position and velocity) with their phases
    /// (from the DRR match in the book; any real, taken mod 1).
    pub fn fit(x: &[Vec<f64>], phase: &[f64], s: PhaseSvr) -> Result<Self, SvrError> {
        if x.is_empty() || phase.len() != x.len() {
            return Err(SvrError::Shape {
                inputs: x.len(),
                outputs: phase.len(),
            });
        }
        let dim = x[0].len();
        let n = x.len() as f64;
        let mean: Vec<f64> = (0..dim)
            .map(|k| {
                x.iter()
                    .map(|r| r.get(k).copied().unwrap_or(f64::NAN))
                    .sum::<f64>()
                    / n
            })
            .collect();
        let scale: Vec<f64> = (0..dim)
            .map(|k| {
                let var = x
                    .iter()
                    .map(|r| (r.get(k).copied().unwrap_or(f64::NAN) - mean[k]).powi(2))
                    .sum::<f64>()
                    / n;
                // A constant feature carries no information; leave it unscaled.
                if var > 0.0 { var.sqrt() } else { 1.0 }
            })
            .collect();
        let z: Vec<Vec<f64>> = x.iter().map(|r| standardise(r, &mean, &scale)).collect();
        let angle: Vec<f64> = phase.iter().map(|p| std::f64::consts::TAU * p).collect();
        let kernel = Kernel::Rbf { gamma: s.gamma };
        let cos: Vec<f64> = angle.iter().map(|a| a.cos()).collect();
        let sin: Vec<f64> = angle.iter().map(|a| a.sin()).collect();
        Ok(Self {
            cos: Svr::fit(&z, &cos, kernel, s.c, s.epsilon, 1e-3)?,
            sin: Svr::fit(&z, &sin, kernel, s.c, s.epsilon, 1e-3)?,
            mean,
            scale,
        })
    }

    /// The phase in [0, 1) of features `x`.
    pub fn phase(&self, x: &[f64]) -> f64 {
        let z = standardise(x, &self.mean, &self.scale);
        let (c, s) = (self.cos.predict(&z), self.sin.predict(&z));
        (s.atan2(c) / std::f64::consts::TAU).rem_euclid(1.0)
    }
}

fn standardise(x: &[f64], mean: &[f64], scale: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(mean.iter().zip(scale))
        .map(|(v, (m, s))| (v - m) / s)
        .collect()
}

/// The chain `p̂ = model2(model1(x))`.
#[derive(Clone, Debug, PartialEq)]
pub struct DoubleCorrelation {
    /// Model 1.
    pub phase: PhaseModel,
    /// Model 2.
    pub targets: PhaseTargets,
}

impl DoubleCorrelation {
    /// The target estimate for surrogate features `x`.
    pub fn predict(&self, x: &[f64]) -> Vector3<f64> {
        self.targets.interpolate(self.phase.phase(x))
    }
}

/// The online form of the chain (the double-correlation counterpart of
/// [`super::updater::Updater`]): a FIFO of the latest (surrogate features, matched phase,
/// rigid shift) triples; each new one is scored against the current chain (the residual is
/// the distance between the estimate and the target the match shows, `model2(φ_k) +
/// shift`), appended, and model 1 refitted. The estimate adds the mean shift of the window:
/// after a residual alarm the window restarts, so a patient's step does not linger.
#[derive(Clone, Debug, PartialEq)]
pub struct PhaseUpdater {
    targets: PhaseTargets,
    svr: PhaseSvr,
    capacity: usize,
    min_pairs: usize,
    pairs: VecDeque<(Vec<f64>, f64, Vector3<f64>)>,
    model: Option<PhaseModel>,
}

impl PhaseUpdater {
    /// A chain to the `targets`, model 1 over the latest `capacity` matches, fitted from
    /// `min_pairs` on.
    pub fn new(targets: PhaseTargets, svr: PhaseSvr, capacity: usize, min_pairs: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            targets,
            svr,
            capacity,
            min_pairs: min_pairs.clamp(1, capacity),
            pairs: VecDeque::new(),
            model: None,
        }
    }

    /// The target an acquisition matched to `phase` with `shift` shows.
    pub fn shown(&self, phase: f64, shift: &Vector3<f64>) -> Vector3<f64> {
        self.targets.interpolate(phase) + shift
    }

    fn shift(&self) -> Vector3<f64> {
        if self.pairs.is_empty() {
            return Vector3::zeros();
        }
        self.pairs.iter().map(|(_, _, s)| s).sum::<Vector3<f64>>() / self.pairs.len() as f64
    }

    /// Scores the match against the current chain, appends it and refits model 1.
    pub fn add(&mut self, x: Vec<f64>, phase: f64, shift: Vector3<f64>) -> Update {
        let residual = self
            .predict(&x)
            .map(|p| (p - self.shown(phase, &shift)).norm());
        self.pairs.push_back((x, phase, shift));
        while self.pairs.len() > self.capacity {
            self.pairs.pop_front();
        }
        let mut refit_error = None;
        if self.pairs.len() >= self.min_pairs {
            let xs: Vec<Vec<f64>> = self.pairs.iter().map(|(x, _, _)| x.clone()).collect();
            let phases: Vec<f64> = self.pairs.iter().map(|(_, p, _)| *p).collect();
            match PhaseModel::fit(&xs, &phases, self.svr) {
                Ok(m) => self.model = Some(m),
                Err(e) => {
                    refit_error = Some(match e {
                        SvrError::NonFinite(i) => FitError::NonFinite(i),
                        _ => FitError::Singular,
                    })
                }
            }
        }
        Update {
            residual,
            refit_error,
        }
    }

    /// The target estimated from features `x`, once there is a model.
    pub fn predict(&self, x: &[f64]) -> Option<Vector3<f64>> {
        let m = self.model.as_ref()?;
        Some(self.targets.interpolate(m.phase(x)) + self.shift())
    }

    /// The phase model 1 gives features `x`, once there is a model.
    pub fn phase(&self, x: &[f64]) -> Option<f64> {
        self.model.as_ref().map(|m| m.phase(x))
    }

    /// Whether there is a model.
    pub fn has_model(&self) -> bool {
        self.model.is_some()
    }

    /// Forgets the model and every match but the newest (see
    /// [`super::updater::Updater::restart`]).
    pub fn restart(&mut self) {
        while self.pairs.len() > 1 {
            self.pairs.pop_front();
        }
        self.model = None;
    }

    /// The range of feature `a` over the matches held.
    pub fn feature_range(&self, a: usize) -> Option<(f64, f64)> {
        let mut it = self.pairs.iter().filter_map(|(x, _, _)| x.get(a).copied());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v))))
    }

    /// Matches held.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::breathing::{Breathing, Preset};
    use rand::{RngExt, SeedableRng};

    /// ST-14: regular breathing (n = 2, r = 0.4, T0 = 4 s, 50 Hz), surrogate 2·b(t), target
    /// 10·b(t − 0.3 s), a 10-phase 4D CT of one cycle, tested on 100–300 s. With the true
    /// phase, periodic interpolation is ≤ 0.35 × the nearest-phase lookup's RMS and its max
    /// ≤ 1 mm; chained with model 1 (two RBF SVRs from standardised (s, v), 40 training
    /// samples in 10–90 s) the RMS is ≤ 1 mm.
    #[test]
    fn st_14_double_correlation_on_regular_breathing() {
        let mut p = Preset::H1.params(320.0);
        p.period_jitter = 0.0;
        p.amplitude_jitter = 0.0;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        let b = Breathing::generate(p, &mut rng).unwrap();
        let period = 4.0;
        let surrogate = |t: f64| 2.0 * b.driver(t);
        let target = |t: f64| 10.0 * b.driver(t - 0.3);
        let phase_at = |t: f64| (t / period).rem_euclid(1.0);
        // Velocity over ±1 sample at 50 Hz.
        let features = |t: f64| {
            vec![
                surrogate(t),
                (surrogate(t + 0.02) - surrogate(t - 0.02)) / 0.04,
            ]
        };
        // The 4D CT: one cycle (starting at 40 s) in ten phases.
        let ct = PhaseTargets::new(
            (0..10)
                .map(|k| Vector3::new(0.0, 0.0, target(40.0 + period * k as f64 / 10.0)))
                .collect(),
        )
        .unwrap();
        let times: Vec<f64> = (5000..15000).map(|k| k as f64 / 50.0).collect();
        let rms_max = |f: &dyn Fn(f64) -> f64| {
            let e: Vec<f64> = times.iter().map(|&t| f(t) - target(t)).collect();
            let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
            (rms, e.iter().fold(0.0f64, |m, v| m.max(v.abs())))
        };
        let (nearest, _) = rms_max(&|t| ct.nearest(phase_at(t)).z);
        let (interp, interp_max) = rms_max(&|t| ct.interpolate(phase_at(t)).z);
        assert!(interp <= 0.35 * nearest, "{interp} vs nearest {nearest}");
        assert!(interp_max <= 1.0, "{interp_max}");
        let train_t: Vec<f64> = (0..40).map(|_| rng.random_range(10.0..90.0)).collect();
        let model1 = PhaseModel::fit(
            &train_t.iter().map(|&t| features(t)).collect::<Vec<_>>(),
            &train_t.iter().map(|&t| phase_at(t)).collect::<Vec<_>>(),
            PhaseSvr::default(),
        )
        .unwrap();
        let chain = DoubleCorrelation {
            phase: model1,
            targets: ct,
        };
        let (chained, _) = rms_max(&|t| chain.predict(&features(t)).z);
        assert!(
            chained <= 1.0,
            "chained {chained} (nearest {nearest}, interp {interp})"
        );
    }

    #[test]
    fn phase_targets_wrap_and_refuse_bad_input() {
        let ct = PhaseTargets::new(vec![Vector3::x(), Vector3::y()]).unwrap();
        assert!((ct.interpolate(0.75) - (Vector3::y() * 0.5 + Vector3::x() * 0.5)).norm() < 1e-12);
        assert_eq!(ct.interpolate(-0.5), Vector3::y());
        assert_eq!(ct.nearest(0.9), Vector3::x());
        assert!(ct.interpolate(f64::NAN).x.is_nan());
        assert!(PhaseTargets::new(vec![Vector3::x()]).is_err());
        assert!(PhaseTargets::new(vec![Vector3::x(), Vector3::repeat(f64::INFINITY)]).is_err());
        assert!(PhaseModel::fit(&[], &[], PhaseSvr::default()).is_err());
    }

    #[test]
    fn the_phase_updater_trains_at_min_pairs_scores_and_adds_the_mean_shift() {
        // Targets along z: 0, 10, 0 mm at phases 0, 1/3, 2/3 (a triangle over the cycle).
        let targets = PhaseTargets::new(vec![
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::new(0.0, 0.0, 5.0),
        ])
        .unwrap();
        let mut u = PhaseUpdater::new(targets, PhaseSvr::default(), 30, 12);
        let shift = Vector3::new(1.0, 0.0, 0.0);
        let features = |phase: f64| {
            let a = std::f64::consts::TAU * phase;
            vec![a.cos(), a.sin()]
        };
        for k in 0..12 {
            let phase = (k as f64 * 0.37).rem_euclid(1.0);
            assert!(!u.has_model());
            let up = u.add(features(phase), phase, shift);
            assert_eq!(up.residual, None);
            assert!(up.refit_error.is_none());
        }
        assert!(u.has_model());
        assert_eq!(u.len(), 12);
        // Phase 0.25 lies three quarters of the way from phase 0 (z = 0) to phase 1/3
        // (z = 10 mm): the target is at z = 7.5 mm, plus the shift. Model 1 recovers the
        // phase from the features (the slope there is 30 mm per cycle, so 0.005 of a cycle
        // is 0.15 mm).
        let phase = 0.25;
        let found = u.phase(&features(phase)).unwrap();
        assert!((found - phase).abs() < 0.005, "phase {found}");
        let p = u.predict(&features(phase)).unwrap();
        let want = Vector3::new(1.0, 0.0, 7.5);
        assert!((p - want).norm() < 0.15, "{p:?} vs {want:?}");
        let up = u.add(features(phase), phase, shift);
        assert!(up.residual.unwrap() < 0.15);
        u.restart();
        assert!(!u.has_model());
        assert_eq!(u.len(), 1);
    }
}
