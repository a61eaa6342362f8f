//! `xtiond bench segment --worst N` on labelled frames: the N worst frames, worst first, each
//! with the failures its quality counts (needs `../shared/datasets/mosd`).
use crate::common;
use common::OutputWithin;

#[test]
fn worst_frames_are_listed_worst_first_with_their_failures() {
    let Some(dir) = xtiond::formats::datasets::dataset("mosd") else {
        return; // dataset() printed the SKIP line
    };
    let frames = common::pcd_files(&dir);
    assert!(frames.len() >= 6, "{frames:?}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([
            "bench", "segment", "--reps", "1", "--warmup", "0", "--worst", "3",
        ])
        .args(&frames)
        .arg("--json")
        .env("XTIOND_LOG", "warn")
        .output_within(300)
        .unwrap();
    let v = common::ok_json(&out, "xtiond bench");
    let worst = v["worst"].as_array().unwrap();
    assert_eq!(worst.len(), 3, "{worst:?}");
    // What counts against a frame: missed + one-part over + under objects.
    let bad = |q: &serde_json::Value| {
        let n = |k: &str| q[k].as_u64().unwrap_or_else(|| panic!("{k} in {q}"));
        n("objects") - n("matched") + n("over_seg_one_part") + n("under_seg")
    };
    let per_frame = v["per_frame"].as_array().unwrap();
    let all: Vec<u64> = per_frame.iter().map(|f| bad(&f["quality"])).collect();
    let listed: Vec<u64> = worst.iter().map(|w| bad(&w["quality"])).collect();
    assert!(listed.windows(2).all(|w| w[0] >= w[1]), "{listed:?}");
    let mut sorted = all.clone();
    sorted.sort_unstable_by(|a, b| b.cmp(a));
    assert_eq!(listed, sorted[..3], "the three worst of {all:?}");
    for w in worst {
        let (q, f) = (&w["quality"], &w["failures"]);
        let missed = q["objects"].as_u64().unwrap() - q["matched"].as_u64().unwrap();
        assert_eq!(f["missed"].as_array().unwrap().len() as u64, missed, "{w}");
        assert_eq!(
            f["under"].as_array().unwrap().len() as u64,
            q["under_seg"].as_u64().unwrap(),
            "{w}"
        );
        assert_eq!(
            f["over"].as_array().unwrap().len() as u64,
            q["over_seg"].as_u64().unwrap(),
            "{w}"
        );
    }
}
