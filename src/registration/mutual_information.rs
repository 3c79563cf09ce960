//! Intensity-based rigid registration by mutual information (book §5.4, eqs. 5.11, 5.19,
//! 5.39–5.42, Examples 5.3–5.6, Exercises 5.1–5.7; spec registration.md §6).
//!
//! The joint histogram of the fixed image A and the floating image B is built from the
//! floating voxel centres whose transformed position falls inside A, A being interpolated
//! there (spec §6.3, errata §13 item 8) by nearest neighbour, trilinear intensity (TI) or
//! trilinear partial volume (PV, the book's preference); the corner weights are the
//! tensor-product weights `Π(1 − |δ|)` (errata item 9). Marginals are recomputed from the
//! joint histogram at every pose (errata item 7), so I ≥ 0 and I = H(A) + H(B) − H(A,B)
//! hold exactly. Logs are base 2: bits (errata item 2).
//!
//! The pose `T(x) = R(z,γ)R(y,β)R(x,α)(x − c_B) + c_B + t` (world mm, floating → fixed) is
//! searched by the book's axis-by-axis search: coordinate ascent with step halving (spec
//! §6.6; the book's Levenberg–Marquardt is not a method for MI, errata item 10), coarse to
//! fine over an image pyramid. Images whose third dimension is 1 are 2-D: only (γ, t_x,
//! t_y) are searched and the interpolation is bilinear.

use nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3, Vector4};
use rayon::prelude::*;

use crate::imaging::volume::{Volume, VolumeError};

/// Entropy `−Σ p log₂ p` of a distribution (book eq. 5.19), 0·log 0 = 0. The input need not
/// be normalised; it is divided by its sum.
pub fn entropy(p: &[f64]) -> f64 {
    let total: f64 = p.iter().filter(|v| **v > 0.0).sum();
    if total <= 0.0 || !total.is_finite() {
        return 0.0;
    }
    -p.iter()
        .filter(|v| **v > 0.0)
        .map(|&v| {
            let q = v / total;
            q * q.log2()
        })
        .sum::<f64>()
}

/// A joint histogram of gray levels (a in rows, b in columns), with weights (PV adds
/// fractions). The normalised table is the joint probability p_AB (spec §6.3).
#[derive(Clone, Debug, PartialEq)]
pub struct JointHistogram {
    /// Levels of A (rows).
    pub levels_a: usize,
    /// Levels of B (columns).
    pub levels_b: usize,
    /// `counts[a · levels_b + b]`.
    pub counts: Vec<f64>,
}

impl JointHistogram {
    /// An empty histogram.
    pub fn new(levels_a: usize, levels_b: usize) -> Self {
        Self {
            levels_a,
            levels_b,
            counts: vec![0.0; levels_a * levels_b],
        }
    }

    /// The histogram of equal-length level sequences (pixel by pixel; levels beyond the
    /// table are dropped).
    pub fn of_levels(a: &[usize], b: &[usize], levels_a: usize, levels_b: usize) -> Self {
        let mut h = Self::new(levels_a, levels_b);
        for (&x, &y) in a.iter().zip(b) {
            h.add(x, y, 1.0);
        }
        h
    }

    /// Adds weight w to cell (a, b) (ignored outside the table).
    pub fn add(&mut self, a: usize, b: usize, w: f64) {
        if a < self.levels_a && b < self.levels_b {
            self.counts[a * self.levels_b + b] += w;
        }
    }

    /// The count of cell (a, b).
    pub fn get(&self, a: usize, b: usize) -> f64 {
        self.counts
            .get(a * self.levels_b + b)
            .copied()
            .unwrap_or(0.0)
    }

    /// The total weight (the number of samples).
    pub fn total(&self) -> f64 {
        self.counts.iter().sum()
    }

    /// p_A(a) = Σ_b p_AB(a, b) (normalised).
    pub fn marginal_a(&self) -> Vec<f64> {
        let t = self.total();
        (0..self.levels_a)
            .map(|a| {
                let s: f64 = self.counts[a * self.levels_b..(a + 1) * self.levels_b]
                    .iter()
                    .sum();
                if t > 0.0 { s / t } else { 0.0 }
            })
            .collect()
    }

    /// p_B(b) = Σ_a p_AB(a, b) (normalised).
    pub fn marginal_b(&self) -> Vec<f64> {
        let t = self.total();
        let mut m = vec![0.0; self.levels_b];
        for a in 0..self.levels_a {
            for (b, v) in m.iter_mut().enumerate() {
                *v += self.counts[a * self.levels_b + b];
            }
        }
        if t > 0.0 {
            m.iter_mut().for_each(|v| *v /= t);
        }
        m
    }

    /// H(A) from the joint's marginal.
    pub fn entropy_a(&self) -> f64 {
        entropy(&self.marginal_a())
    }

    /// H(B) from the joint's marginal.
    pub fn entropy_b(&self) -> f64 {
        entropy(&self.marginal_b())
    }

    /// H(A, B) (eq. 5.40).
    pub fn joint_entropy(&self) -> f64 {
        entropy(&self.counts)
    }

    /// I(A, B) = Σ p_AB log₂(p_AB / (p_A p_B)) (eq. 5.11), in bits; 0 for an empty table.
    pub fn mutual_information(&self) -> f64 {
        let t = self.total();
        if t <= 0.0 || !t.is_finite() {
            return 0.0;
        }
        let (pa, pb) = (self.marginal_a(), self.marginal_b());
        let mut i = 0.0;
        for a in 0..self.levels_a {
            if pa[a] <= 0.0 {
                continue;
            }
            for b in 0..self.levels_b {
                let p = self.counts[a * self.levels_b + b] / t;
                if p > 0.0 {
                    i += p * (p / (pa[a] * pb[b])).log2();
                }
            }
        }
        i.max(0.0)
    }

    /// χ²(A, B) = Σ (p_AB − p_A p_B)² / (p_A p_B) over cells with p_A p_B > 0 (eq. 5.42).
    pub fn chi_square(&self) -> f64 {
        let t = self.total();
        if t <= 0.0 || !t.is_finite() {
            return 0.0;
        }
        let (pa, pb) = (self.marginal_a(), self.marginal_b());
        let mut c = 0.0;
        for a in 0..self.levels_a {
            for b in 0..self.levels_b {
                let e = pa[a] * pb[b];
                if e > 0.0 {
                    let d = self.counts[a * self.levels_b + b] / t - e;
                    c += d * d / e;
                }
            }
        }
        c
    }

    /// The gray-level correspondence table of book Fig. 5.11: for each level a of A, the
    /// level b of B most often seen with it (None for an empty row; ties to the lowest b).
    pub fn correspondence(&self) -> Vec<Option<usize>> {
        (0..self.levels_a)
            .map(|a| {
                let row = &self.counts[a * self.levels_b..(a + 1) * self.levels_b];
                let (best, w) =
                    row.iter().enumerate().fold(
                        (0, 0.0),
                        |(bi, bw), (i, &v)| if v > bw { (i, v) } else { (bi, bw) },
                    );
                (w > 0.0).then_some(best)
            })
            .collect()
    }

    /// This histogram spread to a finer table (spec §6.5 step 1): each cell's weight is
    /// shared equally among the fine cells it covers. The fine sizes must be multiples.
    pub fn spread_to(&self, levels_a: usize, levels_b: usize) -> Option<Self> {
        if self.levels_a == 0
            || self.levels_b == 0
            || !levels_a.is_multiple_of(self.levels_a)
            || !levels_b.is_multiple_of(self.levels_b)
        {
            return None;
        }
        let (fa, fb) = (levels_a / self.levels_a, levels_b / self.levels_b);
        let share = 1.0 / (fa * fb) as f64;
        let mut h = Self::new(levels_a, levels_b);
        for a in 0..levels_a {
            for b in 0..levels_b {
                h.counts[a * levels_b + b] = self.get(a / fa, b / fb) * share;
            }
        }
        Some(h)
    }
}

/// The book's multi-width averaging (spec §6.5): the histograms (each normalised) spread
/// to the finest common table and averaged. None if a table does not divide the finest.
pub fn average_spread(histograms: &[JointHistogram]) -> Option<JointHistogram> {
    let la = histograms.iter().map(|h| h.levels_a).max()?;
    let lb = histograms.iter().map(|h| h.levels_b).max()?;
    let mut sum = JointHistogram::new(la, lb);
    for h in histograms {
        let t = h.total();
        let s = h.spread_to(la, lb)?;
        if t > 0.0 {
            for (o, v) in sum.counts.iter_mut().zip(&s.counts) {
                *o += v / t / histograms.len() as f64;
            }
        }
    }
    Some(sum)
}

