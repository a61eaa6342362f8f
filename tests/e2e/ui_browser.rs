//! The operator page in a real browser: headless Chromium driven through chromedriver
//! (WebDriver over HTTP on loopback) against a daemon playing the bundled recording. It loads
//! the page, sees the detections appear, moves a slider with the keyboard and checks that the
//! daemon's parameter changed, sees a refused change shown as such, and saves a screenshot
//! (`target/tmp/ui_browser.png`).
//!
//! It runs on its own, after the rest of the suite (`cargo test --test e2e ui_browser --
//! --ignored`; `.ci/run` does so as a step of its own after `cargo test --workspace`): beside
//! the whole suite on a 2-core machine Chromium exited during start-up in every try. Skips,
//! saying why, where Chromium or chromedriver is missing (`.ci/run` installs the Debian
//! packages `chromium` and `chromium-driver`); with `CI=true` a Chromium that is installed
//! but will not start fails the test. `CHROMIUM` / `CHROMEDRIVER` override the paths.

use crate::common;

use common::http::{free_port, post_json, request, Response};
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use xtiond::daemon::{Daemon, Options};

/// Under CI (`CI=true`, as CI systems and `.ci/run` set it).
fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

fn find(var: &str, candidates: &[&str]) -> Option<PathBuf> {
    if let Ok(p) = std::env::var(var) {
        return Some(PathBuf::from(p)).filter(|p| p.exists());
    }
    candidates.iter().map(PathBuf::from).find(|p| p.exists())
}

/// chromedriver and the browser it drives, ended (session closed, driver killed) on drop,
/// also when the test fails.
struct Browser {
    driver: Child,
    addr: SocketAddr,
    session: Option<String>,
    _profile: tempfile::TempDir,
}

const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

impl Browser {
    /// chromedriver and a browser session. On a loaded machine Chromium now and then exits
    /// while it starts ("session not created: Chrome instance exited"); each try starts
    /// afresh (new driver, new profile), and a failure shows the end of the driver's log
    /// (all of it in `target/tmp/ui_browser-chromedriver-PORT.log`).
    fn start(chromium: &PathBuf, chromedriver: &PathBuf) -> Result<Browser, String> {
        let mut failures = Vec::new();
        // Failures come in bursts that last seconds (five tries within 16 s all failed once):
        // wait longer each time, a minute in all.
        for (k, wait) in [0u64, 1, 2, 4, 8, 16, 30].into_iter().enumerate() {
            std::thread::sleep(Duration::from_secs(wait));
            match Browser::try_start(chromium, chromedriver) {
                Ok(b) => {
                    if k > 0 {
                        eprintln!("browser session after {k} failed tries");
                    }
                    return Ok(b);
                }
                Err(e) => failures.push(e),
            }
        }
        Err(format!(
            "no browser session in 7 tries over a minute:\n{}",
            failures.join("\n---\n")
        ))
    }

