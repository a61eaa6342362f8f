//! `xtiond capture --label NAME --out DIR [--views N] [--every K] [--device URI]`: teach the
//! daemon a new object with the sensor.
//!
//! The live (or recorded) scene goes through the daemon's own segmentation (its parameters:
//! `--config`, `--set`); a view is taken every K frames, or when the operator presses Enter
//! (a turntable, or turning the object by hand). A view needs exactly one object on the
//! surface: otherwise it says how many there are and writes nothing. The object's
//! classification cloud — the cloud the daemon classifies (`classify::cloud`: the cluster's own
//! pixels on the classifier's lattice, aligned with the table) — is saved as
//! `DIR/NAME/<n>.pcd`, numbered after the files already there, with its view angle, frame and
//! time in the header comment. Points are written in the table frame (z = the table normal,
//! x = the camera's x axis along the table, origin = the camera's foot on the table), as the
//! robot-frame training clouds of the datasets are, so that `xtiond train --data DIR` finds
//! their vertical axis; the classifier's features do not change under that rigid motion.

use anyhow::{bail, Context};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;
use xtiond::camera::CameraError;
use xtiond::classify::cloud;
use xtiond::config::{is_file_uri, Config};
use xtiond::formats::pcd::DataKind;
use xtiond::geometry::pointcloud::PointCloud;
use xtiond::pipeline::{FrameView, Segmenter, ViewTables};
use xtiond::RawFrame;

/// The classification cloud's lattice (the atwork training clouds' 2.5 mm; see
/// `classify::cloud`).
pub const DEFAULT_LEAF: f32 = 0.0025;

#[derive(clap::Args)]
pub struct Args {
    /// The object's class name (the sub-folder of --out).
    #[arg(long)]
    pub label: String,
    /// The training folder: views are saved in OUT/LABEL/.
    #[arg(long = "out", value_name = "DIR")]
    pub out: PathBuf,
    /// Views to take.
    #[arg(long, default_value_t = 12)]
    pub views: u32,
    /// Take a view every K frames (0: only when Enter is pressed).
    #[arg(long, default_value_t = 0)]
    pub every: u64,
    /// The camera (default: camera.uri of --config). Recordings play once: as fast as they
    /// go with --every, at their rate otherwise.
    #[command(flatten)]
    pub device: super::args::DeviceArgs,
    /// Degrees the object turns between views (the view angle in each file is view × step).
    /// Default: 360 / views, one turn.
    #[arg(long)]
    pub step: Option<f32>,
    /// Lattice of the classification cloud, metres (the model's training leaf).
    #[arg(long, default_value_t = DEFAULT_LEAF)]
    pub leaf: f32,
    /// The daemon's configuration (segmentation parameters, camera) and overrides, e.g.
    /// `--set segment.cluster_min_points=30`.
    #[command(flatten)]
    pub cfg: super::args::ConfigArgs,
}

/// Why a view was not taken.
#[derive(Debug)]
pub enum Skip {
    /// Not exactly one object.
    Count(usize),
    /// No support plane found (no table normal for the lattice and the table frame).
    NoPlane,
}

impl std::fmt::Display for Skip {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Skip::Count(n) => write!(
                f,
                "{n} object{} on the surface; capture needs exactly one",
                if *n == 1 { "" } else { "s" }
            ),
            Skip::NoPlane => write!(
                f,
                "no table plane found in the frame; capture needs the object on a flat surface"
            ),
        }
    }
}

