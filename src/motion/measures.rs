//! Performance measures of a predictor (book §8.5, eqs. 8.59–8.62; spec motion.md §4.9):
//! RMS error, the RMS of following with the latency, their ratio, the maximum error and the
//! jitter. Signals are samples of one coordinate or 3-D points; the caller aligns them (the
//! same index set for every method, spec A-21).

/// A sample of a signal: a scalar or a point.
pub trait Sample: Copy {
    /// The distance between two samples.
    fn distance(self, other: Self) -> f64;
}

impl Sample for f64 {
    fn distance(self, other: f64) -> f64 {
        (self - other).abs()
    }
}

impl Sample for [f64; 3] {
    fn distance(self, other: [f64; 3]) -> f64 {
        ((self[0] - other[0]).powi(2) + (self[1] - other[1]).powi(2) + (self[2] - other[2]).powi(2))
            .sqrt()
    }
}

/// Eq. 8.59: `sqrt((1/N) Σ ‖y_i − ŷ_i‖²)` over aligned samples (NaN when empty).
pub fn rms<T: Sample>(y: &[T], y_hat: &[T]) -> f64 {
    let n = y.len().min(y_hat.len());
    if n == 0 {
        return f64::NAN;
    }
    (y.iter()
        .zip(y_hat)
        .map(|(a, b)| a.distance(*b).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt()
}

/// Eq. 8.60: the RMS of following with the latency, `y_{δ,i} = y_{i−δ}`, over `i ∈ from..`
/// (`from ≥ δ`).
pub fn delayed_rms<T: Sample>(y: &[T], delta: usize, from: usize) -> f64 {
    let from = from.max(delta);
    if from >= y.len() {
        return f64::NAN;
    }
    rms(&y[from..], &y[from - delta..y.len() - delta])
}

/// Eq. 8.61: `RMS(y, ŷ) / RMS(y, y_δ)` (1 − this is the improvement).
pub fn relative_rms<T: Sample>(y: &[T], y_hat: &[T], delayed: f64) -> f64 {
    rms(y, y_hat) / delayed
}

/// The largest `‖y_i − ŷ_i‖` (NaN when empty).
pub fn max_error<T: Sample>(y: &[T], y_hat: &[T]) -> f64 {
    y.iter()
        .zip(y_hat)
        .map(|(a, b)| a.distance(*b))
        .fold(f64::NAN, f64::max)
}

/// Eq. 8.62 with A-20: path length per second of a robot following `ŷ` sampled every
/// `dt_s`, `Σ_{i=1}^{N−1} ‖ŷ_{i+1} − ŷ_i‖ / ((N − 1) Δt)` (NaN with fewer than 2 samples).
pub fn jitter<T: Sample>(y_hat: &[T], dt_s: f64) -> f64 {
    if y_hat.len() < 2 {
        return f64::NAN;
    }
    let path: f64 = y_hat.windows(2).map(|w| w[0].distance(w[1])).sum();
    path / ((y_hat.len() - 1) as f64 * dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tv_p16_scalar_measures() {
        let y = [0.0, 2.0, 4.0, 6.0, 8.0];
        let y_hat = [1.0, 5.0, 6.0, 9.0];
        let r = rms(&y[1..], &y_hat);
        assert!((r - 0.75f64.sqrt()).abs() < 1e-12);
        let d = delayed_rms(&y, 1, 1);
        assert!((d - 2.0).abs() < 1e-12);
        assert!((relative_rms(&y[1..], &y_hat, d) - 0.4330127).abs() < 1e-7);
        assert_eq!(max_error(&y[1..], &y_hat), 1.0);
        assert!((jitter(&y_hat, 0.05) - 8.0 / (3.0 * 0.05)).abs() < 1e-9);
    }

    #[test]
    fn tv_p17_measures_in_3_d() {
        let y = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [1.0, 1.0, 1.0],
        ];
        let y_hat = [
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [2.0, 1.0, 1.0],
        ];
        assert!((rms(&y, &y_hat) - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((jitter(&y_hat, 0.05) - 2.0 * 2f64.sqrt() / (3.0 * 0.05)).abs() < 1e-9);
    }

    #[test]
    fn tv_p18_sinusoid_references() {
        // A = 10 mm, T = 4 s at 20 Hz, δΔt = 0.1 s (δ = 2). Evaluated over whole periods
        // (samples 2..802: ten of them) the sampled RMS is the continuous one exactly.
        let y: Vec<f64> = (0..802)
            .map(|k| 10.0 * (std::f64::consts::TAU * k as f64 / 20.0 / 4.0).sin())
            .collect();
        let d = delayed_rms(&y, 2, 2);
        let want = 2f64.sqrt() * 10.0 * (std::f64::consts::PI / 40.0).sin();
        assert!((d - want).abs() < 1e-9, "{d} vs {want}");
        assert!((want - 1.109579).abs() < 1e-6);
        // The jitter over 40 s (800 samples).
        let y = &y[..800];
        assert!(
            (jitter(y, 0.05) - 9.99288).abs() < 1e-4,
            "{}",
            jitter(y, 0.05)
        );
        assert!(rms::<f64>(&[], &[]).is_nan() && jitter(&[1.0], 0.05).is_nan());
    }
}
