//! `xtiond bench frame RECORDING`: what the output frame costs per frame. Each frame of the
//! recording is segmented once; then the output stage alone (the frame's camera→output pose,
//! and for every cluster its position, its axis-aligned box from all its points, and its yaw)
//! runs `--reps` times per frame in each of the camera, table and base frames. Reports
//! p50/p99 µs per frame and the cluster points moved.

use super::measure::nearest_rank;
use anyhow::Context as _;
use std::path::PathBuf;
use std::time::Instant;
use xtiond::config::{Config, OutputFrame};
use xtiond::daemon::output::OutputTransform;
use xtiond::formats::recording::RecordingReader;
use xtiond::pipeline::Segmenter;
use xtiond::RawFrame;

#[derive(clap::Args)]
pub struct Args {
    /// Recording (.xrec) whose frames are segmented once and then transformed.
    pub recording: PathBuf,
    /// Timed repetitions of each frame's transform.
    #[arg(long, default_value_t = 2000)]
    pub reps: usize,
    #[arg(long)]
    pub json: bool,
    /// Configuration and overrides (`output.base_from_camera` for the base frame).
    #[command(flatten)]
    pub cfg: super::args::ConfigArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    anyhow::ensure!(a.reps > 0, "--reps must be at least 1");
    let mut cfg: Config = a.cfg.load()?;
    if cfg.output.base_from_camera == Config::default().output.base_from_camera {
        // A rotation that is not the identity, so the base frame does the full work.
        cfg = cfg.with_set(
            "output.base_from_camera",
            "[0.4, -0.25, 0.9, 0.3, -0.6, 0.2, 0.7]",
        )?;
    }
    let mut seg = Segmenter::new(&cfg.segment)?;
    let mut rec = RecordingReader::open(&a.recording)?;
    let mut f = RawFrame::boxed_zeroed();
    let mut frames = Vec::new();
    while rec
        .read_frame_into(&mut f)
        .with_context(|| a.recording.display().to_string())?
        .is_some()
    {
        frames.push(seg.segment_frame(&f)?);
    }
    anyhow::ensure!(
        !frames.is_empty(),
        "{} has no frames",
        a.recording.display()
    );
    let points: usize = frames
        .iter()
        .map(|s| s.clusters.iter().map(|c| c.points.len()).sum::<usize>())
        .sum::<usize>()
        / frames.len();
    let objects: usize = frames.iter().map(|s| s.clusters.len()).sum::<usize>() / frames.len();
    let mut report = serde_json::Map::new();
    for frame in [OutputFrame::Camera, OutputFrame::Table, OutputFrame::Base] {
        cfg.output.frame = frame;
        let out = OutputTransform::new(&cfg)?;
        let mut times = Vec::with_capacity(a.reps * frames.len());
        for _ in 0..a.reps {
            for s in &frames {
                let t0 = Instant::now();
                let fp = out.resolve(s.plane);
                let mut acc = 0.0f32;
                for c in &s.clusters {
                    let (lo, hi) = fp.bounds(&c.points, (c.min, c.max));
                    let p = fp.position(c.centroid);
                    let y = fp.yaw(0.3, || xtiond::features::cph::fallback_up(&c.points));
                    acc += lo[2] + hi[0] + p[1] + y;
                }
                std::hint::black_box(acc);
                times.push(t0.elapsed().as_secs_f64() * 1e6);
            }
        }
        times.sort_by(|x, y| x.total_cmp(y));
        let (p50, p99) = (nearest_rank(&times, 0.5), nearest_rank(&times, 0.99));
        let name = format!("{frame:?}").to_lowercase();
        if !a.json {
            println!(
                "{name:>6}: p50 {p50:7.2} µs  p99 {p99:7.2} µs per frame ({objects} objects, {points} points)"
            );
        }
        report.insert(
            name,
            serde_json::json!({"p50_us": p50, "p99_us": p99, "objects": objects, "points": points}),
        );
    }
    if a.json {
        println!("{}", serde_json::Value::Object(report));
    }
    Ok(())
}
