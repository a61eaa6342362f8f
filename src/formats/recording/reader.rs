//! [`RecordingReader`]: frame by frame from a file or any `Read + Seek`, straight into the
//! caller's frame.

use super::codec::{inflate_exact, unfilter_color, unfilter_depth_planes, unfilter_up};
use super::{
    Codec, FrameInfo, RecordingError, RecordingHeader, FRAME_HEADER_LEN, FRAME_MAGIC, MAGIC,
    MAX_JSON, MAX_PAYLOAD, OLDEST_VERSION, VERSION,
};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;
use xtiond_client::frame::{flags, RawFrame};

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
        let (f, file) = super::file_op(path.as_ref(), |p| File::open(p))?;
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
