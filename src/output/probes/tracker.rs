//! An optical tracker's accuracy against the truth at the time each sample measured: the
//! error of every seen patient marker and of each tool's tip (in the camera frame), whether
//! each sample reported exactly the markers that were in sight when it was measured (so an
//! occlusion shows in the first sample after it starts and ends in the first after it ends),
//! the tools' marker fit error, lost samples and staleness.

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::clock::{ScheduleCursor, Tick};
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::SensorId;
use crate::model::Model;
use crate::sensors::optical::{OpticalTracker, patient_markers};
use crate::sensors::{Reading, SensorKind};

use super::{MetricMap, Probe, SeriesSpec, rms};

/// The truth at one sampling tick.
#[derive(Clone, Debug)]
struct Truth {
    tick: Tick,
    /// Patient markers in the camera frame, and whether they were in sight.
    markers: Vec<(Point3<f64>, bool)>,
    /// Tool tips in the camera frame.
    tips: Vec<Point3<f64>>,
}

/// Per-tool reductions.
#[derive(Clone, Debug, Default)]
struct ToolStats {
    tip_sum_sq_mm2: f64,
    tip_n: u64,
    tip_max_mm: f64,
    fit_sum_sq_mm2: f64,
    lost: u64,
    staleness_max_ticks: u64,
    staleness_now_ticks: f64,
}

/// Measures one optical tracker.
#[derive(Clone, Debug)]
pub struct TrackerProbe {
    sensor: SensorId,
    cursor: ScheduleCursor,
    truth: VecDeque<Truth>,
    last_measured_at: Option<Tick>,
    samples: u64,
    marker_sum_sq_mm2: f64,
    marker_n: u64,
    marker_max_mm: f64,
    mismatches: u64,
    occlusions: u64,
    dropouts: u64,
    hidden_now: u64,
    last_error_mm: f64,
    tools: Vec<ToolStats>,
}

impl TrackerProbe {
    /// For sensor `sensor` (an optical tracker).
    pub fn new(model: &Model, sensor: SensorId) -> Self {
        let tools = match &model.sensors[sensor.index()].kind {
            SensorKind::Optical(o) => o.tools.len(),
            _ => 0,
        };
        Self {
            sensor,
            cursor: ScheduleCursor::default(),
            truth: VecDeque::new(),
            last_measured_at: None,
            samples: 0,
            marker_sum_sq_mm2: 0.0,
            marker_n: 0,
            marker_max_mm: 0.0,
            mismatches: 0,
            occlusions: 0,
            dropouts: 0,
            hidden_now: 0,
            last_error_mm: f64::NAN,
            tools: vec![ToolStats::default(); tools],
        }
    }

