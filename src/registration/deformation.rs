//! Image deformation (book §5.5, Examples 5.7–5.8, Ex. 5.8; spec registration.md §7):
//! bilinear interpolation of shifts on a regular grid (§5.5.1), the global least-squares
//! bivariate cubic the book calls "cubic spline interpolation" (§5.5.2, eqs. 5.20–5.24;
//! errata §13 item 6: it is neither), thin-plate splines with the valid kernels (§5.5.3,
//! eqs. 5.25–5.27; errata item 3: the book's r² kernel is degenerate), and elastic
//! registration by template matching with the book's normalised correlation (§5.5.4,
//! eq. 5.28) feeding a 2-D TPS.

use nalgebra::{DMatrix, DVector, Vector2};

/// Why a deformation cannot be fitted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DeformError {
    /// The system is singular or under-determined.
    #[error("the fit is under-determined or singular: rank {rank} of {unknowns}{hint}")]
    Singular {
        /// The numerical rank.
        rank: usize,
        /// The unknowns.
        unknowns: usize,
        /// What to do.
        hint: &'static str,
    },
    /// Bad input (counts, non-finite values).
    #[error("{0}")]
    Input(String),
}

/// A scalar field on a regular grid, bilinear inside the cells (book §5.5.1, spec §7.1),
/// clamped to the nearest cell outside.
#[derive(Clone, Debug, PartialEq)]
pub struct BilinearGrid {
    /// The position of node (0, 0).
    pub origin: Vector2<f64>,
    /// The node spacing along x and y.
    pub spacing: Vector2<f64>,
    /// Nodes along x and y (each ≥ 2).
    pub nodes: [usize; 2],
    /// Node values, x fastest.
    pub values: Vec<f64>,
}

impl BilinearGrid {
    /// The interpolated value at p (NaN if the grid's values do not fill its nodes).
    pub fn at(&self, p: &Vector2<f64>) -> f64 {
        let [nx, ny] = self.nodes;
        if nx == 0 || ny == 0 || self.values.len() != nx * ny {
            return f64::NAN;
        }
        let cell = |x: f64, n: usize| {
            let x = if x.is_finite() {
                x.clamp(0.0, (n - 1) as f64)
            } else {
                0.0
            };
            let i = (x.floor() as usize).min(n.saturating_sub(2));
            (i, (x - i as f64).clamp(0.0, 1.0))
        };
        let q = (p - self.origin).component_div(&self.spacing);
        let (i, xi) = cell(q.x, nx);
        let (j, eta) = cell(q.y, ny);
        let v = |a: usize, b: usize| self.values[(i + a).min(nx - 1) + nx * (j + b).min(ny - 1)];
        (1.0 - xi) * (1.0 - eta) * v(0, 0)
            + xi * (1.0 - eta) * v(1, 0)
            + (1.0 - xi) * eta * v(0, 1)
            + xi * eta * v(1, 1)
    }
}

/// The ten cubic monomials of spec §7.2, in its order.
fn cubic_basis(x: f64, y: f64) -> [f64; 10] {
    [
        1.0,
        x,
        y,
        x * y,
        x * x,
        y * y,
        x * x * y,
        x * y * y,
        x * x * x,
        y * y * y,
    ]
}

/// The exponents (of x, y) of [`cubic_basis`].
const CUBIC_EXPONENTS: [(usize, usize); 10] = [
    (0, 0),
    (1, 0),
    (0, 1),
    (1, 1),
    (2, 0),
    (0, 2),
    (2, 1),
    (1, 2),
    (3, 0),
    (0, 3),
];

/// The book's "Gaussian least squares" map (§5.5.2): `F(x, y) = (a·φ, b·φ)` over the ten
/// cubic monomials, fitted to landmark pairs in normalised coordinates (spec §7.2).
#[derive(Clone, Debug, PartialEq)]
pub struct Poly3LeastSquares {
    centre: Vector2<f64>,
    scale: f64,
    a: [f64; 10],
    b: [f64; 10],
}

impl Poly3LeastSquares {
    /// Fits F with F(from_i) ≈ to_i. At least 10 points in general position.
    pub fn fit(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Result<Self, DeformError> {
        check_pairs(from, to)?;
        let n = from.len() as f64;
        let centre = from.iter().sum::<Vector2<f64>>() / n;
        let scale = from.iter().map(|p| (p - centre).amax()).fold(0.0, f64::max);
        let scale = if scale > 0.0 { scale } else { 1.0 };
        let v = DMatrix::from_fn(from.len(), 10, |r, c| {
            let q = (from[r] - centre) / scale;
            cubic_basis(q.x, q.y)[c]
        });
        let svd = v.clone().svd(true, true);
        let smax = svd.singular_values.max();
        let rank = svd
            .singular_values
            .iter()
            .filter(|s| **s > 1e-10 * smax)
            .count();
        if rank < 10 {
            return Err(DeformError::Singular {
                rank,
                unknowns: 10,
                hint: ": the cubic needs at least 10 landmarks in general position (a 4 × 4 grid, not 3 × 3)",
            });
        }
        let qr = v.qr();
        let solve = |rhs: DVector<f64>| -> Result<[f64; 10], DeformError> {
            let x = qr
                .r()
                .solve_upper_triangular(&(qr.q().transpose() * rhs))
                .ok_or(DeformError::Singular {
                    rank,
                    unknowns: 10,
                    hint: "",
                })?;
            let mut out = [0.0; 10];
            out.copy_from_slice(x.as_slice());
            Ok(out)
        };
        let a = solve(DVector::from_iterator(to.len(), to.iter().map(|p| p.x)))?;
        let b = solve(DVector::from_iterator(to.len(), to.iter().map(|p| p.y)))?;
        Ok(Self {
            centre,
            scale,
            a,
            b,
        })
    }

    /// F(p).
    pub fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let q = (p - self.centre) / self.scale;
        let phi = cubic_basis(q.x, q.y);
        Vector2::new(
            self.a.iter().zip(&phi).map(|(c, f)| c * f).sum(),
            self.b.iter().zip(&phi).map(|(c, f)| c * f).sum(),
        )
    }

