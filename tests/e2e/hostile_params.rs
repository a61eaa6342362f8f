//! Hostile parameters against a running daemon process: a model path that names a device, a
//! FIFO, a directory, a text file, an oversized or truncated file; a parameter that passes its
//! range check but makes every frame fail. Each is refused to the caller (non-zero exit,
//! ok = 0, the reason), and nothing changes: the configuration version, what `get` reports,
//! the model that classifies, the frames that keep coming. SIGTERM still ends the daemon
//! promptly, even while a change is being checked.

use crate::common;
use crate::common::Answered;
use crate::daemon_process::{spawn_demo, write_config, DaemonProcess, FIXTURES};

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The daemon's resident memory, kB.
fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a path in our own temporary directory.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

/// `xtiond set --config CFG ASSIGNMENTS...`: exit status and stderr.
fn cli_set(cfg: &Path, assignments: &[&str]) -> (bool, String) {
    let (ok, _, err) = crate::daemon_process::cli(cfg, "set", assignments);
    (ok, err)
}

/// The paths a hostile caller might name as a model, and what the refusal must say.
fn hostile_model_paths(dir: &Path) -> Vec<(PathBuf, &'static str)> {
    let fifo = dir.join("model.fifo");
    mkfifo(&fifo);
    let big = dir.join("big.model.json");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(100 << 20)
        .unwrap();
    let truncated = dir.join("truncated.model.json");
    let whole = std::fs::read(format!("{FIXTURES}/demo.model.json")).unwrap();
    std::fs::write(&truncated, &whole[..whole.len() / 2]).unwrap();
    vec![
        ("/dev/zero".into(), "character device"),
        (fifo, "FIFO"),
        ("/etc/passwd".into(), "not valid JSON"),
        (dir.to_path_buf(), "directory"),
        (big, "over the limit"),
        (truncated, "truncated"),
        ("/nonexistent/model.json".into(), "No such file"),
    ]
}

#[test]
fn a_model_path_that_is_not_a_model_is_refused_and_nothing_changes() {
    let (ipc, dir, cfg, daemon) = spawn_demo("hostile-model");
    let client = common::streaming(&ipc, 30);
    let model_before = client
        .get(Some("classify.model"), Duration::from_secs(5))
        .answered();
    let version_before = client
        .status(Duration::from_secs(5))
        .unwrap()
        .config_version;
    let labels_before = client.labels();
    assert!(!labels_before.is_empty(), "the demo model has classes");
    for (path, says) in hostile_model_paths(dir.path()) {
        let value = format!("classify.model=\"{}\"", path.display());
        let t0 = Instant::now();
        let (ok, err) = cli_set(&cfg, &[&value]);
        assert!(!ok, "{value} was accepted");
        assert!(
            err.contains("refused") && err.contains("classify.model") && err.contains(says),
            "{value}: {err}"
        );
        // The pose model takes the same checks, through the client library (ok = 0).
        let (ok, reason) = client
            .set(
                &[format!("classify.pose_model=\"{}\"", path.display())],
                Duration::from_secs(15),
            )
            .answered();
        assert!(
            !ok && reason.contains(says),
            "pose_model {path:?}: {reason}"
        );
        eprintln!("{} refused in {:?}", path.display(), t0.elapsed());
    }
    // Nothing changed: the same model, version and labels, and frames still come.
    assert_eq!(
        client
            .get(Some("classify.model"), Duration::from_secs(5))
            .answered(),
        model_before
    );
    let s = client.status(Duration::from_secs(5)).unwrap();
    assert_eq!(
        s.config_version, version_before,
        "a refused set changed the version"
    );
    assert!(s.last_error().is_empty(), "{}", s.last_error());
    let d = client
        .wait(Duration::from_secs(5))
        .unwrap()
        .expect("frames stopped");
    assert_eq!(client.labels(), labels_before);
    assert_eq!(d.labels_version, 1, "the model was reloaded");
    let rss = rss_kb(daemon.pid());
    assert!(rss < 200 * 1024, "RSS {rss} kB after the attack");
    // A good change still goes through.
    let (ok, err) = cli_set(&cfg, &["classify.threshold=0.6"]);
    assert!(ok, "{err}");
    daemon.signal(libc::SIGTERM);
    let t0 = Instant::now();
    assert!(daemon.wait(Duration::from_secs(10)).success());
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
}

