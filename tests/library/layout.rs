//! The message layouts documented in docs/ipc.md, checked field by field.

use std::mem::{align_of, offset_of, size_of};
use xtiond_client::frame::{FrameHeader, RawFrame};
use xtiond_client::transport::control::{Request, Response};
use xtiond_client::transport::detections::{Detections, Object};
use xtiond_client::transport::labels::LabelTable;
use xtiond_client::transport::status::Status;

/// The offsets of a struct's fields, in the order named.
macro_rules! offsets {
    ($t:ty: $($f:ident),* $(,)?) => {
        [$(offset_of!($t, $f)),*]
    };
}

#[test]
fn detections_layout_matches_the_docs() {
    assert_eq!((size_of::<Object>(), align_of::<Object>()), (80, 4));
    let o = offsets!(Object: track_id, label_id, probability, p_unknown, passes, position, yaw,
        extents, box_min, box_max, points, pixels);
    assert_eq!(o, [0, 4, 8, 12, 16, 20, 32, 36, 48, 60, 72, 76]);
    assert_eq!(
        (size_of::<Detections>(), align_of::<Detections>()),
        (5256, 8)
    );
    let d = offsets!(Detections: layout, frame, frame_index, sequence, device_timestamp_us,
        grab_time_ns, publish_time_ns, latency_us, num_objects, truncated, labels_version,
        plane, output_from_camera, no_plane, objects);
    assert_eq!(
        d,
        [0, 4, 8, 16, 24, 32, 40, 48, 52, 56, 60, 64, 80, 128, 136]
    );
}

#[test]
fn status_labels_control_layouts_match_the_docs() {
    assert_eq!(size_of::<LabelTable>(), 3080);
    assert_eq!(offset_of!(LabelTable, names), 8);
    assert_eq!((size_of::<Status>(), align_of::<Status>()), (456, 8));
    let s = offsets!(Status: uptime_ms, fps_in, copies_per_frame, no_plane, config_version,
        device, last_error, frames_corrupt, frames_produced, reconnect_delay_ms, model_sha256,
        pose_model_sha256, pipeline_stuck);
    assert_eq!(
        s,
        [8, 72, 88, 92, 96, 104, 200, 360, 368, 376, 384, 416, 448]
    );
    assert_eq!(size_of::<Request>(), 2052);
    assert_eq!(
        (
            size_of::<Response>(),
            offset_of!(Response, version),
            offset_of!(Response, text)
        ),
        (8208, 8, 16)
    );
}

#[test]
fn raw_frame_layout_matches_the_docs() {
    assert_eq!(size_of::<FrameHeader>(), 80);
    assert_eq!(offset_of!(FrameHeader, grab_mono_ns), 32);
    assert_eq!(offset_of!(FrameHeader, intrinsics), 56);
    assert_eq!(offset_of!(FrameHeader, copies), 76);
    assert_eq!(
        (size_of::<RawFrame>(), align_of::<RawFrame>()),
        (1_536_080, 8)
    );
    assert_eq!(offset_of!(RawFrame, depth), 80);
    assert_eq!(offset_of!(RawFrame, color), 614_480);
}

/// How the docs may name each message type, and its real size. A line naming the first
/// layout's type (`xtiond::Detections`, a historical size) is left alone.
fn documented_types() -> Vec<(&'static [&'static str], usize)> {
    vec![
        (
            &[
                "xtiond::Detections.v2",
                "xtiond_detections_t",
                "detections message",
                "Detections",
            ],
            size_of::<Detections>(),
        ),
        (&["xtiond_object_t", "Object"], size_of::<Object>()),
        (
            &["xtiond::Status", "xtiond_status_t", "`Status`"],
            size_of::<Status>(),
        ),
        (
            &["xtiond::LabelTable", "xtiond_label_table_t", "LabelTable"],
            size_of::<LabelTable>(),
        ),
        (
            &["ControlRequest", "xtiond_control_request_t"],
            size_of::<Request>(),
        ),
        (
            &["ControlResponse", "xtiond_control_response_t"],
            size_of::<Response>(),
        ),
        (
            &["RawFrame", "xtiond_raw_frame_t", "frame pair"],
            size_of::<RawFrame>(),
        ),
    ]
}

