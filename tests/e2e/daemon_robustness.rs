//! Eight clients at once — one reading slowly, one killed with SIGKILL mid-run — never stall
//! or crash the daemon; every frame is processed or counted as dropped. More crashed clients
//! than there are slots leave room for the next.

use crate::common;

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use xtiond::daemon::{Daemon, Options};
use xtiond_client::client::Client;

#[test]
fn eight_clients_one_slow_one_killed() {
    let (ipc, _dir) = common::isolated_ipc("robust");
    let mut cfg = common::live_fixture_config(&ipc);
    // A short queue absorbs scheduling hiccups of a loaded CI machine; drops are still counted.
    cfg.ipc.frame_buffer = 4;
    let frames = 90u64;
    let daemon = common::start_for(cfg, frames);
    let started = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let mut readers = Vec::new();
    let counts: Vec<Arc<AtomicU64>> = (0..7).map(|_| Arc::new(AtomicU64::new(0))).collect();
    for (i, count) in counts.iter().enumerate() {
        let (ipc, stop, count) = (ipc.clone(), stop.clone(), count.clone());
        readers.push(std::thread::spawn(move || {
            let client = common::connected(&ipc, 5);
            while !stop.load(Ordering::SeqCst) {
                if client.wait(Duration::from_millis(100)).unwrap().is_some() {
                    count.fetch_add(1, Ordering::SeqCst);
                    if i == 0 {
                        std::thread::sleep(Duration::from_millis(200)); // the slow one
                    }
                }
            }
        }));
    }
    // The eighth: a separate process, killed mid-run.
    let mut victim = watch_json(&ipc)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(victim.id() as i32, libc::SIGKILL) };
    let _ = victim.wait();
    common::wait_drained(&daemon, started, 30, "daemon stalled");
    let elapsed = started.elapsed().as_secs_f64();
    // A client connecting after the kill still works (dead node cleaned up).
    let late = Client::builder(&ipc).connect().unwrap();
    let _ = late.wait(Duration::from_millis(10)).unwrap();
    stop.store(true, Ordering::SeqCst);
    for r in readers {
        r.join().unwrap();
    }
    let r = daemon.join().unwrap();
    assert_eq!(r.frames_in, frames);
    common::assert_accounted(&r);
    assert_eq!(r.frames_failed, 0);
    // Rates: at 30 fps input, 90 frames take ~3 s; the clients must not slow the grab thread
    // down (no back-pressure from any client), and the pipeline keeps publishing. (The
    // pipeline's own speed in this debug build on a loaded 2-core machine is what the looser
    // output bound allows for; a stalled daemon fails both.)
    let input = r.frames_in as f64 / elapsed;
    assert!(
        input > 20.0,
        "input rate {input:.1} fps with 8 clients ({r:?}, {elapsed:.2} s)"
    );
    let rate = r.frames_processed as f64 / elapsed;
    assert!(
        rate > 10.0,
        "output rate {rate:.1} fps with 8 clients ({r:?}, {elapsed:.2} s)"
    );
    for (i, c) in counts.iter().enumerate().skip(1) {
        let n = c.load(Ordering::SeqCst);
        assert!(
            n as f64 >= 0.8 * r.frames_processed as f64,
            "client {i} got {n} of {}",
            r.frames_processed
        );
    }
    let slow = counts[0].load(Ordering::SeqCst);
    assert!(
        slow >= 5 && slow < r.frames_processed,
        "the slow client reads some, not all: {slow}"
    );
}

/// More crashed clients than the detections service has subscriber slots (16): each `watch`
/// is killed with SIGKILL once it reads, leaving its port behind. Their slots come back (a
/// new node clears dead ones), so the next client still connects and reads, and the daemon
/// never noticed.
#[test]
fn more_crashed_clients_than_slots_leave_room_for_the_next() {
    let (ipc, _dir) = common::isolated_ipc("crashed");
    let daemon = Daemon::start(
        common::live_fixture_config(&ipc),
        Options {
            max_frames: None,
            systemd: false,
        },
    )
    .unwrap();
    let crashes = ipc.max_subscribers + 4;
    for i in 0..crashes {
        let mut victim = watch_json(&ipc)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Wait for its first line: it is connected and reading.
        let mut out = victim.stdout.take().unwrap();
        let mut byte = [0u8; 1];
        let t0 = Instant::now();
        loop {
            match out.read(&mut byte) {
                Ok(1) if byte[0] == b'\n' => break,
                Ok(1) => {}
                _ => {
                    let mut err = String::new();
                    let _ = victim.stderr.take().unwrap().read_to_string(&mut err);
                    panic!("client {i} of {crashes} ended without reading: {err}");
                }
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "client {i} never read"
            );
        }
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(victim.id() as i32, libc::SIGKILL) };
        let _ = victim.wait();
    }
    let late = common::connected(&ipc, 5);
    assert!(late.wait(Duration::from_secs(5)).unwrap().is_some());
    daemon.stop();
    let r = daemon.join().unwrap();
    assert_eq!(r.frames_failed, 0, "{r:?}");
}

/// `xtiond watch --json` against the test's own iceoryx2 setup.
fn watch_json(ipc: &xtiond::config::IpcConfig) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_xtiond"));
    c.args(["watch", "--json", "--prefix", &ipc.prefix, "--ipc-root"])
        .arg(ipc.root.as_ref().unwrap());
    c
}
