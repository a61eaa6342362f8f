//! The grab thread: camera → loaned shared-memory frame → publish.
//!
//! - A stalled camera (no frame for `camera.grab_timeout_ms`) is counted (`stalls`) and
//!   waited for; after [`STALLS_BEFORE_REOPEN`] stalls in a row it is closed and reopened.
//! - A vanished camera is reopened with exponential backoff: first after
//!   `camera.reconnect_interval_ms`, doubling per failed attempt up to
//!   `camera.reconnect_max_ms`, back to the start once a frame arrives. A camera chosen by
//!   `camera.serial` is looked up by serial at every attempt (it comes back with another URI).
//! - A recording that gives no intact frame in a whole pass ([`CameraError::Unplayable`]) ends
//!   the input, and the daemon's run ends with that error: reopening a file will not heal it.
//! - Corrupt frames are the camera's to skip; the counts it reports (`Camera::counts`: corrupt,
//!   skipped) are added to the daemon's, so that at every moment
//!   produced = published + corrupt + lost by the device.
//! - Frame indices only ever increase, across loops of a recording and across reopens (a
//!   reopened device counts from 0 again): the thread keeps an offset that it raises
//!   whenever an index would not be above the last one published.
//! - The camera is waited on in slices of at most [`GRAB_SLICE`], so a stop request is seen
//!   within that (SIGTERM: the daemon exits within 2 s).
//!
//! Two ways into shared memory:
//! - OpenNI2 devices (an Xtion, `Dummy`, `.oni` files): zero copy. OpenNI2 takes its frame
//!   buffers from a pool of loaned frame samples (`camera::zero_copy`), so a driver that
//!   fills the buffers it is handed writes straight into the sample that is then sent
//!   (`copies = 0`; a split pair costs one copy, `.oni` playback's file driver copies once
//!   itself). If the driver refuses the allocator, the copying path below is used.
//! - Anything else (the `.xrec` fake device): the camera decodes into a loaned sample
//!   (`copies = 1`).

use super::shared::{count_excess, Shared};
use super::thread_cpu_ns;
use crate::camera::openni_camera::OpenNiCamera;
use crate::camera::zero_copy::{PairPool, PlaceError};
use crate::camera::{self, Camera, CameraError, FrameCounts};
use crate::config::CameraConfig;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use xtiond_client::transport::frames::{FramePublisher, FrameSlot, COPY_LOANS};
use xtiond_client::transport::status::DeviceState;
use xtiond_client::transport::IpcError;

/// The longest single wait on the camera (a stop request is noticed between two waits).
pub const GRAB_SLICE: Duration = Duration::from_millis(200);
/// Stalls in a row (each `camera.grab_timeout_ms` without a frame) after which the camera is
/// closed and opened again: a wedged USB device often recovers that way.
pub const STALLS_BEFORE_REOPEN: u32 = 3;

/// Maps each source's frame indices to ones that only increase.
#[derive(Debug, Default)]
pub struct Indices {
    offset: u64,
    last: Option<u64>,
}

impl Indices {
    /// The published index for a source index: the source's, shifted by the offset, raised
    /// past the last one published when it is not above it (a reopened device or a
    /// recording started again). Gaps in a source's indices are kept.
    pub fn map(&mut self, raw: u64) -> u64 {
        let mut i = raw.saturating_add(self.offset);
        if let Some(l) = self.last {
            if i <= l {
                self.offset = self.offset.saturating_add(l + 1 - i);
                i = l + 1;
            }
        }
        self.last = Some(i);
        i
    }
}

/// Reopening delays: `reconnect_interval_ms`, doubled per failed attempt, at most
/// `reconnect_max_ms`.
#[derive(Debug, Default)]
pub struct Backoff {
    next_ms: Option<u64>,
}

impl Backoff {
    /// The delay before the next attempt (and double it for the one after).
    pub fn next(&mut self, cfg: &CameraConfig) -> Duration {
        let max = cfg.reconnect_max_ms.max(1);
        let d = self
            .next_ms
            .unwrap_or(cfg.reconnect_interval_ms)
            .clamp(1, max);
        self.next_ms = Some(d.saturating_mul(2).min(max));
        Duration::from_millis(d)
    }
    /// A frame arrived: the next loss starts from the first delay again.
    pub fn reset(&mut self) {
        self.next_ms = None;
    }
}

