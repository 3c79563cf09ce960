//! A calibration stage's result against the truth. For a pivot calibration: the error of
//! the solved tip offset against the tool's true tip (tool frame), the solved pivot against
//! where the true tip was during the window (the tracker's or the reference's frame,
//! averaged over the window's ticks), the RMS residual the stage reports (as PLUS does),
//! the poses used and the system's condition.

use nalgebra::{Point3, Vector3};

use crate::engine::Observation;
use crate::ids::StageId;
use crate::model::Model;
use crate::navigation::{StageKind, StageState};

use super::{MetricMap, Probe};

/// Measures one calibration stage.
#[derive(Clone, Debug)]
pub struct CalibrationProbe {
    stage: StageId,
    /// Sum of the true tip positions (calibration frame) over the window's ticks.
    pivot_sum: Vector3<f64>,
    pivot_n: u64,
}

const METRICS: [&str; 6] = [
    "calibrated",
    "poses",
    "tip_error_mm",
    "pivot_error_mm",
    "rms_residual_mm",
    "condition",
];

impl CalibrationProbe {
    /// For stage `stage`.
    pub fn new(stage: StageId) -> Self {
        Self {
            stage,
            pivot_sum: Vector3::zeros(),
            pivot_n: 0,
        }
    }
}

impl Probe for CalibrationProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.stages[self.stage.index()].id;
        out.extend(METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let StageKind::Pivot(p) = &model.stages[self.stage.index()].kind else {
            return;
        };
        if !(p.from_tick..=p.to_tick).contains(&view.tick()) {
            return;
        }
        let sensor = &model.sensors[p.tracker.index()];
        let tools = sensor.kind.watched_tools();
        let (Some(world_from_tracker), Some(&pointer)) =
            (sensor.kind.world_from_tracker(), tools.get(p.tool))
        else {
            return;
        };
        let tip_world = view.tool_pose(pointer).0 * model.tools[pointer.index()].tip_in_tool;
        let frame_from_world = match p.reference.and_then(|r| tools.get(r)) {
            Some(&reference) => view.tool_pose(reference).0.inverse(),
            None => world_from_tracker.inverse(),
        };
        self.pivot_sum += (frame_from_world * tip_world).coords;
        self.pivot_n += 1;
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let stage = &model.stages[self.stage.index()];
        let id = &stage.id;
        let (StageKind::Pivot(p), StageState::Pivot(st)) = (&stage.kind, view.stage(self.stage))
        else {
            return;
        };
        let pointer = model.sensors[p.tracker.index()]
            .kind
            .watched_tools()
            .get(p.tool)
            .map(|t| model.tools[t.index()].tip_in_tool);
        let solved = st.outcome.as_ref().and_then(|o| o.as_ref().ok());
        let true_pivot =
            (self.pivot_n > 0).then(|| Point3::from(self.pivot_sum / self.pivot_n as f64));
        let values = [
            f64::from(u8::from(solved.is_some())),
            st.poses.len() as f64,
            match (solved, pointer) {
                (Some(s), Some(tip)) => (s.tip_in_tool - tip).norm() * 1e3,
                _ => f64::NAN,
            },
            match (solved, true_pivot) {
                (Some(s), Some(c)) => (s.pivot_in_world - c).norm() * 1e3,
                _ => f64::NAN,
            },
            solved.map_or(f64::NAN, |s| s.rms * 1e3),
            solved.map_or(f64::NAN, |s| s.condition),
        ];
        for (m, v) in METRICS.iter().zip(values) {
            out.insert(format!("{id}.{m}"), v);
        }
    }
}

/// A digitiser's points: landmarks digitised and missed, surface points, readings that
/// lacked the pointer or the reference.
#[derive(Clone, Debug)]
pub struct DigitiseProbe {
    stage: StageId,
}

const DIGITISE_METRICS: [&str; 4] = [
    "landmarks_digitised",
    "landmarks_missed",
    "surface_points",
    "readings_missed",
];

impl DigitiseProbe {
    /// For stage `stage`.
    pub fn new(stage: StageId) -> Self {
        Self { stage }
    }
}

impl Probe for DigitiseProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.stages[self.stage.index()].id;
        out.extend(DIGITISE_METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, _view: &Observation<'_>) {}

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().stages[self.stage.index()].id;
        let Some(d) = view.stage(self.stage).digitised() else {
            return;
        };
        let values = [
            d.landmarks_done().count() as f64,
            f64::from(d.failed_landmarks),
            d.surface.len() as f64,
            d.missed as f64,
        ];
        for (m, v) in DIGITISE_METRICS.iter().zip(values) {
            out.insert(format!("{id}.{m}"), v);
        }
    }
}

