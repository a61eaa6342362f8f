//! The systemd units (`systemd/xtiond.service`, `systemd/xtiond@.service`, and the ROS 2
//! bridge's `xtiond-ros2.service`, `xtiond-ros2@.service`): they pass
//! `systemd-analyze verify`, `systemd-analyze security` rates them at most 4.0, and the
//! sandbox they declare lets the daemon work: traced with strace while it streams from
//! OpenNI2's Dummy device and from the fixture recording (with a client), the daemon makes no
//! system call outside `SystemCallFilter=@system-service ~@privileged`, no writable+executable
//! mapping (`MemoryDenyWriteExecute=yes`), no namespace (`RestrictNamespaces=yes`) and no
//! socket outside `RestrictAddressFamilies=AF_UNIX AF_NETLINK`. (This machine has no systemd
//! running, so the unit itself cannot be started here; the tracing checks what it would
//! forbid.) The bridge is traced the same way against its own unit's filter (no
//! `@resources`, `AF_INET` allowed for DDS). Tests skip, saying so, without systemd-analyze
//! or strace.

use crate::common;

use common::OutputWithin;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

const UNITS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/systemd");

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The units, copied with ExecStart pointing at the binary under test instead of the
/// package's /usr/bin/xtiond (verify checks that the executable exists; the bridge's binary
/// is beside the daemon's); the templates as instances.
fn units(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for (file, as_name, exec) in [
        ("xtiond.service", "xtiond.service", "xtiond run"),
        ("xtiond@.service", "xtiond@1207240044.service", "xtiond run"),
        (
            "xtiond-ros2.service",
            "xtiond-ros2.service",
            "xtiond-ros2 --config",
        ),
        (
            "xtiond-ros2@.service",
            "xtiond-ros2@1207240044.service",
            "xtiond-ros2 --config",
        ),
    ] {
        let text = std::fs::read_to_string(Path::new(UNITS).join(file)).unwrap();
        assert!(
            text.contains(&format!("ExecStart=/usr/bin/{exec}")),
            "{file}"
        );
        let p = dir.join(as_name);
        std::fs::write(
            &p,
            text.replace("/usr/bin/xtiond", env!("CARGO_BIN_EXE_xtiond")),
        )
        .unwrap();
        out.push(p);
    }
    out
}

#[test]
fn units_verify_and_rate_at_most_4() {
    if !have("systemd-analyze") {
        println!("SKIP: systemd-analyze not found");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for unit in units(dir.path()) {
        let out = Command::new("systemd-analyze")
            .args(["verify", "--man=no"])
            .arg(&unit)
            .output_within(60)
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success() && err.trim().is_empty(),
            "{}: {err}",
            unit.display()
        );
        let out = Command::new("systemd-analyze")
            .args(["security", "--offline=true"])
            .arg(&unit)
            .output_within(60)
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string()
            + &String::from_utf8_lossy(&out.stderr);
        let score: f64 = text
            .lines()
            .find_map(|l| l.split("Overall exposure level for ").nth(1))
            .and_then(|l| l.split(": ").nth(1))
            .and_then(|l| l.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no score in {text}"));
        println!("{}: exposure {score}", unit.display());
        assert!(score <= 4.0, "{}: {score}\n{text}", unit.display());
    }
    // The template gives each camera its serial and its own prefix.
    let t = std::fs::read_to_string(Path::new(UNITS).join("xtiond@.service")).unwrap();
    assert!(t.contains("--config /etc/xtiond/%i.toml --serial %i --prefix xtiond-%i"));
    // Its bridge reads the same file, finds it at that prefix, starts after it.
    let b = std::fs::read_to_string(Path::new(UNITS).join("xtiond-ros2@.service")).unwrap();
    assert!(b.contains("--config /etc/xtiond/%i.toml --prefix xtiond-%i --namespace xtiond_%i"));
    assert!(b.contains("After=xtiond@%i.service"));
}

/// Expand a systemd syscall group (recursively) into syscall names.
fn expand(group: &str, seen: &mut BTreeSet<String>) -> BTreeSet<String> {
    let out = Command::new("systemd-analyze")
        .args(["syscall-filter", group])
        .output()
        .unwrap();
    let mut set = BTreeSet::new();
    for line in String::from_utf8_lossy(&out.stdout).lines().skip(1) {
        let name = line.trim();
        if name.is_empty() || name.starts_with('#') {
            continue;
        }
        if name.starts_with('@') {
            if seen.insert(name.to_string()) {
                set.extend(expand(name, seen));
            }
        } else {
            set.insert(name.to_string());
        }
    }
    set
}

/// The system calls an strace log (`-f`: "PID name(args) = result") shows, leaving out
/// process `skip`'s, and what the units forbid besides the filter: writable+executable
/// memory, new namespaces, sockets of a family not in `families`.
fn calls(text: &str, families: &[&str], skip: Option<&str>) -> (BTreeSet<String>, Vec<String>) {
    let mut used = BTreeSet::new();
    let mut problems = Vec::new();
    for line in text.lines() {
        let Some((pid, rest)) = line.split_once(' ') else {
            continue;
        };
        if Some(pid) == skip {
            continue;
        }
        let Some((name, args)) = rest.trim_start().split_once('(') else {
            continue;
        };
        if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') || name.is_empty() {
            continue;
        }
        used.insert(name.to_string());
        let wx = args.contains("PROT_WRITE") && args.contains("PROT_EXEC");
        if (name == "mmap" && wx) || (name == "mprotect" && args.contains("PROT_EXEC")) {
            problems.push(format!("W+X memory: {line}"));
        }
        if (name == "unshare" || name.starts_with("clone")) && args.contains("CLONE_NEW") {
            problems.push(format!("namespace: {line}"));
        }
        if name == "socket" && !families.iter().any(|f| args.starts_with(f)) {
            problems.push(format!("address family: {line}"));
        }
    }
    (used, problems)
}

