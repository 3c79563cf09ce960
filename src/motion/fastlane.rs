//! The fast-lane method (book §8.5, ref. 8-[5]; spec motion.md §4.8): a bank of predictors
//! runs on the same stream; each is scored on its own predictions once their targets arrive
//! (RMS over the last W scored samples), and the output is the prediction of the currently
//! best one. A switch happens only when another member beats the current one by the
//! hysteresis h (`RMS_new < (1 − h) RMS_current`); members without output yet are skipped.
//! Members of the LMS family run on the stream centred by the mean of its first 15 s (spec
//! §4.1) and are silent until then.

use std::collections::VecDeque;

use super::predict::Predictor;

/// One member of the bank.
#[derive(Clone, Debug, PartialEq)]
struct Member<P> {
    predictor: P,
    centred: bool,
    /// Its predictions of the samples still to come (made δ samples before them).
    pending: VecDeque<Option<f64>>,
    /// Squared errors of its last scored predictions, and their sum.
    errors: VecDeque<f64>,
    sum: f64,
    last: Option<f64>,
}

/// The fast-lane selector over a bank of predictors of type `P` (the spec's default bank is
/// `predictors::default_fast_lane`).
#[derive(Clone, Debug, PartialEq)]
pub struct FastLane<P> {
    members: Vec<Member<P>>,
    names: Vec<String>,
    horizon: usize,
    window: usize,
    hysteresis: f64,
    centre_after: usize,
    seen: Vec<f64>,
    offset: Option<f64>,
    current: Option<usize>,
}

impl<P: Predictor> FastLane<P> {
    /// A selector over `bank` (each member's name, predictor, and whether it runs on the
    /// centred stream), predicting `horizon` samples of period `dt_s` ahead, scored over
    /// `window_s`, with hysteresis `h`.
    pub fn new(
        bank: Vec<(String, P, bool)>,
        horizon: usize,
        dt_s: f64,
        window_s: f64,
        h: f64,
    ) -> Self {
        let horizon = horizon.max(1);
        let dt = if dt_s > 0.0 && dt_s.is_finite() {
            dt_s
        } else {
            0.05
        };
        let names = bank.iter().map(|(n, _, _)| n.clone()).collect();
        Self {
            members: bank
                .into_iter()
                .map(|(_, predictor, centred)| Member {
                    predictor,
                    centred,
                    pending: VecDeque::new(),
                    errors: VecDeque::new(),
                    sum: 0.0,
                    last: None,
                })
                .collect(),
            names,
            horizon,
            window: ((window_s / dt).round() as usize).max(1),
            hysteresis: h.clamp(0.0, 0.99),
            centre_after: ((15.0 / dt).round() as usize).max(1),
            seen: Vec::new(),
            offset: None,
            current: None,
        }
    }

    /// The member whose prediction is the output, by name.
    pub fn current(&self) -> Option<&str> {
        self.current.map(|k| self.names[k].as_str())
    }

    fn rms(m: &Member<P>) -> Option<f64> {
        (!m.errors.is_empty()).then(|| (m.sum.max(0.0) / m.errors.len() as f64).sqrt())
    }
}