/// A hand-eye calibration against the truth: `X = flange_from_plate` against the plate's
/// pose on the flange, `Y = base_from_tracker` against where the scene puts the tracker
/// relative to the arm's base; for the spec's direct solution and the book's.
#[derive(Clone, Debug)]
pub struct HandEyeProbe {
    stage: StageId,
}

const HANDEYE_METRICS: [&str; 11] = [
    "calibrated",
    "poses",
    "x_rotation_error_deg",
    "x_translation_error_mm",
    "y_rotation_error_deg",
    "y_translation_error_mm",
    "book_x_rotation_error_deg",
    "book_x_translation_error_mm",
    "book_y_rotation_error_deg",
    "book_y_translation_error_mm",
    "book_over_direct",
];

impl HandEyeProbe {
    /// For stage `stage`.
    pub fn new(stage: StageId) -> Self {
        Self { stage }
    }
}

impl Probe for HandEyeProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.stages[self.stage.index()].id;
        out.extend(HANDEYE_METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, _view: &Observation<'_>) {}

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let stage = &model.stages[self.stage.index()];
        let (StageKind::HandEye(h), StageState::HandEye(st)) =
            (&stage.kind, view.stage(self.stage))
        else {
            return;
        };
        let sensor = &model.sensors[h.tracker.index()].kind;
        let robot = &model.robots[h.robot.index()];
        let x_true = sensor
            .watched_tools()
            .get(h.plate)
            .map(|t| model.tools[t.index()].carrier_from_tool);
        let y_true = sensor
            .world_from_tracker()
            .map(|w| robot.world_from_base.inverse() * w);
        let errors = |found: Option<&(nalgebra::Isometry3<f64>, nalgebra::Isometry3<f64>)>| {
            let e = |a: &nalgebra::Isometry3<f64>, b: Option<nalgebra::Isometry3<f64>>| match b {
                Some(b) => (
                    a.rotation.angle_to(&b.rotation).to_degrees(),
                    (a.translation.vector - b.translation.vector).norm() * 1e3,
                ),
                None => (f64::NAN, f64::NAN),
            };
            match found {
                Some((x, y)) => {
                    let (xr, xt) = e(x, x_true);
                    let (yr, yt) = e(y, y_true);
                    [xr, xt, yr, yt]
                }
                None => [f64::NAN; 4],
            }
        };
        let direct = errors(st.robust.as_ref());
        let book = errors(st.book.as_ref());
        let mut values = vec![
            f64::from(u8::from(st.robust.is_some())),
            st.base_from_flange.len() as f64,
        ];
        values.extend(direct);
        values.extend(book);
        // The book's error over the direct one: the larger of the two translations' ratios.
        values.push((book[1] / direct[1]).max(book[3] / direct[3]));
        let id = &stage.id;
        for (m, v) in HANDEYE_METRICS.iter().zip(values) {
            out.insert(format!("{id}.{m}"), v);
        }
    }
}

/// A C-arm focal-length calibration against the truth: f̂ against the imager's true
/// source–detector distance, beside the nominal one's error.
#[derive(Clone, Debug)]
pub struct CarmFocalProbe {
    stage: StageId,
}

const CARM_FOCAL_METRICS: [&str; 6] = [
    "calibrated",
    "shots",
    "focal_mm",
    "focal_error_mm",
    "nominal_error_mm",
    "residual_max_px",
];

impl CarmFocalProbe {
    /// For stage `stage`.
    pub fn new(stage: StageId) -> Self {
        Self { stage }
    }
}

impl Probe for CarmFocalProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.stages[self.stage.index()].id;
        out.extend(CARM_FOCAL_METRICS.iter().map(|m| format!("{id}.{m}")));
    }

    fn observe(&mut self, _view: &Observation<'_>) {}

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let model = view.model();
        let stage = &model.stages[self.stage.index()];
        let (StageKind::CarmFocal(f), StageState::CarmFocal(st)) =
            (&stage.kind, view.stage(self.stage))
        else {
            return;
        };
        let truth_mm = match &model.sensors[f.imager.index()].kind {
            crate::sensors::SensorKind::CArm(c) => c.sid_m * 1e3,
            _ => f64::NAN,
        };
        let found = st.outcome.as_ref().and_then(|o| o.as_ref().ok()).copied();
        let values = [
            f64::from(u8::from(found.is_some())),
            st.focal_mm.len() as f64,
            found.unwrap_or(f64::NAN),
            found.map_or(f64::NAN, |v| (v - truth_mm).abs()),
            (f.detector.nominal_focal_mm - truth_mm).abs(),
            st.residual_px.iter().copied().fold(f64::NAN, f64::max),
        ];
        let id = &stage.id;
        for (m, v) in CARM_FOCAL_METRICS.iter().zip(values) {
            out.insert(format!("{id}.{m}"), v);
        }
    }
}
