//! The surgeon's hand (book §9.1, §10.2; spec planning-replication-control.md §3.2): a
//! stateful, seeded motion source that writes an input channel at every tick. Its position
//! is the intended motion (held still, a circle, a path through waypoints, a raster sweep;
//! in the world or in a body's frame, so it follows a moving bone as the surgeon's eye
//! does) plus physiological tremor (sinusoids at frequencies drawn in a band, default
//! 8–12 Hz, random phases and directions), drift (an Ornstein–Uhlenbeck random walk, which
//! the surgeon corrects given time) and white sensor noise.
//!
//! A hand either holds a master's handle (it writes that pose, and the master follows it)
//! or pushes on a robot's handle (it writes the force: a spring of the arm's stiffness from
//! the handle towards where the hand means to be, plus a constant push such as an outward
//! bias). A clutch pedal is a switch channel pressed over the scene's windows.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::ids::{BodyId, RobotId};
use crate::inputs::InputValue;

/// What the hand does with its position.
#[derive(Clone, Debug, PartialEq)]
pub enum HandRole {
    /// Holds a handle at this orientation: the channel carries the pose.
    Holds {
        /// `world_from_hand` rotation (or in the frame body's).
        rotation: UnitQuaternion<f64>,
    },
    /// Pushes a robot's handle (its tool point): the channel carries the force.
    Pushes {
        /// The robot whose handle it pushes.
        robot: RobotId,
        /// The arm's stiffness (N/m) pulling the handle towards the intended point.
        stiffness_n_per_m: f64,
        /// A constant push (N, in the frame's axes): an outward bias.
        push_n: Vector3<f64>,
    },
}

/// Where the hand means to be.
#[derive(Clone, Debug, PartialEq)]
pub enum Intended {
    /// Still at a point.
    Still(Point3<f64>),
    /// A circle of `radius` (m) about `centre`, in the plane of `plane`'s x and y axes, at
    /// `hz` revolutions per second, starting on `plane`'s x axis.
    Circle {
        /// Centre.
        centre: Point3<f64>,
        /// Radius (m).
        radius: f64,
        /// Revolutions per second.
        hz: f64,
        /// The circle's plane (its z is the normal).
        plane: UnitQuaternion<f64>,
    },
    /// A polyline at constant speed (waypoints, or a raster sweep expanded into one).
    Path {
        /// The points, in order.
        points: Vec<Point3<f64>>,
        /// Speed along it (m/s).
        speed: f64,
    },
}

impl Intended {
    /// The intended point at time `t` (s) after the hand starts.
    pub fn at(&self, t: f64) -> Point3<f64> {
        match self {
            Intended::Still(p) => *p,
            Intended::Circle {
                centre,
                radius,
                hz,
                plane,
            } => {
                let a = std::f64::consts::TAU * hz * t.max(0.0);
                centre + plane * Vector3::new(radius * a.cos(), radius * a.sin(), 0.0)
            }
            Intended::Path { points, speed } => {
                let Some(first) = points.first() else {
                    return Point3::origin();
                };
                let mut s = speed * t.max(0.0);
                for w in points.windows(2) {
                    let l = (w[1] - w[0]).norm();
                    if s <= l && l > 0.0 {
                        return w[0] + (w[1] - w[0]) * (s / l);
                    }
                    s -= l;
                }
                *points.last().unwrap_or(first)
            }
        }
    }

    /// A raster sweep (book §10.2's burring): rows along `x` of length `size[0]`, `step` apart
    /// across `size[1]`, back and forth, then the same at each depth of `depths` (along −z),
    /// starting at `corner`; in the frame's axes.
    pub fn raster(
        corner: Point3<f64>,
        size: [f64; 2],
        step: f64,
        depths: &[f64],
        speed: f64,
    ) -> Self {
        let mut points = Vec::new();
        let rows = if step > 0.0 && step.is_finite() {
            ((size[1] / step).floor() as usize).min(100_000) + 1
        } else {
            1
        };
        for (layer, d) in depths.iter().enumerate() {
            for r in 0..rows {
                let y = (r as f64 * step).min(size[1]);
                let (x0, x1) = if (r + layer * rows) % 2 == 0 {
                    (0.0, size[0])
                } else {
                    (size[0], 0.0)
                };
                points.push(corner + Vector3::new(x0, y, -d));
                points.push(corner + Vector3::new(x1, y, -d));
            }
        }
        Intended::Path { points, speed }
    }
}

/// Physiological tremor (spec §3.2 [X]: 8–12 Hz, about 0.1 mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Tremor {
    /// Amplitude of each component (m).
    pub amplitude_m: f64,
    /// The band its frequencies are drawn from (Hz).
    pub band_hz: [f64; 2],
    /// How many sinusoids.
    pub components: usize,
    /// A fixed direction for every component (None: a random one each).
    pub direction: Option<Vector3<f64>>,
}