/// Whether systemd-analyze and strace are here to check a sandbox with (saying SKIP if not).
fn sandbox_tools() -> bool {
    let found = have("systemd-analyze") && have("strace");
    if !found {
        println!("SKIP: systemd-analyze or strace not found");
    }
    found
}

/// The calls of `@system-service` outside the sets `refused`.
fn system_service_without(refused: &[&str]) -> BTreeSet<String> {
    let sys = expand("@system-service", &mut BTreeSet::new());
    let mut out = BTreeSet::new();
    for set in refused {
        out.extend(expand(set, &mut BTreeSet::new()));
    }
    sys.difference(&out).cloned().collect()
}

#[test]
fn the_sandbox_lets_the_daemon_work() {
    if !sandbox_tools() {
        return;
    }
    let allowed = system_service_without(&["@privileged"]);
    assert!(allowed.contains("read") && !allowed.contains("setuid") && allowed.len() > 200);
    let (ipc, dir) = common::isolated_ipc("sandbox");
    let trace = dir.path().join("trace");
    let fixture = format!("{}/fixtures/table.xrec", env!("CARGO_MANIFEST_DIR"));
    for (i, device) in ["Dummy", fixture.as_str()].iter().enumerate() {
        let t = dir.path().join(format!("trace{i}"));
        let out = Command::new("strace")
            .args(["-f", "-qq", "-o"])
            .arg(&t)
            .arg(env!("CARGO_BIN_EXE_xtiond"))
            .args([
                "run",
                "--device",
                device,
                "--frames",
                "40",
                "--prefix",
                &ipc.prefix,
            ])
            .env("XTIOND_LOG", "warn")
            .output_within(120)
            .unwrap();
        common::assert_ok(&out, "xtiond run");
        let mut all = std::fs::read_to_string(&t).unwrap();
        all.push('\n');
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&trace)
            .and_then(|mut f| std::io::Write::write_all(&mut f, all.as_bytes()))
            .unwrap();
    }
    let text = std::fs::read_to_string(&trace).unwrap();
    let (used, problems) = calls(&text, &["AF_UNIX", "AF_NETLINK"], None);
    // execve of the daemon itself happens before the unit's filter applies to it only in
    // strace's view (systemd execs it under the filter, which allows execve).
    let denied: Vec<&String> = used.difference(&allowed).collect();
    assert!(used.len() > 30, "{used:?}");
    assert!(
        denied.is_empty(),
        "system calls the unit's filter would refuse: {denied:?}"
    );
    assert!(problems.is_empty(), "{problems:#?}");
}

/// System calls of the bridge that its unit's filter (`@system-service ~@privileged
/// @resources`) would refuse, and sockets outside `AF_UNIX AF_INET AF_NETLINK`, traced while
/// it publishes a daemon's detections (the daemon runs untraced beside it).
#[test]
fn the_sandbox_lets_the_bridge_work() {
    if !sandbox_tools() {
        return;
    }
    let allowed = system_service_without(&["@privileged", "@resources"]);
    let s = super::ros2_bridge::Setup::new("sbx", 2, "");
    let _daemon = super::daemon_process::DaemonProcess::spawn(&s.config);
    let t = s.dir.path().join("trace");
    // `timeout` ends the bridge with SIGTERM, its way to stop; its own calls are left out.
    let out = Command::new("strace")
        .args(["-f", "-qq", "-o"])
        .arg(&t)
        .args(["timeout", "--signal=TERM", "6"])
        .arg(super::ros2_bridge::bridge_bin())
        .args(["--config", s.config.to_str().unwrap()])
        .output_within(60)
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("connected to the daemon"), "{err}");
    let text = std::fs::read_to_string(&t).unwrap();
    let timeout_pid = text.split_whitespace().next().unwrap().to_string();
    let (used, problems) = calls(
        &text,
        &["AF_UNIX", "AF_INET,", "AF_NETLINK"],
        Some(&timeout_pid),
    );
    let denied: Vec<&String> = used.difference(&allowed).collect();
    let sends = ["sendto", "sendmsg", "sendmmsg"]
        .iter()
        .any(|c| used.contains(*c));
    assert!(used.len() > 30 && sends, "{used:?}");
    assert!(
        denied.is_empty(),
        "system calls the bridge's unit would refuse: {denied:?}"
    );
    assert!(problems.is_empty(), "{problems:#?}");
}
