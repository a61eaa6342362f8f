//! `Camera` for a recording (fake device), with fault injection.
//!
//! Plays an `.xrec` recording ([`crate::formats::recording`]) behind the [`Camera`] trait: at its recorded
//! rate (frames are due when their timestamps say, relative to the first frame delivered) when
//! `CameraConfig.realtime`, or as fast as the consumer calls `grab` otherwise. With
//! `CameraConfig.looping` it starts again at the end, and keeps frame indices and timestamps
//! increasing across loops (each loop is shifted by the recording's span plus one frame period);
//! without it the end is [`CameraError::EndOfStream`].
//!
//! Pacing never waits longer than one second for a single frame (a gap in a recording is
//! played shortened) and never bursts: a consumer that falls more than two frame periods behind
//! gets the next frames immediately and the schedule restarts from there. A frame whose
//! recorded timestamp is not after the previous frame's (a recording made with equal or
//! decreasing timestamps) is delivered one nominal period (the header's fps) after it, and
//! counted ([`FrameCounts::retimed`]): delivered timestamps always increase, and such a
//! recording plays at its nominal rate, neither as fast as it can be decoded nor in bursts.
//!
//! A damaged frame in the recording (CRC mismatch, undecodable payload, cut off) is counted
//! ([`FrameCounts::corrupt`]) and skipped: the stream goes on with the next intact frame. Only
//! a recording without a single intact frame is an error.
//!
//! # Fault injection
//!
//! Faults named in the URI's query let tests and users rehearse failures:
//! `REC.xrec?disconnect_every=N&stall_every=N&stall_ms=T&corrupt_every=N&drop_every=N&unplugged_ms=T`.
//! Frames are counted as the device produces them (read from the recording), from 1, per
//! open:
//!
//! | key | fault |
//! |---|---|
//! | `drop_every=N` | every N-th frame is lost before delivery (counted in [`FrameCounts::skipped`], a gap in the indices), as when a driver keeps only the newest frame |
//! | `corrupt_every=N` | every N-th frame record is damaged after reading: it fails its CRC check, is counted in [`FrameCounts::corrupt`] and skipped |
//! | `stall_every=N`, `stall_ms=T` | before every N-th frame the device delivers nothing for T ms (default 3000): longer than the grab timeout, the grab fails with [`CameraError::Timeout`] until the stall is over |
//! | `disconnect_every=N` | after every N frames delivered the device is unplugged: every later grab fails with [`CameraError::Disconnected`] (the daemon reopens it, which starts the recording again) |
//! | `unplugged_ms=T` | after an injected unplug, opening the same URI fails for T ms (the device is away), so reopening backs off |
//!
//! Unknown keys and values that are not positive integers are refused when the URI is opened.
//!
//! [`FrameCounts::skipped`]: super::FrameCounts::skipped
//! [`FrameCounts::corrupt`]: super::FrameCounts::corrupt
//! [`FrameCounts::retimed`]: super::FrameCounts::retimed

use super::{Camera, CameraError, CameraInfo, CameraState};
use crate::config::fake_uri;
use crate::formats::recording::RecordingReader;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};
use xtiond_client::frame::{mono_now_ns, wall_now_ns, RawFrame};

const MAX_GAP_US: u64 = 1_000_000;

/// The faults a fake-device URI asks for (0 = off).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Faults {
    pub disconnect_every: u64,
    pub stall_every: u64,
    pub stall_ms: u64,
    pub corrupt_every: u64,
    pub drop_every: u64,
    pub unplugged_ms: u64,
}

