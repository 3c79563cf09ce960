//! The phantom patient as a motion source (spec motion.md §2.2 "3-D phantom"): one breathing
//! driver (generator G or a recorded trace) moves every structure of the anatomy with its
//! own amplitudes, lags and spine factor, a heartbeat is added, and the whole patient shifts
//! rigidly at scripted or seeded times. Everything is a function of time and of draws made
//! from the scene seed when the scene is compiled, so a clone resumed anywhere moves the
//! patient exactly as the original.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::ids::BodyId;
use crate::motion::{Breathing, StructureMotion, Trace};
use crate::sim::shape::Shape;

/// What a structure is, which decides how the room treats it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The couch (a body).
    Couch,
    /// The skin surface (a body; skin markers sit on it).
    Skin,
    /// Bone (a body).
    Bone,
    /// An organ (a body).
    Organ,
    /// The treatment target (a body).
    Target,
    /// An implanted fiducial (a point the imager sees).
    Fiducial,
    /// A skin marker (a point the tracker sees).
    SkinMarker,
}

impl Role {
    /// Whether structures of this role are points rather than bodies.
    pub fn is_point(self) -> bool {
        matches!(self, Role::Fiducial | Role::SkinMarker)
    }
}

/// One structure of the anatomy, in the patient frame (x = LR, y = SI, z = AP).
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// Id in the anatomy file.
    pub id: String,
    /// What it is.
    pub role: Role,
    /// Its shape (bodies only).
    pub shape: Option<Shape>,
    /// Rest pose in the patient frame.
    pub patient_from_rest: Isometry3<f64>,
    /// How it moves (for `moves_with`, the other structure's motion).
    pub motion: StructureMotion,
    /// The rapier body it is (bodies only), once the scene's bodies are numbered.
    pub body: Option<BodyId>,
    /// What the CT paints it as, when the anatomy says (a heart is soft tissue, not lung).
    pub tissue: Option<crate::imaging::attenuation::Tissue>,
}

/// The breathing driver.
#[derive(Clone, Debug, PartialEq)]
pub enum Driver {
    /// Generator G (or the R0 sine).
    Generator(Breathing),
    /// A recorded trace, in mm; `nominal_mm` is the excursion that counts as 1.
    Trace {
        /// The samples.
        trace: Trace,
        /// Peak-to-peak excursion (mm) of a nominal breath.
        nominal_mm: f64,
    },
    /// A breath hold: no respiratory motion.
    Hold,
}

impl Driver {
    /// The driver of `axis` (0 LR, 1 AP, 2 SI) at time t, normalised so that a nominal
    /// breath has excursion 1: `(b(t − τ) + drift·t/60) / A0` for G (the heartbeat and the
    /// noise of G's step 3 are not anatomy: the heartbeat is the phantom's own, and noise
    /// belongs to the sensors), `value(axis, t) / nominal` for a trace.
    pub fn unit(&self, axis: usize, t: f64) -> f64 {
        match self {
            Driver::Generator(b) => {
                let p = b.params();
                let a0 = b.nominal_peak_to_peak();
                if !(a0 > 0.0) {
                    return 0.0;
                }
                let drift = if b.cycles().is_empty() {
                    0.0
                } else {
                    p.drift_per_min * t / 60.0
                };
                (b.driver(t - p.lag_s) + drift) / a0
            }
            Driver::Trace { trace, nominal_mm } => trace.value(axis, t) / nominal_mm,
            Driver::Hold => 0.0,
        }
    }

    /// Whether the patient breathes in at t: G's inhalation phase (behind its lag), or a
    /// rising trace.
    pub fn inhaling(&self, t: f64) -> bool {
        match self {
            Driver::Generator(b) => b.inhaling(t - b.params().lag_s),
            Driver::Trace { trace, .. } => trace.value(0, t + 0.02) > trace.value(0, t - 0.02),
            Driver::Hold => false,
        }
    }

    /// The breathing signal as a sensor of it would read it without noise (mm): G's
    /// `clean(t)`, or axis 0 of the trace.
    pub fn signal_mm(&self, t: f64) -> f64 {
        match self {
            Driver::Generator(b) => b.clean(t),
            Driver::Trace { trace, .. } => trace.value(0, t),
            Driver::Hold => 0.0,
        }
    }
}

/// A rigid shift of the whole patient: `offset` (patient frame, m) reached linearly over
/// `duration_s` from `t_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shift {
    /// Start (s).
    pub t_s: f64,
    /// Ramp time (s).
    pub duration_s: f64,
    /// Offset (patient frame, m).
    pub offset_m: Vector3<f64>,
}

