//! Point sets from files, for registration on a researcher's own data: CSV (2-D or 3-D
//! points, optional normals and landmark names) and PLY (ASCII or binary, vertices with
//! optional normals, faces for vertex normals). Parsers of bytes only: the caller reads the
//! file (with its size guard) and names it in the error. Every count in a file is checked
//! against the bytes that remain before anything is allocated, so a hostile header cannot
//! exhaust memory.

use nalgebra::{Point3, Vector3};

/// The most points a set may hold.
pub const MAX_POINTS: usize = 20_000_000;
/// The largest coordinate accepted (the file's unit, normally mm).
pub const MAX_COORDINATE: f64 = 1e9;

/// A point set as read: 2-D sets have z = 0 and `dim = 2`.
#[derive(Clone, Debug, PartialEq)]
pub struct PointSet {
    /// The points.
    pub points: Vec<Point3<f64>>,
    /// 2 or 3.
    pub dim: usize,
    /// Unit normals per point, where the file gave them (CSV nx ny nz, PLY nx ny nz, or
    /// the area-weighted normals of the PLY's faces). A zero vector marks a point whose
    /// normal is unknown (a vertex on no face).
    pub normals: Option<Vec<Vector3<f64>>>,
    /// Landmark names per point (a CSV name column), unique.
    pub labels: Option<Vec<String>>,
}

/// What is wrong with a point file, and where: `line` is 1-based (CSV and PLY headers and
/// ASCII bodies), or `None` for binary data and whole-file problems.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}{what}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
pub struct PointFileError {
    /// 1-based line, where there is one.
    pub line: Option<usize>,
    /// What is wrong.
    pub what: String,
}

fn at(line: usize, what: impl Into<String>) -> PointFileError {
    PointFileError {
        line: Some(line),
        what: what.into(),
    }
}

fn whole(what: impl Into<String>) -> PointFileError {
    PointFileError {
        line: None,
        what: what.into(),
    }
}

/// Reads a point file: PLY when the bytes start with the `ply` magic line, CSV otherwise.
pub fn parse(bytes: &[u8]) -> Result<PointSet, PointFileError> {
    if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
        return parse_ply(bytes);
    }
    let text = std::str::from_utf8(bytes).map_err(|e| {
        whole(format!(
            "neither a PLY file (no `ply` first line) nor UTF-8 CSV text (invalid byte at offset {})",
            e.valid_up_to()
        ))
    })?;
    parse_csv(text)
}

fn check_coordinate(v: f64) -> Result<f64, String> {
    if v.is_finite() && v.abs() <= MAX_COORDINATE {
        Ok(v)
    } else {
        Err(format!(
            "coordinate {v:e} is not a finite number within ±{MAX_COORDINATE:e}"
        ))
    }
}

