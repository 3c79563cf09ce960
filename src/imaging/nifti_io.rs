//! NIfTI-1 volumes (`.nii`, `.nii.gz`) through the `nifti` crate, so a researcher can bring
//! a real CT. The voxel-to-world affine follows the NIfTI-1 standard's three methods: the
//! sform when `sform_code > 0`, else the qform (quaternion, offsets, `pixdim` and the qfac
//! sign in `pixdim[0]`), else the spacing alone. Lengths are converted to mm by
//! `xyzt_units` (m, mm, µm; unknown units are taken as mm). The values are scaled by
//! `scl_slope`/`scl_inter` (the crate applies them) and read as f32: CT numbers in HU. The
//! world frame is the file's (scanner RAS); a scene poses the volume in the room.
//!
//! Written files are float32 with both forms set: the sform carries the affine exactly (to
//! f32), the qform its rigid part when the affine is a rotation (or reflection) times the
//! spacing.

use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Quaternion, UnitQuaternion, Vector3};
use nifti::{IntoNdArray, NiftiHeader, NiftiObject, ReaderOptions};

use super::volume::{MAX_VOXELS, Volume};

/// A NIfTI file medrob cannot use, with the file and the field.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {why}")]
pub struct NiftiIoError {
    /// The file.
    pub path: String,
    /// What is wrong (naming the header field where one is).
    pub why: String,
}

fn err(path: &Path, why: impl Into<String>) -> NiftiIoError {
    NiftiIoError {
        path: path.display().to_string(),
        why: why.into(),
    }
}

/// The largest file read (4 GiB, compressed or not).
const MAX_FILE_BYTES: u64 = 4 << 30;

/// Reads a 3-D NIfTI volume (extra dimensions must be 1) as f32 values.
pub fn read_volume(path: &Path) -> Result<Volume<f32>, NiftiIoError> {
    let meta = std::fs::metadata(path).map_err(|e| err(path, e.to_string()))?;
    if !meta.is_file() {
        return Err(err(path, "is not a regular file"));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(err(
            path,
            format!("is {} bytes, more than 4 GiB", meta.len()),
        ));
    }
    let name = path.to_string_lossy();
    if !(name.ends_with(".nii") || name.ends_with(".nii.gz")) {
        return Err(err(path, "is not a .nii or .nii.gz file"));
    }
    // The header first: its dimensions bound what the volume may allocate.
    let header = NiftiHeader::from_file(path).map_err(|e| err(path, format!("header: {e}")))?;
    let dims = dims_of(&header).map_err(|why| err(path, why))?;
    let affine = affine_of(&header).map_err(|why| err(path, why))?;
    let obj = ReaderOptions::new()
        .read_file(path)
        .map_err(|e| err(path, format!("volume: {e}")))?;
    let array = obj
        .into_volume()
        .into_ndarray::<f32>()
        .map_err(|e| err(path, format!("volume: {e}")))?;
    let n = dims[0] * dims[1] * dims[2];
    if array.len() != n {
        return Err(err(
            path,
            format!("holds {} values for dim {:?}", array.len(), dims),
        ));
    }
    // The array is indexed [i, j, k, …] (any further indices 0): i fastest in medrob's
    // order.
    let mut data = vec![0.0f32; n];
    for (idx, v) in array.indexed_iter() {
        let (i, j, k) = (idx[0], idx[1], idx[2]);
        data[i + dims[0] * (j + dims[1] * k)] = *v;
    }
    if let Some(bad) = data.iter().position(|v| !v.is_finite()) {
        let (i, j, k) = (
            bad % dims[0],
            (bad / dims[0]) % dims[1],
            bad / (dims[0] * dims[1]),
        );
        return Err(err(
            path,
            format!("voxel ({i}, {j}, {k}) is {} (not finite)", data[bad]),
        ));
    }
    Volume::from_affine(dims, affine, data).map_err(|e| err(path, e.to_string()))
}