/// Whether a changed camera configuration needs the camera reopened (anything read at open).
fn needs_reopen(old: &CameraConfig, new: &CameraConfig) -> bool {
    let strip = |c: &CameraConfig| CameraConfig {
        grab_timeout_ms: 0,
        reconnect_interval_ms: 0,
        reconnect_max_ms: 0,
        ..c.clone()
    };
    strip(old) != strip(new)
}

/// Loaned frames the zero-copy pool may hold (OpenNI2's newest unread frame per stream, the
/// camera's unpaired frames, the drift between the two streams, the frames ready ahead).
const POOL_FRAMES: usize = 24;
/// Frames kept ready past the leading stream's allocations (the grab thread refills once
/// per delivered pair).
const POOL_AHEAD: usize = 8;

/// A camera and how its frames get into shared memory.
enum Source {
    /// The camera fills a loaned sample itself.
    Copying(Box<dyn Camera>),
    /// OpenNI2 writes into pooled samples.
    ZeroCopy(Box<ZeroCopy>),
}

/// An OpenNI2 camera whose streams take their buffers from `pool`. Field order is drop
/// order: the pool is closed (heap buffers only), then the camera is dropped (streams
/// stopped, the driver threads' grace waited, streams destroyed), then the pool's samples
/// are given back.
struct ZeroCopy {
    camera: OpenNiCamera,
    pool: PairPool<FrameSlot>,
    is_file: bool,
}

impl Drop for ZeroCopy {
    fn drop(&mut self) {
        self.pool.close();
        tracing::info!(stats = ?self.pool.stats(), "zero-copy pool closed");
    }
}

impl Source {
    fn camera(&self) -> &dyn Camera {
        match self {
            Source::Copying(c) => c.as_ref(),
            Source::ZeroCopy(z) => &z.camera,
        }
    }
}

/// Whether frames go through the zero-copy pool: OpenNI2 devices and files, unless
/// `camera.zero_copy` is off.
pub fn uses_pool(opts: &CameraConfig) -> bool {
    opts.zero_copy && crate::config::fake_uri(&opts.uri).is_none()
}

/// Frame samples the grab thread may hold loaned at once: the zero-copy pool and the copying
/// path's, or the copying path's alone.
pub fn frame_loans(opts: &CameraConfig) -> usize {
    if uses_pool(opts) {
        POOL_FRAMES + COPY_LOANS
    } else {
        COPY_LOANS
    }
}

fn open_source(opts: &CameraConfig, publisher: &mut FramePublisher) -> Result<Source, CameraError> {
    if !uses_pool(opts) {
        return Ok(Source::Copying(camera::open(&opts.uri, opts)?));
    }
    let mut pool = PairPool::new(POOL_FRAMES, POOL_AHEAD);
    // Ready before the streams start: the first frames land in shared memory too.
    pool.refill(|| publisher.loan_slot().ok());
    let (d, c) = pool.allocators();
    match OpenNiCamera::open_with_allocators(&opts.uri, opts, Some(d), Some(c)) {
        Ok(camera) => {
            let is_file = camera.device().is_file();
            tracing::info!(
                pooled = pool.held(),
                "zero copy: OpenNI2 frame buffers come from shared memory"
            );
            Ok(Source::ZeroCopy(Box::new(ZeroCopy {
                camera,
                pool,
                is_file,
            })))
        }
        Err(CameraError::InUse(uri)) => {
            tracing::warn!("camera '{uri}' is also open elsewhere in this process: copying frames");
            Ok(Source::Copying(Box::new(OpenNiCamera::open(
                &opts.uri, opts,
            )?)))
        }
        Err(CameraError::OpenNi(e)) if e.call == "oniStreamSetFrameBuffersAllocator" => {
            tracing::info!(error = %e, "the driver refuses custom frame buffers: copying frames");
            Ok(Source::Copying(Box::new(OpenNiCamera::open(
                &opts.uri, opts,
            )?)))
        }
        Err(e) => Err(e),
    }
}

