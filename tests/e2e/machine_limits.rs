//! The daemon on a machine that cannot give it what its configuration needs: a small /dev/shm
//! (Docker's 64 MB), a capped address space (`ulimit -v`), few file descriptors (`ulimit -n`),
//! a pipeline that processes nothing. Each is refused at start with the sizes and the keys
//! (exit non-zero, nothing left in /dev/shm), or said once in the log and in status, and a
//! pipeline that processes nothing stops the watchdog pings so systemd restarts the daemon.
//!
//! The /dev/shm cases mount a small tmpfs over /dev/shm in a mount namespace of their own
//! (`unshare -m`, as root, as CI runs); where that is not allowed they say SKIP.

use crate::common;
use crate::daemon_process::write_config;

use std::io::Read;
use std::os::unix::net::UnixDatagram;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const XTIOND: &str = env!("CARGO_BIN_EXE_xtiond");

/// `sh -c SCRIPT` in a mount namespace of its own with a `size` tmpfs on /dev/shm, or None
/// (with the reason) where namespaces or mounts are not allowed.
fn with_small_shm(size: &str, script: &str) -> Result<std::process::Output, String> {
    let probe = Command::new("unshare")
        .args([
            "-m",
            "sh",
            "-c",
            "mount --make-rprivate / && mount -t tmpfs -o size=1m tmpfs /dev/shm",
        ])
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        Ok(o) => return Err(String::from_utf8_lossy(&o.stderr).trim().to_string()),
        Err(e) => return Err(format!("unshare: {e}")),
    }
    let full = format!(
        "mount --make-rprivate / && mount -t tmpfs -o size={size} tmpfs /dev/shm && {script}"
    );
    Command::new("unshare")
        .args(["-m", "sh", "-c", &full])
        .stdin(Stdio::null())
        .output()
        .map_err(|e| e.to_string())
}

fn run_args(cfg: &Path) -> String {
    format!("{XTIOND} run --config {} --frames 90", cfg.display())
}

#[test]
fn a_small_dev_shm_is_refused_at_start_with_the_sizes_and_the_keys() {
    let (ipc, dir) = common::isolated_ipc("small-shm");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    // The daemon's exit code, then what /dev/shm holds after it.
    let script = format!("{} 2>&1; echo \"exit=$?\"; ls -la /dev/shm", run_args(&cfg));
    let out = match with_small_shm("64m", &script) {
        Ok(o) => o,
        Err(why) => {
            eprintln!("SKIP: cannot mount a small /dev/shm here ({why})");
            return;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}");
    assert!(
        text.contains("exit=1"),
        "not refused (SIGBUS is exit=135): {text}"
    );
    for says in [
        "/dev/shm has 64 MiB free",
        "needs",
        "frames service",
        "ipc.max_subscribers",
        "ipc.frame_buffer",
    ] {
        assert!(text.contains(says), "no `{says}`: {text}");
    }
    assert!(!text.contains("iox2_"), "left in /dev/shm: {text}");
    // What the message advises fits: fewer subscribers and a shorter queue.
    let script = format!(
        "{} --set ipc.max_subscribers=2 --set ipc.frame_buffer=2 --frames 30 2>&1; echo \"exit=$?\"",
        run_args(&cfg).replace(" --frames 90", "")
    );
    let out = with_small_shm("64m", &script).unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("exit=0") && text.contains("30 frames produced"),
        "{text}"
    );
}

