//! Radiosurgery beams and their dose per unit weight (book §6.2, Fig. 6.21; spec
//! planning §2.3): a cylinder or a cone from the source through the aim point, and three
//! dose models: binary (inside or not, the book's baseline), depth (a percent-depth-dose
//! table from the skin), and full (depth × inverse square × a Gaussian penumbra). Lengths in
//! mm, as the planning grid is.

use nalgebra::{Point3, Vector3};

/// The collimator's opening.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Collimator {
    /// A cylinder of the collimator's radius (book §6.2).
    Cylinder,
    /// A cone with its apex at the source, the collimator's radius at the aim point (Fig. 6.21).
    Cone,
}

/// One beam: from `source_mm` through `aim_mm`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// The source (the LINAC's focal spot).
    pub source_mm: Point3<f64>,
    /// The aim point (this beam's isocentre).
    pub aim_mm: Point3<f64>,
    /// The beam's radius at the aim point's distance.
    pub radius_mm: f64,
    /// Cylinder or cone.
    pub collimator: Collimator,
}

/// A percent-depth-dose table: (depth mm, relative dose), depths increasing; linear between
/// entries, the last value beyond the last depth.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthDose {
    /// The table.
    pub table: Vec<(f64, f64)>,
}

impl DepthDose {
    /// The spec's default (§2.3, [X], only to make it runnable): linear build-up from 0.5 at
    /// the skin to 1 at 15 mm, then `exp(−0.0045 /mm · (d − 15))`, tabulated every 5 mm to
    /// 400 mm.
    pub fn default_table() -> DepthDose {
        let mut table = vec![(0.0, 0.5), (15.0, 1.0)];
        let mut d: f64 = 20.0;
        while d <= 400.0 {
            table.push((d, (-0.0045 * (d - 15.0)).exp()));
            d += 5.0;
        }
        DepthDose { table }
    }

    /// The relative dose at `depth_mm` (the first entry's value above the skin).
    pub fn at(&self, depth_mm: f64) -> f64 {
        let t = &self.table;
        let Some(first) = t.first() else {
            return 1.0;
        };
        if depth_mm <= first.0 {
            return first.1;
        }
        let k = t.partition_point(|e| e.0 <= depth_mm);
        if k >= t.len() {
            return t[t.len() - 1].1;
        }
        let (d0, v0) = t[k - 1];
        let (d1, v1) = t[k];
        v0 + (v1 - v0) * (depth_mm - d0) / (d1 - d0)
    }
}

/// How a beam's dose falls off (spec §2.3).
#[derive(Clone, Debug, PartialEq)]
pub enum DoseModel {
    /// 1 inside the beam, 0 outside (the book's baseline; the LP test vectors use it).
    Binary,
    /// Inside × the depth-dose table at the depth below the skin.
    Depth(DepthDose),
    /// Depth × inverse square `(SAD/s)²` × the penumbra `½ erfc((r − ρ s/SAD)/(√2 σ))`.
    Full {
        /// The depth-dose table.
        depth: DepthDose,
        /// The penumbra's σ (mm); the spec's default is 1.5.
        sigma_mm: f64,
    },
}

impl Beam {
    /// The unit axis from the source to the aim point.
    pub fn axis(&self) -> Vector3<f64> {
        (self.aim_mm - self.source_mm).normalize()
    }

    /// The source-to-aim distance (SAD, mm).
    pub fn sad_mm(&self) -> f64 {
        (self.aim_mm - self.source_mm).norm()
    }

    /// (s, r): the distance of `p` along the axis from the source, and from the axis.
    pub fn axial_radial(&self, p: &Point3<f64>) -> (f64, f64) {
        let u = self.axis();
        let w = p - self.source_mm;
        let s = w.dot(&u);
        (s, (w - s * u).norm())
    }

    /// The beam's radius at distance `s` from the source.
    pub fn radius_at(&self, s: f64) -> f64 {
        match self.collimator {
            Collimator::Cylinder => self.radius_mm,
            Collimator::Cone => self.radius_mm * s / self.sad_mm(),
        }
    }

    /// Whether `p` is inside the beam (downstream of the source, within its radius).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let (s, r) = self.axial_radial(p);
        s > 0.0 && r <= self.radius_at(s)
    }

    /// The dose factor `a` at `p` per unit weight under `model`; `depth_mm` is the depth of
    /// `p` below the skin along the beam (used by the depth and full models).
    pub fn factor(&self, p: &Point3<f64>, model: &DoseModel, depth_mm: f64) -> f64 {
        let (s, r) = self.axial_radial(p);
        if s <= 0.0 {
            return 0.0;
        }
        let edge = self.radius_at(s);
        match model {
            DoseModel::Binary => f64::from(u8::from(r <= edge)),
            DoseModel::Depth(pdd) => {
                if r <= edge {
                    pdd.at(depth_mm)
                } else {
                    0.0
                }
            }
            DoseModel::Full { depth, sigma_mm } => {
                let sad = self.sad_mm();
                let penumbra = 0.5 * erfc((r - edge) / (std::f64::consts::SQRT_2 * sigma_mm));
                depth.at(depth_mm) * (sad / s).powi(2) * penumbra
            }
        }
    }
}

