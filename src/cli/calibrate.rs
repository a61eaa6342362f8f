//! `xtiond calibrate table`: the support plane and the table↔camera transforms, averaged over
//! N frames of the camera (the daemon's own segmentation finds the plane in each), printed
//! and, with `-o`, written as JSON.
//!
//! The table frame is the one `output.frame = "table"` publishes in (docs/ipc.md, "Output
//! frames"). `camera_from_table` maps table points into the camera frame; composed with a
//! hand-eye result it gives `output.base_from_camera` when the base is defined relative to
//! the table (README, "Output frames").

use anyhow::Context as _;
use std::path::PathBuf;
use xtiond::geometry::pose::{mean_plane, table_from_camera, Pose};
use xtiond::pipeline::Segmenter;
use xtiond_client::frame::RawFrame;

#[derive(clap::Subcommand)]
pub enum Command {
    /// The support plane and table→camera transform averaged over --frames frames.
    Table(TableArgs),
}

#[derive(clap::Args)]
pub struct TableArgs {
    /// The camera (default: the configuration's camera.uri).
    #[arg(long, short = 'd', value_name = "URI")]
    pub device: Option<String>,
    #[command(flatten)]
    pub take: super::args::FramesArgs,
    /// Write the result (JSON) to this file as well.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Parameters (the segmentation's find the plane; `[camera]` opens the camera).
    #[command(flatten)]
    pub cfg: super::args::ConfigArgs,
}

pub fn run(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Table(a) => table(a),
    }
}

/// `[tx, ty, tz, qx, qy, qz, qw]` of a pose, as `output.base_from_camera` takes it.
fn seven(p: &Pose) -> [f64; 7] {
    let q = p.quaternion();
    [
        p.t[0] as f64,
        p.t[1] as f64,
        p.t[2] as f64,
        q[0],
        q[1],
        q[2],
        q[3],
    ]
}

fn table(a: TableArgs) -> anyhow::Result<()> {
    let frames = a.take.count()?;
    let cfg = a.cfg.load()?;
    let uri = a.device.clone().unwrap_or_else(|| cfg.camera.uri.clone());
    let cam_cfg = xtiond::config::CameraConfig {
        uri: uri.clone(),
        realtime: false,
        looping: false,
        ..cfg.camera.clone()
    };
    let mut cam = super::args::open_camera(&cam_cfg)?;
    let mut seg = Segmenter::new(&cfg.segment)?;
    let mut frame = RawFrame::boxed_zeroed();
    let (mut planes, mut without, mut taken) = (Vec::new(), 0u64, 0u64);
    while taken < frames {
        if !a.take.grab(cam.as_mut(), &mut frame, taken)? {
            break;
        }
        taken += 1;
        let s = seg
            .segment_frame(&frame)
            .with_context(|| format!("segmenting frame {}", frame.header.index))?;
        match s.plane {
            Some(p) => planes.push(p),
            None => without += 1,
        }
    }
    if taken < frames {
        println!("'{uri}' ended after {taken} of the {frames} frames asked for");
    }
    let Some(m) = mean_plane(&planes) else {
        anyhow::bail!(
            "no support plane in any of the {taken} frames from '{uri}' (is the table in view, \
             within the crop box, segment.organized.crop_min/crop_max?)"
        );
    };
    let table = table_from_camera(m.plane).context("the mean plane has no normal")?;
    let camera_from_table = table.inverse();
    let json = serde_json::json!({
        "source": uri,
        "frames": taken,
        "frames_without_plane": without,
        "plane": m.plane,
        "normal_rms_deg": m.normal_rms_deg,
        "distance_std_m": m.distance_std_m,
        "camera_height_m": m.plane[3],
        "camera_from_table": seven(&camera_from_table),
        "table_from_camera": seven(&table),
        "camera_from_table_3x4": camera_from_table.to_rows(),
    });
    let p = &m.plane;
    let c = seven(&camera_from_table);
    let t = seven(&table);
    println!(
        "support plane over {} of {taken} frames ({without} without one): \
         {:+.5} x {:+.5} y {:+.5} z {:+.5} = 0 (normal spread {:.3}°, distance spread {:.1} mm)",
        m.count,
        p[0],
        p[1],
        p[2],
        p[3],
        m.normal_rms_deg,
        m.distance_std_m * 1000.0
    );
    println!("camera height above the table: {:.4} m", p[3]);
    println!(
        "camera_from_table [tx, ty, tz, qx, qy, qz, qw] = [{:.5}, {:.5}, {:.5}, {:.6}, {:.6}, {:.6}, {:.6}]",
        c[0], c[1], c[2], c[3], c[4], c[5], c[6]
    );
    println!(
        "table_from_camera [tx, ty, tz, qx, qy, qz, qw] = [{:.5}, {:.5}, {:.5}, {:.6}, {:.6}, {:.6}, {:.6}]",
        t[0], t[1], t[2], t[3], t[4], t[5], t[6]
    );
    if let Some(out) = &a.output {
        std::fs::write(out, format!("{}\n", serde_json::to_string_pretty(&json)?))
            .with_context(|| format!("writing {}", out.display()))?;
        println!("written to {}", out.display());
    }
    Ok(())
}
