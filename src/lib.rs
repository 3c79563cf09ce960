//! medrob: a physics-simulated surgical robotics testbed.
//!
//! A scene file (TOML) is parsed and validated into an immutable [`model::Model`]. The
//! engine ([`engine`]) advances the simulated operating room ([`sim`]) one tick at a time:
//! sensors ([`sensors`]) sample it into latency queues, control tasks ([`control`]) read
//! their inbox and command the devices. A session ([`session`]) steps the engine and feeds
//! the outputs ([`output`]), and thin drivers ([`run`], `medrob sweep`, `medrob serve`)
//! loop over it: probes reduce the run to metrics and expectations in a report, and the
//! recorder writes a rerun `.rrd` file.
//!
//! Layers (shared/design.md §2): the algorithm modules [`math`], [`kinematics`], [`motion`]
//! and [`registration`] depend on nalgebra (and the seeded streams) only; [`sim`] owns rapier
//! and the single f64 → f32 conversion; [`output::record`] owns rerun. [`ids`] and
//! [`events`] are plain data every layer may use.
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// `!(x > 0.0)` is how the validation rejects NaN together with the bad values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Joint loops index several per-joint arrays at once.
#![allow(clippy::needless_range_loop)]

pub mod assets;
pub mod bounds;
pub mod cli;
pub mod clock;
pub mod control;
pub mod devices;
pub mod engine;
pub mod events;
pub mod files;
pub mod ids;
pub mod imaging;
pub mod inputs;
pub mod kinematics;
pub mod math;
pub mod model;
pub mod motion;
pub mod navigation;
pub mod output;
pub mod planning;
pub mod registration;
pub mod rng;
pub mod room;
pub mod run;
pub mod scene;
pub mod sensors;
pub mod serve;
pub mod session;
pub mod sim;
pub mod sources;
pub mod study;
pub mod text;
pub mod treatment;

/// The medrob version written into every report.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
