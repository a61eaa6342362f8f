//! This project's recording format, `.xrec` (see `docs/recording-format.md`).
//!
//! A file is a self-describing header (magic, version, a JSON description of the device,
//! resolutions, intrinsics, fps, flags and creation info, protected by a CRC32) followed by
//! frames, each with its index, device timestamp, compressed depth and colour and a CRC32 over
//! the whole frame record. Depth and colour are each filtered (left-neighbour delta, like PNG's
//! "Sub" filter; depth deltas zig-zag coded and split into low/high byte planes) and then
//! deflated.
//!
//! [`RecordingReader`] reads frame by frame from a stream (one frame's compressed bytes in
//! memory at a time), decodes straight into the caller's [`RawFrame`](xtiond_client::frame::RawFrame) and can [`rewind`] for
//! looping. Every problem is a [`RecordingError`] naming the file, the frame (its position in
//! the file, counted from 0) and the byte offset of the frame record.
//!
//! [`rewind`]: RecordingReader::rewind

mod codec;
mod reader;
mod writer;

pub use reader::RecordingReader;
pub use writer::RecordingWriter;

use serde::{Deserialize, Serialize};
use xtiond_client::frame::{flags, Intrinsics, MAX_PIXELS};

/// File magic, the first 8 bytes.
pub const MAGIC: [u8; 8] = *b"XTIONREC";
/// Format version written by this code. Version 2 added codec 3 (delta + bit-pack); this
/// code reads versions 1 and 2.
pub const VERSION: u32 = 2;
/// The oldest format version this code reads.
pub const OLDEST_VERSION: u32 = 1;
/// Magic at the start of every frame record.
pub const FRAME_MAGIC: [u8; 4] = *b"XFRM";
/// Bytes of a frame record before its payload.
pub const FRAME_HEADER_LEN: usize = 36;
/// Largest JSON header accepted.
const MAX_JSON: usize = 1 << 20;
/// Largest compressed depth or colour payload accepted (deflate never expands much).
const MAX_PAYLOAD: usize = MAX_PIXELS * 3 + MAX_PIXELS / 8 + 4096;

/// How a payload is coded (the byte in the frame record).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Codec {
    /// No payload (e.g. a depth-only frame has no colour).
    Absent = 0,
    /// Raw little-endian `u16` depth / RGB888 bytes.
    Raw = 1,
    /// Delta filter, then deflate (version 1's codec: small, slow to decode).
    DeltaDeflate = 2,
    /// Delta filter, then block bit-packing ([`crate::formats::bitpack`]): about 8x cheaper to decode
    /// than deflate, the default since version 2.
    DeltaPack = 3,
}

impl Codec {
    fn from_u8(v: u8) -> Option<Codec> {
        match v {
            0 => Some(Codec::Absent),
            1 => Some(Codec::Raw),
            2 => Some(Codec::DeltaDeflate),
            3 => Some(Codec::DeltaPack),
            _ => None,
        }
    }
}

/// Who made the recording, and when.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CreationInfo {
    /// Program and version, e.g. "xtiond 0.1.0 import".
    pub by: String,
    /// Seconds since the Unix epoch (0 when unknown or for reproducible files).
    pub unix_time_s: u64,
    /// Free text: what was recorded (source files, scene seed, ...).
    pub source: String,
}

/// The self-describing part of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingHeader {
    /// Human-readable device name.
    pub device: String,
    pub depth_width: u32,
    pub depth_height: u32,
    /// 0 x 0 when the recording has no colour.
    pub color_width: u32,
    pub color_height: u32,
    /// Intrinsics of the depth image.
    pub intrinsics: Intrinsics,
    /// Nominal frame rate (pacing uses the frame timestamps).
    pub fps: f32,
    /// [`xtiond_client::frame::flags`] that hold for the whole recording.
    pub flags: u32,
    #[serde(default)]
    pub created: CreationInfo,
}

