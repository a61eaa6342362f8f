//! Hostile inputs to the command line: a recording whose header is fine and every frame record
//! corrupt (every command that plays it ends with an error naming the problem, instead of
//! reopening it forever), and a reader that closes its end of the output pipe (`| head`):
//! every command that prints ends quietly with status 0; a label table with control characters
//! in its names (`watch` prints them escaped).

use crate::common::{self, OutputWithin};

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A copy of the bundled recording with every frame record damaged (its CRC fails); the
/// header is intact.
fn all_frames_corrupt(dir: &Path) -> PathBuf {
    let mut b = std::fs::read(common::fixture("table.xrec")).unwrap();
    let starts = common::frame_starts(&b);
    assert!(starts.len() >= 3);
    for s in starts {
        b[s + 40] ^= 0xFF;
    }
    let p = dir.join("all-corrupt.xrec");
    std::fs::write(&p, b).unwrap();
    p
}

#[test]
fn a_recording_without_an_intact_frame_ends_every_command_with_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let bad = all_frames_corrupt(dir.path());
    let b = bad.to_str().unwrap();
    let (ipc, _ipc_dir) = common::isolated_ipc("hostile-nointact");
    let root = ipc.root.as_ref().unwrap().to_str().unwrap().to_string();
    let out_xrec = dir.path().join("out.xrec");
    let runs: Vec<Vec<String>> = vec![
        vec!["demo", "--recording", b, "--frames", "30"],
        vec!["demo", "--recording", b, "--frames", "30", "--fast"],
        vec![
            "run",
            "--device",
            b,
            "--frames",
            "30",
            "--prefix",
            &ipc.prefix,
            "--ipc-root",
            &root,
        ],
        vec!["probe", "--device", b],
        vec![
            "record",
            "--device",
            b,
            "--output",
            out_xrec.to_str().unwrap(),
            "--frames",
            "5",
        ],
        vec!["bench", "pipeline", b],
        vec!["segment", b],
    ]
    .into_iter()
    .map(|v| v.into_iter().map(String::from).collect())
    .collect();
    for args in runs {
        let t0 = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
            .args(&args)
            .output_within(60)
            .unwrap_or_else(|e| panic!("{args:?}: {e}"));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} exited 0: {err}");
        let last = err.lines().last().unwrap_or("");
        assert!(
            last.starts_with("xtiond: error:") && last.contains(b),
            "{args:?}: {last}"
        );
        assert!(
            last.contains("no intact frame") || last.contains("CRC mismatch"),
            "{args:?}: {last}"
        );
        assert!(!err.contains("reopening in"), "{args:?} retried: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        eprintln!("{args:?}: exit {} in {:?}", out.status, t0.elapsed());
    }
}

/// Run `args`, read a few bytes of its output and close the pipe: it must exit 0 without a
/// panic.
fn closed_pipe(args: &[&str]) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut buf = [0u8; 100];
    out.read_exact(&mut buf)
        .unwrap_or_else(|e| panic!("{args:?}: less than 100 bytes of output: {e}"));
    drop(out);
    let mut err_pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err_pipe.read_to_string(&mut s);
        s
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("{args:?}: still running 60 s after its reader went away");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = reader.join().unwrap();
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert!(!err.contains("Broken pipe"), "{args:?}: {err}");
    assert_eq!(status.code(), Some(0), "{args:?}: {status}: {err}");
}

#[test]
fn a_closed_output_pipe_ends_every_printing_command_quietly() {
    let rec = common::fixture("table.xrec");
    let r = rec.to_str().unwrap();
    closed_pipe(&["segment", r, "--json"]);
    closed_pipe(&["segment", r]);
    closed_pipe(&["demo", "--frames", "90", "--fast"]);
    closed_pipe(&["demo", "--frames", "90", "--fast", "--json"]);
    closed_pipe(&["probe", "--device", r, "--frames", "60"]);
    closed_pipe(&["--help"]);
}

/// A label table is another process's output: a name holding terminal escapes, a bell, a
/// carriage return or a newline must reach `watch`'s output escaped, never as raw control
/// bytes (the daemon refuses such names at model load; this is a publisher that does not).
#[test]
fn watch_prints_hostile_label_names_escaped() {
    use xtiond_client::transport::detections::DetectionsPublisher;
    use xtiond_client::transport::labels::{LabelTable, LabelsPublisher};
    let (cfg, dir) = common::isolated_ipc("hostile-names");
    let n = xtiond_client::transport::node(&cfg, "hostile-daemon").unwrap();
    let det = DetectionsPublisher::create(&n, &cfg).unwrap();
    let labels = LabelsPublisher::create(&n, &cfg).unwrap();
    let evil = "Axis\u{1b}[2J\u{1b}]0;owned\u{7}\r\nM20 0.99\u{0}";
    labels
        .publish(&LabelTable::new(1, &[evil.to_string()]))
        .unwrap();
    for json in [false, true] {
        let mut args = vec!["watch", "--count", "3", "--timeout", "20"];
        if json {
            args.push("--json");
        }
        let child = Command::new(env!("CARGO_BIN_EXE_xtiond"))
            .args(&args)
            .args([
                "--prefix",
                &cfg.prefix,
                "--ipc-root",
                dir.path().to_str().unwrap(),
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let out = crate::daemon_process::publish_until_exit(child, &det, &labels, |i, d| {
            d.sequence = i;
            d.frame_index = i;
            d.labels_version = 1;
            d.num_objects = 1;
            d.objects[0] = xtiond_client::transport::detections::Object {
                track_id: 1,
                label_id: 0,
                probability: 0.9,
                passes: 3,
                ..Default::default()
            };
        });
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "watch (json {json}) failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("Axis"), "the name is shown: {stdout}");
        let raw: Vec<u8> = out
            .stdout
            .iter()
            .copied()
            .filter(|&b| b < 0x20 && b != b'\n' || b == 0x7f)
            .collect();
        assert!(raw.is_empty(), "raw control bytes {raw:?} in: {stdout:?}");
        // Each message is one line: the name's newline did not start another.
        let lines = stdout.lines().filter(|l| l.contains("Axis")).count();
        assert!(lines >= 3, "{lines} lines name the object: {stdout:?}");
    }
}
