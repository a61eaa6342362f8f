//! The binary's error lines name the file once (`X: data truncated: ...`, not
//! `reading X: X: data truncated: ...`).
use crate::common;
use crate::common::Answered;
use common::OutputWithin;
use xtiond::formats::pcd::DataKind;
use xtiond::PointCloud;

fn cloud() -> PointCloud {
    let (w, h) = (8u32, 6u32);
    PointCloud {
        points: (0..w * h)
            .map(|i| [(i % w) as f32 * 0.01, (i / w) as f32 * 0.01, 0.8])
            .collect(),
        colors: vec![[10, 20, 30]; (w * h) as usize],
        labels: None,
        width: w,
        height: h,
    }
}

#[test]
fn a_truncated_pcd_names_the_file_once() {
    let dir = tempfile::tempdir().unwrap();
    for kind in [
        DataKind::Binary,
        DataKind::BinaryCompressed,
        DataKind::Ascii,
    ] {
        let p = dir.path().join(format!("cut-{}.pcd", kind.as_str()));
        let b = xtiond::formats::pcd::to_bytes(&cloud(), kind);
        std::fs::write(&p, &b[..b.len() - 40]).unwrap();
        // The library's error.
        let e = xtiond::formats::pcd::read(&p).unwrap_err().to_string();
        let name = p.display().to_string();
        assert_eq!(e.matches(&name).count(), 1, "{e}");
        // The binary's line.
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
            .args(["segment", p.to_str().unwrap()])
            .output_within(60)
            .unwrap();
        let line = common::error_line(&out, "xtiond segment");
        assert_eq!(line.matches(&name).count(), 1, "{line}");
        assert!(
            line.contains("truncated") || line.contains("line"),
            "{line}"
        );
    }
}

/// A value from outside that holds a newline (a TOML `\n` in a model path given to `xtiond
/// set`) or a raw control character cannot forge a log line: the daemon's log and the
/// client's error line write them escaped, one event a line.
#[test]
fn a_newline_in_a_logged_value_cannot_forge_a_log_line() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let (ipc, dir) = common::isolated_ipc("log-forge");
    let cfg = super::daemon_process::write_config(dir.path(), &ipc, "demo.model.json");
    // A model file whose name holds a newline, a forged level and a control character.
    let evil = "m\nERROR xtiond: forged line\u{1}.json";
    std::fs::copy(common::fixture("demo.model.json"), dir.path().join(evil)).unwrap();
    let log = dir.path().join("daemon.log");
    let mut daemon = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["run", "--config"])
        .arg(&cfg)
        .env("XTIOND_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let client = common::connected(&ipc, 20);
    // TOML's escapes: the daemon's path gets a real newline and a real U+0001.
    let toml_path = format!(
        "{}/m\\nERROR xtiond: forged line\\u0001.json",
        dir.path().display()
    );
    let (ok, reply) = client
        .set(
            &[format!("classify.model=\"{toml_path}\"")],
            Duration::from_secs(15),
        )
        .answered();
    assert!(ok, "{reply}");
    // The pipeline names the model it took over in the log.
    let deadline = Instant::now() + Duration::from_secs(20);
    let text = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        // The change itself is logged first, in TOML's own escapes; the pipeline's line
        // names the path it took over.
        if text.contains("m\\nERROR xtiond: forged line\\u{1}.json") || Instant::now() > deadline {
            break text;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    // The client's error line for a refused path holds it escaped too.
    let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["set", "--prefix", &ipc.prefix, "--ipc-root"])
        .arg(ipc.root.as_ref().unwrap())
        .arg("classify.model=\"/nonexistent\\nERROR xtiond: forged refusal\\u001b[2J\"")
        .output_within(60)
        .unwrap();
    let _ = daemon.kill();
    let _ = daemon.wait();
    assert!(
        text.contains("forged line"),
        "the model was not logged:\n{text}"
    );
    for line in text.lines() {
        assert!(!line.starts_with("ERROR xtiond: forged"), "forged: {line}");
        assert!(!line.contains('\u{1}'), "raw control character: {line:?}");
    }
    assert!(
        text.contains("m\\nERROR xtiond: forged line\\u{1}.json"),
        "not escaped:\n{text}"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.lines()
            .all(|l| !l.starts_with("ERROR xtiond: forged") && !l.contains('\u{1b}')),
        "{err:?}"
    );
    let line = common::error_line(&out, "xtiond set");
    assert!(line.starts_with("xtiond: error: refused"), "{line:?}");
    assert!(
        line.contains("/nonexistent\\nERROR xtiond: forged refusal\\u{1b}[2J"),
        "{line:?}"
    );
}