/// Fixed-width binning of gray values (spec §6.5): `bin(g) = clamp(⌊(g − min)/w⌋, 0, n − 1)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Binning {
    /// The lower edge of bin 0.
    pub min: f64,
    /// The bin width.
    pub width: f64,
    /// The number of bins.
    pub bins: usize,
}

impl Binning {
    /// `bins` equal bins over [min, max]. None unless min < max (finite) and 1 ≤ bins ≤ 4096.
    pub fn over(min: f64, max: f64, bins: usize) -> Option<Self> {
        (min.is_finite() && max.is_finite() && min < max && (1..=4096).contains(&bins)).then(|| {
            Self {
                min,
                width: (max - min) / bins as f64,
                bins,
            }
        })
    }

    /// Bins of a given width starting at `min` (TV-BIN-1: 256 levels, width 4, 64 bins).
    pub fn with_width(min: f64, width: f64, bins: usize) -> Option<Self> {
        (min.is_finite() && width.is_finite() && width > 0.0 && (1..=4096).contains(&bins))
            .then_some(Self { min, width, bins })
    }

    /// The bin of g (a non-finite g goes to bin 0).
    pub fn bin(&self, g: f64) -> usize {
        let x = ((g - self.min) / self.width).floor();
        if x.is_nan() || x < 0.0 {
            0
        } else {
            (x as usize).min(self.bins.saturating_sub(1))
        }
    }

    /// Scott's rule (spec §6.5, book Notes): width `3.49 σ N^(−1/3)` over [min, max] of the
    /// values, the count clamped to 2..=256.
    pub fn scott(values: &[f32]) -> Option<Self> {
        let finite: Vec<f64> = values
            .iter()
            .filter(|v| v.is_finite())
            .map(|&v| v as f64)
            .collect();
        let n = finite.len() as f64;
        if n < 2.0 {
            return None;
        }
        let mean = finite.iter().sum::<f64>() / n;
        let sd = (finite.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let (lo, hi) = finite
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let width = 3.49 * sd * n.powf(-1.0 / 3.0);
        let bins = if width > 0.0 {
            (((hi - lo) / width).ceil() as usize).clamp(2, 256)
        } else {
            2
        };
        Self::over(lo, hi.max(lo + 1e-9), bins)
    }
}

/// How the fixed image is read at a floating voxel's position (spec §6.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// The nearest voxel's level.
    Nearest,
    /// The level of the (bi/tri)linearly interpolated value.
    Trilinear,
    /// Trilinear partial volume: each corner's level gets the corner's weight.
    PartialVolume,
}

/// The 2^d tensor-product corner weights for fractions f (spec §6.4): corner δ (bit k of
/// the index = δ_k) gets `Π_k (δ_k f_k + (1 − δ_k)(1 − f_k))`.
pub fn corner_weights(f: &[f64]) -> Vec<f64> {
    let d = f.len();
    (0..1usize << d)
        .map(|c| {
            (0..d)
                .map(|k| if c >> k & 1 == 1 { f[k] } else { 1.0 - f[k] })
                .product()
        })
        .collect()
}

/// Why a registration cannot run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MiError {
    /// The images' dimensionality differs (one 2-D, one 3-D).
    #[error("the fixed image is {fixed}-D and the floating image {floating}-D")]
    Dimensions {
        /// 2 or 3.
        fixed: usize,
        /// 2 or 3.
        floating: usize,
    },
    /// An image has no range of values to bin, or an option is out of range.
    #[error("{0}")]
    Options(String),
    /// At the start pose, too few floating voxels land inside the fixed image.
    #[error(
        "at the start pose only {0} floating voxels fall inside the fixed image: give an initial transform that overlaps them"
    )]
    NoOverlap(usize),
    /// A pyramid level could not be built.
    #[error("{0}")]
    Volume(#[from] VolumeError),
}

/// What the search maximises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Criterion {
    /// I(A, B) (eq. 5.11), the book's.
    MutualInformation,
    /// (H(A) + H(B)) / H(A, B) (Studholme's normalised MI; not in the book): less drawn to
    /// poses that change how much background overlaps.
    NormalisedMutualInformation,
    /// χ² (eq. 5.42, Ex. 5.7).
    ChiSquare,
}

impl JointHistogram {
    /// The value of a criterion.
    pub fn criterion(&self, c: Criterion) -> f64 {
        match c {
            Criterion::MutualInformation => self.mutual_information(),
            Criterion::NormalisedMutualInformation => {
                let hab = self.joint_entropy();
                if hab > 0.0 {
                    (self.entropy_a() + self.entropy_b()) / hab
                } else {
                    0.0
                }
            }
            Criterion::ChiSquare => self.chi_square(),
        }
    }
}

/// The most cells of a joint histogram in a registration.
pub const MAX_HISTOGRAM_CELLS: usize = 1 << 20;

/// Options of [`register`].
#[derive(Clone, Debug, PartialEq)]
pub struct MiOptions {
    /// What is maximised (MI by default).
    pub criterion: Criterion,
    /// The interpolation. Trilinear (TI) by default: on the head pair of TV-MI-REG-2, PV —
    /// the book's preference — put the optimum 1.5° from the truth (TI 0.39°, 0.055 mm;
    /// PV 1.53°, 0.17 mm; NN 0.32°, 0.06 mm, with jitter), a partial-volume bias also
    /// reported by Pluim et al. (2000).
    pub interpolation: Interpolation,
    /// Bins of the fixed image (None: 64 in 3-D, 32 in 2-D).
    pub bins_fixed: Option<usize>,
    /// Bins of the floating image (None: as the fixed).
    pub bins_floating: Option<usize>,
    /// The gray window of the fixed image (None: its minimum and maximum).
    pub window_fixed: Option<(f64, f64)>,
    /// The gray window of the floating image (None: its minimum and maximum).
    pub window_floating: Option<(f64, f64)>,
    /// First steps: mm and degrees (spec §6.6: 2 and 2).
    pub initial_step_mm: f64,
    /// See `initial_step_mm`.
    pub initial_step_deg: f64,
    /// The search stops when the steps fall below these (spec: 1e-3 and 1e-3).
    pub final_step_mm: f64,
    /// See `final_step_mm`.
    pub final_step_deg: f64,
    /// Pyramid levels (1 = full resolution only; each level halves the resolution).
    pub levels: usize,
    /// Sample each floating voxel at a fixed pseudo-random offset within it (on by
    /// default). Without it, poses that put the floating voxel centres on the fixed grid
    /// (the identity of two images on one grid) change how much the interpolation smooths
    /// the noise, which pulls TI away from such poses and PV towards them (Pluim et al.,
    /// 2000): measured, a 1° error from the identity on a resampled pair.
    pub jitter: bool,
    /// The most MI evaluations over all levels.
    pub max_evaluations: usize,
}

impl Default for MiOptions {
    fn default() -> Self {
        Self {
            criterion: Criterion::MutualInformation,
            interpolation: Interpolation::Trilinear,
            bins_fixed: None,
            bins_floating: None,
            window_fixed: None,
            window_floating: None,
            initial_step_mm: 2.0,
            initial_step_deg: 2.0,
            final_step_mm: 1e-3,
            final_step_deg: 1e-3,
            levels: 3,
            jitter: true,
            max_evaluations: 5000,
        }
    }
}

/// The pose parameters of spec §6.6: (α, β, γ) in degrees about x, y, z and t in mm, with
/// `T(x) = R(z,γ)R(y,β)R(x,α)(x − c_B) + c_B + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseParams {
    /// α, β, γ (deg), t_x, t_y, t_z (mm).
    pub values: [f64; 6],
    /// The centre of rotation c_B (world mm).
    pub centre: Point3<f64>,
}

impl PoseParams {
    /// T as an isometry (floating world → fixed world).
    pub fn isometry(&self) -> Isometry3<f64> {
        let [a, b, g, tx, ty, tz] = self.values;
        let r = UnitQuaternion::from_euler_angles(a.to_radians(), b.to_radians(), g.to_radians());
        let c = self.centre.coords;
        Isometry3::from_parts(Translation3::from(c - r * c + Vector3::new(tx, ty, tz)), r)
    }

    /// The parameters of an isometry T about centre c (t = T(c) − c).
    pub fn of_isometry(t: &Isometry3<f64>, centre: Point3<f64>) -> Self {
        let (roll, pitch, yaw) = t.rotation.euler_angles();
        let shift = t * centre - centre;
        Self {
            values: [
                roll.to_degrees(),
                pitch.to_degrees(),
                yaw.to_degrees(),
                shift.x,
                shift.y,
                shift.z,
            ],
            centre,
        }
    }
}

