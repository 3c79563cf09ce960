use nalgebra::Isometry3;
use rapier3d::parry::bounding_volume::{Aabb, BoundingVolume};
use rapier3d::parry::query::RayCast;
use rapier3d::prelude::*;

use crate::ids::{BodyId, RobotId};
use crate::sim::convert::{from_rapier, to_rapier};
use crate::sim::shape::{PlacedShape, Shape};
use crate::sim::urdf::RobotDescription;

/// Engine parameters (style.md §1.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimParams {
    /// Physics rate (Hz); dt = 1 / physics_hz.
    pub physics_hz: f64,
    /// Gravity along world z (m/s², negative = down).
    pub gravity_z_mps2: f64,
    /// rapier's `length_unit` (m): the size of a typical object, which scales its
    /// tolerances (allowed penetration, prediction distance). 1 m by default; 0.01 for a room
    /// whose contacts matter at the millimetre (crates.md).
    pub length_unit_m: f64,
}

/// Distance (m) at or below which two colliders count as touching. rapier's solver stops a
/// pushed dynamic body a hair before zero distance (speculative contacts), so zero would
/// miss every push; 1 mm is rapier's allowed linear error at length_unit = 1 m.
pub const CONTACT_DISTANCE_M: f32 = 1e-3;

impl SimParams {
    /// Step length (s).
    pub fn dt_s(&self) -> f64 {
        1.0 / self.physics_hz
    }
}

/// What a collider belongs to, stored in its `user_data`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Entity {
    /// Link `link` of robot `robot` (indices in scene order and in the robot's link list).
    RobotLink {
        /// The robot.
        robot: RobotId,
        /// Link index.
        link: usize,
    },
    /// A scene body.
    Body(BodyId),
    /// The floor plane.
    Floor,
}

impl Entity {
    fn encode(self) -> u128 {
        match self {
            Entity::RobotLink { robot, link } => {
                (1u128 << 64) | (u128::from(robot.0) << 32) | link as u128
            }
            Entity::Body(i) => (2u128 << 64) | u128::from(i.0),
            Entity::Floor => 3u128 << 64,
        }
    }

    fn decode(v: u128) -> Option<Self> {
        let lo = (v & 0xffff_ffff) as u32;
        let mid = ((v >> 32) & 0xffff_ffff) as u32;
        match v >> 64 {
            1 => Some(Entity::RobotLink {
                robot: RobotId(mid),
                link: lo as usize,
            }),
            2 => Some(Entity::Body(BodyId(lo))),
            3 => Some(Entity::Floor),
            _ => None,
        }
    }
}

/// Whether a collider's entity is `want`; a robot-link pattern with `link == usize::MAX`
/// stands for every link of that robot.
fn entity_matches(got: Option<Entity>, want: Entity) -> bool {
    match (got, want) {
        (
            Some(Entity::RobotLink { robot, link }),
            Entity::RobotLink {
                robot: r,
                link: usize::MAX,
            },
        ) => robot == r && link != usize::MAX,
        (Some(g), w) => g == w,
        (None, _) => false,
    }
}

/// The first hit of a segment cast through the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// What was hit.
    pub entity: Entity,
    /// Where (world, m).
    pub point: nalgebra::Point3<f64>,
    /// Fraction of the segment before the hit, in [0, 1].
    pub fraction: f64,
}

impl Entity {
    /// Every link of `robot`, as a pattern for [`World::cast_segment`] and
    /// [`World::distance`].
    pub fn whole_robot(robot: RobotId) -> Self {
        Entity::RobotLink {
            robot,
            link: usize::MAX,
        }
    }
}

/// The nearest surface point of an entity's shapes to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Signed distance (m): negative inside.
    pub distance: f64,
    /// The closest point on the surface (world, m).
    pub closest: nalgebra::Point3<f64>,
    /// The outward unit normal there.
    pub normal: nalgebra::Vector3<f64>,
}

/// How far one entity's shapes reach into another's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Penetration {
    /// Depth (m), > 0.
    pub depth: f64,
    /// Unit normal from the second entity towards the first: the direction of the contact
    /// force on the first.
    pub normal: nalgebra::Vector3<f64>,
    /// The deepest point of the first entity (world, m).
    pub on_a: nalgebra::Point3<f64>,
    /// The deepest point of the second entity (world, m).
    pub on_b: nalgebra::Point3<f64>,
}

