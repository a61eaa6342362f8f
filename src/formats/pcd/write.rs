//! Writing a [`PointCloud`] as PCD.

use super::{DataKind, PcdError};
use crate::formats::lzf;
use crate::geometry::pointcloud::PointCloud;
use std::path::Path;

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
