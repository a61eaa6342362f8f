//! `xtiond status`: the health of a running daemon.

use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub daemon: super::args::DaemonArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let ipc = a.daemon.resolve()?;
    let node = xtiond_client::transport::client_node(
        &ipc,
        &format!("xtiond-status-{}", std::process::id()),
        xtiond_client::transport::status::SERVICE,
    )?;
    let s = xtiond_client::client::read_status(&node, &ipc, Duration::from_secs(3))?;
    if a.json {
        println!("{}", s.to_json());
    } else {
        println!("device      {} — {:?}", s.device_name(), s.state());
        println!(
            "uptime      {:.1} s (pid {})",
            s.uptime_ms as f64 / 1000.0,
            s.pid
        );
        println!(
            "frames      {} in, {} processed, {:.1}/{:.1} fps",
            s.frames_in, s.frames_processed, s.fps_in, s.fps_out
        );
        println!(
            "dropped     {} in the pipeline queue, {} failed, {} by the device; {} stalls, {} reconnects",
            s.frames_dropped_pipeline, s.frames_failed, s.frames_dropped_device, s.stalls, s.reconnects
        );
        println!(
            "latency     p50 {:.2} ms, p99 {:.2} ms (last second)",
            s.latency_p50_us as f64 / 1000.0,
            s.latency_p99_us as f64 / 1000.0
        );
        println!(
            "copies      {} per frame (driver → shared memory)",
            s.copies_per_frame
        );
        use xtiond_client::transport::status::open_world;
        println!(
            "model       {}",
            match s.open_world {
                open_world::OPEN =>
                    "open world: objects unlike its training data are published as unknown",
                open_world::CLOSED =>
                    "no unknown-object hypothesis: an object it was not taught may be named",
                _ => "none loaded: objects are not named",
            }
        );
        if !s.model_sha256_hex().is_empty() {
            println!("model file  sha256 {}", s.model_sha256_hex());
        }
        if !s.pose_model_sha256_hex().is_empty() {
            println!("pose model  sha256 {}", s.pose_model_sha256_hex());
        }
        if s.pipeline_stuck != 0 {
            println!("pipeline    STUCK: the camera streams, no frame processed (watchdog pings stopped)");
        }
        if !s.last_error().is_empty() {
            println!("last error  {}", s.last_error());
        }
    }
    Ok(())
}
