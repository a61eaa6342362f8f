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
//! memory at a time), decodes straight into the caller's [`RawFrame`] and can [`rewind`] for
//! looping. Every problem is a [`RecordingError`] naming the file, the frame (its position in
//! the file, counted from 0) and the byte offset of the frame record.
//!
//! [`rewind`]: RecordingReader::rewind

use flate2::{read::DeflateDecoder, write::DeflateEncoder, Compression};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;
use xtiond_client::frame::{flags, Intrinsics, RawFrame, MAX_PIXELS};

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
    /// Check the sizes fit a [`RawFrame`] and make sense.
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

// ---------------------------------------------------------------------------------------------
// Filters

fn zigzag(d: i16) -> u16 {
    ((d << 1) ^ (d >> 15)) as u16
}
fn unzigzag(z: u16) -> i16 {
    ((z >> 1) as i16) ^ -((z & 1) as i16)
}

/// Depth → zig-zag coded prediction residuals, one per pixel. The prediction is the left
/// neighbour; the first pixel of a row: the pixel above; the very first pixel: 0.
fn filter_depth(depth: &[u16], w: usize, out: &mut Vec<u16>) {
    out.clear();
    out.resize(depth.len(), 0);
    for (y, (row, res)) in depth.chunks(w).zip(out.chunks_mut(w)).enumerate() {
        let mut pred = if y > 0 { depth[(y - 1) * w] } else { 0 };
        for (&d, r) in row.iter().zip(res.iter_mut()) {
            *r = zigzag(d.wrapping_sub(pred) as i16);
            pred = d;
        }
    }
}

/// Residuals → depth (the inverse of [`filter_depth`]); `res(i)` gives pixel i's residual.
#[inline(always)]
fn unfilter_depth_with(w: usize, depth: &mut [u16], res: impl Fn(usize) -> u16) {
    let mut above = 0u16;
    for (y, row) in depth.chunks_mut(w).enumerate() {
        let mut pred = above;
        for (x, d) in row.iter_mut().enumerate() {
            *d = pred.wrapping_add(unzigzag(res(y * w + x)) as u16);
            pred = *d;
        }
        above = row[0];
    }
}

/// Codec 2's planes (all low bytes, then all high bytes) → depth.
fn unfilter_depth_planes(planes: &[u8], w: usize, depth: &mut [u16]) {
    let (lo, hi) = planes.split_at(depth.len());
    unfilter_depth_with(w, depth, |i| lo[i] as u16 | (hi[i] as u16) << 8)
}

/// Codec 2's depth planes from the residuals.
fn planes_of(res: &[u16], out: &mut Vec<u8>) {
    let n = res.len();
    out.clear();
    out.resize(2 * n, 0);
    let (lo, hi) = out.split_at_mut(n);
    for ((l, h), &z) in lo.iter_mut().zip(hi.iter_mut()).zip(res) {
        *l = z as u8;
        *h = (z >> 8) as u8;
    }
}

/// Codec 2's colour filter, RGB888 → per-channel byte residuals: each byte minus the same
/// channel of the left pixel (first pixel of a row: of the pixel above; very first pixel: 0),
/// wrapping.
fn filter_color(rgb: &[u8], w: usize, out: &mut Vec<u8>) {
    let stride = 3 * w;
    out.clear();
    out.resize(rgb.len(), 0);
    for (y, (row, res)) in rgb.chunks(stride).zip(out.chunks_mut(stride)).enumerate() {
        for c in 0..3.min(row.len()) {
            let pred = if y > 0 { rgb[(y - 1) * stride + c] } else { 0 };
            res[c] = row[c].wrapping_sub(pred);
        }
        for i in 3..row.len() {
            res[i] = row[i].wrapping_sub(row[i - 3]);
        }
    }
}

/// The inverse of [`filter_color`], in place. The running prediction of each channel stays
/// in a register (reading it back from the byte just written, 3 bytes earlier, would wait on
/// store-to-load forwarding for every byte).
fn unfilter_color(buf: &mut [u8], w: usize) {
    let mut above = [0u8; 3];
    for row in buf.chunks_mut(3 * w) {
        let [mut r, mut g, mut b] = above;
        for px in row.chunks_exact_mut(3) {
            r = r.wrapping_add(px[0]);
            g = g.wrapping_add(px[1]);
            b = b.wrapping_add(px[2]);
            px[0] = r;
            px[1] = g;
            px[2] = b;
        }
        if row.len() >= 3 {
            above = [row[0], row[1], row[2]];
        }
    }
}