    fn try_start(chromium: &PathBuf, chromedriver: &PathBuf) -> Result<Browser, String> {
        let port = free_port();
        let profile = tempfile::tempdir().unwrap();
        let log = profile.path().join("chromedriver.log");
        let inherited = signal_state();
        let mut cmd = Command::new(chromedriver);
        cmd.arg(format!("--port={port}"))
            .arg(format!("--log-path={}", log.display()))
            .arg("--verbose")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        // Chromium needs its signals as a fresh process has them. This test process runs many
        // other tests' threads and libraries beside this one, and a signal ignored or blocked
        // here would pass through exec to chromedriver and Chromium (whose browser process
        // then dies at start-up: seen under the full suite).
        // SAFETY: between fork and exec only async-signal-safe calls (signal, sigprocmask).
        unsafe {
            std::os::unix::process::CommandExt::pre_exec(&mut cmd, || {
                for sig in 1..32 {
                    if sig != libc::SIGKILL && sig != libc::SIGSTOP {
                        libc::signal(sig, libc::SIG_DFL);
                    }
                }
                let mut none: libc::sigset_t = std::mem::zeroed();
                libc::sigemptyset(&mut none);
                libc::sigprocmask(libc::SIG_SETMASK, &none, std::ptr::null_mut());
                Ok(())
            });
        }
        let driver = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", chromedriver.display()));
        let addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        let mut b = Browser {
            driver,
            addr,
            session: None,
            _profile: profile,
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Ok(r) = request(addr, "GET", "/status", &[], b"", Duration::from_secs(2)) {
                if r.status == 200 && r.json()["value"]["ready"] == true {
                    break;
                }
            }
            if Instant::now() > deadline {
                return Err("chromedriver not ready in 20 s".into());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let args = [
            "--headless".to_string(),
            "--no-sandbox".into(),
            "--disable-gpu".into(),
            "--disable-background-networking".into(),
            "--disable-component-update".into(),
            "--disable-sync".into(),
            "--disable-quic".into(),
            "--no-first-run".into(),
            "--disable-dev-shm-usage".into(),
            "--window-size=1280,1000".into(),
            format!("--user-data-dir={}", b._profile.path().display()),
        ];
        let caps = serde_json::json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": chromium, "args": args},
        }}});
        let r = post_json(addr, "/session", &caps, Duration::from_secs(90))
            .map_err(|e| format!("new session: {e}"))?;
        if r.status != 200 {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let keep = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
                .join(format!("ui_browser-chromedriver-{port}.log"));
            let _ = std::fs::write(&keep, &text);
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            return Err(format!(
                "new session ({inherited}): {} {}\nchromedriver log (end):\n{}",
                r.status,
                r.text(),
                tail.join("\n")
            ));
        }
        b.session = Some(r.json()["value"]["sessionId"].as_str().unwrap().to_string());
        Ok(b)
    }

    fn call(&self, method: &str, path: &str, body: &serde_json::Value) -> serde_json::Value {
        let sid = self.session.as_ref().unwrap();
        let r = request(
            self.addr,
            method,
            &format!("/session/{sid}{path}"),
            &[("Content-Type", "application/json")],
            body.to_string().as_bytes(),
            Duration::from_secs(60),
        )
        .unwrap();
        check(&r, path);
        r.json()["value"].clone()
    }

    fn script(&self, js: &str) -> serde_json::Value {
        self.call(
            "POST",
            "/execute/sync",
            &serde_json::json!({"script": js, "args": []}),
        )
    }

    /// Run `js` until it returns something for which `ok` holds.
    fn wait_for(
        &self,
        what: &str,
        js: &str,
        ok: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let v = self.script(js);
            if ok(&v) {
                return v;
            }
            assert!(Instant::now() < deadline, "{what}: still {v} after 30 s");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn element(&self, css: &str) -> String {
        let v = self.call(
            "POST",
            "/element",
            &serde_json::json!({"using": "css selector", "value": css}),
        );
        v[ELEMENT].as_str().unwrap().to_string()
    }
}

fn check(r: &Response, what: &str) {
    assert_eq!(r.status, 200, "WebDriver {what}: {}", r.text());
}

