//! Local processes that subscribe to the raw frames and never give a sample back (each holds
//! every sample its queue and its borrow limit allow) cannot starve the daemon: the camera's
//! frames keep coming at its rate, every frame is processed or counted as dropped, and
//! a reader that comes while they hold still gets fresh frames.

use crate::common;

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use xtiond_client::transport::frames::FrameSubscriber;

#[test]
fn frame_hoarders_cannot_starve_the_daemon() {
    let (ipc, _dir) = common::isolated_ipc("hoard");
    let cfg = common::live_fixture_config(&ipc);
    let frames = 90u64;
    let daemon = common::start_for(cfg.clone(), frames);
    let started = Instant::now();
    // Every subscriber slot but the pipeline's own and one spare.
    let hoarders = ipc.max_subscribers - 2;
    let stop = Arc::new(AtomicBool::new(false));
    let held_total = Arc::new(AtomicUsize::new(0));
    let mut threads = Vec::new();
    for i in 0..hoarders {
        let (ipc, stop, held_total) = (ipc.clone(), stop.clone(), held_total.clone());
        threads.push(std::thread::spawn(move || {
            let deadline = Instant::now() + Duration::from_secs(10);
            let sub = loop {
                match FrameSubscriber::open(&ipc, &format!("hoarder-{i}")) {
                    Ok(s) => break s,
                    Err(e) if Instant::now() > deadline => panic!("hoarder {i}: {e}"),
                    Err(_) => std::thread::sleep(Duration::from_millis(20)),
                }
            };
            let mut held = Vec::new();
            // Take until the borrow limit refuses, then hold everything (and leave the queue
            // full) until told to stop.
            while !stop.load(Ordering::SeqCst) {
                match sub.try_receive() {
                    Ok(Some(s)) => {
                        held.push(s);
                        held_total.fetch_add(1, Ordering::SeqCst);
                    }
                    Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                    Err(_) => std::thread::sleep(Duration::from_millis(50)),
                }
            }
            held.len()
        }));
    }
    // Once every hoarder holds its limit, the spare slot's reader still gets new frames.
    let full = hoarders * (cfg.ipc.frame_buffer + 1);
    while held_total.load(Ordering::SeqCst) < full {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "hoarders never filled up"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let late = FrameSubscriber::open(&ipc, "late-reader").unwrap();
    let mut fresh = 0;
    let until = Instant::now() + Duration::from_secs(5);
    while fresh < 3 && Instant::now() < until {
        if late
            .receive_timeout(Duration::from_millis(500))
            .unwrap()
            .is_some()
        {
            fresh += 1;
        }
    }
    assert_eq!(
        fresh, 3,
        "the late reader got {fresh} frames while the hoarders held theirs"
    );
    drop(late);
    common::wait_drained(
        &daemon,
        started,
        40,
        &format!("daemon stalled with {hoarders} hoarders"),
    );
    let elapsed = started.elapsed().as_secs_f64();
    let held: usize = held_total.load(Ordering::SeqCst);
    stop.store(true, Ordering::SeqCst);
    let per: Vec<usize> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    let r = daemon.join().unwrap();
    assert!(
        per.iter().all(|&n| n > cfg.ipc.frame_buffer),
        "every hoarder held more than a queue's worth: {per:?}"
    );
    assert!(held > hoarders * cfg.ipc.frame_buffer, "held {held}");
    assert_eq!(r.frames_in, frames, "{r:?}");
    common::assert_accounted(&r);
    assert_eq!(r.frames_failed, 0, "{r:?}");
    let input = r.frames_in as f64 / elapsed;
    assert!(
        input > 20.0,
        "input {input:.1} fps with {hoarders} hoarders ({r:?})"
    );
    eprintln!("hoarders {per:?}; {r:?}; {elapsed:.2} s");
}
