//! Treatment nodes (book §6.2.4, §10.1; spec planning §2.4 BP-0 and §2.8): candidate beam
//! sources on a sphere about the target, kept where the room's robot reaches the pose whose
//! tool axis points at the target (closed-form IK within the joint limits), without coming
//! nearer than the clearance to the couch, the patient or another robot, without blocking a
//! tracking camera's or an x-ray source's line of sight, and with a beam that does not enter
//! through the couch. Each node keeps the configuration classes (IK branches) that pass,
//! for the route over the nodes.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::RngExt;

use crate::ids::{BodyId, RobotId};
use crate::model::Model;
use crate::sensors::SensorKind;
use crate::sim::{Entity, World};
use crate::sources::patient::Role;

/// The rolls about the beam axis tried at a node (rad): the tool's roll is free, and a
/// different roll can bring a pose within the limits or clear of the couch.
const ROLLS_DEG: [f64; 12] = [
    0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0, 120.0, -120.0, 150.0, -150.0, 180.0,
];

/// The share of the clearance kept between nodes (the arm stands at a node for minutes,
/// passes a point of its path for a moment).
pub const TRANSIT_CLEARANCE: f64 = 0.25;

/// One configuration of the robot at a node.
#[derive(Clone, Debug, PartialEq)]
pub struct Reach {
    /// The IK branch (configuration class).
    pub class: usize,
    /// The roll about the beam axis (rad).
    pub roll_rad: f64,
    /// The joints.
    pub q: Vec<f64>,
}

/// A treatment node.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// The beam source (world mm).
    pub source_mm: Point3<f64>,
    /// The configurations that pass, one per class.
    pub reaches: Vec<Reach>,
}

/// Why candidates were dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Rejections {
    /// No IK branch within the joint limits at any roll.
    pub unreachable: usize,
    /// Every reaching configuration comes nearer than the clearance to something.
    pub collides: usize,
    /// Every clear configuration blocks a camera's or an x-ray's line of sight.
    pub blocks_sight: usize,
    /// The beam enters through the couch.
    pub through_couch: usize,
}

/// What a configuration does in the room.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Clear, and blocks nothing.
    Clear,
    /// Nearer than the clearance to a body or a robot.
    Collides,
    /// Blocks a line of sight.
    BlocksSight,
}

/// The room at the planning instant, for probing configurations of one robot.
pub struct RoomProbe<'a> {
    model: &'a Model,
    world: World,
    robot: usize,
    obstacles: Vec<Entity>,
    sights: Vec<(Point3<f64>, Point3<f64>)>,
    couch: Option<Entity>,
    clearance_m: f64,
    poses: Vec<Isometry3<f64>>,
}

impl<'a> RoomProbe<'a> {
    /// The room of `model` with the patient where it is at `t`; probes robot `robot` with
    /// clearance `clearance_mm`.
    pub fn new(model: &'a Model, robot: usize, t: f64, clearance_mm: f64) -> Self {
        let (mut world, _) = crate::engine::room_world(model);
        let mut placed = Vec::new();
        if let Some(p) = &model.patient {
            p.pose_bodies(t, &mut |b, pose| placed.push((b, *pose)));
        }
        for (b, pose) in placed {
            world.place_body_now(b.index(), &pose);
        }
        let mut obstacles: Vec<Entity> = (0..model.bodies.len())
            .map(|i| Entity::Body(BodyId::from_index(i)))
            .collect();
        obstacles.extend(
            (0..model.robots.len())
                .filter(|&j| j != robot)
                .map(|j| Entity::whole_robot(RobotId::from_index(j))),
        );
        let mut sights = Vec::new();
        let patient = model.patient.as_ref();
        for s in &model.sensors {
            match &s.kind {
                SensorKind::Optical(o) => {
                    for eye in &o.eyes {
                        let e = o.world_from_camera * eye;
                        for &m in &o.markers {
                            if let Some(p) = patient {
                                sights.push((e, p.world_point(m, t)));
                            }
                        }
                    }
                }
                SensorKind::Xray(x) => {
                    for pair in &x.pairs {
                        let mut seen: Vec<Point3<f64>> = match patient {
                            Some(p) => x.fiducials.iter().map(|&f| p.world_point(f, t)).collect(),
                            None => Vec::new(),
                        };
                        if seen.is_empty()
                            && let Some(p) = patient
                            && let Some(tg) = p.of_role(Role::Target).next()
                        {
                            seen.push(p.world_point(tg, t));
                        }
                        sights.extend(seen.into_iter().map(|f| (pair.source, f)));
                    }
                }
                _ => {}
            }
        }
        let couch = patient.and_then(|p| {
            p.structures
                .iter()
                .find(|s| s.role == Role::Couch)
                .and_then(|s| s.body)
                .map(Entity::Body)
        });
        Self {
            model,
            world,
            robot,
            obstacles,
            sights,
            couch,
            clearance_m: clearance_mm * 1e-3,
            poses: Vec::new(),
        }
    }

