//! Planning (book ch. 6, §10.2): what is decided before the robot moves. Here the virtual
//! wall's plan: the allowed region Ω in bone coordinates ([`region`]), the law that holds a
//! bur inside it ([`wall`]), and a total knee's cutting planes ([`knee`]). nalgebra and small
//! numeric crates (clarabel) only; knows nothing of physics or recording.

pub mod knee;
pub mod region;
pub mod wall;
