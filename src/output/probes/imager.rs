//! An x-ray imager: exposures (the imaging dose, counted); how well each acquisition
//! localised the fiducials against their true positions at the exposure (stereo imagers);
//! and, for imagers that take pixel images, whether the images show the patient where the
//! room has it: each fiducial's spot, found near its true projection in the image less the
//! image of the anatomy without fiducials (so the tumour's edge or a rib beside a fiducial
//! does not pull its centroid), against that projection (px). An image of the wrong
//! instant, pose or geometry fails it.

use nalgebra::Point3;

use crate::engine::Observation;
use crate::ids::SensorId;
use crate::imaging::analytic::PartsPhantom;
use crate::imaging::attenuation::Tissue;
use crate::imaging::drr::Projection;
use crate::imaging::image::Image;
use crate::model::Model;
use crate::sensors::{Reading, SensorKind};
use crate::sources::patient::Role;
use crate::sources::patient_ct::FIDUCIAL_MM;

use super::{MetricMap, Probe, SeriesSpec, rms};

/// Measures one imager.
#[derive(Clone, Debug)]
pub struct ImagerProbe {
    sensor: SensorId,
    localises: bool,
    takes_images: bool,
    last_measured_at: Option<u64>,
    exposures: u64,
    sum_sq_mm2: f64,
    n: u64,
    max_mm: f64,
    missed: u64,
    last_rms_mm: f64,
    images: u64,
    spots: u64,
    spot_sum_sq_px2: f64,
    spot_max_px: f64,
}

impl ImagerProbe {
    /// For sensor `sensor` (an x-ray imager).
    pub fn new(model: &Model, sensor: SensorId) -> Self {
        let can = model.sensors[sensor.index()].kind.capabilities();
        let (localises, takes_images) = (can.localises, can.images.is_some());
        Self {
            sensor,
            localises,
            takes_images,
            last_measured_at: None,
            exposures: 0,
            sum_sq_mm2: 0.0,
            n: 0,
            max_mm: 0.0,
            missed: 0,
            last_rms_mm: f64::NAN,
            images: 0,
            spots: 0,
            spot_sum_sq_px2: 0.0,
            spot_max_px: 0.0,
        }
    }

    const LOCALISATION: [&'static str; 3] = [
        "fiducial_error_rms_mm",
        "fiducial_error_max_mm",
        "fiducials_missed",
    ];
    const IMAGES: [&'static str; 4] = [
        "images",
        "fiducial_spots",
        "fiducial_spot_error_rms_px",
        "fiducial_spot_error_max_px",
    ];

    fn measure_spots(
        &mut self,
        img: &Image,
        anatomy: &PartsPhantom,
        proj: &Projection,
        fiducials: &[Point3<f64>],
    ) {
        let Ok(background) = anatomy.render(proj) else {
            return;
        };
        let mut img = img.clone();
        for (v, b) in img.data.iter_mut().zip(&background.data) {
            *v -= b;
        }
        let normal = proj.axes[0].cross(&proj.axes[1]);
        // Each fiducial's projection and its spot's radius on the detector (px).
        let seen: Vec<([f64; 2], f64)> = fiducials
            .iter()
            .filter_map(|f| {
                let uv = proj.project(f)?;
                let depth = (f - proj.source_mm).dot(&normal).abs();
                let r = FIDUCIAL_MM * proj.focal_mm() / depth / proj.pitch_mm[0];
                (r.is_finite() && depth > 0.0).then_some((uv, (1.5 * r).max(3.0)))
            })
            .collect();
        for (k, &(uv, radius)) in seen.iter().enumerate() {
            // Spots too close to tell apart are not measured.
            let crowded = seen.iter().enumerate().any(|(j, &(other, _))| {
                j != k && (uv[0] - other[0]).hypot(uv[1] - other[1]) < 3.0 * radius
            });
            if crowded {
                continue;
            }
            if let Some(c) = img.spot_centroid(uv, radius) {
                let e = (c[0] - uv[0]).hypot(c[1] - uv[1]);
                self.spots += 1;
                self.spot_sum_sq_px2 += e * e;
                self.spot_max_px = self.spot_max_px.max(e);
            }
        }
    }
}

impl Probe for ImagerProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.sensors[self.sensor.index()].id;
        out.push(format!("{id}.exposures"));
        if self.localises {
            out.extend(Self::LOCALISATION.iter().map(|m| format!("{id}.{m}")));
        }
        if self.takes_images {
            out.extend(Self::IMAGES.iter().map(|m| format!("{id}.{m}")));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let model = view.model();
        let id = self.sensor;
        self.exposures += view
            .events()
            .iter()
            .filter(
                |e| matches!(e, crate::events::RunEvent::XrayTaken { sensor, .. } if *sensor == id),
            )
            .count() as u64;
        let Some(d) = view.delivered(id) else {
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
        let Some(p) = &model.patient else {
            // Radiopaque bodies only: no fiducials to score.
            self.images += shot.images.len() as u64;
            return;
        };
        if let SensorKind::Xray(x) = &model.sensors[id.index()].kind {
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
        if !shot.images.is_empty() {
            let fiducials_mm: Vec<Point3<f64>> = p
                .of_role(Role::Fiducial)
                .map(|i| Point3::from(p.world_point(i, t).coords * 1e3))
                .collect();
            let mu_water = model.sensors[id.index()]
                .kind
                .capabilities()
                .images
                .map_or(crate::imaging::attenuation::MU_WATER_PER_MM, |i| {
                    i.spec.mu_water_per_mm
                });
            let anatomy: Vec<_> = p
                .ct_parts(t)
                .into_iter()
                .filter(|part| part.tissue != Tissue::Metal)
                .collect();
            let anatomy = PartsPhantom::new(&anatomy, mu_water);
            for image in &shot.images {
                self.images += 1;
                self.measure_spots(
                    &image.attenuation,
                    &anatomy,
                    &image.projection,
                    &fiducials_mm,
                );
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().sensors[self.sensor.index()].id;
        out.insert(format!("{id}.exposures"), self.exposures as f64);
        if self.localises {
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
        if self.takes_images {
            let measured = self.spots > 0;
            out.insert(format!("{id}.images"), self.images as f64);
            out.insert(format!("{id}.fiducial_spots"), self.spots as f64);
            out.insert(
                format!("{id}.fiducial_spot_error_rms_px"),
                if measured {
                    rms(self.spot_sum_sq_px2, self.spots)
                } else {
                    f64::NAN
                },
            );
            out.insert(
                format!("{id}.fiducial_spot_error_max_px"),
                if measured { self.spot_max_px } else { f64::NAN },
            );
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        if self.localises {
            let id = &model.sensors[self.sensor.index()].id;
            out.push(format!("metrics/imaging/{id}/fiducial_error_mm").into());
        }
    }

    fn sample(&self, _view: &Observation<'_>, out: &mut Vec<f64>) {
        if self.localises {
            out.push(self.last_rms_mm);
        }
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        if self.localises {
            &[("X-ray fiducial error (mm)", "metrics/imaging")]
        } else {
            &[]
        }
    }
}