impl Faults {
    /// Parse a URI query (`key=value&...`).
    pub fn parse(query: &str) -> Result<Faults, String> {
        let mut f = Faults {
            stall_ms: 3000,
            ..Faults::default()
        };
        for part in query.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("fault `{part}` is not key=value"))?;
            let n: u64 = v
                .parse()
                .ok()
                .filter(|&n| n > 0)
                .ok_or_else(|| format!("fault `{k}` needs a positive integer, got `{v}`"))?;
            let slot = match k {
                "disconnect_every" => &mut f.disconnect_every,
                "stall_every" => &mut f.stall_every,
                "stall_ms" => &mut f.stall_ms,
                "corrupt_every" => &mut f.corrupt_every,
                "drop_every" => &mut f.drop_every,
                "unplugged_ms" => &mut f.unplugged_ms,
                other => {
                    return Err(format!(
                        "unknown fault `{other}` (known: disconnect_every, stall_every, \
                         stall_ms, corrupt_every, drop_every, unplugged_ms)"
                    ))
                }
            };
            *slot = n;
        }
        Ok(f)
    }

    fn hits(every: u64, n: u64) -> bool {
        every > 0 && n > 0 && n.is_multiple_of(every)
    }
}

/// Fake-device URIs whose device was unplugged by `disconnect_every`, and until when opening
/// them fails (`unplugged_ms`).
static UNPLUGGED: Mutex<Option<HashMap<String, Instant>>> = Mutex::new(None);

fn unplugged_until(uri: &str) -> Option<Instant> {
    let g = UNPLUGGED.lock().unwrap_or_else(|e| e.into_inner());
    g.as_ref()
        .and_then(|m| m.get(uri).copied())
        .filter(|&t| t > Instant::now())
}

fn unplug(uri: &str, until: Instant) {
    let mut g = UNPLUGGED.lock().unwrap_or_else(|e| e.into_inner());
    let m = g.get_or_insert_with(HashMap::new);
    m.retain(|_, t| *t > Instant::now());
    m.insert(uri.to_string(), until);
}

pub struct FakeCamera {
    /// What the recording is, and the frames dropped (`skipped`), corrupt and retimed.
    state: CameraState,
    reader: RecordingReader,
    realtime: bool,
    looping: bool,
    faults: Faults,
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
    /// Frames read from the recording (delivered, dropped or corrupt), for the faults.
    produced: u64,
    /// An injected stall in progress: when it ends.
    stall_until: Option<Instant>,
    unplugged: bool,
    last_corrupt_log: Option<Instant>,
    /// The timestamp of the last frame delivered (after [`FakeCamera::retime`]).
    last_ts: Option<u64>,
    last_retime_log: Option<Instant>,
}

impl FakeCamera {
    /// Open a recording (no faults).
    pub fn open(
        path: &std::path::Path,
        opts: &crate::config::CameraConfig,
    ) -> Result<Self, CameraError> {
        Self::open_with(path, &path.display().to_string(), Faults::default(), opts)
    }

    /// Open a fake-device URI: `REC.xrec`, or `REC.xrec?faults` (see the module docs).
    pub fn open_uri(uri: &str, opts: &crate::config::CameraConfig) -> Result<Self, CameraError> {
        let (path, query) = fake_uri(uri).ok_or_else(|| CameraError::Open {
            uri: uri.into(),
            reason: "not a .xrec recording".into(),
        })?;
        let faults = Faults::parse(query).map_err(|reason| CameraError::Open {
            uri: uri.into(),
            reason,
        })?;
        if let Some(t) = unplugged_until(uri) {
            return Err(CameraError::Open {
                uri: uri.into(),
                reason: format!(
                    "device unplugged (injected; back in {} ms)",
                    t.saturating_duration_since(Instant::now()).as_millis()
                ),
            });
        }
        Self::open_with(std::path::Path::new(path), uri, faults, opts)
    }