    /// The coefficients (a, b) over the raw monomials of spec §7.2 (original units),
    /// expanded exactly from the normalised fit.
    pub fn coefficients(&self) -> ([f64; 10], [f64; 10]) {
        let binom = |n: usize, k: usize| -> f64 {
            (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
        };
        let expand = |c: &[f64; 10]| {
            let mut raw = [0.0; 10];
            for (coef, &(i, j)) in c.iter().zip(&CUBIC_EXPONENTS) {
                // ((x − cx)/s)^i ((y − cy)/s)^j, expanded.
                let f = coef / self.scale.powi((i + j) as i32);
                for k in 0..=i {
                    for l in 0..=j {
                        let term = f
                            * binom(i, k)
                            * (-self.centre.x).powi((i - k) as i32)
                            * binom(j, l)
                            * (-self.centre.y).powi((j - l) as i32);
                        if let Some(idx) = CUBIC_EXPONENTS.iter().position(|&e| e == (k, l)) {
                            raw[idx] += term;
                        }
                    }
                }
            }
            raw
        };
        (expand(&self.a), expand(&self.b))
    }
}

fn check_pairs(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Result<(), DeformError> {
    if from.len() != to.len() {
        return Err(DeformError::Input(format!(
            "{} source points but {} targets",
            from.len(),
            to.len()
        )));
    }
    if from
        .iter()
        .chain(to)
        .any(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(DeformError::Input(
            "a landmark has a non-finite coordinate".into(),
        ));
    }
    Ok(())
}

/// The radial kernels of spec §7.3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// `r² ln r`, the 2-D thin-plate kernel (Bookstein), U(0) = 0.
    R2LnR,
    /// `r`, the 3-D biharmonic kernel.
    R,
    /// `|r|³`, the 1-D natural cubic spline.
    R3,
    /// `r²`, the book's literal choice: degenerate with the affine part (errata §13 item 3).
    R2,
}

impl Kernel {
    /// U(r).
    pub fn u(self, r: f64) -> f64 {
        match self {
            Kernel::R2LnR => {
                if r > 0.0 {
                    r * r * r.ln()
                } else {
                    0.0
                }
            }
            Kernel::R => r,
            Kernel::R3 => r * r * r,
            Kernel::R2 => r * r,
        }
    }
}

/// A thin-plate spline in D dimensions with M outputs (book §5.5.3, eqs. 5.25–5.27; spec
/// §7.3): `f(p) = Σ w_i U(‖p − p_i‖) + a₀ + a·p`, the weights orthogonal to the affine part.
#[derive(Clone, Debug, PartialEq)]
pub struct ThinPlateSpline<const D: usize> {
    /// The kernel.
    pub kernel: Kernel,
    /// The control points.
    pub points: Vec<[f64; D]>,
    /// The weights, N × M.
    pub weights: DMatrix<f64>,
    /// The affine part, (D + 1) × M (constant first), or None without it.
    pub affine: Option<DMatrix<f64>>,
}

fn distance<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// The TPS system `L = [K + λI, P; Pᵀ, 0]` of `points`, with the affine columns scaled to
/// the kernel block's size (a diagonal similarity that leaves the solution unchanged,
/// a_c = y_c · d_c, but keeps the system well conditioned in any length unit: kernel entries
/// grow like r² ln r while the affine block holds ones and coordinates); and the scales d.
fn tps_system<const D: usize>(
    points: &[[f64; D]],
    kernel: Kernel,
    with_affine: bool,
    smoothing: f64,
) -> (DMatrix<f64>, Vec<f64>) {
    let n = points.len();
    let extra = if with_affine { D + 1 } else { 0 };
    let size = n + extra;
    let mut l = DMatrix::zeros(size, size);
    for i in 0..n {
        for j in 0..i {
            let u = kernel.u(distance(&points[i], &points[j]));
            l[(i, j)] = u;
            l[(j, i)] = u;
        }
        l[(i, i)] = kernel.u(0.0) + smoothing;
    }
    let kmax = l.amax();
    let kmax = if kmax > 0.0 { kmax } else { 1.0 };
    let mut d = vec![1.0; extra];
    if with_affine {
        for (c, dc) in d.iter_mut().enumerate() {
            let col_max = if c == 0 {
                1.0
            } else {
                points.iter().map(|p| p[c - 1].abs()).fold(0.0, f64::max)
            };
            *dc = if col_max > 0.0 { kmax / col_max } else { 1.0 };
        }
        for i in 0..n {
            for c in 0..=D {
                let v = if c == 0 { 1.0 } else { points[i][c - 1] } * d[c];
                l[(i, n + c)] = v;
                l[(n + c, i)] = v;
            }
        }
    }
    (l, d)
}

/// The numerical rank of `l` (singular values above 1e-12 of the largest): the diagnosis
/// of a system that failed, computed only then (an SVD costs several LU solves).
fn numerical_rank(l: &DMatrix<f64>) -> usize {
    let sv = l.clone().svd(false, false).singular_values;
    let tol = 1e-12 * sv.max();
    sv.iter().filter(|s| **s > tol).count()
}

impl<const D: usize> ThinPlateSpline<D> {
    /// The structural checks of a fit, before any system is solved: finite inputs, no two
    /// control points at one place (their rows would be equal), and not the book's r²
    /// kernel with the affine part (always singular).
    fn check_inputs(
        points: &[[f64; D]],
        targets: &DMatrix<f64>,
        kernel: Kernel,
        with_affine: bool,
        smoothing: f64,
    ) -> Result<(), DeformError> {
        let n = points.len();
        if targets.nrows() != n || n == 0 {
            return Err(DeformError::Input(format!(
                "{n} control points but {} target rows",
                targets.nrows()
            )));
        }
        if points.iter().any(|p| !p.iter().all(|v| v.is_finite()))
            || !targets.iter().all(|v| v.is_finite())
            || !(smoothing >= 0.0 && smoothing.is_finite())
        {
            return Err(DeformError::Input(
                "a control point, target or the smoothing is not finite".into(),
            ));
        }
        // Coincident points: sorted along the first coordinate, compared with their
        // neighbours in that order within the extent's rounding.
        let extent = points
            .iter()
            .flat_map(|p| p.iter().map(|v| v.abs()))
            .fold(0.0f64, f64::max)
            .max(f64::MIN_POSITIVE);
        let close = 1e-12 * extent;
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| points[a][0].total_cmp(&points[b][0]));
        for (k, &a) in order.iter().enumerate() {
            for &b in &order[k + 1..] {
                if points[b][0] - points[a][0] > close {
                    break;
                }
                if distance(&points[a], &points[b]) <= close && smoothing == 0.0 {
                    return Err(DeformError::Input(format!(
                        "control points {} and {} are at the same place: an interpolating spline cannot take two values there (remove one, or smooth)",
                        a.min(b),
                        a.max(b)
                    )));
                }
            }
        }
        if with_affine && kernel == Kernel::R2 {
            let (l, _) = tps_system(points, kernel, with_affine, smoothing);
            return Err(DeformError::Singular {
                rank: numerical_rank(&l),
                unknowns: n + D + 1,
                hint: ": the book's r² kernel with the affine part is always singular; use r² ln r (2-D), r (3-D) or r³ (1-D)",
            });
        }
        Ok(())
    }

