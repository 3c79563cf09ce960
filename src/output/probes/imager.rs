//! An x-ray imager: exposures (the imaging dose, counted), and how well each acquisition
//! localised the fiducials against their true positions at the exposure.

use crate::engine::WorldView;
use crate::ids::SensorId;
use crate::model::Model;
use crate::sensors::{Reading, SensorKind};

use super::{MetricMap, Probe, SeriesSpec, rms};

/// Measures one imager.
#[derive(Clone, Debug)]
pub struct ImagerProbe {
    sensor: SensorId,
    last_measured_at: Option<u64>,
    exposures: u64,
    sum_sq_mm2: f64,
    n: u64,
    max_mm: f64,
    missed: u64,
    last_rms_mm: f64,
}

impl ImagerProbe {
    /// For sensor `sensor` (an x-ray imager).
    pub fn new(sensor: SensorId) -> Self {
        Self {
            sensor,
            last_measured_at: None,
            exposures: 0,
            sum_sq_mm2: 0.0,
            n: 0,
            max_mm: 0.0,
            missed: 0,
            last_rms_mm: f64::NAN,
        }
    }
}

impl Probe for ImagerProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.sensors[self.sensor.index()].id;
        for m in [
            "exposures",
            "fiducial_error_rms_mm",
            "fiducial_error_max_mm",
            "fiducials_missed",
        ] {
            out.push(format!("{id}.{m}"));
        }
    }

    fn observe(&mut self, view: &WorldView<'_>) {
        let model = view.model();
        let id = self.sensor;
        self.exposures += view
            .events()
            .iter()
            .filter(
                |e| matches!(e, crate::events::RunEvent::XrayTaken { sensor, .. } if *sensor == id),
            )
            .count() as u64;
        let (Some(d), Some(p), SensorKind::Xray(x)) = (
            view.delivered(id),
            &model.patient,
            &model.sensors[id.index()].kind,
        ) else {
            return;
        };
        if self.last_measured_at == Some(d.measured_at) {
            return;
        }
        self.last_measured_at = Some(d.measured_at);
        let Reading::Xray(shot) = &d.value else {
            return;
        };
        let t = d.measured_at as f64 * view.dt_s();
        let (mut sum, mut k) = (0.0, 0);
        for (&i, f) in x.fiducials.iter().zip(&shot.fiducials) {
            match f {
                Some(f) => {
                    let e = (f - p.world_point(i, t)).norm() * 1e3;
                    self.sum_sq_mm2 += e * e;
                    self.n += 1;
                    self.max_mm = self.max_mm.max(e);
                    sum += e * e;
                    k += 1;
                }
                None => self.missed += 1,
            }
        }
        self.last_rms_mm = rms(sum, k);
    }

    fn finish(&self, view: &WorldView<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().sensors[self.sensor.index()].id;
        out.insert(format!("{id}.exposures"), self.exposures as f64);
        out.insert(
            format!("{id}.fiducial_error_rms_mm"),
            if self.n > 0 {
                rms(self.sum_sq_mm2, self.n)
            } else {
                f64::NAN
            },
        );
        out.insert(
            format!("{id}.fiducial_error_max_mm"),
            if self.n > 0 { self.max_mm } else { f64::NAN },
        );
        out.insert(format!("{id}.fiducials_missed"), self.missed as f64);
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = &model.sensors[self.sensor.index()].id;
        out.push(format!("metrics/imaging/{id}/fiducial_error_mm").into());
    }

    fn sample(&self, _view: &WorldView<'_>, out: &mut Vec<f64>) {
        out.push(self.last_rms_mm);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("X-ray fiducial error (mm)", "metrics/imaging")]
    }
}