/// Grab one pair into shared memory and send it: the frame's sequence number and copies.
/// Grab a frame pair into a loaned sample and send it. `frames_in` counts it just before it
/// is sent (and not if the send fails), so the pipeline can never have processed a frame
/// that `frames_in` does not count yet.
fn grab_and_send(
    source: &mut Source,
    publisher: &mut FramePublisher,
    timeout: Duration,
    indices: &mut Indices,
    frames_in: &AtomicU64,
) -> Result<Result<(u64, u32), CameraError>, IpcError> {
    match source {
        Source::Copying(cam) => {
            let mut copies = 0;
            let mut counted = false;
            let sent = publisher.publish_with(|frame| {
                let _s = tracing::trace_span!("camera_grab").entered();
                cam.grab(frame, timeout)?;
                frame.header.index = indices.map(frame.header.index);
                copies = frame.header.copies;
                frames_in.fetch_add(1, Ordering::SeqCst);
                counted = true;
                Ok::<(), CameraError>(())
            });
            if sent.is_err() && counted {
                frames_in.fetch_sub(1, Ordering::SeqCst);
            }
            Ok(sent?.map(|seq| (seq, copies)))
        }
        Source::ZeroCopy(z) => {
            z.pool.refill(|| publisher.loan_slot().ok());
            let pair = {
                let _s = tracing::trace_span!("camera_grab").entered();
                match z.camera.grab_pair(timeout) {
                    Ok(p) => p,
                    Err(e) => return Ok(Err(e)),
                }
            };
            let mut header = z.camera.header_for(&pair);
            header.index = indices.map(header.index);
            let (slot, mut copies) = match z.pool.place(pair, header, || publisher.loan_slot().ok())
            {
                Ok(x) => x,
                Err(PlaceError::Camera(e)) => return Ok(Err(e)),
                Err(e @ PlaceError::NoFrame) => {
                    return Err(IpcError::Port {
                        service: xtiond_client::transport::frames::SERVICE.into(),
                        message: e.to_string(),
                    })
                }
            };
            if z.is_file {
                // OpenNI2's file player copies each decoded frame into the buffer it got.
                copies = copies.max(1);
                // SAFETY: the slot is ours (not sent) and nobody else writes it any more.
                unsafe { (*slot.as_ptr()).header.copies = copies };
            }
            // SAFETY: `place` wrote the header and the pixels are where the driver or the copy
            // put them; it released OpenNI2's frames, so no driver writes this frame any more
            // (a taken frame is never handed out again).
            frames_in.fetch_add(1, Ordering::SeqCst);
            let seq = unsafe { publisher.send_slot(slot) }.inspect_err(|_| {
                frames_in.fetch_sub(1, Ordering::SeqCst);
            })?;
            z.pool.reclaim();
            Ok(Ok((seq, copies)))
        }
    }
}

/// The counts a camera reports, added to the daemon's as they grow.
#[derive(Default)]
struct Seen(FrameCounts);

impl Seen {
    fn account(&mut self, cam: &dyn Camera, shared: &Shared) {
        let now = cam.counts();
        let c = &shared.counters;
        count_excess(&c.frames_dropped_device, now.skipped, self.0.skipped);
        count_excess(&c.frames_corrupt, now.corrupt, self.0.corrupt);
        self.0.skipped = self.0.skipped.max(now.skipped);
        self.0.corrupt = self.0.corrupt.max(now.corrupt);
    }
}

