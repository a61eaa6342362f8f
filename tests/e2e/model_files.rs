//! Model files as the daemon meets them: one overwritten at the same path is what runs after
//! a `set` naming it or a reload (or it is refused), status names the running model by its
//! SHA-256; a hostile file of the largest size allowed costs little more memory than its own
//! bytes before it is refused.

use crate::common;
use crate::daemon_process::{write_config, DaemonProcess, FIXTURES};

use sha2::Digest;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use xtiond_client::client::Client;

fn sha256_hex(path: &Path) -> String {
    xtiond::classify::model::hex(&sha2::Sha256::digest(std::fs::read(path).unwrap()))
}

/// `xtiond status --json` of the daemon `cfg` configures, or its error.
fn try_status_json(cfg: &Path) -> Result<serde_json::Value, String> {
    let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["status", "--json", "--config", cfg.to_str().unwrap()])
        .output()
        .unwrap();
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    Ok(serde_json::from_slice(&out.stdout).unwrap())
}

fn status_json(cfg: &Path) -> serde_json::Value {
    try_status_json(cfg).unwrap_or_else(|e| panic!("{e}"))
}

/// `status --json` once its `model_sha256` is `sha` (status comes 5 times a second: the one
/// read may predate the change; a daemon that has just started may not have made its status
/// service yet: its supervisor thread does so beside the pipeline's), within 5 s.
fn status_with_model(cfg: &Path, sha: &str) -> serde_json::Value {
    let t0 = Instant::now();
    loop {
        let s = try_status_json(cfg);
        let done = matches!(&s, Ok(s) if s["model_sha256"] == sha);
        if done || t0.elapsed() > Duration::from_secs(5) {
            let s = s.unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s["model_sha256"], sha, "{s}");
            return s;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `xtiond set --config CFG ASSIGNMENT`: exit status and stderr.
fn cli_set(cfg: &Path, assignment: &str) -> (bool, String) {
    let (ok, _, err) = crate::daemon_process::cli(cfg, "set", &[assignment]);
    (ok, err)
}

/// Wait until the client's label table is `classes`.
fn labels_become(client: &Client, classes: &[String], what: &str) {
    let t0 = Instant::now();
    loop {
        let _ = client.wait(Duration::from_millis(100)).unwrap();
        if client.labels() == classes {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "{what}: labels {:?}, expected {classes:?}",
            client.labels()
        );
    }
}

fn classes_of(model: &str) -> Vec<String> {
    crate::daemon_process::model_classes(model)
}

#[test]
fn a_model_file_overwritten_in_place_is_what_runs_after_a_set_or_a_reload() {
    let (ipc, dir) = common::isolated_ipc("model-inplace");
    let model = dir.path().join("cell.model.json");
    std::fs::copy(Path::new(FIXTURES).join("demo.model.json"), &model).unwrap();
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    // The configuration names the copy, not the fixture.
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        &format!("{FIXTURES}/demo.model.json"),
        model.to_str().unwrap(),
    );
    std::fs::write(&cfg, text).unwrap();
    let daemon = DaemonProcess::spawn(&cfg);
    let client = common::connected(&ipc, 30);
    labels_become(&client, &classes_of("demo.model.json"), "at start");
    let demo_sha = sha256_hex(&model);
    status_with_model(&cfg, &demo_sha);

    // Another model written over the same file, then named again: it runs.
    std::fs::copy(Path::new(FIXTURES).join("paper.model.json"), &model).unwrap();
    let paper_sha = sha256_hex(&model);
    let (ok, err) = cli_set(&cfg, &format!("classify.model=\"{}\"", model.display()));
    assert!(ok, "{err}");
    labels_become(&client, &classes_of("paper.model.json"), "after the set");
    status_with_model(&cfg, &paper_sha);

    // A change of another key reads no model file; the same bytes named again change nothing.
    let version = client.labels_version();
    let (ok, err) = cli_set(&cfg, &format!("classify.model=\"{}\"", model.display()));
    assert!(ok, "{err}");
    let _ = client.wait(Duration::from_millis(300)).unwrap();
    assert_eq!(
        client.labels_version(),
        version,
        "the same bytes were loaded again"
    );

    // What the file holds now is checked: a half-written file is refused, the model stays.
    let whole = std::fs::read(Path::new(FIXTURES).join("demo.model.json")).unwrap();
    std::fs::write(&model, &whole[..whole.len() / 2]).unwrap();
    let (ok, err) = cli_set(&cfg, &format!("classify.model=\"{}\"", model.display()));
    assert!(!ok && err.contains("classify.model"), "{err}");
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(status_json(&cfg)["model_sha256"], paper_sha.as_str());

    // A reload (SIGHUP, the same configuration file) reads the model file again.
    std::fs::write(&model, &whole).unwrap();
    daemon.signal(libc::SIGHUP);
    labels_become(&client, &classes_of("demo.model.json"), "after SIGHUP");
    let s = status_with_model(&cfg, &demo_sha);
    assert_eq!(s["last_error"], "", "{s}");
    daemon.signal(libc::SIGTERM);
    assert!(daemon.wait(Duration::from_secs(10)).success());
}

/// Run `cmd` to its end (within `secs`): exit code, stderr, and its peak resident memory (kB),
/// from its `VmHWM` (its own address space since `exec`: the rusage of a child also counts the
/// spawning test process's memory it shared until then), read every few milliseconds.
fn run_measured(cmd: &mut Command, secs: u64) -> (i32, String, u64) {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let status_file = format!("/proc/{}/status", child.id());
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut peak_kb = 0;
    let status = loop {
        if let Some(kb) = std::fs::read_to_string(&status_file).ok().and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        }) {
            peak_kb = peak_kb.max(kb);
        }
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{cmd:?} still running after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    (status.code().unwrap_or(-1), reader.join().unwrap(), peak_kb)
}

