//! medrob: a physics-simulated surgical robotics testbed.
//!
//! A scene file (TOML) is parsed and validated into an immutable [`model::Model`], a run
//! ([`run`]) advances the simulated operating room ([`sim`]) on a fixed tick clock while the
//! controllers ([`control`]) command the devices, metrics and expectations are collected
//! into a [`report::Report`], and optionally everything is recorded to a rerun `.rrd` file
//! ([`record`]).
//!
//! Layers (shared/design.md §2): the algorithm modules [`math`] and [`kinematics`] depend on
//! nalgebra only; [`sim`] owns rapier and the single f64 → f32 conversion; [`record`] owns rerun.
#![forbid(unsafe_code)]
#![warn(missing_docs)]
// `!(x > 0.0)` is how the validation rejects NaN together with the bad values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Joint loops index several per-joint arrays at once.
#![allow(clippy::needless_range_loop)]

pub mod assets;
pub mod bench;
pub mod bench_kin;
pub mod bounds;
pub mod clock;
pub mod control;
pub mod kin_tool;
pub mod kinematics;
pub mod math;
pub mod metrics;
pub mod model;
pub mod motion;
pub mod record;
pub mod registration;
pub mod report;
pub mod rng;
pub mod run;
pub mod scene;
pub mod sim;
pub mod text;

/// The medrob version written into every report.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