impl<P: Predictor> Predictor for FastLane<P> {
    fn observe(&mut self, t_s: f64, y: f64) -> Option<f64> {
        if self.offset.is_none() {
            self.seen.push(y);
            if self.seen.len() >= self.centre_after {
                self.offset = Some(self.seen.iter().sum::<f64>() / self.seen.len() as f64);
                self.seen = Vec::new();
            }
        }
        for m in &mut self.members {
            // Score the prediction made δ samples ago for this sample.
            if m.pending.len() >= self.horizon
                && let Some(Some(p)) = m.pending.pop_front()
            {
                let e = (y - p) * (y - p);
                m.errors.push_back(e);
                m.sum += e;
                if m.errors.len() > self.window {
                    m.sum -= m.errors.pop_front().unwrap_or(0.0);
                }
            }
            while m.pending.len() >= self.horizon {
                m.pending.pop_front();
            }
            let out = if m.centred {
                match self.offset {
                    Some(c) => m.predictor.observe(t_s, y - c).map(|v| v + c),
                    None => None,
                }
            } else {
                m.predictor.observe(t_s, y)
            };
            let out = out.filter(|v| v.is_finite());
            m.pending.push_back(out);
            m.last = out;
        }
        let best = (0..self.members.len())
            .filter(|&k| self.members[k].last.is_some())
            .filter_map(|k| Self::rms(&self.members[k]).map(|r| (k, r)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        self.current = match (self.current, best) {
            (Some(c), Some((k, r))) => match Self::rms(&self.members[c]) {
                Some(rc) if self.members[c].last.is_some() && r >= (1.0 - self.hysteresis) * rc => {
                    Some(c)
                }
                _ => Some(k),
            },
            (None, Some((k, _))) => Some(k),
            (c, None) => c.filter(|&c| self.members[c].last.is_some()),
        };
        self.current.and_then(|k| self.members[k].last)
    }

    fn reset(&mut self) {
        for m in &mut self.members {
            m.predictor.reset();
            m.pending.clear();
            m.errors.clear();
            m.sum = 0.0;
            m.last = None;
        }
        self.seen.clear();
        self.offset = None;
        self.current = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::measures;
    use crate::motion::predictors::AnyPredictor;
    use crate::motion::{Breathing, Preset};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// ST-6: on R1 (δ = 2, W = 10 s) the selector is within 5 % of the best member and
    /// ≤ 0.47, for every seed of ST-5's ten.
    #[test]
    fn st_6_fast_lane_is_within_5_percent_of_the_best_member_on_r1() {
        for seed in 0..10u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let b = Breathing::preset(Preset::R1, 300.0, &mut rng).unwrap();
            let mut noise = ChaCha8Rng::seed_from_u64(seed + 100);
            let n = 6000;
            let y: Vec<[f64; 3]> = (0..n)
                .map(|k| [b.sample(k as f64 * 0.05, &mut noise), 0.0, 0.0])
                .collect();
            let first = 1200;
            let score = |p: &mut dyn Predictor| {
                let mut guess = vec![[f64::NAN, 0.0, 0.0]; n];
                for k in 0..n {
                    if let Some(v) = p.observe(k as f64 * 0.05, y[k][0])
                        && k + 2 < n
                    {
                        guess[k + 2][0] = v;
                    }
                }
                let g: Vec<[f64; 3]> = guess[first..].to_vec();
                measures::rms(&y[first..], &g) / measures::delayed_rms(&y, 2, first)
            };
            let mut lane = crate::motion::predictors::default_fast_lane(2, 0.05, 10.0, 0.0);
            let lane_rel = score(&mut lane);
            let mut best = f64::INFINITY;
            for m in crate::motion::predictors::default_fast_lane(2, 0.05, 10.0, 0.0).members {
                let mut p = m.predictor.clone();
                let rel = if m.centred {
                    let c = y[..300].iter().map(|v| v[0]).sum::<f64>() / 300.0;
                    let mut shifted = CentredPredictor { inner: &mut p, c };
                    score(&mut shifted)
                } else {
                    score(&mut p)
                };
                best = best.min(rel);
            }
            assert!(
                lane_rel <= 1.05 * best && lane_rel <= 0.47,
                "seed {seed}: {lane_rel} vs best {best}"
            );
        }
    }

    struct CentredPredictor<'a> {
        inner: &'a mut AnyPredictor,
        c: f64,
    }

    impl Predictor for CentredPredictor<'_> {
        fn observe(&mut self, t_s: f64, y: f64) -> Option<f64> {
            self.inner.observe(t_s, y - self.c).map(|v| v + self.c)
        }
        fn reset(&mut self) {
            self.inner.reset();
        }
    }
}
