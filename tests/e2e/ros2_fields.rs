//! What Cyclone read from the bridge, field by field against `xtiond watch --json` (the
//! mapping of docs/ipc.md, "ROS 2", computed here again from the watched numbers): each
//! mismatch is one line of the report.

use super::ros2_bridge::{samples, stamp_ns};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

const CAMERA: &str = "camera_depth_optical_frame";

fn f32_of(v: &Value) -> f64 {
    v.as_f64().unwrap() as f32 as f64
}

fn v3(v: &Value) -> [f64; 3] {
    [f32_of(&v[0]), f32_of(&v[1]), f32_of(&v[2])]
}

fn xyz(v: &Value) -> [f64; 3] {
    [
        v["x"].as_f64().unwrap(),
        v["y"].as_f64().unwrap(),
        v["z"].as_f64().unwrap(),
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn scaled(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn near(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

/// `q` (a geometry_msgs/Quaternion) applied to `v`.
fn rotate(q: &Value, v: [f64; 3]) -> [f64; 3] {
    let (x, y, z, w) = (
        q["x"].as_f64().unwrap(),
        q["y"].as_f64().unwrap(),
        q["z"].as_f64().unwrap(),
        q["w"].as_f64().unwrap(),
    );
    let u = [x, y, z];
    // v + 2w(u×v) + 2u×(u×v)
    let c = cross(u, v);
    let cc = cross(u, c);
    [
        v[0] + 2.0 * (w * c[0] + cc[0]),
        v[1] + 2.0 * (w * c[1] + cc[1]),
        v[2] + 2.0 * (w * c[2] + cc[2]),
    ]
}

/// The object's x and z axes as docs/ipc.md defines its orientation: z away from the table,
/// x at `yaw` from the frame's x axis projected onto the table.
fn axes(f: &Value, o: &Value) -> ([f64; 3], [f64; 3]) {
    let yaw = f32_of(&o["yaw"]);
    let (e1, e2, n) = if f["frame"] == "camera" {
        let p = v3(&f["plane"]);
        let d = f32_of(&f["plane"][3]);
        let n = if norm(p) > 1e-9 {
            scaled(p, if d < 0.0 { -1.0 } else { 1.0 } / norm(p))
        } else {
            let c = v3(&o["position"]);
            if c[2].abs() > 0.4 {
                scaled(c, -1.0 / norm(c))
            } else {
                [0.0, 0.0, 1.0]
            }
        };
        let project = |a: [f64; 3]| {
            let q = [
                a[0] - n[0] * dot(a, n),
                a[1] - n[1] * dot(a, n),
                a[2] - n[2] * dot(a, n),
            ];
            scaled(q, 1.0 / norm(q))
        };
        let e1 = if n[0].abs() < 0.95 {
            project([1.0, 0.0, 0.0])
        } else {
            project([0.0, 1.0, 0.0])
        };
        (e1, cross(n, e1), n)
    } else {
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    };
    let x = [
        yaw.cos() * e1[0] + yaw.sin() * e2[0],
        yaw.cos() * e1[1] + yaw.sin() * e2[1],
        yaw.cos() * e1[2] + yaw.sin() * e2[2],
    ];
    (x, n)
}

fn frame_id(f: &Value) -> &'static str {
    match f["frame"].as_str().unwrap() {
        "camera" => CAMERA,
        "table" => "table",
        "base" => "base_link",
        other => panic!("output frame {other}"),
    }
}

/// Every difference between the frames `xtiond watch` printed and what Cyclone read
/// (`lines`): detections, markers, /tf for table frames, /tf_static (`base`), and the status
/// before and after the daemon stopped (at `stopped_ns`).
pub fn compare(
    frames: &[Value],
    lines: &[String],
    base: &[f64; 7],
    stopped_ns: u64,
    prefix: &str,
) -> Vec<String> {
    let mut bad = Vec::new();
    let dets: BTreeMap<u64, Value> = samples(lines, "detections")
        .into_iter()
        .map(|(_, m)| (stamp_ns(&m["header"]), m))
        .collect();
    // A frame's header stamp is its capture time, which watch prints.
    let matched: Vec<Option<&Value>> = frames.iter().map(|f| dets.get(&capture_ns(f))).collect();
    let Some(first) = matched.iter().position(Option::is_some) else {
        return vec![format!(
            "Cyclone read none of the {} frames watch printed",
            frames.len()
        )];
    };
    if first > 5 {
        bad.push(format!(
            "the first {first} frames watch printed never reached Cyclone"
        ));
    }
    let in_table = frames.iter().filter(|f| f["frame"] == "table").count();
    if in_table < 30 || frames.len() - in_table < 30 {
        bad.push(format!(
            "{in_table} of {} frames in the table frame: want both frames",
            frames.len()
        ));
    }
    let markers: BTreeMap<u64, Value> = samples(lines, "markers")
        .into_iter()
        .filter(|(_, m)| !m["markers"].as_array().unwrap().is_empty())
        .map(|(_, m)| (stamp_ns(&m["markers"][0]["header"]), m))
        .collect();
    let tf: BTreeMap<u64, Value> = samples(lines, "tf")
        .into_iter()
        .map(|(_, m)| (stamp_ns(&m["transforms"][0]["header"]), m))
        .collect();
    for (i, f) in frames.iter().enumerate().skip(first) {
        let seq = &f["sequence"];
        let Some(d) = matched[i] else {
            bad.push(format!("sequence {seq}: missing on DDS"));
            continue;
        };
        detections(f, d, &mut bad);
        let stamp = stamp_ns(&d["header"]);
        match markers.get(&stamp) {
            None => bad.push(format!("sequence {seq}: no MarkerArray")),
            Some(m) => {
                let prev = (i > 0).then(|| &frames[i - 1]);
                marker_array(f, prev, m, i == first, &mut bad)
            }
        }
        if f["frame"] == "table" {
            match tf.get(&stamp) {
                None => bad.push(format!("sequence {seq}: table frame without /tf")),
                Some(t) => table_tf(f, t, &mut bad),
            }
        }
    }
    let last_ids = ids(frames.last().unwrap());
    gone(lines, stopped_ns, &last_ids, prefix, &mut bad);
    tf_static(lines, base, &mut bad);
    bad
}

/// A frame's capture time (`grab_time_ns`), as watch prints it.
fn capture_ns(f: &Value) -> u64 {
    f["grab_time_ns"].as_u64().unwrap()
}

fn ids(f: &Value) -> BTreeSet<i64> {
    f["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["track_id"].as_i64().unwrap())
        .collect()
}

fn detections(f: &Value, d: &Value, bad: &mut Vec<String>) {
    let seq = &f["sequence"];
    let mut check = |ok: bool, what: String| {
        if !ok {
            bad.push(format!("sequence {seq}: {what}"));
        }
    };
    let header = &d["header"];
    check(
        header["frame_id"] == frame_id(f),
        format!("frame_id {} for {}", header["frame_id"], f["frame"]),
    );
    let objects = f["objects"].as_array().unwrap();
    let got = d["detections"].as_array().unwrap();
    if got.len() != objects.len() {
        check(
            false,
            format!(
                "{} detections, watch has {} objects",
                got.len(),
                objects.len()
            ),
        );
        return;
    }
    for (o, g) in objects.iter().zip(got) {
        let t = &o["track_id"];
        check(
            g["header"] == *header,
            format!("track {t}: its header differs from the array's"),
        );
        check(
            g["id"].as_str() == Some(t.to_string().as_str()),
            format!("track {t}: id {}", g["id"]),
        );
        let r = g["results"].as_array().unwrap();
        let named = o["label_id"].as_i64().unwrap() >= 0 && f32_of(&o["p_unknown"]) > 0.0;
        let mut want = vec![(
            o["label"].as_str().unwrap().to_string(),
            f32_of(&o["probability"]),
        )];
        if named {
            want.push(("unknown".into(), f32_of(&o["p_unknown"])));
        }
        let have: Vec<(String, f64)> = r
            .iter()
            .map(|h| {
                (
                    h["hypothesis"]["class_id"].as_str().unwrap().to_string(),
                    h["hypothesis"]["score"].as_f64().unwrap(),
                )
            })
            .collect();
        check(
            have == want,
            format!("track {t}: hypotheses {have:?}, want {want:?}"),
        );
        let (x, z) = axes(f, o);
        for h in r {
            let pose = &h["pose"]["pose"];
            check(
                xyz(&pose["position"]) == v3(&o["position"]),
                format!("track {t}: position {}", pose["position"]),
            );
            let q = &pose["orientation"];
            let qn = [
                q["x"].as_f64().unwrap(),
                q["y"].as_f64().unwrap(),
                q["z"].as_f64().unwrap(),
                q["w"].as_f64().unwrap(),
            ];
            let unit = (qn.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-6;
            check(
                unit && near(rotate(q, [1.0, 0.0, 0.0]), x, 1e-4)
                    && near(rotate(q, [0.0, 0.0, 1.0]), z, 1e-4),
                format!(
                    "track {t}: orientation {q} for yaw {} (x {x:?}, z {z:?})",
                    o["yaw"]
                ),
            );
            let cov = h["pose"]["covariance"].as_array().unwrap();
            check(
                cov.len() == 36 && cov.iter().all(|c| c.as_f64() == Some(0.0)),
                format!("track {t}: covariance"),
            );
        }
        let (lo, hi) = (v3(&o["box_min"]), v3(&o["box_max"]));
        let c = &g["bbox"]["center"];
        let centre: [f64; 3] = std::array::from_fn(|k| (lo[k] + hi[k]) / 2.0);
        let size: [f64; 3] = std::array::from_fn(|k| hi[k] - lo[k]);
        check(
            near(xyz(&c["position"]), centre, 1e-12),
            format!("track {t}: bbox centre {}", c["position"]),
        );
        check(
            c["orientation"] == serde_json::json!({"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}),
            format!("track {t}: bbox orientation"),
        );
        check(
            near(xyz(&g["bbox"]["size"]), size, 1e-12),
            format!("track {t}: bbox size {}", g["bbox"]["size"]),
        );
    }
}

/// Per object a box (its bbox) and a label; the previous frame's tracks that are gone,
/// deleted; a DELETEALL first only in the first array.
fn marker_array(f: &Value, prev: Option<&Value>, m: &Value, first: bool, bad: &mut Vec<String>) {
    let seq = &f["sequence"];
    let mut ms: Vec<&Value> = m["markers"].as_array().unwrap().iter().collect();
    if ms.first().is_some_and(|k| k["action"] == 3) {
        if !first {
            bad.push(format!("sequence {seq}: DELETEALL after the first array"));
        }
        ms.remove(0);
    }
    let mut want: Vec<(String, i64, i64, i64)> = Vec::new();
    for o in f["objects"].as_array().unwrap() {
        let id = o["track_id"].as_i64().unwrap();
        want.push(("boxes".into(), id, 0, 1));
        want.push(("labels".into(), id, 0, 9));
    }
    if let Some(p) = prev {
        for id in ids(p).difference(&ids(f)) {
            want.push(("boxes".into(), *id, 2, 0));
            want.push(("labels".into(), *id, 2, 0));
        }
    }
    let have: Vec<(String, i64, i64, i64)> = ms
        .iter()
        .map(|k| {
            (
                k["ns"].as_str().unwrap().to_string(),
                k["id"].as_i64().unwrap(),
                k["action"].as_i64().unwrap(),
                k["type"].as_i64().unwrap(),
            )
        })
        .collect();
    // The first frame's deletions depend on frames before watch started.
    let cmp = |v: &[(String, i64, i64, i64)]| -> Vec<(String, i64, i64, i64)> {
        v.iter()
            .filter(|k| prev.is_some() || k.2 == 0)
            .cloned()
            .collect()
    };
    if cmp(&have) != cmp(&want) {
        bad.push(format!(
            "sequence {seq}: markers (ns, id, action, type) {have:?}, want {want:?}"
        ));
        return;
    }
    for (o, pair) in f["objects"].as_array().unwrap().iter().zip(ms.chunks(2)) {
        let (bx, label) = (pair[0], pair[1]);
        let t = &o["track_id"];
        let (lo, hi) = (v3(&o["box_min"]), v3(&o["box_max"]));
        let centre: [f64; 3] = std::array::from_fn(|k| (lo[k] + hi[k]) / 2.0);
        let size: [f64; 3] = std::array::from_fn(|k| (hi[k] - lo[k]).max(1e-3));
        let ok = near(xyz(&bx["pose"]["position"]), centre, 1e-12)
            && near(xyz(&bx["scale"]), size, 1e-12)
            && bx["color"]["a"] == 0.5
            && bx["lifetime"] == serde_json::json!({"sec": 1, "nanosec": 0})
            && bx["header"]["frame_id"] == frame_id(f);
        if !ok {
            bad.push(format!("sequence {seq}: track {t}: box marker {bx}"));
        }
        let text = format!(
            "{} {:.2} #{t}",
            o["label"].as_str().unwrap(),
            o["probability"].as_f64().unwrap() as f32
        );
        if label["text"] != text.as_str() {
            bad.push(format!(
                "sequence {seq}: track {t}: label {}, want {text}",
                label["text"]
            ));
        }
    }
}

/// `/tf` camera → table: the inverse of the message's `output_from_camera`.
fn table_tf(f: &Value, t: &Value, bad: &mut Vec<String>) {
    let seq = &f["sequence"];
    let ts = &t["transforms"][0];
    let m: Vec<f64> = f["output_from_camera"]
        .as_array()
        .unwrap()
        .iter()
        .map(f32_of)
        .collect();
    let row = |i: usize| [m[4 * i], m[4 * i + 1], m[4 * i + 2]];
    let tr = [m[3], m[7], m[11]];
    // camera←table: rotation Rᵀ (it maps the table's axis k onto row k of R), translation −Rᵀ·t.
    let rt_t = [
        -(row(0)[0] * tr[0] + row(1)[0] * tr[1] + row(2)[0] * tr[2]),
        -(row(0)[1] * tr[0] + row(1)[1] * tr[1] + row(2)[1] * tr[2]),
        -(row(0)[2] * tr[0] + row(1)[2] * tr[1] + row(2)[2] * tr[2]),
    ];
    let q = &ts["transform"]["rotation"];
    let axes_ok = (0..3).all(|k| {
        let mut e = [0.0; 3];
        e[k] = 1.0;
        near(rotate(q, e), row(k), 1e-5)
    });
    let ok = ts["header"]["frame_id"] == CAMERA
        && ts["child_frame_id"] == "table"
        && near(xyz(&ts["transform"]["translation"]), rt_t, 1e-5)
        && axes_ok;
    if !ok {
        bad.push(format!(
            "sequence {seq}: /tf {ts}, output_from_camera {m:?}"
        ));
    }
}

/// `/tf_static`: base_link → camera, the configured pose.
fn tf_static(lines: &[String], base: &[f64; 7], bad: &mut Vec<String>) {
    let all = samples(lines, "tf_static");
    let Some((_, last)) = all.last() else {
        bad.push("no /tf_static".into());
        return;
    };
    let ts = &last["transforms"][0];
    let t = &ts["transform"];
    let r = &t["rotation"];
    let got = [
        t["translation"]["x"].as_f64().unwrap(),
        t["translation"]["y"].as_f64().unwrap(),
        t["translation"]["z"].as_f64().unwrap(),
        r["x"].as_f64().unwrap(),
        r["y"].as_f64().unwrap(),
        r["z"].as_f64().unwrap(),
        r["w"].as_f64().unwrap(),
    ];
    if ts["header"]["frame_id"] != "base_link"
        || ts["child_frame_id"] != CAMERA
        || got != *base
        || all.len() != 1
    {
        bad.push(format!(
            "/tf_static ({} samples): {ts}, want {base:?}",
            all.len()
        ));
    }
}

/// Before the stop, status OK from both; after it, the bridge says the daemon is gone, the
/// daemon's entry is stale, and the last frame's markers are deleted.
fn gone(
    lines: &[String],
    stopped_ns: u64,
    last: &BTreeSet<i64>,
    prefix: &str,
    bad: &mut Vec<String>,
) {
    let status = samples(lines, "status");
    let level = |m: &Value, k: usize| m["status"][k]["level"].as_i64().unwrap();
    let before: Vec<&Value> = status
        .iter()
        .filter(|(t, _)| *t < stopped_ns)
        .map(|(_, m)| m)
        .collect();
    let named = before.iter().all(|m| {
        m["status"][0]["name"] == format!("{prefix}: daemon")
            && m["status"][1]["name"] == format!("{prefix}: ros2 bridge")
    });
    if before.len() < 3 || !named || !before.iter().any(|m| level(m, 0) == 0 && level(m, 1) == 0) {
        bad.push(format!("status while the daemon ran: {before:?}"));
    }
    let up = before.iter().rev().find(|m| level(m, 0) == 0);
    let has = |m: &Value, key: &str| {
        m["status"][0]["values"]
            .as_array()
            .unwrap()
            .iter()
            .any(|kv| kv["key"] == key)
    };
    if !up.is_some_and(|m| has(m, "fps_out") && has(m, "frames_dropped_pipeline") && has(m, "pid"))
    {
        bad.push(format!("the daemon's status values: {up:?}"));
    }
    let after = status
        .iter()
        .find(|(t, m)| *t > stopped_ns && level(m, 1) == 2);
    match after {
        Some((t, m)) if (*t - stopped_ns) < 1_500_000_000 && level(m, 0) == 3 => {
            if !m["status"][1]["message"]
                .as_str()
                .unwrap()
                .contains("daemon gone (stopped")
            {
                bad.push(format!("the bridge's status once the daemon stopped: {m}"));
            }
        }
        other => bad.push(format!(
            "no 'daemon gone' status within 1.5 s of the stop: {other:?}"
        )),
    }
    let deleted: Option<BTreeSet<i64>> = samples(lines, "markers")
        .into_iter()
        .filter(|(t, _)| *t > stopped_ns)
        .map(|(_, m)| m)
        .find_map(|m| {
            let ms = m["markers"].as_array().unwrap().clone();
            ms.iter()
                .all(|k| k["action"] == 2)
                .then(|| ms.iter().map(|k| k["id"].as_i64().unwrap()).collect())
        });
    if deleted.as_ref() != Some(last) {
        bad.push(format!(
            "markers deleted once the daemon stopped: {deleted:?}, want {last:?}"
        ));
    }
}