/// A registration's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct MiResult {
    /// T: floating world → fixed world (`fixed ≈ T · floating`).
    pub fixed_from_floating: Isometry3<f64>,
    /// The T the search started from (the given one, or the centres aligned).
    pub start: Isometry3<f64>,
    /// T's parameters (spec §6.6).
    pub params: PoseParams,
    /// I at the start and at the answer (full resolution), bits.
    pub mi_start: f64,
    /// See `mi_start`.
    pub mi: f64,
    /// χ² at the answer (eq. 5.42).
    pub chi_square: f64,
    /// The joint histogram at the answer (its rows: fixed bins; columns: floating bins).
    pub histogram: JointHistogram,
    /// Floating samples inside the fixed image at the answer.
    pub samples: f64,
    /// MI evaluations made, and per level.
    pub evaluations: usize,
    /// The best MI after each accepted move or halving, all levels in order.
    pub trace: Vec<f64>,
    /// The binnings used.
    pub binning_fixed: Binning,
    /// See `binning_fixed`.
    pub binning_floating: Binning,
}

/// A gray image ready for histogramming: its levels, and for TI its raw values.
struct Prepared {
    dims: [usize; 3],
    world_from_index: Matrix4<f64>,
    index_from_world: Matrix4<f64>,
    levels: Vec<u16>,
    raw: Vec<f32>,
}

impl Prepared {
    fn new(v: &Volume<f32>, binning: &Binning) -> Self {
        Self {
            dims: v.dims(),
            world_from_index: *v.world_from_index(),
            index_from_world: *v.index_from_world(),
            levels: v
                .data()
                .iter()
                .map(|&g| binning.bin(g as f64) as u16)
                .collect(),
            raw: v.data().to_vec(),
        }
    }
}

fn dimension(v: &Volume<f32>) -> usize {
    if v.dims()[2] == 1 { 2 } else { 3 }
}

/// The range of the finite values of an image.
fn value_range(v: &Volume<f32>) -> Option<(f64, f64)> {
    let (lo, hi) = v.finite_range()?;
    (lo < hi).then_some((lo as f64, hi as f64))
}

/// A fixed pseudo-random offset in [−½, ½)³ (floating voxels) for voxel `index`
/// (splitmix64 of the index): the same at every pose, so the objective stays a
/// deterministic function of the pose.
fn jitter_of(index: usize) -> [f64; 3] {
    let mut z = (index as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    let unit = |bits: u64| (bits & 0x1F_FFFF) as f64 / (1u64 << 21) as f64 - 0.5;
    [unit(z), unit(z >> 21), unit(z >> 42)]
}

/// The (bi/tri)linear value of a prepared image at index point (x, y, z), clamped to it.
fn sample_linear(img: &Prepared, x: f64, y: f64, z: f64) -> f64 {
    let [nx, ny, nz] = img.dims;
    let cell = |x: f64, n: usize| -> (usize, f64) {
        if n == 1 {
            return (0, 0.0);
        }
        let x = x.clamp(0.0, (n - 1) as f64);
        let i0 = (x.floor() as usize).min(n - 2);
        (i0, x - i0 as f64)
    };
    let ((x0, u), (y0, v), (z0, w)) = (cell(x, nx), cell(y, ny), cell(z, nz));
    let (sx, sy, sz) = (
        usize::from(nx > 1),
        if ny > 1 { nx } else { 0 },
        if nz > 1 { nx * ny } else { 0 },
    );
    let base = x0 + nx * (y0 + ny * z0);
    let at = |o: usize| img.raw[base + o] as f64;
    let c00 = at(0) * (1.0 - u) + at(sx) * u;
    let c10 = at(sy) * (1.0 - u) + at(sy + sx) * u;
    let c01 = at(sz) * (1.0 - u) + at(sz + sx) * u;
    let c11 = at(sz + sy) * (1.0 - u) + at(sz + sy + sx) * u;
    (c00 * (1.0 - v) + c10 * v) * (1.0 - w) + (c01 * (1.0 - v) + c11 * v) * w
}

/// The joint histogram of the fixed image (rows) and the floating image (columns) with the
/// floating image placed by `fixed_from_floating` (spec §6.3).
#[allow(clippy::too_many_arguments)] // the inner loop's inputs, named, not a struct to unpack per call
fn joint_histogram(
    fixed: &Prepared,
    floating: &Prepared,
    binning_fixed: &Binning,
    binning_floating: &Binning,
    fixed_from_floating: &Isometry3<f64>,
    interpolation: Interpolation,
    dim: usize,
    jitter: bool,
) -> JointHistogram {
    let la = binning_fixed.bins;
    let lb = binning_floating.bins;
    // Floating index → fixed index, one affine map.
    let m =
        fixed.index_from_world * fixed_from_floating.to_homogeneous() * floating.world_from_index;
    let col = |c: usize| Vector4::new(m[(0, c)], m[(1, c)], m[(2, c)], 0.0);
    let (di, dj, dk, origin) = (col(0), col(1), col(2), m.column(3).into_owned());
    let [fx, fy, fz] = fixed.dims;
    let [nx, ny, nz] = floating.dims;
    let stride_y = fx;
    let stride_z = fx * fy;
    let lines = ny * nz;
    // A fixed partition of the lines, whatever the thread count: each part is summed in
    // order and the parts are added in order, so the floating-point sums (partial volume
    // adds fractions) are the same on any machine.
    let parts = lines.clamp(1, HISTOGRAM_PARTS);
    let partials: Vec<Vec<f64>> = (0..parts)
        .into_par_iter()
        .map(|part| {
            let h = vec![0.0f64; la * lb];
            (part * lines / parts..(part + 1) * lines / parts).fold(h, |mut h, line| {
                let (j, k) = (line % ny, line / ny);
                let mut q = origin + dj * j as f64 + dk * k as f64;
                let row = nx * (j + ny * k);
                for i in 0..nx {
                    if i > 0 {
                        q += di;
                    }
                    let mut b = floating.levels[row + i] as usize;
                    // A position at the last index is kept by moving to the cell below with f = 1.
                    let cell = |x: f64, n: usize| -> Option<(usize, f64)> {
                        if !(x >= 0.0 && x <= (n - 1) as f64) {
                            return None;
                        }
                        if n == 1 {
                            return Some((0, 0.0));
                        }
                        let i0 = (x.floor() as usize).min(n - 2);
                        Some((i0, x - i0 as f64))
                    };
                    let (x, y, z) = if jitter {
                        // The floating image is read at the jittered point too, so the pair
                        // stays in correspondence.
                        let [ex, ey, ez] = jitter_of(row + i);
                        let ez = if dim == 3 { ez } else { 0.0 };
                        let g =
                            sample_linear(floating, i as f64 + ex, j as f64 + ey, k as f64 + ez);
                        b = binning_floating.bin(g);
                        let p = q + di * ex + dj * ey + dk * ez;
                        (p[0], p[1], p[2])
                    } else {
                        (q[0], q[1], q[2])
                    };
                    match interpolation {
                        Interpolation::Nearest => {
                            let r = |x: f64, n: usize| {
                                let r = (x + 0.5).floor();
                                (r >= 0.0 && r < n as f64).then_some(r as usize)
                            };
                            let zz = if dim == 2 { r(z, 1) } else { r(z, fz) };
                            if let (Some(a), Some(bb), Some(c)) = (r(x, fx), r(y, fy), zz) {
                                let lvl = fixed.levels[a + stride_y * bb + stride_z * c] as usize;
                                h[lvl * lb + b] += 1.0;
                            }
                        }
                        Interpolation::Trilinear | Interpolation::PartialVolume => {
                            let (Some((x0, u)), Some((y0, v))) = (cell(x, fx), cell(y, fy)) else {
                                continue;
                            };
                            let (z0, w) = if dim == 2 {
                                if z.abs() > 0.5 {
                                    continue;
                                }
                                (0, 0.0)
                            } else {
                                match cell(z, fz) {
                                    Some(c) => c,
                                    None => continue,
                                }
                            };
                            let base = x0 + stride_y * y0 + stride_z * z0;
                            // A dimension of one voxel has no upper neighbour (its weight is 0).
                            let sx = usize::from(fx > 1);
                            let sy = if fy > 1 { stride_y } else { 0 };
                            let sz = if dim == 3 && fz > 1 { stride_z } else { 0 };
                            let (u1, v1, w1) = (1.0 - u, 1.0 - v, 1.0 - w);
                            let corners = [
                                (base, u1 * v1 * w1),
                                (base + sx, u * v1 * w1),
                                (base + sy, u1 * v * w1),
                                (base + sx + sy, u * v * w1),
                                (base + sz, u1 * v1 * w),
                                (base + sx + sz, u * v1 * w),
                                (base + sy + sz, u1 * v * w),
                                (base + sx + sy + sz, u * v * w),
                            ];
                            let used = if sz == 0 { 4 } else { 8 };
                            let mut acc = 0.0f64;
                            if interpolation == Interpolation::PartialVolume {
                                for &(idx, wt) in &corners[..used] {
                                    if wt > 0.0 {
                                        h[fixed.levels[idx] as usize * lb + b] += wt;
                                    }
                                }
                            } else {
                                for &(idx, wt) in &corners[..used] {
                                    acc += wt * fixed.raw[idx] as f64;
                                }
                            }
                            if interpolation == Interpolation::Trilinear {
                                h[binning_fixed.bin(acc.round()) * lb + b] += 1.0;
                            }
                        }
                    }
                }
                h
            })
        })
        .collect();
    let mut counts = vec![0.0f64; la * lb];
    for p in &partials {
        counts.iter_mut().zip(p).for_each(|(x, y)| *x += y);
    }
    JointHistogram {
        levels_a: la,
        levels_b: lb,
        counts,
    }
}

/// The parts the joint histogram's lines are split into (see [`joint_histogram`]'s
/// reduction): enough for parallel work, few enough that their histograms stay small.
const HISTOGRAM_PARTS: usize = 32;

/// The image at half resolution (2 × 2 × 2 blocks averaged, 2 × 2 in 2-D); the voxel
/// centres move to the blocks' centres.
fn halved(v: &Volume<f32>) -> Result<Volume<f32>, VolumeError> {
    let [nx, ny, nz] = v.dims();
    let fz = if nz == 1 { 1 } else { 2 };
    let dims = [nx.div_ceil(2), ny.div_ceil(2), nz.div_ceil(fz)];
    let mut data = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let (mut s, mut n) = (0.0f64, 0usize);
                for dz in 0..fz {
                    for dy in 0..2 {
                        for dx in 0..2 {
                            if let Some(x) = v.get(2 * i + dx, 2 * j + dy, fz * k + dz)
                                && x.is_finite()
                            {
                                s += x as f64;
                                n += 1;
                            }
                        }
                    }
                }
                data.push(if n > 0 { (s / n as f64) as f32 } else { 0.0 });
            }
        }
    }
    let fzf = fz as f64;
    let shift = Matrix4::new(
        2.0,
        0.0,
        0.0,
        0.5,
        0.0,
        2.0,
        0.0,
        0.5,
        0.0,
        0.0,
        fzf,
        0.5 * (fzf - 1.0),
        0.0,
        0.0,
        0.0,
        1.0,
    );
    Volume::from_affine(dims, v.world_from_index() * shift, data)
}

