//! medrob's integration tests, one binary (crates.md: each test binary links rapier and
//! rerun, so they are modules of this one).

mod bad_input;
mod cli;
mod common;
mod defects;
mod hardening;
mod layers;
mod navigation;
mod readme;
mod recording;
mod scenes;
mod schema;
mod sensing;
mod serve;
mod study;
mod touch;
mod world;
