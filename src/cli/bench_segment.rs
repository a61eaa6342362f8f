//! `xtiond bench segment INPUT... [--json] [--threads N]`: per-stage and total p50/p99 ms and
//! frames/s over all inputs after warm-up (plus `cpu`: the thread's CPU time per frame), plus quality against mOSD labels when the inputs
//! carry them (the PCL baseline's rule, `xtiond::pipeline::quality`).

use super::segment::{InputFrame, Inputs, Params};
use anyhow::Context;
use std::time::Instant;
use xtiond::pipeline::quality::{self, FrameDetail, Quality};
use xtiond::pipeline::{Segmenter, StageTimings};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub inputs: Inputs,
    /// Print one JSON object (summary plus per-frame quality) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Worker threads, each with its own Segmenter working through all frames.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Timed passes over all frames.
    #[arg(long, default_value_t = 10)]
    pub reps: usize,
    /// Untimed warm-up passes over all frames.
    #[arg(long, default_value_t = 1)]
    pub warmup: usize,
    /// List the N worst frames with labels (most missed, single-part over- and
    /// under-segmented objects, then the lowest overlap F) and what failed in each, by
    /// object and cluster id (the ids of `segment --label-image`).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub worst: usize,
    #[command(flatten)]
    pub cfg: Params,
}

/// Linear-interpolated percentile (numpy's default, as in the PCL baseline), q in [0, 100].
pub fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let pos = q / 100.0 * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(v.len() - 1);
    let f = pos - lo as f64;
    v[lo] * (1.0 - f) + v[hi] * f
}

/// Stage names in pipeline order (both methods' stages; a method's absent stages read 0),
/// then the total and the thread CPU time.
fn stage_names() -> Vec<&'static str> {
    let mut v: Vec<&'static str> = StageTimings::default()
        .stages()
        .iter()
        .map(|s| s.0)
        .collect();
    v.push("cpu");
    v
}

/// Wall-clock stage times plus the thread's CPU time for the whole frame (`cpu`): on a shared
/// machine the wall times include time slices given to other processes, the CPU time does not.
#[derive(Clone, Copy)]
struct Sample {
    t: StageTimings,
    cpu: f64,
}

fn get(s: &Sample, k: usize) -> f64 {
    s.t.stages().get(k).map_or(s.cpu, |st| st.1)
}

/// CPU time of the calling thread, ms.
fn thread_cpu_ms() -> f64 {
    xtiond::daemon::thread_cpu_ns() as f64 * 1e-6
}

struct FrameResult {
    name: String,
    clusters: usize,
    sizes: Vec<usize>,
    counts: xtiond::pipeline::StageCounts,
    cues: xtiond::pipeline::CueCounts,
    quality: Option<(Quality, FrameDetail)>,
    /// Where the pixels of each missed object went (object id, fate).
    fates: Vec<(u32, Fate)>,
}

/// Where the valid pixels of one object went.
#[derive(Debug, Default, Clone, Copy, serde::Serialize)]
struct Fate {
    /// In its best cluster, and in other clusters.
    best: u32,
    other_clusters: u32,
    /// Outside the crop box.
    cropped: u32,
    /// On the support plane (within `plane_distance` of it) or below it.
    support: u32,
    /// Candidates (in the box, above the plane) that no cluster took: dropped as too small
    /// (or too large), or never reached.
    unclustered: u32,
}

impl Fate {
    fn add(&mut self, o: &Fate) {
        self.best += o.best;
        self.other_clusters += o.other_clusters;
        self.cropped += o.cropped;
        self.support += o.support;
        self.unclustered += o.unclustered;
    }
}