/// Codec 3's filter: each value minus the one directly above it (first row: minus the one
/// `left` places before it, i.e. the same channel of the left pixel; the first pixel: 0),
/// zig-zag coded. `stride` values make a row. Predicting from above makes the inverse a
/// plain element-wise sum of two rows, which vectorises: decoding is bound by memory, not by
/// a chain of additions along the row.
fn filter_up<T: UpLane>(v: &[T], stride: usize, left: usize, out: &mut Vec<T>) {
    out.clear();
    out.resize(v.len(), T::ZERO);
    let first = stride.min(v.len());
    for i in 0..first {
        let pred = if i >= left { v[i - left] } else { T::ZERO };
        out[i] = v[i].residual(pred);
    }
    for ((res, row), above) in out[first..]
        .chunks_mut(stride)
        .zip(v[first..].chunks(stride))
        .zip(v.chunks(stride))
    {
        for ((r, &x), &a) in res.iter_mut().zip(row).zip(above) {
            *r = x.residual(a);
        }
    }
}

/// The inverse of [`filter_up`], in place.
fn unfilter_up<T: UpLane>(v: &mut [T], stride: usize, left: usize) {
    let first = stride.min(v.len());
    for i in 0..first {
        let pred = if i >= left { v[i - left] } else { T::ZERO };
        v[i] = v[i].restore(pred);
    }
    let mut y = 1;
    while y * stride < v.len() {
        let (done, rest) = v.split_at_mut(y * stride);
        let above = &done[(y - 1) * stride..];
        let n = stride.min(rest.len());
        let row = &mut rest[..n];
        for (x, &a) in row.iter_mut().zip(above) {
            *x = x.restore(a);
        }
        y += 1;
    }
}

/// A value [`filter_up`] works on: wrapping difference, zig-zag coded.
trait UpLane: Copy {
    const ZERO: Self;
    fn residual(self, pred: Self) -> Self;
    fn restore(self, pred: Self) -> Self;
}

impl UpLane for u16 {
    const ZERO: u16 = 0;
    #[inline(always)]
    fn residual(self, pred: u16) -> u16 {
        zigzag(self.wrapping_sub(pred) as i16)
    }
    #[inline(always)]
    fn restore(self, pred: u16) -> u16 {
        pred.wrapping_add(unzigzag(self) as u16)
    }
}

impl UpLane for u8 {
    const ZERO: u8 = 0;
    #[inline(always)]
    fn residual(self, pred: u8) -> u8 {
        zigzag8(self.wrapping_sub(pred) as i8)
    }
    #[inline(always)]
    fn restore(self, pred: u8) -> u8 {
        pred.wrapping_add(unzigzag8(self) as u8)
    }
}

fn zigzag8(d: i8) -> u8 {
    ((d << 1) ^ (d >> 7)) as u8
}
fn unzigzag8(z: u8) -> i8 {
    ((z >> 1) as i8) ^ -((z & 1) as i8)
}

// ---------------------------------------------------------------------------------------------
// Writer

/// Writes a recording frame by frame.
pub struct RecordingWriter<W: Write = BufWriter<File>> {
    out: W,
    file: String,
    header: RecordingHeader,
    level: u32,
    codec: Codec,
    frames: u64,
    bytes: u64,
    residuals: Vec<u16>,
    scratch: Vec<u8>,
    depth_buf: Vec<u8>,
    color_buf: Vec<u8>,
}

impl RecordingWriter<BufWriter<File>> {
    /// Create (or truncate) `path` and write the header.
    pub fn create(
        path: impl AsRef<Path>,
        header: &RecordingHeader,
    ) -> Result<Self, RecordingError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let f = File::create(path).map_err(|source| RecordingError::Io {
            file: file.clone(),
            source,
        })?;
        RecordingWriter::new(BufWriter::new(f), &file, header)
    }
}

