//! Organized PCD frames → a recording (`xtiond import`).
//!
//! Each organized cloud (an image of points, NaN where the sensor saw nothing) becomes one frame:
//! depth = z in millimetres (`round(z * 1000)`, 0 for invalid points and for z outside
//! (0, 65.535] m), colour from the `rgb`/`rgba` field. Intrinsics are fitted from the points by
//! least squares, per axis: `u = fx·x/z + cx`, `v = fy·y/z + cy` over the valid points; the
//! recording gets the mean over its frames.
//!
//! Some files are stored y-up and z-negative (PCL's tutorial scene): when most valid points have
//! z < 0 the cloud is mirrored `(y, z) → (-y, -z)` into the camera frame (x right, y down,
//! z forward), with a warning.
//!
//! Labels (mOSD ground truth) are kept in [`ImportedFrame::labels`] and written, one `u16` per
//! depth pixel, to a sidecar file beside the recording (`REC.labels`, see [`LabelWriter`]).

use crate::formats::pcd::{self, PcdError};
use crate::formats::recording::{CreationInfo, RecordingError, RecordingHeader, RecordingWriter};
use crate::geometry::pointcloud::PointCloud;
use flate2::{read::DeflateDecoder, write::DeflateEncoder, Compression};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use xtiond_client::frame::{flags, Intrinsics, MAX_HEIGHT, MAX_WIDTH};

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Pcd(#[from] PcdError),
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("{file}: cloud of {width}x{height} is not organized (an image of points is needed)")]
    NotOrganized {
        file: String,
        width: u32,
        height: u32,
    },
    #[error("{file}: {width}x{height} frame is larger than {MAX_WIDTH}x{MAX_HEIGHT}")]
    TooLarge {
        file: String,
        width: u32,
        height: u32,
    },
    #[error("{file}: {width}x{height} differs from the first frame's {first_w}x{first_h}")]
    SizeChanged {
        file: String,
        width: u32,
        height: u32,
        first_w: u32,
        first_h: u32,
    },
    #[error("{file}: cannot fit intrinsics: {msg}")]
    Fit { file: String, msg: String },
    #[error("no input frames")]
    NoInput,
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: bad label file: {msg}")]
    LabelFile { file: String, msg: String },
}

/// A least-squares pinhole fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntrinsicsFit {
    pub intrinsics: Intrinsics,
    /// Root-mean-square reprojection residual, pixels.
    pub rms_px: f64,
    /// Valid points used.
    pub points: usize,
}

