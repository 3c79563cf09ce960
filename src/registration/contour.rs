//! Contour-based registration (book §5.3, §5.3.1, eqs. 5.6–5.10, Figs. 5.2, 5.7–5.9; spec
//! registration.md §5): the model's pose is found from projection rays through its
//! outlined contour, each of which must touch the moved model. Point registration with the
//! point–line distance in place of the point–point one.
//!
//! - 2-D: a convex model seen by 1-D cameras (the book's Fig. 5.7 set-up), linearised
//!   rotation, Levenberg–Marquardt damping and the book's multi-start (Fig. 5.9, errata §13
//!   item 20).
//! - 3-D: a triangle mesh, its occluding contour from each source, the tangent point of each
//!   ray on it, the 6-parameter linearised solve (eq. 5.5), multi-start.
//! - The femur head from two cones (Fig. 5.2): a sphere's centre and radius from two
//!   outlined circles, closed-form start and least-squares refinement.

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, SMatrix, SVector, Vector2, Vector3, Vector4};

/// The squared distance of point a from the line through u and v (eqs. 5.7–5.10), in any
/// dimension; the distance to u if u = v.
pub fn point_line_distance_sq<const D: usize>(
    a: &SVector<f64, D>,
    u: &SVector<f64, D>,
    v: &SVector<f64, D>,
) -> f64 {
    let d = v - u;
    let dd = d.dot(&d);
    if dd <= 0.0 {
        return (a - u).norm_squared();
    }
    let lambda = (a - u).dot(&d) / dd;
    (a - u - d * lambda).norm_squared()
}

/// A 2-D ellipse with semi-axes a (along x) and b, centred at the model origin (TV-CON-1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipse {
    /// Semi-axis along the model's x.
    pub a: f64,
    /// Semi-axis along the model's y.
    pub b: f64,
}

impl Ellipse {
    /// The two points where rays from the model-frame point q touch the ellipse (spec §5.3:
    /// φ = atan2(B, A) ± acos(1/√(A² + B²))); None from inside.
    pub fn tangent_points(&self, q: &Vector2<f64>) -> Option<[Vector2<f64>; 2]> {
        let (aa, bb) = (q.x / self.a, q.y / self.b);
        let r = (aa * aa + bb * bb).sqrt();
        if !(r > 1.0) {
            return None;
        }
        let base = bb.atan2(aa);
        let spread = (1.0 / r).acos();
        let at = |phi: f64| Vector2::new(self.a * phi.cos(), self.b * phi.sin());
        Some([at(base + spread), at(base - spread)])
    }
}

/// A 2-D pose `p ↦ R(θ) p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose2 {
    /// θ (rad).
    pub theta: f64,
    /// t.
    pub t: Vector2<f64>,
}

impl Pose2 {
    fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        nalgebra::Rotation2::new(self.theta) * p + self.t
    }

    fn inverse_apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        nalgebra::Rotation2::new(-self.theta) * (p - self.t)
    }
}

/// One 2-D camera's observation: its centre and the two contour rays' far points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View2 {
    /// The camera centre C.
    pub centre: Vector2<f64>,
    /// A point on each observed tangent line (besides C).
    pub through: [Vector2<f64>; 2],
}

/// How the 2-D problem is solved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contour2Options {
    /// Levenberg–Marquardt damping (false: undamped Gauss–Newton, the book's plain scheme).
    pub damped: bool,
    /// The start orientations (rad); the best final cost wins.
    pub starts: &'static [f64],
    /// The most iterations per start.
    pub max_iterations: usize,
}

/// The book's multi-start orientations (Fig. 5.9): −10°, −5°, 0°, 5°, 10°.
pub const STARTS_DEG: [f64; 5] = [-10.0, -5.0, 0.0, 5.0, 10.0];
static STARTS_RAD: [f64; 5] = [
    -0.174_532_925_199_432_95,
    -0.087_266_462_599_716_48,
    0.0,
    0.087_266_462_599_716_48,
    0.174_532_925_199_432_95,
];

impl Default for Contour2Options {
    fn default() -> Self {
        Self {
            damped: true,
            starts: &STARTS_RAD,
            max_iterations: 200,
        }
    }
}