fn fields(line: &str) -> Vec<&str> {
    if line.contains(',') {
        line.split(',').map(str::trim).collect()
    } else if line.contains(';') {
        line.split(';').map(str::trim).collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// Which column holds what.
#[derive(Clone, Copy, Debug, Default)]
struct Columns {
    label: Option<usize>,
    x: usize,
    y: usize,
    z: Option<usize>,
    normal: Option<[usize; 3]>,
    count: usize,
}

impl Columns {
    fn from_header(names: &[&str], line: usize) -> Result<Columns, PointFileError> {
        let find = |want: &[&str]| {
            names
                .iter()
                .position(|n| want.contains(&n.to_ascii_lowercase().as_str()))
        };
        // Pixel coordinates (an image's dots) may be named u and v.
        let x = find(&["x", "x_mm", "x_m", "u", "u_px"]);
        let y = find(&["y", "y_mm", "y_m", "v", "v_px"]);
        let (Some(x), Some(y)) = (x, y) else {
            return Err(at(
                line,
                format!(
                    "the header `{}` has no x and y columns (names: x, y, z, nx, ny, nz, name; u, v for pixels)",
                    names.join(",")
                ),
            ));
        };
        let z = find(&["z", "z_mm", "z_m"]);
        let normal = match (find(&["nx"]), find(&["ny"]), find(&["nz"])) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            (None, None, None) => None,
            _ => {
                return Err(at(
                    line,
                    "the header names some of nx, ny, nz but not all three",
                ));
            }
        };
        if normal.is_some() && z.is_none() {
            return Err(at(line, "normals nx, ny, nz need a z column"));
        }
        Ok(Columns {
            label: find(&["name", "label", "id", "landmark"]),
            x,
            y,
            z,
            normal,
            count: names.len(),
        })
    }

    fn from_numbers(row: &[&str], line: usize) -> Result<Columns, PointFileError> {
        let label = row.first().is_some_and(|f| f.parse::<f64>().is_err());
        let o = usize::from(label);
        let numeric = row.len() - o;
        let (z, normal) = match numeric {
            2 => (None, None),
            3 => (Some(o + 2), None),
            6 => (Some(o + 2), Some([o + 3, o + 4, o + 5])),
            n => {
                return Err(at(
                    line,
                    format!(
                        "{n} numeric columns: a point row is x,y or x,y,z or x,y,z,nx,ny,nz (optionally after a name)"
                    ),
                ));
            }
        };
        Ok(Columns {
            label: label.then_some(0),
            x: o,
            y: o + 1,
            z,
            normal,
            count: row.len(),
        })
    }
}

/// CSV points: one point per row, `x,y[,z[,nx,ny,nz]]`, optionally after a name column,
/// or any columns named by a header row (`name,x,y,z,nx,ny,nz`). Separators are commas,
/// semicolons or white space; `#` starts a comment line.
pub fn parse_csv(text: &str) -> Result<PointSet, PointFileError> {
    let mut columns: Option<Columns> = None;
    let mut points = Vec::new();
    let mut normals = Vec::new();
    let mut labels = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let row = fields(trimmed);
        let cols = match columns {
            Some(c) => c,
            None => {
                // A header names columns; a first row with a non-numeric field after the
                // first is one.
                let c = if row.iter().skip(1).any(|f| f.parse::<f64>().is_err()) {
                    columns = Some(Columns::from_header(&row, line)?);
                    continue;
                } else {
                    Columns::from_numbers(&row, line)?
                };
                columns = Some(c);
                c
            }
        };
        if row.len() != cols.count {
            return Err(at(
                line,
                format!(
                    "{} fields where the file's rows have {}",
                    row.len(),
                    cols.count
                ),
            ));
        }
        if points.len() >= MAX_POINTS {
            return Err(at(line, format!("more than {MAX_POINTS} points")));
        }
        let num = |i: usize| -> Result<f64, PointFileError> {
            let f = row[i];
            let v: f64 = f
                .parse()
                .map_err(|_| at(line, format!("column {}: `{f}` is not a number", i + 1)))?;
            check_coordinate(v).map_err(|w| at(line, format!("column {}: {w}", i + 1)))
        };
        let z = match cols.z {
            Some(i) => num(i)?,
            None => 0.0,
        };
        points.push(Point3::new(num(cols.x)?, num(cols.y)?, z));
        if let Some([a, b, c]) = cols.normal {
            let n = Vector3::new(num(a)?, num(b)?, num(c)?);
            let len = n.norm();
            if !(len > 1e-12) {
                return Err(at(line, "the normal is zero"));
            }
            normals.push(n / len);
        }
        if let Some(i) = cols.label {
            let name = row[i].trim_matches('"').to_string();
            if name.is_empty() {
                return Err(at(line, "the name is empty"));
            }
            if !seen.insert(name.clone()) {
                return Err(at(line, format!("the name `{name}` is used twice")));
            }
            labels.push(name);
        }
    }
    let Some(cols) = columns else {
        return Err(whole("no points (the file is empty or only comments)"));
    };
    if points.is_empty() {
        return Err(whole("a header but no points"));
    }
    Ok(PointSet {
        points,
        dim: if cols.z.is_some() { 3 } else { 2 },
        normals: cols.normal.map(|_| normals),
        labels: cols.label.map(|_| labels),
    })
}

/// Writes a 3-D set as CSV with a header (`x,y,z`), full precision.
pub fn write_csv(points: &[Point3<f64>]) -> String {
    let mut s = String::from("x,y,z\n");
    for p in points {
        s.push_str(&format!("{},{},{}\n", p.x, p.y, p.z));
    }
    s
}

/// Writes a 3-D set as ASCII PLY, with normals if given (one per point).
pub fn write_ply(points: &[Point3<f64>], normals: Option<&[Vector3<f64>]>) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment medrob point set\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\n",
        points.len()
    );
    if normals.is_some() {
        s.push_str("property double nx\nproperty double ny\nproperty double nz\n");
    }
    s.push_str("end_header\n");
    for (i, p) in points.iter().enumerate() {
        s.push_str(&format!("{} {} {}", p.x, p.y, p.z));
        if let Some(n) = normals {
            s.push_str(&format!(" {} {} {}", n[i].x, n[i].y, n[i].z));
        }
        s.push('\n');
    }
    s
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar(Scalar, String),
    List(Scalar, Scalar, String),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

