//! Tracking-system geometry (spec registration.md §10.2, book App. A "Infrared Tracking"):
//! three-line-camera plane intersection (TV-TRK-1), stereo pinhole cameras with midpoint
//! triangulation, the working volume, the facing test for flat markers and the camera-frame
//! noise model. The camera base frame C has z along the boresight and x along the baseline.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Geometry that does not determine a point.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrackingError {
    /// The planes or rays do not meet in one point (parallel, or a shared direction).
    #[error("the system is singular: the planes or rays do not determine one point")]
    Singular,
    /// The point is behind a camera.
    #[error("the point is behind the camera")]
    Behind,
}

/// A line camera of a three-camera tracker (App. A, Fig. A.1): centre c, unit optical axis
/// a, unit sensor-line direction s ⟂ a, focal length f.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineCamera {
    /// c.
    pub centre: Point3<f64>,
    /// a (unit).
    pub axis: Vector3<f64>,
    /// s (unit, ⟂ a).
    pub sensor: Vector3<f64>,
    /// f.
    pub focal: f64,
}

impl LineCamera {
    /// TV-TRK-1's measurement `ξ = f (s·(P − c)) / (a·(P − c))`.
    pub fn measure(&self, p: &Point3<f64>) -> Result<f64, TrackingError> {
        let d = p - self.centre;
        let depth = self.axis.dot(&d);
        if !(depth > 0.0) {
            return Err(TrackingError::Behind);
        }
        Ok(self.focal * self.sensor.dot(&d) / depth)
    }

    /// The plane of all points measured at ξ: normal `n = f s − ξ a` through c, returned as
    /// (n, n·c).
    pub fn plane(&self, xi: f64) -> (Vector3<f64>, f64) {
        let n = self.focal * self.sensor - xi * self.axis;
        (n, n.dot(&self.centre.coords))
    }
}

/// The point on three planes `n_i·P = d_i` (App. A: the marker is the intersection of the
/// three planes). Singular when the normals are (nearly) coplanar.
pub fn intersect_planes(planes: &[(Vector3<f64>, f64); 3]) -> Result<Point3<f64>, TrackingError> {
    let m = Matrix3::from_rows(&[
        planes[0].0.transpose(),
        planes[1].0.transpose(),
        planes[2].0.transpose(),
    ]);
    let scale = planes.iter().map(|(n, _)| n.norm()).product::<f64>();
    let det = m.determinant();
    if !(det.abs() > 1e-12 * scale) {
        return Err(TrackingError::Singular);
    }
    let rhs = Vector3::new(planes[0].1, planes[1].1, planes[2].1);
    m.lu()
        .solve(&rhs)
        .map(Point3::from)
        .ok_or(TrackingError::Singular)
}

/// Spec §10.2's midpoint triangulation of rays `c_k + λ d_k` (d_k unit):
/// `P = (Σ (I − d dᵀ))⁻¹ Σ (I − d dᵀ) c`, the point nearest all rays in least squares.
pub fn triangulate_midpoint(
    rays: &[(Point3<f64>, Vector3<f64>)],
) -> Result<Point3<f64>, TrackingError> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (c, d) in rays {
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        b += p * c.coords;
    }
    // Parallel rays leave A with a null direction along them: its smallest eigenvalue is 0.
    let ev = a.symmetric_eigenvalues();
    if !(ev.min() > 1e-12 * ev.max().max(f64::MIN_POSITIVE)) {
        return Err(TrackingError::Singular);
    }
    a.lu()
        .solve(&b)
        .map(Point3::from)
        .ok_or(TrackingError::Singular)
}

/// A pinhole camera: `base_from_camera` with the camera's z the optical axis, x to the
/// right of the image and y down; focal length and principal point in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    /// The camera's pose in the tracker's base frame.
    pub base_from_camera: Isometry3<f64>,
    /// f (px).
    pub focal_px: f64,
    /// Image width and height (px); the principal point is the centre.
    pub size_px: [f64; 2],
}

