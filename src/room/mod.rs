//! The room's static parts that the families (motion sources, sensors, executors) read,
//! below the model that aggregates them: its bodies, robots and tracked tools, and the
//! read-only [`view::RoomView`] the sensors sample (shared/review/engine.md §B).

pub mod body;
pub mod frame;
pub mod load;
pub mod robot;
pub mod tool;
pub mod view;
