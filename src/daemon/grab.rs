//! The grab thread: camera → loaned shared-memory frame → publish. A stalled camera is
//! counted and waited for; a vanished one is reopened every `camera.reconnect_interval_ms`.

use super::shared::Shared;
use crate::camera::{self, Camera, CameraError};
use crate::transport::frames::FramePublisher;
use crate::transport::status::DeviceState;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

pub fn run(shared: Arc<Shared>) {
    let _span = tracing::info_span!("grab").entered();
    let cfg = shared.config();
    let mut publisher = match FramePublisher::create(&cfg.ipc) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("cannot create the frames service: {e}");
            shared.set_error(&e.to_string());
            shared.set_state(DeviceState::Ended);
            shared.grab_done.store(true, Ordering::SeqCst);
            return;
        }
    };
    let mut camera: Option<Box<dyn Camera>> = None;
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
                match camera::open(&cfg.camera.uri, &cfg.camera) {
                    Ok(c) => {
                        let info = c.info();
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
        let result = publisher.publish_with(|frame| {
            let _s = tracing::trace_span!("camera_grab").entered();
            cam.grab(frame, timeout)?;
            shared.copies.store(frame.header.copies, Ordering::Relaxed);
            Ok::<(), CameraError>(())
        });
        match result {
            Ok(Ok(_seq)) => {
                shared.counters.frames_in.fetch_add(1, Ordering::SeqCst);
                shared.set_state(DeviceState::Streaming);
                let skipped = cam.skipped_frames();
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
