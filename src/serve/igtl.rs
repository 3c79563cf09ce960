//! OpenIGTLink messages (protocol versions 2 and 3): the 58-byte header, the CRC-64 of the
//! body, the version-3 extended header and metadata, and the contents medrob sends and
//! reads: TRANSFORM, POINT, STRING, IMAGE and STATUS. Everything is big-endian. Decoding
//! takes any bytes a peer may send and never panics: a message is refused with the reason
//! (a wrong CRC, a truncated content, a body larger than allowed).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion};

/// The bytes of a header's device name (longer names are cut).
pub const NAME_BYTES: usize = 20;

/// The header's size (bytes).
pub const HEADER_BYTES: usize = 58;
/// The version-3 extended header's size (bytes).
const EXTENDED_HEADER_BYTES: usize = 12;

/// CRC-64 as OpenIGTLink computes it (ECMA-182 polynomial, MSB first, zero start).
pub fn crc64(bytes: &[u8]) -> u64 {
    const CRC: crc::Crc<u64> = crc::Crc::<u64>::new(&crc::CRC_64_ECMA_182);
    CRC.checksum(bytes)
}

/// A message header as read from the wire.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// 1: protocol version 1 and 2 (no extended header); 2: version 3.
    pub version: u16,
    /// The message type (`TRANSFORM`, …), trailing NULs removed.
    pub kind: String,
    /// The device name (`StylusToTracker`), trailing NULs removed.
    pub device: String,
    /// Seconds (OpenIGTLink's 32.32 fixed point).
    pub timestamp_s: f64,
    /// The body's size (bytes).
    pub body_bytes: u64,
    /// The CRC-64 of the body.
    pub crc: u64,
}

/// A field of fixed width, NUL-padded; longer text is cut at a character boundary.
fn fixed(text: &str, width: usize) -> Vec<u8> {
    let mut end = text.len().min(width);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let mut v = text.as_bytes()[..end].to_vec();
    v.resize(width, 0);
    v
}

/// A fixed-width field as text (up to its first NUL; invalid UTF-8 replaced).
fn text_of(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

fn timestamp(t_s: f64) -> u64 {
    let t = if t_s.is_finite() && t_s > 0.0 {
        t_s
    } else {
        0.0
    };
    let secs = t.floor().min(u32::MAX as f64);
    let frac = ((t - secs) * 4_294_967_296.0).floor().min(u32::MAX as f64);
    ((secs as u64) << 32) | frac as u64
}

impl Header {
    /// Parses the 58 header bytes.
    pub fn parse(b: &[u8; HEADER_BYTES]) -> Header {
        let u64_at = |i: usize| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&b[i..i + 8]);
            u64::from_be_bytes(x)
        };
        let ts = u64_at(34);
        Header {
            version: u16::from_be_bytes([b[0], b[1]]),
            kind: text_of(&b[2..14]),
            device: text_of(&b[14..34]),
            timestamp_s: (ts >> 32) as f64 + (ts & 0xffff_ffff) as f64 / 4_294_967_296.0,
            body_bytes: u64_at(42),
            crc: u64_at(50),
        }
    }
}

