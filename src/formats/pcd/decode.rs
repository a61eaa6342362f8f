//! Point data → [`PointCloud`]: `ascii`, `binary` and `binary_compressed` (LZF).

use super::{DataKind, PcdError, PcdField, PcdHeader};
use crate::formats::lzf;
use crate::geometry::pointcloud::PointCloud;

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

/// The error for point data that ends before what the header promises.
fn truncated(name: &str, msg: impl Into<String>) -> PcdError {
    PcdError::Truncated {
        file: name.into(),
        msg: msg.into(),
    }
}

/// Bytes of the point records (POINTS × point size), or the error when that overflows.
fn data_bytes(h: &PcdHeader, name: &str) -> Result<usize, PcdError> {
    h.point_bytes()
        .checked_mul(h.points)
        .ok_or_else(|| truncated(name, "POINTS x point size overflows"))
}

/// The point data after the header, decoded as its `DATA` line says: the layout of the fields
/// and the cloud they fill are the same for the three encodings.
pub(super) fn decode(
    h: &PcdHeader,
    data: &[u8],
    data_line: usize,
    name: &str,
) -> Result<PointCloud, PcdError> {
    let lay = layout(h, name)?;
    match h.data {
        DataKind::Ascii => decode_ascii(h, &lay, data, data_line, name),
        DataKind::Binary => {
            let records = binary_records(h, data, name)?;
            let mut b = Builder::new(h, &lay);
            let pb = h.point_bytes();
            for i in 0..h.points {
                let rec = &records[i * pb..(i + 1) * pb];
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
        DataKind::BinaryCompressed => {
            let columns = decompress(h, data, name)?;
            let mut b = Builder::new(h, &lay);
            let mut base = 0usize;
            for (f, &role) in h.fields.iter().zip(&lay.roles) {
                let fb = f.bytes();
                if role != Role::Skip {
                    for i in 0..h.points {
                        let o = base + i * fb;
                        b.set(role, f, i, &columns[o..o + f.size]);
                    }
                }
                base += fb * h.points;
            }
            Ok(b.cloud)
        }
    }
}

/// `binary` data: the POINTS point records, one after another (checked to be there).
fn binary_records<'a>(h: &PcdHeader, data: &'a [u8], name: &str) -> Result<&'a [u8], PcdError> {
    let pb = h.point_bytes();
    let need = data_bytes(h, name)?;
    if data.len() < need {
        return Err(truncated(
            name,
            format!(
                "{} points of {pb} bytes need {need} bytes of binary data, the file has {}",
                h.points,
                data.len()
            ),
        ));
    }
    Ok(&data[..need])
}

/// `binary_compressed` data (compressed and uncompressed size, then LZF) uncompressed: each
/// field's values for all points, one field after another.
fn decompress(h: &PcdHeader, data: &[u8], name: &str) -> Result<Vec<u8>, PcdError> {
    if data.len() < 8 {
        return Err(truncated(
            name,
            format!(
                "binary_compressed needs an 8-byte size header, the file has {} bytes of data",
                data.len()
            ),
        ));
    }
    let csize = u32::from_le_bytes([data[0], data[1], data[2], data[3]]) as usize;
    let usize_ = u32::from_le_bytes([data[4], data[5], data[6], data[7]]) as usize;
    let pb = h.point_bytes();
    let need = data_bytes(h, name)?;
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
        return Err(truncated(
            name,
            format!(
                "compressed size is {csize} bytes but only {} follow",
                data.len() - 8
            ),
        ));
    }
    if need == 0 {
        return Ok(Vec::new());
    }
    lzf::decompress(&data[8..8 + csize], need).map_err(|source| PcdError::Lzf {
        file: name.into(),
        source,
    })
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
    lay: &Layout,
    data: &[u8],
    data_line: usize,
    name: &str,
) -> Result<PointCloud, PcdError> {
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
        return Err(truncated(
            name,
            format!(
                "POINTS {} but only {} bytes of ascii data",
                h.points,
                text.len()
            ),
        ));
    }
    let mut b = Builder::new(h, lay);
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
        return Err(truncated(
            name,
            format!("POINTS {} but only {i} ascii point lines", h.points),
        ));
    }
    Ok(b.cloud)
}
