//! Iterative closest points (book §5.2.1; spec registration.md §4.2, with the errata §13.12
//! and §13.13 resolved): from an initial pose, match each floating point to its nearest
//! fixed point (a k-d tree, `kiddo`), solve the moving step on those pairs, and repeat
//! until the matching no longer changes, the RMS changes by less than 1e-9, or 200
//! iterations. The first matching is by nearest neighbour from the initial pose (the
//! book's random first matching makes the first moving step meaningless).
//!
//! Moving steps: point-to-point is the closed form of §3 (Kabsch); point-to-plane
//! minimises `Σ (n_j·(R b_i + t − a_j))²`, linearised in (ω, t) with Jacobian row
//! `[(b × n)ᵀ, nᵀ]` and solved to convergence by Gauss–Newton for each matching, so both
//! metrics' moving steps are exact minimisers for their pairs. Normals come with the fixed
//! set or from PCA of its 12 nearest neighbours.
//!
//! Pairs: at most min(|A|, |B|) (the closest), and optionally only the closest fraction ρ
//! (trimmed ICP, for partial surfaces and outliers).

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use rayon::prelude::*;

use super::rigid::{RegistrationError, kabsch};

/// The nearest-neighbour structure: kiddo's immutable k-d tree, leaf buckets of 32.
type Tree = ImmutableKdTree<f64, u32, 3, 32>;

/// The ICP residual.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// ‖R b + t − a‖ (the book).
    PointToPoint,
    /// n·(R b + t − a) (spec §4.2 variant, the recommended refinement).
    PointToPlane,
}

/// Which set is searched for each point of the other (spec §4.2, §13.13).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// For each floating point, its nearest fixed point (the default: right when the
    /// floating set is a few hundred digitised points against a dense surface).
    FloatingToFixed,
    /// For each fixed point, its nearest moved floating point (the book).
    FixedToFloating,
}

/// How nearest neighbours are found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Matcher {
    /// `kiddo`'s k-d tree.
    KdTree,
    /// Every pair compared (the benchmark's baseline).
    BruteForce,
}

/// ICP settings (spec §4.2 defaults).
#[derive(Clone, Debug, PartialEq)]
pub struct IcpOptions {
    /// The residual.
    pub metric: Metric,
    /// The matching direction.
    pub direction: Direction,
    /// The fraction of the closest pairs kept, (0, 1]; 1 keeps all (up to min(|A|, |B|)).
    pub trim: f64,
    /// The most iterations.
    pub max_iterations: usize,
    /// Stop when the RMS changes by less than this (the sets' unit).
    pub rms_tolerance: f64,
    /// Nearest-neighbour search.
    pub matcher: Matcher,
    /// Neighbours for PCA normals.
    pub normal_neighbours: usize,
}

impl Default for IcpOptions {
    fn default() -> Self {
        IcpOptions {
            metric: Metric::PointToPlane,
            direction: Direction::FloatingToFixed,
            trim: 1.0,
            max_iterations: 200,
            rms_tolerance: 1e-9,
            matcher: Matcher::KdTree,
            normal_neighbours: 12,
        }
    }
}

/// Why ICP stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IcpStop {
    /// The matching did not change.
    SameMatching,
    /// The RMS changed by less than the tolerance.
    RmsConverged,
    /// The iteration limit.
    MaxIterations,
}

/// The ICP answer: `a ≈ R b + t`.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpResult {
    /// R.
    pub rotation: Rotation3<f64>,
    /// t.
    pub translation: Vector3<f64>,
    /// RMS point-to-point distance of the kept pairs.
    pub rms: f64,
    /// RMS point-to-plane distance of the kept pairs (point-to-plane only).
    pub plane_rms: Option<f64>,
    /// Moving steps made.
    pub iterations: usize,
    /// Pairs kept in the last matching.
    pub pairs: usize,
    /// Why it stopped.
    pub stop: IcpStop,
    /// The last matching: `(fixed index, floating index)` per kept pair, closest first.
    pub matching: Vec<(usize, usize)>,
    /// RMS after each moving step (the metric's own residual).
    pub history: Vec<f64>,
}

impl IcpResult {
    /// The transform as an isometry (floating → fixed).
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.translation),
            UnitQuaternion::from_rotation_matrix(&self.rotation),
        )
    }
}