/// A touching pair found after a step: a robot link and what it touches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Contact {
    /// The robot.
    pub robot: RobotId,
    /// Its link index.
    pub link: usize,
    /// What it touches (another robot's link, a body or the floor).
    pub other: Entity,
}

#[derive(Clone)]
struct RobotBodies {
    links: Vec<Option<RigidBodyHandle>>,
    colliders: Vec<(ColliderHandle, usize)>,
    /// The root link (it stands on the floor, so floor contact is not counted for it).
    root: usize,
}

/// The rapier world and the map from medrob entities to rapier handles.
#[derive(Clone)]
pub struct World {
    physics: Physics,
    robots: Vec<RobotBodies>,
    bodies: Vec<RigidBodyHandle>,
    /// Whether any body is dynamic. Without one, nothing needs integrating: a step moves
    /// the kinematic bodies to their targets and runs collision detection only.
    has_dynamic: bool,
    /// Kinematic targets of the next step, applied by [`World::step`] when nothing is
    /// dynamic.
    pending: Vec<(RigidBodyHandle, Pose)>,
    /// The floor's collider, if the room has one.
    floor: Option<ColliderHandle>,
    /// Whether a step has run: before it rapier's broad phase is empty, and ray casts test
    /// every collider instead.
    stepped: bool,
    /// Without dynamic bodies rapier's pipeline never runs (see [`World::step`]): each
    /// collider's world box, by collider index, kept current by the step for the contact
    /// and ray queries.
    boxes: Vec<Option<Aabb>>,
}

/// rapier's world, cloneable: every set and structure that carries state (bodies, colliders,
/// joints, islands, broad and narrow phase with their contact manifolds, CCD) is cloned,
/// and the pipelines, which rapier documents as workspaces outside a snapshot, start fresh.
/// A clone stepped on reaches the same state as the original, bit for bit.
struct Physics(PhysicsWorld);

impl Clone for Physics {
    fn clone(&self) -> Self {
        let w = &self.0;
        Physics(PhysicsWorld {
            gravity: w.gravity,
            integration_parameters: w.integration_parameters,
            physics_pipeline: PhysicsPipeline::new(),
            collision_pipeline: CollisionPipeline::new(),
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            impulse_joints: w.impulse_joints.clone(),
            multibody_joints: w.multibody_joints.clone(),
            soft_bodies: w.soft_bodies.clone(),
            ccd_solver: w.ccd_solver.clone(),
        })
    }
}

impl std::ops::Deref for Physics {
    type Target = PhysicsWorld;
    fn deref(&self) -> &PhysicsWorld {
        &self.0
    }
}

impl std::ops::DerefMut for Physics {
    fn deref_mut(&mut self) -> &mut PhysicsWorld {
        &mut self.0
    }
}

/// Interaction groups: the floor, scene bodies, then one group per robot so that a robot's
/// own links (which overlap at every joint) never pair with each other.
const FLOOR_GROUP: Group = Group::GROUP_1;
const BODY_GROUP: Group = Group::GROUP_2;
/// Dynamic scene bodies: they pair with everything. Static and kinematic scene bodies
/// (`BODY_GROUP`) do not pair with each other: nothing moves between them, and the patient's
/// organs overlap inside its skin.
const DYNAMIC_GROUP: Group = Group::GROUP_32;
/// Robots beyond this many share the last group and do not see each other's contacts.
pub const MAX_SEPARATE_ROBOTS: usize = 29;

fn robot_group(robot: usize) -> Group {
    Group::from_bits_truncate(1 << (2 + robot.min(MAX_SEPARATE_ROBOTS - 1)))
}

fn collider_builder(shape: &Shape) -> ColliderBuilder {
    match *shape {
        Shape::Box { half_extents_m: h } => {
            ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
        }
        Shape::Sphere { radius_m } => ColliderBuilder::ball(radius_m as f32),
        Shape::Capsule {
            half_length_m,
            radius_m,
        } => ColliderBuilder::capsule_z(half_length_m as f32, radius_m as f32),
        Shape::Cylinder {
            half_length_m,
            radius_m,
        } => {
            // rapier's cylinders run along y; URDF's along z.
            let y_to_z = Isometry3::rotation(nalgebra::Vector3::x() * std::f64::consts::FRAC_PI_2);
            ColliderBuilder::cylinder(half_length_m as f32, radius_m as f32)
                .position(to_rapier(&y_to_z))
        }
    }
}