/// The patient: anatomy placed in the room, its driver, heartbeat and shifts.
#[derive(Clone, Debug, PartialEq)]
pub struct PatientModel {
    /// Anatomy file as named (for messages and the report).
    pub anatomy: String,
    /// `world_from_patient` at rest.
    pub world_from_patient: Isometry3<f64>,
    /// Structures in file order.
    pub structures: Vec<Structure>,
    /// The breathing driver.
    pub driver: Driver,
    /// Heart rate (Hz); 0 turns the heartbeat off.
    pub heart_hz: f64,
    /// Rigid shifts in time order (scripted and seeded).
    pub shifts: Vec<Shift>,
}

impl PatientModel {
    /// The sum of the shifts in force at t (patient frame, m).
    pub fn shift_at(&self, t: f64) -> Vector3<f64> {
        self.shifts
            .iter()
            .map(|s| {
                let f = if s.duration_s > 0.0 {
                    ((t - s.t_s) / s.duration_s).clamp(0.0, 1.0)
                } else if t >= s.t_s {
                    1.0
                } else {
                    0.0
                };
                s.offset_m * f
            })
            .sum()
    }

    /// Where structure `i` is at t, in the patient frame at rest: its rest pose, displaced
    /// by its breathing and heartbeat motion (mm → m) and by the patient's shift.
    pub fn patient_from_structure(&self, i: usize, t: f64) -> Isometry3<f64> {
        let s = &self.structures[i];
        let d_mm = s
            .motion
            .displacement(|axis, tau| self.driver.unit(axis, tau), self.heart_hz, t);
        // The couch carries the patient; it neither breathes nor shifts with them.
        let shift = if s.role == Role::Couch {
            Vector3::zeros()
        } else {
            self.shift_at(t)
        };
        Translation3::from(d_mm * 1e-3 + shift) * s.patient_from_rest
    }

    /// `world_from_structure` of every body structure at t (not the couch), given to
    /// `pose`. The driver is evaluated once per distinct (axis, lag) of the tick: structures
    /// share lags, and the driver is the costly part.
    pub fn pose_bodies(&self, t: f64, pose: &mut dyn FnMut(BodyId, &Isometry3<f64>)) {
        // A fixed table: no allocation per tick; beyond 16 distinct lags it evaluates anew.
        let mut memo = [(usize::MAX, 0u64, 0.0f64); 16];
        let mut used = 0;
        // The generator and one-axis traces drive every axis alike: then the lag alone keys.
        let per_axis = matches!(&self.driver, Driver::Trace { trace, .. } if trace.axes() > 1);
        let mut u = |axis: usize, tau: f64| {
            let axis = if per_axis { axis } else { 0 };
            let key = tau.to_bits();
            if let Some(&(_, _, v)) = memo[..used]
                .iter()
                .find(|(a, k, _)| *a == axis && *k == key)
            {
                return v;
            }
            let v = self.driver.unit(axis, tau);
            if used < memo.len() {
                memo[used] = (axis, key, v);
                used += 1;
            }
            v
        };
        let shift = self.shift_at(t);
        for s in &self.structures {
            let Some(b) = s.body else { continue };
            if s.role == Role::Couch {
                continue;
            }
            let d_mm = s.motion.displacement(&mut u, self.heart_hz, t);
            let p = self.world_from_patient
                * (Translation3::from(d_mm * 1e-3 + shift) * s.patient_from_rest);
            pose(b, &p);
        }
    }

    /// `world_from_structure` of structure `i` at t.
    pub fn world_from_structure(&self, i: usize, t: f64) -> Isometry3<f64> {
        self.world_from_patient * self.patient_from_structure(i, t)
    }

    /// The world position of structure `i` (a point's position, a body's origin) at t.
    pub fn world_point(&self, i: usize, t: f64) -> Point3<f64> {
        Point3::from(self.world_from_structure(i, t).translation.vector)
    }

    /// Indices of the structures of a role.
    pub fn of_role(&self, role: Role) -> impl Iterator<Item = usize> + '_ {
        self.structures
            .iter()
            .enumerate()
            .filter(move |(_, s)| s.role == role)
            .map(|(i, _)| i)
    }

    /// The structure a skin marker sits on (the first skin body), for line-of-sight tests.
    pub fn skin_body(&self) -> Option<BodyId> {
        self.structures
            .iter()
            .find(|s| s.role == Role::Skin)
            .and_then(|s| s.body)
    }

    /// The index of a structure by id.
    pub fn find(&self, id: &str) -> Option<usize> {
        self.structures.iter().position(|s| s.id == id)
    }
}
