//! `medrob sweep`: a study's points run by local worker processes (resumable, with a
//! progress bar), one point in this process (`--index`, what each job array task runs), the
//! job array script for a cluster engine (`--emit slurm|k8s`), and `collect` (the runs'
//! folders merged into one table: Parquet, CSV and per-group summaries).

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::answer::{bad_input, say, say_err};
use crate::output::junit::{Suite, Verdict, junit};
use crate::run::{RunOptions, run};
use crate::study::table::{RunFile, runs_table, summary_table};
use crate::study::{Point, PointRecord, Study};

/// Run a study: its points as local worker processes, one point (`--index`), a cluster
/// job array script (`--emit`), or merge the runs into one table (`sweep collect`).
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    collect: Option<Sub>,
    /// The study file (TOML).
    #[arg(required = true)]
    study: Option<PathBuf>,
    /// Where each run's folder goes (`<out>/<id>/report.json`, `run.rrd`, `log.txt`).
    #[arg(long, value_name = "DIR", default_value = "runs")]
    out: PathBuf,
    /// Worker processes (default: the machine's cores).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Threads per run (default: the cores divided among the workers).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// Print how many points the study has (for `--array=0-(N-1)`), and nothing else.
    #[arg(long, conflicts_with_all = ["index", "emit", "list"])]
    count: bool,
    /// Print every point: its index, id and overrides, as JSON lines.
    #[arg(long, conflicts_with_all = ["index", "emit"])]
    list: bool,
    /// Run only point K in this process (what each task of a job array runs).
    #[arg(long, value_name = "K")]
    index: Option<usize>,
    /// Print a job array for a cluster engine: a Slurm sbatch script or a Kubernetes
    /// Indexed Job manifest, each task running `medrob sweep … --index`.
    #[arg(long, value_name = "ENGINE")]
    emit: Option<Engine>,
    /// The container image of the Kubernetes job (with `--emit k8s`).
    #[arg(long, value_name = "IMAGE", default_value = "medrob:latest")]
    image: String,
    /// Write the points' expectations as JUnit XML here (a testsuite per point).
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// No progress bar and no summary.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(clap::Subcommand)]
enum Sub {
    /// Merge the runs of a sweep's output folder into one table: a row per run with its
    /// parameters, seed, status, metrics and expectations; written as Parquet and CSV, with
    /// a per-group summary over seeds (mean, std, p95) beside it.
    Collect(CollectArgs),
}

/// `medrob sweep collect`.
#[derive(clap::Args)]
struct CollectArgs {
    /// The sweep's output folder (`--out` of the sweep).
    dir: PathBuf,
    /// The table: `X.parquet` (also writes `X.csv`, `X.summary.parquet`,
    /// `X.summary.csv`), or `X.csv` (CSV only).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// A cluster engine whose job arrays `--emit` writes.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum Engine {
    /// A Slurm sbatch script with `--array=0-(N-1)`.
    Slurm,
    /// A Kubernetes Indexed Job (`completionMode: Indexed`).
    K8s,
}

