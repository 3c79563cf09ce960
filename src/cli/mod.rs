//! The command line's work apart from argument parsing (which is in `main.rs`): the `kin`
//! tool, `predict` and the benchmarks.

pub mod bench;
pub mod bench_kin;
pub mod bench_prediction;
pub mod kin;
pub mod predict;
pub mod trace;
