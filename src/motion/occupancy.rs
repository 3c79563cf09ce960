//! 4D-planning occupancy and the information measures of sensor selection.
//!
//! - Occupancy (book §6.3; spec motion.md §2.3): a planning coefficient weights a voxel by
//!   the fraction of the respiratory cycle it spends inside a beam. It is estimated by
//!   dense sampling of the motion over one cycle (the spec asks ≥ 1000 samples a cycle), or
//!   coarsely from the phases of a 4D CT.
//! - Entropy and mutual information (book §5.4, eqs. 5.11 and 5.19; spec §3.7), in bits,
//!   from probability tables; they score candidate surrogate streams against the target.

/// The fraction of phases φ ∈ [0, 1) at which `inside(position(φ))` holds, over `samples`
/// equally spaced phases `φ_k = k / samples` (the 4D CT's ten phases are `samples = 10`).
pub fn occupancy_fraction(
    position: impl Fn(f64) -> f64,
    inside: impl Fn(f64) -> bool,
    samples: usize,
) -> f64 {
    if samples == 0 {
        return f64::NAN;
    }
    let hits = (0..samples)
        .filter(|&k| inside(position(k as f64 / samples as f64)))
        .count();
    hits as f64 / samples as f64
}

/// `H(p) = −Σ p log₂ p` (bits) of a distribution; zero entries contribute 0. NaN unless
/// the entries are finite, non-negative and sum to 1 within 1e-9.
pub fn entropy_bits(p: &[f64]) -> f64 {
    if p.iter().any(|v| !v.is_finite() || *v < 0.0) || (p.iter().sum::<f64>() - 1.0).abs() > 1e-9 {
        return f64::NAN;
    }
    -p.iter()
        .filter(|&&v| v > 0.0)
        .map(|&v| v * v.log2())
        .sum::<f64>()
}

/// `I(A, B) = Σ p_AB log₂(p_AB / (p_A p_B))` (bits) of a joint table `joint[a][b]`
/// (rows of equal length, entries summing to 1). NaN for a table that is not one.
pub fn mutual_information_bits(joint: &[Vec<f64>]) -> f64 {
    let cols = joint.first().map_or(0, Vec::len);
    if cols == 0 || joint.iter().any(|r| r.len() != cols) {
        return f64::NAN;
    }
    let flat: Vec<f64> = joint.iter().flatten().copied().collect();
    if entropy_bits(&flat).is_nan() {
        return f64::NAN;
    }
    let pa: Vec<f64> = joint.iter().map(|r| r.iter().sum()).collect();
    let pb: Vec<f64> = (0..cols)
        .map(|b| joint.iter().map(|r| r[b]).sum())
        .collect();
    let mut i = 0.0;
    for (a, row) in joint.iter().enumerate() {
        for (b, &p) in row.iter().enumerate() {
            if p > 0.0 {
                i += p * (p / (pa[a] * pb[b])).log2();
            }
        }
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    #[test]
    fn tv_c18_time_fraction_of_a_voxel_in_a_beam_slab() {
        let p = |phi: f64| 10.0 * (TAU * phi).sin();
        let slab = |x: f64| x.abs() <= 5.0;
        let exact = 2.0 / PI * (0.5f64).asin();
        assert!((exact - 1.0 / 3.0).abs() < 1e-12);
        // Dense sampling: within a sample of the exact third.
        let dense = occupancy_fraction(p, slab, 100_000);
        assert!((dense - exact).abs() < 1e-4, "{dense}");
        // The ten 4D-CT phases: φ = 0, 0.5 (x = 0) inside; 0.1, 0.4, … (|x| ≈ 5.9–10) not.
        assert!((occupancy_fraction(p, slab, 10) - 0.2).abs() < 1e-12);
        assert!(occupancy_fraction(p, slab, 0).is_nan());
    }

    #[test]
    fn tv_c19_entropy_in_bits() {
        assert!((entropy_bits(&[0.25, 0.75]) - 0.811278).abs() < 1e-6);
        assert!((entropy_bits(&[0.5, 0.5]) - 1.0).abs() < 1e-12);
        assert_eq!(entropy_bits(&[1.0, 0.0]), 0.0);
        assert!(entropy_bits(&[0.5, 0.6]).is_nan());
        assert!(entropy_bits(&[f64::NAN, 1.0]).is_nan());
    }

    #[test]
    fn mutual_information_of_identical_and_independent_streams() {
        // Identical: I = H(A) = 1 bit; independent: 0.
        assert!((mutual_information_bits(&[vec![0.5, 0.0], vec![0.0, 0.5]]) - 1.0).abs() < 1e-12);
        assert!(mutual_information_bits(&[vec![0.25, 0.25], vec![0.25, 0.25]]).abs() < 1e-12);
        assert!(mutual_information_bits(&[vec![0.5], vec![0.5, 0.0]]).is_nan());
    }
}
