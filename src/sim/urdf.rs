//! Robot descriptions from URDF files: the joint tree for forward kinematics, the joint
//! limits for the servo model, and the collision shapes of every link.
//!
//! URDF is read by the urdf-rs that rapier3d-urdf re-exports (crates.md). The acceleration
//! limits, which URDF lacks, come from a medrob attribute `acceleration` on `<limit>` that
//! other readers ignore; it is read with roxmltree.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Unit, Vector3};
use rapier3d_urdf::urdf_rs;

use crate::assets::{MAX_URDF_BYTES, Source};
use crate::bounds;
pub use crate::kinematics::closed_form::{AnalyticKind, AnalyticModel};
use crate::kinematics::{JointKind, JointTree, TreeJoint};
use crate::math::pose_from_xyz_rpy;
use crate::sim::servo::JointLimits;
use crate::sim::shape::{PlacedShape, Shape};

/// A robot as medrob simulates it: kinematics, limits and geometry, all in SI.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotDescription {
    /// `<robot name>`.
    pub name: String,
    /// The file it came from.
    pub file: PathBuf,
    /// Kinematic tree; link indices below refer to `tree.links`.
    pub tree: JointTree,
    /// Index of the root link (pose = the robot base).
    pub root: usize,
    /// Index of the flange link: the link named `flange` or `tool0`, else the deepest leaf.
    pub flange: usize,
    /// Names of the moving joints, in `q` order.
    pub joint_names: Vec<String>,
    /// Limits of the moving joints, in `q` order.
    pub limits: Vec<JointLimits>,
    /// Collision shapes of each link, in the link frame.
    pub link_shapes: Vec<Vec<PlacedShape>>,
    /// Per link without collision geometry, its visual boxes, spheres, cylinders and
    /// capsules within the size bounds (drawn in recordings, not simulated; meshes are
    /// not drawn).
    pub link_visuals: Vec<Vec<PlacedShape>>,
    /// Mass of each link (kg), from `<inertial>`.
    pub link_mass_kg: Vec<f64>,
    /// Each link's centre of mass in its frame (m), from `<inertial><origin>`.
    pub link_com_m: Vec<nalgebra::Point3<f64>>,
    /// The closed-form model the URDF declares (`<medrob_kinematics>`), verified against the
    /// joint tree when the file is loaded.
    pub analytic: Option<AnalyticModel>,
}

/// A URDF that cannot be used, with the file and the element at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {message}")]
pub struct UrdfError {
    /// The URDF file.
    pub file: PathBuf,
    /// What is wrong, naming the link or joint.
    pub message: String,
}

/// Deepest element nesting read from a URDF (robot/link/collision/geometry/box is 5).
pub const MAX_XML_DEPTH: usize = 64;

/// Acceleration limit assumed when `<limit>` has no `acceleration` attribute: full speed in
/// 0.2 s, i.e. `5 × velocity` per second [A].
pub const DEFAULT_ACCELERATION_PER_VELOCITY: f64 = 5.0;

impl RobotDescription {
    /// Reads and checks a URDF file (a regular file of at most 16 MiB).
    pub fn from_file(path: &Path) -> Result<Self, UrdfError> {
        Self::from_source(&Source::File(path.to_path_buf()))
    }

