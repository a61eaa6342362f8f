//! `client/c/include/xtiond_ipc.h` against the Rust message types: the system C (and C++) compiler
//! builds it; every size, alignment and offset it asserts equals the Rust layout (and every
//! Rust field has its assert); its type names are the ones the Rust types give iceoryx2; and
//! values written field by field from C read back the same in Rust (catches a wrong type of
//! the right size, such as a float declared as an integer). Its compiler helpers build the C
//! library's tests too (`c_client.rs`).

use crate::common;
use std::collections::BTreeSet;
use std::mem::{align_of, offset_of, size_of};
use std::path::{Path, PathBuf};
use std::process::Command;
use xtiond_client::frame::{FrameHeader, Intrinsics, RawFrame};
use xtiond_client::transport::control::{Request, Response};
use xtiond_client::transport::detections::{Detections, Object};
use xtiond_client::transport::labels::LabelTable;
use xtiond_client::transport::status::Status;

const HEADER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/client/c/include/xtiond_ipc.h");

/// One checked number: (C type, field or "", what, value).
type Fact = (String, String, &'static str, usize);

macro_rules! facts {
    ($out:ident, $c:literal, $t:ty, [$($f:ident),* $(,)?]) => {{
        $out.insert(($c.to_string(), String::new(), "SIZE", size_of::<$t>()));
        $out.insert(($c.to_string(), String::new(), "ALIGN", align_of::<$t>()));
        $( $out.insert(($c.to_string(), stringify!($f).to_string(), "OFFSET", offset_of!($t, $f))); )*
    }};
}

/// Every size, alignment and field offset of the Rust message types, under the C names.
fn rust_layout() -> BTreeSet<Fact> {
    let mut s = BTreeSet::new();
    facts!(
        s,
        "xtiond_object_t",
        Object,
        [
            track_id,
            label_id,
            probability,
            p_unknown,
            passes,
            position,
            yaw,
            extents,
            box_min,
            box_max,
            points,
            pixels
        ]
    );
    facts!(
        s,
        "xtiond_detections_t",
        Detections,
        [
            layout,
            frame,
            frame_index,
            sequence,
            device_timestamp_us,
            grab_time_ns,
            publish_time_ns,
            latency_us,
            num_objects,
            truncated,
            labels_version,
            plane,
            output_from_camera,
            no_plane,
            _pad,
            objects
        ]
    );
    facts!(
        s,
        "xtiond_label_table_t",
        LabelTable,
        [version, count, names]
    );
    facts!(
        s,
        "xtiond_status_t",
        Status,
        [
            pid,
            device_state,
            uptime_ms,
            frames_in,
            frames_processed,
            frames_dropped_pipeline,
            frames_failed,
            frames_dropped_device,
            stalls,
            reconnects,
            fps_in,
            fps_out,
            latency_p50_us,
            latency_p99_us,
            copies_per_frame,
            no_plane,
            config_version,
            device,
            last_error,
            frames_corrupt,
            frames_produced,
            reconnect_delay_ms,
            open_world,
            model_sha256,
            pose_model_sha256,
            pipeline_stuck,
            _pad
        ]
    );
    facts!(s, "xtiond_control_request_t", Request, [op, text]);
    facts!(
        s,
        "xtiond_control_response_t",
        Response,
        [ok, version, text]
    );
    facts!(s, "xtiond_intrinsics_t", Intrinsics, [fx, fy, cx, cy]);
    facts!(
        s,
        "xtiond_frame_header_t",
        FrameHeader,
        [
            index,
            sequence,
            device_timestamp_us,
            grab_time_ns,
            grab_mono_ns,
            depth_width,
            depth_height,
            color_width,
            color_height,
            intrinsics,
            flags,
            copies
        ]
    );
    facts!(s, "xtiond_raw_frame_t", RawFrame, [header, depth, color]);
    s
}

/// The `XTIOND_ASSERT_*` lines of the header.
fn header_asserts(text: &str) -> BTreeSet<Fact> {
    let mut s = BTreeSet::new();
    for line in text.lines().map(str::trim) {
        let Some(rest) = line.strip_prefix("XTIOND_ASSERT_") else {
            continue;
        };
        let Some((kind, args)) = rest.split_once('(') else {
            continue;
        };
        if !matches!(kind, "SIZE" | "ALIGN" | "OFFSET") {
            continue;
        }
        let args: Vec<&str> = args
            .trim_end_matches(';')
            .trim_end_matches(')')
            .split(',')
            .map(str::trim)
            .collect();
        let (ty, field, n) = match (kind, args.as_slice()) {
            ("OFFSET", [t, f, n]) => (*t, *f, *n),
            ("SIZE" | "ALIGN", [t, n]) => (*t, "", *n),
            _ => panic!("malformed assert line in the header: {line}"),
        };
        let kind = match kind {
            "SIZE" => "SIZE",
            "ALIGN" => "ALIGN",
            _ => "OFFSET",
        };
        let n: usize = n
            .parse()
            .unwrap_or_else(|_| panic!("not a number in: {line}"));
        assert!(
            s.insert((ty.to_string(), field.to_string(), kind, n)),
            "asserted twice: {line}"
        );
    }
    s
}

/// `$var` (else `default`) if it runs: the C or C++ compiler the tests build with.
pub(crate) fn compiler(var: &str, default: &str) -> Option<String> {
    let cc = std::env::var(var).unwrap_or_else(|_| default.to_string());
    Command::new(&cc)
        .arg("--version")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|_| cc)
}

