//! The magnetic (electromagnetic) tracker (spec registration.md §10.3; book App. A
//! "Magnetic Tracking"): a field generator follows the sensor coil of each tool inside its
//! cubic working volume. No line of sight is needed, so a hand or a robot link never hides
//! a tool; instead the noise doubles from the centre to the faces, and metal bodies bias the
//! measured position away from them ([`crate::registration::magnetic`] has the model). The
//! coil is the tool frame; the tip is reported through the tool's tip offset.

use nalgebra::Isometry3;

use crate::clock::Tick;
use crate::ids::{BodyId, ToolId};
use crate::registration::magnetic::{MagneticField, MetalDistortion};
use crate::room::view::RoomView;

use super::tracked::{ToolPose, TrackerFrame};
use super::{Reading, Sample, Sensor, SensorRngs};

/// A metal body of the room, as the field sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetalBody {
    /// The body (its centre is where the distortion comes from).
    pub body: BodyId,
    /// c: the bias at distance `reach_m` (m).
    pub strength_m: f64,
    /// r0 (m).
    pub reach_m: f64,
}

/// A magnetic tracker's static description (lengths in m).
#[derive(Clone, Debug, PartialEq)]
pub struct MagneticTracker {
    /// The field generator's frame: the centre and axes of the cubic working volume.
    pub world_from_generator: Isometry3<f64>,
    /// The volume and the noise (m, rad).
    pub field: MagneticField,
    /// The metal bodies that distort the field.
    pub metals: Vec<MetalBody>,
    /// Tools whose coil it follows.
    pub tools: Vec<ToolId>,
}

impl MagneticTracker {
    /// The metals where they are at the view's tick, in the generator frame.
    pub fn metals_now(&self, view: &RoomView<'_>, out: &mut Vec<MetalDistortion>) {
        out.clear();
        let generator_from_world = self.world_from_generator.inverse();
        for m in &self.metals {
            let centre = view.body_pose(m.body).translation.vector;
            out.push(MetalDistortion {
                position: generator_from_world * nalgebra::Point3::from(centre),
                strength: m.strength_m,
                reach: m.reach_m,
            });
        }
    }
}

impl Sensor for MagneticTracker {
    fn capabilities(&self) -> super::Capabilities {
        super::Capabilities {
            tracks: true,
            ..Default::default()
        }
    }

    fn watched_tools(&self) -> &[ToolId] {
        &self.tools
    }

    fn world_from_tracker(&self) -> Option<Isometry3<f64>> {
        Some(self.world_from_generator)
    }

    /// Tools leaving or entering the working volume.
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
                std::iter::empty(),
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
        let mut metals = Vec::with_capacity(self.metals.len());
        self.metals_now(view, &mut metals);
        let generator_from_world = self.world_from_generator.inverse();
        for &tool in &self.tools {
            let (world_from_tool, _) = view.tool_pose(tool);
            let tm = &view.tools()[tool.index()];
            let pose = self
                .field
                .measure(
                    &(generator_from_world * world_from_tool),
                    &metals,
                    &mut rngs.noise,
                )
                .map(|generator_from_tool| ToolPose {
                    tip: generator_from_tool * tm.tip_in_tool,
                    tracker_from_tool: generator_from_tool,
                    fit_rms_m: 0.0,
                    markers_used: 0,
                });
            frame.tools.push(pose);
        }
        Sample::Ok(Reading::Tracked(frame))
    }
}
