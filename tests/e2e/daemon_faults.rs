//! The daemon under faults injected by the fake device (`REC.xrec?faults`): unplug/replug
//! cycles, stalls, a wedged camera, corrupt and dropped frames, a device that stays away.
//! Each test runs the real daemon (grab + pipeline threads, iceoryx2 services) and a client
//! reading detections over iceoryx2, and checks that every fault is counted and recovered
//! from, that frame indices in detections only increase, and that every frame the camera
//! produced is accounted for.

use crate::common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use xtiond::config::{Config, IpcConfig};
use xtiond::daemon::{Daemon, Options, Report};
use xtiond_client::transport::status::{DeviceState, Status};

fn fixture(faults: &str) -> String {
    format!(
        "{}/fixtures/table.xrec?{faults}",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn config(ipc: &IpcConfig, uri: String) -> Config {
    let mut cfg = common::live_config(ipc, &uri);
    cfg.ipc.frame_buffer = 4;
    cfg
}

/// A client in a thread, recording every detections message's frame index, and a status
/// sampler recording every status it sees.
struct Observer {
    stop: Arc<AtomicBool>,
    indices: Arc<Mutex<Vec<u64>>>,
    statuses: Arc<Mutex<Vec<Status>>>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Observer {
    fn start(ipc: &IpcConfig) -> Observer {
        let stop = Arc::new(AtomicBool::new(false));
        let indices = Arc::new(Mutex::new(Vec::new()));
        let statuses = Arc::new(Mutex::new(Vec::new()));
        let mut threads = Vec::new();
        {
            let (ipc, stop, indices) = (ipc.clone(), stop.clone(), indices.clone());
            threads.push(std::thread::spawn(move || {
                let c = common::connected(&ipc, 5);
                while !stop.load(Ordering::SeqCst) {
                    if let Some(d) = c.wait(Duration::from_millis(50)).unwrap() {
                        indices.lock().unwrap().push(d.frame_index);
                    }
                }
            }));
        }
        {
            let (ipc, stop, statuses) = (ipc.clone(), stop.clone(), statuses.clone());
            threads.push(std::thread::spawn(move || {
                let c = common::connected(&ipc, 5);
                while !stop.load(Ordering::SeqCst) {
                    if let Ok(s) = c.status(Duration::from_millis(500)) {
                        statuses.lock().unwrap().push(s);
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }));
        }
        Observer {
            stop,
            indices,
            statuses,
            threads,
        }
    }

    fn finish(self) -> (Vec<u64>, Vec<Status>) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads {
            t.join().unwrap();
        }
        let i = self.indices.lock().unwrap().clone();
        let s = self.statuses.lock().unwrap().clone();
        (i, s)
    }
}

/// Wait until `done(report)` or fail after `secs`.
fn wait_for(daemon: &Daemon, secs: u64, what: &str, done: impl Fn(&Report) -> bool) {
    let t0 = Instant::now();
    loop {
        let r = daemon.report();
        if done(&r) {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "{what} not reached within {secs} s: {r:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The daemon on `cfg` watched by a client until `done(report)` (within `secs`), then stopped:
/// the client's frame indices and statuses, and the daemon's report.
fn observe_until(
    cfg: Config,
    secs: u64,
    what: &str,
    done: impl Fn(&Report) -> bool,
) -> (Vec<u64>, Vec<Status>, Report) {
    let ipc = cfg.ipc.clone();
    let daemon = Daemon::start(cfg, Options::default()).unwrap();
    let obs = Observer::start(&ipc);
    wait_for(&daemon, secs, what, done);
    daemon.stop();
    let (indices, statuses) = obs.finish();
    (indices, statuses, daemon.join().unwrap())
}

/// The daemon on `cfg` for `frames` frames watched by a client until it has drained them
/// (within 60 s), as [`observe_until`].
fn observe_frames(cfg: Config, frames: u64) -> (Vec<u64>, Vec<Status>, Report) {
    let ipc = cfg.ipc.clone();
    let daemon = common::start_for(cfg, frames);
    let obs = Observer::start(&ipc);
    wait_for(&daemon, 60, &format!("{frames} frames"), |_| {
        daemon.drained()
    });
    std::thread::sleep(Duration::from_millis(300));
    let (indices, statuses) = obs.finish();
    (indices, statuses, daemon.join().unwrap())
}

/// Detections' frame indices only increase; every status satisfies the accounting: exactly
/// for what the camera produced, and for the pipeline up to the frames in flight (in its
/// queue, being processed, or overwritten in the queue and not yet noticed: a gap in the
/// sequence numbers is seen at the next frame received); exactly once drained.
fn check(indices: &[u64], statuses: &[Status], r: &Report) {
    assert!(!indices.is_empty(), "the client got no detections");
    for w in indices.windows(2) {
        assert!(w[1] > w[0], "frame index went from {} to {}", w[0], w[1]);
    }
    assert!(!statuses.is_empty());
    for s in statuses {
        assert_eq!(
            s.frames_produced,
            s.frames_in + s.frames_dropped_device + s.frames_corrupt,
            "status {s:?}"
        );
        let done = s.frames_processed + s.frames_dropped_pipeline + s.frames_failed;
        assert!(
            done <= s.frames_in,
            "in {} vs done {done}: {s:?}",
            s.frames_in
        );
    }
    assert_eq!(
        r.frames_processed
            + r.frames_dropped_pipeline
            + r.frames_dropped_device
            + r.frames_failed
            + r.frames_corrupt,
        r.frames_produced(),
        "accounting: {r:?}"
    );
    assert_eq!(r.frames_failed, 0, "{r:?}");
}

#[test]
fn hundred_unplug_replug_cycles_are_each_recovered() {
    let (ipc, _dir) = common::isolated_ipc("unplug");
    // One frame, then the device vanishes; it is reopened after 30 ms (the backoff's cap:
    // about the frame rate), so 101 frames take exactly 100 unplug/replug cycles.
    let mut cfg = config(&ipc, fixture("disconnect_every=1"));
    cfg.camera.reconnect_interval_ms = 30;
    cfg.camera.reconnect_max_ms = 30;
    let (indices, statuses, r) = observe_frames(cfg, 101);
    assert_eq!(r.frames_in, 101, "{r:?}");
    assert_eq!(r.reconnects, 100, "each unplug recovered: {r:?}");
    check(&indices, &statuses, &r);
    // Each reopened fake device starts its recording again at index 0: the daemon's indices
    // go on from the last one instead (0, 1, ..., 100).
    assert_eq!(*indices.last().unwrap(), 100, "{indices:?}");
    assert!(statuses
        .iter()
        .all(|s| s.state() != DeviceState::Ended || s.frames_in == 101));
}

#[test]
fn a_stall_is_detected_and_recovered() {
    let (ipc, _dir) = common::isolated_ipc("stall");
    // Frame 10 comes 1.2 s late; after 0.5 s without a frame the camera counts as stalled.
    let mut cfg = config(&ipc, fixture("stall_every=10&stall_ms=1200"));
    cfg.camera.grab_timeout_ms = 500;
    // Frames 10 and 20 stall; wait until streaming goes on after the first.
    let (indices, statuses, r) = observe_until(cfg, 30, "2 stalls and 15 frames", |r| {
        r.stalls >= 2 && r.frames_in >= 15
    });
    // 1.2 s of stall = 2 timeouts of 0.5 s, and no reopen (that takes 3 in a row).
    assert!(r.stalls >= 2, "{r:?}");
    assert_eq!(r.reconnects, 0, "{r:?}");
    let stalled = statuses
        .iter()
        .position(|s| s.state() == DeviceState::Stalled)
        .expect("a status said stalled");
    assert!(
        statuses[stalled..]
            .iter()
            .any(|s| s.state() == DeviceState::Streaming),
        "streaming again after the stall"
    );
    assert!(statuses[stalled].last_error().contains("stalled"));
    check(&indices, &statuses, &r);
}

#[test]
fn a_wedged_camera_is_reopened() {
    let (ipc, _dir) = common::isolated_ipc("wedged");
    // Frame 5 never comes (100 s); after 3 stalls of 0.3 s the camera is reopened, and the
    // reopened device streams again.
    let mut cfg = config(&ipc, fixture("stall_every=5&stall_ms=100000"));
    cfg.camera.grab_timeout_ms = 300;
    cfg.camera.reconnect_interval_ms = 10;
    let (indices, statuses, r) = observe_until(cfg, 30, "a reopen and 6 frames", |r| {
        r.reconnects >= 1 && r.frames_in >= 6
    });
    assert!(r.stalls >= 3, "{r:?}");
    check(&indices, &statuses, &r);
}

#[test]
fn corrupt_and_dropped_frames_are_counted_and_every_frame_accounted_for() {
    let (ipc, _dir) = common::isolated_ipc("corrupt");
    let cfg = config(&ipc, fixture("corrupt_every=4&drop_every=5"));
    let (indices, statuses, r) = observe_frames(cfg, 45);
    assert_eq!(r.frames_in, 45);
    // Produced frames 4, 8, ... are corrupt; 5, 10, 15, (20 is corrupt), ... dropped.
    let p = r.frames_produced();
    assert_eq!(r.frames_corrupt, p / 4, "{r:?}");
    assert_eq!(
        r.frames_dropped_device,
        (1..=p).filter(|k| k % 5 == 0 && k % 4 != 0).count() as u64,
        "{r:?}"
    );
    assert_eq!(r.reconnects, 0, "a corrupt frame is not an unplug: {r:?}");
    check(&indices, &statuses, &r);
    // Status carries the same counts (the last one read may be a little older).
    let last = statuses.last().unwrap();
    assert!(last.frames_corrupt > 0 && last.frames_corrupt <= r.frames_corrupt);
    assert!(last.frames_produced > 0 && last.frames_produced <= p);
}

#[test]
fn a_device_that_stays_away_is_retried_with_growing_delays() {
    let (ipc, _dir) = common::isolated_ipc("away");
    // After 3 frames the device is unplugged and stays away 1.5 s.
    let mut cfg = config(&ipc, fixture("disconnect_every=3&unplugged_ms=1500"));
    (
        cfg.camera.reconnect_interval_ms,
        cfg.camera.reconnect_max_ms,
    ) = (50, 400);
    let (indices, statuses, r) = observe_until(cfg, 30, "the camera back", |r| {
        r.reconnects >= 1 && r.frames_in >= 4
    });
    let delays: Vec<u32> = statuses
        .iter()
        .filter(|s| s.state() == DeviceState::Disconnected)
        .map(|s| s.reconnect_delay_ms)
        .collect();
    assert!(
        delays.contains(&400),
        "the delay reached its cap: {delays:?}"
    );
    // 1.5 s away: attempts after 50, 100, 200, 400, 400, ... ms.
    assert!((4..=8).contains(&r.reconnects), "{r:?}");
    assert!(
        delays.windows(2).all(|w| w[1] >= w[0]),
        "delays only grow while the device is away: {delays:?}"
    );
    let away = statuses
        .iter()
        .find(|s| s.state() == DeviceState::Disconnected)
        .unwrap();
    assert!(
        away.last_error().contains("unplugged"),
        "{}",
        away.last_error()
    );
    check(&indices, &statuses, &r);
}