/// Runs `medrob sweep`.
pub fn main(a: Args) -> ExitCode {
    if let Some(Sub::Collect(c)) = a.collect {
        return collect(&c);
    }
    let Some(path) = a.study.clone() else {
        return bad_input("give a study file (or `medrob sweep collect DIR --out FILE`)");
    };
    let study = match Study::load(&path) {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    if a.count {
        say(&format!("{}\n", study.points.len()));
        return ExitCode::SUCCESS;
    }
    if a.list {
        let mut s = String::new();
        for p in &study.points {
            s.push_str(&serde_json::to_string(p).unwrap_or_default());
            s.push('\n');
        }
        say(&s);
        return ExitCode::SUCCESS;
    }
    if let Some(n) = a.jobs.filter(|n| *n == 0 || *n > 1024) {
        return bad_input(format!("--jobs {n}: give 1 … 1024 workers"));
    }
    if let Some(n) = a.threads.filter(|n| *n == 0 || *n > 1024) {
        return bad_input(format!("--threads {n}: give 1 … 1024 threads"));
    }
    if let Some(engine) = a.emit {
        // A bad point is said now, not by every array task on the cluster.
        let model = match check_points(&study) {
            Ok(m) => m,
            Err(e) => return bad_input(e),
        };
        return match emit(engine, &study, &a, &model) {
            Ok(text) => {
                say(&text);
                ExitCode::SUCCESS
            }
            Err(e) => bad_input(e),
        };
    }
    if let Some(k) = a.index {
        let Some(point) = study.points.get(k) else {
            return bad_input(format!(
                "--index {k}: the study has {} points (0 … {})",
                study.points.len(),
                study.points.len().saturating_sub(1)
            ));
        };
        return run_point(&study, point, &a);
    }
    if let Err(e) = check_points(&study) {
        return bad_input(e);
    }
    local(&study, &path, &a)
}

/// Loads the scene with the overrides of point 0, and with each axis's values set on point
/// 0's (every value of a non-numeric axis; the extremes and one of each number type of a
/// numeric one): a bad key or value is said before anything runs, without loading every
/// point of a large study.
fn check_points(study: &Study) -> Result<Option<crate::model::Model>, String> {
    let Some(first) = study.points.first() else {
        return Ok(None);
    };
    // Per axis, the points differing from point 0 in that parameter alone (same seed).
    let mut by_axis: Vec<Vec<&Point>> = vec![Vec::new(); first.params.len()];
    for p in &study.points {
        let mut differing = p
            .params
            .iter()
            .zip(&first.params)
            .enumerate()
            .filter(|(_, (a, b))| a != b);
        if let (Some((k, _)), None) = (differing.next(), differing.next())
            && p.seed == first.seed
        {
            by_axis[k].push(p);
        }
    }
    let mut tried: Vec<Vec<String>> = vec![first.overrides.clone()];
    for (k, points) in by_axis.iter().enumerate() {
        let number = |p: &Point| p.params[k].1.parse::<f64>().ok().filter(|v| v.is_finite());
        if points.iter().all(|p| number(p).is_some()) {
            // A numeric axis: its smallest and largest values stand for the range (a scene's
            // bounds are ranges), and its first integer and first fractional value for the
            // types (a count takes no 2.5), so a long axis costs four loads at most.
            let by_value = |a: &&&Point, b: &&&Point| {
                number(a)
                    .partial_cmp(&number(b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            };
            let integer = |p: &&&Point| !p.params[k].1.contains(['.', 'e', 'E']);
            for p in [
                points.iter().min_by(by_value),
                points.iter().max_by(by_value),
                points.iter().find(integer),
                points.iter().find(|p| !integer(p)),
            ]
            .into_iter()
            .flatten()
            {
                if !tried.contains(&p.overrides) {
                    tried.push(p.overrides.clone());
                }
            }
        } else {
            tried.extend(points.iter().map(|p| p.overrides.clone()));
        }
    }
    let mut model = None;
    for o in &tried {
        let m = crate::scene::load(&study.scene, o).map_err(|e| e.to_string())?;
        model.get_or_insert(m);
    }
    Ok(model)
}

/// The folder of a point's run.
fn folder(out: &Path, p: &Point) -> PathBuf {
    out.join(&p.id)
}

/// SIGINT and SIGTERM set the flag; a second SIGINT ends the process at once.
fn stop_on_signals() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop));
        let _ = signal_hook::flag::register(sig, Arc::clone(&stop));
    }
    stop
}

/// One point, here: its report (and recording) in `<out>/<id>/`. A run stopped by a
/// signal leaves no report, so a resumed sweep runs it again.
fn run_point(study: &Study, point: &Point, a: &Args) -> ExitCode {
    if let Some(t) = a.threads {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global();
    }
    let dir = folder(&a.out, point);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return bad_input(format!(
            "--out {}: cannot create {}: {}",
            a.out.display(),
            dir.display(),
            crate::files::io_text(&e)
        ));
    }
    let model = match crate::scene::load(&study.scene, &point.overrides) {
        Ok(m) => m,
        Err(e) => return bad_input(e),
    };
    let stop = stop_on_signals();
    let record = study.record.then(|| dir.join("run.rrd"));
    let mut report = match run(
        model,
        &RunOptions {
            record,
            progress: false,
            stop: Some(Arc::clone(&stop)),
            ..RunOptions::default()
        },
    ) {
        Ok(r) => r,
        Err(e) => return bad_input(e),
    };
    if stop.load(Ordering::Relaxed) {
        say_err(&format!(
            "point {} ({}) interrupted: no report written",
            point.index, point.id
        ));
        return ExitCode::from(1);
    }
    report.study = Some(study.record(point));
    let _ = std::fs::remove_file(dir.join("failure.json"));
    if let Err(e) = crate::files::write(&dir.join("report.json"), report.to_json()) {
        return bad_input(format!("--out {e}"));
    }
    if let Some(path) = &a.junit
        && let Err(e) = crate::files::write(path, report.to_junit())
    {
        return bad_input(format!("--junit {e}"));
    }
    if !a.quiet {
        say(&report.summary());
    }
    // A point's unmet expectation is a result of the study (in its report, the table and
    // the JUnit file), not a failed task: a job array marks only runs without a report.
    ExitCode::SUCCESS
}