/// The hand as the scene describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct HandModel {
    /// Scene id.
    pub id: String,
    /// The input channel it writes.
    pub channel: usize,
    /// The clutch pedal's channel and the windows (s) in which it is pressed.
    pub clutch: Option<(usize, Vec<[f64; 2]>)>,
    /// Pose or push.
    pub role: HandRole,
    /// Where it means to be.
    pub intended: Intended,
    /// The body whose frame the intended motion is in (None: the world).
    pub frame: Option<BodyId>,
    /// Where the intended motion's axes sit in that frame.
    pub frame_from_path: Isometry3<f64>,
    /// When it starts moving (s); before, it stays at the start of its motion.
    pub start_s: f64,
    /// Tremor, if any.
    pub tremor: Option<Tremor>,
    /// Drift: the random walk's spread (m/√s) and its correction time (s).
    pub drift: Option<(f64, f64)>,
    /// White noise on the position (m).
    pub noise_m: f64,
    /// The random stream's seed (the scene seed and the hand's id).
    pub seed: u64,
}

/// What changes: the random stream, the tremor drawn, the drift.
#[derive(Clone, PartialEq)]
pub struct HandState {
    rng: ChaCha8Rng,
    /// Tremor components: frequency (Hz), phase (rad), direction (unit).
    tremor: Vec<(f64, f64, Vector3<f64>)>,
    drift: Vector3<f64>,
    last_t: f64,
}

/// Shows where the stream stands (ChaCha's own `Debug` hides it), for the run's digest.
impl std::fmt::Debug for HandState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandState")
            .field("rng", &crate::rng::Position(&self.rng))
            .field("tremor", &self.tremor)
            .field("drift", &self.drift)
            .field("last_t", &self.last_t)
            .finish()
    }
}

impl HandModel {
    /// The state at tick 0: the tremor's frequencies, phases and directions drawn.
    pub fn initial(&self) -> HandState {
        let mut rng = crate::rng::rng_for(self.seed, &format!("hands/{}", self.id));
        let tremor = match &self.tremor {
            Some(t) => (0..t.components)
                .map(|_| {
                    let f = if t.band_hz[1] > t.band_hz[0] {
                        rng.random_range(t.band_hz[0]..t.band_hz[1])
                    } else {
                        t.band_hz[0]
                    };
                    let phase = rng.random_range(0.0..std::f64::consts::TAU);
                    let dir = match t.direction {
                        Some(d) => d.normalize(),
                        None => unit_vector(&mut rng),
                    };
                    (f, phase, dir)
                })
                .collect(),
            None => Vec::new(),
        };
        HandState {
            rng,
            tremor,
            drift: Vector3::zeros(),
            last_t: 0.0,
        }
    }

    /// The hand's position at time `t` (frame axes: the intended point, the tremor, the
    /// drift, the noise), advancing its state; `world_from_frame` places it.
    pub fn position(
        &self,
        st: &mut HandState,
        t: f64,
        world_from_frame: &Isometry3<f64>,
    ) -> Point3<f64> {
        let world_from_path = world_from_frame * self.frame_from_path;
        let mut p = self.intended.at(t - self.start_s).coords;
        if let Some(tr) = &self.tremor {
            for (f, phase, dir) in &st.tremor {
                p += dir * (tr.amplitude_m * (std::f64::consts::TAU * f * t + phase).sin());
            }
        }
        if let Some((sigma, tau)) = self.drift {
            let dt = (t - st.last_t).max(0.0);
            if dt > 0.0 {
                // Ornstein–Uhlenbeck, exact discretisation: the stationary spread is σ√(τ/2).
                let a = (-dt / tau).exp();
                let s = sigma * (tau / 2.0 * (1.0 - a * a)).sqrt();
                let n = Vector3::from_fn(|_, _| StandardNormal.sample(&mut st.rng));
                st.drift = st.drift * a + n * s;
            }
            p += st.drift;
        }
        if self.noise_m > 0.0 {
            let n: Vector3<f64> = Vector3::from_fn(|_, _| StandardNormal.sample(&mut st.rng));
            p += n * self.noise_m;
        }
        st.last_t = t;
        world_from_path * Point3::from(p)
    }

    /// The value of its channel at time `t`, given where the handle it pushes is
    /// (`world_from_handle`, for a pushing hand) and the frame's pose.
    pub fn value(
        &self,
        st: &mut HandState,
        t: f64,
        world_from_frame: &Isometry3<f64>,
        handle: Option<Point3<f64>>,
    ) -> InputValue {
        let p = self.position(st, t, world_from_frame);
        let path_rotation = world_from_frame.rotation * self.frame_from_path.rotation;
        match &self.role {
            HandRole::Holds { rotation } => InputValue::Pose(Isometry3::from_parts(
                p.coords.into(),
                path_rotation * rotation,
            )),
            HandRole::Pushes {
                stiffness_n_per_m,
                push_n,
                ..
            } => {
                let pull = handle.map_or(Vector3::zeros(), |h| (p - h) * *stiffness_n_per_m);
                InputValue::Wrench {
                    force: pull + path_rotation * push_n,
                    moment: Vector3::zeros(),
                }
            }
        }
    }