fn placed_collider(ps: &PlacedShape) -> ColliderBuilder {
    // Compose the shape's own offset (cylinders) with its placement in the body.
    let b = collider_builder(&ps.shape);
    let offset = from_rapier(&b.position);
    b.position(to_rapier(&(ps.body_from_shape * offset)))
}

impl World {
    /// An empty world: Z up, gravity along −z, fixed step 1 / physics_hz.
    pub fn new(params: SimParams) -> Self {
        let mut physics = Physics(PhysicsWorld::new());
        physics.gravity = Vector::new(0.0, 0.0, params.gravity_z_mps2 as f32);
        physics.integration_parameters.dt = params.dt_s() as f32;
        physics.integration_parameters.length_unit = params.length_unit_m as f32;
        Self {
            physics,
            robots: Vec::new(),
            bodies: Vec::new(),
            has_dynamic: false,
            pending: Vec::new(),
            floor: None,
            stepped: false,
            boxes: Vec::new(),
        }
    }

    /// Inserts collider `c` on body `h`.
    fn attach(&mut self, c: impl Into<Collider>, h: RigidBodyHandle) -> ColliderHandle {
        let p = &mut self.physics.0;
        p.colliders.insert_with_parent(c, h, &mut p.bodies)
    }

    /// Adds the floor: a static half-space z ≤ 0.
    pub fn add_floor(&mut self) {
        let h = self.physics.bodies.insert(RigidBodyBuilder::fixed());
        let c = ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
            .collision_groups(InteractionGroups::new(
                FLOOR_GROUP,
                Group::ALL,
                InteractionTestMode::And,
            ))
            .user_data(Entity::Floor.encode());
        self.floor = Some(self.attach(c, h));
    }

    /// Adds a robot whose links sit at `world_from_links`; returns its index. Each link with
    /// collision shapes becomes a kinematic body; its colliders report contacts with
    /// everything but the robot's own links; touching the floor (for every link but the root,
    /// which stands on it) is tested in [`Self::contacts_into`].
    pub fn add_robot(
        &mut self,
        desc: &RobotDescription,
        world_from_links: &[Isometry3<f64>],
    ) -> usize {
        let index = self.robots.len();
        let own = robot_group(index);
        let mut links = Vec::with_capacity(desc.link_shapes.len());
        let mut colliders = Vec::new();
        for (li, shapes) in desc.link_shapes.iter().enumerate() {
            if shapes.is_empty() {
                links.push(None);
                continue;
            }
            let body =
                RigidBodyBuilder::kinematic_position_based().pose(to_rapier(&world_from_links[li]));
            let h = self.physics.bodies.insert(body);
            // Robot links never pair with the floor in rapier (nothing moves between a
            // kinematic link and a fixed plane); touching it is tested in `contacts_into`.
            let filter = Group::ALL & !own & !FLOOR_GROUP;
            for ps in shapes {
                let c = placed_collider(ps)
                    .collision_groups(InteractionGroups::new(
                        own,
                        filter,
                        InteractionTestMode::And,
                    ))
                    .active_collision_types(ActiveCollisionTypes::all())
                    .user_data(
                        Entity::RobotLink {
                            robot: RobotId::from_index(index),
                            link: li,
                        }
                        .encode(),
                    );
                let ch = self.attach(c, h);
                colliders.push((ch, li));
            }
            links.push(Some(h));
        }
        self.robots.push(RobotBodies {
            links,
            colliders,
            root: desc.root,
        });
        index
    }

    /// Adds a scene body; returns its index. `mass_kg` makes it dynamic; `kinematic` makes it
    /// follow [`Self::set_body_next_pose`]; neither makes it static.
    pub fn add_body(
        &mut self,
        shape: &Shape,
        world_from_body: &Isometry3<f64>,
        kinematic: bool,
        mass_kg: Option<f64>,
        friction: f64,
    ) -> usize {
        let index = self.bodies.len();
        let builder = match (kinematic, mass_kg) {
            (true, _) => RigidBodyBuilder::kinematic_position_based(),
            (false, Some(_)) => RigidBodyBuilder::dynamic().can_sleep(false),
            (false, None) => RigidBodyBuilder::fixed(),
        };
        let h = self
            .physics
            .bodies
            .insert(builder.pose(to_rapier(world_from_body)));
        let (group, filter) = if mass_kg.is_some() && !kinematic {
            (DYNAMIC_GROUP, Group::ALL)
        } else {
            (BODY_GROUP, Group::ALL & !BODY_GROUP)
        };
        let mut c = collider_builder(shape)
            .friction(friction as f32)
            .collision_groups(InteractionGroups::new(
                group,
                filter,
                InteractionTestMode::And,
            ))
            .user_data(Entity::Body(BodyId::from_index(index)).encode());
        if let Some(m) = mass_kg {
            c = c.mass(m as f32);
        }
        self.attach(c, h);
        self.bodies.push(h);
        self.has_dynamic |= mass_kg.is_some() && !kinematic;
        index
    }