/// The complementary error function (Numerical Recipes' erfcc, fractional error < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let y = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { y } else { 2.0 - y }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beam(source: [f64; 3], collimator: Collimator) -> Beam {
        Beam {
            source_mm: Point3::from(source),
            aim_mm: Point3::origin(),
            radius_mm: 10.0,
            collimator,
        }
    }

    #[test]
    fn a_cylinder_keeps_its_radius_and_a_cone_widens_from_the_source() {
        let cyl = beam([0.0, 0.0, 800.0], Collimator::Cylinder);
        let cone = beam([0.0, 0.0, 800.0], Collimator::Cone);
        let p = Point3::new(9.0, 0.0, 400.0); // halfway: the cone's radius is 5 there
        assert!(cyl.contains(&p) && !cone.contains(&p));
        let q = Point3::new(14.0, 0.0, -400.0); // beyond the aim: the cone's radius is 15
        assert!(!cyl.contains(&q) && cone.contains(&q));
        // Behind the source, nothing.
        assert!(!cyl.contains(&Point3::new(0.0, 0.0, 900.0)));
        assert_eq!(cone.radius_at(800.0), 10.0);
    }

    /// TV-17 (Fig. 6.4): one beam gives a healthy point on its path the target's dose; two
    /// crossing beams of half the weight give it half.
    #[test]
    fn tv_17_crossing_beams_share_the_dose_of_the_path() {
        let z = beam([0.0, 0.0, 800.0], Collimator::Cylinder);
        let x = beam([800.0, 0.0, 0.0], Collimator::Cylinder);
        let dose = |beams: &[(Beam, f64)], p: [f64; 3]| -> f64 {
            beams
                .iter()
                .map(|(b, w)| w * b.factor(&Point3::from(p), &DoseModel::Binary, 0.0))
                .sum()
        };
        assert_eq!(dose(&[(z, 2000.0)], [0.0, 0.0, 50.0]), 2000.0);
        let two = [(z, 1000.0), (x, 1000.0)];
        assert_eq!(dose(&two, [0.0, 0.0, 0.0]), 2000.0);
        assert_eq!(dose(&two, [0.0, 0.0, 50.0]), 1000.0);
        assert_eq!(dose(&two, [50.0, 0.0, 0.0]), 1000.0);
        // N non-coplanar beams of equal weight: a point inside one of them gets 2000/N.
        let n = 8;
        let beams: Vec<(Beam, f64)> = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                let d = Vector3::new(a.cos(), a.sin(), 0.7).normalize() * 800.0;
                (
                    beam([d.x, d.y, d.z], Collimator::Cylinder),
                    2000.0 / n as f64,
                )
            })
            .collect();
        let on_one = beams[0].0.axis() * -60.0;
        assert_eq!(
            dose(&beams, [on_one.x, on_one.y, on_one.z]),
            2000.0 / n as f64
        );
        assert!((dose(&beams, [0.0, 0.0, 0.0]) - 2000.0).abs() < 1e-9);
    }

    #[test]
    fn the_depth_and_full_models_follow_the_table_the_distance_and_the_penumbra() {
        let pdd = DepthDose::default_table();
        assert_eq!(pdd.at(0.0), 0.5);
        assert_eq!(pdd.at(15.0), 1.0);
        assert!((pdd.at(7.5) - 0.75).abs() < 1e-12);
        assert!((pdd.at(115.0) - (-0.45f64).exp()).abs() < 1e-12);
        let b = beam([0.0, 0.0, 800.0], Collimator::Cone);
        let full = DoseModel::Full {
            depth: pdd.clone(),
            sigma_mm: 1.5,
        };
        // On the axis at the aim point, at the reference depth: 1 × 1 × erfc(−∞)/2 = 1.
        assert!((b.factor(&Point3::origin(), &full, 15.0) - 1.0).abs() < 1e-6);
        // At the beam's edge the penumbra is one half.
        let edge = Point3::new(10.0, 0.0, 0.0);
        assert!((b.factor(&edge, &full, 15.0) - 0.5).abs() < 1e-6);
        // Halfway to the source: four times the dose (inverse square).
        let inner = 0.5 * erfc(-5.0 / (std::f64::consts::SQRT_2 * 1.5));
        assert!((b.factor(&Point3::new(0.0, 0.0, 400.0), &full, 15.0) - 4.0 * inner).abs() < 1e-9);
        assert!((erfc(0.5) - 0.479_500_122).abs() < 2e-7);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 3e-7);
    }
}
