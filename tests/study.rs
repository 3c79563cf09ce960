//! Studies (`medrob sweep`): points, local workers, resume, the merged table, job arrays.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;

const STUDY: &str = "tests/studies/two_arms_servo.toml";

fn ok(out: &std::process::Output) -> String {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The columns and rows of a Parquet file, read back with the parquet crate.
fn parquet_table(path: &Path) -> arrow_array::RecordBatch {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let f = std::fs::File::open(path).expect("parquet file");
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .expect("a parquet file")
        .build()
        .expect("reader");
    let mut batches: Vec<_> = reader.map(|b| b.expect("batch")).collect();
    assert_eq!(batches.len(), 1, "one row group, one batch");
    batches.remove(0)
}

/// 12 points run by 2 workers and by 1 give the same table, byte for byte; every point's
/// report names the study, its index and its overrides; the Parquet file reads back with
/// the crate with the parameters, seeds, metrics and expectations as typed columns; the
/// JUnit file has a suite per point.
#[test]
fn a_sweep_gives_the_same_table_from_one_and_two_workers() {
    let dir = temp_dir("sweep-workers");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let junit = dir.join("sweep.xml");
    let out = ok(&medrob(&[
        "sweep",
        STUDY,
        "--jobs",
        "2",
        "--out",
        s(&a),
        "--junit",
        s(&junit),
    ]));
    assert!(out.contains("12 points, 12 run now"), "{out}");
    ok(&medrob(&[
        "sweep",
        STUDY,
        "--jobs",
        "1",
        "--out",
        s(&b),
        "-q",
    ]));
    for d in [&a, &b] {
        ok(&medrob(&[
            "sweep",
            "collect",
            s(d),
            "--out",
            s(&d.with_extension("parquet")),
        ]));
    }
    for ext in ["parquet", "csv", "summary.parquet", "summary.csv"] {
        let x = std::fs::read(a.with_extension(ext)).expect("table a");
        let y = std::fs::read(b.with_extension(ext)).expect("table b");
        assert!(x == y, "{ext} differs between 1 and 2 workers");
    }
    let t = parquet_table(&a.with_extension("parquet"));
    assert_eq!(t.num_rows(), 12);
    let schema = t.schema();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    for c in [
        "study",
        "index",
        "id",
        "seed",
        "status",
        "passed",
        "param:robot[elbow].servo.bandwidth_hz",
        "metric:elbow.tracking_error_rms_rad",
        "pass:box.robot_contacts",
        "digest",
    ] {
        assert!(names.contains(&c), "no column {c} in {names:?}");
    }
    let col = |name: &str| t.column(t.schema().index_of(name).expect(name)).clone();
    let bw = col("param:robot[elbow].servo.bandwidth_hz");
    let bw = bw
        .as_any()
        .downcast_ref::<arrow_array::Float64Array>()
        .expect("bandwidth is a float column");
    assert_eq!(bw.value(0), 4.0);
    assert_eq!(bw.value(11), 12.0);
    let seed = col("seed");
    let seed = seed
        .as_any()
        .downcast_ref::<arrow_array::Int64Array>()
        .expect("seed is an integer column");
    assert_eq!(
        (0..4).map(|i| seed.value(i)).collect::<Vec<_>>(),
        [1, 2, 3, 4]
    );
    // The table's metric is the report's.
    let listed = ok(&medrob(&["sweep", STUDY, "--list"]));
    let p5: serde_json::Value =
        serde_json::from_str(listed.lines().nth(5).expect("point 5")).expect("json line");
    let id = p5["id"].as_str().expect("id");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(a.join(id).join("report.json")).expect("report"),
    )
    .expect("report json");
    assert_eq!(report["study"]["index"], 5);
    assert_eq!(report["study"]["study"], "two_arms_servo");
    assert_eq!(
        report["study"]["overrides"],
        serde_json::json!([
            "scene.duration_s=8",
            "robot[elbow].servo.bandwidth_hz=8.5",
            "scene.seed=2"
        ])
    );
    assert_eq!(report["seed"], 2);
    let rms = col("metric:elbow.tracking_error_rms_rad");
    let rms = rms
        .as_any()
        .downcast_ref::<arrow_array::Float64Array>()
        .expect("float metric");
    assert_eq!(
        rms.value(5),
        report["metrics"]["elbow.tracking_error_rms_rad"]
            .as_f64()
            .expect("metric")
    );
    // The summary: one row per bandwidth over its 4 seeds.
    let sum = parquet_table(&a.with_extension("summary.parquet"));
    assert_eq!(sum.num_rows(), 3);
    assert!(
        sum.schema()
            .index_of("metric:elbow.tracking_error_rms_rad:p95")
            .is_ok()
    );
    // pandas (through pyarrow) and polars read the same table, each in its own process
    // (pyarrow and polars each bring their allocator and thread pools).
    for reader in ["pandas", "polars"] {
        let got = read_back(
            reader,
            &a.with_extension("parquet"),
            &a.with_extension("summary.parquet"),
        );
        assert_eq!(got, rms.value(5), "{reader}");
    }
    let xml = std::fs::read_to_string(&junit).expect("junit");
    let doc = roxmltree::Document::parse(&xml).expect("junit parses");
    let suites: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("testsuite"))
        .collect();
    assert_eq!(suites.len(), 12);
    assert_eq!(suites[5].attribute("name"), Some("two_arms_servo[5]"));
    let _ = std::fs::remove_dir_all(dir);
}

