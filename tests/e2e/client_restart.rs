//! A client that stays up across a daemon killed with SIGKILL and started again receives
//! detections within 1 s of the new daemon's first frame, with the new daemon's label table;
//! the new daemon starts despite the dead one's iceoryx2 state (cleaned at start); and a
//! client never sees a label id before its table (`label#N`), however late it connects.

use crate::common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use xtiond::config::{Config, IpcConfig};
use xtiond::daemon::{Daemon, Options};
use xtiond_client::client::Client;

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures");

fn write_config(path: &Path, ipc: &IpcConfig) {
    std::fs::write(
        path,
        format!(
            "[camera]\nuri = \"{FIXTURES}/table.xrec\"\n\n[classify]\nmodel = \"{FIXTURES}/demo.model.json\"\n\n\
             [ipc]\nprefix = \"{}\"\nroot = \"{}\"\n",
            ipc.prefix,
            ipc.root.as_ref().unwrap().display()
        ),
    )
    .unwrap();
}

fn spawn(cfg: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["run", "--config", cfg.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn kill9(child: &mut Child) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    child.wait().unwrap();
}

fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn a_client_receives_again_within_1_s_of_a_restarted_daemons_first_frame() {
    let (ipc, dir) = common::isolated_ipc("restart");
    let cfg = dir.path().join("xtiond.toml");
    write_config(&cfg, &ipc);
    let mut first = spawn(&cfg);
    let client = Client::connect_timeout(&ipc, Duration::from_secs(20)).unwrap();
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
        kill9(&mut first);
        // The client keeps waiting without errors while no daemon runs.
        for _ in 0..3 {
            assert!(client.wait(Duration::from_millis(100)).unwrap().is_none());
        }
        first = spawn(&cfg);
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
    kill9(&mut first);
}

#[test]
fn labels_arrive_before_or_with_the_first_detections() {
    let (ipc, _dir) = common::isolated_ipc("labels-first");
    let mut cfg = Config {
        ipc: ipc.clone(),
        ..Config::default()
    };
    cfg.camera.uri = format!("{FIXTURES}/table.xrec");
    cfg.classify.model = Some(format!("{FIXTURES}/demo.model.json").into());
    let daemon = Daemon::start(cfg, Options::default()).unwrap();
    // Clients connecting at all sorts of moments: right at start, then between frames.
    for i in 0..12 {
        let client = Client::connect_timeout(&ipc, Duration::from_secs(5)).unwrap();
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
    let mut cfg = Config {
        ipc: ipc.clone(),
        ..Config::default()
    };
    cfg.camera.uri = format!("{FIXTURES}/table.xrec");
    cfg.classify.model = Some(format!("{FIXTURES}/demo.model.json").into());
    let daemon = Daemon::start(cfg, Options::default()).unwrap();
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
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("frame"), "run {run}: {text}");
        assert!(!text.contains("label#"), "run {run}: {text}");
    }
    daemon.stop();
    daemon.join().unwrap();
}