/// A 2-D contour registration's answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contour2Result {
    /// The pose.
    pub pose: Pose2,
    /// Σ d² over the pairs at the answer.
    pub cost: f64,
    /// The start that won (rad) and its iterations.
    pub start: f64,
    /// See `start`.
    pub iterations: usize,
}

/// The residuals and their Jacobian at a pose: for each camera, the model's tangent points
/// paired with the observed lines by signed angle about C (spec §5.3 step 1).
fn residuals_2d(
    model: &Ellipse,
    views: &[View2],
    pose: &Pose2,
) -> Option<(Vec<f64>, Vec<[f64; 3]>)> {
    let mut r = Vec::new();
    let mut jac = Vec::new();
    for v in views {
        let tp = model.tangent_points(&pose.inverse_apply(&v.centre))?;
        let world: Vec<Vector2<f64>> = tp.iter().map(|p| pose.apply(p)).collect();
        let angle = |p: &Vector2<f64>| {
            let d = p - v.centre;
            d.y.atan2(d.x)
        };
        // Angles relative to the first observed line keep the order free of the ±π cut.
        let a0 = angle(&v.through[0]);
        let rel = |p: &Vector2<f64>| crate::math::wrap_angle(angle(p) - a0);
        let mut obs = [v.through[0], v.through[1]];
        obs.sort_by(|p, q| rel(p).total_cmp(&rel(q)));
        let mut model_pts = [(world[0], tp[0]), (world[1], tp[1])];
        model_pts.sort_by(|p, q| rel(&p.0).total_cmp(&rel(&q.0)));
        for (o, (w, _m)) in obs.iter().zip(&model_pts) {
            let dir = (o - v.centre).try_normalize(1e-300)?;
            let n = Vector2::new(-dir.y, dir.x);
            r.push(n.dot(&(w - v.centre)));
            // d/dθ of R p + t about the model origin's image t: J (w − t).
            let jw = Vector2::new(-(w.y - pose.t.y), w.x - pose.t.x);
            jac.push([n.dot(&jw), n.x, n.y]);
        }
    }
    Some((r, jac))
}

/// Registers a 2-D ellipse model from tangent lines (book §5.3, eq. 5.6; spec TV-CON-1).
pub fn register_2d(
    model: &Ellipse,
    views: &[View2],
    opts: &Contour2Options,
) -> Option<Contour2Result> {
    let mut best: Option<Contour2Result> = None;
    for &start in opts.starts {
        let mut pose = Pose2 {
            theta: start,
            t: Vector2::zeros(),
        };
        let mut lambda = 1e-3;
        let Some((r0, _)) = residuals_2d(model, views, &pose) else {
            continue;
        };
        let mut cost = r0.iter().map(|x| x * x).sum::<f64>();
        let mut iterations = 0;
        for _ in 0..opts.max_iterations {
            iterations += 1;
            let Some((r, j)) = residuals_2d(model, views, &pose) else {
                break;
            };
            let mut jtj = nalgebra::Matrix3::<f64>::zeros();
            let mut jtr = Vector3::zeros();
            for (ri, ji) in r.iter().zip(&j) {
                let jv = Vector3::from(*ji);
                jtj += jv * jv.transpose();
                jtr += jv * *ri;
            }
            let damp = if opts.damped { lambda } else { 0.0 };
            let a = jtj + Matrix3::from_diagonal(&jtj.diagonal()) * damp;
            let Some(delta) = a.lu().solve(&(-jtr)) else {
                break;
            };
            let trial = Pose2 {
                theta: pose.theta + delta.x,
                t: pose.t + Vector2::new(delta.y, delta.z),
            };
            let trial_cost = residuals_2d(model, views, &trial)
                .map(|(r, _)| r.iter().map(|x| x * x).sum::<f64>());
            match trial_cost {
                Some(c) if !opts.damped || c <= cost => {
                    pose = trial;
                    cost = c;
                    lambda *= 0.3;
                    if delta.norm() < 1e-10 {
                        break;
                    }
                }
                _ => {
                    lambda *= 10.0;
                    if lambda > 1e12 {
                        break;
                    }
                }
            }
        }
        if best.is_none_or(|b| cost < b.cost) {
            best = Some(Contour2Result {
                pose,
                cost,
                start,
                iterations,
            });
        }
    }
    best
}