/// SIGTERM, and wait: the daemon removes its shared memory as it exits (SIGKILL would leave
/// its segments in /dev/shm once the test's iceoryx2 root is gone).
fn terminate(child: &mut std::process::Child) {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = child.kill();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Run `cmd` with `limit` (bytes or count) on `resource` to its end within `secs`: exit
/// code and stderr.
fn run_limited(
    cmd: &mut Command,
    resource: libc::__rlimit_resource_t,
    limit: u64,
    secs: u64,
) -> (i32, String) {
    // SAFETY: setrlimit is async-signal-safe; it only lowers a limit of the child.
    unsafe {
        cmd.pre_exec(move || {
            let r = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            if libc::setrlimit(resource, &r) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = common::OutputWithin::output_within(cmd, secs).unwrap();
    let code = out.status.code().unwrap_or(-1);
    (code, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// `xtiond run --config CFG --frames N`.
fn run_frames(cfg: &std::path::Path, frames: u32) -> Command {
    let mut cmd = Command::new(XTIOND);
    cmd.args(["run", "--config", cfg.to_str().unwrap(), "--frames"])
        .arg(frames.to_string());
    cmd
}

#[test]
fn a_capped_address_space_exits_non_zero_naming_the_limit_and_leaves_nothing() {
    let (ipc, dir) = common::isolated_ipc("ulimit-v");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let (code, err) = run_limited(
        &mut run_frames(&cfg, 60),
        libc::RLIMIT_AS,
        300_000 * 1024,
        30,
    );
    eprintln!("{err}");
    assert_ne!(
        code, 0,
        "exit 0 would not be restarted (Restart=on-failure): {err}"
    );
    assert!(
        err.contains("address-space limit") && err.contains("ipc.max_subscribers"),
        "{err}"
    );
    // Nothing left behind: in a /dev/shm of its own, the same run leaves no segment.
    let script = format!(
        "ulimit -v 300000; {} >/dev/null 2>&1; ulimit -v unlimited; ls /dev/shm",
        run_args(&cfg)
    );
    match with_small_shm("1g", &script) {
        Ok(o) => {
            let left = String::from_utf8_lossy(&o.stdout);
            assert!(!left.contains("iox2_"), "left in /dev/shm: {left}");
        }
        Err(why) => eprintln!("SKIP (the leftover check): no /dev/shm of its own here ({why})"),
    }
}

#[test]
fn too_few_file_descriptors_is_said_as_such_once() {
    let (ipc, dir) = common::isolated_ipc("ulimit-n");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    // At start: the limit, named.
    let (code, err) = run_limited(&mut run_frames(&cfg, 30), libc::RLIMIT_NOFILE, 30, 30);
    assert_ne!(code, 0, "{err}");
    assert!(err.contains("too many open files (limit 30)"), "{err}");
    // Running: a few descriptors to spare, then clients that need more. How many the
    // daemon holds once streaming, first.
    let mut probe = Command::new(XTIOND)
        .args(["run", "--config", cfg.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let c = common::connected(&ipc, 30);
    let t0 = Instant::now();
    while c.wait(Duration::from_millis(100)).unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(30));
    }
    drop(c);
    std::thread::sleep(Duration::from_millis(300));
    let held = std::fs::read_dir(format!("/proc/{}/fd", probe.id()))
        .unwrap()
        .count() as u64;
    terminate(&mut probe);
    let limit = held + 3;
    let mut cmd = Command::new(XTIOND);
    cmd.args(["run", "--config", cfg.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SAFETY: as in `run_limited`.
    unsafe {
        cmd.pre_exec(move || {
            let r = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &r) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut daemon = cmd.spawn().unwrap();
    let mut stderr = daemon.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let clients: Vec<_> = (0..6)
        .filter_map(|_| {
            let c = xtiond_client::client::Client::builder(&ipc)
                .wait_for_daemon(Duration::from_secs(30))
                .connect();
            std::thread::sleep(Duration::from_millis(300));
            c.ok()
        })
        .collect();
    for c in &clients {
        let _ = c.wait(Duration::from_millis(500));
    }
    std::thread::sleep(Duration::from_secs(2));
    drop(clients);
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    let _ = daemon.wait();
    let log = reader.join().unwrap();
    eprintln!("{} bytes of log (limit {limit}):\n{log}", log.len());
    let said = log
        .matches(&format!("too many open files (limit {limit})"))
        .count();
    assert_eq!(said, 1, "said {said} times: {log}");
    assert!(log.len() < 8 * 1024, "{} bytes of log", log.len());
}

#[test]
fn a_pipeline_that_processes_nothing_says_so_and_stops_the_watchdog() {
    let (ipc, dir) = common::isolated_ipc("stuck");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    // Started with values that pass every range check, and with which every frame fails.
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text = text.replace(
        "[classify]",
        "[segment]\nmethod = \"euclidean\"\ncrop_min = [-1e20, -1e20, -1e20]\ncrop_max = [1e20, 1e20, 1e20]\n\n[classify]",
    );
    std::fs::write(&cfg, text).unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let mut daemon = crate::daemon_process::spawn_notifying(&cfg, &sock_path, "1000000");
    let t0 = Instant::now();
    let mut last_ping = None;
    let mut buf = [0u8; 4096];
    let mut stuck_at = None;
    while t0.elapsed() < Duration::from_secs(15) {
        if let Ok(n) = sock.recv(&mut buf) {
            if String::from_utf8_lossy(&buf[..n]).contains("WATCHDOG=1") {
                last_ping = Some(Instant::now());
            }
        }
        if stuck_at.is_none() && t0.elapsed() > Duration::from_secs(3) {
            let out = Command::new(XTIOND)
                .args(["status", "--json", "--config", cfg.to_str().unwrap()])
                .output()
                .unwrap();
            if let Ok(s) = serde_json::from_slice::<serde_json::Value>(&out.stdout) {
                if s["pipeline_stuck"] == true {
                    assert_eq!(s["frames_processed"], 0, "{s}");
                    let e = s["last_error"].as_str().unwrap_or("");
                    assert!(
                        e.contains("pipeline stuck") && e.contains("no frame processed"),
                        "{s}"
                    );
                    stuck_at = Some(Instant::now());
                }
            }
        }
        if let Some(at) = stuck_at {
            if at.elapsed() > Duration::from_secs(3) {
                break;
            }
        }
    }
    terminate(&mut daemon);
    let at = stuck_at.expect("status never said the pipeline is stuck");
    let ping = last_ping.expect("no watchdog ping at all before");
    // No ping since it was judged stuck (allow the one in flight).
    assert!(
        ping < at + Duration::from_millis(200),
        "watchdog pinged {:?} after the pipeline was stuck",
        ping.duration_since(at)
    );
}
