//! `xtiond run` and signals: SIGTERM ends it within 2 s (frame in hand finished, device
//! released, services withdrawn, frames accounted), on a recording and on OpenNI2's Dummy
//! device; SIGHUP reloads the config file, and a bad file (not TOML, out of range, an empty or
//! partial file, a model path that names a device or a text file, a key fixed at start) keeps
//! the old configuration and says why.

use crate::common;
use crate::common::Answered;

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use xtiond::config::IpcConfig;
use xtiond_client::client::Client;
use xtiond_client::transport::IpcError;

fn write_config(path: &Path, ipc: &IpcConfig, camera: &str, extra: &str) {
    std::fs::write(
        path,
        format!(
            "[camera]\n{camera}\n\n{extra}\n[ipc]\nprefix = \"{}\"\nroot = \"{}\"\n",
            ipc.prefix,
            ipc.root.as_ref().unwrap().display()
        ),
    )
    .unwrap();
}

fn spawn(cfg: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["run", "--config", cfg.to_str().unwrap()])
        .env("XTIOND_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

/// Wait for the child to exit; the time it took and its stderr.
fn wait_exit(mut child: Child, limit: Duration) -> (Duration, std::process::ExitStatus, String) {
    let stderr = |child: &mut Child| {
        let mut err = String::new();
        let mut pipe = child.stderr.take().unwrap();
        pipe.read_to_string(&mut err).unwrap();
        err
    };
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return (t0.elapsed(), st, stderr(&mut child));
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            let err = stderr(&mut child);
            panic!("still running after {limit:?}; stderr:\n{err}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn sigterm_ends_within_2_s(camera: &str, tag: &str) {
    let (ipc, dir) = common::isolated_ipc(tag);
    let cfg = dir.path().join("xtiond.toml");
    write_config(&cfg, &ipc, camera, "");
    let child = spawn(&cfg);
    let client = common::streaming(&ipc, 20);
    signal(&child, libc::SIGTERM);
    let (took, status, err) = wait_exit(child, Duration::from_secs(10));
    assert!(status.success(), "exit {status}: {err}");
    assert!(
        took < Duration::from_secs(2),
        "SIGTERM took {took:?}: {err}"
    );
    // It said what it did: every frame accounted for.
    let line = err
        .lines()
        .find(|l| l.contains("stopped:"))
        .unwrap_or_else(|| panic!("no 'stopped:' line in {err}"));
    assert!(
        line.contains("produced") && line.contains("0 failed"),
        "{line}"
    );
    // Its services are gone: a new client finds no daemon.
    drop(client);
    match Client::builder(&ipc).connect() {
        Err(IpcError::NotRunning { .. }) => {}
        Err(e) => panic!("expected NotRunning, got {e}"),
        Ok(_) => panic!("services still there after exit"),
    }
    eprintln!("{tag}: SIGTERM -> exit in {took:?}");
}

#[test]
fn sigterm_ends_a_recording_daemon_within_2_s() {
    sigterm_ends_within_2_s(
        &format!(
            "uri = \"{}/fixtures/table.xrec\"",
            env!("CARGO_MANIFEST_DIR")
        ),
        "term-xrec",
    );
}

#[test]
fn sigterm_ends_a_dummy_device_daemon_within_2_s() {
    sigterm_ends_within_2_s("uri = \"Dummy\"", "term-dummy");
}

#[test]
fn sighup_reloads_and_a_bad_file_keeps_the_old_config() {
    let (ipc, dir) = common::isolated_ipc("hup");
    let cfg = dir.path().join("xtiond.toml");
    let camera_uri = format!("{}/fixtures/table.xrec", env!("CARGO_MANIFEST_DIR"));
    let camera = format!("uri = \"{camera_uri}\"");
    write_config(&cfg, &ipc, &camera, "[segment]\nvoxel_leaf = 0.005\n");
    let child = spawn(&cfg);
    let client = common::streaming(&ipc, 20);
    let get = |k: &str| client.get(Some(k), Duration::from_secs(5)).answered().1;
    let until = |k: &str, want: &str| {
        let t0 = Instant::now();
        while get(k) != want {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "{k} never became {want}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    assert_eq!(get("segment.voxel_leaf"), "0.005");
    // A good file: applied.
    write_config(&cfg, &ipc, &camera, "[segment]\nvoxel_leaf = 0.006\n");
    signal(&child, libc::SIGHUP);
    until("segment.voxel_leaf", "0.006");
    // Status (5 Hz) says so too.
    let t0 = Instant::now();
    let v1 = loop {
        let v = client
            .status(Duration::from_secs(2))
            .unwrap()
            .config_version;
        if v >= 1 {
            break v;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "config_version stayed 0"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // The first status naming `says` (within 10 s), which must still have version v1.
    let refused = |says: &str| {
        let t0 = Instant::now();
        loop {
            let s = client.status(Duration::from_secs(2)).unwrap();
            if s.last_error().contains(says) {
                assert_eq!(s.config_version, v1, "a refused reload changed the config");
                break s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "no refusal naming {says}: {}",
                s.last_error()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // Bad files: refused, the old value stays, status says why.
    for (bad, says) in [
        (
            "[segment]\nvoxel_leaf = 0.007\nvoxel_leef = 1\n",
            "voxel_leef",
        ),
        ("[segment]\nvoxel_leaf = -1.0\n", "segment.voxel_leaf"),
        (
            "[segment]\nvoxel_leaf = 0.006\n[classify]\nmodel = \"/nonexistent/model.json\"\n",
            "/nonexistent/model.json",
        ),
        (
            "[segment]\nvoxel_leaf = 0.006\n[classify]\nmodel = \"/dev/zero\"\n",
            "character device",
        ),
        (
            "[segment]\nvoxel_leaf = 0.006\n[classify]\nmodel = \"/etc/passwd\"\n",
            "not valid JSON",
        ),
        // Partial: a file caught half-written must not put keys back to their defaults.
        ("", "leaves out a key"),
        // Keys fixed at start are refused by name, as `set` refuses them.
        (
            "[segment]\nvoxel_leaf = 0.006\n[ui]\nlisten = \"127.0.0.1:1\"\n",
            "`ui.listen` cannot be changed at run time",
        ),
    ] {
        write_config(&cfg, &ipc, &camera, bad);
        signal(&child, libc::SIGHUP);
        let s = refused(says);
        assert!(
            s.last_error().contains("reload refused"),
            "{}",
            s.last_error()
        );
        assert_eq!(get("segment.voxel_leaf"), "0.006");
    }
    // An empty file, and a file with another camera: refused, by name.
    let other = format!("uri = \"{}\"", dir.path().join("other.xrec").display());
    for (camera, says) in [
        (None, "sets no key"),
        (
            Some(other.as_str()),
            "`camera.uri` cannot be changed at run time",
        ),
    ] {
        match camera {
            None => std::fs::write(&cfg, "").unwrap(),
            Some(c) => write_config(&cfg, &ipc, c, "[segment]\nvoxel_leaf = 0.006\n"),
        }
        signal(&child, libc::SIGHUP);
        refused(says);
        assert_eq!(get("segment.voxel_leaf"), "0.006");
        assert_eq!(get("camera.uri"), format!("{camera_uri:?}"));
    }
    // Still no model: every object is "unknown" (-2), not from a half-applied reload.
    let d = client.wait(Duration::from_secs(2)).unwrap().unwrap();
    assert!(d.objects().iter().all(|o| o.label_id == -2));
    // Still streaming.
    assert!(client.wait(Duration::from_secs(2)).unwrap().is_some());
    signal(&child, libc::SIGTERM);
    let (_, status, err) = wait_exit(child, Duration::from_secs(10));
    assert!(status.success(), "{err}");
    assert!(err.contains("reload refused"), "{err}");
}