impl PinholeCamera {
    /// The pixel of a point of the base frame, None behind the camera or off the image.
    pub fn project(&self, p_in_base: &Point3<f64>) -> Option<[f64; 2]> {
        let p = self.base_from_camera.inverse_transform_point(p_in_base);
        if !(p.z > 0.0) {
            return None;
        }
        let u = self.size_px[0] / 2.0 + self.focal_px * p.x / p.z;
        let v = self.size_px[1] / 2.0 + self.focal_px * p.y / p.z;
        ((0.0..=self.size_px[0]).contains(&u) && (0.0..=self.size_px[1]).contains(&v))
            .then_some([u, v])
    }

    /// The ray (centre, unit direction) in the base frame through a pixel.
    pub fn ray(&self, px: [f64; 2]) -> (Point3<f64>, Vector3<f64>) {
        let d = Vector3::new(
            (px[0] - self.size_px[0] / 2.0) / self.focal_px,
            (px[1] - self.size_px[1] / 2.0) / self.focal_px,
            1.0,
        );
        let centre = Point3::from(self.base_from_camera.translation.vector);
        (centre, (self.base_from_camera.rotation * d).normalize())
    }

    /// The camera centre in the base frame.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(self.base_from_camera.translation.vector)
    }
}

/// A stereo pair toed in so the optical axes meet on the boresight (spec §10.2: baseline
/// 500 mm, axes meeting at 1500 mm, f = 2000 px, 1024 × 1024 px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StereoRig {
    /// Left and right cameras.
    pub cameras: [PinholeCamera; 2],
}

impl StereoRig {
    /// Cameras at x = ∓baseline/2 of the base frame, each turned about y towards the point
    /// (0, 0, convergence).
    pub fn new(baseline: f64, convergence: f64, focal_px: f64, size_px: [f64; 2]) -> Self {
        let camera = |x: f64| {
            let toe = (-x).atan2(convergence);
            PinholeCamera {
                base_from_camera: Isometry3::from_parts(
                    Translation3::new(x, 0.0, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), toe),
                ),
                focal_px,
                size_px,
            }
        };
        Self {
            cameras: [camera(-baseline / 2.0), camera(baseline / 2.0)],
        }
    }

    /// Both pixels of a point, None when either camera does not see it.
    pub fn project(&self, p: &Point3<f64>) -> Option<[[f64; 2]; 2]> {
        Some([self.cameras[0].project(p)?, self.cameras[1].project(p)?])
    }

    /// The point triangulated from a pixel pair by the midpoint method.
    pub fn triangulate(&self, px: [[f64; 2]; 2]) -> Result<Point3<f64>, TrackingError> {
        triangulate_midpoint(&[self.cameras[0].ray(px[0]), self.cameras[1].ray(px[1])])
    }

    /// The pixel noise σ_px giving a 3-D RMS error of `rms` at `p`, from the linearised
    /// triangulation: RMS = σ_px √trace(J Jᵀ), J = ∂P/∂pixels (central differences).
    pub fn pixel_sigma_for_rms(&self, p: &Point3<f64>, rms: f64) -> Result<f64, TrackingError> {
        let px = self.project(p).ok_or(TrackingError::Behind)?;
        let h = 1e-3;
        let mut sum = 0.0;
        for cam in 0..2 {
            for axis in 0..2 {
                let mut plus = px;
                let mut minus = px;
                plus[cam][axis] += h;
                minus[cam][axis] -= h;
                let d = (self.triangulate(plus)? - self.triangulate(minus)?) / (2.0 * h);
                sum += d.norm_squared();
            }
        }
        Ok(rms / sum.sqrt())
    }
}

/// The tracker's working volume (spec §10.2: a frustum from 950 to 2400 mm depth, within
/// ±25° of the boresight): a point of the base frame is inside when its depth is within
/// [near, far] and its angle from the boresight at most the half-angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkingVolume {
    /// Nearest depth.
    pub near: f64,
    /// Farthest depth.
    pub far: f64,
    /// Half-angle (rad) of the cone about the boresight.
    pub half_angle_rad: f64,
}

