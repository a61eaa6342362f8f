//! `xtiond snapshot`: one annotated picture of what the daemon sees (each detected object's
//! pixels tinted, its box, a label with class, probability, position and yaw).
//!
//! - `--recording REC --frame I`: frame I (0 = first) of a recording through the daemon's own
//!   stages (segmentation, classifier `--model`, tracker), the last `--passes` frames ending at
//!   I fused as the daemon would have fused them.
//! - Without a recording: the next frame a running daemon publishes and the detections it
//!   publishes for it (matched by sequence number). Its pixels come from segmenting that frame
//!   again here with the daemon's live parameters (deterministic, so the same clusters; the
//!   detections carry each cluster's box, which pairs them).

use anyhow::{bail, Context};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use xtiond::config::Config;
use xtiond::daemon::worker::Stages;
use xtiond::draw::Scene;
use xtiond::formats::recording::RecordingReader;
use xtiond::pipeline::{Segmenter, ViewTables};
use xtiond::RawFrame;
use xtiond_client::client::{label_name_in, Client};
use xtiond_client::transport::detections::Detections;
use xtiond_client::transport::frames::FrameSubscriber;

#[derive(clap::Args)]
pub struct Args {
    /// Take the frame from this recording (.xrec) instead of a running daemon; --config and
    /// --set then give the parameters (without it, only their `[ipc]` section counts).
    #[arg(long, requires = "frame")]
    pub recording: Option<PathBuf>,
    /// With --recording: the frame (0 = the first).
    #[arg(long, requires = "recording")]
    pub frame: Option<u64>,
    /// With --recording: frames ending at --frame that go through the tracker, so the
    /// probability fuses this many passes (1 = the frame alone).
    #[arg(long, default_value_t = 1, requires = "recording")]
    pub passes: u64,
    /// With --recording: classifier model (overrides the config's classify.model).
    #[arg(long, requires = "recording")]
    pub model: Option<PathBuf>,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the frame's detections as `watch --json` does.
    #[arg(long)]
    pub json: bool,
    /// Without --recording: give up after this many seconds without a matching frame.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// `--config` / `--set`: with --recording the parameters (the defaults otherwise); without
    /// it only their `[ipc]` section, with --prefix / --ipc-root: where the daemon is.
    #[command(flatten)]
    pub daemon: super::args::DaemonArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let scene = match (&a.recording, a.frame) {
        (Some(rec), Some(i)) => from_recording(&a, rec, i)?,
        _ => from_daemon(&a)?,
    };
    let drawn = scene.draw();
    drawn.image.write_png(&a.output)?;
    let d = &scene.detections;
    if a.json {
        // As `watch --json`, with where each object's label was drawn ([x0, y0, x1, y1] pixels
        // inclusive, null: none) and this frame's top classes (for an unclassified object:
        // what it was torn between).
        let j = scene.objects_json(&drawn);
        println!("{j}");
    } else {
        let list: Vec<String> = d
            .objects()
            .iter()
            .map(|o| {
                format!(
                    "#{} {} {:.2}",
                    o.track_id,
                    label_name_in(&scene.labels, o.label_id),
                    o.probability
                )
            })
            .collect();
        println!(
            "{}: frame {}, {} object{}{}{}",
            a.output.display(),
            scene.frame_index,
            d.num_objects,
            if d.num_objects == 1 { "" } else { "s" },
            if list.is_empty() { "" } else { ": " },
            list.join(", ")
        );
    }
    Ok(())
}

/// The parameters a recording's frame goes through: `--config`, `--set`, then `--model`.
pub fn config(a: &Args) -> anyhow::Result<Config> {
    let mut cfg = a.daemon.cfg.load()?;
    if let Some(m) = &a.model {
        cfg.classify.model = Some(m.clone());
    }
    cfg.validate()?;
    Ok(cfg)
}