    /// The lines of sight checked (from, to; world m).
    pub fn sights(&self) -> usize {
        self.sights.len()
    }

    /// What joints `q` of the probed robot do in the room.
    pub fn verdict(&mut self, q: &[f64]) -> Verdict {
        self.verdict_of(q, true)
    }

    /// As [`Self::verdict`]; lines of sight are checked only when `sights` (a transit may
    /// cross one while the beam is off: the tracking picks the markers up again).
    fn verdict_of(&mut self, q: &[f64], sights: bool) -> Verdict {
        let r = &self.model.robots[self.robot];
        if r.description
            .tree
            .link_poses_into(q, &mut self.poses)
            .is_err()
        {
            return Verdict::Collides;
        }
        for p in &mut self.poses {
            *p = r.world_from_base * *p;
        }
        self.world.place_robot_now(self.robot, &self.poses);
        let me = Entity::whole_robot(RobotId::from_index(self.robot));
        for &o in &self.obstacles {
            if self
                .world
                .distance(me, o)
                .is_some_and(|d| d < self.clearance_m)
            {
                return Verdict::Collides;
            }
        }
        if sights
            && self
                .sights
                .iter()
                .any(|(a, b)| self.world.segment_hits(a, b, me))
        {
            return Verdict::BlocksSight;
        }
        Verdict::Clear
    }

    /// Whether the beam from `source` to `aim` (world mm) enters through the couch.
    pub fn through_couch(&self, source_mm: &Point3<f64>, aim_mm: &Point3<f64>) -> bool {
        self.couch.is_some_and(|c| {
            self.world
                .segment_hits(&(source_mm * 1e-3), &(aim_mm * 1e-3), c)
        })
    }

    /// The configurations (one per class, the first roll that passes) placing the tool at
    /// `source_mm` with its z axis towards `aim_mm`, at the rolls `rolls`; with the worst
    /// verdict met when none passes.
    pub fn reaches(
        &mut self,
        source_mm: &Point3<f64>,
        aim_mm: &Point3<f64>,
        rolls: &[f64],
        only_class: Option<usize>,
    ) -> (Vec<Reach>, Option<Verdict>) {
        let mut out: Vec<Reach> = Vec::new();
        let mut worst: Option<Verdict> = None;
        let robot = &self.model.robots[self.robot];
        for &roll in rolls {
            let Some(pose) = tool_pose(source_mm, aim_mm, roll) else {
                continue;
            };
            let Ok(branches) = crate::control::solve::tool_ik_branches(robot, &pose, 0.0) else {
                continue;
            };
            for (class, q) in branches {
                if out.iter().any(|r| r.class == class) || only_class.is_some_and(|c| c != class) {
                    continue;
                }
                match self.verdict(&q) {
                    Verdict::Clear => out.push(Reach {
                        class,
                        roll_rad: roll,
                        q,
                    }),
                    v => {
                        worst = Some(match (worst, v) {
                            (Some(Verdict::BlocksSight), _) | (_, Verdict::BlocksSight) => {
                                Verdict::BlocksSight
                            }
                            _ => Verdict::Collides,
                        })
                    }
                }
            }
        }
        out.sort_by_key(|r| r.class);
        (out, worst)
    }

    /// `to` with each joint taken a turn either way where that stays within the limits and
    /// is nearer `from`: a wrist's roll of +170° and −170° are 20° apart, not 340°.
    pub fn nearest_turn(&self, from: &[f64], to: &[f64]) -> Vec<f64> {
        let limits = &self.model.robots[self.robot].servo.limits;
        to.iter()
            .zip(from)
            .zip(limits)
            .map(|((t, f), l)| {
                [*t, t + std::f64::consts::TAU, t - std::f64::consts::TAU]
                    .into_iter()
                    .filter(|v| *v >= l.lower && *v <= l.upper)
                    .min_by(|a, b| (a - f).abs().total_cmp(&(b - f).abs()))
                    .unwrap_or(*t)
            })
            .collect()
    }