    /// Reads and checks a URDF from disk or from the shipped files.
    pub fn from_source(source: &Source) -> Result<Self, UrdfError> {
        let file = source.display_path();
        let text = source.read(MAX_URDF_BYTES).map_err(|e| UrdfError {
            file: file.clone(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_str(&text, &file)
    }

    /// Parses URDF text; `file` is used in messages and as the description's origin.
    pub fn from_str(text: &str, file: &Path) -> Result<Self, UrdfError> {
        let err = |message: String| UrdfError {
            file: file.to_path_buf(),
            message,
        };
        // The XML is read first by roxmltree, which parses without recursion: urdf-rs
        // recurses per element and overflowed the stack on 30,000 nested elements.
        let doc =
            roxmltree::Document::parse(text).map_err(|e| err(format!("not valid XML: {e}")))?;
        let depth = max_element_depth(doc.root_element());
        if depth > MAX_XML_DEPTH {
            return Err(err(format!(
                "elements are nested {depth} deep; a URDF needs at most a handful of levels and medrob reads at most {MAX_XML_DEPTH}"
            )));
        }
        let accelerations = read_accelerations(&doc).map_err(&err)?;
        let analytic = read_analytic(&doc).map_err(&err)?;
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| err(format!("not a valid URDF: {e}")))?;
        check_numbers(&robot).map_err(&err)?;

        let link_index: BTreeMap<&str, usize> = robot
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.as_str(), i))
            .collect();
        if link_index.len() != robot.links.len() {
            return Err(err("two links have the same name".into()));
        }
        if robot.links.is_empty() {
            return Err(err("the robot has no links".into()));
        }
        let mut parent_of: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![vec![]; robot.links.len()];
        for (ji, j) in robot.joints.iter().enumerate() {
            let p = *link_index.get(j.parent.link.as_str()).ok_or_else(|| {
                err(format!(
                    "joint `{}`: parent link `{}` does not exist",
                    j.name, j.parent.link
                ))
            })?;
            let c = *link_index.get(j.child.link.as_str()).ok_or_else(|| {
                err(format!(
                    "joint `{}`: child link `{}` does not exist",
                    j.name, j.child.link
                ))
            })?;
            if parent_of[c].is_some() {
                return Err(err(format!(
                    "link `{}` is the child of two joints",
                    j.child.link
                )));
            }
            parent_of[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..robot.links.len())
            .filter(|&i| parent_of[i].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => return Err(err("the joints form a cycle: no root link".into())),
            many => {
                let names: Vec<&str> = many.iter().map(|&i| robot.links[i].name.as_str()).collect();
                return Err(err(format!(
                    "more than one root link: {}",
                    names.join(", ")
                )));
            }
        };

        // Parents first (breadth first from the root, children in file order).
        let mut order = Vec::with_capacity(robot.joints.len());
        let mut queue = VecDeque::from([root]);
        let mut depth = vec![0usize; robot.links.len()];
        while let Some(l) = queue.pop_front() {
            for &ji in &children[l] {
                order.push(ji);
                let c = link_index[robot.joints[ji].child.link.as_str()];
                depth[c] = depth[l] + 1;
                queue.push_back(c);
            }
        }
        if order.len() != robot.joints.len() {
            return Err(err("some joints are not connected to the root link".into()));
        }

        let mut joints = Vec::with_capacity(order.len());
        let mut joint_names = Vec::new();
        let mut limits = Vec::new();
        for &ji in &order {
            let j = &robot.joints[ji];
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(err(format!(
                        "joint `{}`: type {other:?} is not supported (revolute, continuous, prismatic, fixed)",
                        j.name
                    )));
                }
            };
            let axis_v = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
            let axis = Unit::try_new(axis_v, 1e-9).ok_or_else(|| {
                err(format!(
                    "joint `{}`: axis {:?} has zero length",
                    j.name, j.axis.xyz.0
                ))
            })?;
            let dof = if kind == JointKind::Fixed {
                None
            } else {
                let continuous = matches!(j.joint_type, urdf_rs::JointType::Continuous);
                let (lower, upper) = if continuous {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (j.limit.lower, j.limit.upper)
                };
                if !continuous && !(lower < upper) {
                    return Err(err(format!(
                        "joint `{}`: limit lower = {lower} is not below upper = {upper}",
                        j.name
                    )));
                }
                let velocity = j.limit.velocity;
                if !(velocity > 0.0 && velocity <= bounds::MAX_JOINT_RATE) {
                    return Err(err(format!(
                        "joint `{}`: limit velocity = {velocity} must be a positive number",
                        j.name
                    )));
                }
                let acceleration = match accelerations.get(j.name.as_str()) {
                    Some(&a) if a > 0.0 && a <= bounds::MAX_JOINT_RATE => a,
                    Some(&a) => {
                        return Err(err(format!(
                            "joint `{}`: limit acceleration = {a} must be a positive number",
                            j.name
                        )));
                    }
                    None => DEFAULT_ACCELERATION_PER_VELOCITY * velocity,
                };
                limits.push(JointLimits {
                    lower,
                    upper,
                    velocity,
                    acceleration,
                    effort: j.limit.effort,
                });
                joint_names.push(j.name.clone());
                Some(joint_names.len() - 1)
            };
            joints.push(TreeJoint {
                name: j.name.clone(),
                kind,
                parent: link_index[j.parent.link.as_str()],
                child: link_index[j.child.link.as_str()],
                parent_from_joint: pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0),
                axis,
                dof,
            });
        }

        let mut link_shapes = Vec::with_capacity(robot.links.len());
        let mut link_visuals = Vec::with_capacity(robot.links.len());
        let mut link_mass_kg = Vec::with_capacity(robot.links.len());
        let mut link_com_m = Vec::with_capacity(robot.links.len());
        for link in &robot.links {
            let mut shapes = Vec::new();
            for c in &link.collision {
                let bad = |what: &str, v: f64| {
                    err(format!(
                        "link `{}`: collision {what} = {} must be between {} and {} m",
                        link.name,
                        bounds::fmt_num(v),
                        bounds::MIN_SIZE_M,
                        bounds::MAX_LENGTH_M
                    ))
                };
                let shape = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => {
                        for v in size.0 {
                            if !bounds::is_size(v) {
                                return Err(bad("box size", v));
                            }
                        }
                        Shape::Box {
                            half_extents_m: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
                        }
                    }
                    urdf_rs::Geometry::Sphere { radius } => {
                        if !bounds::is_size(*radius) {
                            return Err(bad("sphere radius", *radius));
                        }
                        Shape::Sphere { radius_m: *radius }
                    }
                    urdf_rs::Geometry::Capsule { radius, length }
                    | urdf_rs::Geometry::Cylinder { radius, length } => {
                        if !bounds::is_size(*radius) {
                            return Err(bad("radius", *radius));
                        }
                        if !(*length >= 0.0 && *length <= bounds::MAX_LENGTH_M) {
                            return Err(bad("length", *length));
                        }
                        if matches!(c.geometry, urdf_rs::Geometry::Capsule { .. }) {
                            Shape::Capsule {
                                half_length_m: length / 2.0,
                                radius_m: *radius,
                            }
                        } else {
                            Shape::Cylinder {
                                half_length_m: length / 2.0,
                                radius_m: *radius,
                            }
                        }
                    }
                    urdf_rs::Geometry::Mesh { filename, .. } => {
                        return Err(err(format!(
                            "link `{}`: mesh collision geometry `{filename}` is not supported yet; use box, sphere, cylinder or capsule",
                            link.name
                        )));
                    }
                };
                shapes.push(PlacedShape {
                    body_from_shape: pose_from_xyz_rpy(c.origin.xyz.0, c.origin.rpy.0),
                    shape,
                });
            }
            // What a link without collision geometry looks like (drawn, not simulated).
            let visuals = if shapes.is_empty() {
                link.visual
                    .iter()
                    .filter_map(|v| {
                        Some(PlacedShape {
                            body_from_shape: pose_from_xyz_rpy(v.origin.xyz.0, v.origin.rpy.0),
                            shape: visual_shape(&v.geometry)?,
                        })
                    })
                    .collect()
            } else {
                Vec::new()
            };
            link_visuals.push(visuals);
            link_shapes.push(shapes);
            link_mass_kg.push(link.inertial.mass.value);
            let c = link.inertial.origin.xyz;
            link_com_m.push(nalgebra::Point3::new(c[0], c[1], c[2]));
        }

        // `beam` is the C-arm's O5 frame (its "flange").
        let named_flange = ["flange", "tool0", "beam"]
            .iter()
            .find_map(|n| link_index.get(n).copied());
        let flange = named_flange.unwrap_or_else(|| {
            (0..robot.links.len())
                .filter(|&l| children[l].is_empty())
                .max_by_key(|&l| depth[l])
                .unwrap_or(root)
        });

        let dof = joint_names.len();
        let desc = Self {
            name: robot.name.clone(),
            file: file.to_path_buf(),
            tree: JointTree {
                links: robot.links.iter().map(|l| l.name.clone()).collect(),
                joints,
                dof,
            },
            root,
            flange,
            joint_names,
            limits,
            link_shapes,
            link_visuals,
            link_mass_kg,
            link_com_m,
            analytic,
        };
        desc.check_analytic().map_err(err)?;
        Ok(desc)
    }

    /// The declared closed-form model must reproduce the joint tree's flange pose (1e-9 m,
    /// 1e-9 rad) at the zero configuration and at 20 seeded random configurations within the
    /// limits; otherwise controllers using it would steer the wrong robot.
    fn check_analytic(&self) -> Result<(), String> {
        let Some(model) = &self.analytic else {
            return Ok(());
        };
        if model.dof() != self.dof() {
            return Err(format!(
                "<medrob_kinematics> declares {} joints, the joint tree has {}",
                model.dof(),
                self.dof()
            ));
        }
        let mut rng = crate::rng::rng_for(0, "urdf/analytic-check");
        use rand::RngExt;
        for k in 0..21 {
            let q: Vec<f64> = self
                .limits
                .iter()
                .map(|l| {
                    let (lo, hi) = (
                        l.lower.max(-std::f64::consts::PI),
                        l.upper.min(std::f64::consts::PI),
                    );
                    if k == 0 {
                        0.0f64.clamp(lo, hi)
                    } else {
                        rng.random_range(lo..=hi)
                    }
                })
                .collect();
            let (Ok(tree), Some(closed)) = (self.flange_pose(&q), model.flange_pose(&q)) else {
                return Err("cannot evaluate <medrob_kinematics>".into());
            };
            let dp = (tree.translation.vector - closed.translation.vector).norm();
            let da = tree.rotation.angle_to(&closed.rotation);
            if dp > 1e-9 || da > 1e-9 {
                return Err(format!(
                    "<medrob_kinematics> does not match the joint tree: flange differs by {dp:.3e} m, {da:.3e} rad at q = {q:?}"
                ));
            }
        }
        Ok(())
    }

    /// Joint values as scene files and `medrob kin` write them (deg for revolute joints, m for
    /// prismatic) → rad / m.
    pub fn q_from_scene_units(&self, written: &[f64]) -> Vec<f64> {
        self.convert_revolute(written, f64::to_radians)
    }

    /// rad / m → deg for revolute joints, m for prismatic (the inverse of [`Self::q_from_scene_units`]).
    pub fn q_to_scene_units(&self, q: &[f64]) -> Vec<f64> {
        self.convert_revolute(q, f64::to_degrees)
    }

    fn convert_revolute(&self, v: &[f64], f: fn(f64) -> f64) -> Vec<f64> {
        self.tree
            .moving_joints()
            .zip(v)
            .map(|(j, x)| {
                if j.kind == JointKind::Prismatic {
                    *x
                } else {
                    f(*x)
                }
            })
            .collect()
    }

    /// Number of moving joints.
    pub fn dof(&self) -> usize {
        self.tree.dof
    }

    /// `base_from_flange` at joint values `q`.
    pub fn flange_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, crate::kinematics::KinError> {
        Ok(self.tree.link_poses(q)?[self.flange])
    }
}