impl RecordingHeader {
    /// A header for a 640x480 registered depth+colour recording at 30 fps.
    pub fn vga(device: &str, intrinsics: Intrinsics) -> Self {
        RecordingHeader {
            device: device.to_string(),
            depth_width: 640,
            depth_height: 480,
            color_width: 640,
            color_height: 480,
            intrinsics,
            fps: 30.0,
            flags: flags::REGISTERED | flags::HAS_COLOR,
            created: CreationInfo::default(),
        }
    }
    pub fn has_color(&self) -> bool {
        self.flags & flags::HAS_COLOR != 0 && self.color_width > 0 && self.color_height > 0
    }
    fn depth_pixels(&self) -> usize {
        self.depth_width as usize * self.depth_height as usize
    }
    fn color_bytes(&self) -> usize {
        self.color_width as usize * self.color_height as usize * 3
    }
    /// Check the sizes fit a [`RawFrame`](xtiond_client::frame::RawFrame) and make sense.
    fn validate(&self, file: &str) -> Result<(), RecordingError> {
        let fits = |w: u32, h: u32| {
            w as usize <= xtiond_client::frame::MAX_WIDTH
                && h as usize <= xtiond_client::frame::MAX_HEIGHT
        };
        for (what, w, h) in [
            ("depth", self.depth_width, self.depth_height),
            ("colour", self.color_width, self.color_height),
        ] {
            if !fits(w, h) {
                return Err(RecordingError::TooLarge {
                    file: file.into(),
                    what,
                    w,
                    h,
                });
            }
        }
        if self.depth_width == 0 || self.depth_height == 0 {
            return Err(RecordingError::Header {
                file: file.into(),
                msg: format!(
                    "depth size {}x{} is empty",
                    self.depth_width, self.depth_height
                ),
            });
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(RecordingError::Header {
                file: file.into(),
                msg: format!("fps {} is not in (0, 1000]", self.fps),
            });
        }
        Ok(())
    }
}

/// `op(path)` (open or create the file), with an I/O error naming the file; also returns the
/// name used in every later error.
fn file_op<F>(
    path: &std::path::Path,
    op: impl FnOnce(&std::path::Path) -> std::io::Result<F>,
) -> Result<(F, String), RecordingError> {
    let file = path.display().to_string();
    match op(path) {
        Ok(f) => Ok((f, file)),
        Err(source) => Err(RecordingError::Io { file, source }),
    }
}

/// Errors reading or writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: not an xtiond recording (bad magic {found:?})")]
    BadMagic { file: String, found: Vec<u8> },
    #[error("{file}: recording format version {found}, this program reads version {supported}")]
    Version {
        file: String,
        found: u32,
        supported: u32,
    },
    #[error("{file}: bad header: {msg}")]
    Header { file: String, msg: String },
    #[error(
        "{file}: {what} size {w}x{h} is larger than the shared-memory frame ({}x{})",
        xtiond_client::frame::MAX_WIDTH,
        xtiond_client::frame::MAX_HEIGHT
    )]
    TooLarge {
        file: String,
        what: &'static str,
        w: u32,
        h: u32,
    },
    #[error("{file}: frame {frame} at byte {offset}: truncated ({msg})")]
    Truncated {
        file: String,
        frame: u64,
        offset: u64,
        msg: String,
    },
    #[error(
        "{file}: frame {frame} at byte {offset}: CRC mismatch (stored {stored:#010x}, computed \
         {computed:#010x})"
    )]
    Crc {
        file: String,
        frame: u64,
        offset: u64,
        stored: u32,
        computed: u32,
    },
    #[error("{file}: frame {frame} at byte {offset}: {msg}")]
    Corrupt {
        file: String,
        frame: u64,
        offset: u64,
        msg: String,
    },
    #[error("{file}: frame {frame}: {msg}")]
    Mismatch {
        file: String,
        frame: u64,
        msg: String,
    },
}

impl RecordingError {
    /// A problem with one frame (cut off, failed CRC, undecodable), after which the reader
    /// can go on with the next frame; the others concern the file as a whole.
    pub fn is_frame_error(&self) -> bool {
        matches!(
            self,
            RecordingError::Truncated { .. }
                | RecordingError::Crc { .. }
                | RecordingError::Corrupt { .. }
        )
    }
}

/// What the reader says about a frame it decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    /// Position in the file, from 0.
    pub ordinal: u64,
    /// The frame index stored in the recording.
    pub index: u64,
    pub timestamp_us: u64,
    pub flags: u32,
    /// Byte offset of the frame record.
    pub offset: u64,
    /// Size of the frame record in bytes.
    pub record_len: u64,
}
