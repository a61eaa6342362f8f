//! `xtiond gen-fixture`: write the synthetic table recording and its ground truth.

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output directory (writes table.xrec and table.truth.json).
    #[arg(short, long, default_value = "fixtures")]
    pub output: PathBuf,
    #[arg(long, default_value_t = 20261213)]
    pub seed: u64,
    #[arg(long, default_value_t = 6)]
    pub frames: u32,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    std::fs::create_dir_all(&a.output)?;
    let rec = a.output.join("table.xrec");
    let truth =
        xtiond::synth::write_fixture(&xtiond::synth::Scene::table(), a.seed, a.frames, &rec)?;
    let tp = a.output.join("table.truth.json");
    std::fs::write(&tp, serde_json::to_string_pretty(&truth)? + "\n")?;
    eprintln!(
        "wrote {} ({} bytes) and {}",
        rec.display(),
        std::fs::metadata(&rec)?.len(),
        tp.display()
    );
    Ok(())
}