/// A point's folder as found: done (a report), crashed (a failure record), or not run.
enum Found {
    Report(serde_json::Value),
    Failure(serde_json::Value),
    None,
}

/// The largest run file read back (bytes).
const MAX_RUN_FILE_BYTES: u64 = 64 << 20;

fn read_json(path: &Path) -> Option<serde_json::Value> {
    let bytes = crate::assets::read_data_file(path, MAX_RUN_FILE_BYTES).ok()?;
    serde_json::from_slice(&bytes).ok()
}

fn found(out: &Path, p: &Point) -> Found {
    let dir = folder(out, p);
    if let Some(r) = read_json(&dir.join("report.json")) {
        return Found::Report(r);
    }
    match read_json(&dir.join("failure.json")) {
        Some(f) => Found::Failure(f),
        None => Found::None,
    }
}

/// A worker: the child process running one point.
struct Worker {
    point: usize,
    child: Child,
}

/// The last non-empty line of a worker's log, for its failure record.
fn last_line(log: &Path) -> String {
    let mut text = String::new();
    if let Ok(mut f) = std::fs::File::open(log) {
        let _ = f.by_ref().take(1 << 20).read_to_string(&mut text);
    }
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(|l| crate::text::escape_capped(l.trim()))
        .unwrap_or_default()
}

/// Why a worker that left no report ended.
fn exit_reason(status: std::process::ExitStatus, log: &Path) -> String {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = status.signal() {
            return format!("killed by signal {sig}");
        }
    }
    let line = last_line(log);
    match status.code() {
        Some(c) if line.is_empty() => format!("exit status {c}"),
        Some(c) => format!("exit status {c}: {line}"),
        None => "ended without a status".into(),
    }
}

