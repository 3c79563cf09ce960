//! The room's static parts that the families (motion sources, sensors) read, below the
//! model that aggregates them: so far its bodies. (Robots, tools and a read-only room
//! view for the sensors are to follow: shared/review/engine.md §B.)

pub mod body;