    /// Sets where the links of `robot` will be after the next step (kinematic bodies; rapier
    /// infers their velocity, so they push dynamic bodies).
    pub fn set_robot_next_poses(&mut self, robot: usize, world_from_links: &[Isometry3<f64>]) {
        for (li, h) in self.robots[robot].links.iter().enumerate() {
            if let Some(h) = h {
                let pose = to_rapier(&world_from_links[li]);
                if self.has_dynamic {
                    if let Some(b) = self.physics.bodies.get_mut(*h) {
                        b.set_next_kinematic_position(pose);
                    }
                } else {
                    self.pending.push((*h, pose));
                }
            }
        }
    }

    /// Puts the links of `robot` at `world_from_links` now, without a step: for probes of a
    /// room (a planner asking whether a configuration collides), never during a run.
    pub fn place_robot_now(&mut self, robot: usize, world_from_links: &[Isometry3<f64>]) {
        let Some(r) = self.robots.get(robot) else {
            return;
        };
        let links: Vec<(RigidBodyHandle, Isometry3<f64>)> = r
            .links
            .iter()
            .zip(world_from_links)
            .filter_map(|(h, pose)| h.map(|h| (h, *pose)))
            .collect();
        for (h, pose) in links {
            self.place_now(h, &pose);
        }
    }

    /// Puts scene body `index` at `world_from_body` now (a probe, as [`Self::place_robot_now`]).
    pub fn place_body_now(&mut self, index: usize, world_from_body: &Isometry3<f64>) {
        if let Some(&h) = self.bodies.get(index) {
            self.place_now(h, world_from_body);
        }
    }

    fn place_now(&mut self, h: RigidBodyHandle, pose: &Isometry3<f64>) {
        let pose = to_rapier(pose);
        let p = &mut self.physics.0;
        let Some(b) = p.bodies.get_mut(h) else {
            return;
        };
        b.set_position(pose, false);
        for &ch in b.colliders() {
            if let Some(c) = p.colliders.get_mut(ch)
                && let Some(&body_from_collider) = c.position_wrt_parent()
            {
                c.set_position(pose * body_from_collider);
            }
        }
    }

    /// Whether the segment `from → to` (world, m) passes through a collider of `entity`.
    pub fn segment_hits(
        &self,
        from: &nalgebra::Point3<f64>,
        to: &nalgebra::Point3<f64>,
        entity: Entity,
    ) -> bool {
        let d = to - from;
        let length = d.norm();
        if !(length > 0.0) || !length.is_finite() {
            return false;
        }
        let dir = d / length;
        let ray = Ray::new(
            Vector::new(from.x as f32, from.y as f32, from.z as f32),
            Vector::new(dir.x as f32, dir.y as f32, dir.z as f32),
        );
        self.physics
            .colliders
            .iter()
            .filter(|(_, c)| entity_matches(Entity::decode(c.user_data), entity))
            .any(|(_, c)| {
                c.shape()
                    .cast_ray(c.position(), &ray, length as f32, true)
                    .is_some()
            })
    }

    /// Sets where kinematic body `index` will be after the next step.
    pub fn set_body_next_pose(&mut self, index: usize, world_from_body: &Isometry3<f64>) {
        let h = self.bodies[index];
        let pose = to_rapier(world_from_body);
        if self.has_dynamic {
            if let Some(b) = self.physics.bodies.get_mut(h) {
                b.set_next_kinematic_position(pose);
            }
        } else {
            self.pending.push((h, pose));
        }
    }

    /// Current pose of scene body `index`.
    pub fn body_pose(&self, index: usize) -> Isometry3<f64> {
        self.physics
            .bodies
            .get(self.bodies[index])
            .map(|b| from_rapier(b.position()))
            .unwrap_or_else(Isometry3::identity)
    }

