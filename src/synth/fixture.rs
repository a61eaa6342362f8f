//! Writing scenes to files: the fixture recordings with their truth and labels, turntable
//! recordings of single objects, and labelled training sets.

use super::render::{render, Truth};
use super::scene::SynthConfig;
use super::SynthError;
use crate::formats::recording::{CreationInfo, RecordingHeader, RecordingWriter};
use std::path::{Path, PathBuf};
use xtiond_client::frame::flags;

/// Files written by [`write_fixture`].
#[derive(Debug, Clone)]
pub struct FixtureFiles {
    pub recording: PathBuf,
    pub truth: PathBuf,
    pub labels: PathBuf,
}

/// The recording header for a synthetic scene (creation time 0: reproducible).
pub fn header(cfg: &SynthConfig) -> RecordingHeader {
    RecordingHeader {
        device: "synthetic tabletop (xtiond synth)".into(),
        depth_width: cfg.width,
        depth_height: cfg.height,
        color_width: cfg.width,
        color_height: cfg.height,
        intrinsics: cfg.intrinsics,
        fps: cfg.fps,
        flags: flags::REGISTERED | flags::HAS_COLOR,
        created: CreationInfo {
            by: "xtiond gen-fixture".into(),
            unix_time_s: 0,
            source: format!("synth seed {}", cfg.seed),
        },
    }
}

/// Render `cfg` and write `<dir>/<stem>.xrec`, `<stem>.truth.json` and `<stem>.labels`.
pub fn write_fixture(
    dir: &Path,
    stem: &str,
    cfg: &SynthConfig,
) -> Result<FixtureFiles, SynthError> {
    let r = render(cfg)?;
    std::fs::create_dir_all(dir).map_err(|source| SynthError::Io {
        file: dir.display().to_string(),
        source,
    })?;
    let files = FixtureFiles {
        recording: dir.join(format!("{stem}.xrec")),
        truth: dir.join(format!("{stem}.truth.json")),
        labels: dir.join(format!("{stem}.labels")),
    };
    let hd = header(cfg);
    let mut wr = RecordingWriter::create(&files.recording, &hd)?;
    wr.set_compression_level(9);
    let period = 1e6 / cfg.fps as f64;
    for f in 0..cfg.frames {
        wr.write_parts(
            f as u64,
            (f as f64 * period).round() as u64,
            hd.flags,
            &r.depth[f],
            Some(&r.color[f]),
        )?;
    }
    wr.finish()?;
    let mut lw = crate::formats::import::LabelWriter::create(&files.labels, cfg.width, cfg.height)?;
    let l32: Vec<u32> = r.labels.iter().map(|&l| l as u32).collect();
    for f in 0..cfg.frames {
        lw.write(f as u64, &l32)?;
    }
    lw.finish()?;
    let json = serde_json::to_string_pretty(&r.truth).map_err(|source| SynthError::Json {
        file: files.truth.display().to_string(),
        source,
    })?;
    std::fs::write(&files.truth, json + "\n").map_err(|source| SynthError::Io {
        file: files.truth.display().to_string(),
        source,
    })?;
    Ok(files)
}

/// Offsets (table X, Y; metres) of the placements [`write_single_object`] cycles through.
pub const SINGLE_PLACEMENTS: [[f64; 2]; 3] = [[0.0, 0.0], [0.07, 0.03], [-0.06, 0.06]];

