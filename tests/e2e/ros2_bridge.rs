//! The ROS 2 bridge (`xtiond-ros2`, crate `ros2/`) read by an independent DDS implementation:
//! Eclipse Cyclone DDS's Python binding with the ROS 2 message types written from their
//! `.msg` definitions (`ros2/tests/cyclone/reader.py`). The daemon plays the demo recording,
//! the bridge republishes, and every field Cyclone reads is compared with what `xtiond watch
//! --json` prints for the same frames; markers, transforms and status too
//! (`ros2_fields.rs`). Then the bridge is left running while the daemon is stopped and
//! started again.
//!
//! Everything stays on this machine: the bridge with `ros2.networks = ["127.0.0.1"]`, Cyclone
//! on `lo` without multicast, each test in a DDS domain of its own. Skips, saying why, without
//! python3 and its `cyclonedds` module (`.ci/run` installs it). Needs the bridge built
//! (`cargo test --workspace` builds it; alone: `cargo build -p xtiond-ros2`).

use super::daemon_process::{DaemonProcess, LineReader, FIXTURES};
use super::ros2_fields;
use crate::common;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use xtiond::config::IpcConfig;
use xtiond_client::client::Event;

/// Why Cyclone cannot be used here, if it cannot.
pub fn cyclone_missing() -> Option<String> {
    match Command::new("python3")
        .args(["-c", "import cyclonedds.domain"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
    {
        Ok(s) if s.success() => None,
        Ok(_) => Some("python3 has no `cyclonedds` module (pip install cyclonedds)".into()),
        Err(e) => Some(format!("python3 cannot be run: {e}")),
    }
}

/// The bridge binary beside the daemon's.
pub fn bridge_bin() -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_xtiond")).with_file_name("xtiond-ros2");
    assert!(
        p.exists(),
        "{} is missing: build it (`cargo build -p xtiond-ros2`; `cargo test --workspace` does)",
        p.display()
    );
    p
}

/// A DDS domain for this test process and `slot`, away from the default 0 and from other
/// test runs' (by pid).
pub fn domain(slot: u16) -> u16 {
    100 + ((std::process::id() % 60) as u16) * 2 + slot
}

/// One test's setup: its iceoryx2 root and prefix, ROS 2 namespace, domain, config file.
pub struct Setup {
    pub ipc: IpcConfig,
    pub dir: tempfile::TempDir,
    pub config: PathBuf,
    pub ns: String,
    pub domain: u16,
}

impl Setup {
    /// The demo recording with the demo model, `extra` TOML appended (sections `[output]`
    /// and `[ros2]` are written here; `extra` may add keys to `[output]` only through its
    /// own lines placed before them).
    pub fn new(tag: &str, slot: u16, output: &str) -> Setup {
        let (ipc, dir) = common::isolated_ipc(tag);
        let ns = format!("t{}_{tag}", std::process::id());
        let domain = domain(slot);
        let config = dir.path().join("xtiond.toml");
        std::fs::write(
            &config,
            format!(
                "[camera]\nuri = \"{FIXTURES}/table.xrec\"\n\n[classify]\nmodel = \"{FIXTURES}/demo.model.json\"\n\
                 pose_model = \"{FIXTURES}/cph.model.json\"\n\n[ipc]\nprefix = \"{}\"\nroot = \"{}\"\n\n\
                 [output]\n{output}\n\n[ros2]\nnamespace = \"{ns}\"\ndomain_id = {domain}\n\
                 networks = [\"127.0.0.1\"]\n",
                ipc.prefix,
                ipc.root.as_ref().unwrap().display()
            ),
        )
        .unwrap();
        Setup {
            ipc,
            dir,
            config,
            ns,
            domain,
        }
    }

    /// The Cyclone reader of `kinds` (detections, markers, status, tf_static, tf), ready.
    pub fn reader(&self, kinds: &[&str]) -> LineReader {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/ros2/tests/cyclone/reader.py");
        let mut cmd = Command::new("python3");
        cmd.args([
            script,
            "--domain",
            &self.domain.to_string(),
            "--seconds",
            "60",
        ]);
        for k in kinds {
            let topic = match *k {
                "tf_static" | "tf" => format!("rt/{k}"),
                _ => format!("rt/{}/{k}", self.ns),
            };
            cmd.args(["--topic", &format!("{k}={topic}")]);
        }
        let mut r = LineReader::spawn(&mut cmd);
        r.expect("the Cyclone reader ready", Duration::from_secs(20), |l| {
            l.contains("\"ready\"")
        });
        r
    }

    pub fn bridge(&self) -> Bridge {
        let log = self.dir.path().join("bridge.log");
        let child = Command::new(bridge_bin())
            .args(["--config", self.config.to_str().unwrap()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        Bridge { child, log }
    }

    /// `xtiond watch --json` for `count` frames.
    pub fn watch(&self, count: u32) -> LineReader {
        LineReader::spawn(Command::new(env!("CARGO_BIN_EXE_xtiond")).args([
            "watch",
            "--json",
            "--count",
            &count.to_string(),
            "--timeout",
            "20",
            "--config",
            self.config.to_str().unwrap(),
        ]))
    }
}

/// The bridge process (its log in the test's directory), killed when dropped.
pub struct Bridge {
    child: Child,
    log: PathBuf,
}

impl Bridge {
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Still running (it must never exit by itself while the daemon comes and goes).
    pub fn running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    pub fn stop(mut self) -> String {
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(5);
        while self.child.try_wait().unwrap().is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.log()
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Cyclone's samples of `topic` from the reader's lines: (receive wall clock ns, message).
pub fn samples(lines: &[String], topic: &str) -> Vec<(u64, Value)> {
    lines
        .iter()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["topic"] == topic)
        .map(|v| (v["recv_ns"].as_u64().unwrap(), v["msg"].clone()))
        .collect()
}

/// A header's stamp in ns.
pub fn stamp_ns(header: &Value) -> u64 {
    header["stamp"]["sec"].as_u64().unwrap() * 1_000_000_000
        + header["stamp"]["nanosec"].as_u64().unwrap()
}

/// The daemon on the demo recording, the bridge, Cyclone and `xtiond watch`: 150 frames, the
/// first ones in the camera frame, then (`xtiond set output.frame=table`) in the table frame.
/// Every detection field, the markers, `/tf_static`, `/tf` and the status are compared
/// (`ros2_fields`); at the end the daemon stops, and the bridge deletes its markers and says
/// so on its status.
#[test]
fn cyclone_reads_every_field_watch_prints() {
    if let Some(why) = cyclone_missing() {
        eprintln!("SKIP: {why}");
        return;
    }
    // The camera looking straight down from 0.9 m above the base (180° about x).
    let base = [0.05, -0.1, 0.9, 1.0, 0.0, 0.0, 0.0];
    let s = Setup::new("r2f", 0, &format!("base_from_camera = {base:?}"));
    let mut reader = s.reader(&["detections", "markers", "status", "tf_static", "tf"]);
    let bridge = s.bridge();
    let daemon = DaemonProcess::spawn(&s.config);
    let mut watch = s.watch(150);
    for _ in 0..45 {
        watch.expect("a frame from watch", Duration::from_secs(20), |l| {
            l.starts_with('{')
        });
    }
    let set = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([
            "set",
            "--config",
            s.config.to_str().unwrap(),
            "output.frame=table",
        ])
        .output()
        .unwrap();
    common::assert_ok(&set, "xtiond set");
    let (watched, status) = watch.finish(Duration::from_secs(30));
    assert!(status.success(), "watch: {status}");
    // The last frames' way through DDS, then the daemon stops.
    std::thread::sleep(Duration::from_millis(500));
    let stopped_at = xtiond_client::frame::wall_now_ns();
    daemon.signal(libc::SIGTERM);
    daemon.wait(Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(1500));
    reader.poll();
    let lines = std::mem::take(&mut reader.seen);
    drop(reader);
    let log = bridge.stop();
    let frames: Vec<Value> = watched
        .iter()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let report = ros2_fields::compare(&frames, &lines, &base, stopped_at, &s.ipc.prefix);
    assert!(
        report.is_empty(),
        "{} mismatches between Cyclone and xtiond watch:\n{}\nbridge log (tail):\n{}",
        report.len(),
        report
            .iter()
            .take(15)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n"),
        log.lines().rev().take(20).collect::<Vec<_>>().join("\n")
    );
}

/// SIGTERM to the daemon, a new daemon: the bridge, never restarted, says on its status that
/// the daemon is gone, then Cyclone gets detections again within 1 s of the new daemon's
/// first message.
#[test]
fn the_bridge_follows_a_daemon_restart() {
    if let Some(why) = cyclone_missing() {
        eprintln!("SKIP: {why}");
        return;
    }
    let s = Setup::new("r2r", 1, "");
    let mut reader = s.reader(&["detections", "status"]);
    let mut bridge = s.bridge();
    let daemon = DaemonProcess::spawn(&s.config);
    reader.expect(
        "detections through the bridge",
        Duration::from_secs(30),
        |l| l.contains("\"topic\": \"detections\""),
    );
    let client = common::connected(&s.ipc, 10);
    daemon.signal(libc::SIGTERM);
    daemon.wait(Duration::from_secs(10));
    reader.expect(
        "the bridge's status: daemon gone",
        Duration::from_secs(5),
        |l| l.contains("daemon gone (stopped"),
    );
    let restart_ns = xtiond_client::frame::wall_now_ns();
    let _daemon = DaemonProcess::spawn(&s.config);
    // The new daemon's first message, as an iceoryx2 client of it sees it.
    let deadline = Instant::now() + Duration::from_secs(30);
    let first_publish = loop {
        assert!(
            Instant::now() < deadline,
            "no detections from the new daemon"
        );
        if let Some(Event::Detections(d)) = client.next(Duration::from_millis(100)).unwrap() {
            if d.publish_time_ns > restart_ns {
                break d.publish_time_ns;
            }
        }
    };
    let (_, line) = reader.expect("detections again", Duration::from_secs(5), |l| {
        serde_json::from_str::<Value>(l)
            .is_ok_and(|v| v["topic"] == "detections" && stamp_ns(&v["msg"]["header"]) > restart_ns)
    });
    let v: Value = serde_json::from_str(&line).unwrap();
    let after_ms = (v["recv_ns"].as_u64().unwrap() as f64 - first_publish as f64) / 1e6;
    assert!(
        after_ms < 1000.0,
        "Cyclone got the new daemon's detections {after_ms:.0} ms after its first message"
    );
    assert!(bridge.running(), "the bridge exited: {}", bridge.log());
    reader.expect(
        "the bridge's status: up again",
        Duration::from_secs(5),
        |l| l.contains("\"message\": \"publishing /"),
    );
    eprintln!("detections through DDS {after_ms:.0} ms after the new daemon's first message");
}
