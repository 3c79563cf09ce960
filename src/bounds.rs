//! The physical range of the numbers medrob accepts from scene files, URDFs and the command
//! line, and the limits on the work one run may ask for.
//!
//! Every number crosses into rapier's f32 at one boundary (`sim::convert`); f32 overflows
//! at 3.4e38 and holds 7 digits, so a pose at 1e39 m, or a box of 1e-300 m, would become
//! infinity or zero there and stop the run after a tick. An operating room is a few metres
//! across: lengths up to 1 km keep 0.1 mm resolution in f32 and leave every realistic set-up
//! room. Values outside these ranges are rejected when the file is read, naming the key.

/// Largest magnitude of a position, offset or size (m).
pub const MAX_LENGTH_M: f64 = 1e3;
/// Smallest size of a shape (m): a micrometre.
pub const MIN_SIZE_M: f64 = 1e-6;
/// Largest magnitude of an angle (deg): a thousand turns.
pub const MAX_ANGLE_DEG: f64 = 360e3;
/// Mass range of a body or link (kg).
pub const MASS_RANGE_KG: (f64, f64) = (1e-6, 1e6);
/// Largest time in a plan or a motion (s): about 116 days.
pub const MAX_TIME_S: f64 = 1e7;
/// Largest physics rate (Hz).
pub const MAX_PHYSICS_HZ: f64 = 1e6;
/// Most physics ticks one run may ask for (at 1 kHz, about 11.6 days of simulated time).
pub const MAX_TICKS: u64 = 1_000_000_000;
/// Largest friction coefficient.
pub const MAX_FRICTION: f64 = 1e3;
/// Largest magnitude of gravity (m/s²).
pub const MAX_GRAVITY_MPS2: f64 = 1e3;
/// Largest joint speed (rad/s or m/s) and acceleration (per s²) of a URDF limit.
pub const MAX_JOINT_RATE: f64 = 1e6;

/// The memory one command may ask for (bytes): a third of these machines' 24 GiB, so a
/// request that passes leaves the machine room for everything else.
pub const MEMORY_BUDGET_BYTES: f64 = 8.0 * (1u64 << 30) as f64;

/// Checks what a request would allocate (an estimate, bytes) against
/// [`MEMORY_BUDGET_BYTES`], before anything is allocated: the error says how much it needs.
pub fn check_memory(what: &str, bytes: f64) -> Result<(), String> {
    if bytes <= MEMORY_BUDGET_BYTES {
        Ok(())
    } else {
        Err(format!(
            "{what} needs about {} of memory, more than the {} one command may use",
            fmt_bytes(bytes),
            fmt_bytes(MEMORY_BUDGET_BYTES)
        ))
    }
}

/// A byte count as a person reads it: `2.1 GB`, `340 kB`.
pub fn fmt_bytes(b: f64) -> String {
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.1} MB", b / 1e6)
    } else {
        format!("{:.0} kB", (b / 1e3).ceil())
    }
}

/// Whether `v` is finite with |v| ≤ `max`.
pub fn within(v: f64, max: f64) -> bool {
    v.is_finite() && v.abs() <= max
}

/// Whether every element of `v` is finite with |x| ≤ `max`.
pub fn all_within(v: &[f64], max: f64) -> bool {
    v.iter().all(|x| within(*x, max))
}

/// Whether `v` is a size: finite, in [MIN_SIZE_M, MAX_LENGTH_M].
pub fn is_size(v: f64) -> bool {
    (MIN_SIZE_M..=MAX_LENGTH_M).contains(&v)
}

/// A number as messages show it: plain for ordinary magnitudes, in exponent form for tiny
/// or huge ones (Rust's `{}` writes 1e-300 with 300 digits).
pub fn fmt_num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-5..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A list of numbers as messages show it: `[0.1, 0.1, 1e39]`.
pub fn fmt_nums(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| fmt_num(*x)).collect();
    format!("[{}]", parts.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_compactly() {
        assert_eq!(fmt_num(1e-300), "1e-300");
        assert_eq!(fmt_num(-3.0), "-3");
        assert_eq!(fmt_num(0.25), "0.25");
        assert_eq!(fmt_num(1e39), "1e39");
        assert_eq!(fmt_num(f64::NAN), "NaN");
        assert_eq!(fmt_nums(&[0.1, 5e-324]), "[0.1, 5e-324]");
        assert!(within(1e3, MAX_LENGTH_M) && !within(1e39, MAX_LENGTH_M));
        assert!(!within(f64::NAN, 1.0) && !is_size(1e-300) && is_size(0.2));
    }
}
