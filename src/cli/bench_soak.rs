//! `xtiond bench soak REC [--model M] --minutes M [--json]`: the whole daemon (grab thread
//! decoding the recording at its recorded rate, pipeline thread, supervisor) and a client in
//! this process reading every detections message over iceoryx2, for M minutes after a
//! warm-up. It prints one JSON object:
//! `{"minutes","frames","dropped","rss_start_kb","rss_end_kb","rss_max_kb","cpu_percent",
//! "latency_p50_ms","latency_p99_ms", ...}`:
//!
//! - `frames`: detections published in the measured span; `dropped`: frames lost in that span
//!   (pipeline queue + device); `failed` and `corrupt` beside them;
//! - `rss_*_kb`: the process's resident set (`VmRSS`) at the end of the warm-up, at the end,
//!   and the largest seen (sampled once a second); `rss_anon_kb` and `rss_shmem_kb`: its
//!   private part (heap, stacks) and its shared-memory part at the start and the end;
//!   `rss_per_minute_kb`: `VmRSS` at the start and after every minute;
//! - `cpu_percent`: the whole process's CPU time (user + system) over wall time in the
//!   measured span, in percent of one core;
//! - `latency_*_ms`: grab → detections published, from every message in the span;
//! - `cpu_threads_percent`: the same CPU split by thread (`grab`: reading and decoding the
//!   recording into shared memory; `pipeline`: segmentation, classification, tracking,
//!   publishing; `supervisor`; `main`: the client), from `/proc/self/task`;
//! - `cpu_ms_per_frame`: decode, segmentation, and classification (features + classifier
//!   on every cluster) measured apart after the soak, on the same recording, in this thread
//!   (thread CPU time per frame), so the pipeline thread's share can be told apart;
//! - `load_average`: the machine's 1-minute load at the start and the end (a shared machine).

use super::measure::{cpu_seconds, nearest_rank};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use xtiond::config::Config;
use xtiond::daemon::thread_cpu_ns;
use xtiond::daemon::{Daemon, Options};

#[derive(clap::Args)]
pub struct Args {
    /// Recording (.xrec) to replay at its recorded rate, looping.
    pub recording: PathBuf,
    /// Classifier model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Minutes to measure (after the warm-up).
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// Seconds of warm-up before measuring (model loaded, shared memory touched).
    #[arg(long, default_value_t = 20.0)]
    pub warmup_s: f64,
    /// Print the JSON object only (otherwise also a line of text on stderr).
    #[arg(long)]
    pub json: bool,
}

/// One field of /proc/self/status in kB (0 if absent).
fn status_kb(field: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// Resident set size, kB (`VmRSS` in /proc/self/status).
fn rss_kb() -> u64 {
    status_kb("VmRSS:")
}

/// The resident set split into its private heap and stacks (`RssAnon`) and the shared
/// memory pages (`RssShmem`: iceoryx2's sample pools, counted once a slot is first touched).
fn rss_split_kb() -> (u64, u64) {
    (status_kb("RssAnon:"), status_kb("RssShmem:"))
}

/// CPU seconds of each of this process's threads, by thread name (`/proc/self/task/*/stat`).
fn thread_cpu() -> Vec<(String, f64)> {
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // "tid (comm) state ..." — comm may hold spaces; fields after ')' from 3 on.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let name = stat[open + 1..close].to_string();
        let f: Vec<&str> = stat[close + 2..].split_whitespace().collect();
        // utime, stime: fields 14, 15 of stat = 11, 12 after the state (field 3).
        let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        out.push((name, (ticks(11) + ticks(12)) / hz));
    }
    out
}

