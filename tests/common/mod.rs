//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod http;

use std::collections::BTreeSet;
use std::path::PathBuf;
use xtiond::config::IpcConfig;

/// A file in the repository's `fixtures/`.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// The names of the objects in the demo scene (`fixtures/table.truth.json`).
pub fn truth_names() -> BTreeSet<String> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("table.truth.json")).unwrap())
            .unwrap();
    v["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap().to_string())
        .collect()
}

/// An iceoryx2 setup of its own (root directory and prefix), so tests run in parallel.
pub fn isolated_ipc(tag: &str) -> (IpcConfig, tempfile::TempDir) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("xtiond-{tag}-"))
        .tempdir()
        .unwrap();
    let cfg = IpcConfig {
        prefix: format!("t{}-{tag}", std::process::id()),
        root: Some(dir.path().to_path_buf()),
        ..IpcConfig::default()
    };
    (cfg, dir)
}

/// The daemon's defaults playing `uri` as a camera would: at 30 fps, over and over.
pub fn live_config(ipc: &IpcConfig, uri: &str) -> xtiond::config::Config {
    let mut cfg = xtiond::config::Config {
        ipc: ipc.clone(),
        ..Default::default()
    };
    cfg.camera.uri = uri.to_string();
    cfg.camera.realtime = true;
    cfg.camera.looping = true;
    cfg
}

/// [`live_config`] of the bundled recording.
pub fn live_fixture_config(ipc: &IpcConfig) -> xtiond::config::Config {
    live_config(ipc, &fixture("table.xrec").display().to_string())
}

/// `Command::output` with a deadline: a child still running after `secs` is killed and the
/// call fails naming the command, so a hung subprocess fails its test instead of the whole
/// CI run (OpenNI2 has deadlocked in a child before; see `Recorder`'s drop).
pub trait OutputWithin {
    fn output_within(&mut self, secs: u64) -> std::io::Result<std::process::Output>;
}

impl OutputWithin for std::process::Command {
    fn output_within(&mut self, secs: u64) -> std::io::Result<std::process::Output> {
        use std::io::Read;
        use std::process::Stdio;
        let mut child = self
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let mut so = child.stdout.take().expect("piped stdout");
        let mut se = child.stderr.take().expect("piped stderr");
        let t_out = std::thread::spawn(move || {
            let mut b = Vec::new();
            let _ = so.read_to_end(&mut b);
            b
        });
        let t_err = std::thread::spawn(move || {
            let mut b = Vec::new();
            let _ = se.read_to_end(&mut b);
            b
        });
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
        let status = loop {
            if let Some(st) = child.try_wait()? {
                break st;
            }
            if std::time::Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                let err = t_err.join().unwrap_or_default();
                return Err(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    format!(
                        "{:?} still running after {secs} s; killed. stderr: {}",
                        self,
                        String::from_utf8_lossy(&err)
                    ),
                ));
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        Ok(std::process::Output {
            status,
            stdout: t_out.join().unwrap_or_default(),
            stderr: t_err.join().unwrap_or_default(),
        })
    }
}

/// The centre (x, y) of the pixels for which `on` holds, in an image `width` pixels wide
/// (where the Dummy driver's ball is: depth starts at (0, 0) moving (+1, +1) per frame,
/// colour at (160, 120) moving (-3, +1)).
pub fn pixel_centroid(
    pixels: impl Iterator<Item = (usize, bool)>,
    width: usize,
) -> Option<(f64, f64)> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (i, on) in pixels {
        if on {
            sx += (i % width) as f64;
            sy += (i / width) as f64;
            n += 1.0;
        }
    }
    (n > 0.0).then(|| (sx / n, sy / n))
}

/// Tests that open OpenNI2 in this process take this lock: OpenNI2 is one global session per
/// process (a watch sees the devices opened by every test, and the Dummy driver crashes when
/// the session ends while another test's streams stop), so they run one at a time.
pub fn openni_lock() -> std::sync::MutexGuard<'static, ()> {
    static OPENNI: std::sync::Mutex<()> = std::sync::Mutex::new(());
    OPENNI.lock().unwrap_or_else(|e| e.into_inner())
}

/// A GET's or SET's outcome as (done, the daemon's text): the value or reply when it did it,
/// its reason when it refused; `answered` panics, `try_answered` says, when the daemon gave no
/// answer (no daemon, a timeout).
pub trait Answered: Sized {
    fn try_answered(self) -> Result<(bool, String), String>;
    fn answered(self) -> (bool, String) {
        self.try_answered()
            .unwrap_or_else(|e| panic!("no answer: {e}"))
    }
}

impl Answered for Result<String, xtiond_client::client::ControlError> {
    fn try_answered(self) -> Result<(bool, String), String> {
        use xtiond_client::client::ControlError;
        match self {
            Ok(text) => Ok((true, text)),
            Err(ControlError::Refused(r)) => Ok((false, r.reason)),
            Err(e) => Err(e.to_string()),
        }
    }
}