/// A circle fitted to contour points (centroid and mean radius, spec §5.4 step 1).
pub fn fit_circle(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, f64)> {
    if points.is_empty() {
        return None;
    }
    let c = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let r = points.iter().map(|p| (p - c).norm()).sum::<f64>() / points.len() as f64;
    Some((c, r))
}

/// A sphere: centre and radius (mm).
pub type Sphere = (Vector3<f64>, f64);

/// The femur head from two (or more) views (book Fig. 5.2, spec §5.4 "two cones"): each
/// view's source and outlined contour points (world mm, on the detector). Returns the
/// closed-form start (X₀, R₀) and the refined (X, R).
pub fn sphere_from_cones(views: &[(Vector3<f64>, Vec<Vector3<f64>>)]) -> Option<(Sphere, Sphere)> {
    if views.len() < 2 {
        return None;
    }
    let cones: Vec<(Vector3<f64>, Vector3<f64>, f64)> = views
        .iter()
        .map(|(s, pts)| {
            let (m, r) = fit_circle(pts)?;
            let d = m - s;
            let dist = d.norm();
            Some((*s, d / dist, (r / dist).atan()))
        })
        .collect::<Option<_>>()?;
    let (s1, u1, _) = cones[0];
    let (s2, u2, _) = cones[1];
    let w = s1 - s2;
    let (a, b, c, d, e) = (
        u1.dot(&u1),
        u1.dot(&u2),
        u2.dot(&u2),
        u1.dot(&w),
        u2.dot(&w),
    );
    let den = a * c - b * b;
    if den.abs() < 1e-12 {
        return None;
    }
    let t1 = (b * e - c * d) / den;
    let t2 = (a * e - b * d) / den;
    let x0 = 0.5 * (s1 + u1 * t1 + s2 + u2 * t2);
    let r0 = cones
        .iter()
        .map(|(s, _, alpha)| (x0 - s).norm() * alpha.sin())
        .sum::<f64>()
        / cones.len() as f64;
    // Gauss–Newton on ‖(X − s) × ĝ‖ − R over every contour ray.
    let rays: Vec<(Vector3<f64>, Vector3<f64>)> = views
        .iter()
        .flat_map(|(s, pts)| {
            pts.iter()
                .filter_map(move |p| (p - s).try_normalize(1e-300).map(|g| (*s, g)))
        })
        .collect();
    let mut x = x0;
    let mut r = r0;
    for _ in 0..100 {
        let mut jtj = Matrix4::<f64>::zeros();
        let mut jtr = Vector4::zeros();
        for (s, g) in &rays {
            let cross = (x - s).cross(g);
            let n = cross.norm();
            if n <= 0.0 {
                continue;
            }
            let res = n - r;
            // d‖(X − s) × g‖/dX = (g × ((X − s) × g))/‖·‖.
            let dx = g.cross(&cross) / n;
            let jv = Vector4::new(dx.x, dx.y, dx.z, -1.0);
            jtj += jv * jv.transpose();
            jtr += jv * res;
        }
        let delta = jtj.lu().solve(&(-jtr))?;
        x += delta.xyz();
        r += delta.w;
        if delta.norm() < 1e-13 {
            break;
        }
    }
    Some(((x0, r0), (x, r)))
}

/// A triangle mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles (counter-clockwise seen from outside).
    pub triangles: Vec<[usize; 3]>,
}

