//! `xtiond record`: record N frame pairs from a camera to an OpenNI2 `.oni` file (through
//! OpenNI2's own recorder) or to this project's `.xrec` recording format.
//!
//! Note: OpenNI2 cannot play back `.oni` recordings of its `Dummy` test device (the recorder
//! writes the cropping record only for streams that report cropping, and the file player drops
//! every frame without it); see `docs/openni.md`. Record the Dummy device to `.xrec` instead.
use anyhow::Context as _;
use std::path::PathBuf;
use xtiond::camera::openni_camera::OpenNiCamera;
use xtiond::config::CameraConfig;
use xtiond::formats::recording::{CreationInfo, RecordingHeader, RecordingWriter};
use xtiond_client::frame::RawFrame;

#[derive(clap::Args)]
pub struct Args {
    /// The camera (for `.oni` output an OpenNI2 device or `.oni` file, not an `.xrec`).
    #[command(flatten)]
    pub camera: super::args::TakeArgs,
    /// Output file: `*.oni` (OpenNI2 recorder) or `*.xrec` (xtiond recording).
    #[arg(long, short = 'o')]
    pub output: PathBuf,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    a.camera.take.count()?;
    let ext = a
        .output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let cfg = a.camera.camera_config(true);
    let n = match ext.as_str() {
        "oni" => record_oni(&a, &cfg)?,
        "xrec" => record_xrec(&a, &cfg)?,
        _ => anyhow::bail!(
            "output '{}': the file name must end in .oni or .xrec",
            a.output.display()
        ),
    };
    let size = std::fs::metadata(&a.output).map(|m| m.len()).unwrap_or(0);
    eprintln!(
        "recorded {n} frame pairs from '{}' to {} ({size} bytes)",
        a.camera.device.uri(),
        a.output.display()
    );
    Ok(())
}

fn record_oni(a: &Args, cfg: &CameraConfig) -> anyhow::Result<u64> {
    anyhow::ensure!(
        xtiond::config::fake_uri(a.camera.device.uri()).is_none(),
        "an .xrec recording cannot be recorded to .oni (OpenNI2 records OpenNI2 devices only)"
    );
    let mut cam = OpenNiCamera::open(a.camera.device.uri(), cfg)
        .with_context(|| format!("cannot open camera '{}'", a.camera.device.uri()))?;
    // The error names the file and why.
    let mut rec = cam.start_recording(&a.output)?;
    let mut frame = RawFrame::boxed_zeroed();
    let mut n = 0;
    while n < a.camera.take.frames && a.camera.take.grab(&mut cam, &mut frame, n)? {
        n += 1;
    }
    rec.stop();
    drop(rec);
    drop(cam);
    Ok(n)
}

fn record_xrec(a: &Args, cfg: &CameraConfig) -> anyhow::Result<u64> {
    let mut cam = super::args::open_camera(cfg)?;
    let info = cam.info().clone();
    let mut frame = RawFrame::boxed_zeroed();
    // The first pair tells the flags that hold for the recording.
    if !a.camera.take.grab(&mut *cam, &mut frame, 0)? {
        anyhow::bail!("camera '{}' delivered no frames", a.camera.device.uri());
    }
    let header = RecordingHeader {
        device: info.name.clone(),
        depth_width: frame.header.depth_width,
        depth_height: frame.header.depth_height,
        color_width: frame.header.color_width,
        color_height: frame.header.color_height,
        intrinsics: frame.header.intrinsics,
        fps: info.fps,
        flags: frame.header.flags,
        created: CreationInfo {
            by: format!("xtiond {} record", env!("CARGO_PKG_VERSION")),
            unix_time_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
            source: if a.camera.device.uri().is_empty() {
                "first OpenNI2 device".into()
            } else {
                a.camera.device.uri().to_string()
            },
        },
    };
    let mut w = RecordingWriter::create(&a.output, &header)
        .with_context(|| format!("cannot create {}", a.output.display()))?;
    w.write_frame(&frame)?;
    let mut n = 1;
    while n < a.camera.take.frames && a.camera.take.grab(&mut *cam, &mut frame, n)? {
        w.write_frame(&frame)
            .with_context(|| format!("writing frame {} to {}", n + 1, a.output.display()))?;
        n += 1;
    }
    w.finish()
        .with_context(|| format!("finishing {}", a.output.display()))?;
    Ok(n)
}