impl WorkingVolume {
    /// Whether `p_in_base` lies in the volume.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let lateral = p.x.hypot(p.y);
        p.z >= self.near && p.z <= self.far && lateral.atan2(p.z) <= self.half_angle_rad
    }

    /// The 8 corners of the volume's square frustum (the cone's bounding pyramid), near
    /// face first, counter-clockwise, for drawing.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let t = self.half_angle_rad.tan();
        let face = |z: f64| {
            let r = z * t;
            [
                Point3::new(-r, -r, z),
                Point3::new(r, -r, z),
                Point3::new(r, r, z),
                Point3::new(-r, r, z),
            ]
        };
        let (n, f) = (face(self.near), face(self.far));
        [n[0], n[1], n[2], n[3], f[0], f[1], f[2], f[3]]
    }
}

/// The facing test for flat markers and LEDs (spec §10.2): the angle between the marker's
/// normal and the direction to the camera is below `max_angle_rad`.
pub fn faces(
    normal: &Vector3<f64>,
    marker: &Point3<f64>,
    camera: &Point3<f64>,
    max_angle_rad: f64,
) -> bool {
    crate::math::angle_between(normal, &(camera - marker)) < max_angle_rad
}

/// 3-D measurement noise with covariance diag(σ_lat², σ_lat², σ_depth²) in the camera base
/// frame (spec §10.2's alternative to pixel noise). Defaults σ_lat = 0.04 mm and σ_depth =
/// 0.08 mm give a 3-D RMS of ≈ 0.098 mm, the book's "within 0.1 mm" (§1.1.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraNoise {
    /// σ along the base frame's x and y.
    pub sigma_lateral: f64,
    /// σ along the boresight.
    pub sigma_depth: f64,
}

impl CameraNoise {
    /// The expected 3-D RMS √(2σ_lat² + σ_depth²).
    pub fn rms(&self) -> f64 {
        (2.0 * self.sigma_lateral.powi(2) + self.sigma_depth.powi(2)).sqrt()
    }

    /// The noise scaled so that its RMS is `rms`, keeping the depth/lateral ratio.
    pub fn with_rms(&self, rms: f64) -> Self {
        let k = rms / self.rms();
        Self {
            sigma_lateral: k * self.sigma_lateral,
            sigma_depth: k * self.sigma_depth,
        }
    }

