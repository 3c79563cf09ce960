//! The simulated operating room: a rapier world with robots (links as kinematic bodies posed
//! by forward kinematics), static, kinematic and dynamic bodies, and their contacts.
//! rapier and its f32 types stay inside this module.

pub mod convert;
pub mod servo;
pub mod shape;
pub mod urdf;
mod world;

pub use world::{
    CONTACT_DISTANCE_M, Contact, Entity, Penetration, RayHit, SimParams, SurfacePoint, World,
};
