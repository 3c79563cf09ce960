//! `kind = "carm_focal"`: the C-arm's focal length calibrated in the room (book Ex. 5.9;
//! spec registration.md §2.6). A phantom with metal spheres at known places in its tracked
//! frame lies in the beam; the camera tracks it and the C-arm's marker. For each C-arm shot
//! exposed in the stage's window, the phantom's pose relative to the marker (the mean of the
//! readings around the exposure) and the marker's calibration put the sphere centres in the
//! detector frame; their images are found near where the nominal focal length projects them
//! (the image first corrected by its calibration disk, when it has one), and
//! `f (ũ − X) = ũ Z`, `f (ṽ − Y) = ṽ Z` is solved by least squares, then once more with the
//! spheres looked for where f̂ projects them. The answer is the mean f̂ over the shots.
//! Inputs: the imager's and the tracker's readings only.

use nalgebra::{Point3, Vector2, Vector3};

use crate::clock::Tick;
use crate::control::{Inbox, TaskTime};
use crate::events::RunEvent;
use crate::ids::{SensorId, StageId};
use crate::registration::carm_calibration::focal_length;
use crate::sensors::Reading;

pub use super::state::CarmFocalState;

/// Tracker readings remembered, to average those around an exposure.
const HISTORY: usize = 64;
/// Half the side of the square a sphere's image is looked for in (px).
const SEARCH_PX: i64 = 10;
/// The least contrast of a sphere's image over its square's border (attenuation).
const MIN_CONTRAST: f64 = 0.05;

/// Parameters of a C-arm focal-length calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmFocalStage {
    /// The C-arm imager.
    pub imager: SensorId,
    /// The tracker that sees the phantom and the C-arm's marker.
    pub tracker: SensorId,
    /// The phantom and the C-arm's marker: their indices among the tracker's tools.
    pub phantom: usize,
    /// See `phantom`.
    pub carm_marker: usize,
    /// The sphere centres in the phantom's tool frame (mm).
    pub spheres_mm: Vec<Point3<f64>>,
    /// The detector and its calibration.
    pub detector: crate::sensors::carm::CArmDetector,
    /// Exposures in this window are used (measurement ticks).
    pub from_tick: Tick,
    /// See `from_tick`.
    pub to_tick: Tick,
    /// The tick by which it solves on the shots it has.
    pub solve_by_tick: Tick,
    /// How far from an exposure the tracker readings averaged may be (ticks).
    pub max_skew_ticks: Tick,
}

impl CarmFocalStage {
    /// One update at `now`.
    pub fn update(
        &self,
        id: StageId,
        st: &mut CarmFocalState,
        inbox: &Inbox<'_>,
        now: TaskTime,
        events: &mut Vec<RunEvent>,
    ) {
        if st.outcome.is_some() {
            return;
        }
        if let Some(r) = inbox.reading(self.tracker)
            && st.last_tracked_at != Some(r.measured_at)
        {
            st.last_tracked_at = Some(r.measured_at);
            if let Reading::Tracked(frame) = &r.value {
                let pose = |k: usize| {
                    frame
                        .tools
                        .get(k)
                        .and_then(Option::as_ref)
                        .map(|t| t.tracker_from_tool)
                };
                if let (Some(phantom), Some(marker)) = (pose(self.phantom), pose(self.carm_marker))
                {
                    if st.seen.len() == HISTORY {
                        st.seen.pop_front();
                    }
                    st.seen
                        .push_back((r.measured_at, marker.inverse() * phantom));
                }
            }
        }
        if let Some(r) = inbox.reading(self.imager)
            && st.last_shot_at != Some(r.measured_at)
            && (self.from_tick..=self.to_tick).contains(&r.measured_at)
            && let Reading::Xray(shot) = &r.value
        {
            st.last_shot_at = Some(r.measured_at);
            match self.shot_focal(st, &shot.images, r.measured_at) {
                Some((f, residual_px)) => {
                    st.focal_mm.push(f);
                    st.residual_px.push(residual_px);
                }
                None => st.missed += 1,
            }
        }
        let window_done = inbox
            .reading(self.imager)
            .is_some_and(|r| r.measured_at >= self.to_tick);
        if !(window_done || now.tick >= self.solve_by_tick) {
            return;
        }
        st.solved_at = Some(now.tick);
        if st.focal_mm.is_empty() {
            let why = "no shot in its window showed every sphere of the phantom with both the phantom and the C-arm's marker tracked".to_string();
            events.push(RunEvent::CalibrationFailed {
                calibration: id,
                why: why.clone(),
            });
            st.outcome = Some(Err(why));
            return;
        }
        let f = st.focal_mm.iter().sum::<f64>() / st.focal_mm.len() as f64;
        events.push(RunEvent::FocalCalibrated {
            calibration: id,
            shots: st.focal_mm.len(),
            focal_mm: f,
            residual_px: st.residual_px.iter().copied().fold(0.0, f64::max),
        });
        st.outcome = Some(Ok(f));
    }

