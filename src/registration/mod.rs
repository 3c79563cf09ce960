//! Registration and tracking geometry (spec registration.md §3 and §10): closed-form rigid
//! registration of corresponding point sets (Kabsch/Arun SVD and Horn's quaternion), and
//! the tracker models: line-camera planes, stereo pinhole cameras, midpoint triangulation,
//! the working volume, the facing test and camera-frame noise. nalgebra only; lengths in
//! the caller's unit (the spec's test vectors run in mm).

pub mod accuracy;
pub mod carm_calibration;
pub mod contour;
pub mod deformation;
pub mod drr_registration;
pub mod handeye;
pub mod icp;
pub mod io;
pub mod kdtree;
pub mod landmark;
pub mod magnetic;
pub mod mutual_information;
pub mod nlocalizer;
pub mod pivot;
pub mod point_io;
pub mod rigid;
pub mod tracking;

pub use rigid::{RegistrationError, RigidRegistration, horn, kabsch};