/// `text` written to `name` in `dir`, and the C compiler to build it with: its path and the
/// compiler.
pub(crate) fn c_source(dir: &Path, name: &str, text: &str) -> (PathBuf, String) {
    let src = dir.join(name);
    std::fs::write(&src, text).unwrap();
    let cc = compiler("CC", "cc").expect("no C compiler (`cc`, or $CC)");
    (src, cc)
}

/// `cc ARGS -I <the header's folder> SRC -o OUT LINK`, which must succeed.
pub(crate) fn compile_with(
    cc: &str,
    args: &[&str],
    src: &Path,
    out: &Path,
    link: &[std::ffi::OsString],
) {
    let o = Command::new(cc)
        .args(args)
        .arg("-I")
        .arg(Path::new(HEADER).parent().unwrap())
        .arg(src)
        .arg("-o")
        .arg(out)
        .args(link)
        .output()
        .unwrap_or_else(|e| panic!("running {cc}: {e}"));
    assert!(
        o.status.success(),
        "{cc} {args:?} {} failed:\n{}",
        src.display(),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn compile(cc: &str, args: &[&str], src: &Path, out: &Path) {
    compile_with(cc, args, src, out, &[]);
}

#[test]
fn header_asserts_every_rust_size_and_offset() {
    let text = std::fs::read_to_string(HEADER).unwrap();
    let header = header_asserts(&text);
    let rust = rust_layout();
    let missing: Vec<_> = rust.difference(&header).collect();
    let extra: Vec<_> = header.difference(&rust).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "the header's asserts differ from the Rust layout.\nRust has, the header lacks: \
         {missing:#?}\nthe header has, Rust lacks: {extra:#?}"
    );
}

#[test]
fn header_type_names_are_the_rust_ones() {
    use iceoryx2::prelude::ZeroCopySend;
    let text = std::fs::read_to_string(HEADER).unwrap();
    // SAFETY: `type_name` only returns a string (the trait marks it unsafe for implementors).
    let rust = unsafe {
        [
            ("RAW_FRAME", RawFrame::type_name()),
            ("DETECTIONS", Detections::type_name()),
            ("LABEL_TABLE", LabelTable::type_name()),
            ("STATUS", Status::type_name()),
            ("CONTROL_REQUEST", Request::type_name()),
            ("CONTROL_RESPONSE", Response::type_name()),
        ]
    };
    for (what, name) in rust {
        let define = format!("#define XTIOND_TYPE_NAME_{what} \"{name}\"");
        assert!(text.contains(&define), "header lacks `{define}`");
        // And the C++ member of the struct carries the same name.
        let member = format!("XTIOND_TYPE_NAME(\"{name}\")");
        assert!(text.contains(&member), "header lacks `{member}`");
    }
    // The unit user header every service uses.
    // SAFETY: as above.
    let unit = unsafe { <() as ZeroCopySend>::type_name() };
    assert!(text.contains(&format!("#define XTIOND_TYPE_NAME_USER_HEADER \"{unit}\"")));
}

/// A C file that includes the header and asserts the Rust layout itself: it compiles only
/// if the C compiler lays the structs out as Rust does (and the header's own asserts hold).
fn layout_check_source() -> String {
    let mut src = String::from("#include \"xtiond_ipc.h\"\n");
    for (ty, field, kind, n) in rust_layout() {
        let cond = match kind {
            "SIZE" => format!("sizeof({ty}) == {n}"),
            "ALIGN" => format!("XTIOND_ALIGNOF({ty}) == {n}"),
            _ => format!("offsetof({ty}, {field}) == {n}"),
        };
        src.push_str(&format!(
            "XTIOND_STATIC_ASSERT({cond}, \"Rust: {ty} {field} {kind} {n}\");\n"
        ));
    }
    src.push_str("int main(void) { return 0; }\n");
    src
}

#[test]
fn header_compiles_as_c_and_cxx_with_the_rust_layout() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("layout.c");
    std::fs::write(&src, layout_check_source()).unwrap();
    let cc = compiler("CC", "cc").expect("no C compiler (`cc`, or $CC): Rust links with it");
    compile(
        &cc,
        &["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic"],
        &src,
        &dir.path().join("layout-c"),
    );
    match compiler("CXX", "c++") {
        Some(cxx) => {
            let srcxx = dir.path().join("layout.cpp");
            std::fs::copy(&src, &srcxx).unwrap();
            compile(
                &cxx,
                &["-std=c++17", "-Wall", "-Wextra", "-Werror", "-pedantic"],
                &srcxx,
                &dir.path().join("layout-cxx"),
            );
        }
        None => eprintln!("SKIP (C++ part): no C++ compiler (`c++`, or $CXX)"),
    }
}