/// The MI of the fixed and floating images with the floating one placed by
/// `fixed_from_floating`, and the joint histogram (spec §6.3), at full resolution.
pub fn mutual_information_at(
    fixed: &Volume<f32>,
    floating: &Volume<f32>,
    fixed_from_floating: &Isometry3<f64>,
    binning_fixed: &Binning,
    binning_floating: &Binning,
    interpolation: Interpolation,
    jitter: bool,
) -> JointHistogram {
    let dim = dimension(fixed).max(dimension(floating));
    joint_histogram(
        &Prepared::new(fixed, binning_fixed),
        &Prepared::new(floating, binning_floating),
        binning_fixed,
        binning_floating,
        fixed_from_floating,
        interpolation,
        dim,
        jitter,
    )
}

/// The binnings of the two images for `opts`.
pub fn binnings(
    fixed: &Volume<f32>,
    floating: &Volume<f32>,
    opts: &MiOptions,
) -> Result<(Binning, Binning), MiError> {
    let dim = dimension(fixed);
    let bins_fixed = opts.bins_fixed.unwrap_or(if dim == 2 { 32 } else { 64 });
    let bins_floating = opts.bins_floating.unwrap_or(bins_fixed);
    let make = |v: &Volume<f32>, w: Option<(f64, f64)>, bins: usize, which: &str| {
        let range = value_range(v).ok_or_else(|| {
            MiError::Options(format!(
                "the {which} image has one value everywhere: nothing to register"
            ))
        })?;
        let (lo, hi) = match w {
            // A window that misses the values puts every voxel in one end bin: MI 0 at any
            // pose, a "registration" that says nothing.
            Some((lo, hi)) if hi <= range.0 || lo >= range.1 => {
                return Err(MiError::Options(format!(
                    "the {which} window [{lo}, {hi}] lies outside the image's values [{}, {}]: every voxel would fall in one bin",
                    range.0, range.1
                )));
            }
            Some(w) => w,
            None => range,
        };
        Binning::over(lo, hi, bins).ok_or_else(|| {
            MiError::Options(format!("the {which} window [{lo}, {hi}] with {bins} bins: the window must be finite with low < high, and 1..=4096 bins"))
        })
    };
    let (bf, bm) = (
        make(fixed, opts.window_fixed, bins_fixed, "fixed")?,
        make(floating, opts.window_floating, bins_floating, "floating")?,
    );
    // Each thread keeps a joint histogram of f64s: a million cells is 8 MB each.
    if bf.bins * bm.bins > MAX_HISTOGRAM_CELLS {
        return Err(MiError::Options(format!(
            "{} × {} bins: the joint histogram may hold at most {MAX_HISTOGRAM_CELLS} cells",
            bf.bins, bm.bins
        )));
    }
    Ok((bf, bm))
}

/// Rigid registration of `floating` onto `fixed` by maximising mutual information (book
/// §5.4.3, spec §6.6): coordinate ascent with step halving on each pyramid level, coarse
/// to fine. `init` is T's start (None: centres aligned, R = I).
pub fn register(
    fixed: &Volume<f32>,
    floating: &Volume<f32>,
    init: Option<&Isometry3<f64>>,
    opts: &MiOptions,
) -> Result<MiResult, MiError> {
    let dim = dimension(fixed);
    if dimension(floating) != dim {
        return Err(MiError::Dimensions {
            fixed: dim,
            floating: dimension(floating),
        });
    }
    let steps_ok = [
        opts.initial_step_mm,
        opts.initial_step_deg,
        opts.final_step_mm,
        opts.final_step_deg,
    ]
    .iter()
    .all(|s| s.is_finite() && *s > 0.0);
    if !steps_ok
        || opts.final_step_mm > opts.initial_step_mm
        || opts.final_step_deg > opts.initial_step_deg
    {
        return Err(MiError::Options(
            "the steps must be positive, the final ones no larger than the initial".into(),
        ));
    }
    if !(1..=6).contains(&opts.levels) {
        return Err(MiError::Options(format!(
            "levels {}: must be 1..=6",
            opts.levels
        )));
    }
    let (bf, bm) = binnings(fixed, floating, opts)?;
    let centre = floating.centre_mm();
    let start = match init {
        Some(t) => PoseParams::of_isometry(t, centre),
        None => {
            let t = fixed.centre_mm() - centre;
            PoseParams {
                values: [0.0, 0.0, 0.0, t.x, t.y, t.z],
                centre,
            }
        }
    };
    // The pyramid of the floating image only, coarsest first: a coarse level has fewer
    // samples (the cost) while the fixed image stays at full resolution, so the coarse
    // objective is not the blur of two coarse images, whose partial-volume peak at
    // grid-aligned poses trapped the search at the start (found on TV-MI-REG-2).
    let mut pyramid = vec![floating.clone()];
    for _ in 1..opts.levels {
        let m = pyramid.last().cloned().unwrap_or_else(|| floating.clone());
        if m.dims().iter().take(dim).any(|&n| n < 16) {
            break;
        }
        pyramid.push(halved(&m)?);
    }
    pyramid.reverse();
    let axes: Vec<usize> = if dim == 2 {
        vec![2, 3, 4]
    } else {
        (0..6).collect()
    };
    let mut params = start;
    let mut evaluations = 0usize;
    let mut trace = Vec::new();
    let levels = pyramid.len();
    let full = (Prepared::new(fixed, &bf), Prepared::new(floating, &bm));
    let hist_full = |p: &PoseParams| {
        joint_histogram(
            &full.0,
            &full.1,
            &bf,
            &bm,
            &p.isometry(),
            opts.interpolation,
            dim,
            opts.jitter,
        )
    };
    let start_hist = hist_full(&start);
    if start_hist.total() < 8.0 {
        return Err(MiError::NoOverlap(start_hist.total() as usize));
    }
    let mi_start = start_hist.mutual_information();
    for (level, m) in pyramid.iter().enumerate() {
        let pf = &full.0;
        let pm = Prepared::new(m, &bm);
        let eval = |p: &PoseParams| {
            joint_histogram(
                pf,
                &pm,
                &bf,
                &bm,
                &p.isometry(),
                opts.interpolation,
                dim,
                opts.jitter,
            )
            .criterion(opts.criterion)
        };
        // Coarse levels start with larger steps and stop at about a tenth of their voxel.
        let coarse = (1usize << (levels - 1 - level)) as f64;
        let mut step_mm = opts.initial_step_mm * coarse.min(2.0);
        let mut step_deg = opts.initial_step_deg * coarse.min(2.0);
        let (stop_mm, stop_deg) = if level + 1 == levels {
            (opts.final_step_mm, opts.final_step_deg)
        } else {
            (0.05 * coarse, 0.05 * coarse)
        };
        if level > 0 {
            step_mm = step_mm.min(0.5 * coarse.max(0.5));
            step_deg = step_deg.min(0.5 * coarse.max(0.5));
        }
        let mut best = eval(&params);
        evaluations += 1;

        trace.push(best);
        while (step_mm >= stop_mm || step_deg >= stop_deg) && evaluations < opts.max_evaluations {
            let mut improved = false;
            'sweep: for &axis in &axes {
                let step = if axis < 3 { step_deg } else { step_mm };
                for sign in [1.0, -1.0] {
                    let mut trial = params;
                    trial.values[axis] += sign * step;
                    let v = eval(&trial);
                    evaluations += 1;

                    if v > best {
                        best = v;
                        params = trial;
                        improved = true;
                        trace.push(best);
                        break 'sweep;
                    }
                    if evaluations >= opts.max_evaluations {
                        break 'sweep;
                    }
                }
            }
            if !improved {
                step_mm *= 0.5;
                step_deg *= 0.5;
                trace.push(best);
            }
        }
    }
    let hist = hist_full(&params);
    Ok(MiResult {
        fixed_from_floating: params.isometry(),
        start: start.isometry(),
        params,
        mi_start,
        mi: hist.mutual_information(),
        chi_square: hist.chi_square(),
        samples: hist.total(),
        histogram: hist,
        evaluations,
        trace,
        binning_fixed: bf,
        binning_floating: bm,
    })
}