/// Input ICP cannot work with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IcpError {
    /// Fewer than 3 points in a set.
    #[error("the {0} set has {1} points: ICP needs at least 3")]
    TooFew(&'static str, usize),
    /// Too many points for the tree's u32 indices.
    #[error("the {0} set has {1} points, more than ICP takes (2^31)")]
    TooMany(&'static str, usize),
    /// A non-finite coordinate.
    #[error("point {1} of the {0} set has a non-finite coordinate")]
    NonFinite(&'static str, usize),
    /// Normals do not match the fixed set.
    #[error("{normals} normals for {points} fixed points")]
    NormalCount {
        /// Normals given.
        normals: usize,
        /// Fixed points.
        points: usize,
    },
    /// A setting out of range.
    #[error("{0}")]
    Option(String),
    /// The initial pose is not finite.
    #[error("the initial pose is not finite")]
    BadInit,
    /// The pairs of a matching do not determine a pose.
    #[error("iteration {0}: the matched pairs are degenerate ({1})")]
    Degenerate(usize, RegistrationError),
    /// A set's shape leaves the pose undetermined (coincident, collinear, or a plane
    /// against points off it).
    #[error("{0}")]
    Shape(String),
}

/// How a point set spreads: its principal standard deviations, largest first.
fn spread(points: &[Point3<f64>]) -> [f64; 3] {
    let n = points.len().max(1) as f64;
    let mean = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - mean;
        cov += d * d.transpose();
    }
    let mut e: Vec<f64> = (cov / n)
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .map(|v| v.max(0.0).sqrt())
        .collect();
    e.sort_by(|a, b| b.total_cmp(a));
    [e[0], e[1], e[2]]
}

/// The relative spread below which a principal direction counts as absent (a set that is
/// exactly coincident, collinear or planar up to rounding).
const FLAT: f64 = 1e-9;

/// Refuses sets whose shape cannot fix a rigid pose: coincident points (any rotation fits),
/// collinear ones (a rotation about the line), and a planar fixed surface against floating
/// points that are not on a plane (no pose puts them on it; the minimum-norm steps would
/// wander). The scale is the set's own, so millimetres and metres are judged alike.
fn check_shapes(fixed: &[Point3<f64>], floating: &[Point3<f64>]) -> Result<(), IcpError> {
    let mut flat = [false; 2];
    for (k, (name, set)) in [("fixed", fixed), ("floating", floating)]
        .into_iter()
        .enumerate()
    {
        let [a, b, c] = spread(set);
        let size = set
            .iter()
            .map(|p| p.coords.amax())
            .fold(0.0f64, f64::max)
            .max(f64::MIN_POSITIVE);
        if a <= FLAT * size {
            return Err(IcpError::Shape(format!(
                "the {name} points all lie on one spot: any rotation fits them"
            )));
        }
        if b <= FLAT * a {
            return Err(IcpError::Shape(format!(
                "the {name} points lie on one line: a rotation about it is undetermined"
            )));
        }
        flat[k] = c <= FLAT * a;
    }
    if flat[0] && !flat[1] {
        return Err(IcpError::Shape(
            "the fixed points lie on one plane but the floating ones do not: no rigid pose puts them on it".into(),
        ));
    }
    Ok(())
}

fn check_set(name: &'static str, s: &[Point3<f64>]) -> Result<(), IcpError> {
    if s.len() < 3 {
        return Err(IcpError::TooFew(name, s.len()));
    }
    if s.len() > (1 << 31) {
        return Err(IcpError::TooMany(name, s.len()));
    }
    if let Some(i) = s
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(IcpError::NonFinite(name, i));
    }
    Ok(())
}

fn tree_of(points: &[Point3<f64>]) -> Tree {
    let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    ImmutableKdTree::new_from_slice(&coords)
}

/// A searchable set: the tree, or the plain points for brute force.
struct Index<'a> {
    points: &'a [Point3<f64>],
    tree: Option<Tree>,
}

impl Index<'_> {
    /// (index, squared distance) of the nearest point to q; ties to the lower index for
    /// brute force.
    fn nearest(&self, q: &Point3<f64>) -> (usize, f64) {
        match &self.tree {
            Some(t) => {
                let n = t.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]);
                (n.item as usize, n.distance)
            }
            None => {
                let mut best = (0, f64::INFINITY);
                for (i, p) in self.points.iter().enumerate() {
                    let d2 = (p - q).norm_squared();
                    if d2 < best.1 {
                        best = (i, d2);
                    }
                }
                best
            }
        }
    }
}