/// A study of `n` seeds of the lung scene (≈ 1 s a run), written to `dir`.
fn lung_study(dir: &Path, n: usize) -> PathBuf {
    let path = dir.join("lung.toml");
    let scene = root().join("scenes/radiosurgery_lung.toml");
    std::fs::write(
        &path,
        format!(
            "[study]\nname = \"lung_kill\"\nscene = {:?}\nseeds = {n}\n",
            s(&scene)
        ),
    )
    .expect("write study");
    path
}

fn reports(out: &Path) -> usize {
    std::fs::read_dir(out)
        .map(|d| {
            d.flatten()
                .filter(|e| e.path().join("report.json").exists())
                .count()
        })
        .unwrap_or(0)
}

/// The pid of a worker of the sweep writing to `out`, once one runs.
fn worker_pid(out: &Path) -> Option<u32> {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if let Some(pid) = worker_pid_now(out) {
            return Some(pid);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// A worker killed mid-run leaves a failure record and the sweep goes on (exit 1); a sweep
/// stopped by SIGTERM keeps what it finished; a second sweep runs only what has no report,
/// and the table then has every point passed.
#[test]
fn a_killed_worker_is_recorded_and_a_stopped_sweep_resumes() {
    let dir = temp_dir("sweep-resume");
    let study = lung_study(&dir, 4);
    let out = dir.join("runs");
    let sweep = |out: &Path, extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_medrob"));
        c.args(["sweep", s(&study), "--jobs", "1", "--out", s(out)])
            .args(extra)
            .current_dir(root())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    };
    // A worker killed: recorded, and the others still run.
    let child = sweep(&out, &["-q"]).spawn().expect("sweep");
    let pid = worker_pid(&out).expect("a worker starts");
    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    let done = child.wait_with_output().expect("sweep ends");
    assert_eq!(done.status.code(), Some(1), "a point without a report");
    assert_eq!(reports(&out), 3);
    let failures: Vec<serde_json::Value> = std::fs::read_dir(&out)
        .expect("runs")
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join("failure.json")).ok())
        .map(|t| serde_json::from_str(&t).expect("failure json"))
        .collect();
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0]["reason"], "killed by signal 9");
    assert_eq!(failures[0]["point"]["study"], "lung_kill");
    let table = dir.join("t.csv");
    ok(&medrob(&["sweep", "collect", s(&out), "--out", s(&table)]));
    let csv = std::fs::read_to_string(&table).expect("csv");
    assert_eq!(csv.matches(",crashed,").count(), 1, "{csv}");
    // Resumed: only the killed point runs.
    let again = sweep(&out, &[]).output().expect("resume");
    let text = String::from_utf8_lossy(&again.stdout);
    assert_eq!(again.status.code(), Some(0), "{text}");
    assert!(text.contains("4 points, 1 run now"), "{text}");
    assert!(text.contains("3 done before"), "{text}");
    ok(&medrob(&["sweep", "collect", s(&out), "--out", s(&table)]));
    let csv = std::fs::read_to_string(&table).expect("csv");
    assert_eq!(csv.matches(",crashed,").count(), 0, "{csv}");
    // Stopped by SIGTERM after its first report: what is done stays done.
    let out2 = dir.join("runs2");
    let child = sweep(&out2, &["-q"]).spawn().expect("sweep");
    let deadline = Instant::now() + Duration::from_secs(60);
    while reports(&out2) == 0 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let stopped = child.wait_with_output().expect("sweep ends");
    assert_eq!(stopped.status.code(), Some(1));
    let kept = reports(&out2);
    assert!((1..4).contains(&kept), "{kept} reports after the stop");
    assert!(
        worker_pid_now(&out2).is_none(),
        "the workers were stopped too"
    );
    let resumed = sweep(&out2, &[]).output().expect("resume");
    let text = String::from_utf8_lossy(&resumed.stdout);
    assert!(text.contains(&format!("{} done before", kept)), "{text}");
    assert_eq!(reports(&out2), 4);
    // The resumed sweeps' tables equal each other (the same points, the same seeds).
    let t2 = dir.join("t2.csv");
    ok(&medrob(&["sweep", "collect", s(&out2), "--out", s(&t2)]));
    assert_eq!(
        std::fs::read_to_string(&table).expect("t"),
        std::fs::read_to_string(&t2).expect("t2")
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A worker of `out` running right now.
fn worker_pid_now(out: &Path) -> Option<u32> {
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if cmd.contains("--index") && cmd.contains(s(out)) {
            return Some(pid);
        }
    }
    None
}