/// A recording of one object of `cfg` alone on the table, `poses` frames: frame i shows it
/// turned by i·360°/poses about the table normal (a turntable), at its place in `cfg` moved by
/// [`SINGLE_PLACEMENTS`]`[i % 3]` (so a training set made from it has several placements).
/// Written as `<dir>/<name>.xrec`; each frame has its own sensor noise.
pub fn write_single_object(
    cfg: &SynthConfig,
    name: &str,
    poses: u32,
    dir: &Path,
) -> Result<PathBuf, SynthError> {
    let Some(base) = cfg.objects.iter().find(|o| o.name == name) else {
        return Err(SynthError::Param(format!(
            "no object `{name}` in the scene (it has: {})",
            cfg.objects
                .iter()
                .map(|o| o.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    if poses == 0 || poses > 1000 {
        return Err(SynthError::Param(format!(
            "poses must be in 1..=1000, got {poses}"
        )));
    }
    std::fs::create_dir_all(dir).map_err(|source| SynthError::Io {
        file: dir.display().to_string(),
        source,
    })?;
    let path = dir.join(format!("{name}.xrec"));
    let hd = header(cfg);
    let mut wr = RecordingWriter::create(&path, &hd)?;
    let period = 1e6 / cfg.fps as f64;
    let (c0, s0) = (base.yaw[0], base.yaw[1]);
    for i in 0..poses {
        let mut sc = cfg.clone();
        sc.frames = 1;
        sc.seed = cfg.seed.wrapping_add(0x51_0000 + i as u64);
        let a = std::f64::consts::TAU * i as f64 / poses as f64;
        let (c, s) = (a.cos(), a.sin());
        let d = SINGLE_PLACEMENTS[i as usize % SINGLE_PLACEMENTS.len()];
        let mut o = base.clone();
        o.yaw = [c0 * c - s0 * s, s0 * c + c0 * s];
        o.at = [base.at[0] + d[0], base.at[1] + d[1]];
        sc.objects = vec![o];
        let r = render(&sc)?;
        wr.write_parts(
            i as u64,
            (i as f64 * period).round() as u64,
            hd.flags,
            &r.depth[0],
            Some(&r.color[0]),
        )?;
    }
    wr.finish()?;
    Ok(path)
}

/// Read a `*.truth.json` file.
pub fn read_truth(path: &Path) -> Result<Truth, SynthError> {
    let text = std::fs::read_to_string(path).map_err(|source| SynthError::Io {
        file: path.display().to_string(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| SynthError::Json {
        file: path.display().to_string(),
        source,
    })
}

/// Voxel leaf (m) of the clouds [`write_training_set`] writes: the atwork training clouds' leaf.
pub const TRAINING_LEAF: f32 = 0.0025;

/// Render `scenes` variants of `cfg` with the objects moved and turned at random (kept apart
/// from each other on the visible table), segment each frame with the default pipeline and
/// write every cluster that is at least 90 % one object as `dir/<object name>/<n>.pcd` (its
/// classification cloud, `classify::cloud::from_view` at [`TRAINING_LEAF`]): a
/// labelled training set in the layout `xtiond train` reads (the demo model is trained on it).
/// Returns the number of clouds written per object.
pub fn write_training_set(
    cfg: &SynthConfig,
    scenes: u32,
    dir: &Path,
) -> Result<Vec<(String, u32)>, SynthError> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x07EA_15E7);
    let mut seg = crate::pipeline::Segmenter::new(&crate::config::SegmentConfig::default())
        .map_err(|e| SynthError::Param(format!("segmenter: {e}")))?;
    seg.set_label_image(true);
    let mut frame = xtiond_client::frame::RawFrame::boxed_zeroed();
    let mut tables = crate::pipeline::ViewTables::default();
    let mut counts: Vec<(String, u32)> = cfg.objects.iter().map(|o| (o.name.clone(), 0)).collect();
    for o in &cfg.objects {
        let d = dir.join(&o.name);
        std::fs::create_dir_all(&d).map_err(|source| SynthError::Io {
            file: d.display().to_string(),
            source,
        })?;
    }
    for k in 0..scenes {
        let mut sc = cfg.clone();
        sc.seed = cfg.seed.wrapping_add(1 + k as u64);
        sc.frames = 1;
        let mut placed: Vec<([f64; 2], f64)> = Vec::new();
        for o in &mut sc.objects {
            let e = o.extents();
            let r = 0.5 * (e[0] * e[0] + e[1] * e[1]).sqrt();
            for _ in 0..500 {
                let at = [rng.gen_range(-0.25..0.25), rng.gen_range(0.3..0.65)];
                if placed.iter().all(|(p, pr)| {
                    ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2)).sqrt() > r + pr + 0.05
                }) {
                    o.at = at;
                    break;
                }
            }
            let a: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            o.yaw = [a.cos(), a.sin()];
            placed.push((o.at, r));
        }
        let r = render(&sc)?;
        let h = &mut frame.header;
        (h.depth_width, h.depth_height, h.color_width, h.color_height) =
            (sc.width, sc.height, sc.width, sc.height);
        h.intrinsics = sc.intrinsics;
        h.flags = xtiond_client::frame::flags::REGISTERED | xtiond_client::frame::flags::HAS_COLOR;
        frame.depth_mut().copy_from_slice(&r.depth[0]);
        frame.color_mut().copy_from_slice(&r.color[0]);
        // One view of the frame, for the segmentation and the clouds alike.
        let Ok(view) = tables.view(&frame) else {
            continue;
        };
        let Ok(out) = seg.segment_view(&view) else {
            continue;
        };
        let Some((_, _, ids)) = &out.label_image else {
            continue;
        };
        for c in &out.clusters {
            let mut votes = std::collections::HashMap::<u16, u32>::new();
            let mut total = 0u32;
            for (px, id) in ids.iter().enumerate() {
                if *id as u32 == c.id {
                    *votes.entry(r.labels[px]).or_default() += 1;
                    total += 1;
                }
            }
            let Some((&label, &n)) = votes
                .iter()
                .filter(|(l, _)| **l != 0)
                .max_by_key(|(_, n)| **n)
            else {
                continue;
            };
            if (n as f64) < 0.9 * total as f64 {
                continue;
            }
            let Some(oi) = r.truth.objects.iter().position(|o| o.label == label) else {
                continue;
            };
            // Exactly the cloud the daemon classifies (its classification cloud at the
            // atwork training clouds' 2.5 mm leaf, lattice aligned with the table).
            let up = out.plane.map(|p| [p[0], p[1], p[2]]);
            let Ok(cloud) = crate::classify::cloud::from_view(&view, &c.indices, TRAINING_LEAF, up)
            else {
                continue;
            };
            let entry = &mut counts[oi];
            let path = dir.join(&entry.0).join(format!("{}.pcd", entry.1));
            std::fs::write(
                &path,
                crate::formats::pcd::to_bytes(&cloud, crate::formats::pcd::DataKind::Binary),
            )
            .map_err(|source| SynthError::Io {
                file: path.display().to_string(),
                source,
            })?;
            entry.1 += 1;
        }
    }
    Ok(counts)
}

#[cfg(test)]
mod training_set_tests {
    use super::*;

    #[test]
    fn training_set_has_clouds_of_every_object() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = SynthConfig::default();
        let counts = write_training_set(&cfg, 3, dir.path()).unwrap();
        assert_eq!(counts.len(), cfg.objects.len());
        for (name, n) in &counts {
            assert!(*n >= 2, "{name}: {n} clouds from 3 scenes");
            let first = crate::formats::pcd::read(dir.path().join(name).join("0.pcd")).unwrap();
            assert!(first.len() > 30, "{name}: {} points", first.len());
        }
    }
}