    /// One shot's f̂ and its RMS reprojection residual (px), or None when the phantom was
    /// not tracked near the exposure or a sphere's image was not found.
    fn shot_focal(
        &self,
        st: &CarmFocalState,
        images: &[crate::sensors::xray_image::XrayImage],
        exposure: Tick,
    ) -> Option<(f64, f64)> {
        let [image] = images else {
            return None;
        };
        let marker_from_phantom =
            crate::math::mean_pose_around(st.seen.iter().copied(), exposure, self.max_skew_ticks)?;
        let mut image = image.clone();
        crate::sensors::carm::undistort(&mut image);
        let detector_from_phantom = self.detector.marker_from_detector_mm.inverse()
            * crate::math::isometry_mm(&marker_from_phantom);
        // The centres in S0 with z toward the source (the spec's convention for eq. §2.6).
        let centres: Vec<Vector3<f64>> = self
            .spheres_mm
            .iter()
            .map(|s| {
                let p = detector_from_phantom * s;
                Vector3::new(p.x, p.y, -p.z)
            })
            .collect();
        let principal = [
            self.detector.size_px[0] as f64 / 2.0,
            self.detector.size_px[1] as f64 / 2.0,
        ];
        let pitch = self.detector.pitch_mm;
        let mut f = self.detector.nominal_focal_mm;
        let mut residual = f64::NAN;
        for _ in 0..2 {
            let mut found = Vec::with_capacity(centres.len());
            for c in &centres {
                if !(f - c.z > 0.0) {
                    return None;
                }
                let predicted = c.xy() * (f / (f - c.z));
                let px = Vector2::new(
                    principal[0] + predicted.x / pitch,
                    principal[1] + predicted.y / pitch,
                );
                let at = sphere_image(&image.attenuation, px)?;
                found.push(Vector2::new(
                    (at.x - principal[0]) * pitch,
                    (at.y - principal[1]) * pitch,
                ));
            }
            f = focal_length(&centres, &found)?;
            let sq: f64 = centres
                .iter()
                .zip(&found)
                .map(|(c, m)| (c.xy() * (f / (f - c.z)) - m).norm_squared() / (pitch * pitch))
                .sum();
            residual = (sq / centres.len() as f64).sqrt();
        }
        (f.is_finite() && f > 0.0).then_some((f, residual))
    }
}

/// The centroid (px) of a sphere's image near `px`: in the square of ±[`SEARCH_PX`] about
/// it, the pixels above half-way between the square's border median and its peak, weighted
/// by how far above. None when the square leaves the image or holds no peak of at least
/// [`MIN_CONTRAST`].
fn sphere_image(img: &crate::imaging::image::Image, px: Vector2<f64>) -> Option<Vector2<f64>> {
    let (cx, cy) = (px.x.round() as i64, px.y.round() as i64);
    let (w, h) = (img.width as i64, img.height as i64);
    if !(px.x.is_finite() && px.y.is_finite())
        || cx - SEARCH_PX < 0
        || cy - SEARCH_PX < 0
        || cx + SEARCH_PX >= w
        || cy + SEARCH_PX >= h
    {
        return None;
    }
    let at = |x: i64, y: i64| img.data[(y * w + x) as usize] as f64;
    let mut border = Vec::new();
    let mut peak = f64::NEG_INFINITY;
    for y in cy - SEARCH_PX..=cy + SEARCH_PX {
        for x in cx - SEARCH_PX..=cx + SEARCH_PX {
            let v = at(x, y);
            peak = peak.max(v);
            if (x - cx).abs() == SEARCH_PX || (y - cy).abs() == SEARCH_PX {
                border.push(v);
            }
        }
    }
    border.sort_by(f64::total_cmp);
    let background = border[border.len() / 2];
    if !(peak - background >= MIN_CONTRAST) {
        return None;
    }
    let cut = (background + peak) / 2.0;
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for y in cy - SEARCH_PX..=cy + SEARCH_PX {
        for x in cx - SEARCH_PX..=cx + SEARCH_PX {
            let v = at(x, y) - cut;
            if v > 0.0 {
                sx += v * x as f64;
                sy += v * y as f64;
                sw += v;
            }
        }
    }
    (sw > 0.0).then(|| Vector2::new(sx / sw, sy / sw))
}