impl Mesh {
    /// A UV-sphere mesh of the ellipsoid with semi-axes `axes`, bumped by `bump(direction)`
    /// (a radial scale), `rings` × `segments` facets.
    pub fn ellipsoid(
        axes: Vector3<f64>,
        rings: usize,
        segments: usize,
        bump: impl Fn(&Vector3<f64>) -> f64,
    ) -> Self {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        let rings = rings.max(3);
        let segments = segments.max(3);
        vertices.push(Point3::new(0.0, 0.0, axes.z * bump(&Vector3::z())));
        for i in 1..rings {
            let phi = std::f64::consts::PI * i as f64 / rings as f64;
            for j in 0..segments {
                let th = 2.0 * std::f64::consts::PI * j as f64 / segments as f64;
                let d = Vector3::new(phi.sin() * th.cos(), phi.sin() * th.sin(), phi.cos());
                vertices.push(Point3::from(d.component_mul(&axes) * bump(&d)));
            }
        }
        vertices.push(Point3::new(0.0, 0.0, -axes.z * bump(&-Vector3::z())));
        let last = vertices.len() - 1;
        let at = |i: usize, j: usize| 1 + (i - 1) * segments + j % segments;
        for j in 0..segments {
            triangles.push([0, at(1, j), at(1, j + 1)]);
            triangles.push([last, at(rings - 1, j + 1), at(rings - 1, j)]);
        }
        for i in 1..rings - 1 {
            for j in 0..segments {
                triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        Self {
            vertices,
            triangles,
        }
    }

    /// The occluding contour from `source` with the mesh at `pose`: the edges between a
    /// front- and a back-facing triangle (spec §5.4 step 2), as world segments with the
    /// model-frame ends.
    pub fn occluding_edges(
        &self,
        pose: &nalgebra::Isometry3<f64>,
        source: &Vector3<f64>,
    ) -> Vec<[Point3<f64>; 2]> {
        self.occluding_edges_with(&self.edge_faces(), pose, source)
    }

    /// Each edge shared by two triangles: (vertex a, vertex b, triangle 1, triangle 2),
    /// sorted, so the contour is found without rebuilding the adjacency.
    pub fn edge_faces(&self) -> Vec<(usize, usize, usize, usize)> {
        let mut half: Vec<(usize, usize, usize)> = Vec::with_capacity(3 * self.triangles.len());
        for (k, t) in self.triangles.iter().enumerate() {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                half.push((a.min(b), a.max(b), k));
            }
        }
        half.sort_unstable();
        half.windows(2)
            .filter(|w| w[0].0 == w[1].0 && w[0].1 == w[1].1)
            .map(|w| (w[0].0, w[0].1, w[0].2, w[1].2))
            .collect()
    }

    fn occluding_edges_with(
        &self,
        edges: &[(usize, usize, usize, usize)],
        pose: &nalgebra::Isometry3<f64>,
        source: &Vector3<f64>,
    ) -> Vec<[Point3<f64>; 2]> {
        let facing: Vec<bool> = self
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| pose * self.vertices[i]);
                let n = (b - a).cross(&(c - a));
                n.dot(&((a.coords + b.coords + c.coords) / 3.0 - source)) < 0.0
            })
            .collect();
        let out: Vec<[Point3<f64>; 2]> = edges
            .iter()
            .filter(|(_, _, f, g)| facing[*f] != facing[*g])
            .map(|(a, b, _, _)| [self.vertices[*a], self.vertices[*b]])
            .collect();
        out
    }
}

/// The point of segment [a, b] closest to the line through s along unit g.
fn closest_on_segment_to_line(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    s: &Vector3<f64>,
    g: &Vector3<f64>,
) -> Vector3<f64> {
    let d = b - a;
    let w = a - s;
    // Minimise ‖(I − ggᵀ)(w + λ d)‖² over λ ∈ [0, 1].
    let dp = d - g * g.dot(&d);
    let wp = w - g * g.dot(&w);
    let den = dp.dot(&dp);
    let lambda = if den > 0.0 {
        (-wp.dot(&dp) / den).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a + d * lambda
}

/// One contour ray: a source and a unit direction through an outlined contour point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// The x-ray source (world).
    pub source: Vector3<f64>,
    /// The unit direction.
    pub direction: Vector3<f64>,
}

/// A 3-D contour registration's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Contour3Result {
    /// The pose: world_from_model.
    pub pose: nalgebra::Isometry3<f64>,
    /// RMS of the ray–tangent-point distances (mm).
    pub rms: f64,
    /// Iterations of the winning start.
    pub iterations: usize,
}

