//! The planning 4D CT of a marker-less stereo x-ray imager and its stand-in for the DRR
//! match (book §7.4, Fig. 7.20, §10.1; motion spec §3.8). Before treatment one breathing
//! cycle of the patient is imaged in K phases; each phase records where the imaged are and
//! where the target is marked. During treatment each live acquisition is matched against
//! every phase: the best match gives the phase index (the respiratory state) and the
//! patient's rigid shift. The real match compares the live images with each phase's DRRs
//! (ch. 5, a later issue); the stand-in the spec allows compares the live positions of the
//! imaged structures with each phase's, after removing the rigid shift measured on the
//! structure that breathes least (the spine), and refines the best phase between its
//! neighbours. (The spec names the ribs alone; they barely move near end-inhale while the
//! tumour still does, and the lungs, which a DRR shows as much as the ribs, tell those phases
//! apart.)
//!
//! One image cannot tell breathing in from breathing out: the anatomy passes through nearly
//! the same states both ways. So the match answers once per half-cycle: the best phase among
//! those where the CT's breathing amplitude rises, and the best where it falls. The
//! amplitude is the CT's own principal mode of motion (the structures' displacements over
//! the phases, their first principal component), so the halves come from the images, not
//! from the breathing signal that drives the phantom. Which half a live image is in is for
//! the consumer to decide from another measurement (the motion-compensation corrector uses
//! the slope of the optical surrogate at the exposure).

use nalgebra::{Point3, Vector3};

use crate::sources::patient::{PatientModel, Role};

/// One phase of the 4D CT (world frame, the patient at rest: no rigid shift).
#[derive(Clone, Debug, PartialEq)]
pub struct CtPhase {
    /// The imaged' origins, in the order of [`FourDct::imaged`].
    pub imaged_m: Vec<Point3<f64>>,
    /// The target's displacement from its rest position in this phase (m).
    pub target_displacement_m: Vector3<f64>,
    /// The CT's breathing amplitude at this phase: the displacement of the non-reference
    /// structures along the CT's principal mode of motion (m, sign arbitrary but fixed).
    pub amplitude_m: f64,
    /// Whether the amplitude rises through this phase (central difference over its
    /// neighbours): the phases split into a rising and a falling half-cycle.
    pub rising: bool,
}

/// The 4D CT: K phases `φ_k = k/K` of one breathing cycle.
#[derive(Clone, Debug, PartialEq)]
pub struct FourDct {
    /// The structures imaged: bones and organs (patient structure indices).
    pub imaged: Vec<usize>,
    /// The structure (an index into `imaged`) whose displacement is the rigid shift: the one
    /// that moves least over the cycle.
    pub reference: usize,
    /// The phases, φ_k = k/K.
    pub phases: Vec<CtPhase>,
    /// When the imaged cycle starts and how long it lasts (s).
    pub cycle: (f64, f64),
}

/// The result of matching a live acquisition against the 4D CT.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseMatch {
    /// The best phase k.
    pub index: usize,
    /// K.
    pub phases: usize,
    /// The sub-phase offset from phase k towards its neighbours, in phases (|w| ≤ ½).
    pub fraction: f64,
    /// The patient's rigid shift from the planning CT (world, m).
    pub shift_m: Vector3<f64>,
    /// The half-cycle matched in: the amplitude rising ([`CtPhase::rising`]).
    pub rising: bool,
    /// The CT's amplitude at the matched phase (m), interpolated like the phase.
    pub amplitude_m: f64,
    /// The match's residual: the sum of squared distances of the shifted live structures
    /// from the best phase's (m²).
    pub cost_m2: f64,
}

impl PhaseMatch {
    /// The matched phase (k + w)/K, taken mod 1.
    pub fn phase(&self) -> f64 {
        ((self.index as f64 + self.fraction) / self.phases.max(1) as f64).rem_euclid(1.0)
    }
}

