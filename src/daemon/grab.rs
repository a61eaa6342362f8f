//! The grab thread: camera → loaned shared-memory frame → publish. A stalled camera is
//! counted and waited for; a vanished one is reopened every `camera.reconnect_interval_ms`.
//!
//! Two ways into shared memory:
//! - OpenNI2 devices (an Xtion, `Dummy`, `.oni` files): zero copy. OpenNI2 takes its frame
//!   buffers from a pool of loaned frame samples (`camera::zero_copy`), so a driver that
//!   fills the buffers it is handed writes straight into the sample that is then sent
//!   (`copies = 0`; a split pair costs one copy, `.oni` playback's file driver copies once
//!   itself). If the driver refuses the allocator, the copying path below is used.
//! - Anything else (the `.xrec` fake device): the camera decodes into a loaned sample
//!   (`copies = 1`).

use super::shared::Shared;
use crate::camera::device::OpenNiCamera;
use crate::camera::zero_copy::{PairPool, PlaceError};
use crate::camera::{self, Camera, CameraError};
use crate::config::CameraConfig;
use crate::transport::frames::{FramePublisher, FrameSlot, COPY_LOANS};
use crate::transport::status::DeviceState;
use crate::transport::IpcError;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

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
fn uses_pool(opts: &CameraConfig) -> bool {
    opts.zero_copy && !opts.uri.ends_with(".xrec")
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
fn grab_and_send(
    source: &mut Source,
    publisher: &mut FramePublisher,
    timeout: Duration,
) -> Result<Result<(u64, u32), CameraError>, IpcError> {
    match source {
        Source::Copying(cam) => {
            let mut copies = 0;
            Ok(publisher
                .publish_with(|frame| {
                    let _s = tracing::trace_span!("camera_grab").entered();
                    cam.grab(frame, timeout)?;
                    copies = frame.header.copies;
                    Ok::<(), CameraError>(())
                })?
                .map(|seq| (seq, copies)))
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
            let header = z.camera.header_for(&pair);
            let (slot, mut copies) = match z.pool.place(pair, header, || publisher.loan_slot().ok())
            {
                Ok(x) => x,
                Err(PlaceError::Camera(e)) => return Ok(Err(e)),
                Err(e @ PlaceError::NoFrame) => {
                    return Err(IpcError::Port {
                        service: crate::transport::frames::SERVICE.into(),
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
            let seq = unsafe { publisher.send_slot(slot) }?;
            z.pool.reclaim();
            Ok(Ok((seq, copies)))
        }
    }
}

/// CPU time this thread has used, ns.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

pub fn run(shared: Arc<Shared>) {
    let _span = tracing::info_span!("grab").entered();
    let cpu_start = thread_cpu_ns();
    let cfg = shared.config();
    let loans = if uses_pool(&cfg.camera) {
        POOL_FRAMES + COPY_LOANS
    } else {
        COPY_LOANS
    };
    let mut publisher = match FramePublisher::create_with_loans(&cfg.ipc, loans) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("cannot create the frames service: {e}");
            shared.set_error(&e.to_string());
            shared.set_state(DeviceState::Ended);
            shared.grab_done.store(true, Ordering::SeqCst);
            return;
        }
    };
    let mut camera: Option<Source> = None;
    let mut last_skipped = 0u64;
    while !shared.stopping() {
        shared
            .grab_heartbeat
            .store(crate::frame::mono_now_ns(), Ordering::Relaxed);
        if let Some(max) = shared.opts.max_frames {
            if publisher.published() >= max {
                break;
            }
        }
        let cam = match camera.as_mut() {
            Some(c) => c,
            None => {
                let cfg = shared.config();
                match open_source(&cfg.camera, &mut publisher) {
                    Ok(c) => {
                        let info = c.camera().info();
                        tracing::info!(
                            name = %info.name, uri = %info.uri, depth = %format!("{}x{}", info.depth_width, info.depth_height),
                            fps = info.fps, "camera open"
                        );
                        shared.set_device(&format!("{} ({})", info.name, info.uri));
                        shared.set_state(DeviceState::Streaming);
                        camera = Some(c);
                        last_skipped = 0;
                        continue;
                    }
                    Err(e) => {
                        if shared.counters.reconnects.load(Ordering::SeqCst) == 0
                            && publisher.published() == 0
                        {
                            tracing::warn!("cannot open camera '{}': {e}", cfg.camera.uri);
                        } else {
                            tracing::debug!("camera still unavailable: {e}");
                        }
                        shared.set_error(&e.to_string());
                        shared.set_state(DeviceState::Disconnected);
                        sleep_unless_stopped(
                            &shared,
                            Duration::from_millis(cfg.camera.reconnect_interval_ms),
                        );
                        shared.counters.reconnects.fetch_add(1, Ordering::SeqCst);
                        continue;
                    }
                }
            }
        };
        let timeout = Duration::from_millis(shared.config().camera.grab_timeout_ms);
        let result = grab_and_send(cam, &mut publisher, timeout);
        match result {
            Ok(Ok((_seq, copies))) => {
                shared.copies.store(copies, Ordering::Relaxed);
                shared.counters.frames_in.fetch_add(1, Ordering::SeqCst);
                shared.set_state(DeviceState::Streaming);
                let skipped = cam.camera().skipped_frames();
                if skipped > last_skipped {
                    shared
                        .counters
                        .frames_dropped_device
                        .fetch_add(skipped - last_skipped, Ordering::SeqCst);
                    last_skipped = skipped;
                }
            }
            Ok(Err(CameraError::Timeout(t))) => {
                shared.counters.stalls.fetch_add(1, Ordering::SeqCst);
                shared.set_state(DeviceState::Stalled);
                shared.set_error(&format!("camera stalled: no frame within {t:?}"));
                tracing::warn!("camera stalled: no frame within {t:?}");
            }
            Ok(Err(CameraError::EndOfStream)) => {
                tracing::info!("end of recording after {} frames", publisher.published());
                shared.set_state(DeviceState::Ended);
                break;
            }
            Ok(Err(e)) => {
                tracing::warn!(
                    "camera lost: {e}; reopening every {} ms",
                    shared.config().camera.reconnect_interval_ms
                );
                shared.set_error(&e.to_string());
                shared.set_state(DeviceState::Disconnected);
                camera = None;
            }
            Err(e) => {
                tracing::error!("publishing a frame failed: {e}");
                shared.set_error(&e.to_string());
                sleep_unless_stopped(&shared, Duration::from_millis(10));
            }
        }
    }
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
}

fn sleep_unless_stopped(shared: &Shared, d: Duration) {
    let end = std::time::Instant::now() + d;
    while !shared.stopping() && std::time::Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10).min(d));
    }
}