/// The residual vectors and, per ray, its tangent point.
type TangentResiduals = (Vec<Vector3<f64>>, Vec<(Vector3<f64>, Ray)>);

/// World segments of the occluding contour seen from one source.
type SourceContour = (Vector3<f64>, Vec<[Vector3<f64>; 2]>);

fn tangent_residuals(
    mesh: &Mesh,
    edge_faces: &[(usize, usize, usize, usize)],
    pose: &nalgebra::Isometry3<f64>,
    rays: &[Ray],
) -> TangentResiduals {
    // The occluding contour per source, then each ray's tangent point on it.
    let mut by_source: Vec<SourceContour> = Vec::new();
    let mut res = Vec::with_capacity(rays.len());
    let mut pts = Vec::with_capacity(rays.len());
    for ray in rays {
        let idx = match by_source
            .iter()
            .position(|(s, _)| (s - ray.source).norm() < 1e-9)
        {
            Some(i) => i,
            None => {
                let edges = mesh
                    .occluding_edges_with(edge_faces, pose, &ray.source)
                    .into_iter()
                    .map(|[a, b]| [(pose * a).coords, (pose * b).coords])
                    .collect();
                by_source.push((ray.source, edges));
                by_source.len() - 1
            }
        };
        let edges = &by_source[idx].1;
        let g = ray.direction;
        let mut best = (f64::INFINITY, Vector3::zeros());
        for [a, b] in edges {
            let p = closest_on_segment_to_line(a, b, &ray.source, &g);
            let w = p - ray.source;
            let d = (w - g * g.dot(&w)).norm_squared();
            if d < best.0 {
                best = (d, p);
            }
        }
        if best.0.is_finite() {
            let w = best.1 - ray.source;
            res.push(w - g * g.dot(&w));
            pts.push((best.1, *ray));
        }
    }
    (res, pts)
}

/// Registers a mesh model to contour rays (book §5.3.1, spec §5.4 steps 2–5), from `init`
/// and the 7 default starts (0, ±5° about x, y, z); the lowest RMS wins.
pub fn register_3d(
    mesh: &Mesh,
    rays: &[Ray],
    init: &nalgebra::Isometry3<f64>,
    max_iterations: usize,
) -> Option<Contour3Result> {
    let mut starts = vec![*init];
    for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
        for sign in [1.0, -1.0] {
            let r = nalgebra::UnitQuaternion::from_scaled_axis(axis * (sign * 5.0f64.to_radians()));
            starts.push(nalgebra::Isometry3::from_parts(
                init.translation,
                r * init.rotation,
            ));
        }
    }
    let edge_faces = mesh.edge_faces();
    let mut best: Option<Contour3Result> = None;
    for start in starts {
        let mut pose = start;
        let mut iterations = 0;
        let mut lambda = 1e-3;
        let cost_of = |p: &nalgebra::Isometry3<f64>| {
            let (r, _) = tangent_residuals(mesh, &edge_faces, p, rays);
            (r.iter().map(|v| v.norm_squared()).sum::<f64>(), r.len())
        };
        let (mut cost, _) = cost_of(&pose);
        for _ in 0..max_iterations {
            iterations += 1;
            let (res, pts) = tangent_residuals(mesh, &edge_faces, &pose, rays);
            if res.is_empty() {
                break;
            }
            let mut jtj = SMatrix::<f64, 6, 6>::zeros();
            let mut jtr = SVector::<f64, 6>::zeros();
            for (r, (p, ray)) in res.iter().zip(&pts) {
                let g = ray.direction;
                let proj = Matrix3::identity() - g * g.transpose();
                // d(p)/d(ω, t) about the model origin's image: [−[p − c]× | I].
                let c = pose.translation.vector;
                let mut jm = SMatrix::<f64, 3, 6>::zeros();
                jm.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(-(proj * crate::math::rotation::skew(&(p - c)))));
                jm.fixed_view_mut::<3, 3>(0, 3).copy_from(&proj);
                jtj += jm.transpose() * jm;
                jtr += jm.transpose() * r;
            }
            let a = jtj + SMatrix::<f64, 6, 6>::from_diagonal(&jtj.diagonal()) * lambda;
            let Some(delta) = a.lu().solve(&(-jtr)) else {
                break;
            };
            let w = Vector3::new(delta[0], delta[1], delta[2]);
            let t = Vector3::new(delta[3], delta[4], delta[5]);
            // p' = δR (p − c) + c + t for the model origin's image c.
            let dr = Rotation3::from_scaled_axis(w);
            let trial = nalgebra::Isometry3::from_parts(
                (pose.translation.vector + t).into(),
                nalgebra::UnitQuaternion::from_rotation_matrix(&dr) * pose.rotation,
            );
            let (trial_cost, _) = cost_of(&trial);
            if trial_cost <= cost {
                pose = trial;
                cost = trial_cost;
                lambda *= 0.3;
                if delta.norm() < 1e-10 {
                    break;
                }
            } else {
                lambda *= 10.0;
                if lambda > 1e10 {
                    break;
                }
            }
        }
        let (res, _) = tangent_residuals(mesh, &edge_faces, &pose, rays);
        let rms =
            (res.iter().map(|v| v.norm_squared()).sum::<f64>() / res.len().max(1) as f64).sqrt();
        if best.as_ref().is_none_or(|b| rms < b.rms) {
            best = Some(Contour3Result {
                pose,
                rms,
                iterations,
            });
        }
    }
    best
}

