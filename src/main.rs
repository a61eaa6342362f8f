//! The `xtiond` command line: the daemon, its clients and its tools. Each subcommand lives in
//! `src/cli/<name>.rs`; this file only parses and dispatches. `anyhow` lives here, at the edge.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "xtiond",
    version,
    about = "Depth-camera object detection daemon (OpenNI2 + iceoryx2)"
)]
struct Cli {
    /// Log filter (tracing EnvFilter syntax), e.g. `info`, `xtiond=debug`.
    #[arg(long, global = true, env = "XTIOND_LOG", default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the daemon.
    Run(cli::run::Args),
    /// Run the daemon on the bundled recording with a client printing live detections.
    Demo(cli::demo::Args),
    /// Print detections published by a running daemon.
    Watch(cli::watch::Args),
    /// Open a device, read N frame pairs and report what came.
    Probe(cli::probe::Args),
    /// Record frames from a device to an .xrec recording or an .oni file.
    Record(cli::record::Args),
    /// Turn organized PCD frames into a recording.
    Import(cli::import::Args),
    /// Write the synthetic fixture recordings (and their ground truth).
    GenFixture(cli::gen_fixture::Args),
    /// Segment PCD frames or recordings.
    Segment(cli::segment::Args),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(cli::bench::Command),
    /// Train a classifier.
    Train(Box<cli::train::Args>),
    /// Evaluate a classifier.
    Eval(cli::eval::Args),
    /// Read parameters of a running daemon.
    Get(cli::control::GetArgs),
    /// Change parameters of a running daemon.
    Set(cli::control::SetArgs),
    /// Status and health of a running daemon.
    Status(cli::status::Args),
    /// Draw what the daemon sees (objects tinted, boxed, labelled) into a PNG.
    Snapshot(cli::snapshot::Args),
    /// Calibration helpers (`calibrate table`: the support plane and the table frame).
    #[command(subcommand)]
    Calibrate(cli::calibrate::Command),
    /// Teach a new object: save its classification cloud from several views (DIR/LABEL/*.pcd).
    Capture(cli::capture::Args),
}

fn main() {
    cli::pipe::install();
    let cli = Cli::parse();
    xtiond::logging::init(&cli.log);
    xtiond::daemon::iceoryx_log::install();
    let result = match cli.command {
        Command::Run(a) => cli::run::run(a),
        Command::Demo(a) => cli::demo::run(a),
        Command::Watch(a) => cli::watch::run(a),
        Command::Probe(a) => cli::probe::run(a),
        Command::Record(a) => cli::record::run(a),
        Command::Import(a) => cli::import::run(a),
        Command::GenFixture(a) => cli::gen_fixture::run(a),
        Command::Segment(a) => cli::segment::run(a),
        Command::Bench(c) => cli::bench::run(c),
        Command::Train(a) => cli::train::run(*a),
        Command::Eval(a) => cli::eval::run(a),
        Command::Get(a) => cli::control::get(a),
        Command::Set(a) => cli::control::set(a),
        Command::Status(a) => cli::status::run(a),
        Command::Snapshot(a) => cli::snapshot::run(a),
        Command::Capture(a) => cli::capture::run(a),
        Command::Calibrate(c) => cli::calibrate::run(c),
    };
    if let Err(e) = result {
        if cli::pipe::is_broken_pipe(&e) {
            // The reader went away (`| head`): nothing more to say, and nothing went wrong.
            std::process::exit(0);
        }
        // Escaped as the log is: the error may quote a value from outside (a path).
        eprintln!(
            "xtiond: error: {}",
            xtiond::logging::escape_controls(&error_line(&e))
        );
        std::process::exit(1);
    }
}

/// The error and its causes on one line, like `{:#}`, but a cause whose text the line already
/// holds is left out: the library's errors spell out their cause, which is also their source.
fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(text.trim()) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}
