//! Helpers for tests that run the daemon as its own process (to kill it with SIGKILL, stop it
//! with SIGSTOP, start it as systemd would, or run clients in other languages and the CLI
//! against it), that read a child's output line by line as it comes, and that play the
//! daemon's part for a client.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use xtiond::config::IpcConfig;

pub const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures");

/// A configuration file playing the demo recording with `model` (a file in fixtures/).
pub fn write_config(dir: &Path, ipc: &IpcConfig, model: &str) -> PathBuf {
    let path = dir.join(format!("xtiond-{model}.toml"));
    std::fs::write(
        &path,
        format!(
            "[camera]\nuri = \"{FIXTURES}/table.xrec\"\n\n[classify]\nmodel = \"{FIXTURES}/{model}\"\n\n\
             [ipc]\nprefix = \"{}\"\nroot = \"{}\"\n",
            ipc.prefix,
            ipc.root.as_ref().unwrap().display()
        ),
    )
    .unwrap();
    path
}

/// A daemon process of its own (iceoryx2 root and prefix named after `tag`) playing the demo
/// recording with the demo model: its IPC setup, the folder holding its configuration file,
/// that file, and the process.
pub fn spawn_demo(tag: &str) -> (IpcConfig, tempfile::TempDir, PathBuf, DaemonProcess) {
    let (ipc, dir) = crate::common::isolated_ipc(tag);
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let daemon = DaemonProcess::spawn(&cfg);
    (ipc, dir, cfg, daemon)
}

/// `xtiond VERB --config CFG ARGS...`: exit status, stdout and stderr.
pub fn cli(cfg: &Path, verb: &str, args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([verb, "--config", cfg.to_str().unwrap()])
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `xtiond run --config FILE` as a child process, killed (SIGKILL) when dropped.
pub struct DaemonProcess(Child);

/// `xtiond run --config FILE` as systemd starts a Type=notify service: its notifications go
/// to the datagram socket at `socket`, with the watchdog at `watchdog_usec`.
pub fn spawn_notifying(config: &Path, socket: &Path, watchdog_usec: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["run", "--config", config.to_str().unwrap()])
        .env("NOTIFY_SOCKET", socket)
        .env("WATCHDOG_USEC", watchdog_usec)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

impl DaemonProcess {
    pub fn spawn(config: &Path) -> Self {
        DaemonProcess(
            Command::new(env!("CARGO_BIN_EXE_xtiond"))
                .args(["run", "--config", config.to_str().unwrap()])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        )
    }

    pub fn pid(&self) -> u32 {
        self.0.id()
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.0.id() as i32, sig) };
    }

    pub fn kill9(mut self) {
        self.signal(libc::SIGKILL);
        self.0.wait().unwrap();
    }

    /// Wait for it to exit (after a SIGTERM).
    pub fn wait(mut self, timeout: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "the daemon did not exit in {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for DaemonProcess {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// A child whose stdout lines arrive, timestamped, as it prints them; killed when dropped.
pub struct LineReader {
    child: Child,
    lines: mpsc::Receiver<(Instant, String)>,
    pub seen: Vec<String>,
}

impl LineReader {
    pub fn spawn(cmd: &mut Command) -> Self {
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
        let out = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if tx.send((Instant::now(), line)).is_err() {
                    break;
                }
            }
        });
        LineReader {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// The next line for which `pred` holds, within `timeout` (panics naming `what` and the
    /// lines seen otherwise).
    pub fn expect(
        &mut self,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&str) -> bool,
    ) -> (Instant, String) {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok((t, line)) => {
                    self.seen.push(line.clone());
                    if pred(&line) {
                        return (t, line);
                    }
                }
                Err(_) => panic!(
                    "{what}: not within {timeout:?}; the last lines: {:#?}",
                    &self.seen[self.seen.len().saturating_sub(20)..]
                ),
            }
        }
    }

    /// Take the lines printed so far into `seen`.
    pub fn poll(&mut self) {
        while let Ok((_, l)) = self.lines.try_recv() {
            self.seen.push(l);
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn exited(&mut self) -> bool {
        self.child.try_wait().ok().flatten().is_some()
    }

    /// Every line until the child exits (within `timeout`), and its exit status.
    pub fn finish(mut self, timeout: Duration) -> (Vec<String>, std::process::ExitStatus) {
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            assert!(
                Instant::now() < deadline,
                "the child did not exit in {timeout:?}; the last lines: {:#?}",
                &self.seen[self.seen.len().saturating_sub(20)..]
            );
            while let Ok((_, l)) = self.lines.try_recv() {
                self.seen.push(l);
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        // The reader thread ends with the pipe.
        while let Ok((_, l)) = self.lines.recv_timeout(Duration::from_secs(5)) {
            self.seen.push(l);
        }
        let seen = std::mem::take(&mut self.seen);
        (seen, status)
    }
}

impl Drop for LineReader {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The classes of a model file in fixtures/.
pub fn model_classes(model: &str) -> Vec<String> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(Path::new(FIXTURES).join(model)).unwrap())
            .unwrap();
    v["model"]["classes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_string())
        .collect()
}

/// Play the daemon for a client process: publish detections at about 30 Hz (`fill(i, d)` for
/// the i-th message, and the label table kept reachable for late subscribers) until `child`
/// exits; its output. Fails the test if it runs longer than 30 s.
pub fn publish_until_exit(
    child: Child,
    det: &xtiond_client::transport::detections::DetectionsPublisher,
    labels: &xtiond_client::transport::labels::LabelsPublisher,
    mut fill: impl FnMut(u64, &mut xtiond_client::transport::detections::Detections),
) -> std::process::Output {
    use std::sync::atomic::{AtomicBool, Ordering};
    let done = std::sync::Arc::new(AtomicBool::new(false));
    let d2 = done.clone();
    let waiter = std::thread::spawn(move || {
        let o = child.wait_with_output();
        d2.store(true, Ordering::SeqCst);
        o
    });
    let limit = Duration::from_secs(30);
    let deadline = Instant::now() + limit;
    let mut i = 0u64;
    while !done.load(Ordering::SeqCst) {
        assert!(
            Instant::now() < deadline,
            "the client did not finish in {limit:?}"
        );
        labels.update_connections();
        det.publish(|d| fill(i, d)).unwrap();
        i += 1;
        std::thread::sleep(Duration::from_millis(30));
    }
    waiter.join().unwrap().unwrap()
}