    /// Fits the spline through `targets` (N × M) at `points`. `smoothing` λ ≥ 0 adds λI to K
    /// (an approximating spline, spec §7.3 option [A]); 0 interpolates. The system is solved
    /// by LU with partial pivoting (backward stable, a third of a full-pivot solve and a
    /// small part of an SVD); a solve that fails, or whose residual is not at rounding level
    /// against the system's own scale, is reported with the system's numerical rank.
    pub fn fit(
        points: &[[f64; D]],
        targets: &DMatrix<f64>,
        kernel: Kernel,
        with_affine: bool,
        smoothing: f64,
    ) -> Result<Self, DeformError> {
        Self::check_inputs(points, targets, kernel, with_affine, smoothing)?;
        let n = points.len();
        let (l, d) = tps_system(points, kernel, with_affine, smoothing);
        let size = l.nrows();
        let mut rhs = DMatrix::zeros(size, targets.ncols());
        rhs.view_mut((0, 0), (n, targets.ncols()))
            .copy_from(targets);
        let singular = |l: &DMatrix<f64>| DeformError::Singular {
            rank: numerical_rank(l),
            unknowns: size,
            hint: match with_affine {
                false => {
                    ": without the affine part the kernel matrix must be invertible; add the affine part"
                }
                true => ": the control points must include D + 1 in general position",
            },
        };
        let sol = match l.clone().lu().solve(&rhs) {
            Some(x) if x.iter().all(|v| v.is_finite()) => x,
            _ => return Err(singular(&l)),
        };
        // Backward stability: the residual is at rounding level of ‖L‖‖x‖ unless the
        // elimination broke down on a (numerically) singular system.
        let residual = (&l * &sol - &rhs).amax();
        let scale = l.amax() * sol.amax() + rhs.amax();
        if !(residual <= 1e-8 * scale) {
            return Err(singular(&l));
        }
        Ok(Self {
            kernel,
            points: points.to_vec(),
            weights: sol.rows(0, n).into_owned(),
            affine: with_affine.then(|| {
                let mut a = sol.rows(n, D + 1).into_owned();
                for (c, dc) in d.iter().enumerate() {
                    a.row_mut(c).scale_mut(*dc);
                }
                a
            }),
        })
    }

    /// The leave-one-out errors of the spline [`Self::fit`] would give: for each control
    /// point k, `y_k − f⁽ᵏ⁾(p_k)` per output, where `f⁽ᵏ⁾` is the spline fitted without point
    /// k. By Rippa's identity (Adv. Comput. Math. 11, 1999) this is `c_k / (L⁻¹)_kk`, with c
    /// the solution of the full system L c = y and L⁻¹ its inverse: one inversion instead
    /// of N fits. It holds for the smoothed system too (λ sits on L's diagonal, which a
    /// left-out point's prediction never uses).
    pub fn leave_one_out(
        points: &[[f64; D]],
        targets: &DMatrix<f64>,
        kernel: Kernel,
        with_affine: bool,
        smoothing: f64,
    ) -> Result<DMatrix<f64>, DeformError> {
        Self::check_inputs(points, targets, kernel, with_affine, smoothing)?;
        let n = points.len();
        let (l, _) = tps_system(points, kernel, with_affine, smoothing);
        let size = l.nrows();
        let singular = |l: &DMatrix<f64>| DeformError::Singular {
            rank: numerical_rank(l),
            unknowns: size,
            hint: ": a fit without one landmark is singular",
        };
        let Some(inverse) = l.clone().lu().try_inverse() else {
            return Err(singular(&l));
        };
        let mut rhs = DMatrix::zeros(size, targets.ncols());
        rhs.view_mut((0, 0), (n, targets.ncols()))
            .copy_from(targets);
        let c = &inverse * &rhs;
        let mut errors = DMatrix::zeros(n, targets.ncols());
        for k in 0..n {
            let diagonal = inverse[(k, k)];
            if !(diagonal.abs() > 0.0 && diagonal.is_finite()) {
                return Err(singular(&l));
            }
            for m in 0..targets.ncols() {
                errors[(k, m)] = c[(k, m)] / diagonal;
            }
        }
        if !errors.iter().all(|v| v.is_finite()) {
            return Err(singular(&l));
        }
        Ok(errors)
    }

    /// f(p), one value per output.
    pub fn eval(&self, p: &[f64; D]) -> Vec<f64> {
        let m = self.weights.ncols();
        let mut out = vec![0.0; m];
        for (i, q) in self.points.iter().enumerate() {
            let u = self.kernel.u(distance(p, q));
            for (c, o) in out.iter_mut().enumerate() {
                *o += self.weights[(i, c)] * u;
            }
        }
        if let Some(a) = &self.affine {
            for (c, o) in out.iter_mut().enumerate() {
                *o += a[(0, c)] + (0..D).map(|k| a[(k + 1, c)] * p[k]).sum::<f64>();
            }
        }
        out
    }
}

/// A 2-D warp from a TPS, evaluated at the nodes of a coarse grid and bilinear inside the
/// cells (the book's speed-up, spec §7.3).
pub fn tps_on_grid(
    tps: &ThinPlateSpline<2>,
    origin: Vector2<f64>,
    spacing: f64,
    nodes: [usize; 2],
) -> Vec<BilinearGrid> {
    let m = tps.weights.ncols();
    let mut grids: Vec<BilinearGrid> = (0..m)
        .map(|_| BilinearGrid {
            origin,
            spacing: Vector2::repeat(spacing),
            nodes,
            values: Vec::with_capacity(nodes[0] * nodes[1]),
        })
        .collect();
    for j in 0..nodes[1] {
        for i in 0..nodes[0] {
            let v = tps.eval(&[origin.x + spacing * i as f64, origin.y + spacing * j as f64]);
            for (g, x) in grids.iter_mut().zip(v) {
                g.values.push(x);
            }
        }
    }
    grids
}

/// A gray image (row-major, `width` × `height`).
#[derive(Clone, Debug, PartialEq)]
pub struct Gray {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Values, row-major.
    pub data: Vec<f32>,
}