/// A cursor over the PLY body: ASCII tokens (with their line) or binary scalars.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
    format: Format,
}

impl Body<'_> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn where_(&self) -> Option<usize> {
        (self.format == Format::Ascii).then_some(self.line)
    }

    fn fail(&self, what: impl Into<String>) -> PointFileError {
        PointFileError {
            line: self.where_(),
            what: what.into(),
        }
    }

    fn token(&mut self) -> Result<&str, PointFileError> {
        while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
            if self.bytes[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(self.fail("the file ends before all elements are read"));
        }
        std::str::from_utf8(&self.bytes[start..self.pos])
            .map_err(|_| self.fail("a value is not ASCII text"))
    }

    fn scalar(&mut self, ty: Scalar) -> Result<f64, PointFileError> {
        if self.format == Format::Ascii {
            let t = self.token()?.to_string();
            let v: f64 = t
                .parse()
                .map_err(|_| self.fail(format!("`{t}` is not a number")))?;
            return Ok(v);
        }
        let n = ty.size();
        if self.remaining() < n {
            return Err(self.fail("the binary data ends before all elements are read"));
        }
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(&self.bytes[self.pos..self.pos + n]);
        self.pos += n;
        if self.format == Format::Big {
            b[..n].reverse();
        }
        Ok(match ty {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

fn parse_header(bytes: &[u8]) -> Result<(Format, Vec<Element>, usize, usize), PointFileError> {
    let mut pos = 0;
    let mut line = 0;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(end) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(whole("the PLY header has no `end_header` line"));
        };
        line += 1;
        let text = std::str::from_utf8(&bytes[pos..pos + end])
            .map_err(|_| at(line, "the PLY header is not ASCII text"))?
            .trim();
        pos += end + 1;
        let words: Vec<&str> = text.split_whitespace().collect();
        match words.as_slice() {
            ["ply"] if line == 1 => {}
            ["end_header"] => break,
            ["comment", ..] | ["obj_info", ..] | [] => {}
            ["format", f, "1.0"] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Little,
                    "binary_big_endian" => Format::Big,
                    other => return Err(at(line, format!("unknown PLY format `{other}`"))),
                });
            }
            ["element", name, count] => {
                let count: usize = count
                    .parse()
                    .map_err(|_| at(line, format!("element count `{count}` is not a count")))?;
                elements.push(Element {
                    name: (*name).to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", ct, it, name] => {
                let (Some(c), Some(i)) = (Scalar::parse(ct), Scalar::parse(it)) else {
                    return Err(at(line, format!("unknown list types `{ct} {it}`")));
                };
                if matches!(c, Scalar::F32 | Scalar::F64) {
                    return Err(at(line, "a list's count type must be an integer"));
                }
                let Some(e) = elements.last_mut() else {
                    return Err(at(line, "a property before any element"));
                };
                e.properties.push(Property::List(c, i, (*name).to_string()));
            }
            ["property", ty, name] => {
                let Some(t) = Scalar::parse(ty) else {
                    return Err(at(line, format!("unknown property type `{ty}`")));
                };
                let Some(e) = elements.last_mut() else {
                    return Err(at(line, "a property before any element"));
                };
                e.properties.push(Property::Scalar(t, (*name).to_string()));
            }
            _ => return Err(at(line, format!("`{text}` is not a PLY header line"))),
        }
    }
    let Some(format) = format else {
        return Err(whole("the PLY header has no `format` line"));
    };
    Ok((format, elements, pos, line))
}

