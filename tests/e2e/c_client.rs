//! libxtiond_client.so and client/c/include/xtiond_client.h: the header's prototypes are the
//! Rust definitions' (names, parameter names and types, return types), its codes the Rust
//! constants; the library exports xtiond_* functions and nothing else, exactly the header's;
//! the C and C++ examples, compiled with the system compilers and run against a daemon, print
//! the detections (label names resolved), the status, a parameter got and set, exactly as the
//! Rust client reads them; through the C ABI a killed daemon is reported gone and a new one
//! followed; and misuse (another thread, small buffers, refused values, bad strings) gives
//! codes, not crashes.

use crate::common;
use crate::common::Answered;

use super::c_header::{c_source, compile_with, compiler};
use super::daemon_process::{model_classes, write_config, DaemonProcess, LineReader};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use xtiond_client::client::Client;
use xtiond_client::transport::detections::Detections;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn path(p: &str) -> PathBuf {
    Path::new(ROOT).join(p)
}

/// Where cargo put libxtiond_client.so for this test binary (the dev-dependency
/// xtiond-client-c is built into the same profile's deps/).
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    for d in [deps, deps.parent().unwrap()] {
        if d.join("libxtiond_client.so").exists() {
            return d.to_path_buf();
        }
    }
    panic!(
        "libxtiond_client.so is not in {} (the dev-dependency xtiond-client-c builds it)",
        deps.display()
    );
}

// ---- the header against the Rust source -----------------------------------------------

/// A C prototype, normalised: (return type, name, [(parameter type, parameter name)]), types
/// as tokens joined by one space ("const char *", "xtiond_client_t * *").
type Proto = (String, String, Vec<(String, String)>);

