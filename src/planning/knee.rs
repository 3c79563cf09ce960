//! The cutting planes of a total knee replacement (book §10.2: 3–5 femoral cuts and one
//! tibial cut), in the femur's frame: origin at the centre of the distal joint line, z
//! proximal along the mechanical axis, y anterior, x lateral. Each plane's normal points into
//! the bone it removes, so the implant's bed is the intersection of the planes' inner
//! half-spaces, and the region a saw or a bur may remove for one cut is the outer one
//! ([`CutPlane::removal_region`]). Lengths in the caller's unit.

use nalgebra::{Point3, Unit, Vector3};

use super::region::{Piece, Region, RegionError};

/// One planar cut.
#[derive(Clone, Debug, PartialEq)]
pub struct CutPlane {
    /// Which cut (`distal`, `anterior`, `posterior`, `anterior_chamfer`,
    /// `posterior_chamfer`, `tibial`).
    pub name: &'static str,
    /// A point on the plane.
    pub point: Point3<f64>,
    /// Unit normal, pointing into the bone the cut removes.
    pub normal: Unit<Vector3<f64>>,
}

impl CutPlane {
    /// The signed distance of `p` beyond the plane (positive in the bone it removes).
    pub fn beyond(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&(p - self.point))
    }

    /// The half-space this cut removes, as a wall region: the saw or bur stays on the removed
    /// side of the plane (`{p : −n·(p − point) ≤ 0}`).
    pub fn removal_region(&self) -> Region {
        Region {
            pieces: vec![Piece::HalfSpace {
                normal: Unit::new_unchecked(-self.normal.into_inner()),
                offset: -self.normal.dot(&self.point.coords),
            }],
            erosion: 0.0,
        }
    }
}

/// The sizes of a total knee's cuts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TotalKnee {
    /// Height of the distal cut above the distal joint line (the distal resection).
    pub distal: f64,
    /// y of the anterior cut.
    pub anterior: f64,
    /// y of the posterior cut (below `anterior`).
    pub posterior: f64,
    /// How far the chamfers cut into the edges of the distal cut (0 for none).
    pub chamfer: f64,
    /// Femoral cuts: 3 (distal, anterior, posterior), 4 (+ the anterior chamfer) or 5 (+ the
    /// posterior chamfer).
    pub femoral_cuts: usize,
    /// Depth of the tibial cut below the joint line.
    pub tibial: f64,
    /// Posterior slope of the tibial cut (rad).
    pub tibial_slope_rad: f64,
}

