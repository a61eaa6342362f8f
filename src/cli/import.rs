//! `xtiond import FRAME.pcd... -o REC.xrec [--fps 30]`
use std::path::PathBuf;
use xtiond::formats::import::{self, ImportOptions};

#[derive(clap::Args)]
pub struct Args {
    /// Organized PCD frames (ascii, binary or binary_compressed), in playback order.
    #[arg(required = true)]
    frames: Vec<PathBuf>,
    /// Output recording (.xrec).
    #[arg(short, long)]
    output: PathBuf,
    /// Frame rate of the recording (timestamps are spaced 1/fps apart).
    #[arg(long, default_value_t = 30.0)]
    fps: f32,
    /// Device name stored in the header.
    #[arg(long, default_value = "imported PCD frames")]
    device: String,
    /// Do not write the label sidecar (REC.labels) even if the frames have labels.
    #[arg(long)]
    no_labels: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if !(a.fps.is_finite() && a.fps > 0.0 && a.fps <= 1000.0) {
        anyhow::bail!("--fps {} must be in (0, 1000]", a.fps);
    }
    let opts = ImportOptions {
        fps: a.fps,
        device: a.device,
        write_labels: !a.no_labels,
        ..ImportOptions::default()
    };
    let rep = import::import(&a.frames, &a.output, &opts)?;
    let k = rep.header.intrinsics;
    let size = std::fs::metadata(&rep.output).map(|m| m.len()).unwrap_or(0);
    println!(
        "{}: {} frames {}x{}, fx={:.2} fy={:.2} cx={:.2} cy={:.2}, {} bytes",
        rep.output.display(),
        rep.frames.len(),
        rep.header.depth_width,
        rep.header.depth_height,
        k.fx,
        k.fy,
        k.cx,
        k.cy,
        size
    );
    for f in &rep.frames {
        println!(
            "  {}: {} valid pixels, fit rms {:.3} px{}{}",
            f.file.display(),
            f.valid,
            f.fit.rms_px,
            if f.mirrored {
                ", mirrored y-up/z-negative"
            } else {
                ""
            },
            if f.labels.is_some() { ", labels" } else { "" }
        );
    }
    if let Some(l) = &rep.labels_file {
        println!("labels: {}", l.display());
    }
    Ok(())
}