/// The fate of every valid pixel of object `object` (label / 10) of a frame.
fn fate(
    t: &super::segment::Truth<'_>,
    pred: &[u32],
    plane: Option<[f32; 4]>,
    cfg: &xtiond::config::SegmentConfig,
    object: u32,
    best: u32,
) -> Fate {
    let mut f = Fate::default();
    let (lo, hi) = cfg.crop_box();
    for (i, (&p, &l)) in t.points.iter().zip(t.labels).enumerate() {
        if l < 20 || l / 10 != object || !p.iter().all(|c| c.is_finite()) {
            continue;
        }
        let c = pred.get(i).copied().unwrap_or(0);
        let inside = (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]);
        let above = plane
            .is_none_or(|m| m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3] > cfg.plane_distance);
        if c != 0 && c == best {
            f.best += 1;
        } else if c != 0 {
            f.other_clusters += 1;
        } else if !inside {
            f.cropped += 1;
        } else if !above {
            f.support += 1;
        } else {
            f.unclustered += 1;
        }
    }
    f
}

fn fate_text(f: &Fate) -> String {
    format!(
        "in its best cluster {}, in other clusters {}, outside the crop box {}, on the support plane {}, candidates in no cluster {}",
        f.best, f.other_clusters, f.cropped, f.support, f.unclustered
    )
}

/// How badly a frame failed: missed + single-part over + under objects, then 1 - overlap F.
fn badness(q: &Quality) -> (u32, f64) {
    (
        (q.objects - q.matched) + q.over_seg_one_part + q.under_seg,
        1.0 - q.overlap().2,
    )
}