/// One view: the object's classification cloud in the table frame.
pub struct View {
    pub cloud: PointCloud,
    /// Table normal (unit, towards the camera) in the camera frame.
    pub up: [f32; 3],
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The view of the frame `fv` shows if it shows exactly one object on a table.
pub fn view_of(
    seg: &mut Segmenter,
    fv: &FrameView<'_>,
    leaf: f32,
) -> anyhow::Result<Result<View, Skip>> {
    let s = seg.segment_view(fv)?;
    if s.clusters.len() != 1 {
        return Ok(Err(Skip::Count(s.clusters.len())));
    }
    let Some(p) = s.plane else {
        return Ok(Err(Skip::NoPlane));
    };
    let n = [p[0], p[1], p[2]];
    let len = dot(n, n).sqrt();
    if len.is_nan() || len <= 0.5 {
        return Ok(Err(Skip::NoPlane));
    }
    let (up, d) = ([n[0] / len, n[1] / len, n[2] / len], p[3] / len);
    let c = cloud::from_view(fv, &s.clusters[0].indices, leaf, Some(up))?;
    // Table frame: origin the camera's foot on the table, z = up, x = camera x along the table.
    let o = [-d * up[0], -d * up[1], -d * up[2]];
    let xr = [1.0 - up[0] * up[0], -up[0] * up[1], -up[0] * up[2]];
    let xl = dot(xr, xr).sqrt().max(1e-6);
    let x = [xr[0] / xl, xr[1] / xl, xr[2] / xl];
    let y = [
        up[1] * x[2] - up[2] * x[1],
        up[2] * x[0] - up[0] * x[2],
        up[0] * x[1] - up[1] * x[0],
    ];
    let points: Vec<[f32; 3]> = c
        .points
        .iter()
        .map(|q| {
            let r = [q[0] - o[0], q[1] - o[1], q[2] - o[2]];
            [dot(x, r), dot(y, r), dot(up, r)]
        })
        .collect();
    let n = points.len() as u32;
    Ok(Ok(View {
        cloud: PointCloud {
            points,
            colors: c.colors,
            labels: None,
            width: n,
            height: 1,
        },
        up,
    }))
}

/// The next free file number in `dir` (after the numeric `.pcd` stems already there).
fn next_number(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let p = e.path();
            (p.extension()? == "pcd")
                .then(|| p.file_stem()?.to_str()?.parse::<u64>().ok())
                .flatten()
        })
        .map(|n| n + 1)
        .max()
        .unwrap_or(0)
}

/// UTC time as ISO 8601 with milliseconds (civil-from-days, no time zone database needed).
fn iso_utc(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let ms = (unix_ns / 1_000_000) % 1000;
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{ms:03}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// What each saved file's header comment says.
pub struct ViewInfo<'a> {
    pub label: &'a str,
    pub view: u32,
    pub views: u32,
    pub angle_deg: f32,
    pub frame_index: u64,
    pub device: &'a str,
    pub unix_ns: u64,
    pub leaf: f32,
    pub up: [f32; 3],
}

/// Write a view as binary PCD with the comment lines after the PCD's first line.
pub fn save_view(path: &Path, cloud: &PointCloud, info: &ViewInfo) -> anyhow::Result<()> {
    let bytes = xtiond::formats::pcd::to_bytes(cloud, DataKind::Binary);
    let nl = bytes.iter().position(|&b| b == b'\n').map_or(0, |i| i + 1);
    let comment = format!(
        "# xtiond capture: label {} view {} of {} view_angle_deg {:.1}\n\
         # frame {} time {} unix_ns {} device {}\n\
         # classification cloud: leaf {} m, {} points, table frame (z = table normal \
         [{:.4} {:.4} {:.4}] in the camera frame, origin the camera's foot on the table)\n",
        info.label,
        info.view,
        info.views,
        info.angle_deg,
        info.frame_index,
        iso_utc(info.unix_ns),
        info.unix_ns,
        if info.device.is_empty() {
            "first-openni2-device"
        } else {
            info.device
        },
        info.leaf,
        cloud.points.len(),
        info.up[0],
        info.up[1],
        info.up[2],
    );
    let mut out = Vec::with_capacity(bytes.len() + comment.len());
    out.extend_from_slice(&bytes[..nl]);
    out.extend_from_slice(comment.as_bytes());
    out.extend_from_slice(&bytes[nl..]);
    write_whole(path, &out).with_context(|| format!("writing {}", path.display()))
}