    /// Whether the clutch pedal is pressed at `t`.
    pub fn clutch_pressed(&self, t: f64) -> Option<(usize, bool)> {
        let (ch, windows) = self.clutch.as_ref()?;
        Some((*ch, windows.iter().any(|w| t >= w[0] && t < w[1])))
    }
}

fn unit_vector(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v: Vector3<f64> = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
        let n = v.norm();
        if n > 1e-6 {
            return v / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::tremor::amplitude_at;

    fn hand(tremor: Option<Tremor>, drift: Option<(f64, f64)>) -> HandModel {
        HandModel {
            id: "h".into(),
            channel: 0,
            clutch: Some((1, vec![[1.0, 2.0]])),
            role: HandRole::Holds {
                rotation: UnitQuaternion::identity(),
            },
            intended: Intended::Circle {
                centre: Point3::new(0.5, 0.0, 1.0),
                radius: 0.02,
                hz: 0.5,
                plane: UnitQuaternion::identity(),
            },
            frame: None,
            frame_from_path: Isometry3::identity(),
            start_s: 0.0,
            tremor,
            drift,
            noise_m: 0.0,
            seed: 9,
        }
    }

    #[test]
    fn tremor_is_in_its_band_with_its_amplitude_and_the_stream_is_seeded() {
        let h = hand(
            Some(Tremor {
                amplitude_m: 1e-4,
                band_hz: [10.0, 10.0],
                components: 1,
                direction: Some(Vector3::x()),
            }),
            None,
        );
        let mut st = h.initial();
        let fs = 1000.0;
        let mut resid = Vec::new();
        for n in 0..2000 {
            let t = n as f64 / fs;
            let p = h.position(&mut st, t, &Isometry3::identity());
            resid.push(p.x - h.intended.at(t).x);
        }
        assert!((amplitude_at(&resid, 10.0, fs) - 1e-4).abs() < 1e-9);
        // A band draws each component's frequency inside it, the same for the same seed.
        let b = hand(
            Some(Tremor {
                amplitude_m: 1e-4,
                band_hz: [8.0, 12.0],
                components: 3,
                direction: None,
            }),
            Some((1e-4, 2.0)),
        );
        let (s1, s2) = (b.initial(), b.initial());
        assert_eq!(s1, s2);
        assert!(
            s1.tremor
                .iter()
                .all(|(f, _, d)| (8.0..12.0).contains(f) && (d.norm() - 1.0).abs() < 1e-12)
        );
        let (mut a, mut c) = (b.initial(), b.initial());
        for n in 0..100 {
            let t = n as f64 * 0.01;
            assert_eq!(
                b.position(&mut a, t, &Isometry3::identity()),
                b.position(&mut c, t, &Isometry3::identity())
            );
        }
        assert_eq!(b.clutch_pressed(1.5), Some((1, true)));
        assert_eq!(b.clutch_pressed(2.0), Some((1, false)));
    }

    #[test]
    fn a_raster_sweep_goes_back_and_forth_and_down() {
        let r = Intended::raster(Point3::origin(), [0.01, 0.004], 0.002, &[0.0, 0.001], 0.01);
        let Intended::Path { points, .. } = &r else {
            panic!()
        };
        assert_eq!(points.len(), 2 * 3 * 2);
        assert_eq!(r.at(0.0), Point3::origin());
        assert!((r.at(1.0).coords - Vector3::new(0.01, 0.0, 0.0)).norm() < 1e-12);
        assert!((r.at(1.2).coords - Vector3::new(0.01, 0.002, 0.0)).norm() < 1e-12);
        let end = r.at(1e3);
        assert!((end.z + 0.001).abs() < 1e-12);
    }

    #[test]
    fn a_pushing_hand_pulls_its_handle_towards_the_intended_point() {
        let mut h = hand(None, None);
        h.role = HandRole::Pushes {
            robot: RobotId(0),
            stiffness_n_per_m: 500.0,
            push_n: Vector3::new(0.0, 0.0, 2.0),
        };
        h.intended = Intended::Still(Point3::new(0.1, 0.0, 0.0));
        let mut st = h.initial();
        let v = h.value(&mut st, 0.0, &Isometry3::identity(), Some(Point3::origin()));
        assert_eq!(
            v,
            InputValue::Wrench {
                force: Vector3::new(50.0, 0.0, 2.0),
                moment: Vector3::zeros()
            }
        );
    }
}
