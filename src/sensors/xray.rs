//! The stereo x-ray imager of robotic radiosurgery rooms: two fixed source/detector pairs
//! whose beams cross at the isocentre. Each acquisition projects the patient's implanted
//! fiducials onto both detectors (x-rays pass through tissue: no line-of-sight test, only
//! the detector's extent), adds localisation noise on the detector, and triangulates each
//! fiducial seen by both from the two back-projected rays (midpoint method, spec
//! registration §10.2). With an image spec it also takes both views' pixel images of the
//! patient ([`super::xray_image`]); the positions do not come from them.
//! A marker-less imager (one with a planning 4D CT) locates the anatomy instead and matches
//! them with the CT's phases ([`super::four_d_ct`]): it delivers the respiratory phase and
//! the patient's rigid shift.

use nalgebra::{Point3, Unit, Vector3};
use rand_distr::{Distribution, StandardNormal};

use crate::clock::Tick;
use crate::registration::tracking::triangulate_midpoint;
use crate::room::view::RoomView;

use crate::imaging::drr::Projection;

use super::four_d_ct::{FourDct, PhaseMatch};
use super::xray_image::{ImageSpec, RadiopaqueBody, XrayImage, image_scene, room_scene};
use super::{Reading, Sample, Sensor, SensorRngs};

/// One source/detector pair (world, m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct XrayPair {
    /// The focal spot.
    pub source: Point3<f64>,
    /// The detector's centre.
    pub detector_centre: Point3<f64>,
    /// The detector plane's in-plane axes (unit, orthogonal).
    pub detector_axes: [Unit<Vector3<f64>>; 2],
    /// Half the detector's side (m).
    pub half_size_m: f64,
}

impl XrayPair {
    /// Where the ray from the source through `p` meets the detector, as in-plane
    /// coordinates (m), if it lands on the detector.
    pub fn project(&self, p: &Point3<f64>) -> Option<[f64; 2]> {
        let (uv, s) = crate::imaging::drr::ray_plane_hit(
            &self.source,
            &self.detector_centre,
            &self.detector_axes,
            p,
        )?;
        // The detector must lie beyond the point, as seen from the source (a DRR projects
        // any point; an imager sees only what is between its source and its detector).
        (s > 1.0 && uv[0].abs() <= self.half_size_m && uv[1].abs() <= self.half_size_m)
            .then_some(uv)
    }

    /// The pair as a projection (world mm) onto `size_px` × `size_px` pixels spanning the
    /// detector, columns along its first axis.
    pub fn projection(&self, size_px: usize) -> Projection {
        let mm = |p: &Point3<f64>| Point3::from(p.coords * 1e3);
        let n = size_px.max(1);
        let pitch = 2.0 * self.half_size_m * 1e3 / n as f64;
        Projection {
            source_mm: mm(&self.source),
            detector_centre_mm: mm(&self.detector_centre),
            axes: self.detector_axes,
            pitch_mm: [pitch; 2],
            size_px: [n, n],
            principal_px: [n as f64 / 2.0, n as f64 / 2.0],
        }
    }

    /// The world point of detector coordinates.
    pub fn detector_point(&self, uv: [f64; 2]) -> Point3<f64> {
        self.detector_centre
            + self.detector_axes[0].into_inner() * uv[0]
            + self.detector_axes[1].into_inner() * uv[1]
    }
}

/// One acquisition: each fiducial's triangulated position (world, m), None when a detector
/// missed it; for a marker-less imager, the 4D-CT phases it matched instead.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct XrayShot {
    /// Per fiducial (empty for a marker-less imager).
    pub fiducials: Vec<Option<Point3<f64>>>,
    /// The phase and rigid shift matched in each half-cycle of the 4D CT, best first
    /// (marker-less imagers; empty when it found no match). One image cannot tell breathing
    /// in from out: the consumer decides between them.
    pub phases: Vec<PhaseMatch>,
    /// The pixel images of its views, for imagers that take them.
    pub images: Vec<XrayImage>,
}

impl XrayShot {
    /// An empty shot, reusing the buffers of `spare` (a delivered reading handed back) when
    /// it is one.
    pub fn emptied(spare: Option<Reading>) -> Self {
        let mut shot = match spare {
            Some(Reading::Xray(s)) => s,
            _ => Self::default(),
        };
        shot.fiducials.clear();
        shot.phases.clear();
        shot.images.clear();
        shot
    }
}

/// A stereo x-ray imager's static description.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoXray {
    /// The two pairs.
    pub pairs: [XrayPair; 2],
    /// Localisation noise σ on the detector (m).
    pub noise_m: f64,
    /// The fiducials: structure indices of the patient (none for a marker-less imager).
    pub fiducials: Vec<usize>,
    /// The planning 4D CT a marker-less imager matches its images with.
    pub four_d_ct: Option<FourDct>,
    /// Pixel images of both views, when it takes them.
    pub image: Option<ImageSpec>,
    /// The room's radiopaque bodies, imaged with the patient.
    pub bodies: Vec<RadiopaqueBody>,
}