/// Write `bytes` as `path`, whole or not at all: into a hidden temporary file beside it,
/// flushed to the disk, then renamed. A write that fails (a full disk, a file size limit)
/// removes the temporary file and leaves no `path`, empty or cut, for training to read.
fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The configuration capture runs with: `--config`, `--set`, then `--device`; a recording
/// plays once (at its rate unless views are taken every K frames).
pub fn config(a: &Args) -> anyhow::Result<Config> {
    let mut cfg = a.cfg.load()?;
    if let Some(d) = &a.device.device {
        cfg.camera.uri = d.clone();
    }
    if is_file_uri(&cfg.camera.uri) {
        cfg.camera.looping = false;
        cfg.camera.realtime = a.every == 0;
    }
    cfg.validate()?;
    Ok(cfg)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.label.is_empty() || a.label.contains(['/', '\\']) || a.label == "." || a.label == ".." {
        bail!("--label `{}` must be a plain folder name", a.label);
    }
    if a.views == 0 {
        bail!("--views must be at least 1");
    }
    let cfg = config(&a)?;
    cloud::voxelise(&[], &[], a.leaf, None).context("--leaf")?;
    let step = a.step.unwrap_or(360.0 / a.views as f32);
    let enter = if a.every == 0 {
        if !std::io::IsTerminal::is_terminal(&std::io::stdin()) {
            bail!("no --every K and no terminal to press Enter in: give --every K (frames between views)");
        }
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::stdin().lock().lines() {
                if line.is_err() || tx.send(()).is_err() {
                    break;
                }
            }
        });
        Some(rx)
    } else {
        None
    };
    // Created with the first view: a capture that takes none leaves nothing behind.
    let dir = a.out.join(&a.label);
    let mut seg = Segmenter::new(&cfg.segment)?;
    let mut cam = super::args::open_camera(&cfg.camera)?;
    let device = cam.info().uri.clone();
    super::run::install_signal_handlers();
    eprintln!(
        "xtiond capture: {} views of `{}` into {}/, {}",
        a.views,
        a.label,
        dir.display(),
        if a.every > 0 {
            format!("one every {} frames", a.every)
        } else {
            "one each time Enter is pressed".into()
        }
    );
    let timeout = Duration::from_millis(cfg.camera.grab_timeout_ms);
    let mut frame = RawFrame::boxed_zeroed();
    let mut tables = ViewTables::default();
    let (mut taken, mut grabbed) = (0u32, 0u64);
    let mut number = next_number(&dir);
    while taken < a.views && !super::run::stop_requested() {
        match cam.grab(&mut frame, timeout) {
            Ok(()) => grabbed += 1,
            Err(CameraError::EndOfStream) => break,
            Err(e) => return Err(e).context("grabbing a frame"),
        }
        let due = match &enter {
            Some(rx) => rx.try_recv().is_ok(),
            None => (grabbed - 1) % a.every == 0,
        };
        if !due {
            continue;
        }
        let fv = tables
            .view(&frame)
            .with_context(|| format!("frame {}", frame.header.index))?;
        let view = match view_of(&mut seg, &fv, a.leaf)
            .with_context(|| format!("frame {}", frame.header.index))?
        {
            Ok(v) => v,
            Err(skip) => {
                eprintln!(
                    "frame {}: {skip}; nothing written{}",
                    frame.header.index,
                    if enter.is_some() {
                        " (press Enter to try again)"
                    } else {
                        ""
                    }
                );
                continue;
            }
        };
        if taken == 0 {
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let angle = (taken as f32 * step).rem_euclid(360.0);
        let path = dir.join(format!("{number}.pcd"));
        save_view(
            &path,
            &view.cloud,
            &ViewInfo {
                label: &a.label,
                view: taken + 1,
                views: a.views,
                angle_deg: angle,
                frame_index: frame.header.index,
                device: &device,
                unix_ns: xtiond_client::frame::wall_now_ns(),
                leaf: a.leaf,
                up: view.up,
            },
        )?;
        taken += 1;
        number += 1;
        println!(
            "{}: view {taken}/{} at {angle:.1}°, frame {}, {} points",
            path.display(),
            a.views,
            frame.header.index,
            view.cloud.points.len()
        );
    }
    if taken < a.views {
        let why = if super::run::stop_requested() {
            "stopped"
        } else {
            "the recording ended"
        };
        if taken == 0 {
            bail!("{why} before any view was taken: nothing written");
        }
        eprintln!("xtiond capture: {why} after {taken} of {} views", a.views);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_dates() {
        assert_eq!(iso_utc(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(
            iso_utc(1_700_000_000_123_000_000),
            "2023-11-14T22:13:20.123Z"
        );
        assert_eq!(iso_utc(951_782_400_000_000_000), "2000-02-29T00:00:00.000Z");
    }
}
