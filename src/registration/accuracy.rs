//! The accuracy chain of a point registration (spec registration.md §12): the target
//! registration error a fiducial configuration predicts from the localisation error,
//! beside the TRE that is measured ([`super::landmark::tre`]). Not from the book, which
//! names neither; the prediction is Fitzpatrick, West and Maurer (IEEE TMI 1998), the
//! spec's optional [A].

use nalgebra::{Point3, SymmetricEigen, Vector3};

/// Why a prediction cannot be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PredictionError {
    /// Fewer than three fiducials.
    #[error("{0} fiducials: at least 3 non-collinear ones are needed")]
    TooFew(usize),
    /// A coordinate, the target or the FLE is NaN or infinite, or the FLE is negative.
    #[error("a fiducial, the target or the FLE is not a finite number (FLE ≥ 0)")]
    NonFinite,
    /// The fiducials lie on a line (or coincide): a rotation about it is undetermined and
    /// so is the TRE off that line.
    #[error("the fiducials are collinear or coincident: the TRE is unbounded")]
    Collinear,
}

/// Fitzpatrick's expected TRE at `target` (spec §12, [A]): the RMS
/// `sqrt( FLE²/n · (1 + (1/3) Σ_k d_k² / f_k²) )`, where k runs over the three principal
/// axes of the fiducials (through their centroid), d_k is the target's distance from axis
/// k and f_k the fiducials' RMS distance from it. `fle_rms` is the 3-D RMS localisation
/// error (√3·σ for isotropic σ), in the fiducials' unit.
pub fn predicted_tre_rms(
    fiducials: &[Point3<f64>],
    target: &Point3<f64>,
    fle_rms: f64,
) -> Result<f64, PredictionError> {
    let n = fiducials.len();
    if n < 3 {
        return Err(PredictionError::TooFew(n));
    }
    let finite = |p: &Point3<f64>| p.iter().all(|c| c.is_finite());
    if !(fiducials.iter().all(finite) && finite(target) && fle_rms.is_finite() && fle_rms >= 0.0) {
        return Err(PredictionError::NonFinite);
    }
    let centroid = fiducials.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let scatter = fiducials
        .iter()
        .map(|p| {
            let c = p.coords - centroid;
            c * c.transpose()
        })
        .sum::<nalgebra::Matrix3<f64>>()
        / n as f64;
    // Bounded iterations: the solver would loop on non-finite input, refused above anyway.
    let Some(eig) = SymmetricEigen::try_new(scatter, f64::EPSILON, 1000) else {
        return Err(PredictionError::NonFinite);
    };
    let spread: f64 = eig.eigenvalues.iter().sum();
    let r = target.coords - centroid;
    let mut sum = 0.0;
    for k in 0..3 {
        let axis = eig.eigenvectors.column(k).into_owned();
        // Mean squared distance from axis k: the variance along the other two axes.
        let f2 = spread - eig.eigenvalues[k];
        if f2 <= 1e-12 * spread.max(f64::MIN_POSITIVE) {
            return Err(PredictionError::Collinear);
        }
        let d2 = r.norm_squared() - r.dot(&axis).powi(2);
        sum += d2 / f2;
    }
    Ok((fle_rms * fle_rms / n as f64 * (1.0 + sum / 3.0)).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::kabsch;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn configuration() -> Vec<Point3<f64>> {
        [
            [40.0, 0.0, 0.0],
            [-30.0, 25.0, 5.0],
            [-10.0, -35.0, 10.0],
            [5.0, 10.0, 30.0],
            [15.0, 20.0, -20.0],
        ]
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect()
    }

    /// At the fiducials' centroid the prediction is FLE/√n; it grows with the distance
    /// from the centroid, and it is invariant under moving the whole set with its target.
    #[test]
    fn the_prediction_is_fle_over_root_n_at_the_centroid_and_grows_away_from_it() {
        let f = configuration();
        let n = f.len() as f64;
        let centroid = Point3::from(f.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n);
        let at_centre = predicted_tre_rms(&f, &centroid, 0.5).unwrap();
        assert!((at_centre - 0.5 / n.sqrt()).abs() < 1e-12, "{at_centre}");
        let near = predicted_tre_rms(&f, &(centroid + Vector3::new(20.0, 0.0, 0.0)), 0.5).unwrap();
        let far = predicted_tre_rms(&f, &(centroid + Vector3::new(200.0, 0.0, 0.0)), 0.5).unwrap();
        assert!(at_centre < near && near < far, "{at_centre} {near} {far}");
        let shift = Vector3::new(100.0, -50.0, 7.0);
        let moved: Vec<_> = f.iter().map(|p| p + shift).collect();
        let target = Point3::new(60.0, 10.0, -40.0);
        let a = predicted_tre_rms(&f, &target, 0.5).unwrap();
        let b = predicted_tre_rms(&moved, &(target + shift), 0.5).unwrap();
        assert!((a - b).abs() < 1e-9, "{a} {b}");
    }

    /// The prediction against a Monte-Carlo of the registration it describes: isotropic
    /// localisation noise on both sets, the SVD registration, the TRE at three targets
    /// (inside, beside and far outside the configuration), 4000 trials with a fixed seed.
    /// Fitzpatrick's formula is first order in FLE; at FLE = 1 mm on a 40-mm configuration
    /// the measured RMS agrees within 5 %.
    #[test]
    fn the_predicted_tre_matches_a_monte_carlo_of_the_registration() {
        let f = configuration();
        let sigma = 1.0 / 3f64.sqrt(); // FLE RMS (3-D) = 1 mm, split between the two sets
        let fle_rms = 1.0;
        let noise = Normal::new(0.0, sigma / 2f64.sqrt()).unwrap();
        let mut rng = crate::rng::rng_for(18, "accuracy/monte_carlo");
        for target in [
            Point3::new(0.0, 0.0, 5.0),
            Point3::new(50.0, 40.0, 0.0),
            Point3::new(-150.0, 80.0, 60.0),
        ] {
            let trials = 4000;
            let mut sum_sq = 0.0;
            for _ in 0..trials {
                let jitter = |p: &Point3<f64>, rng: &mut ChaCha8Rng| {
                    p + Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng))
                };
                let fixed: Vec<_> = f.iter().map(|p| jitter(p, &mut rng)).collect();
                let floating: Vec<_> = f.iter().map(|p| jitter(p, &mut rng)).collect();
                let reg = kabsch(&fixed, &floating).unwrap();
                let moved = reg.rotation * target + reg.translation;
                sum_sq += (moved - target).norm_squared();
            }
            let measured = (sum_sq / trials as f64).sqrt();
            let predicted = predicted_tre_rms(&f, &target, fle_rms).unwrap();
            assert!(
                (measured / predicted - 1.0).abs() < 0.05,
                "target {target}: measured {measured}, predicted {predicted}"
            );
        }
    }

    #[test]
    fn too_few_non_finite_and_collinear_fiducials_are_refused() {
        let f = configuration();
        let t = Point3::origin();
        assert_eq!(
            predicted_tre_rms(&f[..2], &t, 1.0),
            Err(PredictionError::TooFew(2))
        );
        let mut bad = f.clone();
        bad[1].x = f64::NAN;
        assert_eq!(
            predicted_tre_rms(&bad, &t, 1.0),
            Err(PredictionError::NonFinite)
        );
        assert_eq!(
            predicted_tre_rms(&f, &Point3::new(f64::INFINITY, 0.0, 0.0), 1.0),
            Err(PredictionError::NonFinite)
        );
        assert_eq!(
            predicted_tre_rms(&f, &t, -1.0),
            Err(PredictionError::NonFinite)
        );
        let line: Vec<_> = (0..5)
            .map(|k| Point3::new(k as f64 * 10.0, 0.0, 0.0))
            .collect();
        assert_eq!(
            predicted_tre_rms(&line, &t, 1.0),
            Err(PredictionError::Collinear)
        );
        // Planar is fine: the TRE off the plane is bounded by the in-plane spread.
        let plane: Vec<_> = f.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
        assert!(predicted_tre_rms(&plane, &Point3::new(0.0, 0.0, 30.0), 1.0).is_ok());
    }
}