/// Fit `u = fx·x/z + cx`, `v = fy·y/z + cy` over the valid points (z > 0) of an organized
/// cloud. `None` if fewer than 10 valid points or no spread.
pub fn fit_intrinsics(cloud: &PointCloud) -> Option<IntrinsicsFit> {
    let w = cloud.width as usize;
    if w == 0 || !cloud.is_organized() {
        return None;
    }
    // Sums for two independent 1-D regressions.
    let (mut n, mut sa, mut saa, mut su, mut sau, mut sb, mut sbb, mut sv, mut sbv) =
        (0f64, 0f64, 0f64, 0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
    for (i, p) in cloud.points.iter().enumerate() {
        if !PointCloud::is_valid(p) || p[2] <= 0.0 {
            continue;
        }
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        let a = p[0] as f64 / p[2] as f64;
        let b = p[1] as f64 / p[2] as f64;
        n += 1.0;
        sa += a;
        saa += a * a;
        su += u;
        sau += a * u;
        sb += b;
        sbb += b * b;
        sv += v;
        sbv += b * v;
    }
    if n < 10.0 {
        return None;
    }
    let va = saa - sa * sa / n;
    let vb = sbb - sb * sb / n;
    if va <= 1e-12 || vb <= 1e-12 {
        return None;
    }
    let fx = (sau - sa * su / n) / va;
    let cx = (su - fx * sa) / n;
    let fy = (sbv - sb * sv / n) / vb;
    let cy = (sv - fy * sb) / n;
    // Residuals (second pass).
    let mut ss = 0f64;
    for (i, p) in cloud.points.iter().enumerate() {
        if !PointCloud::is_valid(p) || p[2] <= 0.0 {
            continue;
        }
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        let du = fx * p[0] as f64 / p[2] as f64 + cx - u;
        let dv = fy * p[1] as f64 / p[2] as f64 + cy - v;
        ss += du * du + dv * dv;
    }
    Some(IntrinsicsFit {
        intrinsics: Intrinsics {
            fx: fx as f32,
            fy: fy as f32,
            cx: cx as f32,
            cy: cy as f32,
        },
        rms_px: (ss / n).sqrt(),
        points: n as usize,
    })
}

/// True when most valid points have z < 0 (a y-up, z-negative cloud).
pub fn is_z_negative(cloud: &PointCloud) -> bool {
    let (mut neg, mut valid) = (0usize, 0usize);
    for p in &cloud.points {
        if PointCloud::is_valid(p) {
            valid += 1;
            if p[2] < 0.0 {
                neg += 1;
            }
        }
    }
    valid > 0 && neg * 2 > valid
}

/// Mirror `(y, z) → (-y, -z)` in place.
pub fn mirror_yz(cloud: &mut PointCloud) {
    for p in &mut cloud.points {
        p[1] = -p[1];
        p[2] = -p[2];
    }
}

/// Depth in millimetres for a point: `round(z * 1000)`, 0 when invalid or out of range.
pub fn depth_mm(p: &[f32; 3]) -> u16 {
    if !PointCloud::is_valid(p) {
        return 0;
    }
    let mm = (p[2] as f64 * 1000.0).round();
    if mm >= 1.0 && mm <= u16::MAX as f64 {
        mm as u16
    } else {
        0
    }
}

/// One imported frame.
#[derive(Debug, Clone)]
pub struct ImportedFrame {
    pub file: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Millimetres, row-major, 0 = none.
    pub depth: Vec<u16>,
    /// RGB888, empty if the file had no colour.
    pub color: Vec<u8>,
    /// Per-pixel labels from the file, if it had a `label` field.
    pub labels: Option<Vec<u32>>,
    pub fit: IntrinsicsFit,
    /// The cloud was y-up / z-negative and was mirrored.
    pub mirrored: bool,
    /// Pixels with a depth value.
    pub valid: usize,
}

/// Convert one organized PCD file to a frame.
pub fn frame_from_file(path: &Path) -> Result<ImportedFrame, ImportError> {
    let file = pcd::read_file(path)?;
    let name = path.display().to_string();
    frame_from_cloud(file.cloud, file.header.has_color(), path, &name)
}

/// Convert an organized cloud to a frame (`name` for messages).
pub fn frame_from_cloud(
    mut cloud: PointCloud,
    has_color: bool,
    path: &Path,
    name: &str,
) -> Result<ImportedFrame, ImportError> {
    let (width, height) = (cloud.width, cloud.height);
    if !cloud.is_organized() {
        return Err(ImportError::NotOrganized {
            file: name.into(),
            width,
            height,
        });
    }
    if width as usize > MAX_WIDTH || height as usize > MAX_HEIGHT {
        return Err(ImportError::TooLarge {
            file: name.into(),
            width,
            height,
        });
    }
    let mirrored = is_z_negative(&cloud);
    if mirrored {
        tracing::warn!(
            file = name,
            "most valid points have z < 0: cloud stored y-up/z-negative, mirroring (y, z) -> (-y, -z)"
        );
        mirror_yz(&mut cloud);
    }
    let fit = fit_intrinsics(&cloud).ok_or_else(|| ImportError::Fit {
        file: name.into(),
        msg: "fewer than 10 valid points with z > 0, or no spread".into(),
    })?;
    if !(fit.intrinsics.fx > 0.0 && fit.intrinsics.fy > 0.0) {
        return Err(ImportError::Fit {
            file: name.into(),
            msg: format!(
                "fitted fx = {}, fy = {} are not positive (mirrored axes?)",
                fit.intrinsics.fx, fit.intrinsics.fy
            ),
        });
    }
    if fit.rms_px > 2.0 {
        tracing::warn!(
            file = name,
            rms_px = fit.rms_px,
            "points do not follow a pinhole projection well"
        );
    }
    let depth: Vec<u16> = cloud.points.iter().map(depth_mm).collect();
    let valid = depth.iter().filter(|&&d| d > 0).count();
    let color = if has_color {
        cloud
            .colors
            .iter()
            .flat_map(|c| c.iter().copied())
            .collect()
    } else {
        Vec::new()
    };
    Ok(ImportedFrame {
        file: path.to_path_buf(),
        width,
        height,
        depth,
        color,
        labels: cloud.labels,
        fit,
        mirrored,
        valid,
    })
}

/// Options for [`import`].
#[derive(Debug, Clone)]
pub struct ImportOptions {
    pub fps: f32,
    pub device: String,
    /// Write `REC.labels` when the frames have labels.
    pub write_labels: bool,
    /// Creation time in the header (0 for reproducible output).
    pub unix_time_s: u64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            fps: 30.0,
            device: "imported PCD frames".into(),
            write_labels: true,
            unix_time_s: xtiond_client::frame::wall_now_ns() / 1_000_000_000,
        }
    }
}

