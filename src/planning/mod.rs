//! Planning (book ch. 6, §10.2): what is decided before the robot moves. The virtual
//! wall's plan: the allowed region Ω in bone coordinates ([`region`]), the law that holds a
//! bur inside it ([`wall`]), and a total knee's cutting planes ([`knee`]). Radiosurgery's
//! inverse planning: beams and their dose ([`beam`]), linear programs ([`lp`]), beam weights
//! ([`weights`]) and the planning loop with resampling ([`inverse`]), dose-volume evaluation ([`dvh`]), 4-D coefficients ([`fourd`]) and the
//! robot's route through the nodes ([`route`]). The femur osteotomy's geometry
//! ([`osteotomy`]). nalgebra and small numeric crates (clarabel, microlp) only; knows
//! nothing of physics or recording.

pub mod beam;
pub mod dvh;
pub mod fourd;
pub mod inverse;
pub mod knee;
pub mod lp;
pub mod osteotomy;
pub mod region;
pub mod route;
pub mod wall;
pub mod weights;
