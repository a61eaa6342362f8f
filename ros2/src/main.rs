//! `xtiond-ros2`: the ROS 2 bridge (see the crate's documentation), and `xtiond-ros2 bench`.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use xtiond::config::Config;

/// Log filter by default. RustDDS warns many times a second about readers it has no
/// locators for when restricted to some networks (`ros2.networks`), about every message
/// longer than 1500 bytes (a frame's markers are), and about multicast groups it cannot
/// join or leave on loopback (an error at every stop), which says nothing (the bridge checks
/// `ros2.networks` itself); ros2-client warns at every start that ROS_DISTRO is unset (the
/// bridge logs the distribution it speaks).
const DEFAULT_LOG: &str = "info,rustdds=warn,rustdds::rtps::writer=error,\
                           rustdds::network::udp_sender=error,rustdds::network::udp_listener=off,\
                           ros2_client=warn,ros2_client::distributions=error";

#[derive(Parser)]
#[command(
    name = "xtiond-ros2",
    version,
    about = "Publish xtiond's detections, markers, transforms and status on ROS 2 (DDS)",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    /// Log filter (tracing EnvFilter syntax).
    #[arg(long, global = true, env = "XTIOND_LOG", default_value = DEFAULT_LOG)]
    log: String,
    #[command(flatten)]
    run: RunArgs,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Measure the bridge: latency from the daemon's publish to a Cyclone DDS reader, its CPU
    /// and memory (runs a daemon on the demo recording, the bridge and the reader).
    Bench(xtiond_ros2::bench::Args),
}

/// The daemon's configuration file, as every `xtiond` subcommand reads it.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct RunArgs {
    /// The daemon's configuration file (TOML): its [ipc] (where the daemon is), [output]
    /// (base → camera) and [ros2] sections are used.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Override one parameter by its full key, `section.key=value` (e.g. `--set
    /// ros2.domain_id=3`). Repeatable; applied in order, after --config.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// The daemon's service prefix (overrides `ipc.prefix`; `xtiond@SERIAL` uses
    /// `xtiond-SERIAL`).
    #[arg(long)]
    prefix: Option<String>,
    /// iceoryx2 root directory (overrides `ipc.root`).
    #[arg(long, value_name = "DIR")]
    ipc_root: Option<PathBuf>,
    /// The ROS 2 namespace (overrides `ros2.namespace`).
    #[arg(long)]
    namespace: Option<String>,
}

impl RunArgs {
    /// The file (or the defaults), every `--set`, then the flags; validated.
    fn load(&self) -> anyhow::Result<Config> {
        let mut cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        }
        .with_sets(&self.set)?;
        if let Some(p) = &self.prefix {
            cfg.ipc.prefix = p.clone();
        }
        if let Some(r) = &self.ipc_root {
            cfg.ipc.root = Some(r.clone());
        }
        if let Some(n) = &self.namespace {
            cfg.ros2.namespace = n.clone();
        }
        cfg.validate()?;
        // The domain from ROS_DOMAIN_ID is checked now, like the file's.
        cfg.ros2.domain()?;
        Ok(cfg)
    }
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

fn main() {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_new(&cli.log).unwrap_or_else(|_| DEFAULT_LOG.into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let result = match cli.command {
        Some(Command::Bench(a)) => xtiond_ros2::bench::run(a),
        None => run(&cli.run),
    };
    if let Err(e) = result {
        eprintln!("xtiond-ros2: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(a: &RunArgs) -> anyhow::Result<()> {
    let cfg = a.load()?;
    install_signal_handlers();
    xtiond_ros2::bridge::run(&cfg, &|| STOP.load(Ordering::SeqCst)).context("the ROS 2 bridge")
}
