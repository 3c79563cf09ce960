//! Radiosurgery treatment planning in the room (book §6.2–6.3, §10.1; spec
//! planning-replication-control.md §2): the regions are the phantom's structures where the
//! planning CT sees them, the beams come from nodes on a sphere about the target that the
//! room's robot reaches without collision or blocking a camera's or an x-ray's line of
//! sight, their weights from the LP of [`crate::planning`], and the plan is evaluated on a
//! dose grid (DVH, conformity, isodoses) and written as a plan file the room delivers.
//! The algorithms are in `planning`; this module joins them to the room.

pub mod evaluate;
pub mod file;
pub mod nodes;
pub mod planner;
pub mod regions;

use crate::planning::beam::Collimator;
use crate::planning::weights::Solver;

/// The checked `[plan]` of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanModel {
    /// The robot carrying the LINAC (index in the scene's robots).
    pub robot: usize,
    /// The target structure (index in the patient's structures).
    pub target: usize,
    /// The planning CT's instant (s).
    pub reference_s: f64,
    /// The target's least dose (cGy).
    pub target_min_cgy: f64,
    /// The target's greatest dose (cGy).
    pub target_max_cgy: f64,
    /// The organs at risk.
    pub critical: Vec<Critical>,
    /// Structures evaluated without a constraint (indices in the patient's structures).
    pub evaluated: Vec<usize>,
    /// The healthy shell.
    pub shell: Option<Shell>,
    /// Constraint-point spacing (mm).
    pub grid_mm: f64,
    /// Evaluation-grid spacing (mm).
    pub eval_grid_mm: f64,
    /// Beams per round.
    pub beams: usize,
    /// Candidate nodes.
    pub nodes: usize,
    /// Node-sphere radius (mm).
    pub sad_mm: f64,
    /// Least world-z of a node's direction from the target.
    pub cap_min_z: f64,
    /// Collimator shape.
    pub collimator: Collimator,
    /// Collimator radii (mm).
    pub collimators_mm: Vec<f64>,
    /// The dose model.
    pub dose: DoseKind,
    /// All beams through the target's centre.
    pub isocentric: bool,
    /// Rounds of resampling.
    pub rounds: usize,
    /// The LP solver.
    pub solver: Solver,
    /// Least robot clearance (mm).
    pub clearance_mm: f64,
    /// 4-D planning over the breathing cycle.
    pub four_d: Option<FourD>,
}

/// An organ at risk.
#[derive(Clone, Debug, PartialEq)]
pub struct Critical {
    /// Structure index.
    pub structure: usize,
    /// Its greatest dose (cGy).
    pub max_cgy: f64,
}

/// The healthy shell outside the target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shell {
    /// From the target's surface (mm).
    pub gap_mm: f64,
    /// Thickness (mm).
    pub width_mm: f64,
    /// Its greatest dose (cGy).
    pub max_cgy: f64,
}

/// The phases of 4-D planning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FourD {
    /// Equally spaced phases over the cycle.
    pub phases: usize,
    /// The cycle (s), when written; else the breathing generator's at the reference.
    pub cycle_s: Option<(f64, f64)>,
}

/// The per-beam dose model (spec §2.3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DoseKind {
    /// 1 inside.
    Binary,
    /// Depth dose from the skin.
    Depth,
    /// Depth, inverse square and penumbra.
    Full,
}