impl<W: Write> RecordingWriter<W> {
    /// Write the header to `out`; `name` is used in error messages.
    pub fn new(mut out: W, name: &str, header: &RecordingHeader) -> Result<Self, RecordingError> {
        header.validate(name)?;
        let json = serde_json::to_vec(header).map_err(|e| RecordingError::Header {
            file: name.into(),
            msg: e.to_string(),
        })?;
        let mut pre = Vec::with_capacity(20 + json.len());
        pre.extend_from_slice(&MAGIC);
        pre.extend_from_slice(&VERSION.to_le_bytes());
        pre.extend_from_slice(&(json.len() as u32).to_le_bytes());
        pre.extend_from_slice(&json);
        let crc = crc32fast::hash(&pre);
        pre.extend_from_slice(&crc.to_le_bytes());
        out.write_all(&pre).map_err(|source| RecordingError::Io {
            file: name.into(),
            source,
        })?;
        Ok(RecordingWriter {
            out,
            file: name.into(),
            header: header.clone(),
            level: 6,
            codec: Codec::DeltaPack,
            frames: 0,
            bytes: pre.len() as u64,
            residuals: Vec::new(),
            scratch: Vec::new(),
            depth_buf: Vec::new(),
            color_buf: Vec::new(),
        })
    }

    /// Deflate level 0-9 for [`Codec::DeltaDeflate`] (default 6; 1 is much faster for live
    /// recording). No effect on the default codec, [`Codec::DeltaPack`].
    pub fn set_compression_level(&mut self, level: u32) {
        self.level = level.min(9);
    }

    /// The codec of the frames written from now on: [`Codec::DeltaPack`] (the default) or
    /// [`Codec::DeltaDeflate`] (about 20 % smaller, several times slower to decode). Anything
    /// else is refused.
    pub fn set_codec(&mut self, codec: Codec) -> Result<(), RecordingError> {
        match codec {
            Codec::DeltaPack | Codec::DeltaDeflate => {
                self.codec = codec;
                Ok(())
            }
            other => Err(self.mismatch(format!("cannot write frames with codec {other:?}"))),
        }
    }

    pub fn header(&self) -> &RecordingHeader {
        &self.header
    }
    pub fn frames_written(&self) -> u64 {
        self.frames
    }
    pub fn bytes_written(&self) -> u64 {
        self.bytes
    }

    /// Append `frame` (its header's index, timestamp and flags; its sizes must equal the
    /// recording's).
    pub fn write_frame(&mut self, frame: &RawFrame) -> Result<(), RecordingError> {
        let h = &frame.header;
        if (h.depth_width, h.depth_height) != (self.header.depth_width, self.header.depth_height) {
            return Err(self.mismatch(format!(
                "depth {}x{} in a {}x{} recording",
                h.depth_width, h.depth_height, self.header.depth_width, self.header.depth_height
            )));
        }
        let color = if h.flags & flags::HAS_COLOR != 0 && self.header.has_color() {
            if (h.color_width, h.color_height)
                != (self.header.color_width, self.header.color_height)
            {
                return Err(self.mismatch(format!(
                    "colour {}x{} in a {}x{} recording",
                    h.color_width,
                    h.color_height,
                    self.header.color_width,
                    self.header.color_height
                )));
            }
            Some(frame.color())
        } else {
            None
        };
        self.write_parts(
            h.index,
            h.device_timestamp_us,
            h.flags,
            frame.depth(),
            color,
        )
    }