const WRITER: &str = r#"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "xtiond_ipc.h"

static xtiond_detections_t d;
static xtiond_status_t s;
static xtiond_label_table_t l;
static xtiond_control_response_t r;
static xtiond_raw_frame_t f;

static void put(const char *dir, const char *name, const void *p, size_t n) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *out = fopen(path, "wb");
    if (!out || fwrite(p, 1, n, out) != n || fclose(out) != 0) { perror(path); exit(1); }
}

int main(int argc, char **argv) {
    if (argc != 2) return 2;
    d.layout = XTIOND_DETECTIONS_LAYOUT;
    d.frame = XTIOND_FRAME_BASE;
    d.frame_index = 0x0102030405060708ull;
    d.sequence = 77;
    d.device_timestamp_us = 123456789ull;
    d.grab_time_ns = 1700000000123456789ull;
    d.publish_time_ns = 1700000000123999999ull;
    d.latency_us = 4321;
    d.num_objects = 2;
    d.truncated = 3;
    d.labels_version = 9;
    d.plane[0] = 0.25f; d.plane[1] = -0.5f; d.plane[2] = 0.75f; d.plane[3] = -1.125f;
    for (int k = 0; k < 12; k++) d.output_from_camera[k] = 0.5f * (float)k - 1.0f;
    d.no_plane = 1;
    for (int i = 0; i < 2; i++) {
        xtiond_object_t *o = &d.objects[i];
        o->track_id = 100 + i;
        o->label_id = i == 0 ? 5 : XTIOND_LABEL_UNCLASSIFIED;
        o->probability = 0.875f;
        o->p_unknown = 0.0625f + 0.25f * (float)i;
        o->passes = 12 + i;
        o->position[0] = 0.1f; o->position[1] = -0.2f; o->position[2] = 0.9f + i;
        o->yaw = 1.5f;
        o->extents[0] = 0.05f; o->extents[1] = 0.02f; o->extents[2] = 0.01f;
        o->box_min[0] = -0.01f; o->box_min[1] = -0.02f; o->box_min[2] = 0.8f;
        o->box_max[0] = 0.01f; o->box_max[1] = 0.02f; o->box_max[2] = 0.81f;
        o->points = 300 + i;
        o->pixels = 2000 + i;
    }
    d.objects[63].pixels = 6363;
    put(argv[1], "detections", &d, sizeof d);

    s.pid = 4242; s.device_state = XTIOND_DEVICE_STALLED; s.uptime_ms = 99999;
    s.frames_in = 11; s.frames_processed = 12; s.frames_dropped_pipeline = 13;
    s.frames_failed = 14; s.frames_dropped_device = 15; s.stalls = 16; s.reconnects = 17;
    s.fps_in = 29.5f; s.fps_out = 28.25f; s.latency_p50_us = 3600; s.latency_p99_us = 5500;
    s.copies_per_frame = 1; s.no_plane = 1; s.config_version = 18;
    s.frames_corrupt = 19; s.frames_produced = 20; s.reconnect_delay_ms = 21;
    strcpy((char *)s.device, "Dummy");
    strcpy((char *)s.last_error, "none");
    put(argv[1], "status", &s, sizeof s);

    l.version = 3; l.count = 2;
    strcpy((char *)l.names[0], "M20");
    strcpy((char *)l.names[1], "F20_20_B");
    put(argv[1], "labels", &l, sizeof l);

    r.ok = 1; r.version = 0x1122334455667788ull;
    strcpy((char *)r.text, "segment.voxel_leaf = 0.004\n");
    put(argv[1], "response", &r, sizeof r);

    f.header.index = 5; f.header.sequence = 6; f.header.device_timestamp_us = 7;
    f.header.grab_time_ns = 8; f.header.grab_mono_ns = 9;
    f.header.depth_width = 640; f.header.depth_height = 480;
    f.header.color_width = 640; f.header.color_height = 480;
    f.header.intrinsics.fx = 525.0f; f.header.intrinsics.fy = 526.0f;
    f.header.intrinsics.cx = 319.5f; f.header.intrinsics.cy = 239.5f;
    f.header.flags = XTIOND_FRAME_REGISTERED | XTIOND_FRAME_HAS_COLOR; f.header.copies = 1;
    f.depth[0] = 1000; f.depth[XTIOND_MAX_PIXELS - 1] = 2000;
    f.color[0] = 10; f.color[3 * XTIOND_MAX_PIXELS - 1] = 250;
    put(argv[1], "frame", &f, sizeof f);
    return 0;
}
"#;

