//! The committed synthetic fixture (fixtures/table.xrec + table.truth.json + table.labels):
//! it equals a fresh render from its seed, its ground truth matches what the depth image shows,
//! and the fake device plays it.
use std::path::PathBuf;
use xtiond::camera;
use xtiond::config::{CameraConfig, Config};
use xtiond::formats::recording::RecordingReader;
use xtiond::synth::{self, SynthConfig, Truth};
use xtiond_client::frame::RawFrame;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

const REGEN: &str = "regenerate with `cargo run -- gen-fixture` and commit fixtures/";

#[test]
fn committed_fixture_equals_a_fresh_render() {
    let cfg = SynthConfig::default();
    let fresh = synth::render(&cfg).unwrap();
    let dir = fixtures();
    let mut r = RecordingReader::open(dir.join("table.xrec")).unwrap();
    assert_eq!(r.header(), &synth::header(&cfg), "header differs: {REGEN}");
    let mut f = RawFrame::boxed_zeroed();
    for k in 0..cfg.frames {
        let info = r.read_frame_into(&mut f).unwrap().expect("frame");
        assert_eq!(info.index, k as u64);
        assert!(
            f.depth() == &fresh.depth[k][..],
            "frame {k} depth differs: {REGEN}"
        );
        assert!(
            f.color() == &fresh.color[k][..],
            "frame {k} colour differs: {REGEN}"
        );
    }
    assert!(r.read_frame_into(&mut f).unwrap().is_none());
    let truth = synth::read_truth(&dir.join("table.truth.json")).unwrap();
    assert_eq!(truth, fresh.truth, "truth differs: {REGEN}");
    let labels = xtiond::formats::import::read_labels(&dir.join("table.labels")).unwrap();
    assert_eq!(labels.frames.len(), cfg.frames);
    assert!(labels.frames[0].1 == fresh.labels, "labels differ: {REGEN}");
    // Frames have independent noise.
    let differ = fresh.depth[0]
        .iter()
        .zip(&fresh.depth[1])
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differ > 50_000,
        "only {differ} pixels differ between frames 0 and 1"
    );
    // Small enough to commit (the bit-packed codec 3 takes ~700 kB a frame, deflate took ~430
    // kB but cost ~10x the CPU to decode: docs/recording-format.md, "Sizes").
    let size: u64 = ["table.xrec", "table.truth.json", "table.labels"]
        .iter()
        .map(|n| std::fs::metadata(dir.join(n)).unwrap().len())
        .sum();
    assert!(size <= 4_000_000, "fixtures take {size} bytes");
}

fn backproject(t: &Truth, u: usize, v: usize, d: u16) -> [f64; 3] {
    let k = t.intrinsics;
    let z = d as f64 / 1000.0;
    [
        (u as f64 - k.cx as f64) / k.fx as f64 * z,
        (v as f64 - k.cy as f64) / k.fy as f64 * z,
        z,
    ]
}

