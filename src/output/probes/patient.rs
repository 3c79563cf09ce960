//! The phantom patient: how far the tumour moves along SI in the room (its rapier body,
//! measured in the patient frame) against the motion model, the breathing signal, and the
//! skin's AP motion.

use nalgebra::Isometry3;

use crate::engine::Observation;
use crate::model::Model;
use crate::sources::patient::{PatientModel, Role};

use super::{MetricMap, Probe, SeriesSpec};

/// Measures the patient's motion.
#[derive(Clone, Debug)]
pub struct PatientProbe {
    target: Option<usize>,
    skin_marker: Option<usize>,
    patient_from_world: Isometry3<f64>,
    si_measured: (f64, f64),
    si_model: (f64, f64),
    si_now_mm: f64,
}

impl PatientProbe {
    /// For `patient`.
    pub fn new(patient: &PatientModel) -> Self {
        Self {
            target: patient
                .of_role(Role::Target)
                .find(|&i| patient.structures[i].body.is_some()),
            skin_marker: patient.of_role(Role::SkinMarker).next(),
            patient_from_world: patient.world_from_patient.inverse(),
            si_measured: (f64::INFINITY, f64::NEG_INFINITY),
            si_model: (f64::INFINITY, f64::NEG_INFINITY),
            si_now_mm: 0.0,
        }
    }
}

fn widen(r: &mut (f64, f64), v: f64) {
    r.0 = r.0.min(v);
    r.1 = r.1.max(v);
}

fn span(r: (f64, f64)) -> f64 {
    if r.1 >= r.0 { r.1 - r.0 } else { f64::NAN }
}

impl Probe for PatientProbe {
    fn names(&self, _model: &Model, out: &mut Vec<String>) {
        for m in [
            "tumour_si_excursion_mm",
            "tumour_si_excursion_model_mm",
            "tumour_si_excursion_error_pct",
        ] {
            out.push(format!("patient.{m}"));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let (Some(p), Some(i)) = (&view.model().patient, self.target) else {
            return;
        };
        let Some(body) = p.structures[i].body else {
            return;
        };
        let rest = p.structures[i].patient_from_rest.translation.vector.y;
        let measured = (self.patient_from_world * view.body_pose(body))
            .translation
            .vector
            .y
            - rest;
        let model = p.patient_from_structure(i, view.t_s()).translation.vector.y - rest;
        widen(&mut self.si_measured, measured * 1e3);
        widen(&mut self.si_model, model * 1e3);
        self.si_now_mm = measured * 1e3;
    }

    fn finish(&self, _view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let (m, e) = (span(self.si_measured), span(self.si_model));
        out.insert("patient.tumour_si_excursion_mm".into(), m);
        out.insert("patient.tumour_si_excursion_model_mm".into(), e);
        out.insert(
            "patient.tumour_si_excursion_error_pct".into(),
            if e > 0.0 {
                100.0 * (m - e).abs() / e
            } else {
                f64::NAN
            },
        );
    }

    fn series(&self, _model: &Model, out: &mut Vec<SeriesSpec>) {
        out.push("metrics/patient/breathing_signal_mm".into());
        out.push("metrics/patient/tumour_si_mm".into());
        out.push("metrics/patient/skin_marker_ap_mm".into());
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        let Some(p) = &view.model().patient else {
            out.extend([f64::NAN; 3]);
            return;
        };
        let t = view.t_s();
        out.push(p.driver.signal_mm(t));
        out.push(self.si_now_mm);
        out.push(self.skin_marker.map_or(f64::NAN, |i| {
            let s = &p.structures[i];
            (p.patient_from_structure(i, t).translation.vector.z
                - s.patient_from_rest.translation.vector.z)
                * 1e3
        }));
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[("Breathing (mm)", "metrics/patient")]
    }
}
