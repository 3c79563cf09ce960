//! `cargo bench --bench kinematics`: the same measurement as `medrob bench kinematics`
//! (closed-form IK against FK and against rapier's numerical multibody IK), as JSON.

fn main() {
    let poses = std::env::var("MEDROB_BENCH_POSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    match medrob::cli::bench::kinematics::kinematics(poses) {
        Ok(b) => println!("{}", serde_json::to_string_pretty(&b).unwrap_or_default()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    }
}
