//! A client that stays up across a daemon killed with SIGKILL and started again receives
//! detections within 1 s of the new daemon's first frame, with the new daemon's label table;
//! the new daemon starts despite the dead one's iceoryx2 state (cleaned at start); a client
//! never sees a label id before its table (`label#N`), however late it connects. And the
//! client's own view of the daemon: killed → gone (its process dead) within the silence,
//! started again → back, restarted with the new pid, label names from the new daemon's table
//! (another model: other names under the same table version); stopped (SIGSTOP) → gone after
//! exactly the silence, continued → back, not restarted; terminated → gone (stopped) at once.

use crate::common;

use super::daemon_process::{model_classes, spawn_demo, write_config, DaemonProcess};
use std::process::Command;
use std::time::{Duration, Instant};

use xtiond::daemon::{Daemon, Options};
use xtiond_client::client::{Client, DaemonState, Event, GoneReason};

fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn a_client_receives_again_within_1_s_of_a_restarted_daemons_first_frame() {
    let (ipc, _dir, cfg, mut first) = spawn_demo("restart");
    let client = common::connected(&ipc, 20);
    let t0 = Instant::now();
    let mut before = 0;
    while before < 10 {
        if client.wait(Duration::from_millis(200)).unwrap().is_some() {
            before += 1;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "first daemon sent nothing"
        );
    }
    for round in 0..2 {
        first.kill9();
        // What the daemon sent before it died is still delivered; then the client keeps
        // waiting without errors while no daemon runs.
        while client.wait(Duration::ZERO).unwrap().is_some() {}
        for _ in 0..3 {
            assert!(client.wait(Duration::from_millis(100)).unwrap().is_none());
        }
        first = DaemonProcess::spawn(&cfg);
        let t1 = Instant::now();
        let d = loop {
            if let Some(d) = client.wait(Duration::from_millis(100)).unwrap() {
                break d;
            }
            assert!(
                t1.elapsed() < Duration::from_secs(30),
                "round {round}: nothing from the restarted daemon"
            );
        };
        let received = wall_ns();
        // The new daemon's first frame was grabbed `sequence` frames (30 fps) before this one.
        let first_frame = d.grab_time_ns.saturating_sub(d.sequence * 33_333_333);
        let after = Duration::from_nanos(received.saturating_sub(first_frame));
        eprintln!(
            "round {round}: received sequence {} {after:?} after the new daemon's first frame \
             ({:?} after the restart)",
            d.sequence,
            t1.elapsed()
        );
        assert!(
            after < Duration::from_secs(1),
            "round {round}: {after:?} after the first frame (sequence {})",
            d.sequence
        );
        // The new daemon's label table, not label#N.
        for o in d.objects() {
            assert!(
                !client.label_name(o.label_id).starts_with("label#"),
                "{o:?}"
            );
        }
        assert!(!client.labels().is_empty());
    }
    first.kill9();
}

#[test]
fn labels_arrive_before_or_with_the_first_detections() {
    let (ipc, _dir) = common::isolated_ipc("labels-first");
    let daemon = Daemon::start(common::demo_config(ipc.clone()), Options::default()).unwrap();
    // Clients connecting at all sorts of moments: right at start, then between frames.
    for i in 0..12 {
        let client = common::connected(&ipc, 5);
        let t0 = Instant::now();
        let d = loop {
            if let Some(d) = client.wait(Duration::from_millis(200)).unwrap() {
                if d.num_objects > 0 {
                    break d;
                }
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "client {i}: no objects"
            );
        };
        for o in d.objects() {
            let name = client.label_name(o.label_id);
            assert!(!name.starts_with("label#"), "client {i}: {name} for {o:?}");
        }
        drop(client);
        std::thread::sleep(Duration::from_millis(7 * i));
    }
    daemon.stop();
    daemon.join().unwrap();
}

