//! The daemon's iceoryx2 state under stress: a crash that leaves garbage in the services'
//! shared state does not block the next start (the state is removed and made anew, or, while
//! a living process still uses it, the start fails naming the processes and the files);
//! as many clients as `ipc.max_subscribers` allows leave the command-line tools working, and
//! one more is refused naming that key.

use crate::common;
use crate::daemon_process::{spawn_demo, write_config, DaemonProcess, LineReader};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
use xtiond_client::client::Client;

const XTIOND: &str = env!("CARGO_BIN_EXE_xtiond");

/// The shared-memory files holding the dynamic state of the services under `root`: iceoryx2
/// names each `iox2_<hash>_<id>.dynamic`, `<id>` the service's unique id (`unique_value`
/// above `payload_value`, from its file under `root/services`).
fn dynamic_state_files(root: &Path) -> Vec<PathBuf> {
    let mut ids = Vec::new();
    for e in std::fs::read_dir(root.join("services")).unwrap() {
        let text = std::fs::read_to_string(e.unwrap().path()).unwrap();
        let field = |k: &str| -> u128 {
            text.lines()
                .find_map(|l| l.strip_prefix(k))
                .and_then(|v| v.trim().trim_start_matches('=').trim().parse().ok())
                .unwrap_or_else(|| panic!("no {k} in {text}"))
        };
        ids.push((field("unique_value") << 64) | field("payload_value"));
    }
    let mut files = Vec::new();
    for e in std::fs::read_dir("/dev/shm").unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".dynamic")
            && ids
                .iter()
                .any(|id| name.ends_with(&format!("_{id}.dynamic")))
        {
            files.push(Path::new("/dev/shm").join(name));
        }
    }
    files
}

/// Overwrite the start of each file with garbage (what a crash in the middle of a write, or
/// a stray writer, leaves).
fn scribble(files: &[PathBuf]) {
    use std::io::{Seek, Write};
    for f in files {
        let mut h = std::fs::OpenOptions::new().write(true).open(f).unwrap();
        h.seek(std::io::SeekFrom::Start(0)).unwrap();
        h.write_all(&[0xA5; 96]).unwrap();
    }
}

#[test]
fn garbage_left_by_a_crash_does_not_block_the_next_start() {
    let (ipc, dir) = common::isolated_ipc("corrupt");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let root = ipc.root.clone().unwrap();
    let daemon = DaemonProcess::spawn(&cfg);
    drop(common::streaming(&ipc, 30));
    // A client process that stays up across the crash, holding the services.
    let mut watcher = LineReader::spawn(Command::new(XTIOND).args([
        "watch",
        "--json",
        "--config",
        cfg.to_str().unwrap(),
    ]));
    watcher.expect("a watch line", Duration::from_secs(20), |l| {
        l.starts_with('{')
    });
    // Stopped, it keeps its ports without touching them (a running client reading the
    // garbage below may crash inside iceoryx2 before the daemon comes back).
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(watcher.pid() as i32, libc::SIGSTOP) };
    daemon.kill9();
    let files = dynamic_state_files(&root);
    assert!(files.len() >= 5, "the services' state files: {files:?}");
    scribble(&files);

    // While the watcher still uses the services: refused, naming it and the files.
    let out = Command::new(XTIOND)
        .args(["run", "--config", cfg.to_str().unwrap(), "--frames", "30"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    assert!(
        !out.status.success(),
        "started on corrupt state in use: {err}"
    );
    assert!(
        err.contains("unreadable")
            && err.contains(".service")
            && err.contains(&root.display().to_string()),
        "{err}"
    );
    assert!(
        err.contains(&watcher.pid().to_string()),
        "the user is not named: {err}"
    );

    // Once nothing uses it (the watcher killed): the next start removes it, makes it anew and
    // runs.
    drop(watcher);
    let out = common::OutputWithin::output_within(
        Command::new(XTIOND).args(["run", "--config", cfg.to_str().unwrap(), "--frames", "60"]),
        40,
    )
    .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "did not start after the crash: {err}");
    assert!(
        err.contains("60 frames produced") && err.contains("made anew"),
        "{err}"
    );
}

/// `xtiond SUBCOMMAND ARGS --config CFG`: success and output.
fn cli(cfg: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(XTIOND)
        .args(args)
        .args(["--config", cfg.to_str().unwrap()])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        out.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

#[test]
fn as_many_clients_as_allowed_leave_the_tools_working_and_one_more_names_the_key() {
    let (ipc, _dir, cfg, daemon) = spawn_demo("full-house");
    let first = common::streaming(&ipc, 30);
    // `ipc.max_subscribers` (16) clients, each with its detections, labels and status.
    let mut clients = vec![first];
    while clients.len() < 16 {
        clients.push(Client::builder(&ipc).connect().unwrap());
    }
    for c in &clients {
        let _ = c.status(Duration::from_secs(5)).unwrap();
    }
    let (ok, out) = cli(&cfg, &["get", "classify.threshold"]);
    assert!(ok, "get: {out}");
    let (ok, out) = cli(&cfg, &["set", "classify.threshold=0.6"]);
    assert!(ok, "set: {out}");
    let (ok, out) = cli(&cfg, &["status"]);
    assert!(ok && out.contains("frames"), "status: {out}");
    // One client more than the daemon is sized for: refused, naming the key.
    let (ok, out) = cli(&cfg, &["watch", "--count", "1", "--timeout", "5"]);
    assert!(!ok, "a 17th client was let in: {out}");
    assert!(out.contains("ipc.max_subscribers"), "{out}");
    // And every client still gets its detections.
    for c in &clients {
        assert!(c.wait(Duration::from_secs(5)).unwrap().is_some());
    }
    drop(clients);
    daemon.signal(libc::SIGTERM);
    assert!(daemon.wait(Duration::from_secs(10)).success());
}
