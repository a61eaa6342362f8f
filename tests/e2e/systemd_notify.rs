//! `xtiond run` speaks systemd's notify protocol: READY, STATUS, WATCHDOG while healthy, STOPPING.
//! The test plays systemd: it owns the NOTIFY_SOCKET and reads what the daemon sends.

use crate::common;

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn run_notifies_ready_status_watchdog_and_stopping() {
    let (ipc, dir) = common::isolated_ipc("sd");
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let cfg_path = dir.path().join("xtiond.toml");
    std::fs::write(
        &cfg_path,
        format!(
            "[camera]\nuri = \"{}/fixtures/table.xrec\"\nrealtime = true\n\n[ipc]\nprefix = \"{}\"\nroot = \"{}\"\n",
            env!("CARGO_MANIFEST_DIR"),
            ipc.prefix,
            ipc.root.as_ref().unwrap().display()
        ),
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([
            "run",
            "--config",
            cfg_path.to_str().unwrap(),
            "--frames",
            "75",
        ])
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "1000000")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut msgs = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut buf = [0u8; 4096];
    loop {
        if let Ok(n) = sock.recv(&mut buf) {
            msgs.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
        if let Some(status) = child.try_wait().unwrap() {
            while let Ok(n) = sock.recv(&mut buf) {
                msgs.push(String::from_utf8_lossy(&buf[..n]).into_owned());
            }
            assert!(status.success(), "daemon exited with {status}");
            break;
        }
        assert!(
            Instant::now() < deadline,
            "daemon did not finish; got {msgs:?}"
        );
    }
    let all = msgs.join("\n");
    assert!(
        msgs.first().is_some_and(|m| m.contains("READY=1")),
        "READY first: {msgs:?}"
    );
    assert!(
        all.contains("WATCHDOG=1"),
        "watchdog pings while healthy: {msgs:?}"
    );
    assert!(
        all.contains("STATUS=") && all.contains("fps"),
        "status lines: {msgs:?}"
    );
    assert!(
        msgs.last().is_some_and(|m| m.contains("STOPPING=1")),
        "STOPPING last: {msgs:?}"
    );
}