/// The sizes a line quotes: numbers with a unit (`80 bytes`, `5.3 KB`, `1.5 MB`), numbers
/// grouped in thousands (`5 256`, `1 536 080`, `8,208`), `size N`, and the cell of a table's
/// size column (`size_col`). Each as (the text, the smallest and largest byte count it
/// stands for: a rounded figure stands for a range, in units of 1000 or 1024).
fn quoted_sizes(line: &str, size_col: Option<usize>) -> Vec<(String, f64, f64)> {
    let mut out = Vec::new();
    let b = line.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if !b[i].is_ascii_digit()
            || (i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'.' || b[i - 1] == b'_'))
        {
            i += 1;
            continue;
        }
        // Digits, with thousands groups separated by a space, a narrow space or a comma.
        let start = i;
        let mut digits = String::new();
        let mut grouped = false;
        loop {
            while i < b.len() && b[i].is_ascii_digit() {
                digits.push(b[i] as char);
                i += 1;
            }
            let sep = [" ", "\u{202f}", "\u{a0}", ","]
                .into_iter()
                .find(|s| line[i..].starts_with(s));
            // A group: exactly three digits after the separator.
            let group = |s: &str| {
                let g = &b[i + s.len()..];
                g.len() >= 3
                    && g[..3].iter().all(u8::is_ascii_digit)
                    && !g.get(3).is_some_and(u8::is_ascii_digit)
            };
            match sep {
                Some(s) if group(s) => {
                    i += s.len();
                    grouped = true;
                }
                _ => break,
            }
        }
        let mut frac = String::new();
        if !grouped && line[i..].starts_with('.') && b.get(i + 1).is_some_and(u8::is_ascii_digit) {
            i += 1;
            while i < b.len() && b[i].is_ascii_digit() {
                frac.push(b[i] as char);
                i += 1;
            }
        }
        let text = line[start..i].to_string();
        let value: f64 = format!("{digits}.{frac}0").parse().unwrap();
        let rest = line[i..].trim_start();
        let unit = ["KB", "kB", "MB", "bytes", "B "]
            .into_iter()
            .find(|u| rest.starts_with(u) || (*u == "B " && rest == "B"));
        let half = 0.5 * 10f64.powi(-(frac.len() as i32));
        let before = line[..start].trim_end();
        match unit {
            Some("KB" | "kB") => out.push((
                format!("{text} KB"),
                (value - half) * 1000.0,
                (value + half) * 1024.0,
            )),
            Some("MB") => out.push((
                format!("{text} MB"),
                (value - half) * 1e6,
                (value + half) * 1_048_576.0,
            )),
            Some(_) => out.push((format!("{text} bytes"), value, value)),
            None if grouped || before.ends_with("size") => out.push((text, value, value)),
            None => {
                // A table's size column.
                let cell = line[..start].matches('|').count();
                let whole_cell = before.ends_with('|') && rest.starts_with('|');
                if size_col == Some(cell) && whole_cell {
                    out.push((text, value, value));
                }
            }
        }
    }
    out
}