fn norm(t: &str) -> String {
    t.replace('*', " * ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

fn strip_c_comments(s: &str) -> String {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find("/*") {
        out.push_str(&rest[..i]);
        let j = rest[i..].find("*/").expect("unterminated comment") + i + 2;
        rest = &rest[j..];
    }
    out.push_str(rest);
    out.lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .map(|l| l.split("//").next().unwrap())
        .collect::<Vec<_>>()
        .join("\n")
}

fn header_prototypes(header: &str) -> Vec<Proto> {
    let text = strip_c_comments(header);
    let mut out = Vec::new();
    for stmt in text.split(';') {
        let stmt = stmt.trim().trim_start_matches("extern \"C\" {").trim();
        if stmt.starts_with("typedef") || !stmt.contains('(') {
            continue;
        }
        let (head, params) = stmt.split_once('(').unwrap();
        let params = params.trim_end().strip_suffix(')').expect(stmt);
        let head = norm(head);
        let (ret, name) = head.rsplit_once(' ').expect(stmt);
        let params = if params.trim() == "void" {
            Vec::new()
        } else {
            params
                .split(',')
                .map(|p| {
                    let p = norm(p);
                    let (t, n) = p.rsplit_once(' ').expect(stmt);
                    (t.to_string(), n.to_string())
                })
                .collect()
        };
        out.push((ret.to_string(), name.to_string(), params));
    }
    out
}

/// The C type of a Rust FFI type used by the library.
fn c_type(rust: &str) -> String {
    let r: String = rust.split_whitespace().collect::<Vec<_>>().join(" ");
    let c = match r.as_str() {
        "*const c_char" => "const char *",
        "*mut c_char" => "char *",
        "c_int" => "int",
        "u32" => "uint32_t",
        "i32" => "int32_t",
        "usize" => "size_t",
        "*mut c_int" => "int *",
        "*mut u32" => "uint32_t *",
        "*mut Handle" => "xtiond_client_t *",
        "*mut *mut Handle" => "xtiond_client_t **",
        "*mut Detections" => "xtiond_detections_t *",
        "*mut Status" => "xtiond_status_t *",
        _ => panic!("no C type known for the Rust type `{r}`: add it to c_type()"),
    };
    norm(c)
}

fn rust_prototypes(src: &str) -> Vec<Proto> {
    let mut out = Vec::new();
    for part in src.split("extern \"C\" fn ").skip(1) {
        let (name, rest) = part.split_once('(').unwrap();
        let (params, rest) = rest.split_once(')').unwrap();
        let sig_end = rest.find('{').unwrap();
        let ret = rest[..sig_end]
            .trim()
            .strip_prefix("->")
            .map_or("void".to_string(), |t| c_type(t.trim()));
        let params = params
            .split(',')
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .map(|p| {
                let (n, t) = p.split_once(':').unwrap();
                (c_type(t.trim()), n.trim().to_string())
            })
            .collect();
        out.push((ret, name.trim().to_string(), params));
    }
    out
}

#[test]
fn header_prototypes_are_the_rust_definitions() {
    let header = std::fs::read_to_string(path("client/c/include/xtiond_client.h")).unwrap();
    let src = std::fs::read_to_string(path("client/c/src/lib.rs")).unwrap();
    let mut c = header_prototypes(&header);
    let mut rust = rust_prototypes(&src);
    c.sort_by(|a, b| a.1.cmp(&b.1));
    rust.sort_by(|a, b| a.1.cmp(&b.1));
    assert!(rust.len() >= 15, "{rust:#?}");
    assert_eq!(c, rust, "header (left) and Rust (right) differ");
}

/// `#define XTIOND_<name> <n>` and `const XTIOND_<name>: c_int = <n>;`, for the codes.
fn codes(text: &str, header: bool) -> BTreeMap<String, i64> {
    let mut out = BTreeMap::new();
    for line in text.lines().map(str::trim) {
        let (name, value) = if header {
            let Some(rest) = line.strip_prefix("#define ") else {
                continue;
            };
            let mut it = rest.split_whitespace();
            let (Some(n), Some(v)) = (it.next(), it.next()) else {
                continue;
            };
            (
                n.to_string(),
                v.trim_matches(|c| c == '(' || c == ')').to_string(),
            )
        } else {
            let line = line.trim_start_matches("pub ");
            let Some(rest) = line.strip_prefix("const ") else {
                continue;
            };
            let Some((n, v)) = rest.split_once(": c_int = ") else {
                continue;
            };
            (n.to_string(), v.trim_end_matches(';').to_string())
        };
        let is_code = ["OK", "TIMEOUT", "GONE", "BACK", "RESTARTED"]
            .iter()
            .any(|c| name == format!("XTIOND_{c}"))
            || name.starts_with("XTIOND_ERR_")
            || name.starts_with("XTIOND_DAEMON_");
        if is_code {
            out.insert(name, value.parse().unwrap());
        }
    }
    out
}

#[test]
fn header_codes_are_the_rust_constants() {
    let header = std::fs::read_to_string(path("client/c/include/xtiond_client.h")).unwrap();
    let rust = std::fs::read_to_string(path("client/c/src/error.rs")).unwrap()
        + &std::fs::read_to_string(path("client/c/src/lib.rs")).unwrap();
    let (c, r) = (codes(&header, true), codes(&rust, false));
    assert!(c.len() >= 20, "{c:?}");
    assert_eq!(c, r, "header (left) and Rust (right) differ");
}

#[test]
fn the_library_exports_exactly_the_headers_functions() {
    let lib = library_dir().join("libxtiond_client.so");
    let out = Command::new("nm")
        .args(["-D", "--defined-only"])
        .arg(&lib)
        .output()
        .expect("nm (binutils)");
    let text = common::ok_text(&out, "nm");
    let symbols: Vec<(String, String)> = text
        .lines()
        .filter_map(|l| {
            let mut it = l.split_whitespace().rev();
            let name = it.next()?.to_string();
            let kind = it.next()?.to_string();
            Some((kind, name))
        })
        .collect();
    let foreign: Vec<_> = symbols
        .iter()
        .filter(|(_, n)| !n.starts_with("xtiond_"))
        .collect();
    assert!(foreign.is_empty(), "exported besides xtiond_*: {foreign:?}");
    let functions: BTreeSet<String> = symbols
        .iter()
        .filter(|(k, _)| k == "T")
        .map(|(_, n)| n.clone())
        .collect();
    let header = std::fs::read_to_string(path("client/c/include/xtiond_client.h")).unwrap();
    let declared: BTreeSet<String> = header_prototypes(&header)
        .into_iter()
        .map(|p| p.1)
        .collect();
    assert_eq!(functions, declared, "exported (left) and declared (right)");
    eprintln!(
        "{}: {} defined dynamic symbols, all xtiond_* functions: {functions:?}",
        lib.display(),
        symbols.len()
    );
}

// ---- the examples against a daemon ----------------------------------------------------------

/// Compile `src` against the header and the library; the executable.
fn build(cc: &str, std: &str, src: &Path, out: &Path, extra: &[&str]) -> PathBuf {
    let lib = library_dir();
    let mut link: Vec<std::ffi::OsString> = vec!["-L".into(), lib.clone().into()];
    // DT_RPATH, not DT_RUNPATH: it comes before LD_LIBRARY_PATH, which cargo sets for
    // tests to target/debug too, where an older build of the library may lie.
    link.push(format!("-Wl,--disable-new-dtags,-rpath,{}", lib.display()).into());
    link.push("-lxtiond_client".into());
    link.extend(extra.iter().map(|e| e.into()));
    let args = [std, "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1"];
    compile_with(cc, &args, src, out, &link);
    out.to_path_buf()
}

/// The examples, built: (what, executable).
fn examples(dir: &Path) -> Vec<(&'static str, PathBuf)> {
    let cc = compiler("CC", "cc").expect("no C compiler (`cc`, or $CC)");
    let mut v = vec![(
        "C",
        build(
            &cc,
            "-std=c11",
            &path("examples/c/hello_controller.c"),
            &dir.join("hello-c"),
            &[],
        ),
    )];
    match compiler("CXX", "c++") {
        Some(cxx) => v.push((
            "C++",
            build(
                &cxx,
                "-std=c++17",
                &path("examples/cpp/hello_controller.cpp"),
                &dir.join("hello-cxx"),
                &[],
            ),
        )),
        None => eprintln!("SKIP (C++ example): no C++ compiler (`c++`, or $CXX)"),
    }
    v
}

/// `key=value` pairs of one output line after its first word.
fn fields(line: &str) -> BTreeMap<&str, &str> {
    line.split_whitespace()
        .skip(1)
        .filter_map(|kv| kv.split_once('='))
        .collect()
}

fn f32s(v: &str) -> Vec<f32> {
    v.split(',').map(|x| x.parse().unwrap()).collect()
}

#[test]
fn c_and_cxx_examples_print_what_the_rust_client_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let examples = examples(tmp.path());
    let (ipc, dir) = common::isolated_ipc("c-examples");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    // In the robot's base frame, so every coordinate went through a transform.
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text.push_str(
        "\n[output]\nframe = \"base\"\nbase_from_camera = [0.1, -0.2, 0.3, 0.1, 0.2, 0.3, 0.9]\n",
    );
    std::fs::write(&cfg, text).unwrap();
    let daemon = DaemonProcess::spawn(&cfg);
    let client = common::connected(&ipc, 20);
    let names = model_classes("demo.model.json");
    // Everything the Rust client reads, over both rounds: an example's first message can be
    // the service's history sample, published (and read here) before its round began.
    let mut rust: BTreeMap<u64, Detections> = BTreeMap::new();
    for (round, (what, exe)) in examples.iter().enumerate() {
        let value = format!("0.{}", 55 + round);
        let before = client
            .get(Some("classify.threshold"), Duration::from_secs(5))
            .answered();
        let mut child = LineReader::spawn(
            Command::new(exe)
                .args(["--prefix", &ipc.prefix, "--root"])
                .arg(ipc.root.as_ref().unwrap())
                .args(["--count", "30", "--get", "classify.threshold", "--set"])
                .arg(format!("classify.threshold={value}")),
        );
        // The Rust client reads beside it, from before its first message to after its last.
        let t0 = Instant::now();
        let mut exited_at: Option<Instant> = None;
        while exited_at.is_none_or(|t| t.elapsed() < Duration::from_millis(300)) {
            if let Some(d) = client.wait(Duration::from_millis(20)).unwrap() {
                rust.insert(d.sequence, d);
            }
            child.poll();
            if exited_at.is_none() && child.exited() {
                exited_at = Some(Instant::now());
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "{what}: still running"
            );
        }
        let (lines, status) = child.finish(Duration::from_secs(10));
        assert!(status.success(), "{what}: {status:?}\n{lines:#?}");
        check_example_output(
            what,
            &lines,
            &rust,
            &client,
            daemon.pid(),
            &names,
            &before,
            &value,
        );
    }
    daemon.kill9();
}

#[allow(clippy::too_many_arguments)]
fn check_example_output(
    what: &str,
    lines: &[String],
    rust: &BTreeMap<u64, Detections>,
    client: &Client,
    pid: u32,
    names: &[String],
    before: &(bool, String),
    value: &str,
) {
    let status = lines.iter().find(|l| l.starts_with("status ")).unwrap();
    assert_eq!(fields(status)["pid"], pid.to_string(), "{what}: {status}");
    let dets: Vec<&String> = lines.iter().filter(|l| l.starts_with("det ")).collect();
    assert_eq!(dets.len(), 30, "{what}: {lines:#?}");
    let mut objects = 0;
    for l in &dets {
        let f = fields(l);
        let seq: u64 = f["seq"].parse().unwrap();
        let d = rust
            .get(&seq)
            .unwrap_or_else(|| panic!("{what}: sequence {seq} not read by the Rust client"));
        assert_eq!(f["frame"], d.frame_index.to_string(), "{what}: {l}");
        assert_eq!(f["objects"], d.num_objects.to_string(), "{what}: {l}");
        assert_eq!(
            f["labels_version"],
            d.labels_version.to_string(),
            "{what}: {l}"
        );
        assert_eq!(f["layout"], d.layout.to_string(), "{what}: {l}");
        assert_eq!(f["out"], d.frame.to_string(), "{what}: {l}");
        assert_eq!(
            d.frame,
            xtiond_client::transport::detections::FRAME_BASE,
            "{what}"
        );
        assert_eq!(f["no_plane"], d.no_plane.to_string(), "{what}: {l}");
        let objs: Vec<&String> = lines
            .iter()
            .filter(|o| o.starts_with(&format!("obj seq={seq} ")))
            .collect();
        assert_eq!(objs.len(), d.objects().len(), "{what}: sequence {seq}");
        for (line, o) in objs.iter().zip(d.objects()) {
            let f = fields(line);
            assert_eq!(f["track"], o.track_id.to_string(), "{what}: {line}");
            assert_eq!(f["label_id"], o.label_id.to_string(), "{what}: {line}");
            assert_eq!(f["label"], client.label_name(o.label_id), "{what}: {line}");
            assert!(
                names.iter().any(|n| n == f["label"]) || f["label"] == "unclassified",
                "{what}: {line}"
            );
            assert_eq!(
                f["p"].parse::<f32>().unwrap(),
                o.probability,
                "{what}: {line}"
            );
            assert_eq!(f32s(f["pos"]), o.position.to_vec(), "{what}: {line}");
            assert_eq!(
                f["p_unknown"].parse::<f32>().unwrap(),
                o.p_unknown,
                "{what}: {line}"
            );
            assert_eq!(f["yaw"].parse::<f32>().unwrap(), o.yaw, "{what}: {line}");
            let b: Vec<f32> = o.box_min.iter().chain(&o.box_max).copied().collect();
            assert_eq!(f32s(f["box"]), b, "{what}: {line}");
            objects += 1;
        }
    }
    assert!(objects > 0, "{what}: no objects in {lines:#?}");
    let get = lines.iter().find(|l| l.starts_with("get ")).unwrap();
    assert!(before.0, "{before:?}");
    assert_eq!(
        get,
        &format!("get classify.threshold = {}", before.1.trim_end()),
        "{what}"
    );
    let set = lines.iter().find(|l| l.starts_with("set ")).unwrap();
    assert_eq!(
        set,
        &format!("set classify.threshold={value}: ok"),
        "{what}"
    );
    let after = client
        .get(Some("classify.threshold"), Duration::from_secs(5))
        .answered();
    assert_eq!(
        after.1.trim_end(),
        value,
        "{what}: the daemon's value after the set"
    );
    eprintln!(
        "{what}: {} detections, {objects} objects as the Rust client read them",
        dets.len()
    );
}

#[test]
fn through_the_c_abi_a_killed_daemon_is_gone_and_a_new_one_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let cc = compiler("CC", "cc").expect("no C compiler (`cc`, or $CC)");
    let exe = build(
        &cc,
        "-std=c11",
        &path("examples/c/hello_controller.c"),
        &tmp.path().join("hello-c"),
        &[],
    );
    let (ipc, dir) = common::isolated_ipc("c-restart");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    // The second daemon with another model: other names under the same table version.
    let atwork = write_config(dir.path(), &ipc, "default.model.json");
    let first = DaemonProcess::spawn(&cfg);
    let silence = Duration::from_millis(1500);
    let mut c = LineReader::spawn(
        Command::new(&exe)
            .args(["--prefix", &ipc.prefix, "--root"])
            .arg(ipc.root.as_ref().unwrap())
            .args(["--count", "1000000", "--silence-ms"])
            .arg(silence.as_millis().to_string()),
    );
    let names = model_classes("demo.model.json");
    let labelled = |l: &str| {
        l.starts_with("obj ") && {
            let f = fields(l);
            assert!(!f["label"].starts_with("label#"), "{l}");
            names.iter().any(|n| n == f["label"])
        }
    };
    c.expect("a classified object", Duration::from_secs(30), labelled);
    first.kill9();
    let killed = Instant::now();
    let (t, line) = c.expect("gone", silence + Duration::from_secs(3), |l| {
        l.starts_with("event ")
    });
    let after = t.duration_since(killed);
    eprintln!("C client: `{line}` {after:?} after the SIGKILL");
    assert!(line.starts_with("event gone state="), "{line}");
    // Within the silence (+ margin for a loaded machine); its process is seen dead sooner.
    assert!(after <= silence + Duration::from_secs(1), "{after:?}");
    let second = DaemonProcess::spawn(&atwork);
    c.expect("back", Duration::from_secs(30), |l| l == "event back");
    let (_, restarted) = c.expect("restarted", Duration::from_secs(30), |l| {
        l.starts_with("event restarted")
    });
    assert_eq!(restarted, format!("event restarted pid={}", second.pid()));
    let events: Vec<&String> = c.seen.iter().filter(|l| l.starts_with("event ")).collect();
    assert_eq!(events.len(), 3, "gone, back, restarted: {events:?}");
    // The new daemon's objects, named from its table: never label#N, never the old names.
    let atwork_names = model_classes("default.model.json");
    for _ in 0..10 {
        c.expect(
            "detections of the new daemon",
            Duration::from_secs(30),
            |l| l.starts_with("det "),
        );
    }
    let (mut objects, mut classified) = (0, 0);
    for l in c.seen.iter().skip_while(|l| !l.starts_with("event back")) {
        if l.starts_with("obj ") {
            let name = fields(l)["label"];
            // "unknown": none of the objects the model knows (the fixture's are not atwork's).
            assert!(
                name == "unclassified"
                    || name == "unknown"
                    || atwork_names.iter().any(|n| n == name),
                "{l}"
            );
            objects += 1;
            classified += usize::from(name != "unclassified" && name != "unknown");
        }
    }
    eprintln!("C client: {objects} objects of the new daemon, {classified} classified");
    assert!(objects > 0);
    second.kill9();
}