/// Unit normals of `points` by PCA of each point's `k` nearest neighbours (the eigenvector
/// of the smallest eigenvalue of their covariance); where `given` has a non-zero normal it
/// is kept.
pub fn pca_normals(
    points: &[Point3<f64>],
    k: usize,
    given: Option<&[Vector3<f64>]>,
) -> Vec<Vector3<f64>> {
    let tree = tree_of(points);
    let k = k.clamp(3, points.len().max(3));
    (0..points.len())
        .into_par_iter()
        .map(|i| {
            if let Some(n) = given.map(|g| g[i]).filter(|n| n.norm() > 0.5) {
                return n;
            }
            let p = points[i];
            let near = tree.nearest_n::<SquaredEuclidean>(
                &[p.x, p.y, p.z],
                std::num::NonZero::new(k).unwrap_or(std::num::NonZero::<usize>::MIN),
            );
            let mean = near
                .iter()
                .map(|n| points[n.item as usize].coords)
                .sum::<Vector3<f64>>()
                / near.len() as f64;
            let mut cov = Matrix3::zeros();
            for n in &near {
                let d = points[n.item as usize].coords - mean;
                cov += d * d.transpose();
            }
            let eig = cov.symmetric_eigen();
            let mut small = 0;
            for j in 1..3 {
                if eig.eigenvalues[j] < eig.eigenvalues[small] {
                    small = j;
                }
            }
            let n = eig.eigenvectors.column(small).into_owned();
            if n.norm() > 0.5 {
                n.normalize()
            } else {
                Vector3::z()
            }
        })
        .collect()
}

/// The matching from the pose `(r, t)`: `(fixed, floating, squared distance)` per kept
/// pair, closest first.
fn matching(
    fixed: &Index<'_>,
    floating: &Index<'_>,
    r: &Rotation3<f64>,
    t: &Vector3<f64>,
    opts: &IcpOptions,
) -> Vec<(usize, usize, f64)> {
    let mut pairs: Vec<(usize, usize, f64)> = match opts.direction {
        Direction::FloatingToFixed => floating
            .points
            .par_iter()
            .enumerate()
            .map(|(i, b)| {
                let (j, d2) = fixed.nearest(&(r * b + t));
                (j, i, d2)
            })
            .collect(),
        // Distances are rigid-invariant: search the unmoved floating set with the fixed
        // points moved back, and the floating tree is built once.
        Direction::FixedToFloating => {
            let inv = r.inverse();
            fixed
                .points
                .par_iter()
                .enumerate()
                .map(|(j, a)| {
                    let (i, d2) = floating.nearest(&Point3::from(inv * (a.coords - t)));
                    (j, i, d2)
                })
                .collect()
        }
    };
    pairs.sort_by(|x, y| x.2.total_cmp(&y.2).then(x.0.cmp(&y.0)).then(x.1.cmp(&y.1)));
    let most = fixed.points.len().min(floating.points.len());
    let keep = ((opts.trim * pairs.len() as f64).ceil() as usize).clamp(3.min(pairs.len()), most);
    pairs.truncate(keep);
    pairs
}

fn rms_of(pairs: &[(usize, usize, f64)]) -> f64 {
    (pairs.iter().map(|p| p.2).sum::<f64>() / pairs.len().max(1) as f64).sqrt()
}

fn plane_rms(
    fixed: &[Point3<f64>],
    normals: &[Vector3<f64>],
    floating: &[Point3<f64>],
    pairs: &[(usize, usize, f64)],
    r: &Rotation3<f64>,
    t: &Vector3<f64>,
) -> f64 {
    let s: f64 = pairs
        .iter()
        .map(|&(j, i, _)| {
            let e = normals[j].dot(&(r * floating[i].coords + t - fixed[j].coords));
            e * e
        })
        .sum();
    (s / pairs.len().max(1) as f64).sqrt()
}

