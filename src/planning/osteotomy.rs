//! Intertrochanteric femur osteotomy planning (book §6.1; spec planning §1): features
//! located from two tracked x-rays (points by triangulating rays, the head by its outline's
//! two cones, the shaft axis by two planes), the femur-shaft frame, and the wedge that the
//! surgeon's pose change asks for (angles about the shaft frame's fixed axes, errata A-2:
//! `R = R_z(γ) R_y(β) R_x(α)`). Lengths in mm.

use nalgebra::{Point3, Rotation3, Unit, Vector3};

/// The closest point of two rays `a1 + s d1` and `a2 + t d2`: the midpoint of their common
/// perpendicular, and its length (the residual). None for (near-)parallel rays.
pub fn triangulate(
    a1: &Point3<f64>,
    d1: &Vector3<f64>,
    a2: &Point3<f64>,
    d2: &Vector3<f64>,
) -> Option<(Point3<f64>, f64)> {
    let w0 = a1 - a2;
    let (a, b, c) = (d1.dot(d1), d1.dot(d2), d2.dot(d2));
    let (d, e) = (d1.dot(&w0), d2.dot(&w0));
    let den = a * c - b * b;
    if !(den.abs() > 1e-12 * a * c) || !den.is_finite() {
        return None;
    }
    let s = (b * e - c * d) / den;
    let t = (a * e - b * d) / den;
    let p1 = a1 + s * d1;
    let p2 = a2 + t * d2;
    Some((nalgebra::center(&p1, &p2), (p1 - p2).norm()))
}

/// A sphere (the femoral head) from its outline in two views: each view's source, the
/// detector point of the circle's centre, and the circle's radius on the detector (mm).
/// The centre is where the two cone axes meet; the radius `mean ‖C − S_k‖ sin φ_k`.
pub fn sphere_from_outlines(
    views: [(Point3<f64>, Point3<f64>, f64); 2],
) -> Option<(Point3<f64>, f64)> {
    let [(s1, c1, r1), (s2, c2, r2)] = views;
    let (centre, _) = triangulate(&s1, &(c1 - s1), &s2, &(c2 - s2))?;
    let radius = [(s1, c1, r1), (s2, c2, r2)]
        .iter()
        .map(|(s, c, rho)| (centre - s).norm() * (rho / (c - s).norm()).atan().sin())
        .sum::<f64>()
        / 2.0;
    Some((centre, radius))
}

/// The 3-D line of two image lines: each view's source and two detector points on its line
/// span a plane; the line is their intersection (a point on it, its unit direction).
pub fn line_from_views(
    views: [(Point3<f64>, Point3<f64>, Point3<f64>); 2],
) -> Option<(Point3<f64>, Unit<Vector3<f64>>)> {
    let normals: Vec<(Vector3<f64>, f64)> = views
        .iter()
        .map(|(s, p, q)| {
            let n = (p - s).cross(&(q - s)).normalize();
            (n, n.dot(&s.coords))
        })
        .collect();
    let (n1, h1) = normals[0];
    let (n2, h2) = normals[1];
    let dir = n1.cross(&n2);
    if !(dir.norm() > 1e-9) {
        return None;
    }
    // The point of the line nearest the origin: x = (h1 (n2 × d) + h2 (d × n1)) / |d|².
    let p = (h1 * n2.cross(&dir) + h2 * dir.cross(&n1)) / dir.norm_squared();
    Some((Point3::from(p), Unit::new_normalize(dir)))
}

/// The femur-shaft frame's axes (§1.3): z along the shaft (proximal), y the AP direction
/// made orthogonal to z, x = y × z. None if the AP direction is along the shaft.
pub fn shaft_frame(shaft: &Vector3<f64>, ap: &Vector3<f64>) -> Option<Rotation3<f64>> {
    let z = shaft.try_normalize(1e-12)?;
    let y = (ap - ap.dot(&z) * z).try_normalize(1e-9)?;
    let x = y.cross(&z);
    Some(Rotation3::from_matrix_unchecked(
        nalgebra::Matrix3::from_columns(&[x, y, z]),
    ))
}

/// The wedge of a pose change (§1.4), in the shaft frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wedge {
    /// `n' = R e_z`: the new cutting plane's normal.
    pub normal: Vector3<f64>,
    /// The wedge angle ω = arccos(n'·e_z) (rad).
    pub angle_rad: f64,
    /// The hinge line (the two planes' intersection): a point and its unit direction; None
    /// when ω = 0 (parallel planes).
    pub hinge: Option<(Point3<f64>, Vector3<f64>)>,
    /// The original plane `{p : e_z·p = 0}` and the new `{p : n'·(p − t) = 0}`, as
    /// (normal, offset) with `normal·p = offset`.
    pub planes: [(Vector3<f64>, f64); 2],
}

