//! `xtiond get` with one key, several keys, and unknown keys, against a daemon in this process
//! (its own iceoryx2 root and prefix), through the real binary.

use crate::common;
use crate::common::Answered;

use common::OutputWithin;
use std::process::Command;
use std::time::Duration;
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};

fn xtiond(cfg: &Config, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(args)
        .arg("--prefix")
        .arg(&cfg.ipc.prefix)
        .arg("--ipc-root")
        .arg(cfg.ipc.root.as_ref().unwrap())
        .output_within(30)
        .unwrap()
}

#[test]
fn get_takes_several_keys_from_one_configuration_version() {
    let (ipc, _dir) = common::isolated_ipc("get");
    let mut cfg = Config {
        ipc,
        ..Config::default()
    };
    cfg.camera.uri = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/table.xrec").into();
    let daemon = Daemon::start(cfg.clone(), Options::default()).unwrap();
    let client = common::connected(&cfg.ipc, 5);
    let (ok, _) = client
        .set(
            &[
                "segment.voxel_leaf=0.004".into(),
                "classify.threshold=0.6".into(),
            ],
            Duration::from_secs(5),
        )
        .answered();
    assert!(ok);

    // One key: the bare value, as before.
    let o = xtiond(&cfg, &["get", "segment.voxel_leaf"]);
    common::assert_ok(&o, "xtiond get");
    assert_eq!(String::from_utf8_lossy(&o.stdout), "0.004\n");

    // Several: `key = value` lines in the order asked, values as `get KEY` prints them.
    let o = xtiond(
        &cfg,
        &[
            "get",
            "classify.threshold",
            "segment.voxel_leaf",
            "segment.crop_min",
            "segment.plane_mode",
        ],
    );
    common::assert_ok(&o, "xtiond get");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        "classify.threshold = 0.6\nsegment.voxel_leaf = 0.004\nsegment.crop_min = [-0.4, -0.6, 0.2]\nsegment.plane_mode = \"multi\"\n"
    );

    // Unknown keys: exit 1, every unknown key named, nothing printed.
    let o = xtiond(
        &cfg,
        &["get", "segment.voxel_leaf", "segment.voxel_leef", "nope"],
    );
    assert!(!o.status.success());
    assert!(
        o.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unknown config keys `segment.voxel_leef`, `nope`"),
        "{err}"
    );
    daemon.stop();
    daemon.join().unwrap();
}
