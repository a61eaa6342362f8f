//! The fuzz seed corpora (`fuzz/corpus/`, written by `fuzz/make_seeds.py` from the formats'
//! documentation, independently of this crate's writers) are what they claim to be: valid
//! inputs that the parsers accept, so fuzzing starts deep inside each format. This also
//! checks `docs/recording-format.md` against the reader: a second implementation of codec 3
//! (in Python) decodes identically.
use std::path::{Path, PathBuf};
use xtiond::formats::recording::RecordingReader;
use xtiond::RawFrame;

fn corpus(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target)
}

fn read_all(p: &Path) -> (Vec<Box<RawFrame>>, Option<String>) {
    let mut r = RecordingReader::open(p).unwrap();
    let mut v = Vec::new();
    loop {
        let mut f = RawFrame::boxed_zeroed();
        match r.read_frame_into(&mut f) {
            Ok(Some(_)) => v.push(f),
            Ok(None) => return (v, None),
            Err(e) => return (v, Some(e.to_string())),
        }
    }
}

#[test]
fn recording_seeds_decode_with_every_codec_to_the_same_pixels() {
    let (pack, e) = read_all(&corpus("recording").join("pack.xrec"));
    assert_eq!((pack.len(), e), (2, None));
    for name in ["deflate_v1.xrec", "raw.xrec"] {
        let (frames, e) = read_all(&corpus("recording").join(name));
        assert_eq!(e, None, "{name}");
        assert_eq!(frames.len(), 2, "{name}");
        for (a, b) in frames.iter().zip(&pack) {
            assert!(
                a.depth() == b.depth(),
                "{name}: depth differs from pack.xrec"
            );
            assert!(
                a.color() == b.color(),
                "{name}: colour differs from pack.xrec"
            );
        }
    }
    // The generator's frame 1, pixel 0: (0*7+1) % 11 != 0 → 800 + 0 + 1.
    assert_eq!(pack[1].depth()[0], 801);
    assert_eq!(pack[0].depth()[0], 0);
    let (d, e) = read_all(&corpus("recording").join("pack_depth_only.xrec"));
    assert_eq!((d.len(), e), (2, None));
    assert!(d[0].depth() == pack[0].depth());
    let (h, e) = read_all(&corpus("recording").join("header_only.xrec"));
    assert_eq!((h.len(), e), (0, None));
    let (c, e) = read_all(&corpus("recording").join("cut_off.xrec"));
    assert_eq!(c.len(), 2);
    assert!(e.unwrap().contains("truncated"));
}

#[test]
fn pcd_seeds_parse() {
    for entry in std::fs::read_dir(corpus("pcd")).unwrap() {
        let p = entry.unwrap().path();
        let cloud = xtiond::formats::pcd::read(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cloud.len(), 12, "{}", p.display());
    }
    let c = xtiond::formats::pcd::read(corpus("pcd").join("binary_compressed.pcd")).unwrap();
    let a = xtiond::formats::pcd::read(corpus("pcd").join("ascii.pcd")).unwrap();
    assert_eq!(c.points, a.points);
    assert_eq!(c.colors, a.colors);
    assert_eq!(c.labels, a.labels);
}

#[test]
fn config_seeds_load_or_are_refused_by_name() {
    for name in [
        "defaults.toml",
        "small.toml",
        "arrays.toml",
        "set_line.toml",
    ] {
        let text = std::fs::read_to_string(corpus("config").join(name)).unwrap();
        if name == "set_line.toml" {
            // A `xtiond set` line, not a file.
            let (k, v) = text.trim().split_once('=').unwrap();
            xtiond::config::Config::default()
                .with_set(k.trim(), v.trim())
                .unwrap();
        } else {
            xtiond::config::Config::from_toml_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
    let text = std::fs::read_to_string(corpus("config").join("bad_key.toml")).unwrap();
    let e = xtiond::config::Config::from_toml_str(&text).unwrap_err();
    assert!(e.to_string().contains("framerate"), "{e}");
}

/// The request parser's and the control text's seeds parse as they say.
#[test]
fn http_and_control_seeds_parse_as_named() {
    use xtiond::ui::http;
    let bytes = |t: &str, f: &str| std::fs::read(corpus(t).join(f)).unwrap();
    let get = http::parse_request(&bytes("http", "get.txt")[..]).unwrap();
    assert_eq!(
        (get.method.as_str(), get.path.as_str()),
        ("GET", "/api/frame.png")
    );
    let post = http::parse_request(&bytes("http", "post.txt")[..]).unwrap();
    assert_eq!(post.body, b"classify.threshold=0.6");
    let http::BadRequest(status, _) =
        http::parse_request(&bytes("http", "dup_length.txt")[..]).unwrap_err();
    assert_eq!(status, 400);
    let text = |f: &str| xtiond_client::transport::get_str(&bytes("control", f));
    let c = xtiond::config::Config::default();
    assert_eq!(
        c.with_assignments(&text("set.txt"))
            .unwrap()
            .classify
            .threshold,
        0.6
    );
    assert!(c.with_assignments(&text("model.txt")).is_ok());
    let e = c.with_assignments(&text("fixed.txt")).unwrap_err();
    assert!(e.contains("camera.uri"), "{e}");
    assert_eq!(c.get(Some(text("get.txt").trim())).unwrap(), "2");
}