impl FourDct {
    /// Images `patient` over the cycle starting at `start_s` and lasting `period_s`, in
    /// `phases` phases. Needs at least two imaged (a reference and one to match) and a
    /// target.
    pub fn acquire(
        patient: &PatientModel,
        start_s: f64,
        period_s: f64,
        phases: usize,
    ) -> Result<Self, String> {
        let imaged: Vec<usize> = patient
            .structures
            .iter()
            .enumerate()
            // Bones and air-filled organs: a 4D CT is gated to breathing, not to the
            // heartbeat, so a soft-tissue organ such as the heart is blurred in it and has
            // little contrast for the match.
            .filter(|(_, s)| {
                s.role == Role::Bone
                    || (s.role == Role::Organ
                        && s.tissue
                            .is_none_or(|t| t == crate::imaging::attenuation::Tissue::Lung))
            })
            .map(|(i, _)| i)
            .collect();
        if imaged.len() < 2 {
            return Err(format!(
                "the anatomy `{}` has {} bone or organ structure(s): the 4D-CT match needs at least two (a reference such as the spine, and ribs or lungs)",
                patient.anatomy,
                imaged.len()
            ));
        }
        let Some(target) = patient.of_role(Role::Target).next() else {
            return Err(format!(
                "the anatomy `{}` has no structure of role `target` to mark in the 4D CT",
                patient.anatomy
            ));
        };
        if !(start_s.is_finite() && period_s > 0.0 && period_s.is_finite()) || phases < 2 {
            return Err(format!(
                "a 4D CT needs a finite start, a positive period and at least 2 phases (start {start_s} s, period {period_s} s, {phases} phases)"
            ));
        }
        let at_rest = |i: usize, t: f64| -> Point3<f64> {
            let shifted = patient.world_from_structure(i, t).translation.vector;
            // The planning CT is of the patient as placed: the run's rigid shifts are what
            // the match measures, not part of the plan.
            Point3::from(shifted - patient.world_from_patient.rotation * patient.shift_at(t))
        };
        let rest = |i: usize| {
            (patient.world_from_patient * patient.structures[i].patient_from_rest)
                .translation
                .vector
        };
        let mut phases: Vec<CtPhase> = (0..phases)
            .map(|k| {
                let t = start_s + period_s * k as f64 / phases as f64;
                CtPhase {
                    imaged_m: imaged.iter().map(|&b| at_rest(b, t)).collect(),
                    target_displacement_m: at_rest(target, t).coords - rest(target),
                    amplitude_m: 0.0,
                    rising: false,
                }
            })
            .collect();
        // The reference: the smallest excursion over the cycle.
        let excursion = |j: usize| {
            let first = phases[0].imaged_m[j];
            phases
                .iter()
                .map(|p| (p.imaged_m[j] - first).norm())
                .fold(0.0f64, f64::max)
        };
        if (0..imaged.len()).all(|j| excursion(j) < 1e-6) {
            return Err(format!(
                "the cycle imaged (from {start_s} s for {period_s} s) shows no breathing: the phases would all look alike"
            ));
        }
        let reference = (0..imaged.len())
            .min_by(|&a, &b| excursion(a).total_cmp(&excursion(b)))
            .unwrap_or(0);
        label_half_cycles(&mut phases, reference);
        Ok(Self {
            imaged,
            reference,
            phases,
            cycle: (start_s, period_s),
        })
    }

