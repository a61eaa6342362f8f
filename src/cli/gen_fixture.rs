//! `xtiond gen-fixture [-o fixtures/]`: the synthetic tabletop recording and its ground truth.
use std::path::PathBuf;
use xtiond::synth::{self, SynthConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(short, long, default_value = "fixtures")]
    output: PathBuf,
    /// File stem: writes STEM.xrec, STEM.truth.json and STEM.labels (default: the scene's
    /// name).
    #[arg(long)]
    name: Option<String>,
    /// Scene: `table` (the demo's five objects), a case of touching objects (`touching`,
    /// `stacked`, `book`, `leaning`), `clutter` (seventeen small objects, a busy view), or one
    /// failure kind of the segmentation's cues (`big_boxes`, `jars`, `mugs`, `side_by_side`,
    /// `two_tone`, `occluded`, `foot`, `behind`; docs/segmentation.md).
    #[arg(long, default_value = "table")]
    scene: String,
    /// Random seed (the committed fixture uses the default).
    #[arg(long)]
    seed: Option<u64>,
    /// Number of frames (independent noise each).
    #[arg(long)]
    frames: Option<usize>,
    /// Instead of the recording: write a labelled training set of segmented object clouds
    /// (DIR/<object>/<n>.pcd) from `--scenes` shuffled scenes, for training the demo model.
    #[arg(long, value_name = "DIR")]
    training: Option<PathBuf>,
    #[arg(long, default_value_t = 40)]
    scenes: u32,
    /// Instead of the recording: a recording of this object of the scene alone, turning on
    /// the table (`OUTPUT/<name>.xrec`, `--poses` frames), for `xtiond capture`. Repeatable.
    #[arg(long, value_name = "OBJECT")]
    single: Vec<String>,
    /// With --single: frames (turntable steps of 360°/poses) per recording.
    #[arg(long, default_value_t = 12)]
    poses: u32,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut cfg = SynthConfig::scene(&a.scene)?;
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if let Some(n) = a.frames {
        cfg.frames = n;
    }
    if !a.single.is_empty() {
        for name in &a.single {
            let p = synth::write_single_object(&cfg, name, a.poses, &a.output)?;
            let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            println!("{} ({} poses, {len} bytes)", p.display(), a.poses);
        }
        return Ok(());
    }
    if let Some(dir) = &a.training {
        for (name, n) in synth::write_training_set(&cfg, a.scenes, dir)? {
            println!("{}/{name}: {n} clouds", dir.display());
        }
        return Ok(());
    }
    let name = a.name.as_deref().unwrap_or(&a.scene);
    let files = synth::write_fixture(&a.output, name, &cfg)?;
    for p in [&files.recording, &files.truth, &files.labels] {
        let len = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        println!("{} ({len} bytes)", p.display());
    }
    Ok(())
}
