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
    /// Mass of each link (kg), from `<inertial>`.
    pub link_mass_kg: Vec<f64>,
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

/// Acceleration limit assumed when `<limit>` has no `acceleration` attribute: full speed in
/// 0.2 s, i.e. `5 × velocity` per second [A].
pub const DEFAULT_ACCELERATION_PER_VELOCITY: f64 = 5.0;

impl RobotDescription {
    /// Reads and checks a URDF file.
    pub fn from_file(path: &Path) -> Result<Self, UrdfError> {
        let err = |message: String| UrdfError {
            file: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
        Self::from_str(&text, path)
    }

    /// Parses URDF text; `file` is used in messages and as the description's origin.
    pub fn from_str(text: &str, file: &Path) -> Result<Self, UrdfError> {
        let err = |message: String| UrdfError {
            file: file.to_path_buf(),
            message,
        };
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| err(format!("not a valid URDF: {e}")))?;
        let accelerations = read_accelerations(text).map_err(&err)?;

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
                if !(velocity > 0.0 && velocity.is_finite()) {
                    return Err(err(format!(
                        "joint `{}`: limit velocity = {velocity} must be a positive number",
                        j.name
                    )));
                }
                let acceleration = match accelerations.get(j.name.as_str()) {
                    Some(&a) if a > 0.0 && a.is_finite() => a,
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
        let mut link_mass_kg = Vec::with_capacity(robot.links.len());
        for link in &robot.links {
            let mut shapes = Vec::new();
            for c in &link.collision {
                let bad = |what: &str, v: f64| {
                    err(format!(
                        "link `{}`: collision {what} = {v} must be positive",
                        link.name
                    ))
                };
                let shape = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => {
                        for v in size.0 {
                            if !(v > 0.0) {
                                return Err(bad("box size", v));
                            }
                        }
                        Shape::Box {
                            half_extents_m: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
                        }
                    }
                    urdf_rs::Geometry::Sphere { radius } => {
                        if !(*radius > 0.0) {
                            return Err(bad("sphere radius", *radius));
                        }
                        Shape::Sphere { radius_m: *radius }
                    }
                    urdf_rs::Geometry::Capsule { radius, length }
                    | urdf_rs::Geometry::Cylinder { radius, length } => {
                        if !(*radius > 0.0) {
                            return Err(bad("radius", *radius));
                        }
                        if !(*length >= 0.0) {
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
            link_shapes.push(shapes);
            link_mass_kg.push(link.inertial.mass.value);
        }

        let named_flange = ["flange", "tool0"]
            .iter()
            .find_map(|n| link_index.get(n).copied());
        let flange = named_flange.unwrap_or_else(|| {
            (0..robot.links.len())
                .filter(|&l| children[l].is_empty())
                .max_by_key(|&l| depth[l])
                .unwrap_or(root)
        });

        let dof = joint_names.len();
        Ok(Self {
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
            link_mass_kg,
        })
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

/// `acceleration` attributes of `<joint><limit>` elements, by joint name.
fn read_accelerations(text: &str) -> Result<BTreeMap<String, f64>, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("not valid XML: {e}"))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix4, Vector4};
    use rand::{RngExt, SeedableRng};

    fn asset(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/robots")
            .join(name)
    }

    /// Standard DH row matrix of the book (eq. 2.29/2.31).
    fn dh(alpha: f64, a: f64, d: f64, theta: f64) -> Matrix4<f64> {
        let (ca, sa, ct, st) = (alpha.cos(), alpha.sin(), theta.cos(), theta.sin());
        Matrix4::new(
            ct,
            -ca * st,
            sa * st,
            a * ct,
            st,
            ca * ct,
            -sa * ct,
            a * st,
            0.0,
            sa,
            ca,
            d,
            0.0,
            0.0,
            0.0,
            1.0,
        )
    }

    fn compare_with_dh(file: &str, rows: &[(f64, f64, f64)], base_z: f64) {
        let desc = RobotDescription::from_file(&asset(file)).unwrap();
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
                m *= dh(alpha.to_radians(), a, d, q[i]);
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
    fn limits_and_accelerations_are_read() {
        let d = RobotDescription::from_file(&asset("lbr7.urdf")).unwrap();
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
