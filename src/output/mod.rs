//! The outputs of a run: probes (the metrics), the rerun recording and the report. They
//! only read the room, through [`crate::engine::Observation`].

pub mod junit;
pub mod probes;
pub mod record;
pub mod record_plan;
pub mod record_room;
pub mod report;
pub mod rerun_convert;
