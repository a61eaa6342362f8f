//! `xtiond gen-fixture [-o fixtures/]`: the synthetic tabletop recording and its ground truth.
use std::path::PathBuf;
use xtiond::synth::{self, SynthConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(short, long, default_value = "fixtures")]
    output: PathBuf,
    /// File stem: writes STEM.xrec, STEM.truth.json and STEM.labels.
    #[arg(long, default_value = "table")]
    name: String,
    /// Random seed (the committed fixture uses the default).
    #[arg(long)]
    seed: Option<u64>,
    /// Number of frames (independent noise each).
    #[arg(long)]
    frames: Option<usize>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut cfg = SynthConfig::default();
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if let Some(n) = a.frames {
        cfg.frames = n;
    }
    let files = synth::write_fixture(&a.output, &a.name, &cfg)?;
    for p in [&files.recording, &files.truth, &files.labels] {
        let len = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        println!("{} ({len} bytes)", p.display());
    }
    Ok(())
}