/// A visual geometry as a shape, if it is one medrob draws (no meshes) and within bounds.
fn visual_shape(g: &urdf_rs::Geometry) -> Option<Shape> {
    let ok = |v: f64| bounds::is_size(v);
    match g {
        urdf_rs::Geometry::Box { size } if size.0.iter().all(|v| ok(*v)) => Some(Shape::Box {
            half_extents_m: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
        }),
        urdf_rs::Geometry::Sphere { radius } if ok(*radius) => {
            Some(Shape::Sphere { radius_m: *radius })
        }
        urdf_rs::Geometry::Cylinder { radius, length } if ok(*radius) && ok(*length) => {
            Some(Shape::Cylinder {
                half_length_m: length / 2.0,
                radius_m: *radius,
            })
        }
        urdf_rs::Geometry::Capsule { radius, length } if ok(*radius) && ok(*length) => {
            Some(Shape::Capsule {
                half_length_m: length / 2.0,
                radius_m: *radius,
            })
        }
        _ => None,
    }
}

/// The `<medrob_kinematics model=… …/>` element, if any.
fn read_analytic(doc: &roxmltree::Document) -> Result<Option<AnalyticModel>, String> {
    use crate::kinematics::{arm6::Elbow6, arm7::Lbr7, carm::CArm};
    let Some(node) = doc
        .descendants()
        .find(|n| n.has_tag_name("medrob_kinematics"))
    else {
        return Ok(None);
    };
    let num = |key: &str| -> Result<f64, String> {
        let v = node
            .attribute(key)
            .ok_or_else(|| format!("<medrob_kinematics> needs {key}"))?;
        match v.trim().parse::<f64>() {
            Ok(x) if bounds::within(x, bounds::MAX_LENGTH_M) => Ok(x),
            _ => Err(format!(
                "<medrob_kinematics> {key} = \"{v}\" is not a number within ±{} m",
                bounds::MAX_LENGTH_M
            )),
        }
    };
    let triple = |key: &str| -> Result<[f64; 3], String> {
        let Some(v) = node.attribute(key) else {
            return Ok([0.0; 3]);
        };
        let parts: Vec<f64> = v
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .ok()
            .filter(|p: &Vec<f64>| bounds::all_within(p, bounds::MAX_LENGTH_M))
            .ok_or_else(|| {
                format!("<medrob_kinematics> {key} = \"{v}\" is not three finite numbers")
            })?;
        <[f64; 3]>::try_from(parts)
            .map_err(|_| format!("<medrob_kinematics> {key} = \"{v}\" is not three numbers"))
    };
    let kind = match node.attribute("model") {
        Some("elbow6") => AnalyticKind::Elbow6(Elbow6 {
            a2: num("a2")?,
            d4: num("d4")?,
            d6: num("d6")?,
        }),
        Some("lbr7") => AnalyticKind::Lbr7(Lbr7 {
            d1: num("d1")?,
            d3: num("d3")?,
            d5: num("d5")?,
            d7: num("d7")?,
        }),
        Some("carm") => AnalyticKind::CArm(CArm {
            a4: num("a4")?,
            a5: num("a5")?,
        }),
        Some("stereotaxic") => {
            let radius = num("radius")?;
            if !(radius > 0.0) {
                return Err(format!(
                    "<medrob_kinematics> radius = {radius}: the needle's length must be positive"
                ));
            }
            AnalyticKind::Needle(crate::kinematics::arc::NeedleMechanism {
                frame: crate::kinematics::arc::StereotaxicFrame { radius },
            })
        }
        other => {
            return Err(format!(
                "<medrob_kinematics> model = {other:?}: expected \"elbow6\", \"lbr7\", \"carm\" or \"stereotaxic\""
            ));
        }
    };
    Ok(Some(AnalyticModel {
        kind,
        root_from_dh_base: pose_from_xyz_rpy(triple("base_xyz")?, triple("base_rpy")?),
    }))
}

