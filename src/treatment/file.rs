//! The plan file `medrob plan --out` writes and a treatment reads: the nodes in route order,
//! each with the robot's configuration and its beams (aim point, collimator, weight in cGy,
//! monitor units and dwell time), the prescription, the LP's figures and the evaluation.
//! World metres for poses, as scenes are.

use serde::{Deserialize, Serialize};

/// The format's version.
pub const FORMAT: u32 = 1;

/// A plan file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanFile {
    /// [`FORMAT`].
    pub medrob_plan: u32,
    /// The scene planned on, as named.
    pub scene: String,
    /// The robot carrying the LINAC.
    pub robot: String,
    /// The target structure.
    pub target: String,
    /// The target's centre at the planning instant (world m).
    pub target_centre_m: [f64; 3],
    /// The planning instant (s).
    pub reference_s: f64,
    /// Whether the coefficients were averaged over the breathing cycle (4-D).
    pub four_d: bool,
    /// Whether every constraint held.
    pub feasible: bool,
    /// The prescription (cGy): the target's least dose.
    pub presc_cgy: f64,
    /// Dose per monitor unit at a point with coefficient 1 (cGy/MU).
    pub cgy_per_mu: f64,
    /// The LINAC's output (MU/s).
    pub mu_per_s: f64,
    /// The collimator shape: `cone` or `cylinder`.
    pub collimator: String,
    /// The dose model: `binary`, `depth` or `full`.
    pub dose_model: String,
    /// Nodes in delivery order.
    pub nodes: Vec<PlanNode>,
    /// Class changes along the route (spec §2.8).
    pub class_changes: usize,
    /// Moves between nodes that cross a camera's or an x-ray's line of sight (beam off).
    pub occluding_moves: usize,
    /// Total beam-on time (s).
    pub beam_on_s: f64,
}

/// A node of the route.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanNode {
    /// The beam source (world m).
    pub source_m: [f64; 3],
    /// The IK branch the robot uses here.
    pub class: usize,
    /// The roll about the beam axis (deg).
    pub roll_deg: f64,
    /// The joints aimed at the target's centre (rad), at the turn nearest the previous node's.
    pub q_rad: Vec<f64>,
    /// The robot goes to its start pose before this node (the direct move would collide).
    pub via_home: bool,
    /// The beams given from here.
    pub beams: Vec<PlanBeam>,
}

/// One beam.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanBeam {
    /// Its aim point (world m).
    pub aim_m: [f64; 3],
    /// Collimator radius at the aim point (mm).
    pub radius_mm: f64,
    /// Weight: the dose at a point of coefficient 1 (cGy).
    pub weight_cgy: f64,
    /// Monitor units.
    pub mu: f64,
    /// Beam-on time (s).
    pub dwell_s: f64,
}