/// The grab thread. `ready` gets `Ok` once the frames publisher exists (then the camera is
/// opened, and reopened as long as the daemon runs), or the reason it could not be made: the
/// daemon's start then fails.
pub fn run(
    shared: Arc<Shared>,
    ready: std::sync::mpsc::Sender<Result<(), super::DaemonError>>,
) -> Result<(), super::DaemonError> {
    let _span = tracing::info_span!("grab").entered();
    let cpu_start = thread_cpu_ns();
    let cfg = shared.config();
    let loans = frame_loans(&cfg.camera);
    let before = super::resources::segments_in_creation();
    let mut publisher = match FramePublisher::create_with_loans(&cfg.ipc, loans) {
        Ok(p) => p,
        Err(e) => {
            // iceoryx2 leaves a segment it could not map behind, half made: remove it.
            super::resources::remove_new_segments_in_creation(&before);
            shared.set_error(&e.to_string());
            shared.set_state(DeviceState::Ended);
            shared.grab_done.store(true, Ordering::SeqCst);
            let _ = ready.send(Err(e.into()));
            return Ok(());
        }
    };
    let _ = ready.send(Ok(()));
    let mut camera: Option<Source> = None;
    // The camera configuration the open camera was opened with.
    let mut opened_with: Option<CameraConfig> = None;
    let mut seen = Seen::default();
    let mut indices = Indices::default();
    let mut backoff = Backoff::default();
    let mut next_open = Instant::now();
    // Since when no camera has been open (for the log line when it is back).
    let mut lost_at: Option<Instant> = None;
    let mut failed_opens = 0u64;
    // Time spent waiting for a frame from this camera since the last one.
    let mut waited = Duration::ZERO;
    let mut stalls_in_row = 0u32;
    while !shared.stopping() {
        shared
            .grab_heartbeat
            .store(xtiond_client::frame::mono_now_ns(), Ordering::Relaxed);
        if let Some(max) = shared.opts.max_frames {
            if publisher.published() >= max {
                break;
            }
        }
        let cfg = shared.config();
        if camera.is_some()
            && opened_with
                .as_ref()
                .is_some_and(|o| needs_reopen(o, &cfg.camera))
        {
            tracing::info!("camera configuration changed: reopening the camera");
            camera = None;
            lost_at = Some(Instant::now());
            next_open = Instant::now();
        }
        let cam = match camera.as_mut() {
            Some(c) => c,
            None => {
                let now = Instant::now();
                if now < next_open {
                    sleep_unless_stopped(&shared, (next_open - now).min(GRAB_SLICE));
                    continue;
                }
                if lost_at.is_some() {
                    shared.counters.reconnects.fetch_add(1, Ordering::SeqCst);
                }
                match open_source(&cfg.camera, &mut publisher) {
                    Ok(c) => {
                        let info = c.camera().info();
                        tracing::info!(
                            name = %info.name, uri = %info.uri, serial = %info.serial,
                            depth = %format!("{}x{}", info.depth_width, info.depth_height),
                            fps = info.fps, "camera open"
                        );
                        let serial = if info.serial.is_empty() {
                            String::new()
                        } else {
                            format!(" serial {}", info.serial)
                        };
                        shared.set_device(&format!("{} ({}){serial}", info.name, info.uri));
                        shared.set_state(DeviceState::Streaming);
                        shared.reconnect_delay_ms.store(0, Ordering::SeqCst);
                        if let Some(t) = lost_at.take() {
                            tracing::info!(
                                after_ms = t.elapsed().as_millis() as u64,
                                failed_opens,
                                "camera back"
                            );
                        }
                        failed_opens = 0;
                        camera = Some(c);
                        opened_with = Some(cfg.camera.clone());
                        seen = Seen::default();
                        waited = Duration::ZERO;
                        stalls_in_row = 0;
                        continue;
                    }
                    Err(e) => {
                        let e = with_fd_limit(e.to_string());
                        let delay = backoff.next(&cfg.camera);
                        failed_opens += 1;
                        let what = if cfg.camera.serial.is_empty() {
                            format!("'{}'", cfg.camera.uri)
                        } else {
                            format!("with serial '{}'", cfg.camera.serial)
                        };
                        if failed_opens == 1 {
                            tracing::warn!(
                                "cannot open camera {what}: {e}; retrying in {} ms",
                                delay.as_millis()
                            );
                        } else {
                            tracing::debug!(
                                "camera still unavailable: {e}; retrying in {} ms",
                                delay.as_millis()
                            );
                        }
                        shared.set_error(&format!(
                            "cannot open camera {what}: {e} (attempt {failed_opens}, next in {} ms)",
                            delay.as_millis()
                        ));
                        shared.set_state(DeviceState::Disconnected);
                        shared
                            .reconnect_delay_ms
                            .store(delay.as_millis() as u64, Ordering::SeqCst);
                        lost_at.get_or_insert_with(Instant::now);
                        next_open = Instant::now() + delay;
                        continue;
                    }
                }
            }
        };
        let timeout = Duration::from_millis(cfg.camera.grab_timeout_ms);
        let slice = GRAB_SLICE
            .min(timeout.saturating_sub(waited))
            .max(Duration::from_millis(1));
        let result = grab_and_send(
            cam,
            &mut publisher,
            slice,
            &mut indices,
            &shared.counters.frames_in,
        );
        // What the camera skipped counts whatever the outcome (also before a disconnect).
        seen.account(cam.camera(), &shared);
        match result {
            Ok(Ok((_seq, copies))) => {
                shared.copies.store(copies, Ordering::Relaxed);
                shared.set_state(DeviceState::Streaming);
                waited = Duration::ZERO;
                stalls_in_row = 0;
                backoff.reset();
            }
            Ok(Err(CameraError::Timeout(_))) => {
                waited += slice;
                if waited >= timeout {
                    waited = Duration::ZERO;
                    stalls_in_row += 1;
                    shared.counters.stalls.fetch_add(1, Ordering::SeqCst);
                    shared.set_state(DeviceState::Stalled);
                    shared.set_error(&format!("camera stalled: no frame within {timeout:?}"));
                    tracing::warn!("camera stalled: no frame within {timeout:?}");
                    if stalls_in_row >= STALLS_BEFORE_REOPEN {
                        tracing::warn!(
                            "no frame for {} stalls in a row: reopening the camera",
                            stalls_in_row
                        );
                        camera = None;
                        lost_at = Some(Instant::now());
                        next_open = Instant::now() + backoff.next(&cfg.camera);
                    }
                }
            }
            Ok(Err(e @ CameraError::Unplayable { .. })) => {
                // Reopening a file gives the same bytes: end, and say why (the daemon's
                // run ends with this error).
                tracing::error!("{e}; not retrying");
                shared.set_error(&e.to_string());
                shared.set_input_error(&e.to_string());
                shared.set_state(DeviceState::Ended);
                break;
            }
            Ok(Err(CameraError::EndOfStream)) => {
                tracing::info!("end of recording after {} frames", publisher.published());
                shared.set_state(DeviceState::Ended);
                break;
            }
            Ok(Err(e)) => {
                let delay = backoff.next(&cfg.camera);
                tracing::warn!("camera lost: {e}; reopening in {} ms", delay.as_millis());
                shared.set_error(&e.to_string());
                shared.set_state(DeviceState::Disconnected);
                shared
                    .reconnect_delay_ms
                    .store(delay.as_millis() as u64, Ordering::SeqCst);
                camera = None;
                lost_at = Some(Instant::now());
                next_open = Instant::now() + delay;
            }
            Err(e) => {
                tracing::error!("publishing a frame failed: {e}");
                shared.set_error(&e.to_string());
                sleep_unless_stopped(&shared, Duration::from_millis(10));
            }
        }
    }
    // Release the device before saying we are done (SIGTERM: the device is free on exit).
    drop(camera);
    let n = publisher.published();
    tracing::info!(
        frames = n,
        zero_copy = uses_pool(&cfg.camera),
        cpu_us_per_frame =
            (n > 0).then(|| (thread_cpu_ns() - cpu_start) as f64 / 1000.0 / n as f64),
        "grab thread done"
    );
    if shared.device_state.load(Ordering::SeqCst) == DeviceState::Streaming as u32 {
        shared.set_state(DeviceState::Ended);
    }
    shared.grab_done.store(true, Ordering::SeqCst);
    Ok(())
}

