//! Seeded random streams: one scene seed, one independent stream per purpose.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::math::fnv1a64;

/// The random stream for `purpose` (e.g. `"bodies/box/jitter"`) under the scene `seed`:
/// ChaCha8 seeded from the seed, on the stream numbered by the stable FNV-1a hash of the
/// purpose (style.md §6 "Determinism"). Streams do not depend on construction order, so
/// adding a component never shifts another's draws.
pub fn rng_for(seed: u64, purpose: &str) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(fnv1a64(purpose.as_bytes()));
    rng
}

/// A stream's seed, stream number and word position, as `Debug` shows it (ChaCha's own
/// `Debug` hides its state): two streams that print alike draw alike from here on.
pub struct Position<'a>(pub &'a ChaCha8Rng);

impl std::fmt::Debug for Position<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "stream {} of seed {:x} at word {}",
            self.0.get_stream(),
            fnv1a64(&self.0.get_seed()),
            self.0.get_word_pos()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn same_seed_and_purpose_same_draws_other_purpose_other_draws() {
        let a: Vec<f64> = (0..4)
            .map({
                let mut r = rng_for(7, "x");
                move |_| r.random::<f64>()
            })
            .collect();
        let b: Vec<f64> = (0..4)
            .map({
                let mut r = rng_for(7, "x");
                move |_| r.random::<f64>()
            })
            .collect();
        let c: Vec<f64> = (0..4)
            .map({
                let mut r = rng_for(7, "y");
                move |_| r.random::<f64>()
            })
            .collect();
        let d: Vec<f64> = (0..4)
            .map({
                let mut r = rng_for(8, "x");
                move |_| r.random::<f64>()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