/// Every size the README, the docs, the headers, the examples and the client's sources
/// quote for a message type is its real size: a rounded figure ("5.3 KB", "1.5 MB")
/// rounds it, an exact one equals it. (The C header's own static asserts and
/// tests/e2e/c_header.rs cover its declarations; this covers the prose.)
#[test]
fn every_size_the_docs_quote_is_the_real_one() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    for (dir, exts) in [
        ("docs", &["md"][..]),
        ("client/c/include", &["h"]),
        ("client/c/src", &["rs"]),
        ("client/src", &["rs"]),
        ("client/src/client", &["rs"]),
        ("client/src/transport", &["rs"]),
        ("examples/c", &["c", "h"]),
        ("examples/cpp", &["cpp"]),
        ("examples/python", &["py"]),
        ("examples/rust/hello-controller/src", &["rs"]),
    ] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| exts.iter().any(|e| x == *e)) {
                files.push(p);
            }
        }
    }
    let types = documented_types();
    let (mut checked, mut wrong) = (Vec::new(), Vec::new());
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let mut size_col = None;
        for (n, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.starts_with('|') {
                if size_col.is_none() && !t.contains("---") {
                    // A table's header row: which column holds sizes.
                    size_col = t
                        .split('|')
                        .position(|c| {
                            let c = c.trim();
                            c == "size" || c == "payload size"
                        })
                        .filter(|&k| k > 0);
                }
            } else {
                size_col = None;
            }
            // The layouts before the current ones, quoted with their own sizes.
            if line.contains("`xtiond::Detections`") || line.contains("`xtiond::Status`") {
                continue;
            }
            let named: Vec<usize> = types
                .iter()
                .filter(|(names, _)| names.iter().any(|n| line.contains(n)))
                .map(|(_, size)| *size)
                .collect();
            if named.is_empty() {
                continue;
            }
            for (quote, lo, hi) in quoted_sizes(line, size_col) {
                let place = format!(
                    "{}:{}: `{quote}`",
                    f.strip_prefix(root).unwrap().display(),
                    n + 1
                );
                if named.iter().any(|&s| (s as f64) >= lo && (s as f64) <= hi) {
                    checked.push(place);
                } else {
                    wrong.push(format!("{place} is none of {named:?} ({})", line.trim()));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "sizes quoted wrong:\n{}",
        wrong.join("\n")
    );
    eprintln!(
        "{} quoted sizes checked:\n{}",
        checked.len(),
        checked.join("\n")
    );
    assert!(checked.len() >= 20, "{checked:#?}");
}

#[test]
fn quoted_sizes_are_read_as_written() {
    let q = |l: &str, col| -> Vec<String> {
        quoted_sizes(l, col)
            .into_iter()
            .map(|(t, _, _)| t)
            .collect()
    };
    assert_eq!(q("| `xtiond::Status` | 384 | 5 Hz |", Some(2)), ["384"]);
    assert_eq!(
        q("| `xtiond::Status` | 384 | 5 Hz |", None),
        Vec::<String>::new()
    );
    assert_eq!(q("(size 5 256, alignment 8)", None), ["5 256"]);
    assert_eq!(
        q("a 4.9 KB struct, 1.5 MB, 80 bytes each", None),
        ["4.9 KB", "1.5 MB", "80 bytes"]
    );
    assert_eq!(
        q("2 052 → 8 208 and 1,536,080", None),
        ["2 052", "8 208", "1,536,080"]
    );
    assert_eq!(q("u8[2048] at offset 16, v2", None), Vec::<String>::new());
    let (_, lo, hi) = quoted_sizes("5.3 KB", None).remove(0);
    assert!(lo <= 5256.0 && 5256.0 <= hi && !(lo <= 4936.0 && 4936.0 <= hi));
    let (_, lo, hi) = quoted_sizes("4.9 KB", None).remove(0);
    assert!(!(lo <= 5256.0 && 5256.0 <= hi));
}

/// The rows of the first table after the heading that starts with `heading` in docs/ipc.md,
/// cells without their backticks.
fn doc_table(heading: &str) -> Vec<Vec<String>> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/ipc.md")).unwrap();
    let at = text
        .find(&format!("\n{heading}"))
        .unwrap_or_else(|| panic!("no `{heading}` in docs/ipc.md"));
    text[at + 1..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .map(|l| {
            l.trim_matches('|')
                .split(" | ")
                .map(|c| c.trim().trim_matches('`').to_string())
                .collect()
        })
        .collect()
}

/// `xtiond watch --json` (and `/api/detections`): its keys are the message's field names, and
/// docs/ipc.md's table lists every key with its field, and every field of the message's
/// tables has its key.
#[test]
fn watch_json_keys_are_the_message_fields_and_documented() {
    use xtiond_client::client::detections_json;
    let mut d = Detections {
        num_objects: 1,
        ..Default::default()
    };
    d.objects[0].label_id = 0;
    let j = detections_json(&d, |_| "nut".into());
    let mut keys: Vec<String> = j.as_object().unwrap().keys().cloned().collect();
    keys.extend(j["objects"][0].as_object().unwrap().keys().cloned());
    keys.sort();
    let table = doc_table("## `xtiond watch --json`");
    let mut documented: Vec<String> = table.iter().map(|r| r[0].clone()).collect();
    documented.sort();
    assert_eq!(keys, documented, "JSON keys (left), documented (right)");
    // Each key is its field's name (the label's name has no field).
    for r in &table {
        let field = r[1].trim_start_matches("Object::");
        assert!(field == r[0] || (r[0] == "label" && field == "—"), "{r:?}");
    }
    // And every field of the message has its key (the padding none).
    let fields = |heading: &str| -> Vec<String> {
        doc_table(heading)
            .into_iter()
            .map(|r| r[2].clone())
            .filter(|f| f != "padding")
            .collect()
    };
    for f in fields("## `xtiond::Detections.v2`")
        .into_iter()
        .chain(fields("### `Object`"))
    {
        assert!(
            table.iter().any(|r| r[0] == f),
            "the field `{f}` has no key in `watch --json`"
        );
    }
    assert_eq!(j["frame"], "camera");
    assert_eq!(j["no_plane"], false);
}
