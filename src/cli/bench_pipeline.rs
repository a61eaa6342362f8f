//! `xtiond bench pipeline RECORDING`: frame-in → detections-published latency (p50/p99) and
//! CPU per frame, running the real daemon at the recording's rate with a subscriber reading
//! every message over iceoryx2.

use super::measure::{cpu_seconds, nearest_rank};
use std::path::PathBuf;
use std::time::Duration;
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};

#[derive(clap::Args)]
pub struct PipelineArgs {
    /// Recording (.xrec) to play.
    pub recording: PathBuf,
    /// Classifier model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Frames to measure (after `--warmup`).
    #[arg(long, default_value_t = 300)]
    pub frames: u64,
    #[arg(long, default_value_t = 30)]
    pub warmup: u64,
    /// Play as fast as possible instead of at the recorded rate.
    #[arg(long)]
    pub fast: bool,
    #[arg(long)]
    pub json: bool,
    /// With the operator page on, and a page reading it as the page does (a picture when the
    /// last has arrived, at most 10 a second; detections 5 times a second).
    #[arg(long)]
    pub page: bool,
    /// Configuration and overrides (e.g. `--set segment.method=euclidean` to compare the two
    /// segmentation methods in one session).
    #[command(flatten)]
    pub cfg: super::segment::Params,
}

/// A page's requests, until `stop`: pictures back to back, detections at 5 Hz.
fn emulate_page(addr: std::net::SocketAddr, stop: &std::sync::atomic::AtomicBool) {
    use std::io::{Read, Write};
    let get = |path: &str| -> std::io::Result<usize> {
        let mut s = std::net::TcpStream::connect(addr)?;
        s.set_read_timeout(Some(Duration::from_secs(5)))?;
        write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n")?;
        let mut b = Vec::new();
        s.read_to_end(&mut b)?;
        Ok(b.len())
    };
    let mut last_det = std::time::Instant::now();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let asked = std::time::Instant::now();
        let _ = get("/api/frame.png");
        std::thread::sleep(Duration::from_millis(100).saturating_sub(asked.elapsed()));
        if last_det.elapsed() > Duration::from_millis(200) {
            let _ = get("/api/detections");
            last_det = std::time::Instant::now();
        }
    }
}

pub fn run(a: PipelineArgs) -> anyhow::Result<()> {
    let mut cfg: Config = a.cfg.build()?;
    cfg.camera.uri = a.recording.display().to_string();
    cfg.camera.realtime = !a.fast;
    cfg.camera.looping = true;
    cfg.classify.model = a.model.clone();
    let root = std::env::temp_dir().join(format!("xtiond-bench-{}", std::process::id()));
    cfg.ipc.root = Some(root.clone());
    cfg.ipc.prefix = "xtiond-bench".into();
    if a.page {
        cfg.ui.listen = Some("127.0.0.1:0".into());
    }
    let total = a.warmup + a.frames;
    let daemon = Daemon::start(
        cfg.clone(),
        Options {
            max_frames: Some(total),
            systemd: false,
        },
    )?;
    let (daemon, client) = super::run::client_beside(daemon)?;
    let page_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let page = daemon.ui_addr().map(|addr| {
        let stop = page_stop.clone();
        std::thread::spawn(move || emulate_page(addr, &stop))
    });
    let mut lat_ms = Vec::new();
    let mut seen = 0u64;
    let mut cpu0 = None;
    let mut wall0 = None;
    let mut idle = std::time::Instant::now();
    loop {
        match client.wait(Duration::from_millis(100))? {
            Some(d) => {
                idle = std::time::Instant::now();
                seen += 1;
                if seen == a.warmup {
                    cpu0 = Some(cpu_seconds());
                    wall0 = Some(std::time::Instant::now());
                }
                if seen > a.warmup {
                    lat_ms.push(d.latency_us as f64 / 1000.0);
                }
            }
            None if daemon.drained() && idle.elapsed() > Duration::from_millis(300) => break,
            None => {}
        }
    }
    let cpu = cpu_seconds() - cpu0.unwrap_or(0.0);
    let wall = wall0.map(|w| w.elapsed().as_secs_f64()).unwrap_or(0.0);
    page_stop.store(true, std::sync::atomic::Ordering::Relaxed);
    if let Some(p) = page {
        let _ = p.join();
    }
    let (page_pictures, (tap_mean_us, tap_max_us)) =
        (daemon.ui_scenes(), daemon.ui_scene_time_us());
    daemon.stop();
    let r = daemon.join()?;
    drop(client);
    let _ = std::fs::remove_dir_all(&root);
    lat_ms.sort_by(|x, y| x.total_cmp(y));
    let n = lat_ms.len().max(1) as f64;
    let out = serde_json::json!({
        "recording": a.recording.display().to_string(),
        "realtime": !a.fast,
        "frames_measured": lat_ms.len(),
        "latency_ms": {"p50": nearest_rank(&lat_ms, 0.5), "p99": nearest_rank(&lat_ms, 0.99), "max": lat_ms.last().copied().unwrap_or(f64::NAN)},
        "cpu_ms_per_frame": cpu * 1000.0 / n,
        "fps": lat_ms.len() as f64 / wall.max(1e-9),
        "frames_in": r.frames_in,
        "frames_processed": r.frames_processed,
        "frames_dropped_pipeline": r.frames_dropped_pipeline,
        "frames_failed": r.frames_failed,
        "frames_dropped_device": r.frames_dropped_device,
        "page": a.page.then(|| serde_json::json!({
            "pictures": page_pictures,
            "pipeline_us_per_picture": {"mean": tap_mean_us, "max": tap_max_us},
        })),
    });
    if a.json {
        println!("{out}");
    } else {
        println!(
            "pipeline: {} frames, latency p50 {:.2} ms, p99 {:.2} ms, CPU {:.2} ms/frame (whole process), {:.1} fps, dropped {} (pipeline) {} (failed)",
            lat_ms.len(),
            nearest_rank(&lat_ms, 0.5),
            nearest_rank(&lat_ms, 0.99),
            cpu * 1000.0 / n,
            lat_ms.len() as f64 / wall.max(1e-9),
            r.frames_dropped_pipeline,
            r.frames_failed
        );
        if a.page {
            println!(
                "page: {page_pictures} pictures; the pipeline thread spent {tap_mean_us:.0} µs mean, {tap_max_us:.0} µs max per picture handed over"
            );
        }
    }
    Ok(())
}
