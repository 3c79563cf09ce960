//! `medrob serve`: a scene as a live room over OpenIGTLink (see [`crate::serve`]).

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::process::ExitCode;

use super::answer::{bad_input, json_text, say, say_err};
use crate::serve::{ServeOptions, serve};

/// Serve a scene over OpenIGTLink: tracked tools as TRANSFORMs, x-rays as IMAGEs; targets
/// (TRANSFORM, POINT) and commands (STRING start/pause/stop) in.
#[derive(clap::Args)]
pub struct Args {
    /// The scene file (TOML), or `shipped:NAME`.
    scene: PathBuf,
    /// Where to listen: `HOST:PORT` or `PORT` (the host must be this machine's loopback
    /// unless --bind says otherwise; port 0 picks a free one, said on stderr).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:18944")]
    igtl: String,
    /// Listen on this address instead (e.g. 0.0.0.0: every interface): the room is then
    /// reachable from other machines, unauthenticated, as a PLUS server is.
    #[arg(long, value_name = "IP")]
    bind: Option<IpAddr>,
    /// Simulated seconds per wall second (1: real time); 0 runs as fast as possible.
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    realtime: f64,
    /// Wait for a client's `start` (a STRING message) before the first step.
    #[arg(long)]
    paused: bool,
    /// How often each robot's tool pose is sent as `<Robot>ToolToRoom` (Hz; 0: never).
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    robot_hz: f64,
    /// The OpenIGTLink version sent to a client until it sends a message (then its own):
    /// 2 (no metadata; an unseen tool is a STATUS) or 3 (metadata: TransformStatus).
    #[arg(long, value_name = "V", default_value_t = 2)]
    igtl_version: u8,
    /// At most this many clients at once.
    #[arg(long, value_name = "N", default_value_t = 16)]
    max_clients: usize,
    /// Override a scene value, e.g. --set scene.duration_s=600 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write a rerun recording here.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Write the JSON report here (with the serving's figures under `serve`).
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Write the clients' inputs as JSON lines (`medrob run --inputs` replays them).
    #[arg(long, value_name = "FILE")]
    inputs_out: Option<PathBuf>,
    /// No connection log and no summary.
    #[arg(long, short)]
    quiet: bool,
}

/// `HOST:PORT` or `PORT`, and whether the host is a loopback address.
fn address(a: &Args) -> Result<SocketAddr, String> {
    let given = a.igtl.trim();
    let addr: SocketAddr = if let Ok(port) = given.parse::<u16>() {
        SocketAddr::from(([127, 0, 0, 1], port))
    } else {
        given
            .parse()
            .map_err(|_| format!("--igtl {given}: write HOST:PORT (127.0.0.1:18944) or a port"))?
    };
    match a.bind {
        Some(ip) => Ok(SocketAddr::new(ip, addr.port())),
        None if addr.ip().is_loopback() => Ok(addr),
        None => Err(format!(
            "--igtl {given}: {} is not this machine's loopback; to serve other machines say so with --bind {}",
            addr.ip(),
            addr.ip()
        )),
    }
}

/// Runs `medrob serve`.
pub fn main(a: Args) -> ExitCode {
    let addr = match address(&a) {
        Ok(x) => x,
        Err(e) => return bad_input(e),
    };
    if !(a.realtime.is_finite() && (0.0..=1000.0).contains(&a.realtime)) {
        return bad_input(format!(
            "--realtime {}: give a factor from 0 (as fast as possible) to 1000",
            a.realtime
        ));
    }
    if !(a.robot_hz.is_finite() && (0.0..=10_000.0).contains(&a.robot_hz)) {
        return bad_input(format!(
            "--robot-hz {}: give 0 (never) to 10000 Hz",
            a.robot_hz
        ));
    }
    if !matches!(a.igtl_version, 2 | 3) {
        return bad_input(format!(
            "--igtl-version {}: OpenIGTLink 2 or 3",
            a.igtl_version
        ));
    }
    if !(1..=1024).contains(&a.max_clients) {
        return bad_input(format!("--max-clients {}: give 1 … 1024", a.max_clients));
    }
    let outputs = crate::files::given(&[
        ("--record", a.record.as_deref()),
        ("--report", a.report.as_deref()),
        ("--inputs-out", a.inputs_out.as_deref()),
    ]);
    if let Err(m) = crate::files::check_outputs(&[], &outputs) {
        return bad_input(m);
    }
    let model = match crate::scene::load(&a.scene, &a.set) {
        Ok(m) => m,
        Err(e) => return bad_input(e),
    };
    let inputs: Vec<(&str, &std::path::Path)> = model
        .inputs
        .iter()
        .map(|p| ("(read by the scene)", p.as_path()))
        .collect();
    if let Err(m) = crate::files::check_outputs(&inputs, &outputs) {
        return bad_input(m);
    }
    let stop = super::run::stop_on_signals();
    let opts = ServeOptions {
        addr,
        realtime: (a.realtime > 0.0).then_some(a.realtime),
        paused: a.paused,
        robot_hz: a.robot_hz,
        version: if a.igtl_version == 3 { 2 } else { 1 },
        record: a.record.clone(),
        max_clients: a.max_clients,
        max_connects_per_s: 20,
        stop,
        log: !a.quiet,
    };
    let (report, stats, log) = match serve(model, &opts) {
        Ok(x) => x,
        Err(e) => return bad_input(e),
    };
    if !a.quiet {
        say(&report.summary());
        say_err(&format!(
            "igtl: {} clients ({} refused, {} closed for their traffic); sent {} TRANSFORM, {} STATUS, {} IMAGE; received {}; max lag {:.1} ms, {} late steps",
            stats.clients,
            stats.refused,
            stats.closed.len(),
            stats.sent_transform,
            stats.sent_status,
            stats.sent_image,
            stats.received,
            stats.max_lag_s * 1e3,
            stats.late_steps
        ));
    }
    if let Some(path) = &a.report {
        let mut json: serde_json::Value =
            serde_json::from_str(&report.to_json()).unwrap_or_default();
        if let Some(o) = json.as_object_mut() {
            o.insert(
                "serve".into(),
                serde_json::to_value(&stats).unwrap_or_default(),
            );
        }
        if let Err(e) = crate::files::write(path, json_text(&json)) {
            return bad_input(format!("--report {e}"));
        }
    }
    if let Some(path) = &a.inputs_out
        && let Err(e) = crate::files::write(path, log)
    {
        return bad_input(format!("--inputs-out {e}"));
    }
    ExitCode::from(report.exit_code())
}