/// What [`import`] did.
#[derive(Debug, Clone)]
pub struct ImportReport {
    pub output: PathBuf,
    pub header: RecordingHeader,
    /// Per-frame results, without the pixel buffers' owners being kept beyond what tests need.
    pub frames: Vec<ImportedFrame>,
    /// The label sidecar, if written.
    pub labels_file: Option<PathBuf>,
}

/// The sidecar label file of a recording: `REC.xrec` → `REC.labels`.
pub fn labels_path(recording: &Path) -> PathBuf {
    recording.with_extension("labels")
}

/// Import `inputs` (organized PCD frames, in order) into the recording `output`.
pub fn import(
    inputs: &[PathBuf],
    output: &Path,
    opts: &ImportOptions,
) -> Result<ImportReport, ImportError> {
    let _span = tracing::info_span!("import", output = %output.display()).entered();
    if inputs.is_empty() {
        return Err(ImportError::NoInput);
    }
    let mut frames = Vec::with_capacity(inputs.len());
    for p in inputs {
        let f = frame_from_file(p)?;
        if let Some(first) = frames.first() {
            let first: &ImportedFrame = first;
            if (f.width, f.height) != (first.width, first.height) {
                return Err(ImportError::SizeChanged {
                    file: p.display().to_string(),
                    width: f.width,
                    height: f.height,
                    first_w: first.width,
                    first_h: first.height,
                });
            }
        }
        tracing::info!(
            file = %p.display(),
            fx = f.fit.intrinsics.fx,
            fy = f.fit.intrinsics.fy,
            cx = f.fit.intrinsics.cx,
            cy = f.fit.intrinsics.cy,
            rms_px = f.fit.rms_px,
            valid = f.valid,
            mirrored = f.mirrored,
            "frame"
        );
        frames.push(f);
    }
    let n = frames.len() as f32;
    let mut k = Intrinsics::default();
    for f in &frames {
        k.fx += f.fit.intrinsics.fx / n;
        k.fy += f.fit.intrinsics.fy / n;
        k.cx += f.fit.intrinsics.cx / n;
        k.cy += f.fit.intrinsics.cy / n;
    }
    let has_color = frames.iter().all(|f| !f.color.is_empty());
    let (w, h) = (frames[0].width, frames[0].height);
    let header = RecordingHeader {
        device: opts.device.clone(),
        depth_width: w,
        depth_height: h,
        color_width: if has_color { w } else { 0 },
        color_height: if has_color { h } else { 0 },
        intrinsics: k,
        fps: opts.fps,
        // An organized cloud's depth is per colour pixel: registered by construction.
        flags: flags::REGISTERED | if has_color { flags::HAS_COLOR } else { 0 },
        created: CreationInfo {
            by: format!("xtiond {} import", env!("CARGO_PKG_VERSION")),
            unix_time_s: opts.unix_time_s,
            source: inputs
                .iter()
                .map(|p| {
                    p.file_name()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default()
                })
                .collect::<Vec<_>>()
                .join(" "),
        },
    };
    let period_us = 1e6 / opts.fps as f64;
    let mut wr = RecordingWriter::create(output, &header)?;
    for (i, f) in frames.iter().enumerate() {
        let ts = (i as f64 * period_us).round() as u64;
        let color = has_color.then_some(f.color.as_slice());
        wr.write_parts(i as u64, ts, header.flags, &f.depth, color)?;
    }
    wr.finish()?;
    let mut labels_file = None;
    if opts.write_labels && frames.iter().any(|f| f.labels.is_some()) {
        let lp = labels_path(output);
        let mut lw = LabelWriter::create(&lp, w, h)?;
        for (i, f) in frames.iter().enumerate() {
            let zeros;
            let l = match &f.labels {
                Some(l) => l.as_slice(),
                None => {
                    zeros = vec![0u32; (w * h) as usize];
                    &zeros
                }
            };
            lw.write(i as u64, l)?;
        }
        lw.finish()?;
        labels_file = Some(lp);
    }
    Ok(ImportReport {
        output: output.to_path_buf(),
        header,
        frames,
        labels_file,
    })
}

/// Magic of the label sidecar file.
pub const LABEL_MAGIC: [u8; 8] = *b"XRECLBL1";

