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
use std::io::Read;

use nifti::NiftiHeader;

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

/// The largest volume read (2^29 voxels: 2 GiB as f32, e.g. 812³ or 512 × 512 × 2048), so
/// that a command holding two volumes and their working copies stays well inside a
/// machine's memory. The values are read straight into the one f32 array kept.
pub const MAX_READ_VOXELS: usize = 1 << 29;

/// The range of a voxel's side (mm): 1 µm to 1 m.
const MIN_SPACING_MM: f64 = 1e-3;
const MAX_SPACING_MM: f64 = 1e3;
/// The farthest a volume's origin may lie from the scanner's (mm).
const MAX_ORIGIN_MM: f64 = 1e6;

/// The NIfTI-1 header's size (bytes): the data of a single `.nii` file starts at or after it.
const HEADER_BYTES: u64 = 348;

/// A NIfTI data type medrob reads: its code, its bits per voxel, and how a voxel's bytes
/// become a number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum DataType {
    U8,
    I8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl DataType {
    /// The type of a header's `datatype` code, with the `bitpix` it must carry; a clear
    /// error for the codes medrob does not read (RGB, complex, 128-bit) and for a `bitpix`
    /// that disagrees (the crate would panic on it).
    fn of(h: &NiftiHeader) -> Result<Self, String> {
        let (t, bits) = match h.datatype {
            2 => (Self::U8, 8),
            256 => (Self::I8, 8),
            4 => (Self::I16, 16),
            512 => (Self::U16, 16),
            8 => (Self::I32, 32),
            768 => (Self::U32, 32),
            1024 => (Self::I64, 64),
            1280 => (Self::U64, 64),
            16 => (Self::F32, 32),
            64 => (Self::F64, 64),
            32 | 1792 | 2048 => {
                return Err(format!(
                    "datatype = {}: complex data is not a CT (give real-valued voxels)",
                    h.datatype
                ));
            }
            128 | 2304 => {
                return Err(format!(
                    "datatype = {}: RGB colour data is not a CT (give one value per voxel)",
                    h.datatype
                ));
            }
            1536 => {
                return Err("datatype = 1536: 128-bit floats are not read".into());
            }
            c => return Err(format!("datatype = {c}: not a NIfTI-1 data type")),
        };
        if h.bitpix != bits {
            return Err(format!(
                "bitpix = {} disagrees with datatype = {} ({bits} bits per voxel)",
                h.bitpix, h.datatype
            ));
        }
        Ok(t)
    }

    fn bytes(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    /// One voxel's value from its bytes in the file's byte order.
    fn value(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big_endian {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Self::U8 => b[0] as f64,
            Self::I8 => b[0] as i8 as f64,
            Self::I16 => num!(i16, 2),
            Self::U16 => num!(u16, 2),
            Self::I32 => num!(i32, 4),
            Self::U32 => num!(u32, 4),
            Self::I64 => num!(i64, 8),
            Self::U64 => num!(u64, 8),
            Self::F32 => num!(f32, 4),
            Self::F64 => num!(f64, 8),
        }
    }
}

/// What the header promises, checked before any voxel is read.
struct Layout {
    dims: [usize; 3],
    affine: Matrix4<f64>,
    data_type: DataType,
    big_endian: bool,
    /// Bytes from the end of the header to the first voxel.
    skip: u64,
    /// `scl_slope`, `scl_inter` (slope 0: unscaled, as the standard says).
    scale: (f64, f64),
}

fn layout(h: &NiftiHeader, file_bytes: Option<u64>) -> Result<Layout, String> {
    let data_type = DataType::of(h)?;
    let dims = dims_of(h)?;
    let affine = affine_of(h)?;
    for (a, axis) in ["i", "j", "k"].iter().enumerate() {
        let step = affine.fixed_view::<3, 1>(0, a).norm();
        if !(MIN_SPACING_MM..=MAX_SPACING_MM).contains(&step) {
            return Err(format!(
                "the voxel spacing along {axis} is {} mm: a voxel must be from 1 µm to 1 m",
                crate::bounds::fmt_num(step)
            ));
        }
    }
    if let Some(t) = (0..3)
        .map(|r| affine[(r, 3)])
        .find(|t| t.abs() > MAX_ORIGIN_MM)
    {
        return Err(format!(
            "the volume's origin is {} mm from the scanner's: more than 1 km",
            crate::bounds::fmt_num(t)
        ));
    }
    let offset = h.vox_offset;
    if !(offset.is_finite() && offset >= 0.0 && offset.fract() == 0.0) {
        return Err(format!(
            "vox_offset = {offset}: the data's offset must be a whole number of bytes"
        ));
    }
    let offset = offset as u64;
    if offset < HEADER_BYTES {
        return Err(format!(
            "vox_offset = {offset}: a single-file NIfTI's data starts after its {HEADER_BYTES}-byte header (352 by the standard)"
        ));
    }
    let n = dims[0] * dims[1] * dims[2];
    let data_bytes = (n as u64).saturating_mul(data_type.bytes() as u64);
    if let Some(len) = file_bytes
        && offset.saturating_add(data_bytes) > len
    {
        return Err(format!(
            "the header promises {data_bytes} bytes of data from vox_offset = {offset}, but the file has {len} bytes"
        ));
    }
    if offset > MAX_FILE_BYTES {
        return Err(format!(
            "vox_offset = {offset}: beyond the largest file read (4 GiB)"
        ));
    }
    let (slope, inter) = (h.scl_slope as f64, h.scl_inter as f64);
    if !(slope.is_finite() && inter.is_finite()) {
        return Err(format!(
            "scl_slope = {slope}, scl_inter = {inter}: the scaling must be finite"
        ));
    }
    Ok(Layout {
        dims,
        affine,
        data_type,
        big_endian: h.endianness == nifti::Endianness::Big,
        skip: offset - HEADER_BYTES,
        scale: if slope == 0.0 {
            (1.0, 0.0)
        } else {
            (slope, inter)
        },
    })
}

/// The dimensions of a NIfTI volume from its header alone (for a command to budget its
/// memory before reading anything).
pub fn read_dims(path: &Path) -> Result<[usize; 3], NiftiIoError> {
    let (header, _) = open(path)?;
    dims_of(&header).map_err(|why| err(path, why))
}

/// Opens a file for reading, with its checks, and reads its header: the reader is left at
/// the end of the header.
fn open(path: &Path) -> Result<(NiftiHeader, Box<dyn Read>), NiftiIoError> {
    let meta = std::fs::metadata(path).map_err(|e| err(path, crate::files::io_text(&e)))?;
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
    let gz = name.ends_with(".nii.gz");
    if !(name.ends_with(".nii") || gz) {
        return Err(err(path, "is not a .nii or .nii.gz file"));
    }
    let file = std::fs::File::open(path).map_err(|e| err(path, crate::files::io_text(&e)))?;
    let file = std::io::BufReader::new(file);
    let mut reader: Box<dyn Read> = if gz {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let header =
        NiftiHeader::from_reader(&mut reader).map_err(|e| err(path, format!("header: {e}")))?;
    Ok((header, reader))
}

/// Reads a 3-D NIfTI volume (extra dimensions must be 1) as f32 values. The header is
/// checked in full first (data type, bits, offset, dimensions, the voxel budget
/// [`MAX_READ_VOXELS`]); then the voxels are read in blocks straight into the volume.
pub fn read_volume(path: &Path) -> Result<Volume<f32>, NiftiIoError> {
    let gz = path.to_string_lossy().ends_with(".gz");
    let (header, reader) = open(path)?;
    let file_bytes = if gz {
        None
    } else {
        std::fs::metadata(path).ok().map(|m| m.len())
    };
    read_body(&header, reader, file_bytes).map_err(|why| err(path, why))
}

/// Reads a volume from the bytes of a `.nii` or `.nii.gz` file (a shipped phantom).
pub fn read_volume_bytes(name: &str, bytes: &[u8]) -> Result<Volume<f32>, NiftiIoError> {
    let named = Path::new(name);
    let mut reader: Box<dyn Read + '_> = if name.ends_with(".gz") {
        Box::new(flate2::read::GzDecoder::new(bytes))
    } else {
        Box::new(bytes)
    };
    let header =
        NiftiHeader::from_reader(&mut reader).map_err(|e| err(named, format!("header: {e}")))?;
    let len = (!name.ends_with(".gz")).then_some(bytes.len() as u64);
    read_body(&header, reader, len).map_err(|why| err(named, why))
}

fn read_body(
    header: &NiftiHeader,
    mut reader: impl Read,
    file_bytes: Option<u64>,
) -> Result<Volume<f32>, String> {
    let l = layout(header, file_bytes)?;
    let n = l.dims[0] * l.dims[1] * l.dims[2];
    if n > MAX_READ_VOXELS {
        return Err(format!(
            "dim {:?} is {n} voxels: {} as f32, more than the {} a volume may take (2^29 voxels)",
            l.dims,
            crate::bounds::fmt_bytes(4.0 * n as f64),
            crate::bounds::fmt_bytes(4.0 * MAX_READ_VOXELS as f64)
        ));
    }
    let skipped = std::io::copy(&mut (&mut reader).take(l.skip), &mut std::io::sink())
        .map_err(|e| format!("volume: {}", crate::files::io_text(&e)))?;
    if skipped < l.skip {
        return Err(format!(
            "vox_offset = {}: the file ends before its data starts",
            l.skip + HEADER_BYTES
        ));
    }
    let size = l.data_type.bytes();
    let mut data: Vec<f32> = Vec::new();
    data.try_reserve_exact(n).map_err(|_| {
        format!(
            "cannot allocate {} for the volume",
            crate::bounds::fmt_bytes(4.0 * n as f64)
        )
    })?;
    // Blocks of whole voxels.
    let mut block = vec![0u8; size * 65536];
    let (slope, inter) = l.scale;
    while data.len() < n {
        let want = (n - data.len()).min(65536) * size;
        let got = read_full(&mut reader, &mut block[..want])
            .map_err(|e| format!("volume: {}", crate::files::io_text(&e)))?;
        for v in block[..got - got % size].chunks_exact(size) {
            let x = (l.data_type.value(v, l.big_endian) * slope + inter) as f32;
            if !x.is_finite() {
                let at = data.len();
                let (i, j, k) = (
                    at % l.dims[0],
                    (at / l.dims[0]) % l.dims[1],
                    at / (l.dims[0] * l.dims[1]),
                );
                return Err(format!("voxel ({i}, {j}, {k}) is {x} (not finite)"));
            }
            data.push(x);
        }
        if got < want {
            return Err(format!(
                "holds {} values for dim {:?} ({n} voxels): the file is cut short",
                data.len(),
                l.dims
            ));
        }
    }
    Volume::from_affine(l.dims, l.affine, data).map_err(|e| e.to_string())
}

/// Reads until `buf` is full or the input ends; the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// The suffix of a NIfTI file name (`.nii`, `.nii.gz`), None for any other name.
pub fn nifti_suffix(path: &Path) -> Option<&'static str> {
    let name = path.file_name()?.to_string_lossy();
    if name.ends_with(".nii.gz") && name.len() > ".nii.gz".len() {
        Some(".nii.gz")
    } else if name.ends_with(".nii") && name.len() > ".nii".len() {
        Some(".nii")
    } else {
        None
    }
}

