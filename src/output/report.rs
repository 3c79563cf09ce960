//! The report of a run: metrics, expectations, events, provenance; printed as a summary
//! table and written as JSON (shared/design.md §6).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::clock::Tick;
use crate::model::{Expectation, Model};
use crate::output::probes::{Event, Simulated};

/// The scene a report belongs to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneInfo {
    /// Scene name.
    pub name: String,
    /// Scene file as given.
    pub file: String,
    /// FNV-1a of the effective scene text and its assets, hex.
    pub hash: String,
}

/// One expectation and how it came out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExpectationResult {
    /// Metric name.
    pub metric: String,
    /// Inclusive lower bound.
    pub min: Option<f64>,
    /// Inclusive upper bound.
    pub max: Option<f64>,
    /// The measured value (null when it could not be measured).
    pub value: Option<f64>,
    /// Whether `min ≤ value ≤ max`.
    pub passed: bool,
}

/// Machine-dependent figures (left out of determinism comparisons).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Performance {
    /// Wall-clock time of the run, recording included (s).
    pub wall_time_s: f64,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// Physics steps per wall-clock second.
    pub steps_per_second: f64,
    /// Wall time spent before the first tick preparing what the scene's correctors use
    /// offline (the DRR libraries and CT volumes of `drr_registration`), included in
    /// `wall_time_s` (s); 0 when there is nothing to prepare or it was ready (rendered
    /// earlier in this process).
    pub prepare_s: f64,
    /// Wall time per phase of the loop, when the run was profiled (`medrob bench core`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phases: Option<crate::engine::PhaseTimes>,
}

/// Everything a run reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// medrob version.
    pub medrob_version: String,
    /// The scene.
    pub scene: SceneInfo,
    /// The seed.
    pub seed: u64,
    /// Physics rate (Hz).
    pub physics_hz: f64,
    /// Scene duration (s).
    pub duration_s: f64,
    /// Ticks actually run.
    pub ticks_run: Tick,
    /// Whether the run reached its end.
    pub completed: bool,
    /// Why it did not: `interrupted` (SIGINT/SIGTERM) or `non-finite physics`; null when it did.
    pub stop_reason: Option<String>,
    /// Every metric (NaN is written as null).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Every expectation.
    pub expectations: Vec<ExpectationResult>,
    /// Events (contacts, non-finite numbers), at most 1000.
    pub events: Vec<Event>,
    /// Events not kept.
    pub events_dropped: u64,
    /// Digest of the final state (joint states and every body pose, bitwise), hex.
    pub final_state_digest: String,
    /// Speed of the run.
    pub performance: Performance,
    /// All expectations met and the run completed.
    pub passed: bool,
    /// The study point this run is (`medrob sweep`): the study, the index, the id and the
    /// overrides.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub study: Option<crate::study::PointRecord>,
}

impl ExpectationResult {
    /// Its bound in words: `min ≤ metric ≤ max`, `metric ≥ min` or `metric ≤ max`.
    pub fn bound(&self) -> String {
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => format!("{lo} ≤ {} ≤ {hi}", self.metric),
            (Some(lo), None) => format!("{} ≥ {lo}", self.metric),
            (None, Some(hi)) => format!("{} ≤ {hi}", self.metric),
            (None, None) => self.metric.clone(),
        }
    }
}

fn check(e: &Expectation, value: Option<f64>) -> bool {
    value.is_some_and(|v| {
        !v.is_nan() && e.min.is_none_or(|lo| v >= lo) && e.max.is_none_or(|hi| v <= hi)
    })
}

