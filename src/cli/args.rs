//! The arguments several subcommands share, defined once so that each means the same
//! everywhere:
//!
//! - [`ConfigArgs`]: `--config FILE` and `--set KEY=VALUE`. A key is always the full dotted
//!   key of the configuration file, `xtiond get` and `xtiond set` (`segment.plane_mode`,
//!   `segment.organized.stride`, `classify.threshold`, `ipc.prefix`); a bare `plane_mode` is
//!   refused with the full key it may mean. The sets apply in order after the file.
//! - [`IpcArgs`]: `--prefix` and `--ipc-root`, where a daemon's services are (they override
//!   `ipc.prefix` and `ipc.root`).
//! - [`DeviceArgs`]: `--device URI`, the camera (overrides `camera.uri`), and [`FramesArgs`]:
//!   how many frame pairs to take from it; [`TakeArgs`], both.
//!
//! A subcommand's own flags (`--model`, `--device`, ...) apply after `--set`, so they win
//! where both name the same key.

use anyhow::Context;
use std::path::PathBuf;
use std::time::Duration;
use xtiond::camera::{self, Camera, CameraError};
use xtiond::config::{CameraConfig, Config, IpcConfig};
use xtiond_client::frame::RawFrame;

/// Where the parameters come from.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ConfigArgs {
    /// Configuration file (TOML, as config/xtiond.toml); the built-in defaults for the keys it
    /// leaves out.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one parameter: its full key as in the file, `section.key=value` (e.g.
    /// `--set segment.plane_mode=single`, `--set segment.organized.stride=1`). Repeatable;
    /// applied in order, after --config.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// The file (or the defaults) with every `--set` applied, validated.
    pub fn load(&self) -> anyhow::Result<Config> {
        let cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        apply_sets(cfg, &self.set)
    }
}

/// `cfg` with each `KEY=VALUE` of `sets` applied in order (each validated;
/// [`Config::with_sets`]).
pub fn apply_sets(cfg: Config, sets: &[String]) -> anyhow::Result<Config> {
    Ok(cfg.with_sets(sets)?)
}

/// Where a daemon's services are (the daemon's `[ipc]` section, overridden here).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct IpcArgs {
    /// Service prefix (overrides `ipc.prefix`; the template unit `xtiond@SERIAL` gives each
    /// camera its own).
    #[arg(long)]
    pub prefix: Option<String>,
    /// iceoryx2 root directory (overrides `ipc.root`).
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<PathBuf>,
}

impl IpcArgs {
    /// Apply the overrides to `ipc`.
    pub fn apply(&self, ipc: &mut IpcConfig) {
        if let Some(p) = &self.prefix {
            ipc.prefix = p.clone();
        }
        if let Some(r) = &self.ipc_root {
            ipc.root = Some(r.clone());
        }
    }
}

/// The configuration's `[ipc]` section (`--config`, `--set`) with `--prefix` / `--ipc-root`:
/// where a running daemon is, for its clients.
#[derive(clap::Args, Clone, Debug, Default)]
#[command(next_help_heading = "Where the daemon is (the [ipc] section of --config / --set)")]
pub struct DaemonArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

impl DaemonArgs {
    pub fn resolve(&self) -> anyhow::Result<IpcConfig> {
        let mut ipc = self.cfg.load()?.ipc;
        self.ipc.apply(&mut ipc);
        Ok(ipc)
    }
}

/// The camera.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DeviceArgs {
    /// Camera URI: "" = the first OpenNI2 device, `Dummy` (OpenNI2's test driver), a USB URI,
    /// an `.oni` file (OpenNI2's player) or an `.xrec` recording (the fake device; faults
    /// injected as `REC.xrec?disconnect_every=N&...`). Overrides `camera.uri`.
    #[arg(long, short = 'd', value_name = "URI")]
    pub device: Option<String>,
}

impl DeviceArgs {
    /// The URI given ("" = the first OpenNI2 device when none is).
    pub fn uri(&self) -> &str {
        self.device.as_deref().unwrap_or("")
    }
}

/// How many frame pairs to take from a camera, and how long to wait for each.
#[derive(clap::Args, Clone, Debug)]
pub struct FramesArgs {
    /// Frame pairs to take.
    #[arg(long, short = 'n', default_value_t = 30)]
    pub frames: u64,
    /// Per-frame timeout, milliseconds.
    #[arg(long, default_value_t = 2000)]
    pub timeout_ms: u64,
}

impl FramesArgs {
    /// `--frames`, refused when 0.
    pub fn count(&self) -> anyhow::Result<u64> {
        anyhow::ensure!(self.frames > 0, "--frames must be at least 1");
        Ok(self.frames)
    }

    /// Grab pair `n + 1` of `--frames` into `frame`: `Ok(false)` at the end of a recording, an
    /// error saying which pair otherwise.
    pub fn grab(&self, cam: &mut dyn Camera, frame: &mut RawFrame, n: u64) -> anyhow::Result<bool> {
        let timeout = Duration::from_millis(self.timeout_ms.max(1));
        match cam.grab(frame, timeout) {
            Ok(()) => Ok(true),
            Err(CameraError::EndOfStream) => Ok(false),
            Err(e) => {
                Err(e).with_context(|| format!("grabbing frame {} of {}", n + 1, self.frames))
            }
        }
    }
}

/// A camera and how many frame pairs to take from it.
#[derive(clap::Args, Clone, Debug)]
pub struct TakeArgs {
    #[command(flatten)]
    pub device: DeviceArgs,
    #[command(flatten)]
    pub take: FramesArgs,
}

