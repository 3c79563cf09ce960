//! The optical tracking camera (spec registration.md §10.2; book App. A "Infrared Tracking",
//! §1.1.2 accuracy "within 0.1 mm"): a stereo pair with a frustum working volume. Each marker
//! is seen when it is inside the volume, faces the camera (flat skin markers), and both
//! cameras have a clear line of sight to it (ray casts through the rapier world, so robot
//! links, instruments and the patient hide markers). Seen markers are reported in the
//! camera's base frame with camera-frame noise; a tool is located by Kabsch from its seen
//! markers and reported only with at least 3.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::clock::Tick;
use crate::ids::ToolId;
use crate::registration::kabsch;
use crate::registration::tracking::{CameraNoise, StereoRig, WorkingVolume, faces};
use crate::room::view::RoomView;
use crate::sim::Entity;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::tracked::{ToolPose, TrackerFrame};
use super::{Reading, Sample, Sensor, SensorRngs};

/// An optical tracker's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct OpticalTracker {
    /// The camera's base frame in the room (z along the boresight, x along the baseline).
    pub world_from_camera: Isometry3<f64>,
    /// The two camera centres in the base frame (m).
    pub eyes: [Point3<f64>; 2],
    /// Where it sees (m).
    pub volume: WorkingVolume,
    /// How a seen marker's position is measured.
    pub noise: MarkerNoise,
    /// Flat markers are seen up to this angle from their normal (rad).
    pub facing_max_rad: f64,
    /// Watched patient markers: structure indices of the patient.
    pub markers: Vec<usize>,
    /// Tracked tools.
    pub tools: Vec<ToolId>,
}

/// How the tracker measures a seen marker (spec registration §10.2 gives both).
#[derive(Clone, Debug, PartialEq)]
pub enum MarkerNoise {
    /// 3-D noise diag(σ_lat², σ_lat², σ_depth²) in the camera frame (m).
    CameraFrame(CameraNoise),
    /// The marker projected into both cameras of the rig (m, px), 2-D noise of σ_px added
    /// to each pixel, and the point triangulated by the midpoint method; a marker off
    /// either image is not seen.
    Pixel {
        /// The stereo pair in the camera's base frame.
        rig: StereoRig,
        /// Pixel noise σ.
        sigma_px: f64,
    },
}

impl MarkerNoise {
    /// The measured position (camera frame) of a marker truly at `p`, if the model can
    /// measure it. Always the same number of draws per marker (3, or 4 for pixels), seen or
    /// not, so visibility never shifts the stream.
    pub fn measure(&self, p: &Point3<f64>, rng: &mut ChaCha8Rng) -> Option<Point3<f64>> {
        match self {
            MarkerNoise::CameraFrame(n) => Some(p + n.draw(rng)),
            MarkerNoise::Pixel { rig, sigma_px } => {
                let mut z = [0.0f64; 4];
                for v in &mut z {
                    *v = StandardNormal.sample(rng);
                }
                let mut px = rig.project(p)?;
                px[0][0] += sigma_px * z[0];
                px[0][1] += sigma_px * z[1];
                px[1][0] += sigma_px * z[2];
                px[1][1] += sigma_px * z[3];
                rig.triangulate(px).ok()
            }
        }
    }
}

/// Sight lines stop this short of the marker centre (m): a marker sits on its carrier's
/// surface, so the last millimetre would graze it.
const MARKER_STANDOFF_M: f64 = 1e-3;

impl OpticalTracker {
    /// Whether the marker at `p` (world), carried by `carrier` and with `normal` (world,
    /// flat markers) is seen by both cameras; `blocker` receives what hid it.
    pub fn sees(
        &self,
        view: &RoomView<'_>,
        p: &Point3<f64>,
        normal: Option<&Vector3<f64>>,
        carrier: Option<Entity>,
    ) -> bool {
        let in_camera = self.world_from_camera.inverse_transform_point(p);
        if !self.volume.contains(&in_camera) {
            return false;
        }
        for eye in &self.eyes {
            let eye_w = self.world_from_camera * eye;
            if let Some(n) = normal
                && !faces(n, p, &eye_w, self.facing_max_rad)
            {
                return false;
            }
            let d = p - eye_w;
            let len = d.norm();
            if !(len > MARKER_STANDOFF_M) {
                return false;
            }
            let end = eye_w + d * ((len - MARKER_STANDOFF_M) / len);
            if view.world().cast_segment(&eye_w, &end, carrier).is_some() {
                return false;
            }
        }
        true
    }

    /// The sight lines of a marker: one segment per camera, with whether it is clear.
    pub fn sight_lines(
        &self,
        view: &RoomView<'_>,
        p: &Point3<f64>,
        carrier: Option<Entity>,
    ) -> [(Point3<f64>, bool); 2] {
        self.eyes.map(|eye| {
            let eye_w = self.world_from_camera * eye;
            let d = p - eye_w;
            let len = d.norm();
            let end = eye_w + d * ((len - MARKER_STANDOFF_M).max(0.0) / len.max(1e-12));
            (
                eye_w,
                view.world().cast_segment(&eye_w, &end, carrier).is_none(),
            )
        })
    }
}