/// An error, with "too many open files (limit N)" when the process is out of descriptors
/// (a camera that cannot be opened for that reason is no camera fault).
fn with_fd_limit(e: String) -> String {
    match xtiond_client::transport::fd_limit_reached() {
        Some(limit) => format!("{e}: too many open files (limit {limit})"),
        None => e,
    }
}

fn sleep_unless_stopped(shared: &Shared, d: Duration) {
    let end = std::time::Instant::now() + d;
    while !shared.stopping() && std::time::Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10).min(d));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_only_increase_and_keep_gaps() {
        let mut m = Indices::default();
        let out: Vec<u64> = [5, 6, 8, 9, 0, 1, 2, 9, 3]
            .iter()
            .map(|&i| m.map(i))
            .collect();
        // 8 after 6: the source lost frame 7 (kept); 0 after 9: a reopened source.
        assert_eq!(out, vec![5, 6, 8, 9, 10, 11, 12, 19, 20]);
    }

    #[test]
    fn backoff_doubles_up_to_the_cap_and_resets() {
        let cfg = CameraConfig {
            reconnect_interval_ms: 100,
            reconnect_max_ms: 1000,
            ..CameraConfig::default()
        };
        let mut b = Backoff::default();
        let ms: Vec<u128> = (0..6).map(|_| b.next(&cfg).as_millis()).collect();
        assert_eq!(ms, vec![100, 200, 400, 800, 1000, 1000]);
        b.reset();
        assert_eq!(b.next(&cfg).as_millis(), 100);
    }

    #[test]
    fn only_settings_read_at_open_reopen_the_camera() {
        let a = CameraConfig::default();
        let mut b = a.clone();
        b.grab_timeout_ms = 10;
        b.reconnect_max_ms = 99_000;
        assert!(!needs_reopen(&a, &b));
        b.uri = "other.xrec".into();
        assert!(needs_reopen(&a, &b));
    }
}
