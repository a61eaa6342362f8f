//! The operator page over HTTP against a daemon on the bundled recording (in this process,
//! real iceoryx2, real sockets on loopback): every endpoint, refusals, the set protection,
//! pictures only while asked for, and stalled clients that cost the pipeline nothing.

use crate::common;
use common::truth_names;

use common::http::{get, request, Response};
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use xtiond::daemon::{Daemon, Options};

fn start(tag: &str) -> (Daemon, SocketAddr, tempfile::TempDir) {
    let (daemon, addr, dir, _) = start_with_ipc(tag);
    (daemon, addr, dir)
}

/// [`start`], also giving where the daemon publishes.
fn start_with_ipc(
    tag: &str,
) -> (
    Daemon,
    SocketAddr,
    tempfile::TempDir,
    xtiond_client::IpcConfig,
) {
    let (ipc, dir) = common::isolated_ipc(tag);
    let cfg = common::page_config(ipc.clone());
    let daemon = Daemon::start(cfg, Options::default()).unwrap();
    let addr = daemon.ui_addr().expect("ui.listen set: the page is on");
    assert!(addr.ip().is_loopback());
    (daemon, addr, dir, ipc)
}

/// GET until `ok` holds, for up to 20 s.
fn get_until(addr: SocketAddr, path: &str, ok: impl Fn(&Response) -> bool) -> Response {
    common::http::get_until(addr, path, 20, ok)
}

fn post_set(addr: SocketAddr, body: &str, headers: &[(&str, &str)]) -> Response {
    request(
        addr,
        "POST",
        "/api/set",
        headers,
        body.as_bytes(),
        Duration::from_secs(10),
    )
    .unwrap()
}

