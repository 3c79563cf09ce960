//! Respiratory and cardiac motion (spec motion.md §2–4): the synthetic signal generator G
//! with its presets, recorded traces resampled to a clock, the 3-D phantom's model of how one
//! breathing signal moves every structure (amplitude per axis, lag per axis, damping towards
//! the spine, heartbeat), correlation models from a surrogate to the target
//! ([`correlation`], updated online by [`updater`]), predictors over the latency
//! ([`predict`], and the wavelet-based [`wavelet`]) and their performance measures
//! ([`measures`]). nalgebra and the seeded streams only; knows nothing of physics.
//! Lengths are in the caller's unit (the presets are in mm, as the spec writes them).

pub mod breathing;
pub mod correlation;
pub mod double_correlation;
pub mod fastlane;
pub mod latency;
pub mod measures;
pub mod occupancy;
pub mod online_svr;
pub mod phantom;
pub mod predict;
pub mod predictors;
pub mod replication;
pub mod smo;
pub mod svr;
pub mod svr_predict;
pub mod trace;
pub mod tremor;
pub mod updater;
pub mod wavelet;

pub use breathing::{Breathing, Cycle, GeneratorParams, Preset, SignalError};
pub use phantom::{AxisTriple, StructureMotion};
pub use trace::{Trace, TraceEnd, TraceError, TraceErrorKind};