/// Rays through the silhouette of `mesh` at `pose` seen from `source`: the midpoints of its
/// occluding-contour edges (the simulator's exact contour, spec §5.4 step 1).
pub fn silhouette_rays(
    mesh: &Mesh,
    pose: &nalgebra::Isometry3<f64>,
    source: &Vector3<f64>,
) -> Vec<Ray> {
    mesh.occluding_edges(pose, source)
        .iter()
        .filter_map(|[a, b]| {
            let m = (pose * a).coords * 0.5 + (pose * b).coords * 0.5;
            (m - source).try_normalize(1e-300).map(|direction| Ray {
                source: *source,
                direction,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use rand::RngExt;
    use rand_distr::{Distribution, Normal};

    fn v2(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn views_of(model: &Ellipse, pose: &Pose2, cameras: &[Vector2<f64>]) -> Vec<View2> {
        cameras
            .iter()
            .map(|c| {
                let tp = model.tangent_points(&pose.inverse_apply(c)).unwrap();
                View2 {
                    centre: *c,
                    through: [pose.apply(&tp[0]), pose.apply(&tp[1])],
                }
            })
            .collect()
    }

    #[test]
    fn point_line_distance_of_eqs_5_7_to_5_10() {
        let d = point_line_distance_sq(
            &Vector3::new(1.0, 1.0, 0.0),
            &Vector3::zeros(),
            &Vector3::new(2.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-15);
        let d = point_line_distance_sq(&v2(3.0, 4.0), &v2(0.0, 0.0), &v2(0.0, 0.0));
        assert!((d - 25.0).abs() < 1e-15);
    }

    #[test]
    fn tv_con_1_the_ellipse_from_two_cameras_and_the_axis_aligned_failure() {
        let model = Ellipse { a: 30.0, b: 15.0 };
        let truth = Pose2 {
            theta: 8f64.to_radians(),
            t: v2(3.0, -2.0),
        };
        let views = views_of(&model, &truth, &[v2(-150.0, -260.0), v2(280.0, 100.0)]);
        // The spec's observed tangent points.
        let want = [
            [v2(30.766306, -4.551217), v2(-25.848360, -1.273424)],
            [v2(-8.134630, 10.846436), v2(19.179381, -12.988802)],
        ];
        for (view, w) in views.iter().zip(&want) {
            for p in w {
                assert!(
                    view.through.iter().any(|q| (q - p).norm() < 1e-5),
                    "{p} not in {:?}",
                    view.through
                );
            }
        }
        for start in STARTS_DEG {
            let starts: &'static [f64] = Box::leak(Box::new([start.to_radians()]));
            let r = register_2d(
                &model,
                &views,
                &Contour2Options {
                    starts,
                    ..Default::default()
                },
            )
            .unwrap();
            let dtheta = crate::math::wrap_angle(2.0 * (r.pose.theta - truth.theta)) / 2.0;
            assert!(
                dtheta.abs().to_degrees() < 1e-6,
                "start {start}: θ {}",
                r.pose.theta.to_degrees()
            );
            assert!(
                (r.pose.t - truth.t).norm() < 1e-6 && r.cost < 1e-20,
                "start {start}: {r:?}"
            );
        }
        // Fig. 5.9: viewed along its axes, undamped Gauss–Newton from θ0 = 0 does not find it.
        let axis_views = views_of(&model, &truth, &[v2(0.0, -300.0), v2(300.0, 0.0)]);
        let plain = register_2d(
            &model,
            &axis_views,
            &Contour2Options {
                damped: false,
                starts: &[0.0],
                max_iterations: 200,
            },
        );
        let failed = plain.is_none_or(|r| {
            r.cost > 1e-12
                || (crate::math::wrap_angle(2.0 * (r.pose.theta - truth.theta)) / 2.0).abs() > 1e-3
        });
        assert!(failed, "undamped GN should fail here: {plain:?}");
        // The damped multi-start still solves it.
        let r = register_2d(&model, &axis_views, &Contour2Options::default()).unwrap();
        eprintln!(
            "TV-CON-1 axis-aligned: undamped {plain:?}; damped multi-start θ {:.6}°, cost {:e}",
            r.pose.theta.to_degrees(),
            r.cost
        );
    }

    /// The 72 silhouette points of the sphere (x, r) seen from `s` on the plane through `d0`
    /// with normal `n`.
    fn sphere_silhouette(
        x: &Vector3<f64>,
        r: f64,
        s: &Vector3<f64>,
        d0: &Vector3<f64>,
        n: &Vector3<f64>,
    ) -> Vec<Vector3<f64>> {
        let u = (x - s).normalize();
        let alpha = (r / (x - s).norm()).asin();
        let e1 = u.cross(&Vector3::y()).normalize();
        let e2 = u.cross(&e1);
        (0..72)
            .map(|k| {
                let phi = k as f64 * 5f64.to_radians();
                let g = u * alpha.cos() + (e1 * phi.cos() + e2 * phi.sin()) * alpha.sin();
                let lambda = (d0 - s).dot(n) / g.dot(n);
                s + g * lambda
            })
            .collect()
    }

    #[test]
    fn tv_con_2_the_femur_head_from_two_cones() {
        let (x, r) = (Vector3::new(5.0, 10.0, -3.0), 24.0);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), 60f64.to_radians());
        let s1 = Vector3::new(0.0, 0.0, 1000.0);
        let (d1, n1) = (Vector3::new(0.0, 0.0, -300.0), Vector3::z());
        let (s2, d2, n2) = (ry * s1, ry * d1, ry * n1);
        assert!((s2 - Vector3::new(866.025404, 0.0, 500.0)).norm() < 1e-6);
        let v1 = sphere_silhouette(&x, r, &s1, &d1, &n1);
        let v2 = sphere_silhouette(&x, r, &s2, &d2, &n2);
        let (c1, r1) = fit_circle(&v1).unwrap();
        assert!(
            (c1 - Vector3::new(6.482415, 12.964829, -300.0)).norm() < 2e-3
                && (r1 - 31.1166).abs() < 2e-3,
            "{c1} {r1}"
        );
        let (c2, r2) = fit_circle(&v2).unwrap();
        assert!(
            (c2 - Vector3::new(-256.483504, 13.040674, -155.757540)).norm() < 2e-3
                && (r2 - 31.2986).abs() < 2e-3,
            "{c2} {r2}"
        );
        let ((x0, r0), (xf, rf)) =
            sphere_from_cones(&[(s1, v1.clone()), (s2, v2.clone())]).unwrap();
        assert!(
            (x0 - Vector3::new(5.001437, 10.002882, -3.000872)).norm() < 1e-3
                && (r0 - 24.0008).abs() < 1e-3,
            "{x0} {r0}"
        );
        assert!((xf - x).norm() < 1e-8 && (rf - r).abs() < 1e-8, "{xf} {rf}");
        // σ = 0.2 mm on the contour points.
        let mut rng = crate::rng::rng_for(2, "tv_con_2");
        let noise = Normal::new(0.0, 0.2).unwrap();
        let mut jitter = |pts: &[Vector3<f64>], n: &Vector3<f64>| -> Vec<Vector3<f64>> {
            pts.iter()
                .map(|p| {
                    let d = Vector3::new(
                        noise.sample(&mut rng),
                        noise.sample(&mut rng),
                        noise.sample(&mut rng),
                    );
                    p + (d - n * n.dot(&d))
                })
                .collect()
        };
        let (nv1, nv2) = (jitter(&v1, &n1), jitter(&v2, &n2));
        let (_, (xn, rn)) = sphere_from_cones(&[(s1, nv1), (s2, nv2)]).unwrap();
        assert!((xn - x).norm() < 0.1 && (rn - r).abs() < 0.1, "{xn} {rn}");
    }

    #[test]
    fn tv_con_3_a_bumped_ellipsoid_from_two_views() {
        let mesh = Mesh::ellipsoid(Vector3::new(15.0, 10.0, 30.0), 90, 140, |d| {
            1.0 + 0.15 * (-((d - Vector3::new(0.6, 0.0, 0.8)).norm_squared()) / 0.1).exp()
                + 0.12 * (-((d - Vector3::new(-0.3, 0.8, -0.5)).norm_squared()) / 0.08).exp()
        });
        let truth = Isometry3::from_parts(
            Translation3::new(2.0, -3.0, 4.0),
            UnitQuaternion::from_euler_angles(0.2, -0.1, 0.3),
        );
        // Two views 90° apart, neither along a principal axis of the model (along an axis,
        // the rotation about the third axis moves both silhouettes only to second order).
        let a = Vector3::new(0.3, 0.4, 1.0).normalize();
        let b = a.cross(&Vector3::y()).normalize();
        let sources = [a * 600.0, b * 600.0];
        let rays: Vec<Ray> = sources
            .iter()
            .flat_map(|s| silhouette_rays(&mesh, &truth, s))
            .collect();
        let perturb = Isometry3::from_parts(
            Translation3::new(5.0, -5.0, 5.0),
            UnitQuaternion::from_euler_angles(
                5f64.to_radians(),
                -5f64.to_radians(),
                5f64.to_radians(),
            ),
        );
        let init = perturb * truth;
        let r = register_3d(&mesh, &rays, &init, 100).unwrap();
        let rot = r.pose.rotation.angle_to(&truth.rotation).to_degrees();
        let shift = (r.pose.translation.vector - truth.translation.vector).norm();
        eprintln!(
            "TV-CON-3 noise-free: {} rays, rotation error {rot:.4}°, translation error {shift:.4} mm, RMS {:.2e} mm",
            rays.len(),
            r.rms
        );
        assert!(rot < 0.05 && shift < 0.05, "{rot}° {shift} mm");
        // 0.5 px of 0.3 mm on a detector 1000 mm from each source.
        let mut rng = crate::rng::rng_for(3, "tv_con_3");
        let noisy: Vec<Ray> = rays
            .iter()
            .map(|ray| {
                let axis = -ray.source.normalize();
                let p = ray.source + ray.direction * (1000.0 / ray.direction.dot(&axis));
                let d = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ) * 0.15
                    * 3f64.sqrt();
                let q = p + (d - axis * axis.dot(&d));
                Ray {
                    source: ray.source,
                    direction: (q - ray.source).normalize(),
                }
            })
            .collect();
        let r = register_3d(&mesh, &noisy, &init, 100).unwrap();
        let rot = r.pose.rotation.angle_to(&truth.rotation).to_degrees();
        let shift = (r.pose.translation.vector - truth.translation.vector).norm();
        eprintln!("TV-CON-3 noisy: rotation error {rot:.4}°, translation error {shift:.4} mm");
        assert!(rot < 0.5 && shift < 0.5, "{rot}° {shift} mm");
    }
}