/// A whole message: header and body, for a header `version` (1 or 2), with the content
/// and, for version 2, the metadata (key, value) pairs.
pub fn encode(
    version: u16,
    kind: &str,
    device: &str,
    t_s: f64,
    content: &[u8],
    metadata: &[(&str, &str)],
) -> Vec<u8> {
    let mut body = Vec::with_capacity(content.len() + 64);
    if version >= 2 {
        let mut meta_header = Vec::new();
        let mut meta_body = Vec::new();
        meta_header.extend_from_slice(&(metadata.len() as u16).to_be_bytes());
        for (k, v) in metadata {
            meta_header.extend_from_slice(&(k.len() as u16).to_be_bytes());
            meta_header.extend_from_slice(&3u16.to_be_bytes()); // US-ASCII (MIBenum 3)
            meta_header.extend_from_slice(&(v.len() as u32).to_be_bytes());
            meta_body.extend_from_slice(k.as_bytes());
            meta_body.extend_from_slice(v.as_bytes());
        }
        body.extend_from_slice(&(EXTENDED_HEADER_BYTES as u16).to_be_bytes());
        body.extend_from_slice(&(meta_header.len() as u16).to_be_bytes());
        body.extend_from_slice(&(meta_body.len() as u32).to_be_bytes());
        body.extend_from_slice(&0u32.to_be_bytes()); // message id
        body.extend_from_slice(content);
        body.extend_from_slice(&meta_header);
        body.extend_from_slice(&meta_body);
    } else {
        body.extend_from_slice(content);
    }
    let mut out = Vec::with_capacity(HEADER_BYTES + body.len());
    out.extend_from_slice(&version.to_be_bytes());
    out.extend_from_slice(&fixed(kind, 12));
    out.extend_from_slice(&fixed(device, NAME_BYTES));
    out.extend_from_slice(&timestamp(t_s).to_be_bytes());
    out.extend_from_slice(&(body.len() as u64).to_be_bytes());
    out.extend_from_slice(&crc64(&body).to_be_bytes());
    out.extend_from_slice(&body);
    out
}

/// A message's metadata: (key, value) pairs.
pub type Metadata = Vec<(String, String)>;

/// The content of a body (the version-3 extended header and metadata taken off), and its
/// metadata.
pub fn content_of(header: &Header, body: &[u8]) -> Result<(Vec<u8>, Metadata), String> {
    if header.version < 2 {
        return Ok((body.to_vec(), Vec::new()));
    }
    if body.len() < EXTENDED_HEADER_BYTES {
        return Err(format!(
            "a version-3 body of {} bytes has no room for its 12-byte extended header",
            body.len()
        ));
    }
    let ext = u16::from_be_bytes([body[0], body[1]]) as usize;
    let meta_header = u16::from_be_bytes([body[2], body[3]]) as usize;
    let meta = u32::from_be_bytes([body[4], body[5], body[6], body[7]]) as usize;
    let tail = meta_header.saturating_add(meta);
    if ext < EXTENDED_HEADER_BYTES || ext.saturating_add(tail) > body.len() {
        return Err(format!(
            "the extended header ({ext} bytes) and metadata ({tail} bytes) do not fit a body of {} bytes",
            body.len()
        ));
    }
    let content = body[ext..body.len() - tail].to_vec();
    let mh = &body[body.len() - tail..body.len() - meta];
    let mb = &body[body.len() - meta..];
    let mut pairs = Vec::new();
    if mh.len() >= 2 {
        let n = u16::from_be_bytes([mh[0], mh[1]]) as usize;
        let mut at = 0usize;
        for k in 0..n {
            let e = 2 + 8 * k;
            if e + 8 > mh.len() {
                return Err("the metadata header is shorter than its count".into());
            }
            let ks = u16::from_be_bytes([mh[e], mh[e + 1]]) as usize;
            let vs = u32::from_be_bytes([mh[e + 4], mh[e + 5], mh[e + 6], mh[e + 7]]) as usize;
            let end = at.saturating_add(ks).saturating_add(vs);
            if end > mb.len() {
                return Err("the metadata is shorter than its header says".into());
            }
            pairs.push((
                String::from_utf8_lossy(&mb[at..at + ks]).into_owned(),
                String::from_utf8_lossy(&mb[at + ks..end]).into_owned(),
            ));
            at = end;
        }
    }
    Ok((content, pairs))
}