    /// Current pose of link `link` of `robot`, if it has a body (links without collision
    /// shapes have none).
    pub fn link_pose(&self, robot: usize, link: usize) -> Option<Isometry3<f64>> {
        let h = self.robots.get(robot)?.links.get(link)?.as_ref()?;
        self.physics
            .bodies
            .get(*h)
            .map(|b| from_rapier(b.position()))
    }

    /// Advances the physics by one step.
    ///
    /// A room without dynamic bodies has nothing to integrate or push: its kinematic bodies
    /// and their colliders are placed where they are going, as rapier's pipeline would
    /// place them (`world_from_body · body_from_collider`), and their boxes refreshed. The
    /// contact and ray queries then ask parry directly ([`Self::contacts_into`],
    /// [`Self::cast_segment`]), which is what rapier's broad and narrow phases would have
    /// been run for, at a fraction of the cost.
    pub fn step(&mut self) {
        self.stepped = true;
        if self.has_dynamic {
            self.physics.step();
            return;
        }
        let p = &mut self.physics.0;
        if self.boxes.is_empty() {
            for (h, c) in p.colliders.iter() {
                let i = h.into_raw_parts().0 as usize;
                if self.boxes.len() <= i {
                    self.boxes.resize(i + 1, None);
                }
                self.boxes[i] = Some(c.compute_aabb());
            }
        }
        for (h, pose) in self.pending.drain(..) {
            let Some(b) = p.bodies.get_mut(h) else {
                continue;
            };
            b.set_position(pose, false);
            for &ch in b.colliders() {
                if let Some(c) = p.colliders.get_mut(ch)
                    && let Some(&body_from_collider) = c.position_wrt_parent()
                {
                    c.set_position(pose * body_from_collider);
                    if let Some(slot) = self.boxes.get_mut(ch.into_raw_parts().0 as usize) {
                        *slot = Some(c.compute_aabb());
                    }
                }
            }
        }
    }

    /// The world box of a collider in a world without dynamic bodies, once stepped.
    fn box_of(&self, h: ColliderHandle) -> Option<&Aabb> {
        self.boxes.get(h.into_raw_parts().0 as usize)?.as_ref()
    }

    /// True when rapier quarantined a body with non-finite numbers.
    pub fn has_non_finite(&self) -> bool {
        !self.physics.quarantine().is_empty()
    }

    /// Robot links touching something (distance ≤ [`CONTACT_DISTANCE_M`]) after the last
    /// step, sorted, one entry per (robot, link, other). rapier keeps predicted contacts up
    /// to its prediction distance in its manifolds; only points this close count here.
    pub fn contacts_into(&self, out: &mut Vec<Contact>) {
        out.clear();
        for (robot, rb) in self.robots.iter().enumerate() {
            for &(ch, link) in &rb.colliders {
                let Some(c1) = self.physics.colliders.get(ch) else {
                    continue;
                };
                // rapier recycles manifolds of pairs that barely move relative to each
                // other (a link pushing a body), so their stored distances can be stale; the
                // exact distance of the two shapes is cheap for primitives. Shapes whose
                // boxes are further apart than the contact distance cannot touch: the exact
                // query is only for the near ones. `fallback` answers for shape pairs parry
                // cannot measure.
                let mut check = |c2: &Collider, near: bool, fallback: &dyn Fn() -> bool| {
                    let touching = near
                        && match rapier3d::parry::query::distance(
                            c1.position(),
                            c1.shape(),
                            c2.position(),
                            c2.shape(),
                        ) {
                            Ok(d) => d.distance <= CONTACT_DISTANCE_M,
                            Err(_) => fallback(),
                        };
                    if let (true, Some(other)) = (touching, Entity::decode(c2.user_data)) {
                        out.push(Contact {
                            robot: RobotId::from_index(robot),
                            link,
                            other,
                        });
                    }
                };
                if self.has_dynamic {
                    for pair in self.physics.narrow_phase.contact_pairs_with(ch) {
                        let other_h = if pair.collider1 == ch {
                            pair.collider2
                        } else {
                            pair.collider1
                        };
                        let Some(c2) = self.physics.colliders.get(other_h) else {
                            continue;
                        };
                        let near = c1
                            .compute_aabb()
                            .loosened(CONTACT_DISTANCE_M)
                            .intersects(&c2.compute_aabb());
                        check(c2, near, &|| {
                            pair.manifolds()
                                .iter()
                                .any(|m| m.points.iter().any(|p| p.dist <= CONTACT_DISTANCE_M))
                        });
                    }
                } else if let Some(b1) = self.box_of(ch) {
                    // Every collider the link's groups admit (the floor is tested below).
                    let b1 = b1.loosened(CONTACT_DISTANCE_M);
                    for (h2, c2) in self.physics.colliders.iter() {
                        if Some(h2) == self.floor
                            || !c1.collision_groups().test(c2.collision_groups())
                        {
                            continue;
                        }
                        let near = self.box_of(h2).is_some_and(|b2| b1.intersects(b2));
                        check(c2, near, &|| false);
                    }
                }
            }
        }
        // The floor (z ≤ 0): a link's box must reach it before the exact distance is asked.
        if let Some(floor) = self.floor.and_then(|h| self.physics.colliders.get(h)) {
            for (robot, rb) in self.robots.iter().enumerate() {
                for &(ch, link) in &rb.colliders {
                    if link == rb.root {
                        continue;
                    }
                    let Some(c1) = self.physics.colliders.get(ch) else {
                        continue;
                    };
                    let near = c1.compute_aabb().mins.z <= CONTACT_DISTANCE_M;
                    let touching = near
                        && rapier3d::parry::query::distance(
                            c1.position(),
                            c1.shape(),
                            floor.position(),
                            floor.shape(),
                        )
                        .is_ok_and(|d| d.distance <= CONTACT_DISTANCE_M);
                    if touching {
                        out.push(Contact {
                            robot: RobotId::from_index(robot),
                            link,
                            other: Entity::Floor,
                        });
                    }
                }
            }
        }
        out.sort();
        out.dedup();
    }

