//! PCD v0.7 (Point Cloud Library) reader and a small writer.
//!
//! Reading: header keywords `VERSION FIELDS SIZE TYPE COUNT WIDTH HEIGHT VIEWPOINT POINTS DATA`
//! (COUNT, VIEWPOINT and POINTS are optional as in older files), `DATA ascii`, `binary` and
//! `binary_compressed` (LZF, field-major). Fields `x y z` are required; `rgb` or `rgba` (PCL's
//! packed colour: the `0x00RRGGBB` integer stored in a 4-byte field, usually typed `F`, so its
//! float value is mostly a denormal; ascii files may print it as a float or as an integer) and
//! `label` are used when present; any other field is skipped by its size and count. Organized
//! clouds (HEIGHT > 1) keep their invalid (NaN) points in place.
//!
//! The result is a [`PointCloud`]: `colors` always has one entry per point (black when the file
//! has no colour; [`PcdFile::header`] says which fields were present), `labels` is `Some` when
//! the file has a `label` field.
//!
//! Every malformed input gives a [`PcdError`] naming the file, and the header line or field
//! where it went wrong; nothing here panics on bad input.

use crate::formats::lzf::{self, LzfError};
use crate::geometry::pointcloud::PointCloud;
use std::path::Path;

/// Errors reading or writing a PCD file. `file` is the path, or `<memory>` for [`parse`].
#[derive(Debug, thiserror::Error)]
pub enum PcdError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: header line {line}: {msg}")]
    Header {
        file: String,
        line: usize,
        msg: String,
    },
    #[error("{file}: no '{field}' field (fields: {fields})")]
    MissingField {
        file: String,
        field: String,
        fields: String,
    },
    #[error("{file}: field '{field}': {msg}")]
    BadField {
        file: String,
        field: String,
        msg: String,
    },
    #[error("{file}: data truncated: {msg}")]
    Truncated { file: String, msg: String },
    #[error("{file}: binary_compressed data: {source}")]
    Lzf {
        file: String,
        #[source]
        source: LzfError,
    },
    #[error("{file}: line {line}, field '{field}': {msg}")]
    Ascii {
        file: String,
        line: usize,
        field: String,
        msg: String,
    },
}

/// How the point data is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataKind {
    Ascii,
    Binary,
    BinaryCompressed,
}

impl DataKind {
    pub fn as_str(self) -> &'static str {
        match self {
            DataKind::Ascii => "ascii",
            DataKind::Binary => "binary",
            DataKind::BinaryCompressed => "binary_compressed",
        }
    }
}

/// One field of the header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PcdField {
    pub name: String,
    /// Bytes per element: 1, 2, 4 or 8.
    pub size: usize,
    /// `I` (signed), `U` (unsigned) or `F` (float).
    pub kind: char,
    /// Elements per point.
    pub count: usize,
}

impl PcdField {
    fn bytes(&self) -> usize {
        self.size * self.count
    }
}

/// The parsed header.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdHeader {
    pub version: String,
    pub fields: Vec<PcdField>,
    pub width: u32,
    pub height: u32,
    /// tx ty tz qw qx qy qz.
    pub viewpoint: [f64; 7],
    pub points: usize,
    pub data: DataKind,
}

impl PcdHeader {
    /// The field called `name`, if any.
    pub fn field(&self, name: &str) -> Option<&PcdField> {
        self.fields.iter().find(|f| f.name == name)
    }
    /// Whether the file carries colour (`rgb` or `rgba`).
    pub fn has_color(&self) -> bool {
        self.field("rgb").is_some() || self.field("rgba").is_some()
    }
    /// Whether the file carries a `label` field.
    pub fn has_label(&self) -> bool {
        self.field("label").is_some()
    }
    fn point_bytes(&self) -> usize {
        self.fields.iter().map(PcdField::bytes).sum()
    }
    fn field_names(&self) -> String {
        self.fields
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// A parsed file: its header and its points.
#[derive(Debug, Clone)]
pub struct PcdFile {
    pub header: PcdHeader,
    pub cloud: PointCloud,
}

/// Read a PCD file into a point cloud.
pub fn read(path: impl AsRef<Path>) -> Result<PointCloud, PcdError> {
    Ok(read_file(path)?.cloud)
}

/// Read a PCD file, keeping its header.
pub fn read_file(path: impl AsRef<Path>) -> Result<PcdFile, PcdError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| PcdError::Io {
        file: name.clone(),
        source,
    })?;
    parse_named(&bytes, &name)
}