#[test]
fn watch_never_prints_an_unresolved_label() {
    let (ipc, _dir) = common::isolated_ipc("watch-labels");
    let daemon = Daemon::start(common::demo_config(ipc.clone()), Options::default()).unwrap();
    use common::OutputWithin;
    for run in 0..4 {
        let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
            .args([
                "watch",
                "--count",
                "3",
                "--prefix",
                &ipc.prefix,
                "--ipc-root",
                ipc.root.as_ref().unwrap().to_str().unwrap(),
            ])
            .output_within(60)
            .unwrap();
        let text = common::ok_text(&out, "xtiond watch");
        assert!(text.contains("frame"), "run {run}: {text}");
        assert!(!text.contains("label#"), "run {run}: {text}");
    }
    daemon.stop();
    daemon.join().unwrap();
}

/// The next event, within `timeout` (panics naming `what` otherwise).
fn next_event(client: &Client, what: &str, timeout: Duration) -> Event {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if let Some(e) = client.next(left.min(Duration::from_millis(200))).unwrap() {
            return e;
        }
        assert!(
            Instant::now() < deadline,
            "{what}: nothing within {timeout:?}"
        );
    }
}

/// Detections with objects whose labels resolve (the daemon is up and classifying).
fn until_classified(client: &Client, what: &str) {
    let t0 = Instant::now();
    loop {
        if let Event::Detections(d) = next_event(client, what, Duration::from_secs(30)) {
            if d.objects().iter().any(|o| o.label_id >= 0) {
                return;
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "{what}: no classified object"
        );
    }
}

/// From now, the next event other than detections (within `within`) and how long it took;
/// printed, saying it came after `what`.
fn gone_after(client: &Client, within: Duration, what: &str) -> (Event, Duration) {
    let t0 = Instant::now();
    let gone = next_non_detections(client, "gone", within);
    let after = t0.elapsed();
    eprintln!("gone {after:?} after {what}: {gone:?}");
    (gone, after)
}

/// Why the daemon is gone, if `e` says it is.
fn gone_reason(e: &Event) -> Option<GoneReason> {
    match e {
        Event::Gone { reason, .. } => Some(*reason),
        _ => None,
    }
}

/// A client that calls the daemon gone after `silence`, once the daemon is classifying.
fn classifying_client(ipc: &xtiond::config::IpcConfig, silence: Duration, what: &str) -> Client {
    let client = Client::builder(ipc)
        .silence(silence)
        .wait_for_daemon(Duration::from_secs(20))
        .connect()
        .unwrap();
    until_classified(&client, what);
    client
}

/// The next event other than detections, within `timeout` of each event.
fn next_non_detections(client: &Client, what: &str, timeout: Duration) -> Event {
    loop {
        match next_event(client, what, timeout) {
            Event::Detections(_) => continue,
            e => break e,
        }
    }
}

#[test]
fn a_killed_daemon_is_gone_at_once_and_a_new_one_followed_with_its_own_labels() {
    let (ipc, dir) = common::isolated_ipc("gone-died");
    let demo = write_config(dir.path(), &ipc, "demo.model.json");
    // Another model: other names, the same table version (1) in both daemons.
    let atwork = write_config(dir.path(), &ipc, "default.model.json");
    let first = DaemonProcess::spawn(&demo);
    // A silence long enough that only iceoryx2's view of the dead process can be the reason.
    let silence = Duration::from_secs(5);
    let client = classifying_client(&ipc, silence, "first daemon");
    assert_eq!(client.labels(), model_classes("demo.model.json"));
    assert_eq!(
        client.status(Duration::from_secs(5)).unwrap().pid,
        first.pid()
    );
    assert_eq!(client.daemon_pid(), Some(first.pid()));
    let first_pid = first.pid();
    first.kill9();
    let (gone, after) = gone_after(&client, silence + Duration::from_secs(2), "the SIGKILL");
    assert_eq!(gone_reason(&gone), Some(GoneReason::Died), "{gone:?}");
    assert!(after < silence, "{after:?}");
    assert_eq!(client.daemon_state(), DaemonState::Gone(GoneReason::Died));
    // Nothing more while no daemon runs.
    assert!(client.next(Duration::from_millis(300)).unwrap().is_none());

    let second = DaemonProcess::spawn(&atwork);
    let started = Instant::now();
    let atwork_names = model_classes("default.model.json");
    let (mut back, mut restarted, mut detections) = (false, None, 0);
    while !(back && restarted.is_some() && detections >= 10) {
        match next_event(&client, "the second daemon", Duration::from_secs(30)) {
            Event::Back => {
                assert!(!back && detections == 0, "back once, before any detections");
                back = true;
            }
            Event::Restarted { pid } => {
                assert!(back && restarted.is_none(), "restarted once, after back");
                restarted = Some(pid);
            }
            Event::Detections(d) => {
                assert!(back, "detections of the new daemon come after back");
                // From the first message on: the new daemon's table, not the old one that has
                // the same version.
                assert_eq!(client.labels(), atwork_names, "sequence {}", d.sequence);
                for o in d.objects().iter().filter(|o| o.label_id >= 0) {
                    let name = client.label_name(o.label_id);
                    assert!(atwork_names.contains(&name), "{name} for {o:?}");
                }
                detections += 1;
            }
            e => panic!("unexpected {e:?}"),
        }
    }
    eprintln!(
        "back and restarted {:?} after the new daemon's start",
        started.elapsed()
    );
    assert_eq!(restarted, Some(second.pid()));
    assert_ne!(second.pid(), first_pid);
    assert_eq!(client.daemon_state(), DaemonState::Up);
    second.kill9();
}

#[test]
fn a_stopped_daemon_is_gone_after_the_silence_and_back_when_it_continues() {
    let (ipc, _dir, _cfg, daemon) = spawn_demo("gone-silent");
    let silence = Duration::from_millis(1500);
    let client = classifying_client(&ipc, silence, "daemon");
    // Drain what is queued, then stop the daemon (its process stays alive: only the silence
    // can tell).
    while client.next(Duration::ZERO).unwrap().is_some() {}
    daemon.signal(libc::SIGSTOP);
    let (gone, after) = gone_after(&client, silence + Duration::from_secs(3), "the SIGSTOP");
    let Event::Gone { reason, silent_for } = gone else {
        panic!("{gone:?}")
    };
    assert_eq!(reason, GoneReason::Silent);
    assert!(silent_for >= silence, "{silent_for:?}");
    // The last message came at most one status period before the stop.
    assert!(after + Duration::from_millis(250) >= silence, "{after:?}");
    assert!(after <= silence + Duration::from_millis(1500), "{after:?}");
    daemon.signal(libc::SIGCONT);
    let e = next_event(&client, "back", Duration::from_secs(10));
    assert!(matches!(e, Event::Back), "{e:?}");
    // The same daemon: no restart, the same labels.
    for _ in 0..10 {
        match next_event(&client, "detections", Duration::from_secs(10)) {
            Event::Detections(d) => {
                for o in d.objects() {
                    assert!(
                        !client.label_name(o.label_id).starts_with("label#"),
                        "{o:?}"
                    );
                }
            }
            e => panic!("unexpected {e:?}"),
        }
    }
    assert_eq!(client.daemon_pid(), Some(daemon.pid()));
    assert_eq!(client.labels(), model_classes("demo.model.json"));
    daemon.kill9();
}

#[test]
fn a_terminated_daemon_is_gone_at_once() {
    let silence = Duration::from_secs(5);
    let (ipc, _dir, _cfg, daemon) = spawn_demo("gone-stopped");
    let client = classifying_client(&ipc, silence, "daemon");
    daemon.signal(libc::SIGTERM);
    assert!(daemon.wait(Duration::from_secs(10)).success());
    let (gone, after) = gone_after(
        &client,
        silence + Duration::from_secs(2),
        "the daemon exited",
    );
    assert_eq!(gone_reason(&gone), Some(GoneReason::Stopped), "{gone:?}");
    assert!(after < Duration::from_secs(2), "{after:?}");
}