/// A kinematic-only URDF of a DH chain, by the mapping of spec kinematics.md §2: joint i+1's
/// origin is `K_i = R(z, θ_i) T(0, 0, d_i) T(a_i, 0, 0) R(x, α_i)` (the row without its joint
/// motion), joint 1's origin is the chain's base and a fixed `flange` joint carries
/// `K_n · tool`. Joint limits are wide (±π, ±10 length units).
pub fn urdf_from_dh(name: &str, chain: &crate::kinematics::dh::DhChain) -> String {
    use crate::kinematics::dh::DhJoint;
    use crate::math::rotation::Ypr;
    let origin = |p: &Isometry3<f64>| {
        let t = p.translation.vector;
        let (ypr, _) = Ypr::from_matrix(p.rotation.to_rotation_matrix().matrix(), 1.0, 0.0);
        format!(
            "<origin xyz=\"{:.17} {:.17} {:.17}\" rpy=\"{:.17} {:.17} {:.17}\"/>",
            t.x, t.y, t.z, ypr.alpha_x, ypr.beta_y, ypr.gamma_z
        )
    };
    let mut s =
        format!("<?xml version=\"1.0\"?>\n<robot name=\"{name}\">\n  <link name=\"link_0\"/>\n");
    let mut prev = chain.base;
    for (i, row) in chain.rows.iter().enumerate() {
        let (kind, limit) = match row.joint {
            DhJoint::Revolute => (
                "revolute",
                "<limit lower=\"-3.14159265\" upper=\"3.14159265\" effort=\"1\" velocity=\"1\"/>",
            ),
            DhJoint::Prismatic => (
                "prismatic",
                "<limit lower=\"-10\" upper=\"10\" effort=\"1\" velocity=\"1\"/>",
            ),
            DhJoint::Fixed => ("fixed", ""),
        };
        s.push_str(&format!(
            "  <link name=\"link_{}\"/>\n  <joint name=\"joint_{}\" type=\"{kind}\"><parent link=\"link_{i}\"/><child link=\"link_{}\"/>{}<axis xyz=\"0 0 1\"/>{limit}</joint>\n",
            i + 1,
            i + 1,
            i + 1,
            origin(&prev)
        ));
        // K_i: the row at zero joint value; for a revolute row that keeps θ_offset, for a
        // prismatic row d_offset.
        prev = row.transform(0.0);
    }
    s.push_str(&format!(
        "  <link name=\"flange\"/>\n  <joint name=\"flange_joint\" type=\"fixed\"><parent link=\"link_{}\"/><child link=\"flange\"/>{}</joint>\n</robot>\n",
        chain.rows.len(),
        origin(&(prev * chain.tool))
    ));
    s
}