    /// Append a frame from its parts: `depth` has `depth_width * depth_height` pixels, `color`
    /// (if any) `color_width * color_height * 3` bytes.
    pub fn write_parts(
        &mut self,
        index: u64,
        timestamp_us: u64,
        frame_flags: u32,
        depth: &[u16],
        color: Option<&[u8]>,
    ) -> Result<(), RecordingError> {
        if depth.len() != self.header.depth_pixels() {
            return Err(self.mismatch(format!(
                "{} depth pixels, the recording has {}",
                depth.len(),
                self.header.depth_pixels()
            )));
        }
        if let Some(c) = color {
            if c.len() != self.header.color_bytes() || !self.header.has_color() {
                return Err(self.mismatch(format!(
                    "{} colour bytes, the recording has {}",
                    c.len(),
                    self.header.color_bytes()
                )));
            }
        }
        let level = Compression::new(self.level);
        let codec = self.codec;
        let pack = codec == Codec::DeltaPack;
        let (dw, cw) = (
            self.header.depth_width as usize,
            self.header.color_width as usize,
        );
        if pack {
            filter_up(depth, dw, 1, &mut self.residuals);
            self.depth_buf.clear();
            crate::formats::bitpack::pack_u16(&self.residuals, &mut self.depth_buf);
        } else {
            filter_depth(depth, dw, &mut self.residuals);
            planes_of(&self.residuals, &mut self.scratch);
            deflate(&self.scratch, level, &mut self.depth_buf).map_err(|e| self.io(e))?;
        }
        let mut fl = frame_flags & !flags::HAS_COLOR;
        let color_codec = if let Some(c) = color {
            if pack {
                filter_up(c, 3 * cw, 3, &mut self.scratch);
                self.color_buf.clear();
                crate::formats::bitpack::pack_u8(&self.scratch, &mut self.color_buf);
            } else {
                filter_color(c, cw, &mut self.scratch);
                deflate(&self.scratch, level, &mut self.color_buf).map_err(|e| self.io(e))?;
            }
            fl |= flags::HAS_COLOR;
            codec
        } else {
            self.color_buf.clear();
            Codec::Absent
        };
        let mut rec = Vec::with_capacity(FRAME_HEADER_LEN);
        rec.extend_from_slice(&FRAME_MAGIC);
        rec.extend_from_slice(&index.to_le_bytes());
        rec.extend_from_slice(&timestamp_us.to_le_bytes());
        rec.extend_from_slice(&fl.to_le_bytes());
        rec.push(codec as u8);
        rec.push(color_codec as u8);
        rec.extend_from_slice(&[0, 0]);
        rec.extend_from_slice(&(self.depth_buf.len() as u32).to_le_bytes());
        rec.extend_from_slice(&(self.color_buf.len() as u32).to_le_bytes());
        debug_assert_eq!(rec.len(), FRAME_HEADER_LEN);
        let mut crc = crc32fast::Hasher::new();
        crc.update(&rec);
        crc.update(&self.depth_buf);
        crc.update(&self.color_buf);
        let crc = crc.finalize();
        let r: std::io::Result<()> = (|| {
            self.out.write_all(&rec)?;
            self.out.write_all(&self.depth_buf)?;
            self.out.write_all(&self.color_buf)?;
            self.out.write_all(&crc.to_le_bytes())
        })();
        r.map_err(|e| self.io(e))?;
        self.bytes += (rec.len() + self.depth_buf.len() + self.color_buf.len() + 4) as u64;
        self.frames += 1;
        Ok(())
    }

    /// Flush and return the underlying writer.
    pub fn finish(mut self) -> Result<W, RecordingError> {
        self.out.flush().map_err(|e| self.io(e))?;
        Ok(self.out)
    }

    fn io(&self, source: std::io::Error) -> RecordingError {
        RecordingError::Io {
            file: self.file.clone(),
            source,
        }
    }
    fn mismatch(&self, msg: String) -> RecordingError {
        RecordingError::Mismatch {
            file: self.file.clone(),
            frame: self.frames,
            msg,
        }
    }
}

fn deflate(data: &[u8], level: Compression, out: &mut Vec<u8>) -> std::io::Result<()> {
    out.clear();
    let mut e = DeflateEncoder::new(std::mem::take(out), level);
    e.write_all(data)?;
    *out = e.finish()?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Reader

/// Reads a recording frame by frame.
pub struct RecordingReader<R: Read + Seek = BufReader<File>> {
    input: R,
    file: String,
    header: RecordingHeader,
    data_start: u64,
    pos: u64,
    ordinal: u64,
    payload: Vec<u8>,
    scratch: Vec<u8>,
    /// After a record whose framing was not intact: scan for the next frame magic from here.
    resync_from: Option<u64>,
    /// Fault injection: damage the next record read (see [`RecordingReader::damage_next_frame`]).
    damage: bool,
}

impl RecordingReader<BufReader<File>> {
    /// Open `path` and read its header.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let f = File::open(path).map_err(|source| RecordingError::Io {
            file: file.clone(),
            source,
        })?;
        RecordingReader::new(BufReader::with_capacity(1 << 16, f), &file)
    }
}