impl StereoXray {
    /// Pairs at ±`angle` from the vertical in the room's x–z plane about `isocenter`,
    /// sources `source_distance` above, detectors `detector_distance` below the isocentre
    /// along each beam.
    pub fn pairs_about(
        isocenter: Point3<f64>,
        angle_rad: f64,
        source_distance: f64,
        detector_distance: f64,
        detector_size: f64,
    ) -> [XrayPair; 2] {
        [-1.0, 1.0].map(|side: f64| {
            // Beam direction, source → detector: downwards, tilted by ±angle about y.
            let beam = Vector3::new(side * angle_rad.sin(), 0.0, -angle_rad.cos());
            let u = Unit::new_normalize(Vector3::y().cross(&beam));
            let v = Unit::new_normalize(beam.cross(&u));
            XrayPair {
                source: isocenter - beam * source_distance,
                detector_centre: isocenter + beam * detector_distance,
                detector_axes: [u, v],
                half_size_m: detector_size / 2.0,
            }
        })
    }
}

impl StereoXray {
    /// Projects `p` on both detectors with localisation noise and triangulates it back;
    /// None when a detector misses it. Two draws per detector, seen or not, so a miss never
    /// shifts the noise of what follows.
    fn locate(&self, p: &Point3<f64>, rngs: &mut SensorRngs) -> Option<Point3<f64>> {
        let mut rays = [(Point3::origin(), Vector3::zeros()); 2];
        let mut seen = true;
        for (k, pair) in self.pairs.iter().enumerate() {
            let du: f64 = StandardNormal.sample(&mut rngs.noise);
            let dv: f64 = StandardNormal.sample(&mut rngs.noise);
            match pair.project(p) {
                Some(uv) => {
                    let q =
                        pair.detector_point([uv[0] + self.noise_m * du, uv[1] + self.noise_m * dv]);
                    rays[k] = (pair.source, (q - pair.source).normalize());
                }
                None => seen = false,
            }
        }
        if seen {
            triangulate_midpoint(&rays).ok()
        } else {
            None
        }
    }
}

impl Sensor for StereoXray {
    fn capabilities(&self) -> super::Capabilities {
        super::Capabilities {
            tracks: false,
            // Without a patient (radiopaque bodies only) there is nothing to localise.
            localises: !self.fiducials.is_empty() || self.four_d_ct.is_some(),
            images: self.image.map(|spec| super::Images { views: 2, spec }),
        }
    }

    /// Each acquisition is an exposure (the imaging dose).
    fn report(
        &self,
        id: crate::ids::SensorId,
        reading: &Reading,
        _seen: &mut Vec<bool>,
        events: &mut Vec<crate::events::RunEvent>,
    ) {
        if let Reading::Xray(x) = reading {
            events.push(crate::events::RunEvent::XrayTaken {
                sensor: id,
                fiducials_seen: Some(x.fiducials.iter().flatten().count()),
                phase: x.phases.first().map(|m| m.phase()),
                images: x.images.len(),
            });
        }
    }

    fn sample(
        &self,
        view: &RoomView<'_>,
        _n: Tick,
        rngs: &mut SensorRngs,
        spare: Option<Reading>,
    ) -> Sample<Reading> {
        let mut shot = XrayShot::emptied(spare);
        let t = view.t_s();
        match (&self.four_d_ct, view.patient()) {
            (_, None) => {}
            (None, Some(patient)) => {
                for &i in &self.fiducials {
                    let p = self.locate(&patient.world_point(i, t), rngs);
                    shot.fiducials.push(p);
                }
            }
            (Some(ct), Some(patient)) => {
                let live: Vec<Option<Point3<f64>>> = ct
                    .imaged
                    .iter()
                    .map(|&i| self.locate(&patient.world_point(i, t), rngs))
                    .collect();
                shot.phases = ct.match_live(&live);
            }
        }
        // The images' noise has a stream of its own: adding images never shifts the
        // positions.
        if let Some(spec) = &self.image {
            let views = self.pairs.map(|p| p.projection(spec.size_px));
            let scene = room_scene(view, &self.bodies);
            image_scene(&scene, views, spec, &mut rngs.image, &mut shot.images);
        }
        Sample::Ok(Reading::Xray(shot))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_pairs_see_the_isocentre_and_triangulate_it_exactly() {
        let iso = Point3::new(0.1, 0.0, 0.95);
        let pairs = StereoXray::pairs_about(iso, 45f64.to_radians(), 2.2, 0.65, 0.4);
        let p = iso + Vector3::new(0.01, -0.02, 0.015);
        let rays = pairs.map(|pair| {
            let uv = pair.project(&p).expect("on the detector");
            let q = pair.detector_point(uv);
            (pair.source, (q - pair.source).normalize())
        });
        assert!((triangulate_midpoint(&rays).unwrap() - p).norm() < 1e-12);
        for pair in &pairs {
            assert!(pair.project(&(iso + Vector3::new(0.0, 0.5, 0.0))).is_none());
            // The beams are 90° apart.
            let _ = pair;
        }
        let b0 = (pairs[0].detector_centre - pairs[0].source).normalize();
        let b1 = (pairs[1].detector_centre - pairs[1].source).normalize();
        assert!((b0.dot(&b1)).abs() < 1e-12);
    }
}