/// Group thread CPU into grab / pipeline / supervisor / main / other.
fn by_role(threads: &[(String, f64)]) -> [(&'static str, f64); 5] {
    let mut r = [
        ("grab", 0.0),
        ("pipeline", 0.0),
        ("supervisor", 0.0),
        ("main", 0.0),
        ("other", 0.0),
    ];
    for (name, s) in threads {
        let i = match name.as_str() {
            "xtiond-grab" => 0,
            "xtiond-pipeline" => 1,
            n if n.starts_with("xtiond-supervis") => 2,
            "xtiond" => 3,
            _ => 4,
        };
        r[i].1 += s;
    }
    r
}

fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}

/// Decode, segmentation, classification, each measured apart on `passes` loops of the
/// recording: thread CPU ms per frame.
fn stage_costs(cfg: &Config, recording: &Path, passes: usize) -> anyhow::Result<[f64; 3]> {
    let mut reader = xtiond::formats::recording::RecordingReader::open(recording)?;
    // The frames (at most 64) for the pipeline stages, decoded untimed.
    let mut frames = Vec::new();
    loop {
        let mut f = xtiond::RawFrame::boxed_zeroed();
        if frames.len() == 64 || reader.read_frame_into(&mut f)?.is_none() {
            break;
        }
        frames.push(f);
    }
    // Decoding into one frame whose pages are already there, like the grab thread's loaned
    // shared-memory samples.
    let mut scratch = xtiond::RawFrame::boxed_zeroed();
    let t = thread_cpu_ns();
    let mut decoded = 0u64;
    for _ in 0..passes {
        reader.rewind()?;
        while reader.read_frame_into(&mut scratch)?.is_some() {
            decoded += 1;
        }
    }
    let decode = (thread_cpu_ns() - t) as f64 / 1e6 / decoded.max(1) as f64;
    let mut stages = xtiond::daemon::worker::Stages::new(cfg)?;
    let n = (frames.len() * passes).max(1) as f64;
    let mut segs = Vec::new();
    let t = thread_cpu_ns();
    for _ in 0..passes {
        segs.clear();
        for f in &frames {
            segs.push(stages.segmenter.segment_frame(f)?);
        }
    }
    let segment = (thread_cpu_ns() - t) as f64 / 1e6 / n;
    // Features + classifier (and the pose model, if any) on every cluster, as the pipeline
    // thread runs them.
    let t = thread_cpu_ns();
    for _ in 0..passes {
        for seg in &segs {
            let up = seg.plane.map(|p| [p[0], p[1], p[2]]);
            for c in &seg.clusters {
                if let Some(m) = &stages.classifier {
                    std::hint::black_box(m.predict(&c.points, &c.colors, up));
                }
                if let Some(m) = &stages.pose {
                    std::hint::black_box(m.predict(&c.points, &c.colors, up));
                }
            }
        }
    }
    let classify = (thread_cpu_ns() - t) as f64 / 1e6 / n;
    Ok([decode, segment, classify])
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if !a.recording.exists() {
        anyhow::bail!("recording {} not found", a.recording.display());
    }
    let mut cfg = Config::default();
    cfg.camera.uri = a.recording.display().to_string();
    cfg.camera.realtime = true;
    cfg.camera.looping = true;
    cfg.classify.model = a.model.clone();
    let root = std::env::temp_dir().join(format!("xtiond-soak-{}", std::process::id()));
    cfg.ipc.root = Some(root.clone());
    cfg.ipc.prefix = "xtiond-soak".into();
    let load_start = load_average();
    let daemon = Daemon::start(cfg.clone(), Options::default())?;
    let (daemon, client) = super::run::client_beside(daemon)?;
    let started = Instant::now();
    let warmup = Duration::from_secs_f64(a.warmup_s.max(0.0));
    let span = Duration::from_secs_f64(a.minutes.max(0.0) * 60.0);
    super::run::install_signal_handlers();
    // Warm-up: read and discard.
    while started.elapsed() < warmup && !super::run::stop_requested() {
        let _ = client.wait(Duration::from_millis(100))?;
    }
    // the latency buffer is written once before the start is measured, so that its pages
    // (8 bytes a frame) do not show up as growth of the daemon
    let mut lat_ms: Vec<f64> = vec![1.0; (span.as_secs_f64() * 31.0) as usize + 64];
    lat_ms.clear();
    let r0 = daemon.report();
    let cpu0 = cpu_seconds();
    let threads0 = thread_cpu();
    let rss_start = rss_kb();
    let split_start = rss_split_kb();
    let mut rss_max = rss_start;
    // one sample a minute (and at the start), to tell a leak (steady growth) from pools
    // being touched for the first time (steps that stop)
    let mut rss_series = vec![rss_start];
    let t0 = Instant::now();
    let mut last_sample = t0;
    let mut last_minute = t0;
    while t0.elapsed() < span && !super::run::stop_requested() {
        if let Some(d) = client.wait(Duration::from_millis(100))? {
            lat_ms.push(d.latency_us as f64 / 1000.0);
        }
        if last_sample.elapsed() >= Duration::from_secs(1) {
            last_sample = Instant::now();
            rss_max = rss_max.max(rss_kb());
        }
        if last_minute.elapsed() >= Duration::from_secs(60) {
            last_minute = Instant::now();
            rss_series.push(rss_kb());
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu0;
    let threads1 = thread_cpu();
    let rss_end = rss_kb();
    let split_end = rss_split_kb();
    rss_max = rss_max.max(rss_end);
    let r1 = daemon.report();
    daemon.stop();
    daemon.join()?;
    drop(client);
    let _ = std::fs::remove_dir_all(&root);
    let load_end = load_average();
    // Thread CPU over the span, by role, in percent of one core.
    let before = by_role(&threads0);
    let after = by_role(&threads1);
    let mut roles = serde_json::Map::new();
    for ((name, s1), (_, s0)) in after.iter().zip(before.iter()) {
        roles.insert(
            (*name).into(),
            serde_json::json!(((s1 - s0) / wall.max(1e-9) * 1000.0).round() / 10.0),
        );
    }
    let [decode, segment, classify] = stage_costs(&cfg, &a.recording, 5)?;
    lat_ms.sort_by(|x, y| x.total_cmp(y));
    let out = serde_json::json!({
        "minutes": wall / 60.0,
        "frames": r1.frames_processed - r0.frames_processed,
        "dropped": (r1.frames_dropped_pipeline - r0.frames_dropped_pipeline)
            + (r1.frames_dropped_device - r0.frames_dropped_device),
        "failed": r1.frames_failed - r0.frames_failed,
        "corrupt": r1.frames_corrupt - r0.frames_corrupt,
        "rss_start_kb": rss_start,
        "rss_end_kb": rss_end,
        "rss_max_kb": rss_max,
        "rss_anon_kb": [split_start.0, split_end.0],
        "rss_shmem_kb": [split_start.1, split_end.1],
        "rss_per_minute_kb": rss_series,
        "cpu_percent": (cpu / wall.max(1e-9) * 1000.0).round() / 10.0,
        "latency_p50_ms": nearest_rank(&lat_ms, 0.5),
        "latency_p99_ms": nearest_rank(&lat_ms, 0.99),
        "cpu_threads_percent": roles,
        "cpu_ms_per_frame": {"decode": decode, "segment": segment, "classify": classify},
        "recording": a.recording.display().to_string(),
        "model": a.model.as_ref().map(|m| m.display().to_string()),
        "warmup_s": warmup.as_secs_f64(),
        "load_average": [load_start, load_end],
    });
    println!("{out}");
    if !a.json {
        eprintln!(
            "soak: {:.1} min, {} frames, {} dropped, RSS {} -> {} kB (max {}), CPU {:.1} % of a core, latency p50 {:.2} ms p99 {:.2} ms",
            wall / 60.0,
            out["frames"],
            out["dropped"],
            rss_start,
            rss_end,
            rss_max,
            cpu / wall.max(1e-9) * 100.0,
            nearest_rank(&lat_ms, 0.5),
            nearest_rank(&lat_ms, 0.99)
        );
    }
    Ok(())
}
