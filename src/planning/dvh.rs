//! Dose evaluation (book §6.2.2.3, Fig. 6.18 and 6.20; spec planning §2.6): cumulative and
//! differential dose-volume histograms per structure, the dose statistics (D_max, D_min,
//! D_mean, D_x%), coverage, homogeneity, the RTOG and Paddick conformity indices and the
//! gradient index. Doses in cGy; a structure is the list of the doses of its voxels (all
//! voxels of one grid have the same volume).

/// A cumulative DVH: `(dose cGy, % of the structure receiving at least that dose)` at every
/// bin edge from 0 to the first edge above the largest dose.
#[derive(Clone, Debug, PartialEq)]
pub struct Dvh {
    /// The bin width (cGy).
    pub bin_cgy: f64,
    /// `V(k · bin)` in %, k = 0, 1, …; non-increasing, 100 at k = 0.
    pub volume_pct: Vec<f64>,
}

impl Dvh {
    /// The cumulative DVH of `doses` with bins of `bin_cgy` (a structure without voxels has
    /// an empty histogram).
    pub fn of(doses: &[f64], bin_cgy: f64) -> Dvh {
        let bin = if bin_cgy.is_finite() && bin_cgy > 0.0 {
            bin_cgy
        } else {
            10.0
        };
        if doses.is_empty() {
            return Dvh {
                bin_cgy: bin,
                volume_pct: Vec::new(),
            };
        }
        let max = doses.iter().copied().fold(0.0, f64::max);
        // Capped: a histogram of a million bins says nothing a user can read.
        let bins = ((max / bin).floor() as usize + 2).min(100_000);
        let mut counts = vec![0usize; bins];
        for &d in doses {
            let k = ((d.max(0.0) / bin).floor() as usize).min(bins - 1);
            counts[k] += 1;
        }
        // V(k·bin) = the share with dose ≥ k·bin = the counts of bins k and above.
        let n = doses.len() as f64;
        let mut above = 0usize;
        let mut volume_pct = vec![0.0; bins];
        for k in (0..bins).rev() {
            above += counts[k];
            volume_pct[k] = 100.0 * above as f64 / n;
        }
        Dvh {
            bin_cgy: bin,
            volume_pct,
        }
    }

    /// The differential DVH: % of the structure in each bin `[k·bin, (k+1)·bin)`.
    pub fn differential(&self) -> Vec<f64> {
        self.volume_pct
            .iter()
            .enumerate()
            .map(|(k, v)| v - self.volume_pct.get(k + 1).copied().unwrap_or(0.0))
            .collect()
    }
}

/// The % of `doses` at or above `level_cgy` (V_level; 0 for an empty structure).
pub fn volume_at_least(doses: &[f64], level_cgy: f64) -> f64 {
    if doses.is_empty() {
        return 0.0;
    }
    100.0 * doses.iter().filter(|d| **d >= level_cgy).count() as f64 / doses.len() as f64
}

/// A structure's dose statistics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoseStats {
    /// Largest voxel dose (cGy).
    pub max: f64,
    /// Smallest.
    pub min: f64,
    /// Mean.
    pub mean: f64,
    /// D95: the least dose of the hottest 95 % of the voxels.
    pub d95: f64,
    /// D2: the least dose of the hottest 2 % (a near-maximum).
    pub d2: f64,
}

