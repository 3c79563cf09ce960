//! The robots of the room: a URDF description placed at its base, with its drives and tool
//! offset. Below the families: sensors read a robot's geometry, executors solve its
//! kinematics, the model holds the list.

use std::sync::Arc;

use nalgebra::Isometry3;

use crate::sim::servo::ServoModel;
use crate::sim::urdf::RobotDescription;

/// A robot placed in the room.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Scene id.
    pub id: String,
    /// Kinematics, limits, geometry.
    pub description: Arc<RobotDescription>,
    /// Where its base is.
    pub world_from_base: Isometry3<f64>,
    /// Initial joint values (rad / m).
    pub initial_q: Vec<f64>,
    /// Servo model of its drives.
    pub servo: ServoModel,
    /// `flange_from_tool`.
    pub flange_from_tool: Isometry3<f64>,
    /// A radiopaque instrument on the flange.
    pub instrument: Option<Instrument>,
    /// What its tool does when enabled (a bur), if anything beyond a beam.
    pub effector: Option<Effector>,
    /// The input channel whose pose the hand holds this robot's tool at (a master arm).
    pub guided_by: Option<usize>,
}

/// A solid carried by a robot's flange that x-rays see (a drill guide, a needle holder).
#[derive(Clone, Debug, PartialEq)]
pub struct Instrument {
    /// Its shape, in its frame.
    pub shape: crate::sim::shape::Shape,
    /// `flange_from_instrument`.
    pub flange_from_instrument: Isometry3<f64>,
    /// What it is made of, as x-rays see it.
    pub tissue: crate::imaging::attenuation::Tissue,
}

impl Instrument {
    /// Its solid in the flange's frame (mm).
    pub fn xray_parts(&self) -> Vec<crate::imaging::phantom::Part> {
        let pose = self.flange_from_instrument;
        let pose_mm = crate::math::isometry_mm(&pose);
        vec![crate::imaging::phantom::Part::new(
            self.shape.solid_mm(),
            pose_mm,
            self.tissue,
        )]
    }
}

impl RobotModel {
    /// The geometric Jacobian of the tool point at joints `q` (book Theorem 4.1, any URDF
    /// tree), rows `[v; ω]` in the world frame.
    pub fn world_jacobian(&self, q: &[f64]) -> Result<nalgebra::DMatrix<f64>, String> {
        let tool = nalgebra::Point3::from(self.flange_from_tool.translation.vector);
        let mut j = self
            .description
            .tree
            .point_jacobian(q, self.description.flange, &tool)
            .map_err(|e| e.to_string())?;
        let r = self.world_from_base.rotation.to_rotation_matrix();
        for c in 0..j.ncols() {
            let lin = r * j.fixed_view::<3, 1>(0, c).into_owned();
            let ang = r * j.fixed_view::<3, 1>(3, c).into_owned();
            j.fixed_view_mut::<3, 1>(0, c).copy_from(&lin);
            j.fixed_view_mut::<3, 1>(3, c).copy_from(&ang);
        }
        Ok(j)
    }

    /// The joint torques that hold the arm's links still against gravity at `q` (book §9.2's
    /// gravity compensation; `g` in the world frame): Theorem 9.1 per link at its centre of
    /// mass, from the URDF's masses.
    pub fn gravity_torques(
        &self,
        q: &[f64],
        g: &nalgebra::Vector3<f64>,
    ) -> Result<nalgebra::DVector<f64>, String> {
        let d = &self.description;
        let links: Vec<crate::kinematics::statics::LinkMass> = d
            .link_mass_kg
            .iter()
            .zip(&d.link_com_m)
            .enumerate()
            .map(|(link, (m, c))| crate::kinematics::statics::LinkMass {
                link,
                mass: *m,
                centre: *c,
            })
            .collect();
        let g_root = self.world_from_base.rotation.inverse() * g;
        crate::kinematics::statics::gravity_holding_torques(&d.tree, q, &links, &g_root)
            .map_err(|e| e.to_string())
    }

    /// `world_from_tool` at joint values `q` by the URDF joint tree (ground truth for
    /// metrics and the recorder; the controllers use the closed-form model).
    pub fn world_from_tool(&self, q: &[f64]) -> Option<Isometry3<f64>> {
        Some(self.world_from_base * self.description.flange_pose(q).ok()? * self.flange_from_tool)
    }
}

/// What a device does when its tool is enabled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Effector {
    /// A spherical bur of this radius (m) at the tool point: removes the bone it reaches.
    Bur {
        /// Radius (m).
        radius_m: f64,
    },
    /// A probe (an instrument's tip) of this radius (m): touches tissue, cuts nothing.
    Probe {
        /// Radius (m).
        radius_m: f64,
    },
}

impl Effector {
    /// The radius of the tool's tip sphere (m): what touches and what cuts.
    pub fn radius_m(&self) -> f64 {
        match self {
            Effector::Bur { radius_m } | Effector::Probe { radius_m } => *radius_m,
        }
    }

    /// Whether it cuts bone when on.
    pub fn cuts(&self) -> bool {
        matches!(self, Effector::Bur { .. })
    }
}