#[test]
fn ground_truth_matches_the_depth_image() {
    let dir = fixtures();
    let t = synth::read_truth(&dir.join("table.truth.json")).unwrap();
    let labels = xtiond::formats::import::read_labels(&dir.join("table.labels")).unwrap();
    let labels = &labels.frames[0].1;
    let mut r = RecordingReader::open(dir.join("table.xrec")).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    r.read_frame_into(&mut f).unwrap().unwrap();
    let w = t.width as usize;
    let crop = Config::default().segment;
    assert!(t.objects.len() >= 4, "a few objects");
    let height_above_table = |p: [f64; 3]| {
        t.table_normal[0] * p[0] + t.table_normal[1] * p[1] + t.table_normal[2] * p[2] + t.table_d
    };
    for o in &t.objects {
        // Inside the default crop box.
        for a in 0..3 {
            assert!(
                o.bbox_min[a] >= crop.crop_min[a] as f64
                    && o.bbox_max[a] <= crop.crop_max[a] as f64,
                "{} outside the crop box on axis {a}",
                o.name
            );
        }
        assert!(o.pixels > 500, "{}: {} pixels", o.name, o.pixels);
        // The visible surface's centroid is inside the box, nearer the camera than the volume's.
        for a in 0..3 {
            assert!(
                o.visible_centroid[a] >= o.bbox_min[a] && o.visible_centroid[a] <= o.bbox_max[a]
            );
        }
        assert!(o.visible_centroid[2] < o.centroid[2], "{}", o.name);
        // The projected centroid falls inside the object's pixels' box.
        let k = t.intrinsics;
        let u = k.fx as f64 * o.centroid[0] / o.centroid[2] + k.cx as f64;
        let v = k.fy as f64 * o.centroid[1] / o.centroid[2] + k.cy as f64;
        let [u0, v0, u1, v1] = o.pixel_bbox;
        assert!(
            u >= u0 as f64 && u <= u1 as f64 && v >= v0 as f64 && v <= v1 as f64,
            "{}: centroid projects to ({u:.0}, {v:.0}) outside {:?}",
            o.name,
            o.pixel_bbox
        );
        // Around the projected centroid the depth image shows the object, standing above the
        // table (the nut's hole shows the table: skip the window test for rings).
        if !matches!(o.shape, synth::Shape::Ring { .. }) {
            let mut pts = Vec::new();
            for dv in -3i64..=3 {
                for du in -3i64..=3 {
                    let (uu, vv) = (
                        (u.round() as i64 + du) as usize,
                        (v.round() as i64 + dv) as usize,
                    );
                    let d = f.depth()[vv * w + uu];
                    if d > 0 {
                        pts.push(backproject(&t, uu, vv, d));
                    }
                }
            }
            assert!(
                pts.len() > 20,
                "{}: {} valid pixels at its centroid",
                o.name,
                pts.len()
            );
            pts.sort_by(|a, b| a[2].total_cmp(&b[2]));
            let m = pts[pts.len() / 2];
            for a in 0..3 {
                assert!(
                    m[a] >= o.bbox_min[a] - 0.01 && m[a] <= o.bbox_max[a] + 0.01,
                    "{}: point {m:?} at the centroid is outside its box",
                    o.name
                );
            }
            assert!(
                height_above_table(m) > 0.01,
                "{}: not above the table",
                o.name
            );
        }
        // Every measured pixel labelled as the object is inside its box, on or above the table.
        let mut n = 0;
        for (i, &l) in labels.iter().enumerate() {
            let d = f.depth()[i];
            if l != o.label || d == 0 {
                continue;
            }
            let p = backproject(&t, i % w, i / w, d);
            for a in 0..3 {
                assert!(
                    p[a] >= o.bbox_min[a] - 0.015 && p[a] <= o.bbox_max[a] + 0.015,
                    "{}: pixel {i} at {p:?} outside its box",
                    o.name
                );
            }
            assert!(height_above_table(p) > -0.01);
            n += 1;
        }
        assert!(
            n as f64 > 0.8 * o.pixels as f64,
            "{}: {n} of {} pixels measured",
            o.name,
            o.pixels
        );
    }
    // Table pixels lie on the table plane within the noise.
    let mut off = Vec::new();
    for (i, &l) in labels.iter().enumerate().step_by(7) {
        let d = f.depth()[i];
        if l == 1 && d > 0 {
            off.push(height_above_table(backproject(&t, i % w, i / w, d)).abs());
        }
    }
    off.sort_by(f64::total_cmp);
    assert!(off.len() > 10_000);
    assert!(
        off[off.len() / 2] < 0.003,
        "median table offset {}",
        off[off.len() / 2]
    );
    // Holes exist (shadows, edges, dropouts) but are a minority.
    let zeros = f.depth().iter().filter(|&&d| d == 0).count();
    assert!(zeros > 2_000 && zeros < 307_200 / 5, "{zeros} holes");
}

#[test]
fn fake_camera_plays_and_loops_the_fixture() {
    let p = fixtures().join("table.xrec");
    let cfg = CameraConfig {
        realtime: false,
        looping: true,
        ..Default::default()
    };
    let mut cam = camera::open(p.to_str().unwrap(), &cfg).unwrap();
    assert_eq!(
        (cam.info().depth_width, cam.info().depth_height),
        (640, 480)
    );
    let mut f = RawFrame::boxed_zeroed();
    let mut last = None;
    for _ in 0..7 {
        cam.grab(&mut f, std::time::Duration::from_secs(1)).unwrap();
        let now = (f.header.index, f.header.device_timestamp_us);
        if let Some(prev) = last {
            assert!(now > prev);
        }
        last = Some(now);
    }
    assert_eq!(last.unwrap().0, 6);
}

#[test]
fn default_segmentation_finds_the_fixture_objects() {
    // The fixture is what the demo and the daemon tests run on: the default pipeline must see
    // each ground-truth object as one cluster near its visible centroid.
    let dir = fixtures();
    let t = synth::read_truth(&dir.join("table.truth.json")).unwrap();
    let mut r = RecordingReader::open(dir.join("table.xrec")).unwrap();
    let mut seg = xtiond::pipeline::Segmenter::new(&Config::default().segment).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    for _ in 0..2 {
        r.read_frame_into(&mut f).unwrap().unwrap();
        let s = seg.segment_frame(&f).unwrap();
        let found: Vec<String> = s
            .clusters
            .iter()
            .map(|c| format!("{:?} ({} px)", c.centroid, c.pixels))
            .collect();
        eprintln!("clusters: {found:?}");
        assert_eq!(s.clusters.len(), t.objects.len(), "clusters: {found:?}");
        for o in &t.objects {
            let best = s
                .clusters
                .iter()
                .map(|c| {
                    (0..3)
                        .map(|a| (c.centroid[a] as f64 - o.visible_centroid[a]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                best < 0.03,
                "{}: nearest cluster {best:.3} m away; {found:?}",
                o.name
            );
        }
    }
}