/// PLY points: the `vertex` element's x, y, z (any scalar type) and nx, ny, nz if present;
/// without vertex normals, the area-weighted normals of the `face` element's polygons.
pub fn parse_ply(bytes: &[u8]) -> Result<PointSet, PointFileError> {
    let (format, elements, body_start, header_lines) = parse_header(bytes)?;
    let mut body = Body {
        bytes,
        pos: body_start,
        line: header_lines + 1,
        format,
    };
    let mut points: Vec<Point3<f64>> = Vec::new();
    let mut normals: Vec<Vector3<f64>> = Vec::new();
    let mut has_normals = false;
    let mut faces: Vec<[usize; 3]> = Vec::new();
    let mut saw_vertex = false;
    for e in &elements {
        // Each element takes at least one byte (binary) or one token: a count beyond the
        // body cannot be real, and is refused before anything is reserved.
        let min_bytes = match format {
            Format::Ascii => 2,
            _ => e
                .properties
                .iter()
                .map(|p| match p {
                    Property::Scalar(t, _) => t.size(),
                    Property::List(c, _, _) => c.size(),
                })
                .sum::<usize>()
                .max(1),
        };
        if e.count > body.remaining() / min_bytes + 1 {
            return Err(whole(format!(
                "element `{}` claims {} entries, more than the file's {} bytes of data can hold",
                e.name,
                e.count,
                body.remaining()
            )));
        }
        let is_vertex = e.name == "vertex";
        let is_face = e.name == "face";
        let find = |want: &str| {
            e.properties
                .iter()
                .position(|p| matches!(p, Property::Scalar(_, n) if n == want))
        };
        let (xi, yi, zi) = (find("x"), find("y"), find("z"));
        let ni = (find("nx"), find("ny"), find("nz"));
        if is_vertex {
            saw_vertex = true;
            if xi.is_none() || yi.is_none() || zi.is_none() {
                return Err(whole("the vertex element has no x, y and z properties"));
            }
            if e.count > MAX_POINTS {
                return Err(whole(format!("more than {MAX_POINTS} vertices")));
            }
            has_normals = matches!(ni, (Some(_), Some(_), Some(_)));
            points.reserve(e.count);
        }
        let mut values = vec![0.0; e.properties.len()];
        for _ in 0..e.count {
            let mut polygon: Vec<usize> = Vec::new();
            for (k, p) in e.properties.iter().enumerate() {
                match p {
                    Property::Scalar(t, _) => values[k] = body.scalar(*t)?,
                    Property::List(c, it, name) => {
                        let n = body.scalar(*c)?;
                        if !(n >= 0.0 && n.fract() == 0.0) {
                            return Err(body.fail(format!("list length {n} is not a count")));
                        }
                        let n = n as usize;
                        let each = if format == Format::Ascii {
                            2
                        } else {
                            it.size()
                        };
                        if n > body.remaining() / each + 1 {
                            return Err(body.fail(format!(
                                "a list of {n} entries is longer than the rest of the file"
                            )));
                        }
                        let keep = is_face && (name == "vertex_indices" || name == "vertex_index");
                        for _ in 0..n {
                            let v = body.scalar(*it)?;
                            if keep {
                                if !(v >= 0.0 && v.fract() == 0.0 && (v as usize) < points.len()) {
                                    return Err(body.fail(format!(
                                        "face index {v} is not one of the {} vertices",
                                        points.len()
                                    )));
                                }
                                polygon.push(v as usize);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                let get = |i: Option<usize>| i.map(|i| values[i]).unwrap_or(0.0);
                let mut coords = [get(xi), get(yi), get(zi)];
                for c in &mut coords {
                    *c = check_coordinate(*c)
                        .map_err(|w| body.fail(format!("vertex {}: {w}", points.len())))?;
                }
                points.push(Point3::from(coords));
                if has_normals {
                    let n = Vector3::new(get(ni.0), get(ni.1), get(ni.2));
                    let len = n.norm();
                    normals.push(if len.is_finite() && len > 1e-12 {
                        n / len
                    } else {
                        Vector3::zeros()
                    });
                }
            }
            // A polygon is fanned into triangles.
            for k in 1..polygon.len().saturating_sub(1) {
                faces.push([polygon[0], polygon[k], polygon[k + 1]]);
            }
        }
    }
    if !saw_vertex || points.is_empty() {
        return Err(whole("the PLY file has no vertices"));
    }
    if !has_normals && !faces.is_empty() {
        normals = vec![Vector3::zeros(); points.len()];
        for f in &faces {
            let (a, b, c) = (points[f[0]], points[f[1]], points[f[2]]);
            // The cross product's length is twice the area: an area-weighted sum.
            let n = (b - a).cross(&(c - a));
            for &v in f {
                normals[v] += n;
            }
        }
        for n in &mut normals {
            let len = n.norm();
            *n = if len > 1e-300 {
                *n / len
            } else {
                Vector3::zeros()
            };
        }
        has_normals = true;
    }
    Ok(PointSet {
        points,
        dim: 3,
        normals: has_normals.then_some(normals),
        labels: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_headers_names_and_normals() {
        let s = parse_csv(
            "# digitised\n1,2,3\n4, 5, 6\n\n7 8 9\n"
                .replace(" 8 9", ",8,9")
                .as_str(),
        )
        .unwrap();
        assert_eq!(s.points.len(), 3);
        assert_eq!(s.dim, 3);
        assert_eq!(s.points[1], Point3::new(4.0, 5.0, 6.0));
        let s = parse_csv("name;x;y;z\nnasion;0;90;0\ntragus_l;-75;0;0\n").unwrap();
        assert_eq!(
            s.labels.as_deref(),
            Some(&["nasion".to_string(), "tragus_l".to_string()][..])
        );
        let s = parse_csv("0 0\n10 0\n").unwrap();
        assert_eq!(s.dim, 2);
        let s = parse_csv("1,2,3,0,0,2\n").unwrap();
        assert_eq!(s.normals.unwrap()[0], Vector3::new(0.0, 0.0, 1.0));
        let s = parse_csv("a 1 2 3\nb 4 5 6\n").unwrap();
        assert_eq!(s.labels.unwrap()[1], "b");
    }

    #[test]
    fn bad_csv_names_the_line() {
        for (text, line, words) in [
            ("1,2,3\n1,2\n", Some(2), "2 fields"),
            ("1,2,3\n1,x,3\n", Some(2), "not a number"),
            ("1,2,nan\n", Some(1), "finite"),
            ("1,2,1e300\n", Some(1), "finite"),
            ("1,2,3,4\n", Some(1), "4 numeric columns"),
            ("# nothing\n", None, "no points"),
            ("a,b,c\n1,2,3\n", Some(1), "no x and y"),
            ("p,1,2,3\np,4,5,6\n", Some(2), "used twice"),
            ("1,2,3,0,0,0\n", Some(1), "normal is zero"),
        ] {
            let e = parse_csv(text).unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
            assert!(e.to_string().contains(words), "{text:?}: {e}");
        }
    }

    fn binary_ply(big: bool) -> Vec<u8> {
        let mut b = format!(
            "ply\nformat {} 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n",
            if big { "binary_big_endian" } else { "binary_little_endian" }
        )
        .into_bytes();
        let f = |v: f32| {
            if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        };
        let i = |v: i32| {
            if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            }
        };
        for p in [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ] {
            for c in p {
                b.extend_from_slice(&f(c));
            }
        }
        for face in [[0, 1, 2], [0, 2, 3]] {
            b.push(3);
            for v in face {
                b.extend_from_slice(&i(v));
            }
        }
        b
    }

    #[test]
    fn ply_ascii_and_binary_with_face_normals() {
        for big in [false, true] {
            let s = parse(&binary_ply(big)).unwrap();
            assert_eq!(s.points.len(), 4);
            assert_eq!(s.points[2], Point3::new(1.0, 1.0, 0.0));
            for n in s.normals.unwrap() {
                assert!((n - Vector3::z()).norm() < 1e-12);
            }
        }
        let pts = vec![Point3::new(1.5, -2.0, 3.25), Point3::new(0.0, 1e-3, 7.0)];
        let ns = vec![Vector3::x(), Vector3::y()];
        let s = parse(write_ply(&pts, Some(&ns)).as_bytes()).unwrap();
        assert_eq!(s.points, pts);
        assert_eq!(s.normals.unwrap(), ns);
        assert_eq!(parse(write_csv(&pts).as_bytes()).unwrap().points, pts);
    }

    #[test]
    fn hostile_ply_files_are_refused_without_allocating() {
        let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(parse(huge.as_bytes()).unwrap_err().what.contains("claims"));
        let mut b = binary_ply(false);
        let n = b.len();
        b[n - 13] = 255; // the second face's list length
        assert!(parse(&b).is_err());
        let mut b = binary_ply(false);
        let n = b.len();
        b[n - 4..].copy_from_slice(&99i32.to_le_bytes());
        assert!(parse(&b).unwrap_err().what.contains("face index 99"));
        for text in [
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
            "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 inf\n",
            "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
            "ply\nformat ascii 1.0\nelement vertex 1\n",
            "ply\nformat foo 1.0\nend_header\n",
            "ply\nelement vertex 0\nend_header\n",
        ] {
            assert!(parse(text.as_bytes()).is_err(), "{text}");
        }
        assert!(parse(&[0xff, 0xfe, 0x00]).is_err());
    }
}
