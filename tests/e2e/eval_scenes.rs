//! `xtiond eval --scenes`: a recording through the daemon's own stages, every frame held still
//! for K passes, counted as JSON (the committed fixture: no shared data needed).

use crate::common;
use crate::common::fixture;
use std::process::Command;

fn xtiond(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(args)
        .env("XTIOND_LOG", "error")
        .output()
        .unwrap()
}

#[test]
fn eval_scenes_counts_every_track_of_the_fixture_after_each_pass() {
    let model = fixture("default.model.json");
    let rec = fixture("table.xrec");
    let truth = fixture("table.truth.json");
    let (model, rec, truth) = (
        model.to_str().unwrap(),
        rec.to_str().unwrap(),
        truth.to_str().unwrap(),
    );
    let scenes = ["eval", "--model", model, "--scenes", rec];
    let out = xtiond(&[&scenes[..], &["--truth", truth, "--repeat", "5", "--json"]].concat());
    let v = common::ok_json(&out, "xtiond eval");
    assert_eq!(v["frames"], 5, "{v}");
    let tracks = v["tracks"].as_u64().unwrap();
    assert!(tracks >= 20, "{v}");
    for p in ["1", "2", "3", "5"] {
        let n = |k: &str| v[k][p].as_u64().unwrap();
        // Every track is counted once per report point, as exactly one of the outcomes.
        assert_eq!(
            n("labelled_after") + n("unknown_after") + n("unclassified_after"),
            tracks,
            "{v}"
        );
        assert!(n("wrong_after") <= n("labelled_after"), "{v}");
        // None of the fixture's objects (boxes, cans, a cup, a nut) is an atwork object.
        assert_eq!(n("labelled_after"), 0, "{v}");
    }
    assert!(v["unknown_after"]["5"].as_u64().unwrap() > 0, "{v}");
    // A repeat of 0 is refused, naming the option.
    let bad = xtiond(&[&scenes[..], &["--repeat", "0"]].concat());
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--repeat"));
}