/// Point-to-plane moving step for fixed pairs: Gauss–Newton on (ω, δt) about the current
/// pose until the increment vanishes. Rank-deficient problems (a plane leaves its in-plane
/// motions free) take the minimum-norm step.
fn point_to_plane_step(
    fixed: &[Point3<f64>],
    normals: &[Vector3<f64>],
    floating: &[Point3<f64>],
    pairs: &[(usize, usize, f64)],
    mut r: Rotation3<f64>,
    mut t: Vector3<f64>,
) -> (Rotation3<f64>, Vector3<f64>) {
    for _ in 0..20 {
        let mut m = Matrix6::zeros();
        let mut rhs = Vector6::zeros();
        for &(j, i, _) in pairs {
            let b = r * floating[i].coords + t;
            let n = normals[j];
            let mut row = Vector6::zeros();
            row.fixed_rows_mut::<3>(0).copy_from(&b.cross(&n));
            row.fixed_rows_mut::<3>(3).copy_from(&n);
            let e = n.dot(&(b - fixed[j].coords));
            m += row * row.transpose();
            rhs -= row * e;
        }
        let svd = m.svd(true, true);
        let tol = svd.singular_values.max() * 1e-12;
        let Ok(p) = svd.solve(&rhs, tol) else { break };
        if !p.iter().all(|v| v.is_finite()) {
            break;
        }
        let omega = Vector3::new(p[0], p[1], p[2]);
        let shift = Vector3::new(p[3], p[4], p[5]);
        let inc = Rotation3::new(omega);
        r = inc * r;
        t = inc * t + shift;
        if omega.norm() < 1e-12 && shift.norm() < 1e-10 {
            break;
        }
    }
    (r, t)
}

/// Registers `floating` to `fixed` from `init` (floating → fixed). `fixed_normals` are used
/// by point-to-plane where given (zero vectors mark unknown ones, filled by PCA).
pub fn icp(
    fixed: &[Point3<f64>],
    fixed_normals: Option<&[Vector3<f64>]>,
    floating: &[Point3<f64>],
    init: &Isometry3<f64>,
    opts: &IcpOptions,
) -> Result<IcpResult, IcpError> {
    check_set("fixed", fixed)?;
    check_set("floating", floating)?;
    check_shapes(fixed, floating)?;
    if let Some(n) = fixed_normals
        && n.len() != fixed.len()
    {
        return Err(IcpError::NormalCount {
            normals: n.len(),
            points: fixed.len(),
        });
    }
    if !(opts.trim > 0.0 && opts.trim <= 1.0) {
        return Err(IcpError::Option(format!(
            "trim {}: the kept fraction must be in (0, 1]",
            opts.trim
        )));
    }
    if opts.max_iterations == 0 || opts.max_iterations > 100_000 {
        return Err(IcpError::Option(format!(
            "max_iterations {}: must be 1..=100000",
            opts.max_iterations
        )));
    }
    if !(opts.rms_tolerance >= 0.0 && opts.rms_tolerance.is_finite()) {
        return Err(IcpError::Option(format!(
            "rms_tolerance {}: must be a finite number ≥ 0",
            opts.rms_tolerance
        )));
    }
    let (mut r, mut t) = (init.rotation.to_rotation_matrix(), init.translation.vector);
    if !(r.matrix().iter().chain(t.iter()).all(|v| v.is_finite())) {
        return Err(IcpError::BadInit);
    }
    let normals = match opts.metric {
        Metric::PointToPlane => pca_normals(fixed, opts.normal_neighbours, fixed_normals),
        Metric::PointToPoint => Vec::new(),
    };
    let use_tree = opts.matcher == Matcher::KdTree;
    let fixed_index = Index {
        points: fixed,
        tree: (use_tree && opts.direction == Direction::FloatingToFixed).then(|| tree_of(fixed)),
    };
    let floating_index = Index {
        points: floating,
        tree: (use_tree && opts.direction == Direction::FixedToFloating).then(|| tree_of(floating)),
    };
    let residual =
        |pairs: &[(usize, usize, f64)], r: &Rotation3<f64>, t: &Vector3<f64>| match opts.metric {
            Metric::PointToPoint => rms_of(pairs),
            Metric::PointToPlane => plane_rms(fixed, &normals, floating, pairs, r, t),
        };
    let mut pairs = matching(&fixed_index, &floating_index, &r, &t, opts);
    let mut last = residual(&pairs, &r, &t);
    let mut history = Vec::new();
    let mut stop = IcpStop::MaxIterations;
    let mut iterations = 0;
    while iterations < opts.max_iterations {
        iterations += 1;
        (r, t) = match opts.metric {
            Metric::PointToPoint => {
                let a: Vec<Point3<f64>> = pairs.iter().map(|p| fixed[p.0]).collect();
                let b: Vec<Point3<f64>> = pairs.iter().map(|p| floating[p.1]).collect();
                let reg = kabsch(&a, &b).map_err(|e| IcpError::Degenerate(iterations, e))?;
                (reg.rotation, reg.translation)
            }
            Metric::PointToPlane => point_to_plane_step(fixed, &normals, floating, &pairs, r, t),
        };
        let next = matching(&fixed_index, &floating_index, &r, &t, opts);
        let now = residual(&next, &r, &t);
        history.push(now);
        let same = {
            let key = |p: &[(usize, usize, f64)]| {
                let mut k: Vec<(usize, usize)> = p.iter().map(|x| (x.0, x.1)).collect();
                k.sort_unstable();
                k
            };
            key(&next) == key(&pairs)
        };
        pairs = next;
        if same {
            stop = IcpStop::SameMatching;
            break;
        }
        if (now - last).abs() < opts.rms_tolerance {
            stop = IcpStop::RmsConverged;
            break;
        }
        last = now;
    }
    let plane = (opts.metric == Metric::PointToPlane)
        .then(|| plane_rms(fixed, &normals, floating, &pairs, &r, &t));
    Ok(IcpResult {
        rotation: r,
        translation: t,
        rms: rms_of(&pairs),
        plane_rms: plane,
        iterations,
        pairs: pairs.len(),
        stop,
        matching: pairs.iter().map(|p| (p.0, p.1)).collect(),
        history,
    })
}