#[test]
fn a_parameter_that_makes_every_frame_fail_is_refused_with_the_stage_error() {
    let (ipc, _dir, cfg, _daemon) = spawn_demo("hostile-dry");
    let client = common::streaming(&ipc, 30);
    let before = client.status(Duration::from_secs(5)).unwrap();
    // In range for the range checks (finite, min below max), but the Euclidean method's voxel
    // grid over so large a crop box has more cells than it can number: every frame would fail.
    let (ok, err) = cli_set(
        &cfg,
        &[
            "segment.method=euclidean",
            "segment.crop_min=[-1e20, -1e20, -1e20]",
            "segment.crop_max=[1e20, 1e20, 1e20]",
        ],
    );
    assert!(!ok, "accepted");
    assert!(
        err.contains("tried on frame") && err.contains("voxel grid too fine"),
        "{err}"
    );
    // Out of what the sensor can mean: refused by the range check, naming the key.
    let (ok, err) = cli_set(
        &cfg,
        &["segment.method=euclidean", "segment.voxel_leaf=1e-30"],
    );
    assert!(!ok);
    assert!(
        err.contains("segment.voxel_leaf") && err.contains("resolves"),
        "{err}"
    );
    assert_eq!(
        client
            .get(Some("segment.method"), Duration::from_secs(5))
            .answered()
            .1,
        "\"organized\""
    );
    // Still processing every frame: none failed since.
    std::thread::sleep(Duration::from_millis(500));
    let after = client.status(Duration::from_secs(5)).unwrap();
    assert_eq!(after.config_version, before.config_version);
    assert_eq!(after.frames_failed, 0, "{}", after.last_error());
    assert!(after.frames_processed > before.frames_processed);
    // The same change that works is accepted (the dry run does not refuse good values).
    let (ok, err) = cli_set(
        &cfg,
        &["segment.method=euclidean", "segment.voxel_leaf=0.006"],
    );
    assert!(ok, "{err}");
}

#[test]
fn sigterm_ends_the_daemon_promptly_while_a_change_is_checked() {
    let (ipc, dir, cfg, daemon) = spawn_demo("hostile-term");
    let client = common::streaming(&ipc, 30);
    // A large file of valid JSON (inside the size limit) takes a while to parse.
    let slow = dir.path().join("slow.model.json");
    let mut text = String::from(
        r#"{"format": "xtiond-classifier", "version": 2, "sha256": "0", "model": {"classes": ["#,
    );
    for i in 0..3_000_000 {
        text.push_str(&format!("\"c{i}\","));
    }
    text.push_str("\"end\"]}}");
    std::fs::write(&slow, text).unwrap();
    let (cfg2, slow2) = (cfg.clone(), slow.clone());
    let setter = std::thread::spawn(move || {
        cli_set(&cfg2, &[&format!("classify.model=\"{}\"", slow2.display())])
    });
    std::thread::sleep(Duration::from_millis(300));
    drop(client);
    daemon.signal(libc::SIGTERM);
    let t0 = Instant::now();
    assert!(daemon.wait(Duration::from_secs(10)).success());
    let took = t0.elapsed();
    assert!(took < Duration::from_secs(2), "SIGTERM took {took:?}");
    // The set did not succeed (refused, or the daemon went away).
    let (ok, err) = setter.join().unwrap();
    assert!(!ok, "{err}");
}

/// `xtiond get --config CFG KEY`: exit status, stdout and stderr.
fn cli_get(cfg: &Path, key: &str) -> (bool, String, String) {
    crate::daemon_process::cli(cfg, "get", &[key])
}

/// `f()` while `n` control clients connect to the daemon at `ipc` and hold on.
fn while_held<T>(ipc: &xtiond::config::IpcConfig, n: usize, f: impl FnOnce() -> T) -> T {
    use xtiond_client::transport::control::ControlClient;
    let node = xtiond_client::transport::node(ipc, "hostile-holder").unwrap();
    let held: Vec<ControlClient> = (0..n)
        .map(|_| ControlClient::open(&node, ipc).unwrap())
        .collect();
    let answer = f();
    drop(held);
    answer
}

#[test]
fn held_control_clients_leave_slots_and_a_full_service_names_its_limit() {
    let (ipc, _dir, cfg, daemon) = spawn_demo("hostile-slots");
    let _client = common::streaming(&ipc, 30);
    // Sixteen controllers that connect and hold on (what made `get` fail before).
    let (ok, out, err) = while_held(&ipc, 16, || cli_get(&cfg, "segment.voxel_leaf"));
    assert!(ok, "{err}");
    assert_eq!(out.trim(), "0.005");
    drop(daemon);

    // A daemon with few slots: once they are taken, the refusal says so and names the key.
    let (ipc, dir) = common::isolated_ipc("hostile-slots4");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, format!("{text}max_control_clients = 4\n")).unwrap();
    let _daemon = DaemonProcess::spawn(&cfg);
    let _client = common::streaming(&ipc, 30);
    let (ok, _, err) = while_held(&ipc, 4, || cli_get(&cfg, "segment.voxel_leaf"));
    assert!(!ok);
    assert!(
        err.contains("all 4 control client slots are taken")
            && err.contains("ipc.max_control_clients"),
        "{err}"
    );
    let (ok, out, err) = cli_get(&cfg, "segment.voxel_leaf");
    assert!(ok, "{err}");
    assert_eq!(out.trim(), "0.005");
}

