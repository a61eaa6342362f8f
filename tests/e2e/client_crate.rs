//! The client crate as a controller's author gets it: its dependency tree has none of the
//! daemon's heavy or system-library crates (OpenNI2's bindings, bindgen/libclang beyond
//! iceoryx2's own build scripts, linfa, plotters), and the hello-controller example prints a
//! running daemon's detections with their label names.

use crate::common;

use super::daemon_process::{model_classes, spawn_demo};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::Command;

const FORBIDDEN: &[&str] = &["bindgen", "clang-sys", "openni2-sys", "linfa", "plotters"];

/// `cargo tree -p xtiond-client` with the given edge kinds: (depth, crate name) per line.
fn tree(edges: &str, invert: Option<&str>) -> Vec<(usize, String)> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args([
        "tree",
        "--offline",
        "--locked",
        "-p",
        "xtiond-client",
        "-e",
        edges,
        "--prefix",
        "depth",
        "--charset",
        "ascii",
    ]);
    if let Some(name) = invert {
        cmd.args(["-i", name]);
    }
    let out = cmd.output().expect("running cargo tree");
    common::assert_ok(&out, "cargo tree");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let digits = l.chars().take_while(char::is_ascii_digit).count();
            let depth = l[..digits].parse().ok()?;
            let name = l[digits..].split_whitespace().next()?.to_string();
            Some((depth, name))
        })
        .collect()
}

#[test]
fn client_dependency_tree_has_none_of_the_daemons_heavy_crates() {
    let normal = tree("normal", None);
    assert!(
        normal.iter().any(|(_, n)| n == "iceoryx2"),
        "the tree is not the client's: {normal:?}"
    );
    let names: BTreeSet<&str> = normal.iter().map(|(_, n)| n.as_str()).collect();
    for f in FORBIDDEN {
        assert!(
            !names.contains(f),
            "xtiond-client depends on {f}: {names:?}"
        );
    }
    eprintln!(
        "xtiond-client: {} crates (normal dependencies)",
        names.len()
    );
    // With build dependencies: iceoryx2's platform crates have bindgen (and so clang-sys) as
    // a build dependency, compiled but run only when building for QNX (no libclang needed on
    // Linux). Nothing else may bring them, and the rest stays out.
    let build = tree("normal,build", None);
    let names: BTreeSet<&str> = build.iter().map(|(_, n)| n.as_str()).collect();
    for f in ["openni2-sys", "linfa", "plotters"] {
        assert!(!names.contains(f), "xtiond-client builds {f}");
    }
    if names.contains("bindgen") {
        // `-i bindgen`: depth 1 are the crates that depend on it directly.
        let users: BTreeSet<String> = tree("normal,build", Some("bindgen"))
            .into_iter()
            .filter(|(d, _)| *d == 1)
            .map(|(_, n)| n)
            .collect();
        assert!(
            users.iter().all(|u| u.starts_with("iceoryx2-pal-")),
            "bindgen comes in through {users:?}"
        );
    }
}

/// The hello-controller as built by `cargo test`/`cargo build --examples` (it is also the
/// workspace's example `hello-controller`, so it compiles with every test run).
fn hello_controller() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let p = exe.parent()?.parent()?.join("examples/hello-controller");
    p.exists().then_some(p)
}

#[test]
fn hello_controller_prints_detections_with_label_names() {
    let Some(exe) = hello_controller() else {
        eprintln!(
            "SKIP: the hello-controller example is not built (`cargo test --workspace` builds \
             it; `cargo test --test e2e` alone does not)"
        );
        return;
    };
    let (ipc, _dir, _cfg, daemon) = spawn_demo("hello");
    use common::OutputWithin;
    let out = Command::new(exe)
        .args([
            "--prefix",
            &ipc.prefix,
            "--root",
            ipc.root.as_ref().unwrap().to_str().unwrap(),
            "--count",
            "40",
        ])
        .output_within(60)
        .unwrap();
    let text = common::ok_text(&out, "hello-controller");
    assert!(
        text.starts_with(&format!("daemon pid {} on ", daemon.pid())),
        "{text}"
    );
    assert_eq!(text.matches("objects").count(), 40, "{text}");
    let names = model_classes("demo.model.json");
    let mut labelled = 0;
    for line in text.lines().filter(|l| l.starts_with("  track")) {
        let label = line.split_whitespace().nth(2).unwrap();
        assert!(
            names.iter().any(|n| n == label) || label == "unclassified",
            "{line}"
        );
        labelled += 1;
    }
    assert!(labelled > 0, "no objects: {text}");
    daemon.kill9();
}
