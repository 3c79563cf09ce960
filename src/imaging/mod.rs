//! Imaging (book ch. 5 §5.1, App. A "X-ray imaging and CT"; spec registration.md §2):
//! voxel volumes in Hounsfield units with their pose, the HU → attenuation map, Siddon ray
//! casting with Beer–Lambert, DRRs and the C-arm's projection, procedural CT phantoms with
//! label volumes, and NIfTI / PNG files. An algorithm module: nalgebra, with rayon for the
//! DRR rows and the `nifti` and `png` crates for files; never the simulation.

pub mod analytic;
pub mod attenuation;
pub mod drr;
pub mod exposure;
pub mod image;
pub mod nifti_io;
pub mod phantom;
pub mod removal;
pub mod siddon;
pub mod surface;
pub mod volume;
