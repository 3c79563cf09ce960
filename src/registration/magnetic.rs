//! The magnetic tracker's measurement model (spec registration.md §10.3 [A]; book App. A
//! "Magnetic Tracking"): a field generator G with a cubic working volume, no line of
//! sight, noise that grows from the centre to the volume's faces, and a bias near metal.
//! Positions in the generator frame, in the caller's length unit (the spec's numbers are
//! mm).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// A metal object that distorts the field: the bias it adds at p is
/// `c · (r0 / ‖p − p_metal‖)³`, pointing away from the metal ([A]: the spec gives the
/// magnitude only), with the distance taken as at least r0 so that the bias stays finite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetalDistortion {
    /// The metal's centre (generator frame).
    pub position: Point3<f64>,
    /// c: the bias at distance r0 (length).
    pub strength: f64,
    /// r0 (length).
    pub reach: f64,
}

/// The tracker's field and noise.
#[derive(Clone, Debug, PartialEq)]
pub struct MagneticField {
    /// Half the side of the cubic working volume, centred on G's origin (250 mm for the
    /// spec's 500-mm cube).
    pub half_side: f64,
    /// Position noise σ per coordinate at the centre (0.5 mm); twice that at the faces.
    pub sigma_position: f64,
    /// Orientation noise σ per axis at the centre (rad; 0.2°); twice that at the faces.
    pub sigma_orientation: f64,
}

impl MagneticField {
    /// Where p lies between the centre (0) and the faces (1) of the cube: the largest of
    /// its coordinates over the half side. Above 1 it is outside.
    pub fn depth(&self, p: &Point3<f64>) -> f64 {
        p.coords.amax() / self.half_side
    }

    /// The noise scale at p: 1 at the centre, growing linearly to 2 at the faces.
    pub fn noise_scale(&self, p: &Point3<f64>) -> f64 {
        1.0 + self.depth(p).min(1.0)
    }

    /// The bias of `metals` (where they are now) at p (generator frame).
    pub fn bias(&self, p: &Point3<f64>, metals: &[MetalDistortion]) -> Vector3<f64> {
        metals
            .iter()
            .map(|m| {
                let away = p - m.position;
                let d = away.norm().max(m.reach);
                let direction = if away.norm() > 0.0 {
                    away / away.norm()
                } else {
                    Vector3::z()
                };
                direction * m.strength * (m.reach / d).powi(3)
            })
            .sum()
    }