impl Gray {
    /// The pixel (x, y); 0 outside.
    pub fn get(&self, x: i64, y: i64) -> f64 {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            0.0
        } else {
            self.data[x as usize + self.width * y as usize] as f64
        }
    }

    /// Bilinear sample at (x, y) (0 outside).
    pub fn sample(&self, x: f64, y: f64) -> f64 {
        if !(x.is_finite() && y.is_finite()) {
            return 0.0;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (u, v) = (x - x0, y - y0);
        let (xi, yi) = (x0 as i64, y0 as i64);
        (1.0 - u) * (1.0 - v) * self.get(xi, yi)
            + u * (1.0 - v) * self.get(xi + 1, yi)
            + (1.0 - u) * v * self.get(xi, yi + 1)
            + u * v * self.get(xi + 1, yi + 1)
    }

    /// The image resampled backwards: output pixel x takes the value at `source(x)`.
    pub fn warped(&self, source: impl Fn(Vector2<f64>) -> Vector2<f64>) -> Gray {
        let mut data = Vec::with_capacity(self.data.len());
        for y in 0..self.height {
            for x in 0..self.width {
                let s = source(Vector2::new(x as f64, y as f64));
                data.push(self.sample(s.x, s.y) as f32);
            }
        }
        Gray {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

/// The book's normalised correlation (eq. 5.28) of template T at window top-left (x, y) of
/// A: `Σ T·A / (‖T‖ ‖A_window‖)` (not mean-subtracted: the cosine); 0 if a norm is 0.
pub fn ncc(a: &Gray, t: &Gray, x: i64, y: i64) -> f64 {
    correlation(t, |i, j| a.get(x + i as i64, y + j as i64))
}

/// Eq. 5.28 of template T against the window values `window(i, j)`.
fn correlation(t: &Gray, window: impl Fn(usize, usize) -> f64) -> f64 {
    let (mut ta, mut tt, mut aa) = (0.0, 0.0, 0.0);
    for j in 0..t.height {
        for i in 0..t.width {
            let tv = t.data[i + t.width * j] as f64;
            let av = window(i, j);
            ta += tv * av;
            tt += tv * tv;
            aa += av * av;
        }
    }
    if tt > 0.0 && aa > 0.0 {
        ta / (tt.sqrt() * aa.sqrt())
    } else {
        0.0
    }
}

/// The intensity range binned by [`WindowCriterion::MutualInformation`]: both images'.
#[derive(Clone, Copy, Debug)]
struct Binning {
    lo: f64,
    per_bin: f64,
    bins: usize,
}

impl Binning {
    fn new(images: [&Gray; 2], bins: usize) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for img in images {
            for &v in img.data.iter().filter(|v| v.is_finite()) {
                lo = lo.min(v as f64);
                hi = hi.max(v as f64);
            }
        }
        let bins = bins.clamp(2, 64);
        let span = if hi > lo { hi - lo } else { 1.0 };
        Self {
            lo: if lo.is_finite() { lo } else { 0.0 },
            per_bin: span / (bins - 1) as f64,
            bins,
        }
    }

    /// The two bins a value falls between and the weight of the upper one.
    fn split(&self, v: f64) -> (usize, usize, f64) {
        let x = if v.is_finite() {
            ((v - self.lo) / self.per_bin).clamp(0.0, (self.bins - 1) as f64)
        } else {
            0.0
        };
        let k = (x.floor() as usize).min(self.bins - 2);
        (k, k + 1, x - k as f64)
    }
}

/// Normalised MI of template T against the window values `window(i, j)`.
fn window_mi(t: &Gray, window: impl Fn(usize, usize) -> f64, b: &Binning) -> f64 {
    let n = b.bins;
    let mut joint = vec![0.0; n * n];
    for j in 0..t.height {
        for i in 0..t.width {
            let (t0, t1, wt) = b.split(t.data[i + t.width * j] as f64);
            let (a0, a1, wa) = b.split(window(i, j));
            joint[t0 * n + a0] += (1.0 - wt) * (1.0 - wa);
            joint[t0 * n + a1] += (1.0 - wt) * wa;
            joint[t1 * n + a0] += wt * (1.0 - wa);
            joint[t1 * n + a1] += wt * wa;
        }
    }
    let total: f64 = joint.iter().sum();
    if !(total > 0.0) {
        return 0.0;
    }
    let entropy = |p: &mut dyn Iterator<Item = f64>| -> f64 {
        p.filter(|&x| x > 0.0)
            .map(|x| {
                let q = x / total;
                -q * q.log2()
            })
            .sum()
    };
    let ht = entropy(&mut (0..n).map(|r| joint[r * n..(r + 1) * n].iter().sum::<f64>()));
    let ha = entropy(&mut (0..n).map(|c| (0..n).map(|r| joint[r * n + c]).sum::<f64>()));
    let hj = entropy(&mut joint.iter().copied());
    if ht + ha > 0.0 {
        (2.0 * (ht + ha - hj) / (ht + ha)).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The template's similarity with A's window at top-left (x, y) (fractional: bilinear).
fn similarity(a: &Gray, t: &Gray, x: f64, y: f64, how: &Option<Binning>) -> f64 {
    let integral = x.fract() == 0.0 && y.fract() == 0.0;
    let at = |i: usize, j: usize| {
        if integral {
            a.get(x as i64 + i as i64, y as i64 + j as i64)
        } else {
            a.sample(x + i as f64, y + j as f64)
        }
    };
    match how {
        None => correlation(t, at),
        Some(b) => window_mi(t, at, b),
    }
}

/// The `size` × `size` window of `img` with top-left (x, y).
pub fn window(img: &Gray, x: usize, y: usize, size: usize) -> Gray {
    let mut data = Vec::with_capacity(size * size);
    for j in 0..size {
        for i in 0..size {
            data.push(img.get((x + i) as i64, (y + j) as i64) as f32);
        }
    }
    Gray {
        width: size,
        height: size,
        data,
    }
}

/// Otsu's bimodality of a window (spec §7.5 step 2 [A]): (η = σ²_between/σ²_total, the
/// smaller class fraction, |μ₁ − μ₀|).
pub fn bimodality(values: &[f32]) -> (f64, f64, f64) {
    let n = values.len() as f64;
    if n < 2.0 {
        return (0.0, 0.0, 0.0);
    }
    let mut v: Vec<f64> = values.iter().map(|&x| x as f64).collect();
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / n;
    let total = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    if total <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let mut best = (0.0, 0.0, 0.0);
    let mut prefix = 0.0;
    for k in 1..v.len() {
        prefix += v[k - 1];
        if v[k] == v[k - 1] {
            continue;
        }
        let (w0, w1) = (k as f64 / n, 1.0 - k as f64 / n);
        let mu0 = prefix / k as f64;
        let mu1 = (mean * n - prefix) / (n - k as f64);
        let between = w0 * w1 * (mu1 - mu0).powi(2);
        if between / total > best.0 {
            best = (between / total, w0.min(w1), (mu1 - mu0).abs());
        }
    }
    best
}

/// λ_min / λ_max of a window's gradient structure tensor (central differences): 0 for a
/// straight edge, 1 for an isotropic corner or blob.
pub fn cornerness(w: &Gray) -> f64 {
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for y in 1..w.height.saturating_sub(1) {
        for x in 1..w.width.saturating_sub(1) {
            let (xi, yi) = (x as i64, y as i64);
            let gx = 0.5 * (w.get(xi + 1, yi) - w.get(xi - 1, yi));
            let gy = 0.5 * (w.get(xi, yi + 1) - w.get(xi, yi - 1));
            xx += gx * gx;
            xy += gx * gy;
            yy += gy * gy;
        }
    }
    let tr = xx + yy;
    let det = xx * yy - xy * xy;
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    let (hi, lo) = (0.5 * tr + disc, 0.5 * tr - disc);
    if hi > 0.0 { (lo / hi).max(0.0) } else { 0.0 }
}

/// One matched template of the elastic registration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemplateMatch {
    /// The template's centre in the floating image B (pixels).
    pub in_floating: Vector2<f64>,
    /// The matched centre in the fixed image A (sub-pixel).
    pub in_fixed: Vector2<f64>,
    /// The correlation at the match.
    pub score: f64,
}

/// Options of [`elastic_landmarks`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticOptions {
    /// Template size (odd, pixels).
    pub template: usize,
    /// Search radius (pixels).
    pub search: i64,
    /// Least spacing of template centres (pixels).
    pub spacing: f64,
    /// The image noise σ (for the bimodality test's contrast).
    pub noise_sd: f64,
    /// Matches below this correlation are dropped.
    pub min_score: f64,
    /// Windows with a structure-tensor ratio below this are not templates ([`cornerness`]).
    pub min_cornerness: f64,
    /// How a template is compared with a window of A.
    pub criterion: WindowCriterion,
}

/// The similarity of a template and a window (spec §7.5 step 3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WindowCriterion {
    /// The book's eq. 5.28 (the cosine, not mean-subtracted).
    Correlation,
    /// Mutual information per window (the book's extension, §5.4 on windows), normalised
    /// to `2 I(T; A) / (H(T) + H(A))` ∈ [0, 1]. Intensities are binned over the two images'
    /// common range into `bins` bins, each value shared linearly between its two nearest
    /// bins (a smooth histogram, so the sub-pixel search has a slope to climb); that sharing
    /// keeps a noisy two-class window at its match near 0.5, so `min_score` wants about 0.35
    /// here rather than correlation's 0.8. For images whose intensities differ by modality.
    MutualInformation {
        /// Histogram bins per image (2 to 64).
        bins: usize,
    },
}

impl Default for ElasticOptions {
    fn default() -> Self {
        Self {
            template: 9,
            search: 8,
            spacing: 12.0,
            noise_sd: 3.0,
            min_score: 0.8,
            min_cornerness: 0.2,
            criterion: WindowCriterion::Correlation,
        }
    }
}

/// The landmark pairs of elastic registration (book §5.5.4, spec §7.5 steps 2–4): bimodal
/// templates of B, each matched in A by eq. 5.28 (or MI per window, `opts.criterion`) over
/// ±`search` px with a parabola per axis for the sub-pixel peak.
pub fn elastic_landmarks(
    fixed: &Gray,
    floating: &Gray,
    opts: &ElasticOptions,
) -> Vec<TemplateMatch> {
    let t = opts.template.max(3) | 1;
    let half = (t / 2) as i64;
    let binning = match opts.criterion {
        WindowCriterion::Correlation => None,
        WindowCriterion::MutualInformation { bins } => Some(Binning::new([fixed, floating], bins)),
    };
    let mut chosen: Vec<Vector2<f64>> = Vec::new();
    let mut out = Vec::new();
    let margin = t + opts.search as usize;
    if floating.width <= 2 * margin || floating.height <= 2 * margin {
        return out;
    }
    for y in (margin..floating.height - margin).step_by(2) {
        for x in (margin..floating.width - margin).step_by(2) {
            let c = Vector2::new(x as f64, y as f64);
            if chosen.iter().any(|q| (q - c).norm() < opts.spacing) {
                continue;
            }
            let tmpl = window(floating, x - t / 2, y - t / 2, t);
            let (eta, minor, contrast) = bimodality(&tmpl.data);
            if !(eta >= 0.75 && minor >= 0.2 && contrast >= 4.0 * opts.noise_sd) {
                continue;
            }
            // A window showing one straight edge is bimodal too, but fixes its displacement only
            // across the edge (the aperture problem): keep windows whose gradients turn.
            if cornerness(&tmpl) < opts.min_cornerness {
                continue;
            }
            chosen.push(c);
            let (x0, y0) = (x as i64 - half, y as i64 - half);
            let mut scores = vec![0.0; ((2 * opts.search + 1) * (2 * opts.search + 1)) as usize];
            let side = 2 * opts.search + 1;
            let (mut best, mut at) = (f64::NEG_INFINITY, (0, 0));
            for dv in -opts.search..=opts.search {
                for du in -opts.search..=opts.search {
                    let s = similarity(fixed, &tmpl, (x0 + du) as f64, (y0 + dv) as f64, &binning);
                    scores[((dv + opts.search) * side + du + opts.search) as usize] = s;
                    if s > best {
                        best = s;
                        at = (du, dv);
                    }
                }
            }
            if best < opts.min_score {
                continue;
            }
            let score = |du: i64, dv: i64| -> Option<f64> {
                (du.abs() <= opts.search && dv.abs() <= opts.search)
                    .then(|| scores[((dv + opts.search) * side + du + opts.search) as usize])
            };
            let parabola = |m: Option<f64>, c: f64, p: Option<f64>| match (m, p) {
                (Some(m), Some(p)) => {
                    let d = m - 2.0 * c + p;
                    if d < 0.0 {
                        (0.5 * (m - p) / d).clamp(-0.5, 0.5)
                    } else {
                        0.0
                    }
                }
                _ => 0.0,
            };
            let su = parabola(score(at.0 - 1, at.1), best, score(at.0 + 1, at.1));
            let sv = parabola(score(at.0, at.1 - 1), best, score(at.0, at.1 + 1));
            // The parabola per axis (spec §7.5 [A]) is the start; the peak is then refined on
            // a 0.05 px lattice of bilinearly sampled windows within ±0.5 px of it.
            let (mut fu, mut fv) = (at.0 as f64 + su, at.1 as f64 + sv);
            let mut top = similarity(fixed, &tmpl, x0 as f64 + fu, y0 as f64 + fv, &binning);
            for step in [0.2, 0.05] {
                let (cu, cv) = (fu, fv);
                for a in -3..=3 {
                    for b in -3..=3 {
                        let (u, w) = (cu + a as f64 * step, cv + b as f64 * step);
                        let s = similarity(fixed, &tmpl, x0 as f64 + u, y0 as f64 + w, &binning);
                        if s > top {
                            top = s;
                            fu = u;
                            fv = w;
                        }
                    }
                }
            }
            out.push(TemplateMatch {
                in_floating: c,
                in_fixed: c + Vector2::new(fu, fv),
                score: best.max(top),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;
    use rand_distr::{Distribution, Normal};

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn tv_bil_1_the_unit_cell_of_table_5_1() {
        let g = BilinearGrid {
            origin: v(0.0, 0.0),
            spacing: v(1.0, 1.0),
            nodes: [2, 2],
            values: vec![1.0, 0.5, 0.0, 1.0],
        };
        for (p, want) in [
            ((0.5, 0.5), 0.625),
            ((0.25, 0.75), 0.40625),
            ((1.0, 0.5), 0.75),
            ((0.5, 1.0), 0.5),
        ] {
            assert!((g.at(&v(p.0, p.1)) - want).abs() < 1e-12, "{p:?}");
        }
        // Corners reproduce the table; outside clamps to the cell.
        assert_eq!(g.at(&v(1.0, 0.0)), 0.5);
        assert_eq!(g.at(&v(5.0, -3.0)), 0.5);
        assert_eq!(g.at(&v(f64::NAN, 0.0)), 1.0);
    }

    fn poly_true() -> ([f64; 10], [f64; 10]) {
        (
            [
                0.5, 1.002, -0.001, 2e-6, 1e-5, -5e-6, 1e-8, -2e-8, 3e-8, 1e-8,
            ],
            [
                -0.3, 0.0015, 0.998, -1e-6, 3e-6, 8e-6, -2e-8, 1e-8, 5e-9, -3e-8,
            ],
        )
    }

    fn eval_raw(c: &[f64; 10], p: &Vector2<f64>) -> f64 {
        c.iter()
            .zip(cubic_basis(p.x, p.y))
            .map(|(a, f)| a * f)
            .sum()
    }

    #[test]
    fn tv_poly_1_exact_recovery_rank_deficiency_and_affine() {
        let (a, b) = poly_true();
        let mut from = Vec::new();
        for (k, x) in [-100.0, -50.0, 0.0, 50.0, 100.0].iter().enumerate() {
            for (l, y) in [-100.0, -50.0, 0.0, 50.0, 100.0].iter().enumerate() {
                from.push(v(
                    x + 1.3 * ((k * 7 + l * 3) % 5) as f64 - 2.0,
                    y + 0.9 * ((k * 2 + l * 5) % 4) as f64 - 1.5,
                ));
            }
        }
        let to: Vec<Vector2<f64>> = from
            .iter()
            .map(|p| v(eval_raw(&a, p), eval_raw(&b, p)))
            .collect();
        let fit = Poly3LeastSquares::fit(&from, &to).unwrap();
        let mut rng = crate::rng::rng_for(1, "tv_poly_1");
        for _ in 0..100 {
            let p = v(
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
            );
            let got = fit.apply(&p);
            assert!(
                (got - v(eval_raw(&a, &p), eval_raw(&b, &p))).norm() < 1e-9,
                "{p}"
            );
        }
        let (ra, rb) = fit.coefficients();
        for k in 0..10 {
            assert!(
                (ra[k] - a[k]).abs() <= 1e-6 * a[k].abs(),
                "a{k}: {} vs {}",
                ra[k],
                a[k]
            );
            assert!(
                (rb[k] - b[k]).abs() <= 1e-6 * b[k].abs(),
                "b{k}: {} vs {}",
                rb[k],
                b[k]
            );
        }
        // (b) a 3 × 3 grid is under-determined.
        let nine: Vec<Vector2<f64>> = (0..9)
            .map(|i| v((i % 3) as f64 * 50.0, (i / 3) as f64 * 50.0))
            .collect();
        assert!(matches!(
            Poly3LeastSquares::fit(&nine, &nine),
            Err(DeformError::Singular { .. })
        ));
        // (c) an affine map is reproduced with vanishing higher terms.
        let affine: Vec<Vector2<f64>> = from
            .iter()
            .map(|p| v(2.0 + 0.9 * p.x - 0.1 * p.y, -1.0 + 0.2 * p.x + 1.1 * p.y))
            .collect();
        let (ca, cb) = Poly3LeastSquares::fit(&from, &affine)
            .unwrap()
            .coefficients();
        for k in 3..10 {
            assert!(
                ca[k].abs() < 1e-12 && cb[k].abs() < 1e-12,
                "{k}: {} {}",
                ca[k],
                cb[k]
            );
        }
        assert!(
            (ca[0] - 2.0).abs() < 1e-9
                && (ca[1] - 0.9).abs() < 1e-12
                && (cb[2] - 1.1).abs() < 1e-12
        );
    }

    fn one_d(kernel: Kernel, affine: bool) -> Result<ThinPlateSpline<1>, DeformError> {
        ThinPlateSpline::fit(
            &[[0.0], [1.0], [2.0]],
            &DMatrix::from_column_slice(3, 1, &[0.0, 1.0, 0.0]),
            kernel,
            affine,
            0.0,
        )
    }

    #[test]
    fn tv_tps_1_2_3_the_kernels_of_ex_5_8() {
        // TV-TPS-1: r², no affine part: w = (½, −2, ½), f = 2p − p².
        let t = one_d(Kernel::R2, false).unwrap();
        for (w, want) in t.weights.iter().zip([0.5, -2.0, 0.5]) {
            assert!((w - want).abs() < 1e-12);
        }
        for (p, want) in [(0.5, 0.75), (1.5, 0.75), (3.0, -3.0)] {
            assert!((t.eval(&[p])[0] - want).abs() < 1e-12, "{p}");
        }
        assert!(matches!(
            one_d(Kernel::R2, true),
            Err(DeformError::Singular {
                rank: 4,
                unknowns: 5,
                ..
            })
        ));
        // TV-TPS-2: r² ln r with the affine part (mandatory: without it, singular).
        let t = one_d(Kernel::R2LnR, true).unwrap();
        let l2 = std::f64::consts::LN_2;
        for (w, want) in
            t.weights
                .iter()
                .zip([-1.0 / (4.0 * l2), 1.0 / (2.0 * l2), -1.0 / (4.0 * l2)])
        {
            assert!((w - want).abs() < 1e-9, "{w} vs {want}");
        }
        let a = t.affine.as_ref().unwrap();
        assert!((a[(0, 0)] - 1.0).abs() < 1e-9 && a[(1, 0)].abs() < 1e-9);
        for (p, want) in [(0.5, 0.608459), (1.5, 0.608459), (3.0, -0.566166)] {
            assert!((t.eval(&[p])[0] - want).abs() < 1e-6, "{p}");
        }
        assert!(one_d(Kernel::R2LnR, false).is_err());
        // TV-TPS-3: |r|³ with the affine part.
        let t = one_d(Kernel::R3, true).unwrap();
        for (w, want) in t.weights.iter().zip([-0.25, 0.5, -0.25]) {
            assert!((w - want).abs() < 1e-12);
        }
        let a = t.affine.as_ref().unwrap();
        assert!((a[(0, 0)] - 1.5).abs() < 1e-12 && a[(1, 0)].abs() < 1e-12);
        for (p, want) in [(0.5, 0.6875), (1.5, 0.6875), (3.0, -1.5)] {
            assert!((t.eval(&[p])[0] - want).abs() < 1e-12, "{p}");
        }
    }

    fn table_5_1() -> (Vec<[f64; 2]>, DMatrix<f64>) {
        let pts = vec![
            [0.0, 0.0],
            [1.0, 1.0],
            [1.0, 0.0],
            [0.0, 1.0],
            [2.0, 1.0],
            [0.0, 2.0],
        ];
        (
            pts,
            DMatrix::from_column_slice(6, 1, &[1.0, 1.0, 0.5, 0.0, 0.0, 1.0]),
        )
    }

    #[test]
    fn tv_tps_4_table_5_1_in_2_d() {
        let (pts, z) = table_5_1();
        let t = ThinPlateSpline::fit(&pts, &z, Kernel::R2LnR, true, 0.0).unwrap();
        for (w, want) in t.weights.iter().zip([
            0.513308, 0.797172, -0.229445, -1.081036, -0.283864, 0.283864,
        ]) {
            assert!((w - want).abs() < 1e-6, "{w} vs {want}");
        }
        let a = t.affine.as_ref().unwrap();
        for (k, want) in [0.802558, -0.498633, 0.143518].iter().enumerate() {
            assert!((a[(k, 0)] - want).abs() < 1e-6);
        }
        let w = &t.weights;
        assert!(w.sum().abs() < 1e-12);
        assert!((0..6).map(|i| w[i] * pts[i][0]).sum::<f64>().abs() < 1e-12);
        assert!((0..6).map(|i| w[i] * pts[i][1]).sum::<f64>().abs() < 1e-12);
        for (p, want) in [
            ([0.5, 0.5], 0.625),
            ([1.0, 0.5], 0.702225),
            ([0.5, 1.0], 0.566159),
            ([1.5, 0.5], 0.387567),
            ([0.5, 1.5], 0.768518),
            ([1.0, 2.0], 1.074074),
            ([2.0, 0.0], -0.207497),
            ([1.5, 1.0], 0.617787),
            ([2.0, 2.0], 0.428659),
        ] {
            assert!((t.eval(&p)[0] - want).abs() < 1e-6, "{p:?}");
        }
        for (i, p) in pts.iter().enumerate() {
            assert!((t.eval(p)[0] - z[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn tv_tps_5_properties() {
        let mut rng = crate::rng::rng_for(5, "tv_tps_5");
        let pts: Vec<[f64; 2]> = (0..30)
            .map(|_| [rng.random_range(0.0..200.0), rng.random_range(0.0..200.0)])
            .collect();
        // (a) exact interpolation of a smooth warp; (c) the 10 px grid approximation.
        let field = |p: &[f64; 2]| {
            [
                p[0] + 3.0 * (p[1] / 40.0).sin(),
                p[1] + 2.0 * (p[0] / 50.0).cos(),
            ]
        };
        let targets = DMatrix::from_fn(30, 2, |i, c| field(&pts[i])[c]);
        let t = ThinPlateSpline::fit(&pts, &targets, Kernel::R2LnR, true, 0.0).unwrap();
        for (i, p) in pts.iter().enumerate() {
            let f = t.eval(p);
            assert!(
                (f[0] - targets[(i, 0)]).abs() < 1e-10 && (f[1] - targets[(i, 1)]).abs() < 1e-10
            );
        }
        let grids = tps_on_grid(&t, v(0.0, 0.0), 10.0, [21, 21]);
        let mut worst = 0.0f64;
        for _ in 0..500 {
            let p = [rng.random_range(0.0..200.0), rng.random_range(0.0..200.0)];
            let full = t.eval(&p);
            for (g, f) in grids.iter().zip(&full) {
                worst = worst.max((g.at(&v(p[0], p[1])) - f).abs());
            }
        }
        assert!(worst < 0.05, "coarse grid deviation {worst} px");
        // (b) affine targets: no bending.
        let affine = DMatrix::from_fn(30, 1, |i, _| 3.0 + 0.5 * pts[i][0] - 0.25 * pts[i][1]);
        let t = ThinPlateSpline::fit(&pts, &affine, Kernel::R2LnR, true, 0.0).unwrap();
        assert!(t.weights.amax() < 1e-10);
        let a = t.affine.unwrap();
        assert!(
            (a[(0, 0)] - 3.0).abs() < 1e-9
                && (a[(1, 0)] - 0.5).abs() < 1e-10
                && (a[(2, 0)] + 0.25).abs() < 1e-10
        );
        // (d) 3-D with U = r interpolates 20 random landmarks.
        let p3: Vec<[f64; 3]> = (0..20)
            .map(|_| {
                [
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                ]
            })
            .collect();
        let t3 = DMatrix::from_fn(20, 3, |i, c| p3[i][c] + rng.random_range(-2.0..2.0));
        let s = ThinPlateSpline::fit(&p3, &t3, Kernel::R, true, 0.0).unwrap();
        for (i, p) in p3.iter().enumerate() {
            let f = s.eval(p);
            for c in 0..3 {
                assert!((f[c] - t3[(i, c)]).abs() < 1e-10);
            }
        }
        // Collinear points cannot carry the affine part.
        let line: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 2.0 * i as f64]).collect();
        assert!(
            ThinPlateSpline::fit(&line, &DMatrix::zeros(5, 1), Kernel::R2LnR, true, 0.0).is_err()
        );
        assert!(
            ThinPlateSpline::fit(
                &[[f64::NAN, 0.0]],
                &DMatrix::zeros(1, 1),
                Kernel::R2LnR,
                true,
                0.0
            )
            .is_err()
        );
    }

    #[test]
    fn tv_ncc_1_the_normalised_correlation_table() {
        let rows = [
            [0, 0, 0, 0, 0, 0],
            [0, 1, 2, 1, 0, 0],
            [0, 2, 5, 2, 0, 0],
            [0, 1, 2, 1, 0, 0],
            [0, 0, 0, 0, 3, 0],
            [0, 0, 0, 0, 0, 0],
        ];
        let a = Gray {
            width: 6,
            height: 6,
            data: rows.iter().flatten().map(|&x| x as f32).collect(),
        };
        let t = window(&a, 1, 1, 3);
        let want = [
            [0.460179, 0.668374, 0.460179, 0.266667],
            [0.668374, 1.0, 0.668374, 0.365148],
            [0.460179, 0.668374, 0.477396, 0.398410],
            [0.266667, 0.365148, 0.398410, 0.754247],
        ];
        let mut best = (f64::NEG_INFINITY, (0, 0));
        for (r, row) in want.iter().enumerate() {
            for (c, w) in row.iter().enumerate() {
                let s = ncc(&a, &t, c as i64, r as i64);
                assert!((s - w).abs() < 1e-6, "({r},{c}): {s} vs {w}");
                if s > best.0 {
                    best = (s, (r, c));
                }
            }
        }
        assert_eq!(best.1, (1, 1));
        let zero = Gray {
            width: 3,
            height: 3,
            data: vec![0.0; 9],
        };
        assert_eq!(ncc(&a, &zero, 0, 0), 0.0);
    }

    /// TV-ELASTIC-1's smooth field and global shift (px).
    fn elastic_field(x: Vector2<f64>) -> Vector2<f64> {
        3.0 * (-(x - v(64.0, 64.0)).norm_squared() / (2.0 * 25.0 * 25.0)).exp() * v(1.0, 0.5)
            + v(2.0, -1.0)
    }

    /// TV-ELASTIC-1's pair: A, 128² of random anti-aliased discs (50/200, radius 4–8 px)
    /// with noise σ 3, and B, A's scene warped by [`elastic_field`], its intensities mapped
    /// by `b_of` (identity for one modality), then the noise.
    fn elastic_pair(b_of: fn(f64) -> f64) -> (Gray, Gray) {
        let mut rng = crate::rng::rng_for(1, "tv_elastic_1");
        let discs: Vec<(Vector2<f64>, f64)> = (0..45)
            .map(|_| {
                (
                    v(rng.random_range(4.0..124.0), rng.random_range(4.0..124.0)),
                    rng.random_range(4.0..8.0),
                )
            })
            .collect();
        let scene = |p: Vector2<f64>| -> f64 {
            let mut s = 0.0;
            for a in 0..4 {
                for b in 0..4 {
                    let q = p + v((a as f64 - 1.5) * 0.25, (b as f64 - 1.5) * 0.25);
                    s += if discs.iter().any(|(c, r)| (q - c).norm() <= *r) {
                        200.0
                    } else {
                        50.0
                    };
                }
            }
            s / 16.0
        };
        let noise = Normal::new(0.0, 3.0).unwrap();
        let mut img = |f: &dyn Fn(Vector2<f64>) -> f64| Gray {
            width: 128,
            height: 128,
            data: (0..128 * 128)
                .map(|i| {
                    let x = v((i % 128) as f64, (i / 128) as f64);
                    (f(x) + noise.sample(&mut rng)) as f32
                })
                .collect(),
        };
        let a = img(&|x| scene(x));
        let b = img(&|x| b_of(scene(x + elastic_field(x))));
        (a, b)
    }

    /// MI per window (spec §7.5 step 3's option) matches where correlation cannot: B's
    /// contrast inverted (discs dark on bright, as bone is between CT and MR), the same
    /// field is recovered; eq. 5.28 on the same pair finds too few or wrong matches.
    #[test]
    fn elastic_matching_by_mutual_information_crosses_modalities() {
        let (a, b) = elastic_pair(|g| 250.0 - g);
        let mi = ElasticOptions {
            criterion: WindowCriterion::MutualInformation { bins: 8 },
            min_score: 0.35,
            ..ElasticOptions::default()
        };
        let matches = elastic_landmarks(&a, &b, &mi);
        assert!(matches.len() >= 20, "{} templates", matches.len());
        let errors: Vec<f64> = matches
            .iter()
            .map(|m| ((m.in_fixed - m.in_floating) - elastic_field(m.in_floating)).norm())
            .collect();
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        let worst = errors.iter().cloned().fold(0.0, f64::max);
        eprintln!(
            "MI per window: {} templates, displacement error RMS {rms:.3} px, max {worst:.3} px",
            matches.len()
        );
        assert!(worst < 0.5 && rms < 0.3, "RMS {rms}, max {worst}");
        // Correlation on the inverted pair: fewer matches, and the ones it keeps are off.
        let ncc_matches = elastic_landmarks(&a, &b, &ElasticOptions::default());
        let ncc_ok = ncc_matches
            .iter()
            .filter(|m| ((m.in_fixed - m.in_floating) - elastic_field(m.in_floating)).norm() < 1.0)
            .count();
        assert!(
            ncc_ok < matches.len() / 2,
            "{ncc_ok} of {}",
            ncc_matches.len()
        );
        // The same modality: MI agrees with correlation's field too.
        let (a1, b1) = elastic_pair(|g| g);
        let same = elastic_landmarks(&a1, &b1, &mi);
        assert!(same.len() >= 20);
        for m in &same {
            let e = ((m.in_fixed - m.in_floating) - elastic_field(m.in_floating)).norm();
            assert!(e < 1.0, "{e}");
        }
    }

    #[test]
    fn tv_elastic_1_templates_matches_and_the_tps_warp() {
        let (a, b) = elastic_pair(|v| v);
        let field = elastic_field;
        let matches = elastic_landmarks(&a, &b, &ElasticOptions::default());
        assert!(matches.len() >= 20, "{} templates", matches.len());
        let errors: Vec<f64> = matches
            .iter()
            .map(|m| ((m.in_fixed - m.in_floating) - field(m.in_floating)).norm())
            .collect();
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        let worst = errors.iter().cloned().fold(0.0, f64::max);
        eprintln!(
            "TV-ELASTIC-1: {} templates, displacement error RMS {rms:.3} px, max {worst:.3} px",
            matches.len()
        );

        assert!(worst < 0.5 && rms < 0.3, "RMS {rms}, max {worst}");
        // Warp B into A: output pixel y in A takes B at F(y), F fitted from the matches.
        let pts: Vec<[f64; 2]> = matches
            .iter()
            .map(|m| [m.in_fixed.x, m.in_fixed.y])
            .collect();
        let targets = DMatrix::from_fn(pts.len(), 2, |i, c| matches[i].in_floating[c]);
        let tps = ThinPlateSpline::fit(&pts, &targets, Kernel::R2LnR, true, 0.0).unwrap();
        let mean_shift = matches
            .iter()
            .map(|m| m.in_fixed - m.in_floating)
            .sum::<Vector2<f64>>()
            / matches.len() as f64;
        let warped = b.warped(|y| {
            let f = tps.eval(&[y.x, y.y]);
            v(f[0], f[1])
        });
        let rigid = b.warped(|y| y - mean_shift);
        let interior_rms = |img: &Gray| {
            let mut s = 0.0;
            let mut n = 0.0;
            for y in 24..104 {
                for x in 24..104 {
                    s += (img.get(x, y) - a.get(x, y)).powi(2);
                    n += 1.0;
                }
            }
            (s / n).sqrt()
        };
        let (e_tps, e_rigid) = (interior_rms(&warped), interior_rms(&rigid));
        eprintln!("TV-ELASTIC-1: intensity RMS after TPS {e_tps:.2}, rigid only {e_rigid:.2}");
        assert!(e_tps <= 0.5 * e_rigid, "{e_tps} vs {e_rigid}");
    }

    #[test]
    fn rippa_leave_one_out_equals_refitting_without_each_point() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let points: Vec<[f64; 2]> = (0..40)
            .map(|_| {
                [
                    rng.random_range(-100.0..100.0),
                    rng.random_range(-80.0..80.0),
                ]
            })
            .collect();
        let targets = DMatrix::from_fn(40, 2, |r, c| {
            let p = points[r];
            p[c] + 0.01 * p[0] * p[1] * if c == 0 { 1.0 } else { -0.5 } + 3.0
        });
        for smoothing in [0.0, 50.0] {
            let fast =
                ThinPlateSpline::leave_one_out(&points, &targets, Kernel::R2LnR, true, smoothing)
                    .unwrap();
            for k in 0..points.len() {
                let keep: Vec<usize> = (0..points.len()).filter(|&i| i != k).collect();
                let p: Vec<[f64; 2]> = keep.iter().map(|&i| points[i]).collect();
                let t = DMatrix::from_fn(keep.len(), 2, |r, c| targets[(keep[r], c)]);
                let f = ThinPlateSpline::fit(&p, &t, Kernel::R2LnR, true, smoothing).unwrap();
                let at = f.eval(&points[k]);
                for c in 0..2 {
                    let slow = targets[(k, c)] - at[c];
                    assert!(
                        (fast[(k, c)] - slow).abs() < 1e-6 * (1.0 + slow.abs()),
                        "λ {smoothing}, point {k}: {} vs {slow}",
                        fast[(k, c)]
                    );
                }
            }
        }
    }

    #[test]
    fn coincident_control_points_are_named_and_general_position_fits() {
        let mut points: Vec<[f64; 2]> = (0..12)
            .map(|k| [k as f64 * 7.0 % 31.0, (k * k) as f64 % 17.0])
            .collect();
        points.push(points[3]);
        let targets = DMatrix::from_fn(points.len(), 2, |r, c| points[r][c]);
        match ThinPlateSpline::fit(&points, &targets, Kernel::R2LnR, true, 0.0) {
            Err(DeformError::Input(m)) => assert!(m.contains("3 and 12"), "{m}"),
            other => panic!("{other:?}"),
        }
        // With smoothing the two values are averaged: no error.
        ThinPlateSpline::fit(&points, &targets, Kernel::R2LnR, true, 1.0).unwrap();
    }

    /// A large random set in general position fits (its rank test is the solve's own
    /// residual, scale-aware, not an SVD threshold that a well-posed but large system fails),
    /// and its leave-one-out comes from the same one factorisation.
    #[test]
    fn a_large_tps_in_general_position_fits_and_predicts_its_landmarks() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5000);
        let n = 1500;
        let points: Vec<[f64; 2]> = (0..n)
            .map(|_| {
                [
                    rng.random_range(-150.0..150.0),
                    rng.random_range(-150.0..150.0),
                ]
            })
            .collect();
        let targets = DMatrix::from_fn(n, 2, |r, c| {
            points[r][c] + 0.5 * (points[r][1 - c] / 40.0).sin()
        });
        let f = ThinPlateSpline::fit(&points, &targets, Kernel::R2LnR, true, 0.0).unwrap();
        let worst = (0..n)
            .map(|k| {
                let v = f.eval(&points[k]);
                (v[0] - targets[(k, 0)]).hypot(v[1] - targets[(k, 1)])
            })
            .fold(0.0f64, f64::max);
        assert!(worst < 1e-6, "interpolation residual {worst}");
        let loo =
            ThinPlateSpline::leave_one_out(&points, &targets, Kernel::R2LnR, true, 0.0).unwrap();
        assert!(loo.iter().all(|v| v.is_finite() && v.abs() < 1.0));
    }
}
