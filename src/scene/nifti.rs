//! A user's CT volume read for the scene (a body's `ct = { nifti }`, a planned region's
//! `label_volume`): the file or a shipped volume, checked and recorded among the assets.

use std::sync::Arc;

use crate::assets::Base;
use crate::scene::Problem;
use crate::scene::check::{AssetLog, Checker};
use crate::scene::keypath::KeyPath;

/// The most voxels a body's CT volume may have (a 512 × 512 × 256 CT).
const MAX_CT_VOXELS: usize = 1 << 26;
/// The largest CT volume file read (bytes).
const MAX_CT_FILE_BYTES: u64 = 512 << 20;

/// A user's CT volume (`ct = { nifti = "…" }`): read, checked (finite, at most
/// [`MAX_CT_VOXELS`]) and recorded among the scene's assets.
pub(super) fn nifti_ct(
    c: &mut Checker,
    at: &KeyPath,
    written: &str,
    base: &Base,
    assets: &mut AssetLog,
) -> Option<crate::room::body::BodyCt> {
    let mut fail = |msg: String| {
        c.problems
            .push(Problem::at(at.clone(), format!("\"{written}\""), msg));
    };
    let shipped = |name: &str| {
        crate::assets::volume(name).ok_or_else(|| {
            format!(
                "no shipped CT volume `{name}` (shipped: {})",
                crate::assets::VOLUMES
                    .iter()
                    .map(|v| v.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
    };
    let read = match (crate::assets::shipped_name(written), base) {
        (Some(name), _) => shipped(name).map(|v| (v.path.to_string(), v.bytes.to_vec(), None)),
        (None, Base::Dir(d)) => {
            let path = d.join(written);
            crate::assets::read_data_file(&path, MAX_CT_FILE_BYTES)
                .map(|bytes| (path.display().to_string(), bytes, Some(path.clone())))
                .map_err(|e| format!("{}: {e}", path.display()))
        }
        (None, Base::Shipped(d)) => {
            let key = d.join(written).to_string_lossy().replace('\\', "/");
            let key = crate::assets::normalize_shipped(&key);
            shipped(&key).map(|v| (v.path.to_string(), v.bytes.to_vec(), None))
        }
    };
    let (shown, bytes, path) = match read {
        Ok(r) => r,
        Err(e) => {
            fail(e);
            return None;
        }
    };
    let volume = match crate::imaging::nifti_io::read_volume_bytes(&shown, &bytes) {
        Ok(v) => v,
        // The error names the file.
        Err(e) => {
            fail(format!("not a readable NIfTI-1 volume: {e}"));
            return None;
        }
    };
    let n = volume.data().len();
    if n > MAX_CT_VOXELS {
        fail(format!(
            "{shown}: {n} voxels, more than the {MAX_CT_VOXELS} medrob images in a run"
        ));
        return None;
    }
    if let Some(k) = volume.data().iter().position(|v| !v.is_finite()) {
        fail(format!(
            "{shown}: voxel {k} is not a finite CT number; a CT in the room must be finite"
        ));
        return None;
    }
    assets.add_bytes(path.as_deref(), &bytes);
    let spacing = volume.spacing_mm();
    let dims = volume.dims();
    Some(crate::room::body::BodyCt {
        phantom: written.to_string(),
        parts: Vec::new(),
        extent_mm: [0, 1, 2].map(|k| dims[k] as f64 * spacing[k]),
        spacing_mm: spacing.min(),
        volume: Some(Arc::new(volume)),
    })
}