/// Read as many bytes as available up to `buf.len()`; returns how many.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl<R: Read + Seek> RecordingReader<R> {
    /// Read the header from `input` (positioned at the start); `name` is used in errors.
    pub fn new(mut input: R, name: &str) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            file: name.into(),
            source,
        };
        let hdr_err = |msg: String| RecordingError::Header {
            file: name.into(),
            msg,
        };
        let mut pre = [0u8; 16];
        let n = read_full(&mut input, &mut pre).map_err(io)?;
        if n < 8 || pre[..8] != MAGIC {
            return Err(RecordingError::BadMagic {
                file: name.into(),
                found: pre[..n.min(8)].to_vec(),
            });
        }
        if n < 16 {
            return Err(hdr_err(format!("file ends in the header after {n} bytes")));
        }
        let version = u32::from_le_bytes([pre[8], pre[9], pre[10], pre[11]]);
        if !(OLDEST_VERSION..=VERSION).contains(&version) {
            return Err(RecordingError::Version {
                file: name.into(),
                found: version,
                supported: VERSION,
            });
        }
        let json_len = u32::from_le_bytes([pre[12], pre[13], pre[14], pre[15]]) as usize;
        if json_len > MAX_JSON {
            return Err(hdr_err(format!(
                "JSON header of {json_len} bytes is too large"
            )));
        }
        let mut rest = vec![0u8; json_len + 4];
        let got = read_full(&mut input, &mut rest).map_err(io)?;
        if got < rest.len() {
            return Err(hdr_err(format!(
                "file ends in the header ({} of {} bytes)",
                16 + got,
                20 + json_len
            )));
        }
        let stored = u32::from_le_bytes(rest[json_len..].try_into().unwrap_or([0; 4]));
        let mut h = crc32fast::Hasher::new();
        h.update(&pre);
        h.update(&rest[..json_len]);
        let computed = h.finalize();
        if stored != computed {
            return Err(hdr_err(format!(
                "header CRC mismatch (stored {stored:#010x}, computed {computed:#010x})"
            )));
        }
        let header: RecordingHeader =
            serde_json::from_slice(&rest[..json_len]).map_err(|e| hdr_err(format!("JSON: {e}")))?;
        header.validate(name)?;
        let data_start = (20 + json_len) as u64;
        Ok(RecordingReader {
            input,
            file: name.into(),
            header,
            data_start,
            pos: data_start,
            ordinal: 0,
            payload: Vec::new(),
            scratch: Vec::new(),
            resync_from: None,
            damage: false,
        })
    }

    pub fn header(&self) -> &RecordingHeader {
        &self.header
    }
    /// The file name used in errors.
    pub fn name(&self) -> &str {
        &self.file
    }
    /// Frames read since the start (or the last rewind).
    pub fn position(&self) -> u64 {
        self.ordinal
    }

    /// Go back to the first frame.
    pub fn rewind(&mut self) -> Result<(), RecordingError> {
        self.input
            .seek(SeekFrom::Start(self.data_start))
            .map_err(|source| RecordingError::Io {
                file: self.file.clone(),
                source,
            })?;
        self.pos = self.data_start;
        self.ordinal = 0;
        self.resync_from = None;
        Ok(())
    }

    /// Fault injection (the fake device's `corrupt_every`): flip a byte of the next frame
    /// record after reading it, so that it fails its CRC check like a record damaged on disk.
    pub fn damage_next_frame(&mut self) {
        self.damage = true;
    }

    fn truncated(&self, offset: u64, msg: String) -> RecordingError {
        RecordingError::Truncated {
            file: self.file.clone(),
            frame: self.ordinal,
            offset,
            msg,
        }
    }
    fn corrupt(&self, offset: u64, msg: String) -> RecordingError {
        RecordingError::Corrupt {
            file: self.file.clone(),
            frame: self.ordinal,
            offset,
            msg,
        }
    }
    fn io(&self, source: std::io::Error) -> RecordingError {
        RecordingError::Io {
            file: self.file.clone(),
            source,
        }
    }

    /// Decode the next frame into `dst` (pixels and header: index, device timestamp, sizes,
    /// intrinsics, flags; `copies` and the grab times are left to the caller). `Ok(None)` at
    /// the end of the recording.
    ///
    /// A damaged frame is an error ([`RecordingError::is_frame_error`]) that leaves the reader
    /// usable: the next call reads the frame after it. When the damage hit the record's
    /// framing (magic, lengths), the reader scans for the next frame magic first, so one bad
    /// stretch of the file costs the frames in it, not the rest of the recording.
    pub fn read_frame_into(
        &mut self,
        dst: &mut RawFrame,
    ) -> Result<Option<FrameInfo>, RecordingError> {
        if let Some(from) = self.resync_from.take() {
            if !self.resync(from)? {
                return Ok(None);
            }
        }
        let offset = self.pos;
        let r = self.read_record(dst);
        match &r {
            Ok(Some(_)) => self.ordinal += 1,
            Ok(None) => {}
            Err(e) if e.is_frame_error() => {
                self.ordinal += 1;
                if matches!(e, RecordingError::Crc { .. }) && !self.at_record_start()? {
                    // The lengths may be what was damaged: look for the next record instead
                    // of trusting them.
                    self.resync_from = Some(offset + 4);
                }
            }
            Err(_) => {}
        }
        r
    }

    /// Whether the input is at a frame magic or at the end (without moving).
    fn at_record_start(&mut self) -> Result<bool, RecordingError> {
        let mut m = [0u8; 4];
        let n = read_full(&mut self.input, &mut m).map_err(|e| self.io(e))?;
        self.input
            .seek(SeekFrom::Start(self.pos))
            .map_err(|e| self.io(e))?;
        Ok(n == 0 || m == FRAME_MAGIC)
    }

    /// Position the input at the first frame magic at or after byte `from`; false at the end.
    fn resync(&mut self, from: u64) -> Result<bool, RecordingError> {
        self.input
            .seek(SeekFrom::Start(from))
            .map_err(|e| self.io(e))?;
        let mut at = from;
        let mut buf = vec![0u8; 1 << 16];
        let mut carry = 0usize;
        loop {
            let n = read_full(&mut self.input, &mut buf[carry..]).map_err(|e| self.io(e))?;
            let have = carry + n;
            if let Some(i) = buf[..have].windows(4).position(|w| w == FRAME_MAGIC) {
                self.pos = at + i as u64;
                self.input
                    .seek(SeekFrom::Start(self.pos))
                    .map_err(|e| self.io(e))?;
                return Ok(true);
            }
            if n == 0 {
                self.pos = at + have as u64;
                return Ok(false);
            }
            // Keep the last 3 bytes: a magic may straddle two reads.
            let keep = have.min(3);
            buf.copy_within(have - keep..have, 0);
            at += (have - keep) as u64;
            carry = keep;
        }
    }

    fn read_record(&mut self, dst: &mut RawFrame) -> Result<Option<FrameInfo>, RecordingError> {
        let offset = self.pos;
        let mut fh = [0u8; FRAME_HEADER_LEN];
        let n = read_full(&mut self.input, &mut fh).map_err(|e| self.io(e))?;
        self.pos += n as u64;
        if n == 0 {
            return Ok(None);
        }
        if n < FRAME_HEADER_LEN {
            return Err(self.truncated(
                offset,
                format!("{n} of {FRAME_HEADER_LEN} frame header bytes"),
            ));
        }
        if fh[..4] != FRAME_MAGIC {
            self.resync_from = Some(offset + 1);
            return Err(self.corrupt(offset, format!("bad frame magic {:?}", &fh[..4])));
        }
        let u64_at = |o: usize| u64::from_le_bytes(fh[o..o + 8].try_into().unwrap_or([0; 8]));
        let u32_at = |o: usize| u32::from_le_bytes(fh[o..o + 4].try_into().unwrap_or([0; 4]));
        let index = u64_at(4);
        let timestamp_us = u64_at(12);
        let fl = u32_at(20);
        let depth_codec = fh[24];
        let color_codec = fh[25];
        let depth_len = u32_at(28) as usize;
        let color_len = u32_at(32) as usize;
        if depth_len > MAX_PAYLOAD || color_len > MAX_PAYLOAD {
            self.resync_from = Some(offset + 4);
            return Err(self.corrupt(
                offset,
                format!("payload sizes {depth_len} + {color_len} bytes exceed the frame capacity"),
            ));
        }
        let total = depth_len + color_len + 4;
        self.payload.resize(total, 0);
        let got = read_full(&mut self.input, &mut self.payload).map_err(|e| self.io(e))?;
        self.pos += got as u64;
        if got < total {
            return Err(self.truncated(offset, format!("{} of {} payload+CRC bytes", got, total)));
        }
        if std::mem::take(&mut self.damage) {
            self.payload[0] ^= 0xFF;
        }
        let stored = u32::from_le_bytes(self.payload[total - 4..].try_into().unwrap_or([0; 4]));
        let mut h = crc32fast::Hasher::new();
        h.update(&fh);
        h.update(&self.payload[..total - 4]);
        let computed = h.finalize();
        if stored != computed {
            return Err(RecordingError::Crc {
                file: self.file.clone(),
                frame: self.ordinal,
                offset,
                stored,
                computed,
            });
        }
        // The record is intact; decode it.
        let hd = &self.header;
        let (dw, dh) = (hd.depth_width, hd.depth_height);
        let npix = hd.depth_pixels();
        let has_color = Codec::from_u8(color_codec) != Some(Codec::Absent);
        if has_color && !hd.has_color() {
            return Err(self.corrupt(offset, "colour in a recording without colour".into()));
        }
        let depth_bytes = &self.payload[..depth_len];
        match Codec::from_u8(depth_codec) {
            Some(Codec::DeltaPack) => {
                let depth = &mut dst.depth[..npix];
                crate::formats::bitpack::unpack_u16(depth_bytes, depth)
                    .map_err(|e| self.corrupt(offset, format!("depth: {e}")))?;
                unfilter_up(depth, dw as usize, 1);
            }
            Some(Codec::DeltaDeflate) => {
                self.scratch.resize(2 * npix, 0);
                inflate_exact(depth_bytes, &mut self.scratch)
                    .map_err(|m| self.corrupt(offset, format!("depth: {m}")))?;
                unfilter_depth_planes(&self.scratch, dw as usize, &mut dst.depth[..npix]);
            }
            Some(Codec::Raw) => {
                if depth_len != 2 * npix {
                    return Err(self.corrupt(
                        offset,
                        format!("raw depth of {depth_len} bytes, expected {}", 2 * npix),
                    ));
                }
                for (d, b) in dst.depth[..npix]
                    .iter_mut()
                    .zip(depth_bytes.chunks_exact(2))
                {
                    *d = u16::from_le_bytes([b[0], b[1]]);
                }
            }
            Some(Codec::Absent) | None => {
                return Err(self.corrupt(offset, format!("unknown depth codec {depth_codec}")));
            }
        }
        let cbytes = hd.color_bytes();
        let color_src = &self.payload[depth_len..depth_len + color_len];
        match Codec::from_u8(color_codec) {
            Some(Codec::Absent) => {}
            Some(Codec::DeltaPack) => {
                crate::formats::bitpack::unpack_u8(color_src, &mut dst.color[..cbytes])
                    .map_err(|e| self.corrupt(offset, format!("colour: {e}")))?;
                unfilter_up(&mut dst.color[..cbytes], 3 * hd.color_width as usize, 3);
            }
            Some(Codec::DeltaDeflate) => {
                inflate_exact(color_src, &mut dst.color[..cbytes])
                    .map_err(|m| self.corrupt(offset, format!("colour: {m}")))?;
                unfilter_color(&mut dst.color[..cbytes], hd.color_width as usize);
            }
            Some(Codec::Raw) => {
                if color_len != cbytes {
                    return Err(self.corrupt(
                        offset,
                        format!("raw colour of {color_len} bytes, expected {cbytes}"),
                    ));
                }
                dst.color[..cbytes].copy_from_slice(color_src);
            }
            None => {
                return Err(self.corrupt(offset, format!("unknown colour codec {color_codec}")));
            }
        }
        let mut out_flags = fl & !flags::HAS_COLOR;
        if has_color {
            out_flags |= flags::HAS_COLOR;
        }
        let h = &mut dst.header;
        h.index = index;
        h.device_timestamp_us = timestamp_us;
        h.depth_width = dw;
        h.depth_height = dh;
        h.color_width = if has_color { hd.color_width } else { 0 };
        h.color_height = if has_color { hd.color_height } else { 0 };
        h.intrinsics = hd.intrinsics;
        h.flags = out_flags;
        let info = FrameInfo {
            ordinal: self.ordinal,
            index,
            timestamp_us,
            flags: out_flags,
            offset,
            record_len: (FRAME_HEADER_LEN + total) as u64,
        };
        Ok(Some(info))
    }

    /// Read every remaining frame, checking each, and return their infos (uses a scratch frame).
    pub fn scan(&mut self) -> Result<Vec<FrameInfo>, RecordingError> {
        let mut f = RawFrame::boxed_zeroed();
        let mut out = Vec::new();
        while let Some(i) = self.read_frame_into(&mut f)? {
            out.push(i);
        }
        Ok(out)
    }
}