impl Answered for Result<xtiond_client::client::Applied, xtiond_client::client::ControlError> {
    fn try_answered(self) -> Result<(bool, String), String> {
        self.map(|a| a.reply).try_answered()
    }
}

/// `out` (of `what`) exited 0, or the test fails showing its exit, stderr and stdout.
pub fn assert_ok(out: &std::process::Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
}

/// The stdout of `out` as text, once [`assert_ok`] holds.
pub fn ok_text(out: &std::process::Output, what: &str) -> String {
    assert_ok(out, what);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The stdout of `out` as one JSON value, once [`assert_ok`] holds.
pub fn ok_json(out: &std::process::Output, what: &str) -> serde_json::Value {
    assert_ok(out, what);
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{what} printed no JSON ({e}): {}", ok_text(out, what)))
}

/// The `.pcd` files in `dir`, sorted by name.
pub fn pcd_files(dir: &std::path::Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "pcd"))
        .collect();
    files.sort();
    files
}

/// Where each frame record (`XFRM`) of a recording's bytes starts.
pub fn frame_starts(bytes: &[u8]) -> Vec<usize> {
    bytes
        .windows(4)
        .enumerate()
        .filter(|(_, w)| w == b"XFRM")
        .map(|(i, _)| i)
        .collect()
}

/// The daemon's defaults playing the bundled recording over and over.
pub fn fixture_config(ipc: IpcConfig) -> xtiond::config::Config {
    let mut cfg = xtiond::config::Config {
        ipc,
        ..Default::default()
    };
    cfg.camera.uri = fixture("table.xrec").display().to_string();
    cfg.camera.looping = true;
    cfg
}

/// [`fixture_config`] classifying with the demo model.
pub fn demo_config(ipc: IpcConfig) -> xtiond::config::Config {
    let mut cfg = fixture_config(ipc);
    cfg.classify.model = Some(fixture("demo.model.json"));
    cfg
}

/// [`demo_config`] with the operator page on a free loopback port.
pub fn page_config(ipc: IpcConfig) -> xtiond::config::Config {
    let mut cfg = demo_config(ipc);
    cfg.ui.listen = Some("127.0.0.1:0".into());
    cfg
}

/// A client of the daemon at `ipc` once its first detections have come: it waits `secs` for
/// the daemon's services, then as long again for detections.
pub fn streaming(ipc: &IpcConfig, secs: u64) -> xtiond_client::client::Client {
    use std::time::{Duration, Instant};
    let c = connected(ipc, secs);
    let t0 = Instant::now();
    while c.wait(Duration::from_millis(200)).unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(secs), "no detections");
    }
    c
}

/// Every frame the pipeline took in was processed, dropped or counted as failed.
pub fn assert_accounted(r: &xtiond::daemon::Report) {
    assert_eq!(
        r.frames_in,
        r.frames_processed + r.frames_dropped_pipeline + r.frames_failed,
        "accounting: {r:?}"
    );
}

/// Wait until the daemon has drained its camera, failing with `what` and its report once
/// `secs` have passed since `since`.
pub fn wait_drained(
    daemon: &xtiond::daemon::Daemon,
    since: std::time::Instant,
    secs: u64,
    what: &str,
) {
    while !daemon.drained() {
        assert!(
            since.elapsed() < std::time::Duration::from_secs(secs),
            "{what}: {:?}",
            daemon.report()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// The daemon on `cfg`, ending after `frames` frames from the camera.
pub fn start_for(cfg: xtiond::config::Config, frames: u64) -> xtiond::daemon::Daemon {
    let options = xtiond::daemon::Options {
        max_frames: Some(frames),
        systemd: false,
    };
    xtiond::daemon::Daemon::start(cfg, options).unwrap()
}

/// [`wait_drained`] (within `secs` from now), then the daemon's report, which must count
/// `frames` frames in and every one of them accounted for.
pub fn drained_report(
    daemon: xtiond::daemon::Daemon,
    secs: u64,
    what: &str,
    frames: u64,
) -> xtiond::daemon::Report {
    wait_drained(&daemon, std::time::Instant::now(), secs, what);
    let r = daemon.join().unwrap();
    assert_eq!(r.frames_in, frames);
    assert_accounted(&r);
    r
}

/// A client of the daemon at `ipc`, waiting up to `secs` for its services.
pub fn connected(ipc: &IpcConfig, secs: u64) -> xtiond_client::client::Client {
    xtiond_client::client::Client::builder(ipc)
        .wait_for_daemon(std::time::Duration::from_secs(secs))
        .connect()
        .unwrap()
}

/// `out` (of `what`) failed: the `xtiond: error:` line it printed.
pub fn error_line(out: &std::process::Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{what} succeeded: {err}");
    err.lines()
        .find(|l| l.starts_with("xtiond: error:"))
        .unwrap_or_else(|| panic!("{what}: no error line in: {err}"))
        .to_string()
}

/// An empty `w` x `h` cloud that carries labels, to push points into.
pub fn labelled_cloud(w: u32, h: u32) -> xtiond::PointCloud {
    xtiond::PointCloud {
        width: w,
        height: h,
        labels: Some(vec![]),
        ..Default::default()
    }
}