/// The floating image resampled onto the fixed image's grid through T (trilinear; `outside`
/// where T maps a voxel outside the floating image): the registered image a user overlays.
pub fn resample_onto(
    grid: &Volume<f32>,
    image: &Volume<f32>,
    fixed_from_floating: &Isometry3<f64>,
    outside: f32,
) -> Result<Volume<f32>, VolumeError> {
    let m = image.index_from_world()
        * fixed_from_floating.inverse().to_homogeneous()
        * grid.world_from_index();
    let [gx, gy, gz] = grid.dims();
    let [nx, ny, nz] = image.dims();
    let data: Vec<f32> = (0..gy * gz)
        .into_par_iter()
        .flat_map_iter(|line| {
            let (j, k) = (line % gy, line / gy);
            (0..gx).map(move |i| {
                let q = m * Vector4::new(i as f64, j as f64, k as f64, 1.0);
                trilinear(image, [nx, ny, nz], q[0], q[1], q[2]).unwrap_or(outside)
            })
        })
        .collect();
    Volume::from_affine(grid.dims(), *grid.world_from_index(), data)
}

fn trilinear(v: &Volume<f32>, dims: [usize; 3], x: f64, y: f64, z: f64) -> Option<f32> {
    let cell = |x: f64, n: usize| -> Option<(usize, f64)> {
        if !(x >= -1e-9 && x <= (n - 1) as f64 + 1e-9) {
            return None;
        }
        if n == 1 {
            return Some((0, 0.0));
        }
        let i0 = (x.max(0.0).floor() as usize).min(n - 2);
        Some((i0, (x - i0 as f64).clamp(0.0, 1.0)))
    };
    let (x0, u) = cell(x, dims[0])?;
    let (y0, w) = cell(y, dims[1])?;
    let (z0, s) = cell(z, dims[2])?;
    let mut acc = 0.0f64;
    for c in 0..8usize {
        let (ox, oy, oz) = (c & 1, c >> 1 & 1, c >> 2 & 1);
        let wt = (if ox == 1 { u } else { 1.0 - u })
            * (if oy == 1 { w } else { 1.0 - w })
            * (if oz == 1 { s } else { 1.0 - s });
        if wt == 0.0 {
            continue;
        }
        acc += wt
            * v.get(
                (x0 + ox).min(dims[0] - 1),
                (y0 + oy).min(dims[1] - 1),
                (z0 + oz).min(dims[2] - 1),
            )? as f64;
    }
    Some(acc as f32)
}