/// Writes a label sidecar: `XRECLBL1`, `u32` width, `u32` height, then per frame `u64` frame
/// index, `u32` deflated length, the raw-deflated `u16` LE labels (clamped to 65535) and a CRC32
/// over the frame's index, length and payload.
pub struct LabelWriter {
    out: std::io::BufWriter<std::fs::File>,
    file: String,
    pixels: usize,
}

impl LabelWriter {
    pub fn create(path: &Path, width: u32, height: u32) -> Result<Self, ImportError> {
        let file = path.display().to_string();
        let io = |source| ImportError::Io {
            file: file.clone(),
            source,
        };
        let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
        out.write_all(&LABEL_MAGIC).map_err(io)?;
        out.write_all(&width.to_le_bytes()).map_err(io)?;
        out.write_all(&height.to_le_bytes()).map_err(io)?;
        Ok(LabelWriter {
            out,
            file: file.clone(),
            pixels: width as usize * height as usize,
        })
    }

    pub fn write(&mut self, index: u64, labels: &[u32]) -> Result<(), ImportError> {
        if labels.len() != self.pixels {
            return Err(ImportError::LabelFile {
                file: self.file.clone(),
                msg: format!("{} labels for {} pixels", labels.len(), self.pixels),
            });
        }
        let raw: Vec<u8> = labels
            .iter()
            .flat_map(|&l| (l.min(u16::MAX as u32) as u16).to_le_bytes())
            .collect();
        let io = |source| ImportError::Io {
            file: self.file.clone(),
            source,
        };
        let mut e = DeflateEncoder::new(Vec::new(), Compression::default());
        e.write_all(&raw).map_err(io)?;
        let payload = e.finish().map_err(io)?;
        let mut rec = Vec::with_capacity(12 + payload.len());
        rec.extend_from_slice(&index.to_le_bytes());
        rec.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        rec.extend_from_slice(&payload);
        let crc = crc32fast::hash(&rec);
        rec.extend_from_slice(&crc.to_le_bytes());
        self.out.write_all(&rec).map_err(io)
    }

    pub fn finish(mut self) -> Result<(), ImportError> {
        let file = self.file.clone();
        self.out
            .flush()
            .map_err(|source| ImportError::Io { file, source })
    }
}

/// A label sidecar read back: size and, per frame, its index and labels.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelFile {
    pub width: u32,
    pub height: u32,
    pub frames: Vec<(u64, Vec<u16>)>,
}

/// Read a label sidecar (small: held in memory), checking every frame's CRC.
pub fn read_labels(path: &Path) -> Result<LabelFile, ImportError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        file: file.clone(),
        source,
    })?;
    let bad = |msg: String| ImportError::LabelFile {
        file: file.clone(),
        msg,
    };
    if bytes.len() < 16 || bytes[..8] != LABEL_MAGIC {
        return Err(bad("bad magic".into()));
    }
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let (width, height) = (u32_at(8), u32_at(12));
    if width as usize > MAX_WIDTH || height as usize > MAX_HEIGHT {
        return Err(bad(format!("size {width}x{height} too large")));
    }
    let pixels = width as usize * height as usize;
    let mut pos = 16;
    let mut frames = Vec::new();
    while pos < bytes.len() {
        let k = frames.len();
        if pos + 12 > bytes.len() {
            return Err(bad(format!("frame {k} at byte {pos}: truncated")));
        }
        let index = u64::from_le_bytes(bytes[pos..pos + 8].try_into().unwrap_or([0; 8]));
        let len = u32_at(pos + 8) as usize;
        let end = pos + 12 + len;
        if end + 4 > bytes.len() {
            return Err(bad(format!("frame {k} at byte {pos}: truncated")));
        }
        let stored = u32_at(end);
        if crc32fast::hash(&bytes[pos..end]) != stored {
            return Err(bad(format!("frame {k} at byte {pos}: CRC mismatch")));
        }
        let mut raw = Vec::with_capacity(2 * pixels);
        DeflateDecoder::new(&bytes[pos + 12..end])
            .take(2 * pixels as u64 + 1)
            .read_to_end(&mut raw)
            .map_err(|e| bad(format!("frame {k} at byte {pos}: {e}")))?;
        if raw.len() != 2 * pixels {
            return Err(bad(format!(
                "frame {k} at byte {pos}: {} label bytes, expected {}",
                raw.len(),
                2 * pixels
            )));
        }
        let labels = raw
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        frames.push((index, labels));
        pos = end + 4;
    }
    Ok(LabelFile {
        width,
        height,
        frames,
    })
}