/// A file of `len` bytes: `head`, then `unit` repeated, then `tail`.
fn write_repeated(path: &Path, head: &str, unit: &str, tail: &str, len: usize) {
    let n = (len - head.len() - tail.len()) / unit.len();
    let mut s = String::with_capacity(len);
    s.push_str(head);
    for i in 0..n {
        // Separators between the units, not after the last.
        if i + 1 < n {
            s.push_str(unit);
        } else {
            s.push_str(unit.trim_end_matches(','));
        }
    }
    s.push_str(tail);
    std::fs::write(path, s).unwrap();
}

#[test]
fn a_hostile_model_file_costs_little_more_than_its_size_before_it_is_refused() {
    let (ipc, dir) = common::isolated_ipc("model-memory");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let path = dir.path().join("hostile.model.json");
    let len = 64 << 20; // the largest model file read
    let head = r#"{"format":"xtiond-classifier","version":3,"sha256":"00","model":"#;
    let cases = [
        ("[", "0,", "]", "not an xtiond classifier model"),
        (
            &format!(r#"{head}{{"classes":["#)[..],
            r#""","#,
            "]}}",
            "corrupt",
        ),
        (
            &format!(r#"{head}{{"classes":["a","b"],"kind":{{"Cph":{{"views":["#)[..],
            "[],",
            "]}}}}",
            "corrupt",
        ),
    ];
    for (head, unit, tail, says) in cases {
        write_repeated(&path, head, unit, tail, len);
        let t0 = Instant::now();
        let (code, err, rss_kb) = run_measured(
            Command::new(env!("CARGO_BIN_EXE_xtiond")).args([
                "run",
                "--config",
                cfg.to_str().unwrap(),
                "--model",
                path.to_str().unwrap(),
            ]),
            60,
        );
        eprintln!(
            "{head:.40}{unit}...: exit {code} in {:?}, peak RSS {} MB: {}",
            t0.elapsed(),
            rss_kb / 1024,
            err.lines().last().unwrap_or("")
        );
        assert_ne!(code, 0, "accepted: {err}");
        assert!(
            err.contains("hostile.model.json") && err.contains(says),
            "{err}"
        );
        // The file itself (64 MB), the daemon (~40 MB), and a margin: not the gigabyte a
        // parse into generic values takes.
        assert!(
            rss_kb < 200 * 1024,
            "refusing a {} MB file took {} MB",
            len >> 20,
            rss_kb / 1024
        );
    }
}

#[test]
fn a_class_name_the_label_table_cannot_carry_is_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("train");
    let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([
            "gen-fixture",
            "--training",
            data.to_str().unwrap(),
            "--scenes",
            "2",
        ])
        .output()
        .unwrap();
    common::assert_ok(&out, "xtiond gen-fixture");
    let long = "nut_m8_din934_zinc_plated_from_the_second_supplier_12mm";
    for (from, to, says) in [
        ("nut", long, "limit of 47 bytes"),
        (long, "unknown", "rename the class"),
    ] {
        std::fs::rename(data.join(from), data.join(to)).unwrap();
        let t0 = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
            .args(["train", "--data", data.to_str().unwrap()])
            .args(["-o", dir.path().join("m.json").to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "trained with class {to}: {err}");
        assert!(err.contains(to) && err.contains(says), "{err}");
        assert!(!dir.path().join("m.json").exists());
        eprintln!("class {to:?} refused in {:?}", t0.elapsed());
    }
}
