//! Slow changes cost the daemon's schedule nothing, and a change its caller was told failed
//! never takes effect. Four concurrent `set classify.model=` of a 36 MB model file that loads
//! for seconds before it is refused, then behind them `xtiond set classify.threshold=0.55`
//! (which waits 15 s) and a change whose caller gives up after 2 s: the watchdog pings
//! (WatchdogSec 2 s) and the STATUS lines keep coming on time throughout, every set is
//! answered before its caller's timeout, and each change is in force exactly when its caller
//! was told it was applied.

use crate::common;
use crate::common::Answered;
use crate::daemon_process::{write_config, FIXTURES};

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use xtiond::classify::{Model, ModelKind};
use xtiond_client::client::Client;

/// A model file of about 36 MB that parses, carries a correct checksum, and is refused at
/// the end of its load (k = 0): slow to refuse, whatever the machine.
fn slow_model(dir: &Path) -> std::path::PathBuf {
    let mut m = Model::load(&Path::new(FIXTURES).join("cph.model.json")).unwrap();
    let ModelKind::Cph(k) = &mut m.kind else {
        panic!("not CPH")
    };
    let (views, class, angle) = (k.views.clone(), k.view_class.clone(), k.view_angle.clone());
    for _ in 0..23 {
        k.views.extend_from_slice(&views);
        k.view_class.extend_from_slice(&class);
        k.view_angle.extend_from_slice(&angle);
    }
    k.k = 0;
    let path = dir.join("slow.model.json");
    m.save(&path).unwrap();
    path
}

/// What the test's systemd socket received, with when.
type Notes = Arc<Mutex<Vec<(Instant, String)>>>;

fn listen(
    sock: UnixDatagram,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> (Notes, std::thread::JoinHandle<()>) {
    let notes: Notes = Arc::default();
    let n = notes.clone();
    let t = std::thread::spawn(move || {
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let mut buf = [0u8; 4096];
        while !stop.load(std::sync::atomic::Ordering::SeqCst) {
            if let Ok(len) = sock.recv(&mut buf) {
                let msg = String::from_utf8_lossy(&buf[..len]).into_owned();
                n.lock().unwrap().push((Instant::now(), msg));
            }
        }
    });
    (notes, t)
}

/// The longest time between two notifications containing `what` within `[from, to]`
/// (counting from `from` to the first and from the last to `to`).
fn longest_gap(notes: &[(Instant, String)], what: &str, from: Instant, to: Instant) -> Duration {
    let mut last = from;
    let mut worst = Duration::ZERO;
    for (t, m) in notes
        .iter()
        .filter(|(t, m)| m.contains(what) && *t >= from && *t <= to)
    {
        worst = worst.max(t.duration_since(last));
        last = *t;
        let _ = m;
    }
    worst.max(to.duration_since(last))
}

#[test]
fn slow_changes_keep_the_watchdog_on_time_and_a_change_given_up_on_never_applies() {
    let (ipc, dir) = common::isolated_ipc("slow-set");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let slow = slow_model(dir.path());
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (notes, listener) = listen(sock, stop.clone());
    let mut daemon = crate::daemon_process::spawn_notifying(&cfg, &sock_path, "2000000");
    let client = common::streaming(&ipc, 30);
    let flood_start = Instant::now();
    let value = format!("classify.model=\"{}\"", slow.display());
    let (sending, sent) = std::sync::mpsc::channel();
    let setters: Vec<_> = (0..4)
        .map(|_| {
            let (ipc, value, sending) = (ipc.clone(), value.clone(), sending.clone());
            std::thread::spawn(move || {
                let c = Client::builder(&ipc).connect().unwrap();
                let t = Instant::now();
                sending.send(()).unwrap();
                let r = c.set(&[value], Duration::from_secs(20));
                (t.elapsed(), r.try_answered())
            })
        })
        .collect();
    // Behind them (all four sent): `xtiond set` (it waits 15 s), and a caller that gives up
    // after 2 s.
    for _ in 0..4 {
        sent.recv().unwrap();
    }
    std::thread::sleep(Duration::from_millis(200));
    let cli = {
        let cfg = cfg.clone();
        std::thread::spawn(move || {
            let out = Command::new(env!("CARGO_BIN_EXE_xtiond"))
                .args([
                    "set",
                    "--config",
                    cfg.to_str().unwrap(),
                    "classify.threshold=0.55",
                ])
                .output()
                .unwrap();
            (
                out.status.success(),
                String::from_utf8_lossy(&out.stderr).into_owned(),
            )
        })
    };
    std::thread::sleep(Duration::from_millis(100));
    let quick = client
        .set(&["track.expire_frames=16".into()], Duration::from_secs(2))
        .try_answered();
    let answers: Vec<_> = setters.into_iter().map(|t| t.join().unwrap()).collect();
    let (cli_ok, cli_err) = cli.join().unwrap();
    let flood_end = Instant::now();
    eprintln!(
        "flood of {:?}: {answers:?}; xtiond set: {cli_ok} {cli_err}; the 2 s caller: {quick:?}",
        flood_end - flood_start
    );
    for (took, r) in &answers {
        let (ok, reason) = r.as_ref().expect("every slow set is answered in time");
        assert!(!ok, "the slow model was accepted");
        // Refused after its load, or for the one before it still loading, or for its own
        // load's deadline, or its change's: each said.
        assert!(
            [
                "k = 0",
                "not applied",
                "still loading",
                "did not load within"
            ]
            .iter()
            .any(|s| reason.contains(s)),
            "{reason}"
        );
        assert!(*took < Duration::from_secs(15), "{took:?}");
    }
    // The watchdog (pings every second for WatchdogSec = 2 s) and STATUS (every second)
    // kept their schedule while the changes were checked.
    std::thread::sleep(Duration::from_millis(300));
    let seen = notes.lock().unwrap().clone();
    let ping_gap = longest_gap(&seen, "WATCHDOG=1", flood_start, flood_end);
    let status_gap = longest_gap(&seen, "STATUS=", flood_start, flood_end);
    eprintln!("longest gaps: watchdog {ping_gap:?}, status {status_gap:?}");
    assert!(
        ping_gap < Duration::from_millis(1900),
        "no watchdog ping for {ping_gap:?} (systemd kills after 2 s)"
    );
    assert!(
        status_gap < Duration::from_millis(2500),
        "no STATUS for {status_gap:?}"
    );
    // Each change in force if and only if its caller was told so, now and later.
    std::thread::sleep(Duration::from_secs(2));
    let get = |k| {
        client
            .get(Some(k), Duration::from_secs(5))
            .answered()
            .1
            .trim()
            .to_string()
    };
    assert_eq!(
        get("classify.threshold") == "0.55",
        cli_ok,
        "threshold {} while `xtiond set` said: {cli_err}",
        get("classify.threshold")
    );
    assert!(!cli_err.contains("timed out"), "{cli_err}");
    assert_eq!(
        get("track.expire_frames") == "16",
        matches!(&quick, Ok((true, _))),
        "track.expire_frames {} while its caller was told {quick:?}",
        get("track.expire_frames")
    );
    // SAFETY: kill(2) on our own child (SIGTERM: it removes its shared memory as it exits).
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    let _ = daemon.wait();
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    listener.join().unwrap();
}