/// A watched marker at one tick: its true position (world), its normal if it is flat, and
/// the entity it sits on (which its sight lines ignore).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Watched {
    /// Position (world, m).
    pub position: Point3<f64>,
    /// Normal (world) of a flat marker.
    pub normal: Option<Vector3<f64>>,
    /// What carries it.
    pub carrier: Option<Entity>,
}

/// The watched patient markers at the view's tick.
pub fn patient_markers(t: &OpticalTracker, view: &RoomView<'_>) -> Vec<Watched> {
    let Some(patient) = view.patient() else {
        return Vec::new();
    };
    let skin = patient.skin_body().map(Entity::Body);
    // Skin markers are flat, facing out of the chest (the patient's AP axis).
    let normal = patient.world_from_patient.rotation * Vector3::z();
    t.markers
        .iter()
        .map(|&i| Watched {
            position: patient.world_point(i, view.t_s()),
            normal: Some(normal),
            carrier: skin,
        })
        .collect()
}

impl Sensor for OpticalTracker {
    fn capabilities(&self) -> super::Capabilities {
        super::Capabilities {
            tracks: true,
            ..Default::default()
        }
    }

    fn watched_markers(&self) -> &[usize] {
        &self.markers
    }

    fn watched_tools(&self) -> &[ToolId] {
        &self.tools
    }

    fn world_from_tracker(&self) -> Option<Isometry3<f64>> {
        Some(self.world_from_camera)
    }

    /// Markers and tools lost or found since the last sample.
    fn report(
        &self,
        id: crate::ids::SensorId,
        reading: &Reading,
        seen: &mut Vec<bool>,
        events: &mut Vec<crate::events::RunEvent>,
    ) {
        if let Reading::Tracked(f) = reading {
            super::report_visibility(
                id,
                f.markers.iter().map(Option::is_some),
                f.tools.iter().map(Option::is_some),
                seen,
                events,
            );
        }
    }

    fn tool_count(&self, reading: &Reading) -> usize {
        match reading {
            Reading::Tracked(f) => f.tools.len(),
            _ => 0,
        }
    }

    fn tool_measured(&self, reading: &Reading, k: usize) -> bool {
        matches!(reading, Reading::Tracked(f) if f.tools.get(k).is_some_and(Option::is_some))
    }

    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        rngs: &mut SensorRngs,
        spare: Option<Reading>,
    ) -> Sample<Reading> {
        let mut frame = match spare {
            Some(Reading::Tracked(f)) => f,
            _ => TrackerFrame::default(),
        };
        frame.markers.clear();
        frame.tools.clear();
        let camera_from_world = self.world_from_camera.inverse();
        for Watched {
            position: p,
            normal,
            carrier,
        } in patient_markers(self, view)
        {
            // Three draws per marker whether or not it is seen, so visibility never shifts
            // the noise stream.
            let m = self
                .noise
                .measure(&(camera_from_world * p), &mut rngs.noise);
            let seen = self.sees(view, &p, normal.as_ref(), carrier);
            frame.markers.push(m.filter(|_| seen));
        }
        let mut measured = Vec::new();
        let mut model_points = Vec::new();
        for &tool in &self.tools {
            let (world_from_tool, carrier) = view.tool_pose(tool);
            let tm = &view.tools()[tool.index()];
            measured.clear();
            model_points.clear();
            for m in &tm.markers_in_tool {
                let p = world_from_tool * m;
                let measurement = self
                    .noise
                    .measure(&(camera_from_world * p), &mut rngs.noise);
                if let Some(q) = measurement
                    && self.sees(view, &p, None, Some(carrier))
                {
                    measured.push(q);
                    model_points.push(*m);
                }
            }
            let pose = if measured.len() >= 3 {
                kabsch(&measured, &model_points).ok().map(|reg| {
                    let tracker_from_tool = reg.isometry();
                    ToolPose {
                        tip: tracker_from_tool * tm.tip_in_tool,
                        tracker_from_tool,
                        fit_rms_m: reg.fre,
                        markers_used: measured.len(),
                    }
                })
            } else {
                None
            };
            frame.tools.push(pose);
        }
        Sample::Ok(Reading::Tracked(frame))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_surrogate_mean_needs_every_marker() {
        let f = TrackerFrame {
            markers: vec![
                Some(Point3::new(1.0, 0.0, 0.0)),
                Some(Point3::new(3.0, 2.0, 0.0)),
                None,
            ],
            tools: Vec::new(),
        };
        assert_eq!(f.mean_of(&[0, 1]), Some(Point3::new(2.0, 1.0, 0.0)));
        assert_eq!(f.mean_of(&[0, 2]), None);
        assert_eq!(f.mean_of(&[0, 7]), None);
        assert_eq!(f.mean_of(&[]), None);
    }
}