impl TakeArgs {
    /// The built-in camera settings for `--device`, a recording played once: at its own rate
    /// when `realtime`, else as fast as it is read.
    pub fn camera_config(&self, realtime: bool) -> CameraConfig {
        CameraConfig {
            uri: self.device.uri().to_string(),
            realtime,
            looping: false,
            ..CameraConfig::default()
        }
    }
}

/// The camera `cfg.uri` names, opened with `cfg` ([`camera::open`]); the error names it.
pub fn open_camera(cfg: &CameraConfig) -> anyhow::Result<Box<dyn Camera>> {
    camera::open(&cfg.uri, cfg).with_context(|| format!("cannot open camera '{}'", cfg.uri))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn parse(args: &[&str]) -> crate::Command {
        let mut v = vec!["xtiond"];
        v.extend_from_slice(args);
        crate::Cli::try_parse_from(v)
            .unwrap_or_else(|e| panic!("{args:?}: {e}"))
            .command
    }

    /// Each subcommand that takes `--config` / `--set`, with what else it needs.
    const HEADS: [&[&str]; 10] = [
        &["run"],
        &["segment", "x.pcd"],
        &["bench", "segment", "x.pcd"],
        &["bench", "pipeline", "x.xrec"],
        &["capture", "--label", "l", "--out", "o"],
        &[
            "snapshot",
            "--recording",
            "r.xrec",
            "--frame",
            "0",
            "-o",
            "s.png",
        ],
        &["watch"],
        &["status"],
        &["get"],
        &["set", "classify.threshold=0.5"],
    ];

    /// The configuration subcommand `head` builds with `common` arguments (the clients, which
    /// read only `[ipc]`: the defaults with that section), and whether it is a client.
    fn config_of(head: &[&str], common: &[&str]) -> (anyhow::Result<Config>, bool) {
        let mut v: Vec<&str> = head.to_vec();
        v.extend_from_slice(common);
        let client = |ipc: anyhow::Result<IpcConfig>| {
            let cfg = ipc.map(|ipc| Config {
                ipc,
                ..Config::default()
            });
            (cfg, true)
        };
        use crate::cli::{bench, capture, run, snapshot};
        match parse(&v) {
            crate::Command::Run(a) => (run::load_config(&a), false),
            crate::Command::Segment(a) => (a.cfg.build(), false),
            crate::Command::Bench(bench::Command::Segment(a)) => (a.cfg.build(), false),
            crate::Command::Bench(bench::Command::Pipeline(a)) => (a.cfg.build(), false),
            crate::Command::Capture(a) => (capture::config(&a), false),
            crate::Command::Snapshot(a) => (snapshot::config(&a), false),
            crate::Command::Watch(a) => client(a.daemon.resolve()),
            crate::Command::Status(a) => client(a.daemon.resolve()),
            crate::Command::Get(a) => client(a.daemon.resolve()),
            crate::Command::Set(a) => client(a.daemon.resolve()),
            _ => unreachable!("{head:?}"),
        }
    }

    #[test]
    fn the_same_set_gives_the_same_config_in_every_subcommand() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("x.toml");
        std::fs::write(
            &file,
            "[segment]\nplane_mode = \"single\"\n[ipc]\nprefix = \"from-file\"\n",
        )
        .unwrap();
        let file = file.to_str().unwrap();
        let common = [
            "--config",
            file,
            "--set",
            "segment.organized.stride=1",
            "--set",
            "classify.threshold=0.7",
            "--set",
            "ipc.prefix=from-set",
            "--set",
            "segment.voxel_leaf = 0.004",
        ];
        let mut want = Config::default();
        want.segment.plane_mode = xtiond::config::PlaneMode::Single;
        want.segment.organized.stride = 1;
        want.classify.threshold = 0.7;
        want.segment.voxel_leaf = 0.004;
        want.ipc.prefix = "from-set".into();
        for head in HEADS {
            let (got, client) = config_of(head, &common);
            let got = got.unwrap_or_else(|e| panic!("{head:?}: {e:#}"));
            assert_eq!(got.ipc, want.ipc, "{head:?}");
            if !client {
                assert_eq!(got, want, "{head:?}");
            }
        }
        // The subcommands' own flags win over --set.
        if let crate::Command::Run(a) = parse(&[
            "run",
            "--set",
            "ipc.prefix=a",
            "--prefix",
            "b",
            "--set",
            "camera.uri=x.xrec",
            "--device",
            "Dummy",
        ]) {
            let c = crate::cli::run::load_config(&a).unwrap();
            assert_eq!(
                (c.ipc.prefix.as_str(), c.camera.uri.as_str()),
                ("b", "Dummy")
            );
        } else {
            unreachable!()
        }
    }

    #[test]
    fn a_bare_key_is_refused_with_the_full_key_everywhere() {
        let want = "unknown config key `plane_mode` (--set takes the full key: \
                    `segment.plane_mode`)";
        for head in HEADS {
            let (got, _) = config_of(head, &["--set", "plane_mode=single"]);
            assert_eq!(format!("{:#}", got.unwrap_err()), want, "{head:?}");
        }
        // Any section's key; a misspelt full key gets no hint.
        let e = apply_sets(Config::default(), &["uri=Dummy".into()]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown config key `uri` (--set takes the full key: `camera.uri`)"
        );
        let e = apply_sets(Config::default(), &["segment.nope=1".into()]).unwrap_err();
        assert_eq!(e.to_string(), "unknown config key `segment.nope`");
        // An optional key that is unset can be set like any other.
        let c = apply_sets(Config::default(), &["classify.model=m.json".into()]).unwrap();
        assert_eq!(c.classify.model, Some(PathBuf::from("m.json")));
        let e = apply_sets(Config::default(), &["nope".into()]).unwrap_err();
        assert_eq!(e.to_string(), "--set needs KEY=VALUE, got `nope`");
    }
}