    /// The first collider hit along the segment `from → to` (world, m), skipping the
    /// colliders of `exclude` (e.g. the body a marker sits on): what it belongs to, where,
    /// and the fraction of the segment travelled. None when the segment is clear.
    pub fn cast_segment(
        &self,
        from: &nalgebra::Point3<f64>,
        to: &nalgebra::Point3<f64>,
        exclude: Option<Entity>,
    ) -> Option<RayHit> {
        let d = to - from;
        let length = d.norm();
        if !(length > 0.0) || !length.is_finite() {
            return None;
        }
        let dir = d / length;
        let ray = Ray::new(
            Vector::new(from.x as f32, from.y as f32, from.z as f32),
            Vector::new(dir.x as f32, dir.y as f32, dir.z as f32),
        );
        let skip = |_: ColliderHandle, c: &Collider| {
            exclude.is_none_or(|e| !entity_matches(Entity::decode(c.user_data), e))
        };
        let (h, toi) = if self.stepped && self.has_dynamic {
            let filter = QueryFilter::default().exclude_sensors().predicate(&skip);
            self.physics.cast_ray(&ray, length as f32, true, filter)?
        } else {
            // Before the first step rapier's broad phase is empty (it builds it in its step,
            // and building it earlier changes how a dynamic world then steps), and a world
            // without dynamic bodies has none: every collider is tested, behind its box
            // where the step keeps one.
            let max = length as f32;
            self.physics
                .colliders
                .iter()
                .filter(|(h, c)| skip(*h, c))
                .filter(|(h, _)| {
                    self.box_of(*h)
                        .is_none_or(|b| b.cast_local_ray(&ray, max, true).is_some())
                })
                .filter_map(|(h, c)| {
                    c.shape()
                        .cast_ray(c.position(), &ray, max, true)
                        .map(|t| (h, t))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))?
        };
        let entity = Entity::decode(self.physics.colliders.get(h)?.user_data)?;
        let travelled = f64::from(toi);
        Some(RayHit {
            entity,
            point: from + dir * travelled,
            fraction: travelled / length,
        })
    }

    /// The exact distance (m) between the shapes of two entities (0 when they touch or
    /// overlap; the nearest pair of colliders for multi-collider robots). None when either
    /// has no collider.
    pub fn distance(&self, a: Entity, b: Entity) -> Option<f64> {
        let mut best: Option<f64> = None;
        let colliders = |e: Entity| {
            self.physics
                .colliders
                .iter()
                .filter(move |(_, c)| entity_matches(Entity::decode(c.user_data), e))
        };
        for (_, ca) in colliders(a) {
            for (_, cb) in colliders(b) {
                if let Ok(d) = rapier3d::parry::query::distance(
                    ca.position(),
                    ca.shape(),
                    cb.position(),
                    cb.shape(),
                ) {
                    let d = f64::from(d.distance);
                    best = Some(best.map_or(d, |b| b.min(d)));
                }
            }
        }
        best
    }

