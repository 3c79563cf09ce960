//! What a tracker delivers (spec registration §10.2 "Tool pose", §10.3): the tools it
//! located and the patient markers it saw, in its base frame. Shared by the optical camera
//! and the magnetic tracker, so that what reads a tracker does not depend on its kind.

use nalgebra::{Isometry3, Point3, Vector3};

/// A tool located in one sample.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolPose {
    /// `tracker_from_tool`: the tool in the tracker's base frame (the camera's, or the field
    /// generator's).
    pub tracker_from_tool: Isometry3<f64>,
    /// The tip in the tracker's base frame (m).
    pub tip: Point3<f64>,
    /// RMS marker fit error (m).
    pub fit_rms_m: f64,
    /// Markers used (0 for a magnetic sensor coil).
    pub markers_used: usize,
}

/// One sample of a tracker, in its base frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrackerFrame {
    /// Each watched patient marker (m), None when not seen.
    pub markers: Vec<Option<Point3<f64>>>,
    /// Each tracked tool, None with fewer than 3 markers seen.
    pub tools: Vec<Option<ToolPose>>,
}

impl TrackerFrame {
    /// The mean position of watched markers `markers` (indices into `self.markers`), if
    /// every one of them is in this frame; None for an empty list. A surrogate built from
    /// an incomplete set would jump when a marker drops out.
    pub fn mean_of(&self, markers: &[usize]) -> Option<Point3<f64>> {
        if markers.is_empty() {
            return None;
        }
        let mut sum = Vector3::zeros();
        for &k in markers {
            sum += self.markers.get(k).copied().flatten()?.coords;
        }
        Some(Point3::from(sum / markers.len() as f64))
    }
}
