//! `xtiond-ros2` refuses, at start and before it touches the network, a configuration that
//! ROS 2 (or DDS) would refuse: the error names the key. Runs the real binary.

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The bridge with `args` (and `env`), which must exit within 10 s. Kept on loopback
/// (`--set` of `ros2.networks` after those of `args`) and away from any daemon, should it
/// ever accept what it is given.
fn bridge(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut all: Vec<&str> = args.to_vec();
    all.extend(["--set", "ros2.networks=[\"127.0.0.1\"]"]);
    exits(&all, env)
}

/// The bridge with exactly `args` (and `--prefix` of no daemon), which must exit within 10 s.
fn exits(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_xtiond-ros2"))
        .args(args)
        .arg("--prefix")
        .arg(format!("none-such-{}", std::process::id()))
        .env_remove("ROS_DOMAIN_ID")
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("xtiond-ros2 {args:?} still running after 10 s (it should have refused)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn refused(args: &[&str], env: &[(&str, &str)], key: &str, why: &str) {
    let out = bridge(args, env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} was accepted: {err}");
    assert!(
        err.contains(&format!("`{key}`")) && err.contains(why),
        "{args:?}: the error should name `{key}` and say {why:?}: {err}"
    );
    assert_eq!(err.lines().count(), 1, "one line: {err}");
}

#[test]
fn names_domains_and_frame_ids_ros2_would_refuse_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let file = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    // A configuration file of one table each, and the key its refusal names.
    for (name, text, key, why) in [
        (
            "ns.toml",
            "[ros2]\nnamespace = \"2nd-camera\"\n",
            "ros2.namespace",
            "ROS 2 names hold only",
        ),
        (
            "topic.toml",
            "[ros2]\nmarkers_topic = \"markers//boxes\"\n",
            "ros2.markers_topic",
            "empty part",
        ),
        (
            "frame.toml",
            "[ros2.frame_id]\nbase = \"base link\"\n",
            "ros2.frame_id.base",
            "no spaces",
        ),
    ] {
        refused(&["--config", &file(name, text)], &[], key, why);
    }
    let unknown = file("unknown.toml", "[ros2]\ndomain = 3\n");
    refused(&["--config", &unknown], &[], "domain", "unknown field");
    refused(
        &["--set", "ros2.domain_id=233"],
        &[],
        "ros2.domain_id",
        "must be in 0..=232 (the DDS domains ROS 2 allows), got 233",
    );
    refused(
        &["--set", "ros2.networks=[\"10.0.0.300\"]"],
        &[],
        "ros2.networks",
        "not an IPv4 address",
    );
    refused(&["--namespace", "cam 1"], &[], "ros2.namespace", "' '");
    refused(
        &[],
        &[("ROS_DOMAIN_ID", "500")],
        "ROS_DOMAIN_ID (environment; ros2.domain_id is unset)",
        "got `500`",
    );
}

#[test]
fn a_network_address_of_another_machine_is_refused() {
    // Not through `bridge`: its loopback --set would replace the address under test. Refused
    // before any DDS participant exists, so nothing is sent.
    let out = exits(
        &[
            "--set",
            "ros2.networks=[\"192.0.2.1\"]",
            "--set",
            "ros2.domain_id=231",
        ],
        &[],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("ros2.networks: 192.0.2.1 is not an address of this machine"),
        "{err}"
    );
}
