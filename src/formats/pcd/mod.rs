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

mod decode;
mod header;
mod write;

pub use header::parse_header;
pub use write::{to_bytes, write};

use crate::formats::lzf::LzfError;
use crate::geometry::pointcloud::PointCloud;
use decode::decode;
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
    let bytes = crate::formats::file::read_regular(path, crate::formats::file::MAX_DATA_BYTES)
        .map_err(|source| PcdError::Io {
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
    parse_untidy(bytes, name).map_err(PcdError::tidy)
}

/// The longest piece of a file's own text an error quotes.
const MAX_QUOTE: usize = 120;

/// `s` fit to quote in a one-line message: control characters (NUL, newlines, escapes)
/// escaped, and at most [`MAX_QUOTE`] characters with the rest counted.
pub fn quote(s: &str) -> String {
    let mut out = String::new();
    for (n, c) in s.chars().enumerate() {
        if n == MAX_QUOTE {
            let rest = s.chars().count() - n;
            out.push_str(&format!("... ({rest} more characters)"));
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

impl PcdError {
    /// The same error with every piece of the file's text in it quoted with [`quote`]: a
    /// hostile file can put NUL bytes, terminal escapes or megabytes into its header, and none
    /// of that reaches a log line or a terminal.
    pub fn tidy(self) -> PcdError {
        use PcdError::*;
        match self {
            Io { file, source } => Io {
                file: quote(&file),
                source,
            },
            Header { file, line, msg } => Header {
                file: quote(&file),
                line,
                msg: quote(&msg),
            },
            MissingField {
                file,
                field,
                fields,
            } => MissingField {
                file: quote(&file),
                field: quote(&field),
                fields: quote(&fields),
            },
            BadField { file, field, msg } => BadField {
                file: quote(&file),
                field: quote(&field),
                msg: quote(&msg),
            },
            Truncated { file, msg } => Truncated {
                file: quote(&file),
                msg: quote(&msg),
            },
            Lzf { file, source } => Lzf {
                file: quote(&file),
                source,
            },
            Ascii {
                file,
                line,
                field,
                msg,
            } => Ascii {
                file: quote(&file),
                line,
                field: quote(&field),
                msg: quote(&msg),
            },
        }
    }
}

fn parse_untidy(bytes: &[u8], name: &str) -> Result<PcdFile, PcdError> {
    let (header, data_start, data_line) = parse_header(bytes, name)?;
    let cloud = decode(&header, &bytes[data_start..], data_line, name)?;
    Ok(PcdFile { header, cloud })
}