impl Drop for Browser {
    fn drop(&mut self) {
        if let Some(sid) = self.session.take() {
            let _ = request(
                self.addr,
                "DELETE",
                &format!("/session/{sid}"),
                &[],
                b"",
                Duration::from_secs(20),
            );
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// This process's signals that a child would inherit through exec: those ignored (process-wide)
/// and those blocked in the calling thread.
fn signal_state() -> String {
    let (mut ignored, mut blocked) = (Vec::new(), Vec::new());
    // SAFETY: reading dispositions and the thread's mask into local, zeroed structures.
    unsafe {
        let mut mask: libc::sigset_t = std::mem::zeroed();
        libc::pthread_sigmask(libc::SIG_BLOCK, std::ptr::null(), &mut mask);
        for sig in 1..32 {
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, std::ptr::null(), &mut old) == 0
                && old.sa_sigaction == libc::SIG_IGN
            {
                ignored.push(sig);
            }
            if libc::sigismember(&mask, sig) == 1 {
                blocked.push(sig);
            }
        }
    }
    format!("signals ignored here {ignored:?}, blocked {blocked:?}; reset for chromedriver")
}

fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for v in s.bytes().filter_map(val) {
        acc = (acc << 6) | v as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    out
}

#[test]
#[ignore = "run on its own after the suite: cargo test --test e2e ui_browser -- --ignored (.ci/run does)"]
fn operator_page_in_headless_chromium() {
    let Some(chromium) = find(
        "CHROMIUM",
        &["/usr/bin/chromium", "/usr/bin/chromium-browser"],
    ) else {
        eprintln!(
            "SKIP: Chromium not found (apt-get install chromium chromium-driver; or set CHROMIUM)"
        );
        return;
    };
    let Some(chromedriver) = find("CHROMEDRIVER", &["/usr/bin/chromedriver"]) else {
        eprintln!(
            "SKIP: chromedriver not found (apt-get install chromium-driver; or set CHROMEDRIVER)"
        );
        return;
    };

    let (ipc, _dir) = common::isolated_ipc("browser");
    let cfg = common::page_config(ipc);
    let daemon = Daemon::start(cfg, Options::default()).unwrap();
    let page = format!("http://{}/", daemon.ui_addr().unwrap());

    // Chromium that will not start at all is this machine's problem, not the page's: on a
    // developer's machine said loudly, with chromedriver's log, and skipped (every check of
    // the page itself fails the test as usual once a browser runs). In CI (`CI=true`) it
    // fails: an installed browser that cannot start means the page went untested there.
    let b = match Browser::start(&chromium, &chromedriver) {
        Ok(b) => b,
        Err(e) if e.contains("Chrome instance exited") && !in_ci() => {
            eprintln!("SKIP: Chromium exited during start-up in every try: {e}");
            return;
        }
        Err(e) => panic!("{e}"),
    };
    b.call("POST", "/url", &serde_json::json!({"url": page}));
    let title = b.call("GET", "/title", &serde_json::json!({}));
    assert!(title.as_str().unwrap().starts_with("xtiond"), "{title}");

    // The detections appear in the table, with the demo model's labels.
    let truth = common::truth_names();
    let labels = b.wait_for(
        "detections table",
        "return [...document.querySelectorAll('#detections tbody tr')]\
         .map(tr => tr.children[1].textContent)",
        |v| {
            let got: BTreeSet<String> = v
                .as_array()
                .unwrap()
                .iter()
                .map(|s| s.as_str().unwrap().to_string())
                .collect();
            got == truth
        },
    );
    eprintln!("labels in the page: {labels}");
    // The live picture arrived (the annotated 640x480 frame), and keeps coming.
    b.wait_for(
        "picture",
        "return document.getElementById('frame').naturalWidth",
        |v| v == 640,
    );
    // Keeps coming: the encoder runs far below the pipeline's priority (nice +15), so on a
    // machine busy with other work it gets little CPU; the rate is not what is checked here
    // (tests/e2e/hostile_page.rs measures it), only that pictures follow one another.
    let first = daemon.ui_scenes();
    let t = Instant::now();
    while daemon.ui_scenes() < first + 3 {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "{first} then {} pictures in 20 s",
            daemon.ui_scenes()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!("3 more pictures in {:?}", t.elapsed());
    // Status figures.
    b.wait_for(
        "status",
        "return document.getElementById('state').textContent",
        |v| v == "streaming",
    );
    // The slider shows the value in force.
    b.wait_for(
        "slider value",
        "return document.querySelector(\"input[data-key='classify.threshold']\").value",
        |v| v == "0.5",
    );

    // Move the threshold slider one step with the keyboard, as an operator would.
    assert_eq!(daemon.config().classify.threshold, 0.5);
    let slider = b.element("input[data-key='classify.threshold']");
    b.call(
        "POST",
        &format!("/element/{slider}/value"),
        &serde_json::json!({"text": "\u{E014}"}),
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while daemon.config().classify.threshold != 0.51 {
        assert!(
            Instant::now() < deadline,
            "threshold still {} after moving the slider",
            daemon.config().classify.threshold
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    b.wait_for(
        "applied message",
        "const m = document.getElementById('message'); return [m.className, m.textContent]",
        |v| v[0] == "ok" && v[1].as_str().unwrap().contains("classify.threshold = 0.51"),
    );

    // A refused change is shown as refused, and nothing changes.
    let free = b.element("#free");
    b.call(
        "POST",
        &format!("/element/{free}/value"),
        &serde_json::json!({"text": "classify.threshold=0.6\nsegment.cluster_min_points=100000"}),
    );
    let button = b.element("#free-apply");
    b.call(
        "POST",
        &format!("/element/{button}/click"),
        &serde_json::json!({}),
    );
    b.wait_for(
        "refusal message",
        "const m = document.getElementById('message'); return [m.className, m.textContent]",
        |v| v[0] == "error" && v[1].as_str().unwrap().contains("cluster_min_points"),
    );
    assert_eq!(daemon.config().classify.threshold, 0.51);

    // Only the running method's parameters are shown: the organized ones, not the voxel grid.
    let shown =
        |key: &str| format!("return !document.querySelector(\".param[data-key='{key}']\").hidden");
    b.wait_for("organized rows", &shown("segment.organized.stride"), |v| {
        v == true
    });
    b.wait_for("euclidean rows hidden", &shown("segment.voxel_leaf"), |v| {
        v == false
    });
    // Switch the method with the selector: the daemon runs it, the page shows its parameters.
    // Click the option `option` and wait (10 s) until the daemon's configuration `done`.
    let choose = |option: &str, what: &str, done: &dyn Fn(&xtiond::config::Config) -> bool| {
        let el = b.element(option);
        b.call(
            "POST",
            &format!("/element/{el}/click"),
            &serde_json::json!({}),
        );
        let deadline = Instant::now() + Duration::from_secs(10);
        while !done(&daemon.config()) {
            assert!(Instant::now() < deadline, "{what} not switched");
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    choose("#method option[value='euclidean']", "method", &|c| {
        c.segment.method == xtiond::config::SegmentMethod::Euclidean
    });
    b.wait_for("euclidean rows", &shown("segment.voxel_leaf"), |v| {
        v == true
    });
    b.wait_for(
        "organized rows hidden",
        &shown("segment.organized.stride"),
        |v| v == false,
    );
    b.wait_for(
        "method read back",
        "return document.getElementById('method').value",
        |v| v == "euclidean",
    );
    // Switch the output frame: the daemon publishes in it, the page says so.
    choose(
        "#output-frame option[value='table']",
        "output frame",
        &|c| c.output.frame == xtiond::config::OutputFrame::Table,
    );
    b.wait_for(
        "frame shown",
        "return [document.getElementById('output-frame').value,          document.getElementById('frame-name').textContent]",
        |v| v[0] == "table" && v[1] == "table frame",
    );
    // Click an object (its row; the table is redrawn 5 times a second, so find and click it
    // in one step): its details, with its pose in the table frame.
    let track = b.script(
        "const tr = document.querySelector('#detections tbody tr'); tr.click(); \
         return tr.children[0].textContent",
    );
    let details = b.wait_for(
        "object details",
        "return Object.fromEntries([...document.querySelectorAll('#details dd')]         .map(dd => [dd.dataset.field, dd.textContent]))",
        |v| v["position"].as_str().is_some_and(|p| p.contains("table frame")),
    );
    eprintln!("details of the clicked object: {details}");
    assert_eq!(details["track"].as_str(), track.as_str());
    for field in ["label", "top classes", "passes", "yaw", "box"] {
        assert!(details[field].is_string(), "{field} missing: {details}");
    }
    assert!(
        !details["top classes"].as_str().unwrap().starts_with('—'),
        "{details}"
    );

    // Ask for more certainty than the demo model has: every object is unclassified, and its
    // row names the two classes it was torn between (from the picture's top classes).
    let addr = daemon.ui_addr().unwrap();
    let r = request(
        addr,
        "POST",
        "/api/set",
        &[("X-Xtiond", "1")],
        b"classify.threshold=0.9999",
        Duration::from_secs(20),
    )
    .unwrap();
    assert_eq!(r.status, 200, "{}", r.text());
    let doubts = b.wait_for(
        "unclassified rows with their two classes",
        "return [...document.querySelectorAll('#detections tbody tr')]\
         .map(tr => tr.children[1].textContent)",
        |v| {
            let rows = v.as_array().unwrap();
            !rows.is_empty()
                && rows.iter().all(|s| {
                    let s = s.as_str().unwrap();
                    s.starts_with("unclassified (") && s.contains(" / ") && s.ends_with(')')
                })
        },
    );
    eprintln!("unclassified rows: {doubts}");
    let names: Vec<&str> = truth.iter().map(String::as_str).collect();
    for row in doubts.as_array().unwrap() {
        let row = row.as_str().unwrap();
        assert!(names.iter().any(|n| row.contains(n)), "{row}");
    }

    // A screenshot for a person to look at.
    let shot = b.call("GET", "/screenshot", &serde_json::json!({}));
    let png = base64_decode(shot.as_str().unwrap());
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let info = png::Decoder::new(std::io::Cursor::new(&png))
        .read_info()
        .unwrap()
        .info()
        .clone();
    assert!(
        info.width >= 800,
        "screenshot {}x{}",
        info.width,
        info.height
    );
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ui_browser.png");
    std::fs::write(&out, &png).unwrap();
    eprintln!("screenshot: {}", out.display());

    drop(b);
    daemon.stop();
    daemon.join().unwrap();
}