/// Parse PCD bytes into a point cloud.
pub fn parse(bytes: &[u8]) -> Result<PointCloud, PcdError> {
    Ok(parse_named(bytes, "<memory>")?.cloud)
}

/// Parse PCD bytes; `name` is used in error messages.
pub fn parse_named(bytes: &[u8], name: &str) -> Result<PcdFile, PcdError> {
    let (header, data_start, data_line) = parse_header(bytes, name)?;
    let cloud = match header.data {
        DataKind::Ascii => decode_ascii(&header, &bytes[data_start..], data_line, name)?,
        DataKind::Binary => decode_binary(&header, &bytes[data_start..], name)?,
        DataKind::BinaryCompressed => decode_compressed(&header, &bytes[data_start..], name)?,
    };
    Ok(PcdFile { header, cloud })
}

/// Parse only the header. Returns it, the byte offset where the data starts and the (1-based)
/// line number of the `DATA` line.
pub fn parse_header(bytes: &[u8], name: &str) -> Result<(PcdHeader, usize, usize), PcdError> {
    let herr = |line: usize, msg: String| PcdError::Header {
        file: name.to_string(),
        line,
        msg,
    };
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut version = String::from("0.7");
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<char>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let mut width: Option<u32> = None;
    let mut height: Option<u32> = None;
    let mut viewpoint = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut points: Option<usize> = None;
    loop {
        if pos >= bytes.len() {
            return Err(herr(
                line_no.max(1),
                "end of file before the DATA line".into(),
            ));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| pos + e)
            .unwrap_or(bytes.len());
        line_no += 1;
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        let line = std::str::from_utf8(raw)
            .map_err(|_| herr(line_no, "header line is not text".into()))?
            .trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut toks = line.split_whitespace();
        let key = toks.next().unwrap_or_default();
        let rest: Vec<&str> = toks.collect();
        let one = |what: &str| -> Result<&str, PcdError> {
            match rest.as_slice() {
                [v] => Ok(v),
                _ => Err(herr(
                    line_no,
                    format!("{what} needs exactly one value, got '{}'", rest.join(" ")),
                )),
            }
        };
        let uint = |what: &str, v: &str| -> Result<usize, PcdError> {
            v.parse::<usize>().map_err(|_| {
                herr(
                    line_no,
                    format!("{what}: '{v}' is not a non-negative integer"),
                )
            })
        };
        match key.to_ascii_uppercase().as_str() {
            "VERSION" => version = one("VERSION")?.to_string(),
            "FIELDS" | "COLUMNS" => {
                if rest.is_empty() {
                    return Err(herr(line_no, "FIELDS lists no fields".into()));
                }
                names = Some(rest.iter().map(|s| s.to_string()).collect());
            }
            "SIZE" => {
                let v = rest
                    .iter()
                    .map(|s| {
                        let n = uint("SIZE", s)?;
                        if matches!(n, 1 | 2 | 4 | 8) {
                            Ok(n)
                        } else {
                            Err(herr(line_no, format!("SIZE {n} is not 1, 2, 4 or 8")))
                        }
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                sizes = Some(v);
            }
            "TYPE" => {
                let v = rest
                    .iter()
                    .map(|s| match *s {
                        "I" | "U" | "F" => Ok(s.chars().next().unwrap_or('F')),
                        _ => Err(herr(line_no, format!("TYPE '{s}' is not I, U or F"))),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                types = Some(v);
            }
            "COUNT" => {
                let v = rest
                    .iter()
                    .map(|s| {
                        let n = uint("COUNT", s)?;
                        if n == 0 || n > 1 << 20 {
                            Err(herr(line_no, format!("COUNT {n} out of range")))
                        } else {
                            Ok(n)
                        }
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                counts = Some(v);
            }
            "WIDTH" => {
                let v = one("WIDTH")?;
                width = Some(
                    uint("WIDTH", v)?
                        .try_into()
                        .map_err(|_| herr(line_no, format!("WIDTH {v} too large")))?,
                );
            }
            "HEIGHT" => {
                let v = one("HEIGHT")?;
                height = Some(
                    uint("HEIGHT", v)?
                        .try_into()
                        .map_err(|_| herr(line_no, format!("HEIGHT {v} too large")))?,
                );
            }
            "VIEWPOINT" => {
                if rest.len() != 7 {
                    return Err(herr(line_no, "VIEWPOINT needs 7 numbers".into()));
                }
                for (k, s) in rest.iter().enumerate() {
                    viewpoint[k] = s
                        .parse::<f64>()
                        .map_err(|_| herr(line_no, format!("VIEWPOINT: '{s}' is not a number")))?;
                }
            }
            "POINTS" => points = Some(uint("POINTS", one("POINTS")?)?),
            "DATA" => {
                let kind = match one("DATA")?.to_ascii_lowercase().as_str() {
                    "ascii" => DataKind::Ascii,
                    "binary" => DataKind::Binary,
                    "binary_compressed" => DataKind::BinaryCompressed,
                    other => {
                        return Err(herr(line_no, format!("unknown DATA kind '{other}'")));
                    }
                };
                let names = names.ok_or_else(|| herr(line_no, "no FIELDS line".into()))?;
                let n = names.len();
                let sizes = sizes.ok_or_else(|| herr(line_no, "no SIZE line".into()))?;
                let types = types.ok_or_else(|| herr(line_no, "no TYPE line".into()))?;
                let counts = counts.unwrap_or_else(|| vec![1; n]);
                if sizes.len() != n || types.len() != n || counts.len() != n {
                    return Err(herr(
                        line_no,
                        format!(
                            "{n} FIELDS but {} SIZE, {} TYPE and {} COUNT entries",
                            sizes.len(),
                            types.len(),
                            counts.len()
                        ),
                    ));
                }
                let fields: Vec<PcdField> = (0..n)
                    .map(|i| PcdField {
                        name: names[i].clone(),
                        size: sizes[i],
                        kind: types[i],
                        count: counts[i],
                    })
                    .collect();
                for f in &fields {
                    if f.kind == 'F' && !matches!(f.size, 4 | 8) {
                        return Err(herr(
                            line_no,
                            format!("field '{}': float of size {}", f.name, f.size),
                        ));
                    }
                }
                let width = width.ok_or_else(|| herr(line_no, "no WIDTH line".into()))?;
                let height = height.unwrap_or(1);
                let wh = width as usize * height as usize;
                let points = points.unwrap_or(wh);
                if points != wh {
                    return Err(herr(
                        line_no,
                        format!("POINTS {points} != WIDTH {width} x HEIGHT {height}"),
                    ));
                }
                let header = PcdHeader {
                    version,
                    fields,
                    width,
                    height,
                    viewpoint,
                    points,
                    data: kind,
                };
                return Ok((header, pos, line_no));
            }
            other => return Err(herr(line_no, format!("unknown header keyword '{other}'"))),
        }
    }
}

/// Which role a field plays when building the cloud.
#[derive(Clone, Copy, PartialEq)]
enum Role {
    X,
    Y,
    Z,
    Rgb,
    Label,
    Skip,
}

struct Layout {
    roles: Vec<Role>,
    has_label: bool,
}

fn layout(h: &PcdHeader, name: &str) -> Result<Layout, PcdError> {
    let mut roles = Vec::with_capacity(h.fields.len());
    let mut seen = [false; 5];
    for f in &h.fields {
        let role = match f.name.as_str() {
            "x" => Role::X,
            "y" => Role::Y,
            "z" => Role::Z,
            "rgb" | "rgba" => Role::Rgb,
            "label" => Role::Label,
            _ => Role::Skip,
        };
        let idx = match role {
            Role::X => Some(0),
            Role::Y => Some(1),
            Role::Z => Some(2),
            Role::Rgb => Some(3),
            Role::Label => Some(4),
            Role::Skip => None,
        };
        let role = match idx {
            // A second rgb/rgba/x... field is skipped; the first one wins.
            Some(i) if seen[i] => Role::Skip,
            Some(i) => {
                seen[i] = true;
                if f.count != 1 {
                    return Err(PcdError::BadField {
                        file: name.into(),
                        field: f.name.clone(),
                        msg: format!("COUNT {} (expected 1)", f.count),
                    });
                }
                if role == Role::Rgb && f.size != 4 {
                    return Err(PcdError::BadField {
                        file: name.into(),
                        field: f.name.clone(),
                        msg: format!("packed colour of SIZE {} (expected 4)", f.size),
                    });
                }
                role
            }
            None => Role::Skip,
        };
        roles.push(role);
    }
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        if !seen[i] {
            return Err(PcdError::MissingField {
                file: name.into(),
                field: axis.to_string(),
                fields: h.field_names(),
            });
        }
    }
    Ok(Layout {
        roles,
        has_label: seen[4],
    })
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a[..b.len()].copy_from_slice(b);
    u64::from_le_bytes(a)
}

/// A numeric element of `f` stored little-endian in `b` (exactly `f.size` bytes).
fn num(f: &PcdField, b: &[u8]) -> f64 {
    let bits = le_u64(b);
    match (f.kind, f.size) {
        ('F', 4) => f32::from_bits(bits as u32) as f64,
        ('F', _) => f64::from_bits(bits),
        ('U', _) => bits as f64,
        (_, 1) => bits as u8 as i8 as f64,
        (_, 2) => bits as u16 as i16 as f64,
        (_, 4) => bits as u32 as i32 as f64,
        _ => bits as i64 as f64,
    }
}

fn label_of(f: &PcdField, b: &[u8]) -> u32 {
    match f.kind {
        'F' => num(f, b) as u32,
        _ => le_u64(b) as u32,
    }
}

fn unpack_rgb(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

struct Builder {
    cloud: PointCloud,
}

impl Builder {
    fn new(h: &PcdHeader, lay: &Layout) -> Builder {
        let n = h.points;
        Builder {
            cloud: PointCloud {
                points: vec![[f32::NAN; 3]; n],
                colors: vec![[0; 3]; n],
                labels: lay.has_label.then(|| vec![0; n]),
                width: h.width,
                height: h.height,
            },
        }
    }
    #[inline]
    fn set(&mut self, role: Role, f: &PcdField, i: usize, b: &[u8]) {
        match role {
            Role::X => self.cloud.points[i][0] = num(f, b) as f32,
            Role::Y => self.cloud.points[i][1] = num(f, b) as f32,
            Role::Z => self.cloud.points[i][2] = num(f, b) as f32,
            Role::Rgb => self.cloud.colors[i] = unpack_rgb(le_u64(b) as u32),
            Role::Label => {
                if let Some(l) = self.cloud.labels.as_mut() {
                    l[i] = label_of(f, b);
                }
            }
            Role::Skip => {}
        }
    }
}

fn decode_binary(h: &PcdHeader, data: &[u8], name: &str) -> Result<PointCloud, PcdError> {
    let lay = layout(h, name)?;
    let pb = h.point_bytes();
    let need = pb
        .checked_mul(h.points)
        .ok_or_else(|| PcdError::Truncated {
            file: name.into(),
            msg: "POINTS x point size overflows".into(),
        })?;
    if data.len() < need {
        return Err(PcdError::Truncated {
            file: name.into(),
            msg: format!(
                "{} points of {pb} bytes need {need} bytes of binary data, the file has {}",
                h.points,
                data.len()
            ),
        });
    }
    let mut b = Builder::new(h, &lay);
    for i in 0..h.points {
        let rec = &data[i * pb..(i + 1) * pb];
        let mut off = 0;
        for (f, &role) in h.fields.iter().zip(&lay.roles) {
            if role != Role::Skip {
                b.set(role, f, i, &rec[off..off + f.size]);
            }
            off += f.bytes();
        }
    }
    Ok(b.cloud)
}

fn decode_compressed(h: &PcdHeader, data: &[u8], name: &str) -> Result<PointCloud, PcdError> {
    let lay = layout(h, name)?;
    if data.len() < 8 {
        return Err(PcdError::Truncated {
            file: name.into(),
            msg: format!(
                "binary_compressed needs an 8-byte size header, the file has {} bytes of data",
                data.len()
            ),
        });
    }
    let csize = u32::from_le_bytes([data[0], data[1], data[2], data[3]]) as usize;
    let usize_ = u32::from_le_bytes([data[4], data[5], data[6], data[7]]) as usize;
    let pb = h.point_bytes();
    let need = pb
        .checked_mul(h.points)
        .ok_or_else(|| PcdError::Truncated {
            file: name.into(),
            msg: "POINTS x point size overflows".into(),
        })?;
    if usize_ != need {
        return Err(PcdError::BadField {
            file: name.into(),
            field: "DATA".into(),
            msg: format!(
                "uncompressed size {usize_} != {} points x {pb} bytes = {need}",
                h.points
            ),
        });
    }
    if data.len() - 8 < csize {
        return Err(PcdError::Truncated {
            file: name.into(),
            msg: format!(
                "compressed size is {csize} bytes but only {} follow",
                data.len() - 8
            ),
        });
    }
    let raw = if need == 0 {
        Vec::new()
    } else {
        lzf::decompress(&data[8..8 + csize], need).map_err(|source| PcdError::Lzf {
            file: name.into(),
            source,
        })?
    };
    let mut b = Builder::new(h, &lay);
    let mut base = 0usize;
    for (f, &role) in h.fields.iter().zip(&lay.roles) {
        let fb = f.bytes();
        if role != Role::Skip {
            for i in 0..h.points {
                let o = base + i * fb;
                b.set(role, f, i, &raw[o..o + f.size]);
            }
        }
        base += fb * h.points;
    }
    Ok(b.cloud)
}

fn parse_float_tok(t: &str) -> Option<f64> {
    let s = t.trim_start_matches(['+', '-']);
    if s.eq_ignore_ascii_case("nan") || s.eq_ignore_ascii_case("nan(ind)") {
        return Some(f64::NAN);
    }
    t.parse::<f64>().ok()
}

fn decode_ascii(
    h: &PcdHeader,
    data: &[u8],
    data_line: usize,
    name: &str,
) -> Result<PointCloud, PcdError> {
    let lay = layout(h, name)?;
    let text = std::str::from_utf8(data).map_err(|e| PcdError::Ascii {
        file: name.into(),
        line: data_line
            + 1
            + data[..e.valid_up_to()]
                .iter()
                .filter(|&&c| c == b'\n')
                .count(),
        field: "-".into(),
        msg: "not UTF-8 text".into(),
    })?;
    // Never allocate from the header alone beyond what the text could hold.
    if h.points > text.len() / 2 + 1 {
        return Err(PcdError::Truncated {
            file: name.into(),
            msg: format!(
                "POINTS {} but only {} bytes of ascii data",
                h.points,
                text.len()
            ),
        });
    }
    let mut b = Builder::new(h, &lay);
    let mut i = 0usize;
    for (line, l) in (data_line + 1..).zip(text.lines()) {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if i >= h.points {
            break;
        }
        let mut toks = l.split_whitespace();
        for (f, &role) in h.fields.iter().zip(&lay.roles) {
            for _ in 0..f.count {
                let tok = toks.next().ok_or_else(|| PcdError::Ascii {
                    file: name.into(),
                    line,
                    field: f.name.clone(),
                    msg: "missing value (line too short)".into(),
                })?;
                let bad = |msg: String| PcdError::Ascii {
                    file: name.into(),
                    line,
                    field: f.name.clone(),
                    msg,
                };
                match role {
                    Role::Skip => {}
                    Role::X | Role::Y | Role::Z => {
                        let v = parse_float_tok(tok)
                            .ok_or_else(|| bad(format!("'{tok}' is not a number")))?;
                        let k = match role {
                            Role::X => 0,
                            Role::Y => 1,
                            _ => 2,
                        };
                        b.cloud.points[i][k] = v as f32;
                    }
                    Role::Rgb => {
                        // An integer is the packed value itself; a float is its bit pattern.
                        let bits = if tok.bytes().all(|c| c.is_ascii_digit()) {
                            tok.parse::<u64>()
                                .map_err(|_| bad(format!("'{tok}' is out of range")))?
                                as u32
                        } else {
                            let v: f32 = tok
                                .parse()
                                .map_err(|_| bad(format!("'{tok}' is not a packed colour")))?;
                            v.to_bits()
                        };
                        b.cloud.colors[i] = unpack_rgb(bits);
                    }
                    Role::Label => {
                        let v = if let Ok(u) = tok.parse::<u64>() {
                            u as u32
                        } else {
                            parse_float_tok(tok)
                                .ok_or_else(|| bad(format!("'{tok}' is not a label")))?
                                as u32
                        };
                        if let Some(ls) = b.cloud.labels.as_mut() {
                            ls[i] = v;
                        }
                    }
                }
            }
        }
        i += 1;
    }
    if i < h.points {
        return Err(PcdError::Truncated {
            file: name.into(),
            msg: format!("POINTS {} but only {i} ascii point lines", h.points),
        });
    }
    Ok(b.cloud)
}

/// Serialize `cloud` as PCD v0.7 with fields `x y z`, `rgb` (if `cloud.colors` is non-empty;
/// PCL's packed float) and `label` (if `cloud.labels` is `Some`).
pub fn to_bytes(cloud: &PointCloud, kind: DataKind) -> Vec<u8> {
    let n = cloud.points.len();
    let with_rgb = !cloud.colors.is_empty();
    let labels = cloud.labels.as_deref();
    let (width, height) = if cloud.width as usize * cloud.height as usize == n {
        (cloud.width, cloud.height)
    } else {
        (n as u32, 1)
    };
    let mut names = vec!["x", "y", "z"];
    let mut types = vec!["F", "F", "F"];
    if with_rgb {
        names.push("rgb");
        types.push("F");
    }
    if labels.is_some() {
        names.push("label");
        types.push("U");
    }
    let nf = names.len();
    let mut out = String::new();
    out.push_str("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n");
    out.push_str(&format!("FIELDS {}\n", names.join(" ")));
    out.push_str(&format!("SIZE {}\n", vec!["4"; nf].join(" ")));
    out.push_str(&format!("TYPE {}\n", types.join(" ")));
    out.push_str(&format!("COUNT {}\n", vec!["1"; nf].join(" ")));
    out.push_str(&format!(
        "WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {}\n",
        kind.as_str()
    ));
    let packed = |i: usize| -> u32 {
        let c = cloud.colors.get(i).copied().unwrap_or([0; 3]);
        (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32
    };
    let label = |i: usize| labels.and_then(|l| l.get(i)).copied().unwrap_or(0);
    let mut bytes = out.into_bytes();
    match kind {
        DataKind::Ascii => {
            let mut s = String::with_capacity(n * 40);
            for (i, p) in cloud.points.iter().enumerate() {
                for (k, v) in p.iter().enumerate() {
                    if k > 0 {
                        s.push(' ');
                    }
                    if v.is_nan() {
                        s.push_str("nan");
                    } else {
                        s.push_str(&format!("{v}"));
                    }
                }
                if with_rgb {
                    s.push_str(&format!(" {}", packed(i)));
                }
                if labels.is_some() {
                    s.push_str(&format!(" {}", label(i)));
                }
                s.push('\n');
            }
            bytes.extend_from_slice(s.as_bytes());
        }
        DataKind::Binary => {
            bytes.reserve(n * nf * 4);
            for (i, p) in cloud.points.iter().enumerate() {
                for v in p {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
                if with_rgb {
                    bytes.extend_from_slice(&packed(i).to_le_bytes());
                }
                if labels.is_some() {
                    bytes.extend_from_slice(&label(i).to_le_bytes());
                }
            }
        }
        DataKind::BinaryCompressed => {
            let mut raw = Vec::with_capacity(n * nf * 4);
            for k in 0..3 {
                for p in &cloud.points {
                    raw.extend_from_slice(&p[k].to_le_bytes());
                }
            }
            if with_rgb {
                for i in 0..n {
                    raw.extend_from_slice(&packed(i).to_le_bytes());
                }
            }
            if labels.is_some() {
                for i in 0..n {
                    raw.extend_from_slice(&label(i).to_le_bytes());
                }
            }
            let c = lzf::compress(&raw);
            bytes.extend_from_slice(&(c.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&(raw.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&c);
        }
    }
    bytes
}

/// Write `cloud` to `path` (see [`to_bytes`]).
pub fn write(path: impl AsRef<Path>, cloud: &PointCloud, kind: DataKind) -> Result<(), PcdError> {
    let path = path.as_ref();
    std::fs::write(path, to_bytes(cloud, kind)).map_err(|source| PcdError::Io {
        file: path.display().to_string(),
        source,
    })
}