/// Writes `v` as float32 NIfTI-1 (`.nii`, or compressed when the name ends in `.gz`).
pub fn write_volume(path: &Path, v: &Volume<f32>) -> Result<(), NiftiIoError> {
    let [nx, ny, nz] = v.dims();
    let mut array = ndarray::Array3::<f32>::zeros((nx, ny, nz));
    for ((i, j, k), x) in array.indexed_iter_mut() {
        *x = v.data()[i + nx * (j + ny * k)];
    }
    let m = v.world_from_index();
    let spacing = v.spacing_mm();
    let row = |r: usize| {
        [
            m[(r, 0)] as f32,
            m[(r, 1)] as f32,
            m[(r, 2)] as f32,
            m[(r, 3)] as f32,
        ]
    };
    let mut header = NiftiHeader {
        pixdim: [
            1.0,
            spacing.x as f32,
            spacing.y as f32,
            spacing.z as f32,
            1.0,
            1.0,
            1.0,
            1.0,
        ],
        sform_code: 2,
        srow_x: row(0),
        srow_y: row(1),
        srow_z: row(2),
        // NIFTI_UNITS_MM.
        xyzt_units: 2,
        ..NiftiHeader::default()
    };
    // The qform: the rigid part, when the directions are orthonormal.
    let linear = m.fixed_view::<3, 3>(0, 0).into_owned();
    let directions = Matrix3::from_columns(&[
        linear.column(0) / spacing.x,
        linear.column(1) / spacing.y,
        linear.column(2) / spacing.z,
    ]);
    if (directions.transpose() * directions - Matrix3::identity()).amax() < 1e-9 {
        let qfac = directions.determinant().signum();
        let mut r = directions;
        if qfac < 0.0 {
            r.column_mut(2).neg_mut();
        }
        let q = UnitQuaternion::from_matrix(&r);
        // a ≥ 0 by convention: b, c, d carry the rotation.
        let q = if q.w < 0.0 {
            -q.into_inner()
        } else {
            q.into_inner()
        };
        header.qform_code = 2;
        header.pixdim[0] = qfac as f32;
        header.quatern_b = q.i as f32;
        header.quatern_c = q.j as f32;
        header.quatern_d = q.k as f32;
        header.quatern_x = m[(0, 3)] as f32;
        header.quatern_y = m[(1, 3)] as f32;
        header.quatern_z = m[(2, 3)] as f32;
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.is_dir()
    {
        return Err(err(path, "its folder does not exist"));
    }
    nifti::writer::WriterOptions::new(path)
        .reference_header(&header)
        .write_nifti(&array)
        .map_err(|e| err(path, e.to_string()))
}

/// The volume's dimensions: `dim[0]` ≥ 3, `dim[1..=3]` ≥ 1, any further ones 1.
fn dims_of(h: &NiftiHeader) -> Result<[usize; 3], String> {
    let rank = h.dim[0] as usize;
    if !(3..=7).contains(&rank) {
        return Err(format!(
            "dim[0] = {}: a volume has 3 dimensions (up to 7 with the extra ones 1)",
            h.dim[0]
        ));
    }
    for a in 1..=3 {
        if h.dim[a] == 0 {
            return Err(format!("dim[{a}] = 0"));
        }
    }
    if let Some(a) = (4..=rank).find(|&a| h.dim[a] > 1) {
        return Err(format!(
            "dim[{a}] = {}: only one 3-D volume is read (a 4-D series needs one file per frame)",
            h.dim[a]
        ));
    }
    let dims = [h.dim[1] as usize, h.dim[2] as usize, h.dim[3] as usize];
    if dims.iter().product::<usize>() > MAX_VOXELS {
        return Err(format!("dim {dims:?} is more than 2^30 voxels"));
    }
    Ok(dims)
}

/// Metres, millimetres or micrometres to mm (`xyzt_units & 7`).
fn unit_mm(h: &NiftiHeader) -> Result<f64, String> {
    match h.xyzt_units & 7 {
        0 | 2 => Ok(1.0),
        1 => Ok(1000.0),
        3 => Ok(1e-3),
        u => Err(format!(
            "xyzt_units = {}: spatial unit code {u} is not m, mm or µm",
            h.xyzt_units
        )),
    }
}

/// The voxel-to-world affine (mm) by the NIfTI-1 methods.
fn affine_of(h: &NiftiHeader) -> Result<Matrix4<f64>, String> {
    let unit = unit_mm(h)?;
    let finite = |name: &str, v: &[f32]| {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(format!("{name} = {v:?} is not finite"))
        }
    };
    let mut m = Matrix4::identity();
    if h.sform_code > 0 {
        for (r, (name, row)) in [
            ("srow_x", h.srow_x),
            ("srow_y", h.srow_y),
            ("srow_z", h.srow_z),
        ]
        .into_iter()
        .enumerate()
        {
            finite(name, &row)?;
            for c in 0..4 {
                m[(r, c)] = row[c] as f64 * unit;
            }
        }
        return Ok(m);
    }
    let spacing = |a: usize| -> Result<f64, String> {
        let p = h.pixdim[a];
        if p.is_finite() && p > 0.0 {
            Ok(p as f64 * unit)
        } else {
            Err(format!(
                "pixdim[{a}] = {p}: a voxel spacing must be positive"
            ))
        }
    };
    let s = Vector3::new(spacing(1)?, spacing(2)?, spacing(3)?);
    if h.qform_code > 0 {
        let (b, c, d) = (h.quatern_b as f64, h.quatern_c as f64, h.quatern_d as f64);
        finite(
            "quatern_b, c, d, qoffset_x, y, z",
            &[
                h.quatern_b,
                h.quatern_c,
                h.quatern_d,
                h.quatern_x,
                h.quatern_y,
                h.quatern_z,
            ],
        )?;
        let a2 = 1.0 - (b * b + c * c + d * d);
        if a2 < -1e-5 {
            return Err(format!(
                "quatern_b, c, d = ({b}, {c}, {d}): b² + c² + d² = {} exceeds 1",
                1.0 - a2
            ));
        }
        let q = UnitQuaternion::from_quaternion(Quaternion::new(a2.max(0.0).sqrt(), b, c, d));
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let r = q.to_rotation_matrix().into_inner();
        let linear = r * Matrix3::from_diagonal(&Vector3::new(s.x, s.y, qfac * s.z));
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&linear);
        m[(0, 3)] = h.quatern_x as f64 * unit;
        m[(1, 3)] = h.quatern_y as f64 * unit;
        m[(2, 3)] = h.quatern_z as f64 * unit;
        return Ok(m);
    }
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::from_diagonal(&s));
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point3};

    fn dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("medrob_nifti_{tag}_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn sample() -> Volume<f32> {
        let pose = Isometry3::new(
            Vector3::new(-20.0, 15.5, 3.25),
            Vector3::new(0.2, -0.4, 0.7),
        );
        let mut v = Volume::filled([5, 4, 3], Vector3::new(0.8, 1.25, 2.5), pose, 0.0f32).unwrap();
        for (n, x) in v.data_mut().iter_mut().enumerate() {
            *x = n as f32 * 13.5 - 1000.0;
        }
        v
    }

    #[test]
    fn a_volume_written_and_read_back_is_identical_in_nii_and_nii_gz() {
        let d = dir("rt");
        let v = sample();
        for name in ["ct.nii", "ct.nii.gz"] {
            let p = d.join(name);
            write_volume(&p, &v).unwrap();
            let back = read_volume(&p).unwrap();
            assert_eq!(back.dims(), v.dims());
            assert_eq!(back.data(), v.data(), "{name}");
            let diff = (back.world_from_index() - v.world_from_index()).amax();
            assert!(diff < 1e-5, "{name}: affine off by {diff}");
            // A voxel's world position survives the trip.
            let q = Point3::new(4.0, 3.0, 2.0);
            assert!((back.world_of(&q) - v.world_of(&q)).norm() < 1e-4);
        }
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn the_qform_the_units_and_the_spacing_only_forms_are_honoured() {
        let d = dir("forms");
        let v = sample();
        let p = d.join("q.nii");
        write_volume(&p, &v).unwrap();
        let mut h = NiftiHeader::from_file(&p).unwrap();
        // The qform alone (sform off) gives the same affine: the pose is rigid.
        h.sform_code = 0;
        let q = affine_of(&h).unwrap();
        assert!((q - v.world_from_index()).amax() < 1e-4, "{q}");
        // In metres every length is 1000 times longer.
        h.xyzt_units = 1;
        let metres = affine_of(&h).unwrap();
        assert!(
            (metres.fixed_view::<3, 1>(0, 3) - q.fixed_view::<3, 1>(0, 3) * 1000.0).amax() < 1e-6
        );
        // A reflection (qfac = −1) flips the third axis.
        h.xyzt_units = 2;
        h.pixdim[0] = -1.0;
        let flipped = affine_of(&h).unwrap();
        assert!((flipped.fixed_view::<3, 1>(0, 2) + q.fixed_view::<3, 1>(0, 2)).amax() < 1e-6);
        // Neither form: the spacing alone.
        h.qform_code = 0;
        let plain = affine_of(&h).unwrap();
        assert_eq!(plain[(0, 0)], 0.8f32 as f64);
        assert_eq!(plain[(2, 2)], 2.5);
        // Bad fields are named.
        h.pixdim[2] = 0.0;
        assert!(affine_of(&h).unwrap_err().contains("pixdim[2]"));
        h.pixdim[2] = 1.0;
        h.xyzt_units = 5;
        assert!(affine_of(&h).unwrap_err().contains("xyzt_units"));
        h.xyzt_units = 2;
        h.dim[4] = 7;
        h.dim[0] = 4;
        assert!(dims_of(&h).unwrap_err().contains("dim[4]"));
        h.dim[0] = 2;
        assert!(dims_of(&h).unwrap_err().contains("dim[0]"));
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn malformed_files_are_clear_errors() {
        let d = dir("bad");
        let junk = d.join("junk.nii");
        std::fs::write(&junk, b"not a nifti file at all").unwrap();
        let e = read_volume(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.nii") && e.contains("header"), "{e}");
        assert!(read_volume(&d.join("missing.nii")).is_err());
        assert!(
            read_volume(&d)
                .unwrap_err()
                .to_string()
                .contains("regular file")
        );
        let txt = d.join("ct.txt");
        std::fs::write(&txt, b"x").unwrap();
        assert!(read_volume(&txt).unwrap_err().to_string().contains(".nii"));
        // A truncated file: the header promises more voxels than there are.
        let p = d.join("cut.nii");
        write_volume(&p, &sample()).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 40]).unwrap();
        assert!(read_volume(&p).is_err());
        // A header asking for 2^48 voxels is refused before any allocation.
        let mut h = NiftiHeader::from_file(d.join("cut.nii")).unwrap();
        h.dim = [3, 65535, 65535, 65535, 1, 1, 1, 1];
        assert!(dims_of(&h).unwrap_err().contains("2^30"));
        assert!(write_volume(&d.join("no/such/dir.nii"), &sample()).is_err());
        let _ = std::fs::remove_dir_all(d);
    }
}
