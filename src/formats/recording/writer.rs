//! [`RecordingWriter`]: frame by frame into a file or any `Write`.

use super::codec::{deflate, filter_color, filter_depth, filter_up, planes_of};
use super::{
    Codec, RecordingError, RecordingHeader, FRAME_HEADER_LEN, FRAME_MAGIC, MAGIC, VERSION,
};
use flate2::Compression;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use xtiond_client::frame::{flags, RawFrame};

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
        let (f, file) = super::file_op(path.as_ref(), |p| File::create(p))?;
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