    /// The signed distance (m, negative inside) of the world point `p` to the shapes of
    /// `entity` (the nearest of its colliders; inside any of them counts as inside), with the
    /// closest surface point and the outward normal there. None when it has no collider.
    pub fn signed_distance(
        &self,
        entity: Entity,
        p: &nalgebra::Point3<f64>,
    ) -> Option<SurfacePoint> {
        if !p.coords.iter().all(|v| v.is_finite()) {
            return None;
        }
        let q = Vector::new(p.x as f32, p.y as f32, p.z as f32);
        let mut best: Option<SurfacePoint> = None;
        for (_, c) in self
            .physics
            .colliders
            .iter()
            .filter(|(_, c)| entity_matches(Entity::decode(c.user_data), entity))
        {
            let proj = c.shape().project_point(c.position(), q, false);
            let closest = nalgebra::Point3::new(
                proj.point.x as f64,
                proj.point.y as f64,
                proj.point.z as f64,
            );
            // The offset in f32, from the rounded query point: a projection onto a face keeps
            // the other coordinates exactly, so the normal does not pick up rounding.
            let off = q - proj.point;
            let away = nalgebra::Vector3::new(off.x as f64, off.y as f64, off.z as f64);
            let d = away.norm();
            let (distance, normal) = if proj.is_inside {
                (
                    -d,
                    if d > 0.0 {
                        -away / d
                    } else {
                        nalgebra::Vector3::z()
                    },
                )
            } else {
                (
                    d,
                    if d > 0.0 {
                        away / d
                    } else {
                        nalgebra::Vector3::z()
                    },
                )
            };
            if best.as_ref().is_none_or(|b| distance < b.distance) {
                best = Some(SurfacePoint {
                    distance,
                    closest,
                    normal,
                });
            }
        }
        best
    }

    /// How deep the shapes of `a` reach into those of `b` (the deepest pair of their
    /// colliders), with the normal pointing from `b` towards `a` (the direction that pushes
    /// `a` out) and the contact points; None when they do not overlap or either has no
    /// collider.
    pub fn penetration(&self, a: Entity, b: Entity) -> Option<Penetration> {
        let colliders = |e: Entity| {
            self.physics
                .colliders
                .iter()
                .filter(move |(_, c)| entity_matches(Entity::decode(c.user_data), e))
        };
        let v = |v: Vector| nalgebra::Vector3::new(v.x as f64, v.y as f64, v.z as f64);
        let mut best: Option<Penetration> = None;
        for (_, ca) in colliders(a) {
            for (_, cb) in colliders(b) {
                let Ok(Some(c)) = rapier3d::parry::query::contact(
                    ca.position(),
                    ca.shape(),
                    cb.position(),
                    cb.shape(),
                    0.0,
                ) else {
                    continue;
                };
                let depth = -f64::from(c.dist);
                if depth > 0.0 && best.as_ref().is_none_or(|p| depth > p.depth) {
                    best = Some(Penetration {
                        depth,
                        normal: v(c.normal2),
                        on_a: v(c.point1).into(),
                        on_b: v(c.point2).into(),
                    });
                }
            }
        }
        best
    }

    /// A stable 64-bit digest of every body's pose, next pose (a kinematic body's target)
    /// and velocities (bitwise), for determinism checks.
    pub fn digest(&self) -> u64 {
        let mut h = crate::math::Fnv1a::new();
        for (_, b) in self.physics.bodies.iter() {
            let (v, w) = (b.linvel(), b.angvel());
            for p in [b.position(), b.next_position()] {
                for x in [
                    p.translation.x,
                    p.translation.y,
                    p.translation.z,
                    p.rotation.x,
                    p.rotation.y,
                    p.rotation.z,
                    p.rotation.w,
                ] {
                    h.update(&x.to_bits().to_le_bytes());
                }
            }
            for x in [v.x, v.y, v.z, w.x, w.y, w.z] {
                h.update(&x.to_bits().to_le_bytes());
            }
        }
        h.finish()
    }
}