/// The N worst frames with labels, worst first.
fn worst(results: &[FrameResult], n: usize) -> Vec<&FrameResult> {
    let mut v: Vec<&FrameResult> = results.iter().filter(|r| r.quality.is_some()).collect();
    v.sort_by(|a, b| {
        let (qa, qb) = (
            &a.quality.as_ref().unwrap().0,
            &b.quality.as_ref().unwrap().0,
        );
        badness(qb)
            .partial_cmp(&badness(qa))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    v.truncate(n);
    v
}

/// What failed in a frame, as JSON: missed objects, over-segmented objects (with the
/// clusters and their shares), under-segmenting clusters (with the objects they hold).
fn failures_json(d: &FrameDetail) -> serde_json::Value {
    let missed: Vec<_> = d
        .objects
        .iter()
        .filter(|o| o.missed())
        .map(|o| serde_json::json!({"object": o.object, "points": o.points, "best_cluster": o.best_cluster, "best_iou": o.best_iou}))
        .collect();
    let over: Vec<_> = d
        .objects
        .iter()
        .filter(|o| o.over())
        .map(|o| serde_json::json!({"object": o.object, "one_part": o.one_part, "clusters": o.covering}))
        .collect();
    let under: Vec<_> = d
        .under
        .iter()
        .map(|(c, objs)| serde_json::json!({"cluster": c, "objects": objs}))
        .collect();
    serde_json::json!({"missed": missed, "over": over, "under": under})
}

/// The same as text lines.
fn failures_text(d: &FrameDetail) -> Vec<String> {
    let mut out = Vec::new();
    for o in d.objects.iter().filter(|o| o.missed()) {
        out.push(format!(
            "  missed: object {} ({} points; best cluster {}, IoU {:.2})",
            o.object, o.points, o.best_cluster, o.best_iou
        ));
    }
    for o in d.objects.iter().filter(|o| o.over()) {
        let parts: Vec<String> = o
            .covering
            .iter()
            .map(|(c, f)| format!("{c} ({:.0} %)", 100.0 * f))
            .collect();
        out.push(format!(
            "  over{}: object {} in clusters {}",
            if o.one_part { " (one part)" } else { "" },
            o.object,
            parts.join(", ")
        ));
    }
    for (c, objs) in &d.under {
        let objs: Vec<String> = objs.iter().map(|o| o.to_string()).collect();
        out.push(format!(
            "  under: cluster {c} holds objects {}",
            objs.join(", ")
        ));
    }
    out
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let cfg = a.cfg.build()?;
    let frames: Vec<InputFrame> = a.inputs.load()?;
    let threads = a.threads.max(1);
    let reps = a.reps.max(1);
    let t_wall = Instant::now();
    let mut per_thread: Vec<anyhow::Result<Vec<Sample>>> = Vec::new();
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                let frames = &frames;
                let seg_cfg = &cfg.segment;
                sc.spawn(move || -> anyhow::Result<Vec<Sample>> {
                    let mut seg = Segmenter::new(seg_cfg)?;
                    let mut times = Vec::with_capacity(frames.len() * reps);
                    for rep in 0..a.warmup + reps {
                        for f in frames.iter() {
                            let c0 = thread_cpu_ms();
                            let s = f
                                .segment(&mut seg)
                                .with_context(|| format!("segmenting {}", f.name))?;
                            let cpu = thread_cpu_ms() - c0;
                            if rep >= a.warmup {
                                times.push(Sample { t: s.timings, cpu });
                            }
                        }
                    }
                    Ok(times)
                })
            })
            .collect();
        for h in handles {
            per_thread.push(
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("worker panicked"))),
            );
        }
    });
    let wall = t_wall.elapsed().as_secs_f64();
    let mut times = Vec::new();
    for r in per_thread {
        times.extend(r?);
    }
    // frames/s from the summed per-frame totals (excludes warm-up), per thread and overall
    let sum_total: f64 = times.iter().map(|t| t.t.total).sum::<f64>() / 1e3;
    let fps_single = times.len() as f64 / sum_total.max(1e-12);
    let fps = fps_single * threads as f64;

    // quality and counts: one untimed pass
    let mut seg = Segmenter::new(&cfg.segment)?;
    let mut results = Vec::new();
    let mut total_q = Quality::default();
    let mut any_q = false;
    for f in &frames {
        let s = f.segment(&mut seg)?;
        let mut fates = Vec::new();
        let q = f.truth().map(|t| {
            let pred = seg.point_labels();
            let (q, d) = quality::score_detailed(&t.points, t.labels, &pred);
            for o in d.objects.iter().filter(|o| o.missed()) {
                let fa = fate(&t, &pred, s.plane, &cfg.segment, o.object, o.best_cluster);
                fates.push((o.object, fa));
            }
            (q, d)
        });
        if let Some((q, _)) = &q {
            total_q.add(q);
            any_q = true;
        }
        results.push(FrameResult {
            name: f.name.clone(),
            clusters: s.clusters.len(),
            sizes: s.clusters.iter().map(|c| c.points.len()).collect(),
            counts: s.counts,
            cues: s.cues,
            quality: q,
            fates,
        });
    }

    let method = seg.config().method;
    let mut stats = serde_json::Map::new();
    let mut rows = Vec::new();
    let method_stages: Vec<bool> = (0..stage_names().len())
        .map(|k| times.iter().any(|t| get(t, k) > 0.0) || k + 2 >= stage_names().len())
        .collect();
    for (k, name) in stage_names().into_iter().enumerate() {
        if !method_stages[k] {
            continue; // a stage the method does not have
        }
        let mut v: Vec<f64> = times.iter().map(|t| get(t, k)).collect();
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let p50 = percentile(&mut v, 50.0);
        let p95 = percentile(&mut v, 95.0);
        let p99 = percentile(&mut v, 99.0);
        let max = percentile(&mut v, 100.0);
        let min = percentile(&mut v, 0.0);
        stats.insert(
            name.to_string(),
            serde_json::json!({"p50": p50, "p95": p95, "p99": p99, "mean": mean, "max": max, "min": min}),
        );
        rows.push((name, p50, p95, p99, mean, max, min));
    }
    if a.json {
        let per_frame: Vec<_> = results
            .iter()
            .map(|r| {
                serde_json::json!({
                    "input": r.name,
                    "counts": r.counts,
                    "cues": r.cues,
                    "clusters": r.clusters,
                    "cluster_sizes": r.sizes,
                    "quality": r.quality.as_ref().map(|q| &q.0),
                })
            })
            .collect();
        let worst_frames: Vec<_> = worst(&results, a.worst)
            .into_iter()
            .map(|r| {
                let (q, d) = r.quality.as_ref().unwrap();
                let fates: Vec<_> = r
                    .fates
                    .iter()
                    .map(|(o, f)| serde_json::json!({"object": o, "pixels": f}))
                    .collect();
                serde_json::json!({
                    "input": r.name,
                    "quality": super::segment::quality_json(q),
                    "failures": failures_json(d),
                    "missed_pixels": fates,
                })
            })
            .collect();
        let out = serde_json::json!({
            "method": method,
            "frames": frames.len(),
            "reps": reps,
            "warmup": a.warmup,
            "threads": threads,
            "samples": times.len(),
            "timings_ms": stats,
            "frames_per_s": fps,
            "wall_s": wall,
            "quality": any_q.then(|| super::segment::quality_json(&total_q)),
            "config": cfg.segment,
            "per_frame": per_frame,
            "worst": worst_frames,
        });
        println!("{out}");
    } else {
        println!(
            "{} frames x {} reps ({} warm-up), {} thread(s): {:.1} frames/s",
            frames.len(),
            reps,
            a.warmup,
            threads,
            fps
        );
        println!(
            "{:<8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
            "stage", "p50 ms", "p95 ms", "p99 ms", "mean", "max", "min"
        );
        for (name, p50, p95, p99, mean, max, min) in rows {
            println!(
                "{name:<8} {p50:>8.3} {p95:>8.3} {p99:>8.3} {mean:>8.3} {max:>8.3} {min:>8.3}"
            );
        }
        for r in &results {
            let q = r
                .quality
                .as_ref()
                .map(|(q, _)| {
                    format!(
                        "  objects {} matched {} over {} (one-part {}) under {}",
                        q.objects, q.matched, q.over_seg, q.over_seg_one_part, q.under_seg
                    )
                })
                .unwrap_or_default();
            println!(
                "{:<24} voxels {:>6} cropped {:>6} remaining {:>6} clusters {:?}{q}",
                r.name, r.counts.voxels, r.counts.cropped, r.counts.remaining, r.sizes
            );
        }
        if a.worst > 0 {
            let w = worst(&results, a.worst);
            println!(
                "worst {} frames (missed + one-part over + under objects, then overlap F):",
                w.len()
            );
            for r in w {
                let (q, d) = r.quality.as_ref().unwrap();
                println!(
                    "{}: objects {} matched {}, over {} (one-part {}), under {}, overlap F {:.3}",
                    r.name,
                    q.objects,
                    q.matched,
                    q.over_seg,
                    q.over_seg_one_part,
                    q.under_seg,
                    q.overlap().2
                );
                for l in failures_text(d) {
                    println!("{l}");
                }
                for (o, f) in &r.fates {
                    println!("  object {o}'s pixels: {}", fate_text(f));
                }
            }
            let mut all = Fate::default();
            for r in &results {
                for (_, f) in &r.fates {
                    all.add(f);
                }
            }
            println!(
                "pixels of all missed objects (every frame): {}",
                fate_text(&all)
            );
        }
        let mut cues = xtiond::pipeline::CueCounts::default();
        for r in &results {
            let c = &r.cues;
            cues.convex_folds += c.convex_folds;
            cues.curved_creases += c.curved_creases;
            cues.occluded_pieces += c.occluded_pieces;
            cues.rims += c.rims;
            cues.handles += c.handles;
            cues.colour_splits += c.colour_splits;
            cues.unjudged_boundaries += c.unjudged_boundaries;
            cues.no_colour += c.no_colour;
        }
        if cues != xtiond::pipeline::CueCounts::default() {
            println!("segment-level cues, all frames: {cues:?}");
        }
        if any_q {
            println!(
                "quality: recall {:.3} ({}/{}), mean best IoU {:.3}, over {} (one-part objects {}), under {}, clusters {} ({} unmatched); overlap P/R/F {:.3}/{:.3}/{:.3}",
                total_q.recall(),
                total_q.matched,
                total_q.objects,
                total_q.mean_best_iou(),
                total_q.over_seg,
                total_q.over_seg_one_part,
                total_q.under_seg,
                total_q.clusters,
                total_q.unmatched_clusters,
                total_q.overlap().0,
                total_q.overlap().1,
                total_q.overlap().2,
            );
        }
    }
    Ok(())
}