/// Read a file written from a C struct as the Rust type (sizes must agree).
fn read_as<T: Copy>(path: PathBuf) -> Box<T> {
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), size_of::<T>(), "{}", path.display());
    let layout = std::alloc::Layout::new::<T>();
    // SAFETY: the message types are plain old data (integers, floats, byte arrays): any bytes
    // of the right length are a valid value; the box gets memory of T's layout, filled whole.
    unsafe {
        let p = std::alloc::alloc(layout) as *mut T;
        assert!(!p.is_null());
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), p as *mut u8, bytes.len());
        Box::from_raw(p)
    }
}

#[test]
fn values_written_in_c_read_back_in_rust() {
    let dir = tempfile::tempdir().unwrap();
    let (src, cc) = c_source(dir.path(), "writer.c", WRITER);
    let exe = dir.path().join("writer");
    compile(&cc, &["-std=c11", "-Wall", "-Werror", "-O1"], &src, &exe);
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let o = Command::new(&exe).arg(&out).output().unwrap();
    common::assert_ok(&o, "the header check program");

    let d = read_as::<Detections>(out.join("detections"));
    assert_eq!(d.frame_index, 0x0102030405060708);
    assert_eq!(
        (
            d.sequence,
            d.device_timestamp_us,
            d.grab_time_ns,
            d.publish_time_ns
        ),
        (77, 123456789, 1700000000123456789, 1700000000123999999)
    );
    assert_eq!(
        (d.latency_us, d.num_objects, d.truncated, d.labels_version),
        (4321, 2, 3, 9)
    );
    assert_eq!(d.plane, [0.25, -0.5, 0.75, -1.125]);
    assert_eq!(
        (d.layout, d.frame, d.no_plane),
        (
            xtiond_client::transport::detections::LAYOUT_VERSION,
            xtiond_client::transport::detections::FRAME_BASE,
            1
        )
    );
    let m: Vec<f32> = (0..12).map(|k| 0.5 * k as f32 - 1.0).collect();
    assert_eq!(d.output_from_camera.to_vec(), m);
    for (i, o) in d.objects().iter().enumerate() {
        assert_eq!(o.track_id, 100 + i as u32);
        assert_eq!(o.label_id, if i == 0 { 5 } else { -1 });
        assert_eq!(
            (o.probability, o.passes, o.yaw),
            (0.875, 12 + i as u32, 1.5)
        );
        assert_eq!(o.p_unknown, 0.0625 + 0.25 * i as f32);
        assert_eq!(o.position, [0.1, -0.2, 0.9 + i as f32]);
        assert_eq!(o.extents, [0.05, 0.02, 0.01]);
        assert_eq!(
            (o.box_min, o.box_max),
            ([-0.01, -0.02, 0.8], [0.01, 0.02, 0.81])
        );
        assert_eq!((o.points, o.pixels), (300 + i as u32, 2000 + i as u32));
    }
    assert_eq!(d.objects[63].pixels, 6363);

    let s = read_as::<Status>(out.join("status"));
    assert_eq!((s.pid, s.device_state, s.uptime_ms), (4242, 2, 99999));
    assert_eq!(
        [
            s.frames_in,
            s.frames_processed,
            s.frames_dropped_pipeline,
            s.frames_failed,
            s.frames_dropped_device,
            s.stalls,
            s.reconnects,
            s.config_version,
            s.frames_corrupt,
            s.frames_produced
        ],
        [11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
    );
    assert_eq!((s.fps_in, s.fps_out), (29.5, 28.25));
    assert_eq!(
        (s.latency_p50_us, s.latency_p99_us, s.copies_per_frame),
        (3600, 5500, 1)
    );
    assert_eq!((s.reconnect_delay_ms, s.no_plane), (21, 1));
    assert_eq!(
        (s.device_name(), s.last_error()),
        ("Dummy".into(), "none".into())
    );

    let l = read_as::<LabelTable>(out.join("labels"));
    assert_eq!(l.version, 3);
    assert_eq!(l.names(), vec!["M20".to_string(), "F20_20_B".to_string()]);

    let r = read_as::<Response>(out.join("response"));
    assert_eq!((r.ok, r.version), (1, 0x1122334455667788));
    assert_eq!(
        xtiond_client::transport::get_str(&r.text),
        "segment.voxel_leaf = 0.004\n"
    );

    // RawFrame is not Copy: read its bytes into a zeroed frame.
    let bytes = std::fs::read(out.join("frame")).unwrap();
    assert_eq!(bytes.len(), size_of::<RawFrame>());
    let mut f = RawFrame::boxed_zeroed();
    // SAFETY: RawFrame is plain old data; the sizes are equal (checked above).
    unsafe {
        std::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            &mut *f as *mut RawFrame as *mut u8,
            bytes.len(),
        )
    };
    let h = &f.header;
    assert_eq!(
        (
            h.index,
            h.sequence,
            h.device_timestamp_us,
            h.grab_time_ns,
            h.grab_mono_ns
        ),
        (5, 6, 7, 8, 9)
    );
    assert_eq!(
        (h.depth_width, h.depth_height, h.color_width, h.color_height),
        (640, 480, 640, 480)
    );
    assert_eq!(
        h.intrinsics,
        Intrinsics {
            fx: 525.0,
            fy: 526.0,
            cx: 319.5,
            cy: 239.5
        }
    );
    assert_eq!((h.flags, h.copies), (3, 1));
    assert_eq!((f.depth[0], f.depth[640 * 480 - 1]), (1000, 2000));
    assert_eq!((f.color[0], f.color[640 * 480 * 3 - 1]), (10, 250));
}
