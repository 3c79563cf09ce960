//! A magnetic tracker's accuracy against the truth at the time each sample measured: each
//! tool's tip error over the run, and apart where the coil was near a metal body (within
//! twice its reach, where the bias is at least an eighth of its strength) and far from
//! every one (beyond five reaches, where it is below 1/125): the RMS error and the bias
//! (the norm of the mean error vector, which the noise averages out of), so that a scene
//! can expect the error to grow towards the metal (spec registration §10.3); samples lost
//! (outside the working volume, or dropped: never occluded).

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::clock::{ScheduleCursor, Tick};
use crate::engine::Observation;
use crate::ids::SensorId;
use crate::model::Model;
use crate::sensors::magnetic::MagneticTracker;
use crate::sensors::{Reading, SensorKind};

use super::{MetricMap, Probe, SeriesSpec, rms};

/// Near a metal: within this many reaches of its centre.
const NEAR_REACHES: f64 = 2.0;
/// Far from every metal: beyond this many reaches.
const FAR_REACHES: f64 = 5.0;

/// The truth at one sampling tick, per tool: the tip in the generator frame, and its
/// distance from the nearest metal in that metal's reaches (infinite without metal).
#[derive(Clone, Debug)]
struct Truth {
    tick: Tick,
    tips: Vec<(Point3<f64>, f64)>,
}

/// Sums of one band of errors: of their squares, for the RMS, and of the error vectors,
/// for the bias (the mean error vector, which the noise averages out of).
#[derive(Clone, Copy, Debug, Default)]
struct Band {
    sum_sq_mm2: f64,
    sum_mm: nalgebra::Vector3<f64>,
    n: u64,
}

impl Band {
    fn add(&mut self, e_mm: nalgebra::Vector3<f64>) {
        self.sum_sq_mm2 += e_mm.norm_squared();
        self.sum_mm += e_mm;
        self.n += 1;
    }

    fn bias_or_nan(&self) -> f64 {
        if self.n > 0 {
            (self.sum_mm / self.n as f64).norm()
        } else {
            f64::NAN
        }
    }

    fn rms_or_nan(&self) -> f64 {
        if self.n > 0 {
            rms(self.sum_sq_mm2, self.n)
        } else {
            f64::NAN
        }
    }
}

/// Per-tool reductions.
#[derive(Clone, Debug, Default)]
struct ToolStats {
    all: Band,
    near: Band,
    far: Band,
    max_mm: f64,
    lost: u64,
    last_error_mm: f64,
    last_reaches: f64,
}

/// Measures one magnetic tracker.
#[derive(Clone, Debug)]
pub struct MagneticProbe {
    sensor: SensorId,
    cursor: ScheduleCursor,
    truth: VecDeque<Truth>,
    last_measured_at: Option<Tick>,
    samples: u64,
    tools: Vec<ToolStats>,
}

impl MagneticProbe {
    /// For sensor `sensor` (a magnetic tracker).
    pub fn new(model: &Model, sensor: SensorId) -> Self {
        let tools = Self::of(model, sensor).map_or(0, |m| m.tools.len());
        Self {
            sensor,
            cursor: ScheduleCursor::default(),
            truth: VecDeque::new(),
            last_measured_at: None,
            samples: 0,
            tools: vec![
                ToolStats {
                    last_error_mm: f64::NAN,
                    last_reaches: f64::NAN,
                    ..ToolStats::default()
                };
                tools
            ],
        }
    }

    fn of(model: &Model, sensor: SensorId) -> Option<&MagneticTracker> {
        match &model.sensors[sensor.index()].kind {
            SensorKind::Magnetic(m) => Some(m),
            _ => None,
        }
    }

    fn tool_names(&self, model: &Model) -> Vec<String> {
        Self::of(model, self.sensor)
            .map(|m| {
                m.tools
                    .iter()
                    .map(|t| model.tools[t.index()].id.clone())
                    .collect()
            })
            .unwrap_or_default()
    }
}

const TOOL_METRICS: [&str; 7] = [
    "tip_error_rms_mm",
    "tip_error_max_mm",
    "tip_error_near_metal_rms_mm",
    "tip_error_far_from_metal_rms_mm",
    "tip_bias_near_metal_mm",
    "tip_bias_far_from_metal_mm",
    "samples_lost",
];

impl Probe for MagneticProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.sensors[self.sensor.index()].id;
        out.push(format!("{id}.samples"));
        for t in self.tool_names(model) {
            for m in TOOL_METRICS {
                out.push(format!("{id}.{t}.{m}"));
            }
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let Some(tracker) = Self::of(model, self.sensor) else {
            return;
        };
        let sm = &model.sensors[self.sensor.index()];
        let generator_from_world = tracker.world_from_generator.inverse();
        if self.cursor.due(&sm.schedule, view.tick()) {
            let room = view.room();
            let mut metals = Vec::new();
            tracker.metals_now(&room, &mut metals);
            let tips = tracker
                .tools
                .iter()
                .map(|&t| {
                    let (world_from_tool, _) = view.tool_pose(t);
                    let tip = generator_from_world
                        * (world_from_tool * model.tools[t.index()].tip_in_tool);
                    let coil =
                        generator_from_world * Point3::from(world_from_tool.translation.vector);
                    let reaches = metals
                        .iter()
                        .map(|m| (coil - m.position).norm() / m.reach)
                        .fold(f64::INFINITY, f64::min);
                    (tip, reaches)
                })
                .collect();
            self.truth.push_back(Truth {
                tick: view.tick(),
                tips,
            });
        }
        let Some(d) = view.delivered(self.sensor) else {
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
        for ((s, pose), (tip, reaches)) in self.tools.iter_mut().zip(&frame.tools).zip(&truth.tips)
        {
            s.last_reaches = *reaches;
            match pose {
                Some(pose) => {
                    let v = (pose.tip - tip) * 1e3;
                    let e = v.norm();
                    s.all.add(v);
                    if *reaches <= NEAR_REACHES {
                        s.near.add(v);
                    } else if *reaches >= FAR_REACHES {
                        s.far.add(v);
                    }
                    s.max_mm = s.max_mm.max(e);
                    s.last_error_mm = e;
                }
                None => {
                    s.lost += 1;
                    s.last_error_mm = f64::NAN;
                }
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let id = &model.sensors[self.sensor.index()].id;
        out.insert(format!("{id}.samples"), self.samples as f64);
        for (name, s) in self.tool_names(model).iter().zip(&self.tools) {
            let values = [
                s.all.rms_or_nan(),
                if s.all.n > 0 { s.max_mm } else { f64::NAN },
                s.near.rms_or_nan(),
                s.far.rms_or_nan(),
                s.near.bias_or_nan(),
                s.far.bias_or_nan(),
                s.lost as f64,
            ];
            for (m, v) in TOOL_METRICS.iter().zip(values) {
                out.insert(format!("{id}.{name}.{m}"), v);
            }
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = &model.sensors[self.sensor.index()].id;
        for t in self.tool_names(model) {
            out.push(format!("metrics/magnetic/{id}/{t}_tip_error_mm").into());
            out.push(format!("metrics/metal_distance/{id}/{t}_reaches").into());
        }
    }

    fn sample(&self, _view: &Observation<'_>, out: &mut Vec<f64>) {
        for s in &self.tools {
            out.push(s.last_error_mm);
            out.push(if s.last_reaches.is_finite() {
                s.last_reaches
            } else {
                f64::NAN
            });
        }
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[
            ("Magnetic tip error (mm)", "metrics/magnetic"),
            (
                "Distance to the nearest metal (its reaches)",
                "metrics/metal_distance",
            ),
        ]
    }
}