/// Writes `v` as float32 NIfTI-1 (`.nii`, or compressed for `.nii.gz`; any other name is
/// refused, since the writer would pick a name of its own). The file is written beside the
/// target and renamed onto it when complete.
pub fn write_volume(path: &Path, v: &Volume<f32>) -> Result<(), NiftiIoError> {
    use ndarray::ShapeBuilder as _;
    let Some(suffix) = nifti_suffix(path) else {
        return Err(err(path, "a NIfTI file's name ends in .nii or .nii.gz"));
    };
    let [nx, ny, nz] = v.dims();
    // medrob's order (i fastest) is NIfTI's: the values are written as they lie.
    let array = ndarray::ArrayView3::from_shape((nx, ny, nz).f(), v.data())
        .map_err(|e| err(path, e.to_string()))?;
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
    if crate::files::is_char_device(path) {
        return Err(err(
            path,
            "is a device: a NIfTI file is written to a regular file",
        ));
    }
    let pending = crate::files::PendingFile::new(path, suffix);
    nifti::writer::WriterOptions::new(pending.path())
        .reference_header(&header)
        .write_nifti(&array)
        .map_err(|e| match e {
            // The crate shows its I/O errors as Rust debug text.
            nifti::NiftiError::Io(io) => err(
                path,
                format!("cannot write: {}", crate::files::io_text(&io)),
            ),
            e => err(path, e.to_string()),
        })?;
    pending.commit().map_err(|e| err(path, e))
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