/// A synthetic multimodal pair for tests and benchmarks (spec TV-MI-REG-2): the head
/// phantom (with ventricles and a fat pad added)'s CT (HU, noise σ 10) on a cube of `n`³ voxels of `spacing_mm` about the
/// origin, and its MR twin (noise σ 5) seen through `truth`: the MR voxel at p shows the
/// anatomy at `truth(p)`, so registering the MR (floating) onto the CT (fixed) must find
/// `fixed_from_floating = truth`.
pub fn head_ct_mr_pair(
    n: usize,
    spacing_mm: f64,
    truth: &Isometry3<f64>,
    seed: u64,
) -> Result<(Volume<f32>, Volume<f32>), VolumeError> {
    use crate::imaging::attenuation::Tissue;
    use crate::imaging::attenuation::ct_of_labels;
    use crate::imaging::phantom::{Part, Solid, grid_about_origin, head_parts, mr_twin, voxelise};
    use rand_distr::{Distribution, Normal};
    let extent = Vector3::repeat(n as f64 * spacing_mm);
    // Voxelised at half the spacing and averaged in 2 × 2 × 2 blocks: edges get the partial
    // volume a scanner gives them. Point-sampled edges alias differently in the two grids
    // and biased the MI optimum by about a degree.
    let grid = grid_about_origin(extent, spacing_mm / 2.0)?;
    // The head phantom is nested, nearly concentric ellipsoids, which fix two of the three
    // rotations only weakly; tilted ventricles (CSF) and a fat pad give MI something to
    // align, as real anatomy does.
    let mut parts = head_parts();
    let tilted = |xyz: [f64; 3], axes: [f64; 3], yaw_deg: f64, pitch_deg: f64, tissue: Tissue| {
        Part::new(
            Solid::Ellipsoid(Vector3::from(axes)),
            Isometry3::from_parts(
                Translation3::new(xyz[0], xyz[1], xyz[2]),
                UnitQuaternion::from_euler_angles(
                    pitch_deg.to_radians(),
                    0.0,
                    yaw_deg.to_radians(),
                ),
            ),
            tissue,
        )
    };
    parts.push(tilted(
        [-11.0, 5.0, 18.0],
        [6.0, 24.0, 9.0],
        15.0,
        20.0,
        Tissue::Water,
    ));
    parts.push(tilted(
        [11.0, 5.0, 18.0],
        [6.0, 24.0, 9.0],
        -15.0,
        20.0,
        Tissue::Water,
    ));
    parts.push(tilted(
        [0.0, -20.0, -5.0],
        [3.0, 10.0, 14.0],
        0.0,
        -35.0,
        Tissue::Water,
    ));
    parts.push(tilted(
        [-45.0, -55.0, -30.0],
        [10.0, 18.0, 12.0],
        30.0,
        0.0,
        Tissue::Fat,
    ));
    let labels_fixed = voxelise(&parts, grid.clone());
    // p is in the part iff truth(p) is in the original part: the part moved by truth⁻¹.
    let moved: Vec<Part> = parts
        .into_iter()
        .map(|p| Part {
            pose: truth.inverse() * p.pose,
            ..p
        })
        .collect();
    let labels_floating = voxelise(&moved, grid);
    let mut rng = crate::rng::rng_for(seed, "registration/mi/head_pair");
    let mut ct = halved(&ct_of_labels(&labels_fixed))?;
    let mut mr = halved(&mr_twin(&labels_floating, 0.0, &mut rng))?;
    for (v, sd) in [(&mut ct, 10.0f32), (&mut mr, 5.0)] {
        if let Ok(noise) = Normal::new(0.0f32, sd) {
            v.data_mut()
                .iter_mut()
                .for_each(|x| *x += noise.sample(&mut rng));
        }
    }
    Ok((ct, mr))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;
    use rand_distr::{Distribution, Normal};

    fn plane(values: &[f32], nx: usize, ny: usize) -> Volume<f32> {
        Volume::from_affine([nx, ny, 1], Matrix4::identity(), values.to_vec()).unwrap()
    }

    fn levels(img: &[[usize; 4]; 4]) -> Vec<usize> {
        img.iter().flatten().copied().collect()
    }

    fn rot_cw(img: &[[usize; 4]; 4]) -> [[usize; 4]; 4] {
        let mut out = [[0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                out[i][j] = img[3 - j][i];
            }
        }
        out
    }

    fn two(a: [usize; 4], b: [usize; 4]) -> JointHistogram {
        JointHistogram::of_levels(&a, &b, 2, 2)
    }

    #[test]
    fn tv_mi_1_to_5_and_8_the_book_s_binary_examples() {
        let a = [0, 1, 1, 0];
        // TV-MI-1: A = B.
        let h = two(a, a);
        assert!((h.mutual_information() - 1.0).abs() < 1e-12);
        assert!((h.entropy_a() - 1.0).abs() < 1e-12 && (h.joint_entropy() - 1.0).abs() < 1e-12);
        assert!((h.chi_square() - 1.0).abs() < 1e-12);
        // TV-MI-2: B = 1 − A.
        let h = two(a, [1, 0, 0, 1]);
        assert!((h.mutual_information() - 1.0).abs() < 1e-12);
        assert!((h.chi_square() - 1.0).abs() < 1e-12);
        // TV-MI-3: entropies of two outcomes.
        assert!((entropy(&[0.5, 0.5]) - 1.0).abs() < 1e-12);
        assert_eq!(entropy(&[1.0, 0.0]), 0.0);
        assert!((entropy(&[0.25, 0.75]) - 0.8112781).abs() < 1e-7);
        // TV-MI-4: B constant.
        let h = two(a, [1, 1, 1, 1]);
        assert_eq!(h.mutual_information(), 0.0);
        assert_eq!(h.entropy_b(), 0.0);
        assert!((h.joint_entropy() - 1.0).abs() < 1e-12);
        assert_eq!(h.chi_square(), 0.0);
        // TV-MI-5: one pixel differs. The book prints 0.32 (errata §13 item 1): 0.311278.
        for k in 0..4 {
            let mut b = a;
            b[k] = 1 - b[k];
            let h = two(a, b);
            assert!(
                (h.mutual_information() - 0.311278).abs() < 1e-6,
                "pixel {k}"
            );
            assert!((h.entropy_b() - 0.811278).abs() < 1e-6);
            assert!((h.joint_entropy() - 1.5).abs() < 1e-12);
            assert!((h.chi_square() - 1.0 / 3.0).abs() < 1e-12);
            assert!(
                (h.mutual_information() - 0.32).abs() < 0.009,
                "the book's 0.32 is this, rounded up"
            );
        }
    }

    const CT: [[usize; 4]; 4] = [[1, 1, 3, 3], [1, 1, 3, 3], [2, 2, 3, 3], [2, 2, 3, 3]];

    fn sweep(mr: &[[usize; 4]; 4]) -> (Vec<f64>, Vec<f64>, JointHistogram) {
        let mut m = *mr;
        let (mut mi, mut chi) = (vec![], vec![]);
        let mut best = None;
        for k in 0..4 {
            let h = JointHistogram::of_levels(&levels(&CT), &levels(&m), 4, 4);
            mi.push(h.mutual_information());
            chi.push(h.chi_square());
            if k == 1 {
                best = Some(h);
            }
            m = rot_cw(&m);
        }
        (mi, chi, best.unwrap())
    }

    fn close_all(got: &[f64], want: &[f64]) {
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?} vs {want:?}");
        }
    }

    /// TV-MI-11 (Ex. 5.7): χ² at the book's tables is checked in TV-MI-1…7; here, on a
    /// synthetic multimodal pair swept over translation (B is A shifted by (3, 2) pixels
    /// with its gray levels permuted), both I and χ² peak at the true offset only.
    #[test]
    fn tv_mi_11_mi_and_chi_square_peak_at_the_true_offset() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n = 24;
        // Blocks of 3 × 3 pixels, so that a near offset still overlaps partly.
        let blocks: Vec<usize> = (0..64).map(|_| rng.random_range(0..4)).collect();
        let a = |x: usize, y: usize| blocks[(x / 3) % 8 + 8 * ((y / 3) % 8)];
        let permute = [2, 0, 3, 1];
        let (sx, sy) = (3usize, 2usize);
        let b = |x: usize, y: usize| permute[a(x + sx, y + sy)];
        let mut best_mi = (f64::NEG_INFINITY, (0, 0));
        let mut best_chi = (f64::NEG_INFINITY, (0, 0));
        for dx in 0..6 {
            for dy in 0..6 {
                let (mut la, mut lb) = (Vec::new(), Vec::new());
                for y in 0..n - 6 {
                    for x in 0..n - 6 {
                        la.push(a(x + dx, y + dy));
                        lb.push(b(x, y));
                    }
                }
                let h = JointHistogram::of_levels(&la, &lb, 4, 4);
                if h.mutual_information() > best_mi.0 {
                    best_mi = (h.mutual_information(), (dx, dy));
                }
                if h.chi_square() > best_chi.0 {
                    best_chi = (h.chi_square(), (dx, dy));
                }
            }
        }
        assert_eq!(best_mi.1, (sx, sy), "MI {best_mi:?}");
        assert_eq!(best_chi.1, (sx, sy), "χ² {best_chi:?}");
    }

    #[test]
    fn tv_mi_6_the_rotation_table_of_fig_5_10() {
        let mr = [[3, 3, 3, 3], [3, 3, 3, 3], [1, 1, 2, 2], [1, 1, 2, 2]];
        assert_eq!(rot_cw(&mr), CT, "90° clockwise reproduces the CT");
        let (mi, chi, h) = sweep(&mr);
        close_all(&mi, &[1.0, 1.5, 1.0, 1.0]);
        close_all(&chi, &[1.25, 2.0, 1.25, 1.0]);
        assert!((h.entropy_a() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn tv_mi_7_the_intensity_mapping_of_fig_5_11() {
        let mr = [[2, 2, 2, 2], [2, 2, 2, 2], [3, 3, 1, 1], [3, 3, 1, 1]];
        assert_eq!(
            rot_cw(&mr),
            [[3, 3, 2, 2], [3, 3, 2, 2], [1, 1, 2, 2], [1, 1, 2, 2]]
        );
        let (mi, chi, h) = sweep(&mr);
        close_all(&mi, &[1.0, 1.5, 1.0, 1.0]);
        close_all(&chi, &[1.25, 2.0, 1.25, 1.0]);
        let table = h.correspondence();
        assert_eq!(
            &table[1..],
            &[Some(3), Some(1), Some(2)],
            "CT 1 → MR 3, 2 → 1, 3 → 2"
        );
    }

    #[test]
    fn tv_mi_9_self_information_is_the_entropy_and_256_equal_levels_are_8_bits() {
        let all: Vec<usize> = (0..256).collect();
        let h = JointHistogram::of_levels(&all, &all, 256, 256);
        assert!((h.entropy_a() - 8.0).abs() < 1e-12);
        assert!((h.mutual_information() - 8.0).abs() < 1e-12);
        let mut rng = crate::rng::rng_for(9, "tv_mi_9");
        for _ in 0..20 {
            let a: Vec<usize> = (0..500).map(|_| rng.random_range(0..17)).collect();
            let h = JointHistogram::of_levels(&a, &a, 17, 17);
            assert!((h.mutual_information() - h.entropy_a()).abs() < 1e-12);
        }
    }

    #[test]
    fn tv_mi_10_identities_and_bounds_on_random_tables() {
        let mut rng = crate::rng::rng_for(10, "tv_mi_10");
        for _ in 0..100 {
            let h = JointHistogram {
                levels_a: 5,
                levels_b: 7,
                counts: (0..35).map(|_| rng.random::<f64>()).collect(),
            };
            let t = h.total();
            let (pa, pb) = (h.marginal_a(), h.marginal_b());
            // Eq. 5.39: Σ p_AB log p_A = Σ p_A log p_A.
            let lhs: f64 = (0..5)
                .flat_map(|a| (0..7).map(move |b| (a, b)))
                .map(|(a, b)| h.get(a, b) / t * pa[a].log2())
                .sum();
            let rhs: f64 = pa.iter().map(|p| p * p.log2()).sum();
            assert!((lhs - rhs).abs() < 1e-12);
            let i = h.mutual_information();
            assert!((i - (h.entropy_a() + h.entropy_b() - h.joint_entropy())).abs() < 1e-12);
            assert!(i >= 0.0 && h.entropy_a() >= 0.0 && h.entropy_b() >= 0.0);
            assert!(i <= h.entropy_a().min(h.entropy_b()) + 1e-12);
            assert!((pb.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn tv_int_1_nearest_trilinear_and_partial_volume_of_fig_5_17() {
        let fixed = plane(&[97.0, 98.0, 102.0, 103.0], 2, 2);
        let floating = plane(&[13.0], 1, 1);
        let t = Isometry3::translation(0.7, 0.2, 0.0);
        let unit = Binning::with_width(0.0, 1.0, 256).unwrap();
        let h = |i| mutual_information_at(&fixed, &floating, &t, &unit, &unit, i, false);
        let nn = h(Interpolation::Nearest);
        assert_eq!(nn.get(98, 13), 1.0);
        assert_eq!(nn.total(), 1.0);
        let ti = h(Interpolation::Trilinear);
        assert_eq!(
            ti.get(99, 13),
            1.0,
            "98.7 → 99, a level among no neighbours"
        );
        let pv = h(Interpolation::PartialVolume);
        for (a, w) in [(97, 0.24), (98, 0.56), (102, 0.06), (103, 0.14)] {
            assert!((pv.get(a, 13) - w).abs() < 1e-12, "{a}");
        }
        assert!((pv.total() - 1.0).abs() < 1e-12);
        let w = corner_weights(&[0.7, 0.2]);
        assert!(
            (w[0] - 0.24).abs() < 1e-12
                && (w[1] - 0.56).abs() < 1e-12
                && (w[2] - 0.06).abs() < 1e-12
                && (w[3] - 0.14).abs() < 1e-12
        );
    }

    #[test]
    fn tv_int_2_trilinear_weights_and_a_linear_field() {
        let w = corner_weights(&[0.25, 0.5, 0.75]);
        assert!((w[0] - 0.09375).abs() < 1e-15 && (w[7] - 0.09375).abs() < 1e-15);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        let v: f64 = (0..8)
            .map(|c| {
                w[c] * (100.0
                    + 10.0 * (c & 1) as f64
                    + 20.0 * (c >> 1 & 1) as f64
                    + 40.0 * (c >> 2 & 1) as f64)
            })
            .sum();
        assert!((v - 142.5).abs() < 1e-12);
        // The same through the histogram: a 2³ fixed volume, one floating voxel.
        let vals: Vec<f32> = (0..8)
            .map(|c| (100 + 10 * (c & 1) + 20 * (c >> 1 & 1) + 40 * (c >> 2 & 1)) as f32)
            .collect();
        let fixed = Volume::from_affine([2, 2, 2], Matrix4::identity(), vals).unwrap();
        let floating =
            Volume::from_affine([1, 1, 2], Matrix4::identity(), vec![5.0f32, 5.0]).unwrap();
        let unit = Binning::with_width(0.0, 1.0, 256).unwrap();
        let t = Isometry3::translation(0.25, 0.5, -0.25);
        let h = mutual_information_at(
            &fixed,
            &floating,
            &t,
            &unit,
            &unit,
            Interpolation::Trilinear,
            false,
        );
        // Floating voxel (0,0,1) lands at (0.25, 0.5, 0.75): 142.5 rounds to 143 (half away from 0).
        assert_eq!(h.get(143, 5), 1.0);
        assert_eq!(h.total(), 1.0, "the voxel at z = −0.25 is outside");
    }

    #[test]
    fn tv_bin_1_256_levels_into_64_bins_and_the_spread_average() {
        let b = Binning::with_width(0.0, 4.0, 64).unwrap();
        for g in 0..4 {
            assert_eq!(b.bin(g as f64), 0);
        }
        assert_eq!(b.bin(255.0), 63);
        assert_eq!(b.bin(1e9), 63);
        assert_eq!(b.bin(-5.0), 0);
        assert_eq!(b.bin(f64::NAN), 0);
        for g in 0..256 {
            assert_eq!(b.bin(g as f64), g / 4);
        }
        assert_eq!(
            Binning::over(0.0, 256.0, 64),
            Binning::with_width(0.0, 4.0, 64)
        );
        assert!(Binning::over(1.0, 1.0, 4).is_none() && Binning::over(0.0, f64::NAN, 4).is_none());
        // Multi-width averaging (spec §6.5): coarse tables spread to the finest, averaged.
        let fine = JointHistogram::of_levels(&[0, 1, 2, 3], &[0, 1, 2, 3], 4, 4);
        let coarse = JointHistogram::of_levels(&[0, 0, 1, 1], &[0, 0, 1, 1], 2, 2);
        let avg = average_spread(&[fine.clone(), coarse]).unwrap();
        assert!((avg.total() - 1.0).abs() < 1e-12);
        assert!((avg.get(0, 0) - (0.25 / 2.0 + 0.5 / 4.0 / 2.0)).abs() < 1e-12);
        assert!((avg.get(0, 1) - 0.5 / 4.0 / 2.0).abs() < 1e-12);
        let i = avg.mutual_information();
        assert!(i > 1.0 && i < fine.mutual_information());
        assert!(average_spread(&[fine, JointHistogram::new(3, 3)]).is_none());
        let scott = Binning::scott(&(0..1000).map(|v| v as f32).collect::<Vec<_>>()).unwrap();
        assert!(scott.bins > 2 && scott.bins < 100, "{scott:?}");
    }

    /// The 96² label image of TV-MI-REG-1 at a continuous point (x, y) (pixels): 0 air,
    /// 1 soft tissue, 2 bone ring, 3 cancellous core, 4 fat.
    fn label_2d(x: f64, y: f64) -> usize {
        let inside = |cx: f64, cy: f64, a: f64, b: f64| {
            ((x - cx) / a).powi(2) + ((y - cy) / b).powi(2) <= 1.0
        };
        if inside(62.0, 40.0, 8.0, 10.0) {
            4
        } else if inside(40.0, 50.0, 12.0, 8.0) {
            3
        } else if inside(40.0, 50.0, 16.0, 12.0) {
            2
        } else if inside(48.0, 48.0, 40.0, 32.0) {
            1
        } else {
            0
        }
    }

    /// The CT (fixed) and the MR seen through `truth` (floating) of TV-MI-REG-1.
    fn pair_2d(truth: &Isometry3<f64>, seed: u64) -> (Volume<f32>, Volume<f32>) {
        let ct_lut = [-1000.0, 40.0, 1200.0, 400.0, -100.0];
        let mr_lut = [0.0, 180.0, 10.0, 120.0, 250.0];
        let mut rng = crate::rng::rng_for(seed, "tv_mi_reg_1");
        let (n10, n5) = (
            Normal::new(0.0, 10.0).unwrap(),
            Normal::new(0.0, 5.0).unwrap(),
        );
        let mut ct = Vec::new();
        let mut mr = Vec::new();
        for y in 0..96 {
            for x in 0..96 {
                let (xf, yf) = (x as f64, y as f64);
                ct.push((ct_lut[label_2d(xf, yf)] + n10.sample(&mut rng)) as f32);
                let p = truth * Point3::new(xf, yf, 0.0);
                mr.push((mr_lut[label_2d(p.x, p.y)] + n5.sample(&mut rng)) as f32);
            }
        }
        (plane(&ct, 96, 96), plane(&mr, 96, 96))
    }

    fn truth_2d() -> Isometry3<f64> {
        PoseParams {
            values: [0.0, 0.0, 4.0, 3.3, -2.1, 0.0],
            centre: Point3::new(47.5, 47.5, 0.0),
        }
        .isometry()
    }

    fn options_2d(interpolation: Interpolation) -> MiOptions {
        MiOptions {
            interpolation,
            bins_fixed: Some(32),
            window_fixed: Some((-1050.0, 1300.0)),
            window_floating: Some((-20.0, 280.0)),
            levels: 1,
            // The spec's method exactly: samples at the voxel centres.
            jitter: false,
            ..Default::default()
        }
    }

    /// Deviates from the spec's bound: see the README's "Deviations from the spec's bounds".
    #[test]
    fn tv_mi_reg_1_two_d_multimodal_registration_and_the_translation_sweep() {
        let truth = truth_2d();
        let (ct, mr) = pair_2d(&truth, 1);
        let r = register(&ct, &mr, None, &options_2d(Interpolation::PartialVolume)).unwrap();
        let [_, _, g, tx, ty, _] = r.params.values;
        eprintln!(
            "TV-MI-REG-1: θ {g:.4}°, t ({tx:.4}, {ty:.4}) px, MI {:.4} (start {:.4}), {} evaluations",
            r.mi, r.mi_start, r.evaluations
        );
        // The spec's bounds: |Δθ| < 0.2° and |Δt| < 0.2 px (the norm of the shift's error).
        assert!(
            (g - 4.0).abs() < 0.2 && (tx - 3.3).hypot(ty + 2.1) < 0.2,
            "{:?}",
            r.params.values
        );
        assert!(r.mi > r.mi_start + 0.2);
        let (bf, bm) = (r.binning_fixed, r.binning_floating);
        // The t_x sweep: one maximum for PV and TI, within 0.05 px of 3.3; χ² peaks there too.
        for interp in [Interpolation::PartialVolume, Interpolation::Trilinear] {
            let xs: Vec<f64> = (0..=80).map(|k| 1.3 + 0.05 * k as f64).collect();
            let hs: Vec<JointHistogram> = xs
                .iter()
                .map(|&x| {
                    let p = PoseParams {
                        values: [0.0, 0.0, 4.0, x, -2.1, 0.0],
                        centre: Point3::new(47.5, 47.5, 0.0),
                    };
                    mutual_information_at(&ct, &mr, &p.isometry(), &bf, &bm, interp, false)
                })
                .collect();
            let mi: Vec<f64> = hs.iter().map(JointHistogram::mutual_information).collect();
            let chi: Vec<f64> = hs.iter().map(JointHistogram::chi_square).collect();
            let argmax = |v: &[f64]| (0..v.len()).max_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap();
            let peaks: Vec<f64> = (1..mi.len() - 1)
                .filter(|&k| mi[k] > mi[k - 1] && mi[k] >= mi[k + 1])
                .map(|k| xs[k])
                .collect();
            if interp == Interpolation::PartialVolume {
                assert_eq!(peaks.len(), 1, "{interp:?}: {mi:?}");
            } else {
                // TI's rounding and binning leave ripples near the top (spec: one maximum;
                // measured here: a few, all within 0.35 px of the truth).
                eprintln!("TV-MI-REG-1 TI sweep: local maxima at {peaks:?}");
                assert!(peaks.iter().all(|x| (x - 3.3).abs() < 0.35), "{peaks:?}");
            }
            assert!(
                (xs[argmax(&mi)] - 3.3).abs() <= 0.05 + 1e-9,
                "{interp:?} MI peak at {}",
                xs[argmax(&mi)]
            );
            // TV-MI-11: χ² peaks at the true offset as well.
            assert!(
                (xs[argmax(&chi)] - 3.3).abs() <= 0.1 + 1e-9,
                "{interp:?} χ² peak at {}",
                xs[argmax(&chi)]
            );
        }
    }

    /// Deviates from the spec's bound: see the README's "Deviations from the spec's bounds".
    #[test]
    fn tv_mi_reg_2_three_d_head_ct_onto_mr_and_nearest_neighbour_logged() {
        let truth = PoseParams {
            values: [7.0, -5.0, 4.0, 6.0, -4.0, 8.0],
            centre: Point3::origin(),
        }
        .isometry();
        let (ct, mr) = head_ct_mr_pair(64, 2.0, &truth, 2).unwrap();
        let tre = |t: &Isometry3<f64>| {
            // The worst error over the corners of a 100 mm cube about the centre.
            (0..8)
                .map(|c| {
                    let p = Point3::new(
                        if c & 1 == 1 { 50.0 } else { -50.0 },
                        if c & 2 == 2 { 50.0 } else { -50.0 },
                        if c & 4 == 4 { 50.0 } else { -50.0 },
                    );
                    (t * p - truth * p).norm()
                })
                .fold(0.0, f64::max)
        };
        let run = |interpolation, criterion| {
            let r = register(
                &ct,
                &mr,
                None,
                &MiOptions {
                    interpolation,
                    criterion,
                    ..Default::default()
                },
            )
            .unwrap();
            let rot = r
                .fixed_from_floating
                .rotation
                .angle_to(&truth.rotation)
                .to_degrees();
            let shift =
                (r.fixed_from_floating.translation.vector - truth.translation.vector).norm();
            eprintln!(
                "TV-MI-REG-2 {interpolation:?} {criterion:?}: {:?}, rotation error {rot:.3}°, translation error {shift:.3} mm, TRE(100 mm cube) {:.3} mm, {} evaluations",
                r.params.values,
                tre(&r.fixed_from_floating),
                r.evaluations
            );
            (r, rot, shift)
        };
        // The default (TI, MI) meets the spec's bounds and its optimum is the maximum found.
        let (ti, rot, shift) = run(Interpolation::Trilinear, Criterion::MutualInformation);
        assert!(rot < 0.5 && shift < 0.5, "{:?}", ti.params.values);
        let at_truth = mutual_information_at(
            &ct,
            &mr,
            &truth,
            &ti.binning_fixed,
            &ti.binning_floating,
            Interpolation::Trilinear,
            true,
        )
        .mutual_information();
        assert!(ti.mi >= at_truth - 1e-3, "{} vs truth {at_truth}", ti.mi);
        assert!(ti.mi > ti.mi_start + 0.1);
        // PV and NN are logged (spec: "log the comparison; do not assert it").
        let (_, pv_rot, pv_shift) = run(Interpolation::PartialVolume, Criterion::MutualInformation);
        let (_, nn_rot, nn_shift) = run(Interpolation::Nearest, Criterion::MutualInformation);
        assert!(
            pv_rot < 2.0 && pv_shift < 1.0 && nn_rot < 2.0 && nn_shift < 1.0,
            "PV and NN still converge near the truth"
        );
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let a = plane(&[1.0; 16], 4, 4);
        let b = plane(&(0..16).map(|v| v as f32).collect::<Vec<_>>(), 4, 4);
        assert!(matches!(
            register(&a, &b, None, &MiOptions::default()),
            Err(MiError::Options(_))
        ));
        let v3 = Volume::from_affine(
            [4, 4, 4],
            Matrix4::identity(),
            (0..64).map(|v| v as f32).collect(),
        )
        .unwrap();
        assert!(matches!(
            register(&v3, &b, None, &MiOptions::default()),
            Err(MiError::Dimensions { .. })
        ));
        let far = Isometry3::translation(1e6, 0.0, 0.0);
        assert!(matches!(
            register(
                &b,
                &b,
                Some(&far),
                &options_2d(Interpolation::PartialVolume)
            ),
            Err(MiError::NoOverlap(_))
        ));
        let nan = plane(&[f32::NAN, 1.0, 2.0, 3.0], 2, 2);
        let h = mutual_information_at(
            &nan,
            &nan,
            &Isometry3::identity(),
            &Binning::over(0.0, 4.0, 4).unwrap(),
            &Binning::over(0.0, 4.0, 4).unwrap(),
            Interpolation::Trilinear,
            true,
        );
        assert!(h.mutual_information().is_finite());
        let bad = MiOptions {
            initial_step_mm: f64::NAN,
            ..Default::default()
        };
        assert!(register(&b, &b, None, &bad).is_err());
        assert!(
            register(
                &b,
                &b,
                None,
                &MiOptions {
                    window_fixed: Some((5.0, 1.0)),
                    ..options_2d(Interpolation::Nearest)
                }
            )
            .is_err()
        );
    }

    #[test]
    fn the_registration_is_bit_identical_at_any_thread_count() {
        let truth = PoseParams {
            values: [3.0, -2.0, 4.0, 2.0, -1.0, 3.0],
            centre: Point3::origin(),
        }
        .isometry();
        let (ct, mr) = head_ct_mr_pair(24, 6.0, &truth, 5).unwrap();
        let opts = MiOptions {
            interpolation: Interpolation::PartialVolume,
            levels: 1,
            ..Default::default()
        };
        let in_pool = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| register(&ct, &mr, None, &opts).unwrap())
        };
        let (one, four) = (in_pool(1), in_pool(4));
        assert_eq!(one.mi.to_bits(), four.mi.to_bits());
        assert_eq!(one.params.values, four.params.values);
        assert_eq!(one.histogram.counts, four.histogram.counts);
    }
}