fn from_recording(a: &Args, path: &PathBuf, frame: u64) -> anyhow::Result<Scene> {
    let cfg = config(a)?;
    if a.passes == 0 {
        bail!("--passes must be at least 1");
    }
    let mut stages = Stages::new(&cfg)?;
    let mut rec = RecordingReader::open(path)?;
    let first = frame.saturating_sub(a.passes - 1);
    let mut f = RawFrame::boxed_zeroed();
    for k in 0..=frame {
        if rec.read_frame_into(&mut f)?.is_none() {
            bail!(
                "{} has {k} frames; --frame {frame} is past its end",
                path.display()
            );
        }
        if k < first {
            continue;
        }
        f.header.sequence = k;
        let now = xtiond_client::frame::mono_now_ns();
        f.header.grab_mono_ns = now;
        f.header.grab_time_ns = xtiond_client::frame::wall_now_ns();
        let (seg, tracks) = stages
            .process(&f)
            .with_context(|| format!("{} frame {k}", path.display()))?;
        if k == frame {
            let mut d = Detections::default();
            stages.fill(&f, &seg, &tracks, &mut d);
            let view = stages.view(&f).context("the frame's view")?;
            let mut scene = Scene::new(&view, &seg.clusters, &d, &stages.label_names());
            scene.top_classes = stages.top_classes(&tracks);
            return Ok(scene);
        }
    }
    unreachable!("the loop returns at k == frame")
}

/// Copy a shared-memory frame (header and the valid pixels) to the heap.
fn copy_frame(src: &RawFrame) -> Box<RawFrame> {
    let mut f = RawFrame::boxed_zeroed();
    f.header = src.header;
    let (d, c) = (src.depth().len(), src.color().len());
    f.depth[..d].copy_from_slice(src.depth());
    f.color[..c].copy_from_slice(src.color());
    f
}

fn from_daemon(a: &Args) -> anyhow::Result<Scene> {
    let ipc = a.daemon.resolve()?;
    let timeout = Duration::from_secs_f64(a.timeout.max(0.1));
    let client = Client::builder(&ipc)
        .wait_for_daemon(timeout.min(Duration::from_secs(5)))
        .connect()?;
    let frames = FrameSubscriber::open(&ipc, &format!("xtiond-snapshot-{}", std::process::id()))?;
    // The daemon's parameters in force, to find the same clusters in the frame.
    let text = client
        .get(None, Duration::from_secs(3))
        .context("reading the daemon's configuration")?;
    let cfg = Config::from_toml_str(&text).context("the daemon's configuration")?;
    // The daemon's stages find the same clusters and give each this frame's top classes
    // (what an unclassified object was torn between); without its model, the clusters only.
    let mut stages = match Stages::new(&cfg) {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("warning: the daemon's model does not load here ({e}): no top classes");
            None
        }
    };
    let mut seg = Segmenter::new(&cfg.segment)?;
    let mut tables = ViewTables::default();
    let deadline = Instant::now() + timeout;
    let mut held: std::collections::VecDeque<Box<RawFrame>> = Default::default();
    loop {
        if let Some(s) = frames.receive_timeout(Duration::from_millis(50))? {
            held.push_back(copy_frame(s.payload()));
            if held.len() > 8 {
                held.pop_front();
            }
        }
        while let Some(d) = client.wait(Duration::ZERO)? {
            if let Some(f) = held.iter().find(|f| f.header.sequence == d.sequence) {
                let labels = client.labels();
                let what = || format!("segmenting frame {}", f.header.index);
                let view = tables.view(f).with_context(what)?;
                let (clusters, top) = match stages.as_mut() {
                    Some(st) => {
                        let (s, _) = st.process(f).with_context(what)?;
                        (s.clusters, st.cluster_top_classes(3))
                    }
                    None => (
                        seg.segment_view(&view).with_context(what)?.clusters,
                        Vec::new(),
                    ),
                };
                let mut scene = Scene::new(&view, &clusters, &d, &labels);
                scene.top_classes = scene
                    .match_clusters()
                    .into_iter()
                    .map(|m| m.and_then(|j| top.get(j).cloned()).unwrap_or_default())
                    .collect();
                return Ok(scene);
            }
        }
        if Instant::now() > deadline {
            bail!(
                "no frame with its detections from the daemon (prefix `{}`) within {:.1} s: is \
                 its camera streaming? (`xtiond status`)",
                ipc.prefix,
                timeout.as_secs_f64()
            );
        }
    }
}