    /// A measurement of a sensor at `generator_from_sensor`: the pose biased by `metals`
    /// and perturbed by the noise of its depth, or None outside the volume (or for a pose
    /// that is not finite). It draws six normal numbers whether or not the sensor is
    /// measured, so that where one sensor is never shifts the noise of the others.
    pub fn measure<R: Rng + ?Sized>(
        &self,
        generator_from_sensor: &Isometry3<f64>,
        metals: &[MetalDistortion],
        rng: &mut R,
    ) -> Option<Isometry3<f64>> {
        let mut z = [0.0; 6];
        for v in &mut z {
            *v = StandardNormal.sample(rng);
        }
        let p = Point3::from(generator_from_sensor.translation.vector);
        let finite = p.coords.iter().all(|c| c.is_finite())
            && generator_from_sensor
                .rotation
                .coords
                .iter()
                .all(|c| c.is_finite());
        if !finite || self.depth(&p) > 1.0 {
            return None;
        }
        let scale = self.noise_scale(&p);
        let dp = Vector3::new(z[0], z[1], z[2]) * self.sigma_position * scale;
        let dr = Vector3::new(z[3], z[4], z[5]) * self.sigma_orientation * scale;
        Some(Isometry3::from_parts(
            Translation3::from(p.coords + self.bias(&p, metals) + dp),
            UnitQuaternion::from_scaled_axis(dr) * generator_from_sensor.rotation,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> MagneticField {
        MagneticField {
            half_side: 250.0,
            sigma_position: 0.5,
            sigma_orientation: 0.2f64.to_radians(),
        }
    }

    /// Spec §10.3: σ = 0.5 mm and 0.2° at the centre, 2× at the boundary (8000 samples a
    /// place, estimated σ within 5 %).
    #[test]
    fn the_noise_is_the_spec_s_at_the_centre_and_doubles_at_the_faces() {
        let f = field();
        let mut rng = crate::rng::rng_for(3, "magnetic/noise");
        for (at, factor) in [(0.0, 1.0), (249.0, 1.996)] {
            let pose = Isometry3::translation(at, 0.0, 0.0);
            let (mut pos2, mut rot2, n) = (0.0, 0.0, 8000);
            for _ in 0..n {
                let m = f.measure(&pose, &[], &mut rng).unwrap();
                pos2 += (m.translation.vector - pose.translation.vector).norm_squared();
                rot2 += m.rotation.angle_to(&pose.rotation).powi(2);
            }
            let sigma_pos = (pos2 / (3.0 * n as f64)).sqrt();
            let sigma_rot = (rot2 / (3.0 * n as f64)).sqrt();
            assert!(
                (sigma_pos / (0.5 * factor) - 1.0).abs() < 0.05,
                "at {at}: σ {sigma_pos}"
            );
            assert!(
                (sigma_rot / (0.2f64.to_radians() * factor) - 1.0).abs() < 0.05,
                "at {at}: σ {} deg",
                sigma_rot.to_degrees()
            );
        }
    }

    /// Spec §10.3's test: the error grows near a metal object, and the bias is monotonic in
    /// the distance from it.
    #[test]
    fn the_bias_grows_towards_the_metal_and_falls_monotonically_with_distance() {
        let metal = MetalDistortion {
            position: Point3::new(100.0, 0.0, 0.0),
            strength: 2.0,
            reach: 20.0,
        };
        let f = field();
        let metals = [metal];
        let mut last = f64::INFINITY;
        for k in 0..50 {
            let p = Point3::new(100.0 - 20.0 - 4.0 * k as f64, 0.0, 0.0);
            let b = f.bias(&p, &metals);
            assert!(b.norm() < last, "not monotonic at {p}");
            assert!(b.x < 0.0, "points away from the metal");
            last = b.norm();
        }
        assert!((f.bias(&Point3::new(80.0, 0.0, 0.0), &metals).norm() - 2.0).abs() < 1e-12);
        assert!(f.bias(&metal.position, &metals).norm().is_finite());
        // Measured errors at the same depth (so the same noise): 25 mm from the metal the
        // bias (1.02 mm) adds to the noise; 175 mm from it, the noise alone remains.
        let mut rng = crate::rng::rng_for(4, "magnetic/metal");
        let rms = |x: f64, rng: &mut rand_chacha::ChaCha8Rng| {
            let pose = Isometry3::translation(x, 0.0, 0.0);
            let sum: f64 = (0..4000)
                .map(|_| {
                    (f.measure(&pose, &metals, rng).unwrap().translation.vector
                        - pose.translation.vector)
                        .norm_squared()
                })
                .sum();
            (sum / 4000.0).sqrt()
        };
        let noise = 3f64.sqrt() * 0.5 * 1.3;
        let near = rms(75.0, &mut rng);
        let far = rms(-75.0, &mut rng);
        let biased = (noise * noise + 2.0f64 * 2.0 * (20.0f64 / 25.0).powi(6)).sqrt();
        assert!(
            (far / noise - 1.0).abs() < 0.05,
            "far {far} vs noise {noise}"
        );
        assert!(
            (near / biased - 1.0).abs() < 0.05,
            "near {near} vs {biased}"
        );
        assert!(near > far + 0.3, "{near} {far}");
    }

    #[test]
    fn outside_the_volume_or_not_finite_is_not_measured_and_draws_the_same() {
        let f = field();
        let mut a = crate::rng::rng_for(5, "magnetic/draws");
        let mut b = a.clone();
        assert!(
            f.measure(&Isometry3::translation(0.0, 251.0, 0.0), &[], &mut a)
                .is_none()
        );
        assert!(
            f.measure(&Isometry3::translation(f64::NAN, 0.0, 0.0), &[], &mut a)
                .is_none()
        );
        assert!(f.measure(&Isometry3::identity(), &[], &mut b).is_some());
        assert!(f.measure(&Isometry3::identity(), &[], &mut b).is_some());
        // Two refused measurements consumed what two taken ones did.
        let (x, y): (f64, f64) = (StandardNormal.sample(&mut a), StandardNormal.sample(&mut b));
        assert_eq!(x, y);
    }
}