    fn tracker<'a>(&self, model: &'a Model) -> Option<&'a OpticalTracker> {
        match &model.sensors[self.sensor.index()].kind {
            SensorKind::Optical(o) => Some(o),
            _ => None,
        }
    }

    fn tool_names(&self, model: &Model) -> Vec<String> {
        self.tracker(model)
            .map(|o| {
                o.tools
                    .iter()
                    .map(|t| model.tools[t.index()].id.clone())
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl Probe for TrackerProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.sensors[self.sensor.index()].id;
        for m in [
            "samples",
            "marker_error_rms_mm",
            "marker_error_max_mm",
            "visibility_mismatches",
            "occlusions",
            "markers_hidden_at_end",
            "dropouts",
        ] {
            out.push(format!("{id}.{m}"));
        }
        for t in self.tool_names(model) {
            for m in [
                "tip_error_rms_mm",
                "tip_error_max_mm",
                "fit_error_rms_mm",
                "samples_lost",
                "staleness_max_ms",
            ] {
                out.push(format!("{id}.{t}.{m}"));
            }
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let Some(tracker) = self.tracker(model) else {
            return;
        };
        let sm = &model.sensors[self.sensor.index()];
        let id = self.sensor;
        for e in view.events() {
            match e {
                RunEvent::MarkerOccluded { sensor, .. } if *sensor == id => self.occlusions += 1,
                RunEvent::SampleDropped { sensor, .. } if *sensor == id => self.dropouts += 1,
                _ => {}
            }
        }
        let camera_from_world = tracker.world_from_camera.inverse();
        // Record the truth at the ticks the tracker samples.
        if self.cursor.due(&sm.schedule, view.tick()) {
            let markers = patient_markers(tracker, view)
                .into_iter()
                .map(|w| {
                    (
                        camera_from_world * w.position,
                        tracker.sees(view, &w.position, w.normal.as_ref(), w.carrier),
                    )
                })
                .collect();
            let tips = tracker
                .tools
                .iter()
                .map(|&t| {
                    let (world_from_tool, _) = view.tool_pose(t);
                    camera_from_world * (world_from_tool * model.tools[t.index()].tip_in_tool)
                })
                .collect();
            self.truth.push_back(Truth {
                tick: view.tick(),
                markers,
                tips,
            });
        }
        for (k, s) in self.tools.iter_mut().enumerate() {
            let age = view
                .tool_seen_at(id, k)
                .map_or(view.tick(), |seen| view.tick().saturating_sub(seen));
            s.staleness_now_ticks = age as f64;
            s.staleness_max_ticks = s.staleness_max_ticks.max(age);
        }
        let Some(d) = view.delivered(id) else {
            return;
        };
        if self.last_measured_at == Some(d.measured_at) {
            return;
        }
        self.last_measured_at = Some(d.measured_at);
        while self.truth.front().is_some_and(|t| t.tick < d.measured_at) {
            self.truth.pop_front();
        }
        let Some(truth) = self.truth.front() else {
            return;
        };
        if truth.tick != d.measured_at {
            return;
        }
        let Reading::Tracked(frame) = &d.value else {
            return;
        };
        self.samples += 1;
        let (mut sum, mut n) = (0.0, 0);
        self.hidden_now = 0;
        for (m, (p, visible)) in frame.markers.iter().zip(&truth.markers) {
            if m.is_some() != *visible {
                self.mismatches += 1;
            }
            match m {
                Some(m) => {
                    let e = (m - p).norm() * 1e3;
                    self.marker_sum_sq_mm2 += e * e;
                    self.marker_n += 1;
                    self.marker_max_mm = self.marker_max_mm.max(e);
                    sum += e * e;
                    n += 1;
                }
                None => self.hidden_now += 1,
            }
        }
        self.last_error_mm = if n > 0 { rms(sum, n) } else { f64::NAN };
        for ((s, pose), tip) in self.tools.iter_mut().zip(&frame.tools).zip(&truth.tips) {
            match pose {
                Some(pose) => {
                    let e = (pose.tip - tip).norm() * 1e3;
                    s.tip_sum_sq_mm2 += e * e;
                    s.tip_n += 1;
                    s.tip_max_mm = s.tip_max_mm.max(e);
                    s.fit_sum_sq_mm2 += (pose.fit_rms_m * 1e3).powi(2);
                }
                None => s.lost += 1,
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let id = &model.sensors[self.sensor.index()].id;
        let or_nan = |n: u64, v: f64| if n > 0 { v } else { f64::NAN };
        out.insert(format!("{id}.samples"), self.samples as f64);
        out.insert(
            format!("{id}.marker_error_rms_mm"),
            or_nan(self.marker_n, rms(self.marker_sum_sq_mm2, self.marker_n)),
        );
        out.insert(
            format!("{id}.marker_error_max_mm"),
            or_nan(self.marker_n, self.marker_max_mm),
        );
        out.insert(
            format!("{id}.visibility_mismatches"),
            self.mismatches as f64,
        );
        out.insert(format!("{id}.occlusions"), self.occlusions as f64);
        out.insert(
            format!("{id}.markers_hidden_at_end"),
            self.hidden_now as f64,
        );
        out.insert(format!("{id}.dropouts"), self.dropouts as f64);
        for (name, s) in self.tool_names(model).iter().zip(&self.tools) {
            out.insert(
                format!("{id}.{name}.tip_error_rms_mm"),
                or_nan(s.tip_n, rms(s.tip_sum_sq_mm2, s.tip_n)),
            );
            out.insert(
                format!("{id}.{name}.tip_error_max_mm"),
                or_nan(s.tip_n, s.tip_max_mm),
            );
            out.insert(
                format!("{id}.{name}.fit_error_rms_mm"),
                or_nan(s.tip_n, rms(s.fit_sum_sq_mm2, s.tip_n)),
            );
            out.insert(format!("{id}.{name}.samples_lost"), s.lost as f64);
            out.insert(
                format!("{id}.{name}.staleness_max_ms"),
                s.staleness_max_ticks as f64 * view.dt_s() * 1e3,
            );
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = &model.sensors[self.sensor.index()].id;
        out.push(format!("metrics/tracking/{id}/marker_error_mm").into());
        out.push(format!("metrics/tracking/{id}/markers_hidden").into());
        for t in self.tool_names(model) {
            out.push(format!("metrics/tool_staleness/{id}/{t}_ms").into());
        }
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.last_error_mm);
        out.push(self.hidden_now as f64);
        for s in &self.tools {
            out.push(s.staleness_now_ticks * view.dt_s() * 1e3);
        }
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[
            (
                "Tracked marker error (mm), hidden markers",
                "metrics/tracking",
            ),
            ("Tool staleness (ms)", "metrics/tool_staleness"),
        ]
    }
}