impl TotalKnee {
    /// The femoral cuts and then the tibial one.
    pub fn planes(&self) -> Result<Vec<CutPlane>, RegionError> {
        let bad = |what, value, why| Err(RegionError::Parameter { what, value, why });
        if !(3..=5).contains(&self.femoral_cuts) {
            return bad(
                "femoral_cuts",
                self.femoral_cuts as f64,
                "must be 3, 4 or 5",
            );
        }
        for (what, v) in [
            ("distal", self.distal),
            ("anterior", self.anterior),
            ("posterior", self.posterior),
            ("chamfer", self.chamfer),
            ("tibial", self.tibial),
            ("tibial_slope", self.tibial_slope_rad),
        ] {
            if !v.is_finite() {
                return bad(what, v, "must be finite");
            }
        }
        if !(self.anterior > self.posterior) {
            return bad(
                "anterior",
                self.anterior,
                "must lie anterior of the posterior cut",
            );
        }
        if self.femoral_cuts > 3 && !(self.chamfer > 0.0) {
            return bad("chamfer", self.chamfer, "must be positive for chamfer cuts");
        }
        let unit = |v: Vector3<f64>| Unit::new_normalize(v);
        let mut out = vec![
            CutPlane {
                name: "distal",
                point: Point3::new(0.0, 0.0, self.distal),
                normal: unit(-Vector3::z()),
            },
            CutPlane {
                name: "anterior",
                point: Point3::new(0.0, self.anterior, 0.0),
                normal: unit(Vector3::y()),
            },
            CutPlane {
                name: "posterior",
                point: Point3::new(0.0, self.posterior, 0.0),
                normal: unit(-Vector3::y()),
            },
        ];
        if self.femoral_cuts >= 4 {
            out.push(CutPlane {
                name: "anterior_chamfer",
                point: Point3::new(0.0, self.anterior - self.chamfer, self.distal),
                normal: unit(Vector3::new(0.0, 1.0, -1.0)),
            });
        }
        if self.femoral_cuts == 5 {
            out.push(CutPlane {
                name: "posterior_chamfer",
                point: Point3::new(0.0, self.posterior + self.chamfer, self.distal),
                normal: unit(Vector3::new(0.0, -1.0, -1.0)),
            });
        }
        let (s, c) = self.tibial_slope_rad.sin_cos();
        out.push(CutPlane {
            name: "tibial",
            point: Point3::new(0.0, 0.0, -self.tibial),
            // +z tilted backwards by the slope: the cut is lower posteriorly.
            normal: unit(Vector3::new(0.0, -s, c)),
        });
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn knee(cuts: usize) -> TotalKnee {
        TotalKnee {
            distal: 9.0,
            anterior: 25.0,
            posterior: -30.0,
            chamfer: 8.0,
            femoral_cuts: cuts,
            tibial: 8.0,
            tibial_slope_rad: 5f64.to_radians(),
        }
    }

    #[test]
    fn three_to_five_femoral_cuts_and_one_tibial() {
        for cuts in 3..=5 {
            let planes = knee(cuts).planes().unwrap();
            assert_eq!(planes.len(), cuts + 1);
            assert_eq!(planes.iter().filter(|p| p.name == "tibial").count(), 1);
            // The implant bed (kept femur) contains a point above the distal cut, between
            // the anterior and posterior cuts; the distal condyle surface is removed.
            let kept = Point3::new(0.0, 0.0, 30.0);
            let condyle = Point3::new(0.0, 0.0, 2.0);
            let femoral = &planes[..cuts];
            assert!(femoral.iter().all(|p| p.beyond(&kept) < 0.0));
            assert!(femoral.iter().any(|p| p.beyond(&condyle) > 0.0));
            for p in femoral {
                assert!(!p.removal_region().contains(&kept));
            }
            assert!(planes[0].removal_region().contains(&condyle));
        }
        let planes = knee(5).planes().unwrap();
        let ac = &planes[3];
        assert_relative_eq!(
            ac.normal.angle(&Vector3::y()),
            std::f64::consts::FRAC_PI_4,
            epsilon = 1e-12
        );
        // The chamfer meets the distal cut `chamfer` behind the anterior cut.
        assert_relative_eq!(
            ac.beyond(&Point3::new(0.0, 17.0, 9.0)),
            0.0,
            epsilon = 1e-12
        );
        // The tibial cut: the tibia is below the joint line; posterior slope lowers it behind.
        let t = &planes[5];
        assert!(t.beyond(&Point3::new(0.0, 0.0, -2.0)) > 0.0);
        assert!(t.beyond(&Point3::new(0.0, 0.0, -12.0)) < 0.0);
        assert!(t.beyond(&Point3::new(0.0, -20.0, -8.0)) > 0.0);
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(
            TotalKnee {
                femoral_cuts: 6,
                ..knee(5)
            }
            .planes()
            .is_err()
        );
        assert!(
            TotalKnee {
                anterior: -40.0,
                ..knee(5)
            }
            .planes()
            .is_err()
        );
        assert!(
            TotalKnee {
                chamfer: 0.0,
                ..knee(4)
            }
            .planes()
            .is_err()
        );
        assert!(
            TotalKnee {
                distal: f64::NAN,
                ..knee(3)
            }
            .planes()
            .is_err()
        );
        assert!(
            TotalKnee {
                chamfer: 0.0,
                ..knee(3)
            }
            .planes()
            .is_ok()
        );
    }
}
