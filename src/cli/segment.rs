//! `xtiond segment INPUT... [--json] [--label-image OUT.png]`: segment organized PCD frames
//! (or recordings) and print the clusters.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use xtiond::config::Config;
use xtiond::pipeline::{SegmentError, Segmentation, Segmenter};
use xtiond::{PointCloud, RawFrame};

/// The parameters of `segment`, `bench segment` and `bench pipeline`: `--config`, `--set`
/// and a crop box.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct Params {
    #[command(flatten)]
    pub cfg: super::args::ConfigArgs,
    /// Crop box override (both methods') `x0,x1,y0,y1,z0,z1` in metres (e.g. `-0.4,0.4,-0.35,0.6,-1.4,-0.2` for
    /// a cloud stored y-up, z-negative).
    #[arg(long, value_name = "X0,X1,Y0,Y1,Z0,Z1", allow_hyphen_values = true)]
    pub crop: Option<String>,
}

impl Params {
    pub fn build(&self) -> anyhow::Result<Config> {
        let mut cfg = self.cfg.load()?;
        if let Some(c) = &self.crop {
            let v: Vec<f32> = c
                .split(',')
                .map(|s| s.trim().parse::<f32>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("--crop: cannot parse `{c}`"))?;
            if v.len() != 6 {
                bail!("--crop needs 6 numbers x0,x1,y0,y1,z0,z1, got {}", v.len());
            }
            cfg.segment
                .set_crop_box([v[0], v[2], v[4]], [v[1], v[3], v[5]]);
            cfg.validate()?;
        }
        Ok(cfg)
    }
}

/// The data of one input frame.
pub enum FrameData {
    /// A PCD cloud (metres; labels when the file had them).
    Cloud(PointCloud),
    /// A depth + colour frame pair from a recording, with the frame's ground-truth labels
    /// when the recording has a label sidecar (`REC.labels`, as `gen-fixture` and `import`
    /// write it).
    Raw(Box<RawFrame>, Option<Vec<u32>>),
}

/// One frame read from an input file.
pub struct InputFrame {
    /// Display name: the file stem, plus `#k` for the k-th frame of a recording.
    pub name: String,
    pub data: FrameData,
}

/// What a frame is scored with: per input pixel (or point) a point whose coordinates are
/// finite where it is valid, and its ground-truth label (mOSD convention).
pub struct Truth<'a> {
    pub points: std::borrow::Cow<'a, [[f32; 3]]>,
    pub labels: &'a [u32],
}

impl InputFrame {
    pub fn segment(&self, seg: &mut Segmenter) -> Result<Segmentation, SegmentError> {
        match &self.data {
            FrameData::Cloud(c) => seg.segment_cloud(c),
            FrameData::Raw(f, _) => seg.segment_frame(f),
        }
    }

    /// The ground truth to score the frame against, if it has labels.
    pub fn truth(&self) -> Option<Truth<'_>> {
        match &self.data {
            FrameData::Cloud(c) => c.labels.as_deref().map(|labels| Truth {
                points: std::borrow::Cow::Borrowed(&c.points),
                labels,
            }),
            FrameData::Raw(f, Some(labels)) => {
                // the frame's points, as its view back-projects them for the segmentation
                let mut tables = xtiond::pipeline::ViewTables::default();
                let view = tables.view(f).ok()?;
                let n = labels.len().min(view.len());
                Some(Truth {
                    points: std::borrow::Cow::Owned((0..n).map(|i| view.point(i)).collect()),
                    labels,
                })
            }
            FrameData::Raw(_, None) => None,
        }
    }
}