/// D_x%: the least dose the hottest `x_pct` % of the voxels receive (NaN when empty).
pub fn dose_covering(doses: &[f64], x_pct: f64) -> f64 {
    if doses.is_empty() {
        return f64::NAN;
    }
    let mut s = doses.to_vec();
    s.sort_by(|a, b| b.total_cmp(a));
    // The hottest x % are the first ceil(x/100 · n) voxels; their least dose.
    let k = ((x_pct / 100.0 * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[k - 1]
}

impl DoseStats {
    /// The statistics of `doses` (NaN when empty).
    pub fn of(doses: &[f64]) -> DoseStats {
        if doses.is_empty() {
            return DoseStats {
                max: f64::NAN,
                min: f64::NAN,
                mean: f64::NAN,
                d95: f64::NAN,
                d2: f64::NAN,
            };
        }
        DoseStats {
            max: doses.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            min: doses.iter().copied().fold(f64::INFINITY, f64::min),
            mean: doses.iter().sum::<f64>() / doses.len() as f64,
            d95: dose_covering(doses, 95.0),
            d2: dose_covering(doses, 2.0),
        }
    }
}

/// How well a dose conforms to the target, at the prescription `presc_cgy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conformity {
    /// Coverage: % of the target at or above the prescription.
    pub coverage_pct: f64,
    /// Homogeneity: the target's largest dose / the prescription.
    pub homogeneity: f64,
    /// RTOG: PIV / TV, the prescription isodose volume (the whole grid) over the target's.
    pub rtog: f64,
    /// Paddick: TV_PIV² / (TV · PIV), in [0, 1], 1 ideal (the book's conformality).
    pub paddick: f64,
    /// Gradient index: V(½ · prescription) / V(prescription) over the whole grid.
    pub gradient: f64,
}

/// The conformity of a dose: `target` are the target's voxel doses, `all` every voxel's
/// of the same grid (the target's included).
pub fn conformity(target: &[f64], all: &[f64], presc_cgy: f64) -> Conformity {
    let tv = target.len() as f64;
    let tv_piv = target.iter().filter(|d| **d >= presc_cgy).count() as f64;
    let piv = all.iter().filter(|d| **d >= presc_cgy).count() as f64;
    let half = all.iter().filter(|d| **d >= 0.5 * presc_cgy).count() as f64;
    Conformity {
        coverage_pct: if tv > 0.0 { 100.0 * tv_piv / tv } else { 0.0 },
        homogeneity: target.iter().copied().fold(f64::NEG_INFINITY, f64::max) / presc_cgy,
        rtog: if tv > 0.0 { piv / tv } else { f64::NAN },
        paddick: if tv > 0.0 && piv > 0.0 {
            tv_piv * tv_piv / (tv * piv)
        } else {
            0.0
        },
        gradient: if piv > 0.0 { half / piv } else { f64::NAN },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Voxel centres of a cube grid of `h` mm over [−r, r]³ inside the ball of radius `r`.
    fn ball(r: f64, h: f64, centre: [f64; 3]) -> Vec<[f64; 3]> {
        let n = (r / h).ceil() as i32;
        let mut out = Vec::new();
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    let p = [
                        centre[0] + (i as f64 + 0.5) * h,
                        centre[1] + (j as f64 + 0.5) * h,
                        centre[2] + (k as f64 + 0.5) * h,
                    ];
                    let d = ((p[0] - centre[0]).powi(2)
                        + (p[1] - centre[1]).powi(2)
                        + (p[2] - centre[2]).powi(2))
                    .sqrt();
                    if d <= r {
                        out.push(p);
                    }
                }
            }
        }
        out
    }

    fn norm(p: &[f64; 3]) -> f64 {
        (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
    }

    /// TV-15: a ball of radius 10 with dose 2200 (1 − |p|/20): V(D) = min(1, 20(1 − D/2200)/10)³
    /// on a 0.5-mm grid within ±0.005.
    #[test]
    fn tv_15_the_dvh_of_a_radial_dose_in_a_ball_is_the_analytic_one() {
        let doses: Vec<f64> = ball(10.0, 0.5, [0.0; 3])
            .iter()
            .map(|p| 2200.0 * (1.0 - norm(p) / 20.0))
            .collect();
        for (d, want) in [
            (1100.0, 1.0),
            (1320.0, 0.5120),
            (1650.0, 0.1250),
            (1980.0, 0.0080),
            (2200.0, 0.0),
        ] {
            let got = volume_at_least(&doses, d) / 100.0;
            assert!(
                (got - want).abs() <= 0.005,
                "V({d}) = {got}, analytic {want}"
            );
        }
        let dvh = Dvh::of(&doses, 10.0);
        assert_eq!(dvh.volume_pct[0], 100.0);
        assert!(dvh.volume_pct.windows(2).all(|w| w[1] <= w[0]));
        assert!((dvh.volume_pct[132] / 100.0 - 0.512).abs() <= 0.005);
        let diff: f64 = dvh.differential().iter().sum();
        assert!((diff - 100.0).abs() < 1e-9);
    }

    /// TV-16: the prescription on a ball of radius 11 around a target ball of radius 10:
    /// CI = 1.331, Paddick 0.7513, coverage 100 %; shifted 2 mm, less of both.
    #[test]
    fn tv_16_a_concentric_dose_ball_gives_the_known_conformity() {
        let h = 0.25;
        let grid = ball(14.0, h, [0.0; 3]);
        let score = |shift: f64| {
            let dose = |p: &[f64; 3]| {
                let q = [p[0] - shift, p[1], p[2]];
                if norm(&q) <= 11.0 { 2000.0 } else { 0.0 }
            };
            let all: Vec<f64> = grid.iter().map(dose).collect();
            let target: Vec<f64> = grid.iter().filter(|p| norm(p) <= 10.0).map(dose).collect();
            conformity(&target, &all, 2000.0)
        };
        let c = score(0.0);
        assert!((c.rtog - 1.331).abs() < 0.01, "{c:?}");
        assert!((c.paddick - 1.0 / 1.331).abs() < 0.006, "{c:?}");
        assert_eq!(c.coverage_pct, 100.0);
        assert_eq!(c.homogeneity, 1.0);
        let s = score(2.0);
        assert!(s.coverage_pct < 100.0 && s.paddick < 0.7513, "{s:?}");
    }

    #[test]
    fn statistics_take_the_hottest_share_and_empty_structures_are_nan() {
        let d: Vec<f64> = (1..=100).map(f64::from).collect();
        let s = DoseStats::of(&d);
        assert_eq!((s.max, s.min, s.mean), (100.0, 1.0, 50.5));
        assert_eq!(s.d95, 6.0);
        assert_eq!(s.d2, 99.0);
        assert!(DoseStats::of(&[]).max.is_nan());
        assert!(Dvh::of(&[], 10.0).volume_pct.is_empty());
        assert_eq!(volume_at_least(&[], 1.0), 0.0);
        // A bad bin width falls back to 10 cGy rather than dividing by zero.
        assert_eq!(Dvh::of(&d, 0.0).bin_cgy, 10.0);
    }
}
