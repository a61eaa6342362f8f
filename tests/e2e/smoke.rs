//! Headless smoke test of the binaries: `xtiond run` on a recording in one process,
//! `xtiond watch --json`, `xtiond status --json`, `xtiond get`/`set` in others.
//! Runs on the bundled fixture everywhere, and on the real mOSD frames (imported with
//! `xtiond import`) when ../shared is present.

use crate::common;
use common::OutputWithin;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

fn xtiond() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
}

struct Running(Child);
impl Drop for Running {
    fn drop(&mut self) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

fn ipc_args(ipc: &xtiond::config::IpcConfig) -> Vec<String> {
    vec![
        "--prefix".into(),
        ipc.prefix.clone(),
        "--ipc-root".into(),
        ipc.root.as_ref().unwrap().display().to_string(),
    ]
}

fn start_daemon(recording: &Path, ipc: &xtiond::config::IpcConfig, dir: &Path) -> Running {
    let cfg = dir.join("smoke.toml");
    std::fs::write(
        &cfg,
        format!(
            "[camera]\nuri = \"{}\"\nrealtime = true\nlooping = true\n\n[ipc]\nprefix = \"{}\"\nroot = \"{}\"\n",
            recording.display(),
            ipc.prefix,
            ipc.root.as_ref().unwrap().display()
        ),
    )
    .unwrap();
    Running(
        xtiond()
            .args(["run", "--config", cfg.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

fn watch_json(ipc: &xtiond::config::IpcConfig, count: u32) -> Vec<serde_json::Value> {
    let n = count.to_string();
    let out = at_daemon(ipc, &["watch", "--json", "--count", &n, "--timeout", "20"]);
    common::assert_ok(&out, "watch");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect()
}

#[test]
fn smoke_fixture_run_watch_status_get_set() {
    let (ipc, dir) = common::isolated_ipc("smoke");
    let rec = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/table.xrec");
    let _daemon = start_daemon(&rec, &ipc, dir.path());
    let frames = watch_json(&ipc, 10);
    assert_eq!(frames.len(), 10);
    assert!(
        frames
            .iter()
            .all(|f| !f["objects"].as_array().unwrap().is_empty()),
        "objects on every frame"
    );
    // Status is published 5 times a second; the newest one soon shows the stream.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    loop {
        let s = status_json(&ipc);
        if s["device_state"] == "streaming" && s["frames_in"].as_u64().unwrap() >= 10 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "status: {s}");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let set = at_daemon(&ipc, &["set", "segment.cluster_tolerance=0.03"]);
    common::assert_ok(&set, "xtiond set");
    let get = at_daemon(&ipc, &["get", "segment.cluster_tolerance"]);
    assert_eq!(String::from_utf8_lossy(&get.stdout).trim(), "0.03");
    let bad = at_daemon(&ipc, &["set", "segment.cluster_tolerance=0"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("segment.cluster_tolerance"));

    // Status says whether the model in force can call an object unknown: none loaded here,
    // then the default model (with its novelty part), then one without.
    let fixtures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    assert_eq!(status_json(&ipc)["open_world"], "no_model");
    for (model, want) in [
        ("default.model.json", "open"),
        ("demo.model.json", "closed"),
    ] {
        let path = fixtures.join(model);
        let set = at_daemon(
            &ipc,
            &[
                "set",
                &format!("classify.model={:?}", path.display().to_string()),
            ],
        );
        common::assert_ok(&set, "xtiond set");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        loop {
            let s = status_json(&ipc);
            if s["open_world"] == want {
                break;
            }
            assert!(std::time::Instant::now() < deadline, "{model}: status {s}");
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
}

/// `xtiond ARGS --prefix P --ipc-root R` against the test's daemon.
fn at_daemon(ipc: &xtiond::config::IpcConfig, args: &[&str]) -> std::process::Output {
    xtiond()
        .args(args)
        .args(ipc_args(ipc))
        .output_within(180)
        .unwrap()
}

fn status_json(ipc: &xtiond::config::IpcConfig) -> serde_json::Value {
    let st = at_daemon(ipc, &["status", "--json"]);
    common::assert_ok(&st, "xtiond status");
    serde_json::from_slice(&st.stdout).unwrap()
}

#[test]
fn smoke_real_mosd_frames() {
    let Some(mosd) = xtiond::formats::datasets::dataset("mosd") else {
        return;
    };
    let (ipc, dir) = common::isolated_ipc("smoke-mosd");
    let rec = dir.path().join("mosd.xrec");
    let pcds = common::pcd_files(&mosd);
    let imp = xtiond()
        .arg("import")
        .args(&pcds)
        .arg("-o")
        .arg(&rec)
        .output_within(180)
        .unwrap();
    common::assert_ok(&imp, "import");
    let _daemon = start_daemon(&rec, &ipc, dir.path());
    let frames = watch_json(&ipc, pcds.len() as u32);
    assert_eq!(frames.len(), pcds.len());
    let with_objects = frames
        .iter()
        .filter(|f| !f["objects"].as_array().unwrap().is_empty())
        .count();
    assert!(
        with_objects >= pcds.len() - 1,
        "objects found in only {with_objects} of {} real frames",
        pcds.len()
    );
}

/// The binary's one error line for bad input: the problem named, each cause said once.
#[test]
fn bad_input_gives_one_error_line_that_names_the_problem_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.toml");
    let bad_key = dir.path().join("bad.toml");
    std::fs::write(&bad_key, "[segment]\nvoxel_leef = 0.005\n").unwrap();
    let missing_model = dir.path().join("missing.model.json");
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/table.xrec");
    // not a recording: the demo says so at once instead of retrying it like a lost camera
    let not_recording = dir.path().join("garbage.xrec");
    std::fs::write(&not_recording, [0x5au8; 4096]).unwrap();
    let cases: Vec<(Vec<String>, String, &str)> = vec![
        (
            vec![
                "demo".into(),
                "--recording".into(),
                not_recording.display().to_string(),
            ],
            not_recording.display().to_string(),
            "not an xtiond recording",
        ),
        (
            vec![
                "run".into(),
                "--config".into(),
                missing.display().to_string(),
            ],
            missing.display().to_string(),
            "No such file",
        ),
        (
            vec![
                "run".into(),
                "--config".into(),
                bad_key.display().to_string(),
            ],
            "voxel_leef".into(),
            "unknown field",
        ),
        (
            vec![
                "run".into(),
                "--device".into(),
                fixture.display().to_string(),
                "--model".into(),
                missing_model.display().to_string(),
            ],
            missing_model.display().to_string(),
            "No such file",
        ),
    ];
    for (args, names, cause) in cases {
        let out = xtiond()
            .args(["--log", "warn"])
            .args(&args)
            .output_within(120)
            .unwrap();
        let line = common::error_line(&out, &format!("{args:?}"));
        assert!(line.contains(&names), "{args:?}: {line}");
        assert_eq!(line.matches(cause).count(), 1, "{args:?}: {line}");
    }
}

/// `xtiond demo` runs until its frame count or Ctrl-C; Ctrl-C mid-run is a clean exit with the
/// frame accounting printed, not an error (the client's wait used to fail on the signal).
#[test]
fn demo_stops_cleanly_on_ctrl_c() {
    use std::io::BufRead;
    let mut child = xtiond()
        .args(["--log", "warn", "demo", "--json", "--frames", "100000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if line.starts_with('{') {
                let _ = tx.send(());
            }
        }
    });
    let first = rx.recv_timeout(std::time::Duration::from_secs(120));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    assert!(first.is_ok(), "no detections from the demo within 120 s");
    let mut stderr = child.stderr.take().unwrap();
    let err_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
        s
    });
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "demo still running 60 s after Ctrl-C: {}",
                err_reader.join().unwrap()
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    reader.join().unwrap();
    let err = err_reader.join().unwrap();
    assert!(status.success(), "demo failed on Ctrl-C: {err}");
    let summary = err
        .lines()
        .find(|l| l.contains("frames grabbed"))
        .unwrap_or_else(|| panic!("no summary line: {err}"));
    let grabbed: u64 = summary
        .split_whitespace()
        .find_map(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no count in: {summary}"));
    assert!(grabbed > 0 && grabbed < 100000, "{summary}");
    assert!(summary.contains("0 failed"), "{summary}");
}
