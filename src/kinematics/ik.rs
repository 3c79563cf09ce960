//! Shared inverse-kinematics types (spec kinematics.md §4.0 "common IK contract").

/// Why an inverse-kinematics query has no (regular) answer. Never NaN: every formula that
/// could produce one checks its domain first.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target is outside the workspace; `excess` says by how much a cosine or sine left
    /// [−1, 1] (0 < excess), or a distance was exceeded.
    #[error("target out of reach ({what}: {value:.6} outside [-1, 1])")]
    Unreachable {
        /// Which quantity left its range (e.g. "s3", "c4").
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The seven-joint redundancy parameter Δ gives no solution for this target (|S3| > 1,
    /// spec K-A04).
    #[error("no solution for this redundancy parameter (sin θ3 = {s3:.6})")]
    InfeasibleDelta {
        /// The value of sin θ3 that left [−1, 1].
        s3: f64,
    },
    /// A singular configuration where the requested quantity is undefined (and no preferred
    /// value applies).
    #[error("degenerate target: {0}")]
    Degenerate(&'static str),
    /// Solutions exist but none respects the joint limits.
    #[error("every solution violates the joint limits")]
    OutsideLimits,
    /// A numerical root search found no root in its range.
    #[error("no solution in the search range ({0})")]
    NoRoot(&'static str),
    /// An iterative solver stopped short of the target (style.md §5.2: say how close).
    #[error(
        "not converged after {iterations} iterations (position error {position_error:.3e}, angle error {angle_error_rad:.3e} rad)"
    )]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Remaining position error (length unit of the chain).
        position_error: f64,
        /// Remaining orientation error (rad).
        angle_error_rad: f64,
    },
}

/// Normalised distance of joint value `v` from its limits `(lo, hi)`: 1 at mid-range, 0 at a
/// limit (1 for an unlimited joint).
pub fn joint_margin(v: f64, lo: f64, hi: f64) -> f64 {
    let half = 0.5 * (hi - lo);
    if half.is_finite() && half > 0.0 {
        1.0 - (v - 0.5 * (lo + hi)).abs() / half
    } else {
        1.0
    }
}

/// Whether every joint lies within its `(lower, upper)` limits.
pub fn within_limits(q: &[f64], limits: &[(f64, f64)]) -> bool {
    q.iter()
        .zip(limits)
        .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
}

/// The largest joint difference of two joint vectors: revolute joints modulo 2π, the joints
/// flagged in `prismatic` as plain lengths (a joint without a flag counts as revolute).
pub fn joint_distance(a: &[f64], b: &[f64], prismatic: &[bool]) -> f64 {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(i, (x, y))| {
            if prismatic.get(i).copied().unwrap_or(false) {
                (x - y).abs()
            } else {
                crate::math::wrap_angle(x - y).abs()
            }
        })
        .fold(0.0, f64::max)
}

/// The one rule for choosing among IK solutions (spec PT-K20): of the candidates offered in
/// turn, the one within the limits (`within`) nearest `current` by [`joint_distance`].
/// Allocation-free, for the control tick: [`Self::offer`] says when a candidate is the new
/// best, for the caller to keep it.
#[derive(Clone, Debug)]
pub struct NearestWithinLimits<'a, F: Fn(&[f64]) -> bool> {
    current: &'a [f64],
    within: F,
    prismatic: &'a [bool],
    best: Option<f64>,
    offered: bool,
}

impl<'a> NearestWithinLimits<'a, fn(&[f64]) -> bool> {
    /// With `(lower, upper)` limits per joint.
    pub fn with_limits(
        current: &'a [f64],
        limits: &'a [(f64, f64)],
        prismatic: &'a [bool],
    ) -> NearestWithinLimits<'a, impl Fn(&[f64]) -> bool + 'a> {
        NearestWithinLimits::new(
            current,
            move |q: &[f64]| within_limits(q, limits),
            prismatic,
        )
    }
}