/// The wedge for flexion α (about x), varus/valgus β (about y), rotation γ (about z), all
/// about the fixed shaft axes, and the translation `t` (mm).
pub fn wedge(alpha: f64, beta: f64, gamma: f64, t: &Vector3<f64>) -> Wedge {
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), gamma)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), beta)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), alpha);
    let ez = Vector3::z();
    let n = r * ez;
    let angle_rad = n.dot(&ez).clamp(-1.0, 1.0).acos();
    let hinge = ez.cross(&n).try_normalize(1e-12).map(|h| {
        // e_z·p = 0 and n'·p = n'·t, nearest the origin: p in span(e_z, n') ⟂ h.
        let (a, b) = (0.0, n.dot(t));
        let c = ez.dot(&n);
        let den = 1.0 - c * c;
        let (u, v) = ((a - b * c) / den, (b - a * c) / den);
        (Point3::from(u * ez + v * n), h)
    });
    Wedge {
        normal: n,
        angle_rad,
        hinge,
        planes: [(ez, 0.0), (n, n.dot(t))],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Vector3<f64>, b: [f64; 3], tol: f64) {
        assert!((a - Vector3::from(b)).amax() <= tol, "{a:?} against {b:?}");
    }

    #[test]
    fn tv_01_a_15_degree_valgus_tilts_the_plane_about_y() {
        let w = wedge(0.0, 15f64.to_radians(), 0.0, &Vector3::zeros());
        close(&w.normal, [0.258819, 0.0, 0.965926], 1e-6);
        assert!((w.angle_rad.to_degrees() - 15.0).abs() < 1e-9);
        close(&w.hinge.unwrap().1, [0.0, 1.0, 0.0], 1e-12);
    }

    #[test]
    fn tv_02_the_wedge_angle_does_not_depend_on_the_rotation_about_the_shaft() {
        let deg = f64::to_radians;
        let w = wedge(deg(10.0), deg(15.0), 0.0, &Vector3::zeros());
        close(&w.normal, [0.254887, -0.173648, 0.951251], 1e-6);
        assert!((w.angle_rad.to_degrees() - 17.9639).abs() < 1e-4);
        close(&w.hinge.unwrap().1, [0.563030, 0.826436, 0.0], 1e-6);
        let w = wedge(deg(10.0), deg(15.0), deg(30.0), &Vector3::zeros());
        close(&w.normal, [0.307563, -0.022940, 0.951251], 1e-6);
        assert!((w.angle_rad.to_degrees() - 17.9639).abs() < 1e-4);
        close(&w.hinge.unwrap().1, [0.074381, 0.997230, 0.0], 1e-6);
        let w = wedge(deg(20.0), 0.0, deg(-25.0), &Vector3::zeros());
        assert!((w.angle_rad.to_degrees() - 20.0).abs() < 1e-9);
        let w = wedge(deg(5.0), deg(-12.0), deg(8.0), &Vector3::zeros());
        assert!((w.angle_rad.to_degrees() - 12.9859).abs() < 1e-4);
        assert!(wedge(0.0, 0.0, 0.3, &Vector3::zeros()).hinge.is_none());
        // The hinge point lies on both planes.
        let t = Vector3::new(2.0, -1.0, 4.0);
        let w = wedge(deg(10.0), deg(15.0), 0.0, &t);
        let (p, _) = w.hinge.unwrap();
        for (n, off) in w.planes {
            assert!((n.dot(&p.coords) - off).abs() < 1e-12);
        }
    }

    #[test]
    fn tv_03_the_shaft_frame_is_right_handed_with_y_along_ap() {
        let r = shaft_frame(&Vector3::new(0.1, 0.05, 1.0), &Vector3::new(0.0, 1.0, 0.2)).unwrap();
        let m = r.matrix();
        close(
            &m.column(2).into_owned(),
            [0.099381, 0.049690, 0.993808],
            1e-6,
        );
        close(
            &m.column(1).into_owned(),
            [-0.024964, 0.998562, -0.047432],
            1e-6,
        );
        close(
            &m.column(0).into_owned(),
            [0.994736, 0.020096, -0.100478],
            1e-6,
        );
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        assert!(shaft_frame(&Vector3::z(), &Vector3::z()).is_none());
    }

    #[test]
    fn tv_04_two_rays_triangulate_the_point_and_a_skewed_one_gives_the_midpoint() {
        let p = Point3::new(10.0, 20.0, 30.0);
        let (s1, s2) = (
            Point3::new(0.0, -1000.0, 0.0),
            Point3::new(-1000.0, 0.0, 0.0),
        );
        let (got, res) = triangulate(&s1, &(p - s1), &s2, &(p - s2)).unwrap();
        assert!((got - p).norm() < 1e-9 && res < 1e-9);
        let (got, res) =
            triangulate(&s1, &(p - s1 + Vector3::new(0.0, 0.0, 1.0)), &s2, &(p - s2)).unwrap();
        close(&got.coords, [10.01424, 19.98554, 30.49998], 1e-5);
        assert!((res - 0.99912).abs() < 1e-5);
        assert!(triangulate(&s1, &Vector3::x(), &s2, &Vector3::x()).is_none());
    }

    #[test]
    fn a_head_and_a_shaft_axis_are_recovered_from_two_views() {
        let centre = Point3::new(5.0, -3.0, 40.0);
        let radius = 22.0;
        let sources = [
            Point3::new(0.0, -1000.0, 0.0),
            Point3::new(-1000.0, 0.0, 0.0),
        ];
        // The outline's centre on a detector 300 mm behind the centre, and the radius the
        // cone's half-angle gives there.
        let view = |s: Point3<f64>| {
            let d = centre - s;
            let detector = s + d * ((d.norm() + 300.0) / d.norm());
            let phi = (radius / d.norm()).asin();
            (s, detector, (detector - s).norm() * phi.tan())
        };
        let (c, r) = sphere_from_outlines([view(sources[0]), view(sources[1])]).unwrap();
        assert!((c - centre).norm() < 1e-9);
        assert!((r - radius).abs() < 1e-9);
        let (a, dir) = (
            Point3::new(1.0, 2.0, 3.0),
            Vector3::new(0.1, 0.05, 1.0).normalize(),
        );
        let image = |s: Point3<f64>| (s, a, a + 100.0 * dir);
        let (p, d) = line_from_views([image(sources[0]), image(sources[1])]).unwrap();
        assert!(d.cross(&dir).norm() < 1e-12);
        assert!((p - a).cross(&dir).norm() < 1e-9);
    }
}