/// Read every frame of an input: an organized `.pcd` file (one frame) or an `.xrec`
/// recording (all its frames).
pub fn load_input(path: &Path) -> anyhow::Result<Vec<InputFrame>> {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    match path.extension().and_then(|e| e.to_str()) {
        Some("pcd") => {
            // PcdError names the file itself (a context would name it twice).
            let cloud = xtiond::formats::pcd::read(path)?;
            Ok(vec![InputFrame {
                name: stem,
                data: FrameData::Cloud(cloud),
            }])
        }
        Some("xrec") => {
            let mut rec = xtiond::formats::recording::RecordingReader::open(path)?;
            // the label sidecar, if there is one: the frames' labels by frame index
            let side = xtiond::formats::import::labels_path(path);
            let labels = if side.is_file() {
                let lf = xtiond::formats::import::read_labels(&side)?;
                Some(lf)
            } else {
                None
            };
            let mut out = Vec::new();
            loop {
                let mut f = RawFrame::boxed_zeroed();
                if rec.read_frame_into(&mut f)?.is_none() {
                    break;
                }
                let n = f.header.depth_width as usize * f.header.depth_height as usize;
                let truth = labels.as_ref().and_then(|lf| {
                    lf.frames
                        .iter()
                        .find(|(i, l)| *i == f.header.index && l.len() == n)
                        .map(|(_, l)| l.iter().map(|&v| v as u32).collect())
                });
                out.push(InputFrame {
                    name: format!("{stem}#{}", out.len()),
                    data: FrameData::Raw(f, truth),
                });
            }
            Ok(out)
        }
        _ => bail!(
            "{}: unknown input type (expected .pcd or .xrec)",
            path.display()
        ),
    }
}

/// The input frames of `segment` and `bench segment`.
#[derive(clap::Args)]
pub struct Inputs {
    /// Organized PCD frames or recordings.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
}

