//! Helpers shared by the integration tests.
#![allow(dead_code)]

use xtiond::config::IpcConfig;

/// An iceoryx2 setup of its own (root directory and prefix), so tests run in parallel.
pub fn isolated_ipc(tag: &str) -> (IpcConfig, tempfile::TempDir) {
    let dir = tempfile::Builder::new()
        .prefix(&format!("xtiond-{tag}-"))
        .tempdir()
        .unwrap();
    let cfg = IpcConfig {
        prefix: format!("t{}-{tag}", std::process::id()),
        root: Some(dir.path().to_path_buf()),
        ..IpcConfig::default()
    };
    (cfg, dir)
}