const MISUSE: &str = r#"
#include <pthread.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include "xtiond_client.h"

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

static xtiond_client_t *client;
static xtiond_detections_t d;

static void show(const char *what, int rc) {
    printf("%s %s %s\n", what, xtiond_result_name(rc), xtiond_last_error());
}

static void *other(void *arg) {
    (void)arg;
    show("other_thread", xtiond_wait(client, 10, &d));
    xtiond_close(client); /* not its thread: left open */
    printf("other_close %s\n", xtiond_last_error());
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 6) return 2;
    show("open", xtiond_open(argv[1], argv[2], 10000, &client));
    pthread_t t;
    pthread_create(&t, NULL, other, NULL);
    pthread_join(t, NULL);
    /* Still open and usable on its own thread. */
    show("wait", xtiond_wait(client, 5000, &d));
    char small[2];
    show("small_buffer", xtiond_label_name(client, 0, small, sizeof small));
    printf("small_buffer_holds %s\n", small);
    char reply[XTIOND_REPLY_MAX];
    show("unknown_key", xtiond_get(client, "no.such_key", 5000, reply, sizeof reply));
    show("refused_set", xtiond_set(client, "classify.threshold=7", 5000, reply, sizeof reply));
    show("empty_set", xtiond_set(client, "", 5000, reply, sizeof reply));
    show("bad_utf8", xtiond_get(client, "\xff\xfe", 5000, reply, sizeof reply));
    show("zero_silence", xtiond_set_silence(client, 0));
    show("null_out", xtiond_wait(client, 10, NULL));
    xtiond_client_t *other_client = (xtiond_client_t *)1;
    show("bad_config", xtiond_open_config(argv[3], 0, &other_client));
    printf("bad_config_out %s\n", other_client == NULL ? "NULL" : "set");
    show("not_running", xtiond_open("nobody-here", argv[2], 0, &other_client));
    /* The daemon's file rules, at once: an endless device, a FIFO nobody writes. */
    double t0 = now_ms();
    show("config_zero", xtiond_open_config("/dev/zero", 0, &other_client));
    show("config_fifo", xtiond_open_config(argv[4], 10000, &other_client));
    printf("config_ms %.0f\n", now_ms() - t0);
    /* No root: nothing created; an empty one: refused. */
    show("missing_root", xtiond_open(argv[1], argv[5], 0, &other_client));
    show("empty_root", xtiond_open(argv[1], "", 0, &other_client));
    /* Timeout 0 means the same everywhere: only what is already there. */
    xtiond_status_t st;
    show("status", xtiond_status(client, 5000, &st));
    show("status_0", xtiond_status(client, 0, &st));
    show("get_0", xtiond_get(client, "classify.threshold", 0, reply, sizeof reply));
    show("set_0", xtiond_set(client, "classify.threshold=0.7", 0, reply, sizeof reply));
    /* A reply buffer too small for the reply: the outcome is still the code. */
    show("set_small_applied", xtiond_set(client, "classify.threshold=0.61", 15000, small, sizeof small));
    show("set_small_refused", xtiond_set(client, "classify.threshold=7", 15000, small, sizeof small));
    show("get_after", xtiond_get(client, "classify.threshold", 5000, reply, sizeof reply));
    printf("threshold %s\n", reply);
    /* Handles it did not hand out, or closed: codes, no crash. */
    show("made_up", xtiond_wait((xtiond_client_t *)0x1234, 10, &d));
    xtiond_close((xtiond_client_t *)&d);
    printf("close_made_up %s\n", xtiond_last_error());
    xtiond_close(client);
    show("closed", XTIOND_OK);
    show("after_close", xtiond_get(client, NULL, 1000, reply, sizeof reply));
    show("wait_after_close", xtiond_wait(client, 10, &d));
    xtiond_close(client);
    printf("closed_twice %s\n", xtiond_last_error());
    return 0;
}
"#;