    /// Matches the live positions of the imaged structures (world, m; None where the imager
    /// missed one) in each half-cycle: the rigid shift is the reference's displacement from
    /// the CT, and the phase the one of that half whose other structures, shifted, lie
    /// nearest (least squares), refined between its neighbours. The answers, best first: one
    /// per half-cycle the CT has ([`PhaseMatch::rising`]). Empty when the reference or every
    /// other structure was missed.
    pub fn match_live(&self, live: &[Option<Point3<f64>>]) -> Vec<PhaseMatch> {
        let Some(reference) = live.get(self.reference).copied().flatten() else {
            return Vec::new();
        };
        let cost = |p: &CtPhase| -> Option<f64> {
            let shift = reference - p.imaged_m[self.reference];
            let mut sum = 0.0;
            let mut used = 0;
            for (j, (l, c)) in live.iter().zip(&p.imaged_m).enumerate() {
                if j == self.reference {
                    continue;
                }
                if let Some(l) = l {
                    sum += (l - shift - c).norm_squared();
                    used += 1;
                }
            }
            (used > 0).then_some(sum)
        };
        let mut answers: Vec<PhaseMatch> = [true, false]
            .into_iter()
            .filter_map(|rising| {
                let (index, cost_m2) = self
                    .phases
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| p.rising == rising)
                    .filter_map(|(k, p)| cost(p).map(|c| (k, c)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))?;
                Some(self.refined(live, reference, index, rising, cost_m2))
            })
            .collect();
        answers.sort_by(|a, b| a.cost_m2.total_cmp(&b.cost_m2));
        answers
    }

    /// The match at phase `index`, refined between its neighbours, with the shift measured
    /// against the reference at the refined phase.
    fn refined(
        &self,
        live: &[Option<Point3<f64>>],
        reference: Point3<f64>,
        index: usize,
        rising: bool,
        cost_m2: f64,
    ) -> PhaseMatch {
        let shift = reference - self.phases[index].imaged_m[self.reference];
        let fraction = self.refine(live, index, &shift);
        // The reference breathes a little too: measure the shift against its position at
        // the refined phase.
        let n = self.phases.len();
        let next = (if fraction >= 0.0 {
            index + 1
        } else {
            index + n - 1
        }) % n;
        let at = |k: usize| self.phases[k].imaged_m[self.reference];
        let reference_at = at(index) + (at(next) - at(index)) * fraction.abs();
        let a = |k: usize| self.phases[k].amplitude_m;
        PhaseMatch {
            index,
            phases: n,
            fraction,
            shift_m: reference - reference_at,
            rising,
            amplitude_m: a(index) + (a(next) - a(index)) * fraction.abs(),
            cost_m2,
        }
    }

    /// The sub-phase offset w ∈ [−½, ½] of the best match k: the live structures (shifted)
    /// projected on the segments to the neighbouring phases k ± 1, the nearer kept (the
    /// sub-sample refinement of an image match's discrete optimum).
    fn refine(&self, live: &[Option<Point3<f64>>], k: usize, shift: &Vector3<f64>) -> f64 {
        let n = self.phases.len();
        let at = &self.phases[k].imaged_m;
        let mut best = (f64::INFINITY, 0.0);
        for (step, sign) in [(1, 1.0), (n - 1, -1.0)] {
            let next = &self.phases[(k + step) % n].imaged_m;
            let (mut along, mut length, mut dist) = (0.0, 0.0, 0.0);
            for (j, l) in live.iter().enumerate() {
                let Some(l) = l else { continue };
                if j == self.reference {
                    continue;
                }
                let d = next[j] - at[j];
                along += (l - shift - at[j]).dot(&d);
                length += d.norm_squared();
            }
            if !(length > 0.0) {
                continue;
            }
            let w = (along / length).clamp(0.0, 0.5);
            for (j, l) in live.iter().enumerate() {
                let Some(l) = l else { continue };
                if j != self.reference {
                    let fit = at[j] + (next[j] - at[j]) * w;
                    dist += (l - shift - fit).norm_squared();
                }
            }
            if dist < best.0 {
                best = (dist, sign * w);
            }
        }
        best.1
    }

    /// The targets marked in the phases (world, m), for a target planned at `plan_target`.
    pub fn marked_targets(&self, plan_target: Point3<f64>) -> Vec<Vector3<f64>> {
        self.phases
            .iter()
            .map(|p| plan_target.coords + p.target_displacement_m)
            .collect()
    }
}

/// Labels the phases with the CT's breathing amplitude and its half-cycles: the
/// displacements of the structures other than `reference` over the phases, stacked, have a
/// first principal component; a phase's amplitude is its projection on it, and the phase is
/// rising when its successor's amplitude exceeds its predecessor's.
fn label_half_cycles(phases: &mut [CtPhase], reference: usize) {
    let n = phases.len();
    if n == 0 {
        return;
    }
    let stacked = |p: &CtPhase| -> Vec<f64> {
        p.imaged_m
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != reference)
            .flat_map(|(_, q)| [q.x, q.y, q.z])
            .collect()
    };
    let rows: Vec<Vec<f64>> = phases.iter().map(stacked).collect();
    let dim = rows[0].len();
    let mean: Vec<f64> = (0..dim)
        .map(|d| rows.iter().map(|r| r[d]).sum::<f64>() / n as f64)
        .collect();
    let centred = nalgebra::DMatrix::from_fn(n, dim, |k, d| rows[k][d] - mean[d]);
    // The principal direction: the top eigenvector of the (dim × dim) scatter of the
    // centred phases (dim is three per structure, whatever the number of phases).
    // (Bounded iterations: a decomposition never loops on values that do not converge.)
    let scatter = centred.transpose() * &centred;
    let Some(eig) = scatter
        .iter()
        .all(|v| v.is_finite())
        .then(|| nalgebra::SymmetricEigen::try_new(scatter, f64::EPSILON, 1000))
        .flatten()
    else {
        return;
    };
    let direction = eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned();
    let amplitude = &centred * direction;
    for (k, p) in phases.iter_mut().enumerate() {
        p.amplitude_m = amplitude[k];
    }
    for k in 0..n {
        let next = amplitude[(k + 1) % n];
        let previous = amplitude[(k + n - 1) % n];
        phases[k].rising = next > previous;
    }
}
