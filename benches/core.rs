//! `cargo bench --bench core`: the same measurement as `medrob bench core`, printed as JSON
//! (steps per second and real-time factor of scenes/arm_trajectory.toml with recording off
//! and on, and their ratio). Ratios within one run only; nothing is asserted.

fn main() {
    let repeats = std::env::var("MEDROB_BENCH_REPEATS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    match medrob::cli::bench::core::core(&medrob::cli::bench::core::default_core_scene(), repeats) {
        Ok(b) => println!("{}", serde_json::to_string_pretty(&b).unwrap_or_default()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    }
}