impl Inputs {
    /// Every frame of every input, in order.
    pub fn load(&self) -> anyhow::Result<Vec<InputFrame>> {
        let mut frames = Vec::new();
        for p in &self.inputs {
            frames.extend(load_input(p)?);
        }
        Ok(frames)
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub inputs: Inputs,
    /// One JSON object per frame on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write a 16-bit grayscale PNG of the cluster id per pixel (0 = none). With several input
    /// frames OUT is a directory and each PNG is named after its input.
    #[arg(long, value_name = "OUT")]
    pub label_image: Option<PathBuf>,
    /// Write a colour PNG per frame for a human: the input colour image on the left, the
    /// clusters (one colour each) over the dimmed input on the right. OUT as for
    /// `--label-image`.
    #[arg(long, value_name = "OUT")]
    pub render: Option<PathBuf>,
    #[command(flatten)]
    pub cfg: Params,
}

/// An organized cloud of a raw frame's depth (for drawing only: z in metres, x = y = 0).
fn raw_to_cloud(f: &RawFrame, w: u32, h: u32) -> PointCloud {
    let n = (w * h) as usize;
    let color = f.color();
    PointCloud {
        points: f.depth()[..n]
            .iter()
            .map(|&d| {
                if d == 0 {
                    [f32::NAN; 3]
                } else {
                    [0.0, 0.0, d as f32 * 1e-3]
                }
            })
            .collect(),
        colors: (0..n)
            .map(|i| {
                color
                    .get(3 * i..3 * i + 3)
                    .map(|c| [c[0], c[1], c[2]])
                    .unwrap_or([0; 3])
            })
            .collect(),
        labels: None,
        width: w,
        height: h,
    }
}

/// Side-by-side view: input colours | clusters over the dimmed input (`xtiond::draw`).
pub fn write_render_png(path: &Path, cloud: &PointCloud, ids: &[u16]) -> anyhow::Result<()> {
    let valid: Vec<bool> = cloud.points.iter().map(PointCloud::is_valid).collect();
    xtiond::draw::side_by_side(cloud.width, cloud.height, &cloud.colors, &valid, ids)
        .write_png(path)?;
    Ok(())
}

/// The `--json` object of one frame.
pub fn frame_json(i: usize, name: &str, s: &Segmentation) -> serde_json::Value {
    let clusters: Vec<_> = s
        .clusters
        .iter()
        .map(|c| {
            serde_json::json!({
                "id": c.id,
                "points": c.points.len(),
                "pixels": c.pixels,
                "centroid": c.centroid,
                "box": {"min": c.min, "max": c.max},
            })
        })
        .collect();
    let mut j = serde_json::json!({
        "frame": i,
        "input": name,
        "method": s.method,
        "clusters": clusters,
        "plane": s.plane,
        "timings_ms": s.timings,
    });
    if s.cues != xtiond::pipeline::CueCounts::default() {
        // what the segment-level cues did (left out when they did nothing)
        j["cues"] = serde_json::json!(s.cues);
    }
    j
}

/// Quality against the frame's mOSD labels as JSON (the baseline's rule plus `over1` and the
/// overlap P/R/F).
pub fn quality_json(q: &xtiond::pipeline::quality::Quality) -> serde_json::Value {
    let (p, r, f) = q.overlap();
    serde_json::json!({
        "objects": q.objects,
        "matched": q.matched,
        "recall": q.recall(),
        "mean_best_iou": q.mean_best_iou(),
        "over_seg": q.over_seg,
        "over_seg_one_part": q.over_seg_one_part,
        "under_seg": q.under_seg,
        "clusters": q.clusters,
        "unmatched_clusters": q.unmatched_clusters,
        "overlap": {"precision": p, "recall": r, "f": f},
    })
}

/// Write a 16-bit grayscale PNG.
pub fn write_label_png(path: &Path, w: u32, h: u32, ids: &[u16]) -> anyhow::Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let mut wr = enc.write_header()?;
    let bytes: Vec<u8> = ids.iter().flat_map(|v| v.to_be_bytes()).collect();
    wr.write_image_data(&bytes)?;
    wr.finish()?;
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let cfg = a.cfg.build()?;
    let mut seg = Segmenter::new(&cfg.segment)?;
    seg.set_label_image(a.label_image.is_some() || a.render.is_some());
    let frames = a.inputs.load()?;
    let many = frames.len() > 1;
    for out in [&a.label_image, &a.render].into_iter().flatten() {
        if many {
            std::fs::create_dir_all(out)
                .with_context(|| format!("creating directory {}", out.display()))?;
        }
    }
    let out_path = |out: &PathBuf, name: &str| {
        if many {
            out.join(format!("{}.png", name.replace('#', "_")))
        } else {
            out.clone()
        }
    };
    for (i, f) in frames.iter().enumerate() {
        let s = f
            .segment(&mut seg)
            .with_context(|| format!("segmenting {}", f.name))?;
        if a.json {
            let mut j = frame_json(i, &f.name, &s);
            if let Some(t) = f.truth() {
                let q = xtiond::pipeline::quality::score(&t.points, t.labels, &seg.point_labels());
                j["quality"] = quality_json(&q);
            }
            println!("{j}");
        } else {
            println!(
                "{}: {} clusters, plane {}, {:.2} ms ({})",
                f.name,
                s.clusters.len(),
                s.plane
                    .map(|p| format!("[{:.3}, {:.3}, {:.3}, {:.3}]", p[0], p[1], p[2], p[3]))
                    .unwrap_or_else(|| "none".into()),
                s.timings.total,
                s.timings
                    .stages()
                    .iter()
                    .filter(|(n, t)| *t > 0.0 && *n != "total")
                    .map(|(n, t)| format!("{n} {t:.2}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            for c in &s.clusters {
                println!(
                    "  #{}: {} points, {} pixels, centroid [{:.3}, {:.3}, {:.3}], size [{:.3}, {:.3}, {:.3}] m",
                    c.id,
                    c.points.len(),
                    c.pixels,
                    c.centroid[0],
                    c.centroid[1],
                    c.centroid[2],
                    c.max[0] - c.min[0],
                    c.max[1] - c.min[1],
                    c.max[2] - c.min[2]
                );
            }
        }
        if let Some(out) = &a.label_image {
            let Some((w, h, ids)) = &s.label_image else {
                bail!("{}: --label-image needs an organized input", f.name);
            };
            write_label_png(&out_path(out, &f.name), *w, *h, ids)?;
        }
        if let Some(out) = &a.render {
            let Some((_, _, ids)) = &s.label_image else {
                bail!("{}: --render needs an organized input", f.name);
            };
            let (w, h) = s.label_image.as_ref().map(|l| (l.0, l.1)).unwrap_or((0, 0));
            let view = match &f.data {
                FrameData::Cloud(c) => std::borrow::Cow::Borrowed(c),
                FrameData::Raw(r, _) => std::borrow::Cow::Owned(raw_to_cloud(r, w, h)),
            };
            write_render_png(&out_path(out, &f.name), &view, ids)?;
        }
    }
    Ok(())
}