/// `acceleration` attributes of `<joint><limit>` elements, by joint name.
fn read_accelerations(doc: &roxmltree::Document) -> Result<BTreeMap<String, f64>, String> {
    let mut out = BTreeMap::new();
    for joint in doc.descendants().filter(|n| n.has_tag_name("joint")) {
        let Some(name) = joint.attribute("name") else {
            continue;
        };
        for limit in joint.children().filter(|n| n.has_tag_name("limit")) {
            if let Some(a) = limit.attribute("acceleration") {
                let v: f64 = a.trim().parse().map_err(|_| {
                    format!("joint `{name}`: limit acceleration = \"{a}\" is not a number")
                })?;
                out.insert(name.to_string(), v);
            }
        }
    }
    Ok(out)
}

/// Deepest nesting of elements below `root` (1 for a lone element), without recursion.
fn max_element_depth(root: roxmltree::Node) -> usize {
    let mut stack = vec![(root, 1usize)];
    let mut max = 0;
    while let Some((n, d)) = stack.pop() {
        max = max.max(d);
        stack.extend(n.children().filter(|c| c.is_element()).map(|c| (c, d + 1)));
    }
    max
}

/// Every number of the URDF that medrob uses must be finite and physical (urdf-rs reads
/// `nan` and `inf` as numbers): origins and sizes within ±1 km, masses ≥ 0, limits finite.
fn check_numbers(robot: &urdf_rs::Robot) -> Result<(), String> {
    use bounds::{MAX_JOINT_RATE, MAX_LENGTH_M, all_within, fmt_nums, within};
    let pose = |what: &str, p: &urdf_rs::Pose| -> Result<(), String> {
        if !all_within(&p.xyz.0, MAX_LENGTH_M) {
            return Err(format!(
                "{what} origin xyz = {} must be finite and within ±{MAX_LENGTH_M} m",
                fmt_nums(&p.xyz.0)
            ));
        }
        if !all_within(&p.rpy.0, 1e4) {
            return Err(format!(
                "{what} origin rpy = {} must be finite angles (rad)",
                fmt_nums(&p.rpy.0)
            ));
        }
        Ok(())
    };
    for j in &robot.joints {
        let what = format!("joint `{}`:", j.name);
        pose(&what, &j.origin)?;
        if !all_within(&j.axis.xyz.0, 1e6) {
            return Err(format!(
                "{what} axis = {} must be finite",
                fmt_nums(&j.axis.xyz.0)
            ));
        }
        let l = &j.limit;
        for (key, v, max) in [
            ("lower", l.lower, MAX_LENGTH_M * 10.0),
            ("upper", l.upper, MAX_LENGTH_M * 10.0),
            ("velocity", l.velocity, MAX_JOINT_RATE),
            ("effort", l.effort, f64::MAX),
        ] {
            if !within(v, max) {
                return Err(format!(
                    "{what} limit {key} = {} must be a finite number{}",
                    bounds::fmt_num(v),
                    if max < f64::MAX {
                        format!(" within ±{max}")
                    } else {
                        String::new()
                    }
                ));
            }
        }
    }
    for link in &robot.links {
        let what = format!("link `{}`:", link.name);
        let m = link.inertial.mass.value;
        if !(m >= 0.0 && m <= bounds::MASS_RANGE_KG.1) {
            return Err(format!(
                "{what} inertial mass = {} must be between 0 and {} kg",
                bounds::fmt_num(m),
                bounds::MASS_RANGE_KG.1
            ));
        }
        pose(&format!("{what} inertial"), &link.inertial.origin)?;
        for c in &link.collision {
            pose(&format!("{what} collision"), &c.origin)?;
            let sizes: Vec<f64> = match &c.geometry {
                urdf_rs::Geometry::Box { size } => size.0.to_vec(),
                urdf_rs::Geometry::Sphere { radius } => vec![*radius],
                urdf_rs::Geometry::Capsule { radius, length }
                | urdf_rs::Geometry::Cylinder { radius, length } => vec![*radius, *length],
                urdf_rs::Geometry::Mesh { .. } => vec![],
            };
            if !all_within(&sizes, MAX_LENGTH_M) {
                return Err(format!(
                    "{what} collision size {} must be finite and at most {MAX_LENGTH_M} m",
                    fmt_nums(&sizes)
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix4, Vector4};
    use rand::{RngExt, SeedableRng};

    fn shipped(name: &str) -> RobotDescription {
        let s = crate::assets::robot(name).unwrap();
        RobotDescription::from_source(&Source::Shipped(s)).unwrap()
    }

    fn compare_with_dh(file: &str, rows: &[(f64, f64, f64)], base_z: f64) {
        let desc = shipped(file);
        assert_eq!(desc.dof(), rows.len());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let q: Vec<f64> = desc
                .limits
                .iter()
                .map(|l| rng.random_range(l.lower..l.upper))
                .collect();
            let mut m = Matrix4::new_translation(&Vector3::new(0.0, 0.0, base_z));
            for (i, &(alpha, a, d)) in rows.iter().enumerate() {
                m *= crate::kinematics::dh::dh_matrix(alpha.to_radians(), a, d, q[i]);
            }
            let f = desc.flange_pose(&q).unwrap().to_homogeneous();
            assert_relative_eq!(f, m, epsilon = 1e-12);
            assert_relative_eq!(f * Vector4::w(), m.column(3).into_owned(), epsilon = 1e-12);
        }
    }

    #[test]
    fn lbr7_urdf_matches_table_3_1_dh() {
        compare_with_dh(
            "lbr7.urdf",
            &[
                (-90.0, 0.0, 0.34),
                (90.0, 0.0, 0.0),
                (-90.0, 0.0, 0.4),
                (90.0, 0.0, 0.0),
                (-90.0, 0.0, 0.4),
                (90.0, 0.0, 0.0),
                (0.0, 0.0, 0.111),
            ],
            0.0,
        );
    }

    #[test]
    fn elbow6_urdf_matches_table_c1_dh() {
        compare_with_dh(
            "elbow6.urdf",
            &[
                (-90.0, 0.0, 0.0),
                (0.0, 0.4, 0.0),
                (90.0, 0.0, 0.0),
                (-90.0, 0.0, 0.35),
                (90.0, 0.0, 0.0),
                (0.0, 0.0, 0.1),
            ],
            0.45,
        );
    }

    #[test]
    fn pt_k19_dh_to_urdf_to_fk_equals_dh_fk_on_every_device() {
        use crate::kinematics::{arc::CenterOfArc, arm6::Elbow6, arm7::Lbr7, carm::CArm};
        let mut tooled = Elbow6 {
            a2: 0.4,
            d4: 0.35,
            d6: 0.1,
        }
        .chain();
        tooled.base = pose_from_xyz_rpy([0.1, -0.2, 0.45], [0.1, 0.2, -0.3]);
        tooled.tool = pose_from_xyz_rpy([0.0, 0.02, 0.15], [0.0, 0.3, 0.0]);
        let chains = [
            ("elbow6", tooled),
            ("lbr7", Lbr7::TABLE_3_3_M.chain()),
            ("carm", CArm { a4: 0.2, a5: 0.15 }.chain()),
            ("arc", CenterOfArc { r_arc: 0.16 }.chain()),
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
        for (name, chain) in chains {
            let desc = RobotDescription::from_str(
                &urdf_from_dh(name, &chain),
                Path::new("generated.urdf"),
            )
            .unwrap();
            assert_eq!(desc.dof(), chain.dof());
            for _ in 0..200 {
                let q: Vec<f64> = (0..chain.dof())
                    .map(|_| rng.random_range(-3.0..3.0))
                    .collect();
                let a = desc.flange_pose(&q).unwrap().to_homogeneous();
                let b = chain.fk(&q).unwrap().to_homogeneous();
                assert_relative_eq!(a, b, epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn declared_kinematics_are_checked_against_the_joint_tree() {
        let text = crate::assets::robot("lbr7").unwrap().text;
        let d = RobotDescription::from_str(text, Path::new("lbr7.urdf")).unwrap();
        assert!(matches!(
            d.analytic.map(|a| a.kind),
            Some(AnalyticKind::Lbr7(_))
        ));
        let wrong = text.replace("d5=\"0.400\"", "d5=\"0.410\"");
        let e = RobotDescription::from_str(&wrong, Path::new("lbr7.urdf")).unwrap_err();
        assert!(e.message.contains("does not match the joint tree"), "{e}");
        let bad = text.replace("model=\"lbr7\"", "model=\"kuka\"");
        assert!(
            RobotDescription::from_str(&bad, Path::new("lbr7.urdf"))
                .unwrap_err()
                .message
                .contains("expected")
        );
    }

    #[test]
    fn limits_and_accelerations_are_read() {
        let d = shipped("lbr7");
        assert_relative_eq!(d.limits[1].upper, 120f64.to_radians(), epsilon = 1e-6);
        assert_relative_eq!(d.limits[0].acceleration, 5.0);
        assert_eq!(d.tree.links[d.flange], "flange");
        assert!(d.link_mass_kg.iter().sum::<f64>() > 15.0);
    }

    #[test]
    fn bad_urdfs_are_typed_errors() {
        let f = Path::new("x.urdf");
        let e = RobotDescription::from_str("<robot name='r'><link name='a'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/><limit lower='0' upper='1' velocity='1'/></joint></robot>", f).unwrap_err();
        assert!(e.message.contains("child link `b` does not exist"), "{e}");
        let e = RobotDescription::from_str("<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/><limit lower='1' upper='0' velocity='1'/></joint></robot>", f).unwrap_err();
        assert!(
            e.message.contains("lower = 1 is not below upper = 0"),
            "{e}"
        );
        let e = RobotDescription::from_str("<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/><limit lower='0' upper='1' velocity='1' acceleration='fast'/></joint></robot>", f).unwrap_err();
        assert!(e.message.contains("acceleration = \"fast\""), "{e}");
        assert!(RobotDescription::from_str("<robot", f).is_err());
    }
}