/// The points run by `jobs` local worker processes, each `medrob sweep STUDY --index K`,
/// skipping those with a report (resume); a worker that ends without one leaves a failure
/// record and the sweep goes on.
fn local(study: &Study, path: &Path, a: &Args) -> ExitCode {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.unwrap_or(cores).max(1);
    let threads = a.threads.unwrap_or((cores / jobs).max(1));
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        return bad_input(format!(
            "--out {}: cannot create: {}",
            a.out.display(),
            crate::files::io_text(&e)
        ));
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return bad_input(format!("cannot find medrob's own binary: {e}")),
    };
    let todo: Vec<usize> = study
        .points
        .iter()
        .filter(|p| !matches!(found(&a.out, p), Found::Report(_)))
        .map(|p| p.index)
        .collect();
    let skipped = study.points.len() - todo.len();
    let stop = stop_on_signals();
    let bar = crate::run::progress_bar(!a.quiet, todo.len() as u64, "runs");
    let started = Instant::now();
    let mut queue = todo.iter().copied();
    let mut running: Vec<Worker> = Vec::new();
    let mut crashed = 0usize;
    loop {
        if stop.load(Ordering::Relaxed) {
            for w in &mut running {
                let _ = w.child.kill();
                let _ = w.child.wait();
            }
            if let Some(b) = &bar {
                b.abandon();
            }
            say_err(
                "sweep interrupted: the points done keep their reports; run the same command to resume",
            );
            return ExitCode::from(1);
        }
        while running.len() < jobs {
            let Some(k) = queue.next() else { break };
            let p = &study.points[k];
            match spawn(&exe, path, p, &a.out, threads) {
                Ok(child) => running.push(Worker { point: k, child }),
                Err(e) => {
                    crashed += 1;
                    record_failure(&a.out, study, p, &format!("could not start: {e}"));
                    if let Some(b) = &bar {
                        b.inc(1);
                    }
                }
            }
        }
        if running.is_empty() {
            break;
        }
        let mut k = 0;
        while k < running.len() {
            match running[k].child.try_wait() {
                Ok(Some(status)) => {
                    let w = running.swap_remove(k);
                    let p = &study.points[w.point];
                    if !matches!(found(&a.out, p), Found::Report(_)) {
                        crashed += 1;
                        let log = folder(&a.out, p).join("log.txt");
                        record_failure(&a.out, study, p, &exit_reason(status, &log));
                    }
                    if let Some(b) = &bar {
                        b.inc(1);
                    }
                }
                Ok(None) => k += 1,
                Err(_) => k += 1,
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let (mut passed, mut failed, mut no_report) = (0usize, 0usize, 0usize);
    let mut suites = Vec::new();
    for p in &study.points {
        match found(&a.out, p) {
            Found::Report(r) => {
                if r.get("passed").and_then(serde_json::Value::as_bool) == Some(true) {
                    passed += 1;
                } else {
                    failed += 1;
                }
                if let Ok(v) = serde_json::from_value::<Verdict>(r) {
                    suites.push(Suite::Ran(Box::new(v)));
                }
            }
            Found::Failure(f) => {
                no_report += 1;
                suites.push(crashed_suite(study, p, &f));
            }
            Found::None => no_report += 1,
        }
    }
    if !a.quiet {
        say(&format!(
            "study {}: {} points, {} run now in {:.1} s ({jobs} workers × {threads} threads), {skipped} done before\n  passed {passed}, failed {failed}, without a report {no_report} ({crashed} crashed now)\n  runs in {}/ — merge them with: medrob sweep collect {} --out {}.parquet\n",
            study.name,
            study.points.len(),
            todo.len(),
            started.elapsed().as_secs_f64(),
            a.out.display(),
            a.out.display(),
            study.name,
        ));
    }
    if let Some(path) = &a.junit
        && let Err(e) = crate::files::write(path, junit(&suites))
    {
        return bad_input(format!("--junit {e}"));
    }
    ExitCode::from(u8::from(no_report > 0))
}

fn crashed_suite(study: &Study, p: &Point, failure: &serde_json::Value) -> Suite {
    Suite::Crashed {
        point: study.record(p),
        reason: failure
            .get("reason")
            .and_then(serde_json::Value::as_str)
            .unwrap_or("no report")
            .to_string(),
    }
}

/// Starts `medrob sweep STUDY --index K --out OUT --threads T -q`, its output into the
/// point's `log.txt`.
fn spawn(exe: &Path, study: &Path, p: &Point, out: &Path, threads: usize) -> Result<Child, String> {
    let dir = folder(out, p);
    std::fs::create_dir_all(&dir).map_err(|e| crate::files::io_text(&e))?;
    let log = std::fs::File::create(dir.join("log.txt")).map_err(|e| crate::files::io_text(&e))?;
    let err = log.try_clone().map_err(|e| crate::files::io_text(&e))?;
    Command::new(exe)
        .arg("sweep")
        .arg(study)
        .arg("--index")
        .arg(p.index.to_string())
        .arg("--out")
        .arg(out)
        .arg("--threads")
        .arg(threads.to_string())
        .arg("-q")
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .map_err(|e| crate::files::io_text(&e))
}

/// What a point without a report leaves: `failure.json` with the point and the reason.
fn record_failure(out: &Path, study: &Study, p: &Point, reason: &str) {
    #[derive(serde::Serialize)]
    struct Failure<'a> {
        point: PointRecord,
        reason: &'a str,
    }
    let text = serde_json::to_string_pretty(&Failure {
        point: study.record(p),
        reason,
    })
    .unwrap_or_default();
    let _ = crate::files::write(&folder(out, p).join("failure.json"), text);
}

/// A path as an absolute one (a job runs from its own working folder).
fn absolute(p: &Path) -> Result<PathBuf, String> {
    std::path::absolute(p).map_err(|e| format!("{}: {}", p.display(), crate::files::io_text(&e)))
}

/// `s` quoted for a POSIX shell.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The job array script for `engine`: every task runs `medrob sweep STUDY --index $I`.
/// `model` is point 0's: the files it reads must be inside a Kubernetes job's volume.
fn emit(
    engine: Engine,
    study: &Study,
    a: &Args,
    model: &Option<crate::model::Model>,
) -> Result<String, String> {
    let n = study.points.len();
    if n == 0 {
        return Err("the study has no points".into());
    }
    let threads = a.threads.unwrap_or(1);
    let exe =
        std::env::current_exe().map_err(|e| format!("cannot find medrob's own binary: {e}"))?;
    let file = absolute(&study.file)?;
    let out = absolute(&a.out)?;
    let name: String = study
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    let name = format!("medrob-{}", name.trim_matches('-'));
    Ok(match engine {
        Engine::Slurm if out.to_string_lossy().contains(char::is_whitespace) => {
            return Err(format!(
                "--out {}: Slurm's #SBATCH lines cannot carry a path with spaces; choose another folder",
                out.display()
            ));
        }
        Engine::Slurm => {
            // Slurm opens the tasks' log files there before a task starts.
            std::fs::create_dir_all(&out).map_err(|e| {
                format!(
                    "--out {}: cannot create: {}",
                    out.display(),
                    crate::files::io_text(&e)
                )
            })?;
            format!(
                "#!/bin/bash\n\
             # medrob sweep of study {study}: {n} runs, one array task each (written by medrob {v}).\n\
             # Submit: sbatch THIS_FILE; then merge: medrob sweep collect {out_q} --out {study_file}.parquet\n\
             #SBATCH --job-name={name}\n\
             #SBATCH --array=0-{last}\n\
             #SBATCH --cpus-per-task={threads}\n\
             #SBATCH --output={out_raw}/slurm-%A_%a.log\n\
             set -eu\n\
             mkdir -p {out_q}\n\
             exec {exe} sweep {file} --index \"$SLURM_ARRAY_TASK_ID\" --out {out_q} --threads \"${{SLURM_CPUS_PER_TASK:-{threads}}}\" -q\n",
                study = study.name,
                v = crate::VERSION,
                last = n - 1,
                out_q = sh(&out.display().to_string()),
                out_raw = out.display(),
                study_file = study.name,
                exe = sh(&exe.display().to_string()),
                file = sh(&file.display().to_string()),
            )
        }
        Engine::K8s => {
            let yaml = |s: &str| serde_json::to_string(s).unwrap_or_default();
            // One volume holds the study, its scene, every file the scene reads and the
            // output folder, mounted at the same path as here.
            let mut files = vec![file.clone(), absolute(&study.scene)?, out.clone()];
            for f in model.iter().flat_map(|m| &m.inputs) {
                files.push(absolute(f)?);
            }
            let mount = files
                .iter()
                .map(|f| lexical(f))
                .reduce(|a, b| common_root(&a, &b))
                .unwrap_or_else(|| PathBuf::from("/"));
            if mount.parent().is_none() {
                return Err(format!(
                    "--emit k8s: the study, its scene, the files it reads and --out {} share no folder but /, which a job cannot mount; keep them under one folder",
                    out.display()
                ));
            }
            format!(
                "# medrob sweep of study {study}: {n} runs as a Kubernetes Indexed Job (written by medrob {v}).\n\
                 # The image must carry medrob; the study, its scene, the files the scene reads and\n\
                 # the output folder are mounted at the same paths (edit the volume to your storage).\n\
                 # Apply: kubectl apply -f THIS_FILE; then merge: medrob sweep collect {out} --out {study}.parquet\n\
                 apiVersion: batch/v1\n\
                 kind: Job\n\
                 metadata:\n  name: {name}\n\
                 spec:\n  completions: {n}\n  parallelism: {par}\n  completionMode: Indexed\n  backoffLimitPerIndex: 1\n  maxFailedIndexes: {n}\n\
                 \x20 template:\n    spec:\n      restartPolicy: Never\n      containers:\n      - name: medrob\n        image: {image}\n\
                 \x20       command: [\"sh\", \"-c\", {cmd}]\n\
                 \x20       resources:\n          requests:\n            cpu: \"{threads}\"\n\
                 \x20       volumeMounts:\n        - name: work\n          mountPath: {mount}\n\
                 \x20     volumes:\n      - name: work\n        hostPath:\n          path: {mount}\n",
                study = study.name,
                v = crate::VERSION,
                out = out.display(),
                par = n.min(64),
                image = yaml(&a.image),
                cmd = yaml(&format!(
                    "exec medrob sweep {} --index \"$JOB_COMPLETION_INDEX\" --out {} --threads {threads} -q",
                    sh(&file.display().to_string()),
                    sh(&out.display().to_string())
                )),
                mount = yaml(&mount.display().to_string()),
            )
        }
    })
}

/// `p` without `.` and `..` (absolute, as written: symbolic links are not followed).
fn lexical(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out
}

/// The deepest folder holding both paths (what the job's volume must mount).
fn common_root(a: &Path, b: &Path) -> PathBuf {
    let mut root = PathBuf::new();
    for (x, y) in a.components().zip(b.components()) {
        if x != y {
            break;
        }
        root.push(x);
    }
    if root.as_os_str().is_empty() {
        PathBuf::from("/")
    } else {
        root
    }
}

/// `medrob sweep collect`.
fn collect(c: &CollectArgs) -> ExitCode {
    let entries = match std::fs::read_dir(&c.dir) {
        Ok(e) => e,
        Err(e) => {
            return bad_input(format!(
                "{}: cannot read the folder: {}",
                c.dir.display(),
                crate::files::io_text(&e)
            ));
        }
    };
    let mut runs = Vec::new();
    for e in entries.flatten() {
        let dir = e.path();
        if !dir.is_dir() {
            continue;
        }
        if let Some(r) = read_json(&dir.join("report.json")) {
            runs.push(RunFile::Report(r));
        } else if let Some(f) = read_json(&dir.join("failure.json")) {
            runs.push(RunFile::Failure(f));
        }
    }
    if runs.is_empty() {
        return bad_input(format!(
            "{}: no runs (no <id>/report.json or failure.json)",
            c.dir.display()
        ));
    }
    let studies: std::collections::BTreeSet<String> = runs
        .iter()
        .filter_map(|r| match r {
            RunFile::Report(v) => v.get("study")?.get("study")?.as_str().map(str::to_string),
            RunFile::Failure(v) => v.get("point")?.get("study")?.as_str().map(str::to_string),
        })
        .collect();
    if studies.len() > 1 {
        return bad_input(format!(
            "{}: runs of several studies ({}); collect one study's folder",
            c.dir.display(),
            studies.into_iter().collect::<Vec<_>>().join(", ")
        ));
    }
    let mut by_index: std::collections::BTreeMap<u64, Vec<String>> = Default::default();
    for r in &runs {
        if let Some(i) = r.index() {
            by_index
                .entry(i)
                .or_default()
                .push(r.id().unwrap_or("?").to_string());
        }
    }
    if let Some((i, ids)) = by_index.iter().find(|(_, ids)| ids.len() > 1) {
        return bad_input(format!(
            "{}: point {i} has runs in several folders ({}): the study changed between sweeps; move the old runs away",
            c.dir.display(),
            ids.join(", ")
        ));
    }
    let table = runs_table(&runs);
    let summary = summary_table(&table);
    let ext = c
        .out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    let stem = c.out.with_extension("");
    let with = |suffix: &str| PathBuf::from(format!("{}{suffix}", stem.display()));
    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    match ext.as_deref() {
        Some("parquet") => {
            for (t, suffix) in [(&table, ""), (&summary, ".summary")] {
                match crate::study::parquet::to_parquet(t) {
                    Ok(bytes) => files.push((with(&format!("{suffix}.parquet")), bytes)),
                    Err(e) => return bad_input(format!("--out {}: {e}", c.out.display())),
                }
                files.push((with(&format!("{suffix}.csv")), t.to_csv().into_bytes()));
            }
        }
        Some("csv") => {
            files.push((c.out.clone(), table.to_csv().into_bytes()));
            files.push((with(".summary.csv"), summary.to_csv().into_bytes()));
        }
        _ => {
            return bad_input(format!(
                "--out {}: name a .parquet or a .csv file",
                c.out.display()
            ));
        }
    }
    let outputs: Vec<crate::files::Output<'_>> = files
        .iter()
        .map(|(p, _)| crate::files::Output {
            flag: "--out",
            path: p.as_path(),
        })
        .collect();
    if let Err(m) = crate::files::check_outputs(&[], &outputs) {
        return bad_input(m);
    }
    for (p, bytes) in &files {
        if let Err(e) = crate::files::write(p, bytes) {
            return bad_input(format!("--out {e}"));
        }
    }
    let shown: Vec<String> = files.iter().map(|(p, _)| p.display().to_string()).collect();
    say(&format!(
        "{} runs ({} columns), {} parameter groups: {}\n",
        table.rows(),
        table.columns.len(),
        summary.rows(),
        shown.join(", ")
    ));
    ExitCode::SUCCESS
}