    /// Whether the straight joint-space motion `from → to` (to its nearest turn) is free of
    /// collisions, sampled every 1° of the largest joint's travel (spec §2.8). Lines of sight
    /// are not kept in transit: the beam is off, and the tracker sees the markers again at
    /// the node ([`Self::blocks_in_transit`] tells whether it loses them).
    pub fn motion_clear(&mut self, from: &[f64], to: &[f64]) -> bool {
        // In motion the arm may pass nearer than it may stand: a quarter of the clearance.
        let stand = self.clearance_m;
        self.clearance_m = stand * TRANSIT_CLEARANCE;
        let hit = self.first_on_motion(from, to, |v| v != Verdict::Clear, false);
        self.clearance_m = stand;
        !hit
    }

    /// Whether the straight motion `from → to` crosses a line of sight somewhere.
    pub fn blocks_in_transit(&mut self, from: &[f64], to: &[f64]) -> bool {
        self.first_on_motion(from, to, |v| v == Verdict::BlocksSight, true)
    }

    /// Whether some sample of the straight motion `from → to` (every 1° of the largest
    /// joint's travel, to the nearest turn) has a verdict for which `hit` holds.
    fn first_on_motion(
        &mut self,
        from: &[f64],
        to: &[f64],
        hit: impl Fn(Verdict) -> bool,
        sights: bool,
    ) -> bool {
        let to = self.nearest_turn(from, to);
        let travel = from
            .iter()
            .zip(&to)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let n = ((travel / 1f64.to_radians()).ceil() as usize).clamp(1, 100_000);
        let mut q = from.to_vec();
        (1..n).any(|k| {
            let s = k as f64 / n as f64;
            for (v, (a, b)) in q.iter_mut().zip(from.iter().zip(&to)) {
                *v = a + s * (b - a);
            }
            hit(self.verdict_of(&q, sights))
        })
    }

    /// Whether the move `from → to` is clear directly (Some(false)), or by way of the
    /// robot's start configuration, the safe pose it retracts to (Some(true)); None when
    /// neither is.
    pub fn move_between(&mut self, from: &[f64], to: &[f64]) -> Option<bool> {
        if self.motion_clear(from, to) {
            return Some(false);
        }
        let home = self.model.robots[self.robot].initial_q.clone();
        (self.motion_clear(from, &home) && self.motion_clear(&home, to)).then_some(true)
    }
}

/// The tool pose at `source_mm` (world mm → m) whose z axis points at `aim_mm`, rolled by
/// `roll` about it from the frame whose x axis is horizontal (world z × beam).
pub fn tool_pose(
    source_mm: &Point3<f64>,
    aim_mm: &Point3<f64>,
    roll: f64,
) -> Option<Isometry3<f64>> {
    let z = Unit::try_new(aim_mm - source_mm, 1e-9)?;
    let x0 = Unit::try_new(Vector3::z().cross(&z), 1e-6)
        .unwrap_or_else(|| Unit::new_normalize(Vector3::x().cross(&z)));
    let y0 = z.cross(&x0);
    let x = x0.into_inner() * roll.cos() + y0 * roll.sin();
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z.into_inner()]);
    Some(Isometry3::from_parts(
        Translation3::from(source_mm.coords * 1e-3),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

/// The rolls tried, in order of preference (rad).
pub fn rolls() -> Vec<f64> {
    ROLLS_DEG.iter().map(|d| d.to_radians()).collect()
}

/// The node set: `n` candidates drawn uniformly on the cap `dir.z ≥ cap_min_z` of the sphere
/// of radius `sad_mm` about `centre_mm` (Archimedes: z uniform gives area-uniform points),
/// each kept with the classes that pass.
pub fn node_set(
    probe: &mut RoomProbe<'_>,
    centre_mm: &Point3<f64>,
    sad_mm: f64,
    cap_min_z: f64,
    n: usize,
    rng: &mut impl rand::Rng,
) -> (Vec<Node>, Rejections) {
    let rolls = rolls();
    let mut nodes = Vec::new();
    let mut rej = Rejections::default();
    for _ in 0..n {
        let z: f64 = rng.random_range(cap_min_z..1.0);
        let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let s = (1.0 - z * z).max(0.0).sqrt();
        let source = centre_mm + Vector3::new(s * phi.cos(), s * phi.sin(), z) * sad_mm;
        if probe.through_couch(&source, centre_mm) {
            rej.through_couch += 1;
            continue;
        }
        let (reaches, worst) = probe.reaches(&source, centre_mm, &rolls, None);
        if reaches.is_empty() {
            match worst {
                None => rej.unreachable += 1,
                Some(Verdict::BlocksSight) => rej.blocks_sight += 1,
                Some(_) => rej.collides += 1,
            }
            continue;
        }
        nodes.push(Node {
            source_mm: source,
            reaches,
        });
    }
    (nodes, rej)
}