impl<'a, F: Fn(&[f64]) -> bool> NearestWithinLimits<'a, F> {
    /// No candidate yet; `within` tells whether a candidate respects the limits.
    pub fn new(current: &'a [f64], within: F, prismatic: &'a [bool]) -> Self {
        Self {
            current,
            within,
            prismatic,
            best: None,
            offered: false,
        }
    }

    /// Considers `q`; true when it is within limits and nearer than every earlier one.
    pub fn offer(&mut self, q: &[f64]) -> bool {
        self.offered = true;
        if !(self.within)(q) {
            return false;
        }
        let d = joint_distance(q, self.current, self.prismatic);
        let better = self.best.is_none_or(|b| d < b);
        if better {
            self.best = Some(d);
        }
        better
    }

    /// Whether a candidate within limits was offered; `OutsideLimits` when candidates came
    /// but none within limits, None when none came at all.
    pub fn outcome(&self) -> Option<Result<(), IkError>> {
        match (self.best, self.offered) {
            (Some(_), _) => Some(Ok(())),
            (None, true) => Some(Err(IkError::OutsideLimits)),
            (None, false) => None,
        }
    }
}

/// Of several solutions of an all-revolute arm, the one within `limits` nearest to
/// `current`, or `OutsideLimits` (spec PT-K20), by [`NearestWithinLimits`].
pub fn nearest_within_limits<'a, const N: usize>(
    solutions: impl IntoIterator<Item = &'a [f64; N]>,
    current: &[f64; N],
    limits: &[(f64, f64)],
) -> Result<[f64; N], IkError> {
    let mut pick = NearestWithinLimits::with_limits(current, limits, &[]);
    let mut best = None;
    for s in solutions {
        if pick.offer(s) {
            best = Some(*s);
        }
    }
    best.ok_or(IkError::OutsideLimits)
}

/// The configuration flags of the book's six- and seven-joint robots (§3.2), each ±1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Config {
    /// +1: joint 1 points at the wrist centre.
    pub shoulder: i8,
    /// +1: the elbow lies above the shoulder–wrist line (six-joint); k = shoulder·elbow is the
    /// sign of sin θ4 (seven-joint).
    pub elbow: i8,
    /// +1: sin θ5 > 0 (six-joint) / sin θ6 > 0 (seven-joint).
    pub hand: i8,
}

impl Config {
    /// All eight flag combinations, (+,+,+) first, in the order of spec TV-K12.
    pub fn all() -> [Config; 8] {
        let mut out = [Config {
            shoulder: 1,
            elbow: 1,
            hand: 1,
        }; 8];
        let mut i = 0;
        for shoulder in [1, -1] {
            for elbow in [1, -1] {
                for hand in [1, -1] {
                    out[i] = Config {
                        shoulder,
                        elbow,
                        hand,
                    };
                    i += 1;
                }
            }
        }
        out
    }
}

/// Threshold below which a sine counts as zero (singular wrist, stretched elbow).
pub const SINGULAR_EPS: f64 = 1e-10;

/// `sqrt(1 − x²)` for |x| ≤ 1 (clamped for round-off).
pub(crate) fn cos_from_sin(x: f64) -> f64 {
    (1.0 - x * x).max(0.0).sqrt()
}

/// Checks |x| ≤ 1 up to round-off and clamps it.
pub(crate) fn unit_range(what: &'static str, x: f64) -> Result<f64, IkError> {
    if !x.is_finite() || x.abs() > 1.0 + 1e-12 {
        Err(IkError::Unreachable { what, value: x })
    } else {
        Ok(x.clamp(-1.0, 1.0))
    }
}

/// Wraps every angle of a joint vector to (−π, π].
pub(crate) fn wrap_all<const N: usize>(mut q: [f64; N]) -> [f64; N] {
    for v in &mut q {
        *v = crate::math::wrap_angle(*v);
    }
    q
}
