//! The command line's work apart from argument parsing (which is in `main.rs`): the `kin`
//! tool, `predict`, `drr`, `phantom` and `register`, and the benchmarks.

pub mod bench;
pub mod bench_kin;
pub mod bench_prediction;
pub mod bench_registration;
pub mod drr;
pub mod kin;
pub mod nlocalizer;
pub mod predict;
pub mod register;
pub mod register_record;
pub mod register_warp;
pub mod trace;

/// Splits a `--param key=value` flag into its key and finite number; the error names the
/// flag.
pub fn param_assignment(assignment: &str) -> Result<(&str, f64), String> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| format!("--param {assignment}: write key=value"))?;
    let v: f64 = value
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .ok_or_else(|| format!("--param {assignment}: not a finite number"))?;
    Ok((key.trim(), v))
}