#[test]
fn misuse_gives_codes_and_messages_not_crashes() {
    let tmp = tempfile::tempdir().unwrap();
    let (src, cc) = c_source(tmp.path(), "misuse.c", MISUSE);
    let exe = build(
        &cc,
        "-std=c11",
        &src,
        &tmp.path().join("misuse"),
        &["-pthread"],
    );
    let (ipc, dir) = common::isolated_ipc("c-misuse");
    let cfg = write_config(dir.path(), &ipc, "demo.model.json");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[ipc]\nprefx = \"x\"\n").unwrap();
    let fifo = dir.path().join("config.fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo in our own temporary directory.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let missing = dir.path().join("no-such-root");
    let daemon = DaemonProcess::spawn(&cfg);
    use common::OutputWithin;
    let out = Command::new(exe)
        .arg(&ipc.prefix)
        .arg(ipc.root.as_ref().unwrap())
        .arg(&bad)
        .arg(&fifo)
        .arg(&missing)
        .output_within(60)
        .unwrap();
    let text = common::ok_text(&out, "the misuse program");
    let line = |what: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("{what} ")))
            .unwrap_or_else(|| panic!("no `{what}` in {text}"))
            .to_string()
    };
    let expect = |what: &str, code: &str, says: &str| {
        let l = line(what);
        assert!(
            l.starts_with(&format!("{what} {code}")) && l.contains(says),
            "{what}: expected {code} saying `{says}`, got `{l}`"
        );
    };
    expect("open", "XTIOND_OK", "");
    expect(
        "other_thread",
        "XTIOND_ERR_WRONG_THREAD",
        "thread that opened it",
    );
    assert!(line("other_close").contains("left open"), "{text}");
    expect("wait", "XTIOND_OK", "");
    expect(
        "small_buffer",
        "XTIOND_ERR_BUFFER_TOO_SMALL",
        "bytes needed",
    );
    // The first byte of the first name, NUL-terminated.
    let first = &model_classes("demo.model.json")[0];
    assert_eq!(
        line("small_buffer_holds"),
        format!("small_buffer_holds {}", &first[..1])
    );
    expect("unknown_key", "XTIOND_ERR_REFUSED", "no.such_key");
    expect("refused_set", "XTIOND_ERR_REFUSED", "classify.threshold");
    expect("empty_set", "XTIOND_ERR_ARGUMENT", "empty");
    expect("bad_utf8", "XTIOND_ERR_UTF8", "key is not UTF-8");
    assert_eq!(line("bad_config_out"), "bad_config_out NULL", "{text}");
    expect("zero_silence", "XTIOND_ERR_ARGUMENT", "silence_ms");
    expect("null_out", "XTIOND_ERR_NULL", "out is NULL");
    expect("bad_config", "XTIOND_ERR_CONFIG", "prefx");
    expect("not_running", "XTIOND_ERR_NOT_RUNNING", "nobody-here/");
    expect("config_zero", "XTIOND_ERR_CONFIG", "character device");
    expect("config_fifo", "XTIOND_ERR_CONFIG", "FIFO");
    let config_ms: f64 = line("config_ms")[10..].parse().unwrap();
    assert!(
        config_ms < 2000.0,
        "{config_ms} ms for /dev/zero and a FIFO"
    );
    expect("missing_root", "XTIOND_ERR_NOT_RUNNING", &ipc.prefix);
    expect("empty_root", "XTIOND_ERR_ARGUMENT", "ipc_root is empty");
    expect("status", "XTIOND_OK", "");
    assert!(
        !missing.exists(),
        "the client created {}",
        missing.display()
    );
    expect("status_0", "XTIOND_OK", "");
    expect("get_0", "XTIOND_ERR_ARGUMENT", "timeout_ms is 0");
    expect("set_0", "XTIOND_ERR_ARGUMENT", "nothing sent");
    expect("set_small_applied", "XTIOND_OK", "applied; reply");
    expect(
        "set_small_refused",
        "XTIOND_ERR_REFUSED",
        "classify.threshold",
    );
    expect("get_after", "XTIOND_OK", "");
    assert_eq!(line("threshold"), "threshold 0.61", "{text}");
    expect(
        "made_up",
        "XTIOND_ERR_HANDLE",
        "not a client of this library",
    );
    assert!(
        line("close_made_up").contains("not a client of this library"),
        "{text}"
    );
    expect("closed", "XTIOND_OK", "");
    expect("after_close", "XTIOND_ERR_HANDLE", "closed already");
    expect("wait_after_close", "XTIOND_ERR_HANDLE", "closed already");
    assert!(line("closed_twice").contains("closed already"), "{text}");
    daemon.kill9();
}
