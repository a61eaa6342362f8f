//! `xtiond bench soak` prints the one JSON object the issue specifies, with numbers that
//! hang together (a few seconds here; the 10-minute run is a benchmark, see README).
use crate::common;
use common::OutputWithin;

#[test]
fn soak_prints_its_json_object() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([
            "bench",
            "soak",
            concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/table.xrec"),
            "--model",
            concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/demo.model.json"),
            "--minutes",
            "0.05",
            "--warmup-s",
            "1",
            "--json",
        ])
        .env("XTIOND_LOG", "warn")
        .output_within(120)
        .unwrap();
    let text = common::ok_text(&out, "xtiond bench soak");
    let v: serde_json::Value =
        serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    for k in [
        "minutes",
        "frames",
        "dropped",
        "rss_start_kb",
        "rss_end_kb",
        "rss_max_kb",
        "cpu_percent",
        "latency_p50_ms",
        "latency_p99_ms",
    ] {
        assert!(v.get(k).is_some_and(|x| x.is_number()), "{k} in {v}");
    }
    let n = |k: &str| v[k].as_f64().unwrap();
    assert!((n("minutes") - 0.05).abs() < 0.02, "{v}");
    // 3 s at 30 fps: frames processed or dropped, nothing lost without being counted.
    assert!(n("frames") + n("dropped") >= 60.0, "{v}");
    assert!(
        n("rss_start_kb") > 1000.0 && n("rss_max_kb") >= n("rss_end_kb"),
        "{v}"
    );
    assert!(n("rss_max_kb") >= n("rss_start_kb"), "{v}");
    assert!(n("cpu_percent") > 0.0 && n("cpu_percent") < 200.0, "{v}");
    assert!(
        n("latency_p50_ms") > 0.0 && n("latency_p99_ms") >= n("latency_p50_ms"),
        "{v}"
    );
    // the resident set's parts: private and shared memory, each non-zero, at start and end,
    // and the per-minute series starts with the start value
    for k in ["rss_anon_kb", "rss_shmem_kb"] {
        let pair = v[k].as_array().unwrap_or_else(|| panic!("{k} in {v}"));
        assert_eq!(pair.len(), 2, "{k}: {v}");
        assert!(
            pair.iter().all(|x| x.as_f64().is_some_and(|x| x > 0.0)),
            "{k}: {v}"
        );
    }
    let series = v["rss_per_minute_kb"]
        .as_array()
        .expect("rss_per_minute_kb");
    assert_eq!(
        series.first().and_then(|x| x.as_f64()),
        Some(n("rss_start_kb")),
        "{v}"
    );
    let split = &v["cpu_ms_per_frame"];
    for k in ["decode", "segment", "classify"] {
        assert!(split[k].as_f64().is_some_and(|x| x > 0.0), "{k}: {v}");
    }
    assert!(
        v["cpu_threads_percent"]["pipeline"].as_f64().unwrap() > 0.0,
        "{v}"
    );
    assert!(
        v["cpu_threads_percent"]["grab"].as_f64().unwrap() > 0.0,
        "{v}"
    );
}