/// TRANSFORM content: the 3×3 rotation by columns, then the translation (mm), float32.
pub fn transform_content(pose_m: &Isometry3<f64>) -> Vec<u8> {
    let r = pose_m.rotation.to_rotation_matrix();
    let m = r.matrix();
    let t = pose_m.translation.vector * 1e3;
    let mut out = Vec::with_capacity(48);
    for c in 0..3 {
        for row in 0..3 {
            out.extend_from_slice(&(m[(row, c)] as f32).to_be_bytes());
        }
    }
    for k in 0..3 {
        out.extend_from_slice(&(t[k] as f32).to_be_bytes());
    }
    out
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

/// A TRANSFORM content as a pose (m): the rotation made orthonormal (float32 columns
/// are not exactly so). Refused: a wrong size, a non-finite number, a matrix that is not a
/// rotation within 1e-3.
pub fn transform_pose(content: &[u8]) -> Result<Isometry3<f64>, String> {
    if content.len() != 48 {
        return Err(format!(
            "a TRANSFORM content has 48 bytes, not {}",
            content.len()
        ));
    }
    let v: Vec<f64> = (0..12).map(|k| f64::from(f32_at(content, 4 * k))).collect();
    if v.iter().any(|x| !x.is_finite()) {
        return Err("a TRANSFORM with a non-finite number".into());
    }
    let m = Matrix3::new(v[0], v[3], v[6], v[1], v[4], v[7], v[2], v[5], v[8]);
    let off = (m.transpose() * m - Matrix3::identity()).abs().max();
    if off > 1e-3 || m.determinant() < 0.0 {
        return Err(format!(
            "the TRANSFORM's 3×3 part is not a rotation (|RᵀR − I| = {off:.2e})"
        ));
    }
    let r = Rotation3::from_matrix(&m);
    let t = Translation3::new(v[9], v[10], v[11]);
    if t.vector.abs().max() > 1e7 {
        return Err("a TRANSFORM translation beyond 10 km".into());
    }
    Ok(Isometry3::from_parts(
        Translation3::from(t.vector * 1e-3),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

/// POINT content: the points' names and positions (m), 136 bytes each.
pub fn point_positions(content: &[u8]) -> Result<Vec<(String, Point3<f64>)>, String> {
    if content.is_empty() || !content.len().is_multiple_of(136) {
        return Err(format!(
            "a POINT content is a multiple of 136 bytes, not {}",
            content.len()
        ));
    }
    content
        .chunks(136)
        .map(|p| {
            let xyz = [f32_at(p, 100), f32_at(p, 104), f32_at(p, 108)];
            if xyz.iter().any(|x| !x.is_finite() || x.abs() > 1e7) {
                return Err("a POINT with a non-finite or huge coordinate".to_string());
            }
            Ok((
                text_of(&p[..64]),
                Point3::new(f64::from(xyz[0]), f64::from(xyz[1]), f64::from(xyz[2])) * 1e-3,
            ))
        })
        .collect()
}

/// STRING content (UTF-8, MIBenum 106).
pub fn string_content(text: &str) -> Vec<u8> {
    let b = &text.as_bytes()[..text.len().min(u16::MAX as usize)];
    let mut out = Vec::with_capacity(4 + b.len());
    out.extend_from_slice(&106u16.to_be_bytes());
    out.extend_from_slice(&(b.len() as u16).to_be_bytes());
    out.extend_from_slice(b);
    out
}

/// A STRING content's text.
pub fn string_text(content: &[u8]) -> Result<String, String> {
    if content.len() < 4 {
        return Err("a STRING content shorter than its 4-byte header".into());
    }
    let n = u16::from_be_bytes([content[2], content[3]]) as usize;
    if content.len() < 4 + n {
        return Err(format!(
            "a STRING announcing {n} bytes carries {}",
            content.len() - 4
        ));
    }
    Ok(String::from_utf8_lossy(&content[4..4 + n]).into_owned())
}

/// STATUS content: a code (1 OK, 2 unknown error, …, 13 disabled), a subcode, an error name
/// and a message.
pub fn status_content(code: u16, name: &str, message: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(30 + message.len() + 1);
    out.extend_from_slice(&code.to_be_bytes());
    out.extend_from_slice(&0i64.to_be_bytes());
    out.extend_from_slice(&fixed(name, 20));
    out.extend_from_slice(message.as_bytes());
    out.push(0);
    out
}

/// IMAGE content of a 2-D float32 image (one slice): its size in pixels, and the
/// `world_from_ijk` matrix (m) as OpenIGTLink writes it: the scaled column and row axes,
/// the normal, and the image centre, in mm (RAS).
pub fn image_content(
    width: usize,
    height: usize,
    pixels: &[f32],
    columns_mm: [f64; 3],
    rows_mm: [f64; 3],
    normal: [f64; 3],
    centre_mm: [f64; 3],
) -> Vec<u8> {
    let mut out = Vec::with_capacity(72 + 4 * pixels.len());
    out.extend_from_slice(&1u16.to_be_bytes()); // image header version
    out.push(1); // components
    out.push(10); // float32
    out.push(1); // big-endian
    out.push(1); // RAS
    for n in [width, height, 1] {
        out.extend_from_slice(&(n.min(u16::MAX as usize) as u16).to_be_bytes());
    }
    for v in [columns_mm, rows_mm, normal, centre_mm] {
        for x in v {
            out.extend_from_slice(&(x as f32).to_be_bytes());
        }
    }
    for _ in 0..3 {
        out.extend_from_slice(&0u16.to_be_bytes());
    }
    for n in [width, height, 1] {
        out.extend_from_slice(&(n.min(u16::MAX as usize) as u16).to_be_bytes());
    }
    for p in pixels {
        out.extend_from_slice(&p.to_be_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc64_is_ecma_182_as_openigtlink_computes_it() {
        // The standard check value of CRC-64/ECMA-182 ("123456789").
        assert_eq!(crc64(b"123456789"), 0x6c40_df5f_0b49_7347);
        assert_eq!(crc64(b""), 0);
    }

    #[test]
    fn a_transform_round_trips_through_the_wire_in_both_versions() {
        let pose = Isometry3::new(
            nalgebra::Vector3::new(0.1, -0.2, 0.3),
            nalgebra::Vector3::new(0.3, -0.5, 1.1),
        );
        for version in [1u16, 2] {
            let msg = encode(
                version,
                "TRANSFORM",
                "StylusToTracker",
                12.25,
                &transform_content(&pose),
                &[("TransformStatus", "OK")],
            );
            let mut h = [0u8; HEADER_BYTES];
            h.copy_from_slice(&msg[..HEADER_BYTES]);
            let header = Header::parse(&h);
            assert_eq!(header.kind, "TRANSFORM");
            assert_eq!(header.device, "StylusToTracker");
            assert_eq!(header.timestamp_s, 12.25);
            let body = &msg[HEADER_BYTES..];
            assert_eq!(header.body_bytes as usize, body.len());
            assert_eq!(header.crc, crc64(body));
            let (content, meta) = content_of(&header, body).unwrap();
            let back = transform_pose(&content).unwrap();
            assert!((back.translation.vector - pose.translation.vector).norm() < 1e-7);
            assert!(back.rotation.angle_to(&pose.rotation) < 1e-6);
            if version == 2 {
                assert_eq!(meta, [("TransformStatus".into(), "OK".into())]);
            }
        }
    }

    #[test]
    fn hostile_contents_are_refused_with_a_reason() {
        assert!(transform_pose(&[0u8; 47]).is_err());
        let mut skew = transform_content(&Isometry3::identity());
        skew[0..4].copy_from_slice(&2.0f32.to_be_bytes());
        assert!(
            transform_pose(&skew)
                .unwrap_err()
                .contains("not a rotation")
        );
        let mut nan = transform_content(&Isometry3::identity());
        nan[36..40].copy_from_slice(&f32::NAN.to_be_bytes());
        assert!(transform_pose(&nan).is_err());
        assert!(point_positions(&[0u8; 135]).is_err());
        assert!(string_text(&[0, 106, 0, 9, b'a']).is_err());
        let h = Header {
            version: 2,
            kind: "STRING".into(),
            device: "x".into(),
            timestamp_s: 0.0,
            body_bytes: 14,
            crc: 0,
        };
        let mut body = vec![0u8, 12, 0xff, 0xff, 0, 0, 0, 9, 0, 0, 0, 0, 0, 0];
        assert!(content_of(&h, &body).is_err());
        body[2] = 0;
        body[3] = 0;
        assert!(
            content_of(&h, &body).is_err(),
            "metadata of 9 bytes in a 2-byte tail"
        );
        assert_eq!(string_text(&string_content("start")).unwrap(), "start");
    }
}