#[test]
fn page_serves_detections_status_config_pictures_and_sets_parameters() {
    let (daemon, addr, _dir) = start("uipage");

    // Detections: the JSON `watch --json` prints, with the model's labels.
    let r = get_until(addr, "/api/detections", |r| {
        r.status == 200 && r.json()["objects"].as_array().is_some_and(|o| o.len() == 5)
    });
    let d = r.json();
    let keys: BTreeSet<&str> = d.as_object().unwrap().keys().map(String::as_str).collect();
    let watch_keys: BTreeSet<&str> = [
        "layout",
        "frame",
        "frame_index",
        "sequence",
        "device_timestamp_us",
        "grab_time_ns",
        "publish_time_ns",
        "latency_us",
        "num_objects",
        "truncated",
        "labels_version",
        "plane",
        "output_from_camera",
        "no_plane",
        "objects",
    ]
    .into();
    assert_eq!(keys, watch_keys);
    let labels: BTreeSet<String> = get_until(addr, "/api/detections", |r| {
        r.json()["objects"]
            .as_array()
            .unwrap()
            .iter()
            .all(|o| !o["label"].as_str().unwrap().starts_with("label#"))
    })
    .json()["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["label"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(labels, truth_names());

    // No page has asked for a picture yet: none was made.
    assert_eq!(
        daemon.ui_scenes(),
        0,
        "pictures made while no page was open"
    );

    // Status: as `status --json`.
    // (The status message is sent 5 times a second: wait for one sent after the first frame.)
    let s = get_until(addr, "/api/status", |r| {
        r.status == 200
            && r.json()["device_state"] == "streaming"
            && r.json()["frames_processed"].as_u64() > Some(0)
    })
    .json();
    assert!(s["frames_processed"].as_u64().unwrap() > 0, "{s}");
    assert!(s["fps_in"].as_f64().is_some() && s["device"].is_string());

    // The page itself: one HTML file with the parts the operator uses.
    let page = get(addr, "/").unwrap();
    assert_eq!(page.status, 200);
    assert!(page
        .header("content-type")
        .unwrap()
        .starts_with("text/html"));
    let html = page.text();
    for id in [
        "id=\"frame\"",
        "id=\"detections\"",
        "id=\"status\"",
        "id=\"params\"",
    ] {
        assert!(html.contains(id), "page lacks {id}");
    }

    // A picture: the annotated frame, made because it was asked for.
    let png = get(addr, "/api/frame.png").unwrap();
    assert_eq!(png.status, 200, "{}", png.text());
    assert_eq!(png.header("content-type"), Some("image/png"));
    assert_eq!(png.header("x-objects"), Some("5"));
    let dec = png::Decoder::new(std::io::Cursor::new(png.body.clone()));
    let info = dec.read_info().unwrap();
    assert_eq!((info.info().width, info.info().height), (640, 480));
    assert!(daemon.ui_scenes() >= 1);
    // The next picture is of a later frame.
    let f1: u64 = png.header("x-frame-index").unwrap().parse().unwrap();
    let png2 = get(addr, "/api/frame.png").unwrap();
    let f2: u64 = png2.header("x-frame-index").unwrap().parse().unwrap();
    assert!(f2 > f1, "{f2} after {f1}");

    // The configuration in force.
    let c = get(addr, "/api/config").unwrap().json();
    assert_eq!(c["config"]["segment"]["voxel_leaf"], 0.005);
    assert_eq!(c["config"]["classify"]["threshold"], 0.5);

    // Setting: refused without the page's header, or from another origin.
    let r = post_set(addr, "classify.threshold=0.6", &[]);
    assert_eq!(r.status, 403, "{}", r.text());
    let r = post_set(
        addr,
        "classify.threshold=0.6",
        &[("X-Xtiond", "1"), ("Origin", "http://evil.example")],
    );
    assert_eq!(r.status, 403, "{}", r.text());
    assert_eq!(daemon.config().classify.threshold, 0.5);
    // Applied, as `xtiond set`.
    let origin = format!("http://{addr}");
    let r = post_set(
        addr,
        "classify.threshold=0.6\nsegment.voxel_leaf=0.004",
        &[("X-Xtiond", "1"), ("Origin", &origin)],
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let j = r.json();
    assert_eq!(j["ok"], true);
    assert!(j["applied"]
        .as_str()
        .unwrap()
        .contains("classify.threshold = 0.6"));
    assert_eq!(daemon.config().classify.threshold, 0.6);
    assert_eq!(daemon.config().segment.voxel_leaf, 0.004);
    // All or nothing: one bad value refuses the lot and says why.
    let r = post_set(
        addr,
        r#"{"classify.threshold": 0.7, "segment.cluster_min_points": 100000}"#,
        &[("X-Xtiond", "1")],
    );
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(
        r.json()["error"]
            .as_str()
            .unwrap()
            .contains("cluster_min_points"),
        "{}",
        r.text()
    );
    assert_eq!(daemon.config().classify.threshold, 0.6);
    // Keys that need a restart are refused as such.
    let r = post_set(addr, "ui.listen=127.0.0.1:1", &[("X-Xtiond", "1")]);
    assert_eq!(r.status, 409);
    assert!(r.text().contains("restart"), "{}", r.text());

    // Wrong paths and methods.
    assert_eq!(get(addr, "/nope").unwrap().status, 404);
    assert_eq!(get(addr, "/api/set").unwrap().status, 405);
    let r = request(
        addr,
        "POST",
        "/api/status",
        &[],
        b"",
        Duration::from_secs(5),
    )
    .unwrap();
    assert_eq!(r.status, 405);

    daemon.stop();
    daemon.join().unwrap();
}

#[test]
fn stalled_and_vanished_clients_cost_the_pipeline_nothing() {
    use std::io::Write;
    let (daemon, addr, _dir) = start("uistall");
    get_until(addr, "/api/status", |r| r.status == 200);
    // Clients that open a connection and send half a request, more than the page serves at
    // once; and one that asks for a picture and never reads it.
    let mut stalled = Vec::new();
    for _ in 0..xtiond::ui::MAX_CONNECTIONS {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        // Beyond the per-client limit the page answers 503 and closes: the write may fail.
        let _ = s.write_all(b"GET /api/frame.png HT");
        stalled.push(s);
    }
    std::thread::sleep(Duration::from_millis(300));
    // Beyond the limit: an immediate 503, not a wait.
    let t = Instant::now();
    let r = get(addr, "/api/status").unwrap();
    assert_eq!(r.status, 503, "{}", r.text());
    assert!(t.elapsed() < Duration::from_secs(2));
    // Meanwhile the pipeline goes on at the recording's rate (30 fps).
    let before = daemon.report().frames_processed;
    std::thread::sleep(Duration::from_secs(2));
    let during = daemon.report().frames_processed - before;
    assert!(during >= 20, "only {during} frames processed in 2 s");
    // Vanished: closed without a word. The page serves again.
    drop(stalled);
    let r = get_until(addr, "/api/status", |r| r.status == 200);
    assert!(r.json()["frames_processed"].as_u64().unwrap() > before);
    let r = get(addr, "/api/frame.png").unwrap();
    assert_eq!(r.status, 200);
    daemon.stop();
    let report = daemon.join().unwrap();
    assert_eq!(report.frames_failed, 0);
}

/// The page's picture carries the detections as they were published for its frame (filled
/// once a frame), not a second filling of them: the same message, latency included.
#[test]
fn the_pages_objects_are_the_detections_published_for_that_frame() {
    let (daemon, addr, _dir, ipc) = start_with_ipc("ui-same");
    let client = xtiond_client::client::Client::builder(&ipc)
        .wait_for_daemon(Duration::from_secs(20))
        .connect()
        .unwrap();
    let page = std::thread::spawn(move || {
        let mut out = Vec::new();
        for _ in 0..3 {
            assert_eq!(get(addr, "/api/frame.png").unwrap().status, 200);
            out.push(get(addr, "/api/objects").unwrap().json());
        }
        out
    });
    // every published message, by sequence, while the page asks for its pictures
    let mut published = std::collections::HashMap::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !page.is_finished() && Instant::now() < deadline {
        if let Some(d) = client.wait(Duration::from_millis(20)).unwrap() {
            published.insert(d.sequence, (d.latency_us, d.num_objects));
        }
    }
    let pictures = page.join().unwrap();
    let mut matched = 0;
    for o in &pictures {
        let seq = o["sequence"].as_u64().unwrap();
        let Some(&(latency, n)) = published.get(&seq) else {
            continue; // published before the client connected or not read in time
        };
        assert_eq!(
            o["latency_us"].as_u64(),
            Some(latency as u64),
            "frame {seq}"
        );
        assert_eq!(o["num_objects"].as_u64(), Some(n as u64), "frame {seq}");
        matched += 1;
    }
    assert!(
        matched > 0,
        "no picture's frame among {} published",
        published.len()
    );
    // (the client and the daemon go before their iceoryx2 root does)
    drop(client);
    daemon.stop();
    daemon.join().unwrap();
}