/// Inflate `src` into exactly `dst.len()` bytes, with nothing left over.
fn inflate_exact(src: &[u8], dst: &mut [u8]) -> Result<(), String> {
    let mut d = DeflateDecoder::new(src);
    let mut n = 0;
    while n < dst.len() {
        match d.read(&mut dst[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(format!("deflate: {e}")),
        }
    }
    if n < dst.len() {
        return Err(format!("decompresses to {n} bytes, expected {}", dst.len()));
    }
    let mut extra = [0u8; 1];
    match d.read(&mut extra) {
        Ok(0) => Ok(()),
        Ok(_) => Err(format!("decompresses to more than {} bytes", dst.len())),
        Err(e) => Err(format!("deflate: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_invert() {
        let w = 7;
        let depth: Vec<u16> = (0..w * 5)
            .map(|i| {
                if i % 11 == 0 {
                    0
                } else {
                    500 + (i * 37 % 900) as u16
                }
            })
            .collect();
        let mut res = Vec::new();
        filter_depth(&depth, w, &mut res);
        let mut up = Vec::new();
        filter_up(&depth, w, 1, &mut up);
        unfilter_up(&mut up, w, 1);
        assert_eq!(up, depth);
        let mut planes = Vec::new();
        planes_of(&res, &mut planes);
        let mut back = vec![0u16; depth.len()];
        unfilter_depth_planes(&planes, w, &mut back);
        assert_eq!(back, depth);
        let rgb: Vec<u8> = (0..w * 5 * 3).map(|i| (i * 91 % 256) as u8).collect();
        let mut f = Vec::new();
        filter_color(&rgb, w, &mut f);
        unfilter_color(&mut f, w);
        assert_eq!(f, rgb);
        filter_up(&rgb, 3 * w, 3, &mut f);
        unfilter_up(&mut f, 3 * w, 3);
        assert_eq!(f, rgb);
        // A last row shorter than the others, and a single row.
        filter_up(&rgb[..3 * w * 2 + 6], 3 * w, 3, &mut f);
        unfilter_up(&mut f, 3 * w, 3);
        assert_eq!(f, &rgb[..3 * w * 2 + 6]);
        filter_up(&rgb[..3 * w], 3 * w, 3, &mut f);
        unfilter_up(&mut f, 3 * w, 3);
        assert_eq!(f, &rgb[..3 * w]);
        for d in [0i16, 1, -1, 1000, -1000, i16::MAX, i16::MIN] {
            assert_eq!(unzigzag(zigzag(d)), d);
        }
        for d in i8::MIN..=i8::MAX {
            assert_eq!(unzigzag8(zigzag8(d)), d);
        }
    }

    /// The filters are the ones version 1 documented (codec 2): the old byte-by-byte
    /// definitions give the same residuals.
    #[test]
    fn filters_match_the_version_1_definition() {
        let w = 5;
        let depth: Vec<u16> = (0..w * 4).map(|i| (i * 7919 % 3000) as u16).collect();
        let mut res = Vec::new();
        filter_depth(&depth, w, &mut res);
        for i in 0..depth.len() {
            let pred = if i % w != 0 {
                depth[i - 1]
            } else if i >= w {
                depth[i - w]
            } else {
                0
            };
            assert_eq!(
                res[i],
                zigzag(depth[i].wrapping_sub(pred) as i16),
                "pixel {i}"
            );
        }
        let rgb: Vec<u8> = (0..w * 4 * 3).map(|i| (i * 53 % 256) as u8).collect();
        let mut f = Vec::new();
        filter_color(&rgb, w, &mut f);
        let stride = 3 * w;
        for i in 0..rgb.len() {
            let pred = if i % stride >= 3 {
                rgb[i - 3]
            } else if i >= stride {
                rgb[i - stride]
            } else {
                0
            };
            assert_eq!(f[i], rgb[i].wrapping_sub(pred), "byte {i}");
        }
    }
}