    /// One offset in the base frame; always three normal draws, in x, y, z order, so a
    /// change of σ does not shift the stream.
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> Vector3<f64> {
        let mut z = [0.0; 3];
        for v in &mut z {
            *v = StandardNormal.sample(rng);
        }
        Vector3::new(
            self.sigma_lateral * z[0],
            self.sigma_lateral * z[1],
            self.sigma_depth * z[2],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rotation::Quat;
    use crate::registration::kabsch;
    use crate::rng::rng_for;
    use rand::RngExt;

    fn tv_trk_1_cameras() -> [LineCamera; 3] {
        let c = |centre: [f64; 3], a: [f64; 3], s: [f64; 3]| LineCamera {
            centre: Point3::from(centre),
            axis: Vector3::from(a).normalize(),
            sensor: Vector3::from(s).normalize(),
            focal: 50.0,
        };
        [
            c([-450.0, 0.0, 0.0], [0.3, 0.0, 1.0], [1.0, 0.0, -0.3]),
            c([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
            c([450.0, 0.0, 0.0], [-0.3, 0.0, 1.0], [1.0, 0.0, 0.3]),
        ]
    }

    #[test]
    fn tv_trk_1_three_line_cameras() {
        let cams = tv_trk_1_cameras();
        let p = Point3::new(30.0, -40.0, 1500.0);
        let xi: Vec<f64> = cams.iter().map(|c| c.measure(&p).unwrap()).collect();
        let want = [0.912409, -1.333333, 0.922509];
        for (x, w) in xi.iter().zip(want) {
            assert!((x - w).abs() < 5e-7, "ξ = {xi:?}");
        }
        let planes = [
            cams[0].plane(xi[0]),
            cams[1].plane(xi[1]),
            cams[2].plane(xi[2]),
        ];
        let got = intersect_planes(&planes).unwrap();
        assert!((got - p).norm() < 1e-9, "{got}");
        // All three sensor lines in the x–z plane: every plane contains the y direction,
        // the normals are coplanar and the system is singular.
        let mut same = cams;
        same[1].sensor = Vector3::x();
        let planes = [0, 1, 2].map(|i| same[i].plane(same[i].measure(&p).unwrap()));
        assert_eq!(intersect_planes(&planes), Err(TrackingError::Singular));
        assert_eq!(
            cams[1].measure(&Point3::new(0.0, 0.0, -5.0)),
            Err(TrackingError::Behind)
        );
    }

    fn spec_rig() -> StereoRig {
        StereoRig::new(500.0, 1500.0, 2000.0, [1024.0, 1024.0])
    }

    #[test]
    fn tv_trk_2_stereo_triangulation_noise_and_tool_pose() {
        let rig = spec_rig();
        // Noise-free triangulation is exact across the volume.
        let mut r = rng_for(1, "points");
        for _ in 0..200 {
            let p = Point3::new(
                (r.random::<f64>() - 0.5) * 300.0,
                (r.random::<f64>() - 0.5) * 300.0,
                1200.0 + r.random::<f64>() * 800.0,
            );
            let px = rig.project(&p).unwrap();
            assert!((rig.triangulate(px).unwrap() - p).norm() < 1e-9);
        }
        // Pixel noise chosen for 0.1 mm RMS at 1.5 m gives it within ±20 % over 10⁴ samples,
        // with depth noise 2–3× the lateral.
        let p = Point3::new(20.0, -10.0, 1500.0);
        let sigma_px = rig.pixel_sigma_for_rms(&p, 0.1).unwrap();
        let px = rig.project(&p).unwrap();
        let mut noise = rng_for(2, "pixels");
        let (mut sum, mut lat, mut depth) = (0.0, 0.0, 0.0);
        let n = 10_000;
        for _ in 0..n {
            let mut q = px;
            for c in &mut q {
                for v in c.iter_mut() {
                    let z: f64 = StandardNormal.sample(&mut noise);
                    *v += sigma_px * z;
                }
            }
            let e = rig.triangulate(q).unwrap() - p;
            sum += e.norm_squared();
            lat += e.x * e.x;
            depth += e.z * e.z;
        }
        let rms = (sum / n as f64).sqrt();
        assert!((rms - 0.1).abs() < 0.02, "rms {rms}");
        // Pinhole noise at this baseline puts the depth error at 2Z/b = 6× the lateral (the
        // disparity's lever), not the spec's "2–3×", which holds for the camera-frame noise
        // model below (σ_depth = 2 σ_lat).
        let ratio = (depth / lat).sqrt();
        assert!(
            (ratio - 2.0 * 1500.0 / 500.0).abs() < 0.6,
            "depth/lateral {ratio}"
        );
        // A planar Y tool of four markers, arms 50–80 mm, tip 150 mm from the centroid,
        // under the camera-frame noise: orientation ≤ 0.15° RMS, tip ≤ 0.3 mm RMS.
        let markers = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 80.0, 0.0),
            Point3::new(-50.0, -45.0, 0.0),
            Point3::new(60.0, -40.0, 0.0),
        ];
        let centroid = markers.iter().map(|m| m.coords).sum::<Vector3<f64>>() / 4.0;
        let tip = Point3::from(centroid + Vector3::new(0.0, -150.0, 0.0));
        let base_from_tool = Isometry3::new(
            Vector3::new(30.0, 20.0, 1500.0),
            Vector3::new(0.4, -0.2, 0.1),
        );
        let truth: Vec<Point3<f64>> = markers.iter().map(|m| base_from_tool * m).collect();
        let noise = CameraNoise {
            sigma_lateral: 0.04,
            sigma_depth: 0.08,
        };
        assert!((noise.rms() - 0.098).abs() < 1e-3);
        let mut rng = rng_for(3, "marker noise");
        let (mut ang, mut tip_sq, mut marker_sq) = (0.0, 0.0, 0.0);
        let trials = 5000;
        for _ in 0..trials {
            let measured: Vec<Point3<f64>> =
                truth.iter().map(|p| p + noise.draw(&mut rng)).collect();
            marker_sq += measured
                .iter()
                .zip(&truth)
                .map(|(m, t)| (m - t).norm_squared())
                .sum::<f64>()
                / 4.0;
            let reg = kabsch(&measured, &markers).unwrap();
            let est = reg.isometry();
            ang += est.rotation.angle_to(&base_from_tool.rotation).powi(2);
            tip_sq += (est * tip - base_from_tool * tip).norm_squared();
        }
        let ang_deg = (ang / trials as f64).sqrt().to_degrees();
        let tip_mm = (tip_sq / trials as f64).sqrt();
        let marker_mm = (marker_sq / trials as f64).sqrt();
        assert!((marker_mm - 0.098).abs() < 0.01, "marker rms {marker_mm}");
        assert!(ang_deg <= 0.15, "orientation {ang_deg}°");
        assert!(tip_mm <= 0.3, "tip {tip_mm} mm");
        assert!(
            tip_mm > 0.05,
            "the tip error is lever-arm amplified, not zero: {tip_mm}"
        );
    }

    #[test]
    fn tv_trk_3_working_volume_and_quaternion_output() {
        let v = WorkingVolume {
            near: 950.0,
            far: 2400.0,
            half_angle_rad: 25f64.to_radians(),
        };
        assert!(v.contains(&Point3::new(0.0, 0.0, 1500.0)));
        assert!(!v.contains(&Point3::new(0.0, 0.0, 900.0)));
        assert!(!v.contains(&Point3::new(0.0, 0.0, 2500.0)));
        let edge = 1500.0 * 25f64.to_radians().tan();
        assert!(v.contains(&Point3::new(edge * 0.99, 0.0, 1500.0)));
        assert!(!v.contains(&Point3::new(edge * 1.01, 0.0, 1500.0)));
        assert!(!v.contains(&Point3::new(f64::NAN, 0.0, 1500.0)));
        // π about z is (0, 0, 0, 1) (Example 2.5), unit to 1e-12, canonical sign.
        let q = Quat::from_matrix(&crate::math::rotation::rot_z(std::f64::consts::PI));
        assert!(
            (q.0[0]).abs() < 1e-15 && q.0[1] == 0.0 && q.0[2] == 0.0 && q.0[3] == 1.0,
            "{q:?}"
        );
        let q = Quat([0.0, 0.0, -1.0, 0.0]).canonical();
        assert_eq!(q, Quat([0.0, 0.0, 1.0, 0.0]));
        assert_eq!(
            Quat([-0.5, 0.5, -0.5, 0.5]).canonical(),
            Quat([0.5, -0.5, 0.5, -0.5])
        );
        assert!((Quat::from_matrix(&crate::math::rotation::rot_x(1.0)).norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn faces_and_parallel_rays() {
        let m = Point3::origin();
        assert!(faces(
            &Vector3::z(),
            &m,
            &Point3::new(0.0, 1.0, 2.0),
            70f64.to_radians()
        ));
        assert!(!faces(
            &Vector3::z(),
            &m,
            &Point3::new(0.0, 3.0, 1.0),
            70f64.to_radians()
        ));
        let d = Vector3::z();
        assert_eq!(
            triangulate_midpoint(&[(Point3::origin(), d), (Point3::new(1.0, 0.0, 0.0), d)]),
            Err(TrackingError::Singular)
        );
    }
}