impl Report {
    /// Assembles the report of a finished run.
    pub fn new(
        model: &Model,
        sim: Simulated,
        digest: u64,
        wall_time_s: f64,
        ticks_run: Tick,
    ) -> Self {
        let simulated_s = ticks_run as f64 * model.sim.dt_s();
        let performance = Performance {
            phases: None,
            prepare_s: 0.0,
            wall_time_s,
            real_time_factor: if wall_time_s > 0.0 {
                simulated_s / wall_time_s
            } else {
                f64::INFINITY
            },
            steps_per_second: if wall_time_s > 0.0 {
                ticks_run as f64 / wall_time_s
            } else {
                f64::INFINITY
            },
        };
        let lookup = |name: &str| -> Option<f64> {
            match name {
                "real_time_factor" => Some(performance.real_time_factor),
                "steps_per_second" => Some(performance.steps_per_second),
                _ => sim.metrics.get(name).copied().filter(|v| !v.is_nan()),
            }
        };
        let expectations: Vec<ExpectationResult> = model
            .expectations
            .iter()
            .map(|e| {
                let value = lookup(&e.metric);
                ExpectationResult {
                    metric: e.metric.clone(),
                    min: e.min,
                    max: e.max,
                    value,
                    passed: check(e, value),
                }
            })
            .collect();
        let passed = sim.completed && expectations.iter().all(|e| e.passed);
        Self {
            medrob_version: crate::VERSION.to_string(),
            scene: SceneInfo {
                name: model.name.clone(),
                file: model.file.display().to_string(),
                hash: format!("{:016x}", model.scene_hash),
            },
            seed: model.seed,
            physics_hz: model.sim.physics_hz,
            duration_s: model.duration_s,
            ticks_run,
            completed: sim.completed,
            stop_reason: None,
            metrics: sim
                .metrics
                .into_iter()
                .map(|(k, v)| (k, if v.is_finite() { Some(v) } else { None }))
                .collect(),
            expectations,
            events: sim.events,
            events_dropped: sim.events_dropped,
            final_state_digest: format!("{digest:016x}"),
            performance,
            passed,
            study: None,
        }
    }

    /// Exit code of the run: 0 when every expectation is met, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        if self.passed { 0 } else { 1 }
    }

    /// The report as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// The same report without the machine-dependent parts, for determinism comparisons.
    pub fn deterministic_part(&self) -> Self {
        let mut r = self.clone();
        r.performance = Performance {
            prepare_s: 0.0,
            wall_time_s: 0.0,
            real_time_factor: 0.0,
            steps_per_second: 0.0,
            phases: None,
        };
        r
    }

    /// The stdout summary: provenance, metrics, expectations, verdict.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "medrob {} — {} ({}), seed {}",
            self.medrob_version,
            crate::text::escape(&self.scene.name),
            crate::text::escape(&self.scene.file),
            self.seed
        );
        let _ = writeln!(
            s,
            "{} ticks at {} Hz ({:.3} s simulated) in {:.3} s: {:.1}× real time{}",
            self.ticks_run,
            self.physics_hz,
            self.ticks_run as f64 / self.physics_hz,
            self.performance.wall_time_s,
            self.performance.real_time_factor,
            if self.completed {
                String::new()
            } else {
                format!(
                    "  — STOPPED EARLY ({})",
                    self.stop_reason.as_deref().unwrap_or("stopped")
                )
            }
        );
        let width = self
            .metrics
            .keys()
            .map(|k| k.len())
            .max()
            .unwrap_or(6)
            .max(6);
        let _ = writeln!(s, "\n{:width$}  value", "metric");
        for (k, v) in &self.metrics {
            let _ = writeln!(s, "{k:width$}  {}", fmt_value(*v));
        }
        if !self.events.is_empty() {
            let _ = writeln!(
                s,
                "\nevents: {}{}",
                self.events.len(),
                if self.events_dropped > 0 {
                    format!(" (+{} not kept)", self.events_dropped)
                } else {
                    String::new()
                }
            );
            for e in self.events.iter().take(10) {
                let _ = writeln!(s, "  t = {:8.3} s  {}: {}", e.t_s, e.kind, e.message);
            }
            if self.events.len() > 10 {
                let _ = writeln!(s, "  … see the JSON report for all");
            }
        }
        if !self.expectations.is_empty() {
            let _ = writeln!(s, "\nexpectations");
        }
        for e in &self.expectations {
            let range = e.bound();
            let _ = writeln!(
                s,
                "  {}  {range}   (value {})",
                if e.passed { "PASS" } else { "FAIL" },
                fmt_value(e.value)
            );
        }
        let met = self.expectations.iter().filter(|e| e.passed).count();
        let _ = writeln!(
            s,
            "\nresult: {} ({met}/{} expectations met{})",
            if self.passed { "PASS" } else { "FAIL" },
            self.expectations.len(),
            if self.completed {
                ""
            } else {
                ", run did not complete"
            }
        );
        s
    }
}

fn fmt_value(v: Option<f64>) -> String {
    match v {
        None => "—".into(),
        Some(x) if x == x.trunc() && x.abs() < 1e9 => format!("{x}"),
        Some(x) if x.abs() >= 1e-3 && x.abs() < 1e6 => format!("{x:.6}"),
        Some(x) => format!("{x:.3e}"),
    }
}
