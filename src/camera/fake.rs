//! `Camera` for a recording (fake device).
//!
//! Plays an `.xrec` recording ([`crate::recording`]) behind the [`Camera`] trait: at its recorded
//! rate (frames are due when their timestamps say, relative to the first frame delivered) when
//! `CameraConfig.realtime`, or as fast as the consumer calls `grab` otherwise. With
//! `CameraConfig.looping` it starts again at the end, and keeps frame indices and timestamps
//! increasing across loops (each loop is shifted by the recording's span plus one frame period);
//! without it the end is [`CameraError::EndOfStream`].
//!
//! Pacing never waits longer than one second for a single frame (a gap in a recording is
//! played shortened) and never bursts: a consumer that falls more than two frame periods behind
//! gets the next frames immediately and the schedule restarts from there.

use super::{Camera, CameraError, CameraInfo};
use crate::frame::{mono_now_ns, wall_now_ns, RawFrame};
use crate::recording::RecordingReader;
use std::time::Duration;

const MAX_GAP_US: u64 = 1_000_000;

pub struct FakeCamera {
    info: CameraInfo,
    reader: RecordingReader,
    realtime: bool,
    looping: bool,
    /// Recorded index/timestamp of the first frame of the recording.
    first: Option<(u64, u64)>,
    /// Recorded index/timestamp of the last frame seen in the current loop.
    last: Option<(u64, u64)>,
    /// Added to recorded indices / timestamps in the current loop.
    index_offset: u64,
    ts_offset_us: u64,
    /// Output timestamp of the previous frame delivered and when it was (monotonic ns).
    prev: Option<(u64, u64)>,
    /// The last recorded gap between frames (µs), for the wait before decoding.
    last_gap_us: u64,
    period_us: u64,
    loops: u64,
    delivered: u64,
}

impl FakeCamera {
    pub fn open(
        path: &std::path::Path,
        opts: &crate::config::CameraConfig,
    ) -> Result<Self, CameraError> {
        let reader = RecordingReader::open(path)?;
        let h = reader.header().clone();
        let info = CameraInfo {
            name: format!(
                "recording:{} ({})",
                path.file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                h.device
            ),
            uri: path.display().to_string(),
            depth_width: h.depth_width,
            depth_height: h.depth_height,
            color_width: h.color_width,
            color_height: h.color_height,
            fps: h.fps,
            intrinsics: h.intrinsics,
            registered: h.flags & crate::frame::flags::REGISTERED != 0,
        };
        Ok(FakeCamera {
            info,
            reader,
            realtime: opts.realtime,
            looping: opts.looping,
            first: None,
            last: None,
            index_offset: 0,
            ts_offset_us: 0,
            prev: None,
            last_gap_us: u64::MAX,
            period_us: (1e6 / h.fps as f64).round().max(1.0) as u64,
            loops: 0,
            delivered: 0,
        })
    }

    /// Times the recording was started again from the beginning.
    pub fn loops(&self) -> u64 {
        self.loops
    }
    /// Frames delivered so far.
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// The recording's header.
    pub fn header(&self) -> &crate::recording::RecordingHeader {
        self.reader.header()
    }

    fn next_frame(&mut self, dst: &mut RawFrame) -> Result<(), CameraError> {
        let mut info = self.reader.read_frame_into(dst)?;
        if info.is_none() {
            if !self.looping || self.first.is_none() {
                return Err(CameraError::EndOfStream);
            }
            let (fi, ft) = self.first.unwrap_or((0, 0));
            let (li, lt) = self.last.unwrap_or((fi, ft));
            self.index_offset += li.saturating_sub(fi) + 1;
            self.ts_offset_us += lt.saturating_sub(ft) + self.period_us;
            self.loops += 1;
            self.reader.rewind()?;
            info = self.reader.read_frame_into(dst)?;
        }
        let Some(info) = info else {
            return Err(CameraError::EndOfStream);
        };
        if self.first.is_none() {
            self.first = Some((info.index, info.timestamp_us));
        }
        self.last = Some((info.index, info.timestamp_us));
        dst.header.index = info.index + self.index_offset;
        dst.header.device_timestamp_us = info.timestamp_us + self.ts_offset_us;
        Ok(())
    }
}

impl Camera for FakeCamera {
    fn info(&self) -> &CameraInfo {
        &self.info
    }

    fn grab(&mut self, dst: &mut RawFrame, timeout: Duration) -> Result<(), CameraError> {
        let _span = tracing::trace_span!("fake_grab").entered();
        if self.realtime {
            // Wait before decoding, for as long as the frame is surely not due yet (one
            // recorded period, or the last gap if shorter): a camera delivers a frame when it
            // is due, and decoding right after the previous frame would run beside (and slow
            // down) the pipeline working on that one. The exact due time is known after
            // decoding; the rest of the wait, if any, follows below.
            if let Some((_, prev_mono)) = self.prev {
                let early = prev_mono + self.period_us.min(self.last_gap_us) * 1000;
                let now = mono_now_ns();
                if now < early {
                    std::thread::sleep(Duration::from_nanos(early - now).min(timeout));
                }
            }
        }
        self.next_frame(dst)?;
        let ts = dst.header.device_timestamp_us;
        if self.realtime {
            if let Some((prev_ts, prev_mono)) = self.prev {
                let gap_us = ts.saturating_sub(prev_ts).min(MAX_GAP_US);
                self.last_gap_us = gap_us;
                let due = prev_mono + gap_us * 1000;
                let now = mono_now_ns();
                if now < due {
                    let wait = Duration::from_nanos(due - now);
                    std::thread::sleep(wait.min(timeout));
                    // On schedule: the next frame is timed from this one's due time.
                    self.prev = Some((ts, due));
                } else if now - due > 2 * self.period_us * 1000 {
                    // The consumer fell behind: restart the schedule instead of bursting.
                    self.prev = Some((ts, now));
                } else {
                    self.prev = Some((ts, due));
                }
            } else {
                self.prev = Some((ts, mono_now_ns()));
            }
        }
        let h = &mut dst.header;
        h.grab_mono_ns = mono_now_ns();
        h.grab_time_ns = wall_now_ns();
        h.copies = 1;
        self.delivered += 1;
        Ok(())
    }
}
