//! Latency calibration (book Example 7.3, Figs 7.17–7.19; spec motion.md §1.3): the time
//! shift that brings two curves of the same motion into register. For integer shifts k in
//! `[−K, K]`, `E(k) = mean_n (a_n − b_{n+k} − c_k)²` with `c_k` the mean difference (so a
//! constant offset between the sensors does not matter); the minimum is refined by the
//! parabola through its neighbours.

/// Why a shift could not be estimated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LatencyError {
    /// The curves are too short for the shifts asked.
    #[error("{samples} samples cannot be compared over shifts of ±{max_shift}")]
    TooShort {
        /// Samples in the shorter curve.
        samples: usize,
        /// The largest shift asked.
        max_shift: usize,
    },
    /// The best shift is at the edge of the range searched: the true one may lie beyond.
    #[error("the best shift is at the edge of the search (±{0} samples): widen it")]
    AtEdge(usize),
    /// A value is NaN or infinite.
    #[error("sample {0} is not finite")]
    NonFinite(usize),
}

/// The delay of `b` behind `a` (s): positive when `b` shows the motion later. Both are
/// sampled every `dt_s`; shifts up to `max_shift` samples either way are tried.
pub fn estimate_delay(
    a: &[f64],
    b: &[f64],
    dt_s: f64,
    max_shift: usize,
) -> Result<f64, LatencyError> {
    let n = a.len().min(b.len());
    if let Some(i) = a[..n]
        .iter()
        .zip(&b[..n])
        .position(|(x, y)| !x.is_finite() || !y.is_finite())
    {
        return Err(LatencyError::NonFinite(i));
    }
    if n < 2 * max_shift + 3 || max_shift == 0 {
        return Err(LatencyError::TooShort {
            samples: n,
            max_shift,
        });
    }
    // E(k) over the indices where both a_i and b_{i+k} exist for every k searched.
    let k_max = max_shift as isize;
    let range = max_shift..n - max_shift;
    let e = |k: isize| {
        let m = range.len() as f64;
        let diff = |i: usize| a[i] - b[(i as isize + k) as usize];
        let c = range.clone().map(diff).sum::<f64>() / m;
        range.clone().map(|i| (diff(i) - c).powi(2)).sum::<f64>() / m
    };
    let errors: Vec<f64> = (-k_max..=k_max).map(e).collect();
    let best = errors
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .map(|(i, _)| i)
        .unwrap_or(0);
    if best == 0 || best == errors.len() - 1 {
        return Err(LatencyError::AtEdge(max_shift));
    }
    let (em, e0, ep) = (errors[best - 1], errors[best], errors[best + 1]);
    let curvature = em - 2.0 * e0 + ep;
    let sub = if curvature > 0.0 {
        (em - ep) / (2.0 * curvature)
    } else {
        0.0
    };
    Ok((best as f64 - k_max as f64 + sub) * dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn st_13_a_115_ms_delay_of_a_breathing_curve_is_found_within_a_millisecond() {
        use crate::motion::{Breathing, Preset};
        use rand_distr::{Distribution, StandardNormal};
        for seed in 0..5 {
            let mut rng = crate::rng::rng_for(seed, "st/latency");
            let g = Breathing::preset(Preset::R1, 60.0, &mut rng).unwrap();
            let mut noise = crate::rng::rng_for(seed, "st/latency/noise");
            let mut z = || {
                let v: f64 = StandardNormal.sample(&mut noise);
                0.05 * v
            };
            // 1 kHz, 60 s; b is a copied 115 ms later, both with independent 0.05 mm noise.
            let a: Vec<f64> = (0..60_000)
                .map(|k| g.clean(k as f64 * 1e-3) + z())
                .collect();
            let b: Vec<f64> = (0..60_000)
                .map(|k| g.clean(k as f64 * 1e-3 - 0.115) + 2.0 + z())
                .collect();
            let d = estimate_delay(&a, &b, 1e-3, 300).unwrap();
            assert!((d - 0.115).abs() <= 1e-3, "seed {seed}: {d}");
        }
    }

    #[test]
    fn sub_sample_shifts_and_bad_inputs() {
        // A smooth curve shifted by 2.4 samples.
        let f = |t: f64| (0.3 * t).sin() + 0.5 * (0.11 * t).cos();
        let a: Vec<f64> = (0..400).map(|k| f(k as f64)).collect();
        let b: Vec<f64> = (0..400).map(|k| f(k as f64 - 2.4)).collect();
        let d = estimate_delay(&a, &b, 1.0, 10).unwrap();
        assert!((d - 2.4).abs() < 0.05, "{d}");
        assert_eq!(estimate_delay(&a, &b, 1.0, 2), Err(LatencyError::AtEdge(2)));
        assert!(matches!(
            estimate_delay(&a[..10], &b[..10], 1.0, 5),
            Err(LatencyError::TooShort { .. })
        ));
        let mut bad = a.clone();
        bad[7] = f64::NAN;
        assert_eq!(
            estimate_delay(&bad, &b, 1.0, 10),
            Err(LatencyError::NonFinite(7))
        );
    }
}