/// A controller that sends changes back to back, each one tried on a frame before it is
/// accepted, costs the pipeline no more frames than the same time without it: trials run
/// below the pipeline's priority, one at a time, and every change is answered. (Switching
/// `segment.method` back and forth five times a second does cost frames: the pipeline thread
/// builds the other method's stages at each switch.)
#[test]
fn a_flood_of_changes_costs_the_pipeline_no_frame() {
    let (ipc, _dir, _cfg, _daemon) = spawn_demo("hostile-flood");
    let client = common::streaming(&ipc, 30);
    // (processed, dropped, config versions, how long) while `during` returns true.
    let measure = |during: &mut dyn FnMut(Duration) -> bool| {
        let before = client.status(Duration::from_secs(5)).unwrap();
        let t0 = Instant::now();
        while during(t0.elapsed()) {}
        let took = t0.elapsed();
        std::thread::sleep(Duration::from_millis(300));
        let after = client.status(Duration::from_secs(5)).unwrap();
        assert_eq!(after.frames_failed, 0, "{}", after.last_error());
        (
            after.frames_processed - before.frames_processed,
            after.frames_dropped_pipeline - before.frames_dropped_pipeline,
            after.config_version - before.config_version,
            took,
        )
    };
    // The flood: at least 8 changes, each checked by a trial of the whole pipeline below its
    // priority (on a busy machine that takes longer than on a quiet one, so the window is as
    // long as the 8 take, up to 30 s); then a quiet window as long. The machine's other load
    // (other tests, builds) differs between the two windows, so a pair that misses is measured
    // again, up to 3 pairs: a trial at the pipeline's priority costs frames in every pair.
    let mut pairs = Vec::new();
    for _ in 0..3 {
        let (mut answered, mut accepted) = (0u64, 0u64);
        let flood = measure(&mut |t| {
            if answered >= 8 && t >= Duration::from_secs(2) || t >= Duration::from_secs(30) {
                return false;
            }
            let a = match answered % 4 {
                0 => "classify.threshold=0.65",
                1 => "segment.plane_distance=0.012",
                2 => "track.gate=0.06",
                _ => "segment.plane_distance=0.01",
            };
            let (ok, why) = client
                .set(&[a.to_string()], Duration::from_secs(15))
                .answered();
            if !ok {
                eprintln!("{a}: refused: {why}");
            }
            answered += 1;
            accepted += ok as u64;
            true
        });
        let span = flood.3;
        let quiet = measure(&mut |t| {
            std::thread::sleep(Duration::from_millis(50));
            t < span
        });
        let rate = |m: &(u64, u64, u64, Duration)| m.0 as f64 / m.3.as_secs_f64();
        eprintln!(
            "flood of {answered} changes ({accepted} accepted) in {:.1} s: {} processed, {} dropped; quiet {:.1} s: {} processed, {} dropped",
            flood.3.as_secs_f64(), flood.0, flood.1, quiet.3.as_secs_f64(), quiet.0, quiet.1
        );
        assert!(answered >= 8, "only {answered} changes answered in 30 s");
        assert_eq!(flood.2, accepted, "every accepted change counted once");
        let held = flood.1 <= quiet.1 + 2 && rate(&flood) >= 0.9 * rate(&quiet);
        pairs.push((flood, quiet));
        if held {
            return;
        }
    }
    panic!("the flood cost the pipeline frames in every pair (flood, quiet): {pairs:?}");
}

/// Every reply carries all of its text: a value too long for one control reply (a 1 500-byte
/// model path) is refused naming the key, and `xtiond get` still prints the whole
/// configuration as TOML; a change names keys in full, once each, never a whole section.
#[test]
fn replies_are_whole_and_a_change_names_each_key_once_in_full() {
    let (ipc, _dir, cfg, daemon) = spawn_demo("hp-reply");
    let client = common::streaming(&ipc, 30);
    let (_, before) = client.get(None, Duration::from_secs(5)).answered();
    let long = format!("/{}", "m".repeat(1499));
    for (assignments, says) in [
        (
            vec![format!("classify.model=\"{long}\"")],
            "`classify.model`: 1500 bytes, over the 1024",
        ),
        (
            vec!["segment={}".to_string()],
            "`segment` is a section, not a key",
        ),
        (
            vec![
                "classify.threshold=0.6".into(),
                "classify.threshold=0.7".into(),
            ],
            "`classify.threshold` is given twice",
        ),
        (
            vec!["plane_mode=single".into()],
            "(the full key: `segment.plane_mode`)",
        ),
    ] {
        let (ok, reply) = client.set(&assignments, Duration::from_secs(15)).answered();
        assert!(!ok && reply.contains(says), "{assignments:?}: {reply}");
    }
    // A zero timeout sends nothing: no answer could be there already, and a SET given up on
    // at once must not be applied after its caller was told it timed out.
    let zero = client.set(&["classify.threshold=0.77".into()], Duration::ZERO);
    assert!(
        matches!(
            zero,
            Err(xtiond_client::client::ControlError::Ipc(
                xtiond_client::IpcError::Timeout(_)
            ))
        ),
        "{zero:?}"
    );
    std::thread::sleep(Duration::from_millis(300));
    let (ok, after) = client.get(None, Duration::from_secs(5)).answered();
    assert!(ok);
    assert_eq!(after, before, "a refused change changed something");
    toml::from_str::<toml::Table>(&after).unwrap();
    let (ok, out, _) = cli_get(&cfg, "classify.model");
    assert!(ok && out.contains("demo.model.json"), "{out}");
    daemon.kill9();
}