    fn open_with(
        path: &std::path::Path,
        uri: &str,
        faults: Faults,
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
            uri: uri.to_string(),
            serial: String::new(),
            depth_width: h.depth_width,
            depth_height: h.depth_height,
            color_width: h.color_width,
            color_height: h.color_height,
            fps: h.fps,
            intrinsics: h.intrinsics,
            registered: h.flags & xtiond_client::frame::flags::REGISTERED != 0,
        };
        if faults != Faults::default() {
            tracing::info!(?faults, "fake device: injecting faults");
        }
        Ok(FakeCamera {
            state: CameraState::new(info),
            reader,
            realtime: opts.realtime,
            looping: opts.looping,
            faults,
            first: None,
            last: None,
            index_offset: 0,
            ts_offset_us: 0,
            prev: None,
            last_gap_us: u64::MAX,
            period_us: (1e6 / h.fps as f64).round().max(1.0) as u64,
            loops: 0,
            delivered: 0,
            produced: 0,
            stall_until: None,
            unplugged: false,
            last_corrupt_log: None,
            last_ts: None,
            last_retime_log: None,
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
    pub fn header(&self) -> &crate::formats::recording::RecordingHeader {
        self.reader.header()
    }

    /// The next intact frame into `dst`, skipping (and counting) damaged ones and, with
    /// `drop_every`, dropping (and counting) the injected losses.
    fn next_frame(&mut self, dst: &mut RawFrame) -> Result<(), CameraError> {
        // Frames read since the last one delivered, to give up on a recording without any
        // intact frame instead of looping over it forever.
        let mut since_good = 0u64;
        let mut rewound_without_good = false;
        loop {
            if Faults::hits(self.faults.corrupt_every, self.produced + 1) {
                self.reader.damage_next_frame();
            }
            let info = match self.reader.read_frame_into(dst) {
                Ok(Some(info)) => info,
                Ok(None) => {
                    // A whole pass without an intact frame: the file will not heal.
                    let hopeless = rewound_without_good || self.first.is_none() && since_good > 0;
                    if !hopeless && (!self.looping || self.first.is_none()) {
                        return Err(CameraError::EndOfStream);
                    }
                    if hopeless {
                        return Err(CameraError::Unplayable {
                            uri: self.state.info.uri.clone(),
                            reason: format!(
                                "no intact frame in the recording ({since_good} read, all corrupt)"
                            ),
                        });
                    }
                    rewound_without_good = since_good > 0;
                    let (fi, ft) = self.first.unwrap_or((0, 0));
                    let (li, lt) = self.last.unwrap_or((fi, ft));
                    self.index_offset += li.saturating_sub(fi) + 1;
                    self.ts_offset_us += lt.saturating_sub(ft) + self.period_us;
                    self.loops += 1;
                    self.reader.rewind()?;
                    continue;
                }
                Err(e) if e.is_frame_error() => {
                    self.produced += 1;
                    self.state.counts.corrupt += 1;
                    since_good += 1;
                    if warning_due(&mut self.last_corrupt_log) {
                        tracing::warn!(
                            corrupt = self.state.counts.corrupt,
                            "corrupt frame skipped: {e}"
                        );
                    } else {
                        tracing::debug!(
                            corrupt = self.state.counts.corrupt,
                            "corrupt frame skipped: {e}"
                        );
                    }
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            self.produced += 1;
            since_good += 1;
            if self.first.is_none() {
                self.first = Some((info.index, info.timestamp_us));
            }
            self.last = Some((info.index, info.timestamp_us));
            if Faults::hits(self.faults.drop_every, self.produced) {
                self.state.counts.skipped += 1;
                continue;
            }
            dst.header.index = info.index + self.index_offset;
            dst.header.device_timestamp_us = self.retime(info.timestamp_us + self.ts_offset_us);
            return Ok(());
        }
    }

    /// The timestamp a frame recorded at `ts` is delivered with: `ts`, or, when it is not
    /// after the previous frame's (a recording with equal or decreasing timestamps), one
    /// nominal period after that one, counted ([`FrameCounts::retimed`]). Delivered
    /// timestamps always increase, and so a real-time replay is paced at the recording's
    /// nominal rate where its timestamps cannot pace it.
    ///
    /// [`FrameCounts::retimed`]: super::FrameCounts::retimed
    fn retime(&mut self, ts: u64) -> u64 {
        let out = match self.last_ts {
            Some(prev) if ts <= prev => {
                self.state.counts.retimed += 1;
                if warning_due(&mut self.last_retime_log) {
                    tracing::warn!(
                        retimed = self.state.counts.retimed,
                        "recording timestamp {ts} us is not after the previous frame's ({prev} \
                         us): delivered {} us after it, at the nominal {} fps",
                        self.period_us,
                        self.state.info.fps
                    );
                }
                prev + self.period_us
            }
            _ => ts,
        };
        self.last_ts = Some(out);
        out
    }

    /// An injected stall before the next frame: Err(Timeout) while it lasts past `timeout`.
    fn stall(&mut self, timeout: Duration) -> Result<(), CameraError> {
        if self.stall_until.is_none() && Faults::hits(self.faults.stall_every, self.produced + 1) {
            tracing::info!(
                frame = self.produced + 1,
                ms = self.faults.stall_ms,
                "fake device: injected stall"
            );
            self.stall_until = Some(Instant::now() + Duration::from_millis(self.faults.stall_ms));
        }
        let Some(until) = self.stall_until else {
            return Ok(());
        };
        let left = until.saturating_duration_since(Instant::now());
        if left > timeout {
            std::thread::sleep(timeout);
            return Err(CameraError::Timeout(timeout));
        }
        std::thread::sleep(left);
        self.stall_until = None;
        // The schedule starts again after the stall, as after a slow consumer.
        self.prev = None;
        // The stalled frame counts as produced now, so the same frame does not stall again.
        Ok(())
    }
}

/// A repeated warning (a corrupt or retimed frame) is logged at most every this often; the
/// ones between go to debug.
const WARNING_EVERY: Duration = Duration::from_secs(5);

/// True when a repeated warning last logged at `last` (None: never) is due again; then
/// `last` becomes now.
fn warning_due(last: &mut Option<Instant>) -> bool {
    let now = Instant::now();
    let due = last.is_none_or(|t| now.duration_since(t) > WARNING_EVERY);
    if due {
        *last = Some(now);
    }
    due
}

impl Camera for FakeCamera {
    fn state(&self) -> &CameraState {
        &self.state
    }

    fn grab(&mut self, dst: &mut RawFrame, timeout: Duration) -> Result<(), CameraError> {
        let _span = tracing::trace_span!("fake_grab").entered();
        if self.unplugged {
            return Err(CameraError::Disconnected(format!(
                "fake device '{}' unplugged (injected)",
                self.state.info.uri
            )));
        }
        if Faults::hits(self.faults.disconnect_every, self.delivered) {
            self.unplugged = true;
            if self.faults.unplugged_ms > 0 {
                unplug(
                    &self.state.info.uri,
                    Instant::now() + Duration::from_millis(self.faults.unplugged_ms),
                );
            }
            tracing::info!(after = self.delivered, "fake device: injected unplug");
            return Err(CameraError::Disconnected(format!(
                "fake device '{}' unplugged (injected after {} frames)",
                self.state.info.uri, self.delivered
            )));
        }
        self.stall(timeout)?;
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
                    // Not cut short by `timeout`: a frame is never delivered before it is due
                    // (the wait is at most MAX_GAP_US).
                    std::thread::sleep(Duration::from_nanos(due - now));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_warning_is_due_first_and_then_once_a_period() {
        let mut last = None;
        assert!(warning_due(&mut last), "never logged: due");
        assert!(!warning_due(&mut last), "just logged: not due");
        last = Some(Instant::now() - WARNING_EVERY - Duration::from_millis(10));
        assert!(warning_due(&mut last), "a period ago: due again");
        assert!(!warning_due(&mut last));
    }

    #[test]
    fn faults_parse_and_refuse_by_name() {
        let f = Faults::parse("disconnect_every=5&stall_every=7&stall_ms=900").unwrap();
        assert_eq!(f.disconnect_every, 5);
        assert_eq!(f.stall_every, 7);
        assert_eq!(f.stall_ms, 900);
        assert_eq!(f.corrupt_every, 0);
        assert_eq!(Faults::parse("").unwrap().stall_ms, 3000);
        let e = Faults::parse("corupt_every=3").unwrap_err();
        assert!(
            e.contains("corupt_every") && e.contains("corrupt_every"),
            "{e}"
        );
        let e = Faults::parse("drop_every=0").unwrap_err();
        assert!(e.contains("drop_every") && e.contains("positive"), "{e}");
        assert!(Faults::parse("drop_every").is_err());
        assert!(Faults::parse("drop_every=x").is_err());
    }
}