/// The asymmetric head-like test surface of TV-ICP-1 (spec §4.4): radius
/// `r(v) = 85 + 15 v_x v_y + 25 exp(−|v−(0,1,0.1)|²/0.03) + 6 exp(−|v−(0.9,0,0.3)|²/0.05)
/// + 4 exp(−|v−(−0.9,0.2,0.3)|²/0.08) + 5 v_z²` (mm) along unit directions v, scaled by
/// (0.9, 1.1, 1.0), kept where z > −20 mm. `n` points from directions uniform on the
/// sphere, drawn from `rng`.
pub fn head_like_surface(n: usize, rng: &mut impl rand::Rng) -> Vec<Point3<f64>> {
    use rand_distr::{Distribution, StandardNormal};
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let mut draw = || -> f64 { StandardNormal.sample(rng) };
        let v = Vector3::new(draw(), draw(), draw());
        let len = v.norm();
        if len < 1e-9 {
            continue;
        }
        let v = v / len;
        let g = |c: Vector3<f64>, s: f64| (-(v - c).norm_squared() / s).exp();
        let r = 85.0
            + 15.0 * v.x * v.y
            + 25.0 * g(Vector3::new(0.0, 1.0, 0.1), 0.03)
            + 6.0 * g(Vector3::new(0.9, 0.0, 0.3), 0.05)
            + 4.0 * g(Vector3::new(-0.9, 0.2, 0.3), 0.08)
            + 5.0 * v.z * v.z;
        let p = Point3::new(0.9 * r * v.x, 1.1 * r * v.y, r * v.z);
        if p.z > -20.0 {
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::landmark::rotation_error;
    use rand::seq::SliceRandom;
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};

    type Rng = rand_chacha::ChaCha8Rng;

    fn offset(g_deg: f64) -> (Rotation3<f64>, Vector3<f64>) {
        let g = g_deg.to_radians();
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), g)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -0.6 * g)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), 0.5 * g);
        (r, Vector3::new(4.0, -3.0, 5.0) * (g_deg / 7.07))
    }

    /// B: `n` other samples of the surface with noise σ, placed so that a = R b + t.
    fn floating_set(
        rng: &mut Rng,
        n: usize,
        sigma: f64,
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
    ) -> Vec<Point3<f64>> {
        let noise = Normal::new(0.0, sigma).unwrap();
        head_like_surface(n, rng)
            .into_iter()
            .map(|p| {
                let q = p + Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng));
                Point3::from(r.inverse() * (q.coords - t))
            })
            .collect()
    }

    fn errors(res: &IcpResult, r: &Rotation3<f64>, t: &Vector3<f64>) -> (f64, f64, f64) {
        let target = Vector3::new(0.0, 20.0, 40.0);
        let tre = ((res.rotation * target + res.translation) - (r * target + t)).norm();
        (
            rotation_error(&res.rotation, r).to_degrees(),
            (res.translation - t).norm(),
            tre,
        )
    }

    fn rms_at_truth(
        fixed: &[Point3<f64>],
        floating: &[Point3<f64>],
        r: &Rotation3<f64>,
        t: &Vector3<f64>,
    ) -> f64 {
        let tree = tree_of(fixed);
        let s: f64 = floating
            .iter()
            .map(|b| {
                let q = r * b + t;
                tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z])
                    .distance
            })
            .sum();
        (s / floating.len() as f64).sqrt()
    }

    #[test]
    fn tv_icp_1_partial_noisy_digitisation_of_the_head_surface() {
        let mut rng = Rng::seed_from_u64(41);
        let fixed = head_like_surface(20_000, &mut rng);
        for g in [3.0, 6.0, 10.0] {
            let (r, t) = offset(g);
            let floating = floating_set(&mut rng, 600, 0.3, &r, &t);
            let p2p = icp(
                &fixed,
                None,
                &floating,
                &Isometry3::identity(),
                &IcpOptions {
                    metric: Metric::PointToPoint,
                    ..IcpOptions::default()
                },
            )
            .unwrap();
            let (rot, tr, tre) = errors(&p2p, &r, &t);
            let truth = rms_at_truth(&fixed, &floating, &r, &t);
            assert!(p2p.rms <= 1.1 * truth, "g {g}: rms {} vs {truth}", p2p.rms);
            assert!(
                rot < 3.0 && tr < 1.0 && tre < 3.0,
                "g {g}: p2p {rot}° {tr} mm TRE {tre}"
            );
            let p2l = icp(
                &fixed,
                None,
                &floating,
                &Isometry3::identity(),
                &IcpOptions::default(),
            )
            .unwrap();
            let (rot, tr, tre) = errors(&p2l, &r, &t);
            assert!(
                rot < 0.5 && tr < 0.2 && tre < 0.5,
                "g {g}: p2plane {rot}° {tr} mm TRE {tre}"
            );
        }
    }

    #[test]
    fn tv_icp_2_a_moved_copy_is_recovered_exactly_with_the_identity_matching() {
        let mut rng = Rng::seed_from_u64(42);
        for (n, g) in [(500, 1.0), (2000, 3.0)] {
            let a = head_like_surface(n, &mut rng);
            let (r, t) = offset(g);
            let b: Vec<Point3<f64>> = a
                .iter()
                .map(|p| Point3::from(r.inverse() * (p.coords - t)))
                .collect();
            let res = icp(
                &a,
                None,
                &b,
                &Isometry3::identity(),
                &IcpOptions {
                    metric: Metric::PointToPoint,
                    ..IcpOptions::default()
                },
            )
            .unwrap();
            let (rot, tr, _) = errors(&res, &r, &t);
            assert!(tr < 1e-9 && rot < 1e-6, "n {n}: {rot}° {tr} mm");
            assert!(res.matching.iter().all(|&(j, i)| i == j));
            assert_eq!(res.pairs, n);
        }
    }

    #[test]
    fn tv_icp_3_order_does_not_matter_and_trimming_rejects_outliers() {
        let mut rng = Rng::seed_from_u64(43);
        let fixed = head_like_surface(20_000, &mut rng);
        let (r, t) = offset(6.0);
        let floating = floating_set(&mut rng, 600, 0.3, &r, &t);
        let base = icp(
            &fixed,
            None,
            &floating,
            &Isometry3::identity(),
            &IcpOptions::default(),
        )
        .unwrap();
        let mut shuffled = floating.clone();
        shuffled.shuffle(&mut rng);
        let again = icp(
            &fixed,
            None,
            &shuffled,
            &Isometry3::identity(),
            &IcpOptions::default(),
        )
        .unwrap();
        assert!((base.rotation.matrix() - again.rotation.matrix()).amax() < 1e-9);
        assert!((base.translation - again.translation).norm() < 1e-9);
        // 5 % outliers 20 mm off the surface, along the radius.
        let mut noisy = floating.clone();
        for p in noisy.iter_mut().step_by(20) {
            let dir = p.coords.normalize();
            *p += dir * 20.0;
        }
        let trimmed = icp(
            &fixed,
            None,
            &noisy,
            &Isometry3::identity(),
            &IcpOptions {
                trim: 0.9,
                ..IcpOptions::default()
            },
        )
        .unwrap();
        let (rot, tr, tre) = errors(&trimmed, &r, &t);
        assert!(
            rot < 0.5 && tr < 0.2 && tre < 0.5,
            "trimmed: {rot}° {tr} mm TRE {tre}"
        );
        // The book's direction and brute force find the same answer on a small problem.
        let small: Vec<Point3<f64>> = fixed.iter().step_by(10).copied().collect();
        let opts = IcpOptions {
            metric: Metric::PointToPoint,
            ..IcpOptions::default()
        };
        let tree = icp(&small, None, &floating, &Isometry3::identity(), &opts).unwrap();
        let brute = icp(
            &small,
            None,
            &floating,
            &Isometry3::identity(),
            &IcpOptions {
                matcher: Matcher::BruteForce,
                ..opts.clone()
            },
        )
        .unwrap();
        assert_eq!(tree.matching, brute.matching);
        let book = icp(
            &floating,
            None,
            &small,
            &Isometry3::identity(),
            &IcpOptions {
                direction: Direction::FixedToFloating,
                ..opts
            },
        )
        .unwrap();
        assert!(book.iterations >= 1 && book.rms.is_finite());
    }

    #[test]
    fn bad_input_and_flat_sets() {
        let mut rng = Rng::seed_from_u64(44);
        let a = head_like_surface(100, &mut rng);
        let o = IcpOptions::default();
        let id = Isometry3::identity();
        assert!(matches!(
            icp(&a[..2], None, &a, &id, &o),
            Err(IcpError::TooFew("fixed", 2))
        ));
        let mut bad = a.clone();
        bad[7].x = f64::NAN;
        assert!(matches!(
            icp(&a, None, &bad, &id, &o),
            Err(IcpError::NonFinite("floating", 7))
        ));
        assert!(
            icp(
                &a,
                None,
                &a,
                &id,
                &IcpOptions {
                    trim: 0.0,
                    ..o.clone()
                }
            )
            .is_err()
        );
        assert!(icp(&a, Some(&[Vector3::z()]), &a, &id, &o).is_err());
        // A plane leaves in-plane motion free: the minimum-norm step keeps it finite.
        let plane: Vec<Point3<f64>> = (0..400)
            .map(|_| {
                Point3::new(
                    rng.random::<f64>() * 100.0,
                    rng.random::<f64>() * 100.0,
                    0.0,
                )
            })
            .collect();
        let lifted: Vec<Point3<f64>> = plane
            .iter()
            .map(|p| p + Vector3::new(0.0, 0.0, 2.0))
            .collect();
        let res = icp(&plane, None, &lifted, &id, &o).unwrap();
        assert!(
            (res.translation.z + 2.0).abs() < 1e-9,
            "{}",
            res.translation
        );
        assert!(res.rotation.matrix().iter().all(|v| v.is_finite()));
        // Every point on one spot, on one line, or a plane against a volume: the shape
        // leaves the pose undetermined, refused before any iteration.
        let spot = vec![Point3::new(1.0, 1.0, 1.0); 10];
        let p2p = IcpOptions {
            metric: Metric::PointToPoint,
            ..o
        };
        let line: Vec<Point3<f64>> = (0..10)
            .map(|k| Point3::new(k as f64, 2.0 * k as f64, 0.5))
            .collect();
        let volume: Vec<Point3<f64>> = (0..27)
            .map(|k| Point3::new((k % 3) as f64, ((k / 3) % 3) as f64, (k / 9) as f64))
            .collect();
        for (fixed, floating, says) in [
            (&spot, &volume, "one spot"),
            (&volume, &spot, "one spot"),
            (&line, &volume, "one line"),
            (&plane, &volume, "one plane"),
        ] {
            for opts in [&o, &p2p] {
                match icp(fixed, None, floating, &id, opts) {
                    Err(IcpError::Shape(m)) => assert!(m.contains(says), "{m}"),
                    other => panic!("{says}: {other:?}"),
                }
            }
        }
    }
}