/// `--count`, `--index`, `--emit`: what a job array needs, and bad flags and studies
/// refused with the file, key and value.
#[test]
fn job_arrays_count_index_and_emit() {
    assert_eq!(ok(&medrob(&["sweep", STUDY, "--count"])).trim(), "12");
    let dir = temp_dir("sweep-index");
    let out = ok(&medrob(&[
        "sweep",
        STUDY,
        "--index",
        "7",
        "--out",
        s(&dir),
        "-q",
    ]));
    assert!(out.is_empty());
    assert_eq!(reports(&dir), 1);
    let slurm = ok(&medrob(&[
        "sweep",
        STUDY,
        "--emit",
        "slurm",
        "--out",
        s(&dir),
    ]));
    assert!(slurm.starts_with("#!/bin/bash\n"), "{slurm}");
    assert!(slurm.contains("#SBATCH --array=0-11\n"), "{slurm}");
    assert!(
        slurm.contains("--index \"$SLURM_ARRAY_TASK_ID\""),
        "{slurm}"
    );
    let k8s = ok(&medrob(&[
        "sweep",
        STUDY,
        "--emit",
        "k8s",
        "--image",
        "lab/medrob:1",
    ]));
    for want in [
        "kind: Job",
        "completions: 12",
        "completionMode: Indexed",
        "$JOB_COMPLETION_INDEX",
        "image: \"lab/medrob:1\"",
    ] {
        assert!(k8s.contains(want), "no {want} in {k8s}");
    }
    let bad = medrob(&["sweep", STUDY, "--index", "12", "--out", s(&dir)]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&bad.stderr)
            .contains("--index 12: the study has 12 points (0 … 11)")
    );
    let bad = medrob(&["sweep", STUDY, "--jobs", "0"]);
    assert_eq!(bad.status.code(), Some(2));
    // A bad value on an axis is found before anything runs.
    let study = dir.join("bad.toml");
    std::fs::write(
        &study,
        format!(
            "[study]\nscene = {:?}\n[[axis]]\nkey = \"robot[elbow].servo.bandwidth_hz\"\nvalues = [4, -1]\n",
            s(&root().join("scenes/two_arms.toml"))
        ),
    )
    .expect("write");
    let runs = dir.join("never");
    let bad = medrob(&["sweep", s(&study), "--out", s(&runs)]);
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("bandwidth_hz"), "{err}");
    assert!(!runs.exists(), "nothing ran");
    // On a 2000-value axis, the largest value (too high for the physics rate) is found, from
    // a few loads, before anything runs or is emitted.
    std::fs::write(
        &study,
        format!(
            "[study]\nscene = {:?}\n[[axis]]\nkey = \"robot[elbow].servo.bandwidth_hz\"\nrange = {{ from = 0.1, to = 200, step = 0.1 }}\n",
            s(&root().join("scenes/two_arms.toml"))
        ),
    )
    .expect("write");
    for args in [
        vec!["--out", s(&runs)],
        vec!["--emit", "slurm", "--out", s(&runs)],
    ] {
        let bad = medrob(&[&["sweep", s(&study)][..], &args].concat());
        assert_eq!(bad.status.code(), Some(2));
        let err = String::from_utf8_lossy(&bad.stderr);
        assert!(err.contains("bandwidth_hz = 200: is too high"), "{err}");
        assert!(!runs.exists(), "nothing ran");
    }
    std::fs::write(&study, "[study]\nscene = \"x.toml\"\nseeds = 0\n").expect("write");
    let bad = medrob(&["sweep", s(&study), "--count"]);
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("bad.toml: study.seeds = 0"), "{err}");
    let bad = medrob(&[
        "sweep",
        "collect",
        s(&dir.join("nothing")),
        "--out",
        "x.parquet",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(dir);
}

/// The study as a Slurm job array on a real single-node cluster (Debian's slurm-wlm and
/// munge, installed and started by `tests/slurm/cluster.sh`): `--emit slurm` submitted with
/// `sbatch --wait`, each task a `--index` run, merged by `collect` into the very table the
/// local workers give.
#[test]
fn a_study_runs_as_a_slurm_job_array_and_gives_the_local_table() {
    let cluster = Command::new(root().join("tests/slurm/cluster.sh"))
        .arg("start")
        .output()
        .expect("tests/slurm/cluster.sh");
    assert!(
        String::from_utf8_lossy(&cluster.stdout).contains("ready"),
        "no Slurm node: {}",
        String::from_utf8_lossy(&cluster.stderr)
    );
    let dir = temp_dir("sweep-slurm");
    let (local, slurm) = (dir.join("local"), dir.join("slurm"));
    let started = Instant::now();
    ok(&medrob(&[
        "sweep",
        STUDY,
        "--jobs",
        "2",
        "--out",
        s(&local),
        "-q",
    ]));
    let local_s = started.elapsed().as_secs_f64();
    let script = dir.join("two_arms.sbatch");
    let text = ok(&medrob(&[
        "sweep",
        STUDY,
        "--emit",
        "slurm",
        "--out",
        s(&slurm),
    ]));
    std::fs::write(&script, text).expect("write the script");
    let started = Instant::now();
    let submitted = Command::new("sbatch")
        .arg("--parsable")
        .arg(&script)
        .current_dir(&dir)
        .output()
        .expect("sbatch");
    assert!(
        submitted.status.success(),
        "sbatch: {}",
        String::from_utf8_lossy(&submitted.stderr)
    );
    let job = String::from_utf8_lossy(&submitted.stdout)
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    // Waited for by polling the queue (`sbatch --wait` polls at growing intervals, and
    // would measure those).
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let q = Command::new("squeue")
            .args(["-h", "-j", &job, "-o", "%i"])
            .output()
            .expect("squeue");
        if q.status.success() && q.stdout.iter().all(u8::is_ascii_whitespace) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the array did not finish in 10 minutes"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let slurm_s = started.elapsed().as_secs_f64();
    assert_eq!(reports(&slurm), 12, "a report per array task");
    assert_eq!(table_csv(&slurm), table_csv(&local));
    eprintln!(
        "12 points: local 2 workers {local_s:.1} s, Slurm array (submit to done) {slurm_s:.1} s"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// `--emit k8s` on a copy of the test study (the study, its scene and the URDFs it reads in
/// one folder): the manifest, read by PyYAML, is an Indexed Job whose volume holds every
/// file; each index's container command, run as the kubelet would (`sh -c` with
/// `JOB_COMPLETION_INDEX` set, from another working folder), gives the local run's table.
#[test]
fn a_study_emitted_as_a_kubernetes_indexed_job_runs_each_index_and_gives_the_local_table() {
    let dir = temp_dir("sweep-k8s");
    let copy = dir.join("lab");
    for f in [
        "tests/studies/two_arms_servo.toml",
        "scenes/two_arms.toml",
        "assets/robots/lbr7.urdf",
        "assets/robots/elbow6.urdf",
    ] {
        let to = copy.join(f);
        std::fs::create_dir_all(to.parent().unwrap()).expect("folder");
        std::fs::copy(root().join(f), &to).expect("copy");
    }
    let study = copy.join("tests/studies/two_arms_servo.toml");
    let (jobs, local) = (copy.join("runs"), dir.join("local"));
    let manifest = ok(&medrob(&[
        "sweep",
        s(&study),
        "--emit",
        "k8s",
        "--image",
        "lab/medrob:1",
        "--out",
        s(&jobs),
    ]));
    let read = crate::schema::python_command()
        .arg("-c")
        .arg(
            r#"
import json, sys, yaml
docs = list(yaml.safe_load_all(sys.stdin))
assert len(docs) == 1, len(docs)
job = docs[0]
assert job["apiVersion"] == "batch/v1" and job["kind"] == "Job", job
spec = job["spec"]
assert spec["completionMode"] == "Indexed", spec
pod = spec["template"]["spec"]
assert pod["restartPolicy"] == "Never", pod
(c,) = pod["containers"]
(m,) = c["volumeMounts"]
(v,) = pod["volumes"]
assert m["name"] == v["name"], (m, v)
print(json.dumps({"completions": spec["completions"], "parallelism": spec["parallelism"],
                  "command": c["command"], "image": c["image"],
                  "mount": m["mountPath"], "host": v["hostPath"]["path"]}))
"#,
        )
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .and_then(|mut child| {
            use std::io::Write as _;
            child
                .stdin
                .take()
                .expect("stdin")
                .write_all(manifest.as_bytes())?;
            child.wait_with_output()
        })
        .expect("python");
    assert!(
        read.status.success(),
        "PyYAML: {}\n{manifest}",
        String::from_utf8_lossy(&read.stderr)
    );
    let job: serde_json::Value = serde_json::from_slice(&read.stdout).expect("json");
    assert_eq!(job["completions"], 12);
    assert_eq!(job["image"], "lab/medrob:1");
    assert_eq!(job["mount"], s(&copy), "{manifest}");
    assert_eq!(job["host"], s(&copy));
    let command: Vec<&str> = job["command"]
        .as_array()
        .expect("command")
        .iter()
        .map(|v| v.as_str().expect("a string"))
        .collect();
    assert_eq!(command[..2], ["sh", "-c"], "{command:?}");
    // The image's `medrob` on the PATH; two pods at a time.
    let bin = Path::new(env!("CARGO_BIN_EXE_medrob")).parent().unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    for pair in (0..12).collect::<Vec<_>>().chunks(2) {
        let pods: Vec<_> = pair
            .iter()
            .map(|k| {
                Command::new(command[0])
                    .args(&command[1..])
                    .env("JOB_COMPLETION_INDEX", k.to_string())
                    .env("PATH", &path)
                    .current_dir(&dir)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .expect("pod")
            })
            .collect();
        for pod in pods {
            let out = pod.wait_with_output().expect("pod ends");
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    assert_eq!(reports(&jobs), 12, "a report per index");
    ok(&medrob(&[
        "sweep",
        s(&study),
        "--jobs",
        "2",
        "--out",
        s(&local),
        "-q",
    ]));
    assert_eq!(table_csv(&jobs), table_csv(&local));
    let _ = std::fs::remove_dir_all(dir);
}

/// The study table of `a_sweep_gives_the_same_table_from_one_and_two_workers` as pandas or
/// polars read it: its shape, column names and types checked, and one metric's value.
fn read_back(reader: &str, table: &Path, summary: &Path) -> f64 {
    let script = r#"
import sys
reader, path, summary = sys.argv[1:4]
if reader == "pandas":
    import pandas as pd
    a, s = pd.read_parquet(path), pd.read_parquet(summary)
    assert a.shape[0] == 12 and s.shape[0] == 3, (a.shape, s.shape)
    assert list(a.columns[:6]) == ["study", "index", "id", "seed", "status", "passed"], list(a.columns)
    assert str(a["seed"].dtype) == "int64" and str(a["passed"].dtype) == "bool"
    assert a["param:robot[elbow].servo.bandwidth_hz"].tolist() == [4.0] * 4 + [8.5] * 4 + [12.0] * 4
    value = a["metric:elbow.tracking_error_rms_rad"][5]
else:
    import polars as pl
    a, s = pl.read_parquet(path), pl.read_parquet(summary)
    assert a.height == 12 and s.height == 3, (a.shape, s.shape)
    assert a.columns[:6] == ["study", "index", "id", "seed", "status", "passed"], a.columns
    assert a["seed"].dtype == pl.Int64 and a["passed"].dtype == pl.Boolean
    assert a["param:robot[elbow].servo.bandwidth_hz"].to_list() == [4.0] * 4 + [8.5] * 4 + [12.0] * 4
    value = a["metric:elbow.tracking_error_rms_rad"][5]
print(repr(float(value)), flush=True)
"#;
    let out = crate::schema::python_command()
        // One thread each: the test run is busy enough.
        .env("OMP_NUM_THREADS", "1")
        .env("POLARS_MAX_THREADS", "1")
        .arg("-c")
        .arg(script)
        .arg(reader)
        .arg(table)
        .arg(summary)
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{reader}: {:?}\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .unwrap_or_else(|e| {
            panic!(
                "{reader} printed {:?}: {e}",
                String::from_utf8_lossy(&out.stdout)
            )
        })
}

/// `medrob sweep collect DIR --out DIR.csv`, and the CSV's text.
fn table_csv(dir: &Path) -> String {
    let csv = dir.with_extension("csv");
    ok(&medrob(&["sweep", "collect", s(dir), "--out", s(&csv)]));
    std::fs::read_to_string(&csv).expect("the table")
}
