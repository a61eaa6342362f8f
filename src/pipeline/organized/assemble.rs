//! The **cluster** stage of the organized method: each region's pixels at full resolution (a
//! pixel between working pixels takes the label of the neighbouring working pixel nearest in
//! depth, if it is valid, in the crop box, above the plane and depth-continuous with it), the
//! size bounds, and the clusters numbered largest first.

use super::pixels::Pixels;
use super::regions::Regions;
use super::support::Support;
use super::working::{jump, WorkImage};
use crate::config::SegmentConfig;
use crate::pipeline::plane::signed_distance;
use crate::pipeline::Cluster;

/// A cell (the pixels between four working pixels) with none of its corners labelled, and
/// one whose corners have different labels.
const EMPTY: u32 = 0;
const MIXED: u32 = u32::MAX;

/// A non-empty cell of a row of cells.
struct Cell {
    /// Its column of working pixels (its pixels are columns `gu·s..(gu+1)·s`).
    gu: usize,
    /// Its corners' one label, or MIXED.
    label: u32,
    /// With one label: its corner's depth and the depth jump from it a pixel may have.
    z0: f32,
    t: f32,
}

/// Clusters from the regions, with their full-resolution pixels (stride `s`); the kept
/// clusters' ids are written into `full` (one per input pixel) and their pixels appended to
/// `written`.
#[allow(clippy::too_many_arguments)]
pub fn assemble<S: Pixels>(
    img: &WorkImage,
    regions: &Regions,
    src: S,
    s: usize,
    cfg: &SegmentConfig,
    support: Option<Support>,
    full: &mut [u32],
    written: &mut Vec<u32>,
) -> Vec<Cluster> {
    let o = &cfg.organized;
    let (w, h) = src.size();
    let (gw, gh) = (img.gw, img.gh);
    let nreg = regions.sizes.len();
    let mut clusters: Vec<Cluster> = regions
        .sizes
        .iter()
        .map(|&sz| Cluster::empty(sz as usize, sz as usize * s * s))
        .collect();
    let label = &regions.label;
    let bb = img.bbox;
    for gv in bb.r0..bb.r1 {
        for gu in bb.c0..bb.c1 {
            let i = gv * gw + gu;
            let l = label[i];
            if l == 0 {
                continue;
            }
            let c = &mut clusters[l as usize - 1];
            let p = img.point(i);
            c.points.push(p);
            c.colors.push(img.rgb[i]);
            // (candidates are finite: no NaN-aware min and max needed)
            for (a, &pa) in p.iter().enumerate() {
                if pa < c.min[a] {
                    c.min[a] = pa;
                }
                if pa > c.max[a] {
                    c.max[a] = pa;
                }
            }
        }
    }
    // full-resolution pixels: a pixel between working pixels takes the label of the
    // neighbouring working pixel nearest in depth (it must be valid, cropped, above the
    // plane and depth-continuous with it)
    // without a support, a plane nothing is above (as for the candidates)
    let m = support.map_or([0.0, 0.0, 0.0, f32::INFINITY], |s| s.coeffs);
    let (lo, hi) = (cfg.organized.crop_min, cfg.organized.crop_max);
    let dist = cfg.plane_distance;
    // like every candidate, in the crop box and above the plane (no branches: the tests
    // cost less than the mispredictions at an object's edge)
    let kept = |p: &[f32; 3]| {
        (p[0] >= lo[0])
            & (p[0] <= hi[0])
            & (p[1] >= lo[1])
            & (p[1] <= hi[1])
            & (p[2] >= lo[2])
            & (p[2] <= hi[2])
            & (signed_distance(&m, *p) > dist)
    };
    // an invalid pixel's probe fails a finite box (see `Pixels::probe`): inside one region
    // no validity test of its own is needed
    let finite_box = lo.iter().chain(&hi).all(|b| b.is_finite());
    // the row of cells' non-empty cells: where their pixels are, their label (or MIXED) and,
    // inside one region, the depth and the jump a pixel is measured against
    let mut cells: Vec<Cell> = Vec::with_capacity(bb.c1 - bb.c0);
    for gv in bb.r0..bb.r1 {
        let gv1 = (gv + 1).min(gh - 1);
        let (top, bottom) = (
            &label[gv * gw..(gv + 1) * gw],
            &label[gv1 * gw..(gv1 + 1) * gw],
        );
        cells.clear();
        for gu in bb.c0..bb.c1 {
            let gu1 = (gu + 1).min(gw - 1);
            let l0 = top[gu];
            let same = top[gu1] == l0 && bottom[gu] == l0 && bottom[gu1] == l0;
            if same && l0 == EMPTY {
                continue;
            }
            let (z0, t) = if same {
                let z0 = img.z[gv * gw + gu];
                (z0, jump(o, z0))
            } else {
                (0.0, 0.0)
            };
            cells.push(Cell {
                gu,
                label: if same { l0 } else { MIXED },
                z0,
                t,
            });
        }
        if cells.is_empty() {
            continue;
        }
        for v in gv * s..(gv * s + s).min(h) {
            let row = v * w;
            for cell in &cells {
                let (gu, u0) = (cell.gu, cell.gu * s);
                let us = u0..(u0 + s).min(w);
                if cell.label != MIXED {
                    // inside one region: its pixels join it if valid, on its surface and
                    // kept (the box's or the plane's boundary may cross the cell)
                    let idx = &mut clusters[cell.label as usize - 1].indices;
                    let on = |p: &[f32; 3]| ((p[2] - cell.z0).abs() < cell.t) & kept(p);
                    let mut us = us;
                    if v == gv * s {
                        // the cell's working pixel is a candidate of the region: no test
                        idx.push((row + u0) as u32);
                        us.start += 1;
                    }
                    for u in us {
                        let joins = if finite_box {
                            on(&src.probe(u, v))
                        } else {
                            src.point(u, v).is_some_and(|p| on(&p))
                        };
                        if joins {
                            idx.push((row + u) as u32);
                        }
                    }
                    continue;
                }
                let gu1 = (gu + 1).min(gw - 1);
                let corners = [gv * gw + gu, gv * gw + gu1, gv1 * gw + gu, gv1 * gw + gu1];
                for u in us {
                    let Some(p) = src.point(u, v) else { continue };
                    if u == u0 && v == gv * s {
                        // a working pixel itself
                        let l = label[corners[0]];
                        if l != 0 {
                            clusters[l as usize - 1].indices.push((row + u) as u32);
                        }
                        continue;
                    }
                    if !kept(&p) {
                        continue;
                    }
                    let mut best = (0u32, jump(o, p[2]));
                    for &c in &corners {
                        let l = label[c];
                        let d = (img.z[c] - p[2]).abs();
                        if l != 0 && d < best.1 {
                            best = (l, d);
                        }
                    }
                    if best.0 != 0 {
                        clusters[best.0 as usize - 1].indices.push((row + u) as u32);
                    }
                }
            }
        }
    }
    // size bounds, largest first
    let mut order: Vec<usize> = (0..nreg)
        .filter(|&k| {
            let n = clusters[k].indices.len() as u32;
            n >= o.min_pixels && n <= o.max_pixels
        })
        .collect();
    order.sort_by_key(|&k| (std::cmp::Reverse(clusters[k].indices.len()), k));
    let mut slots: Vec<Option<Cluster>> = clusters.into_iter().map(Some).collect();
    let mut kept = Vec::with_capacity(order.len());
    for (rank, &k) in order.iter().enumerate() {
        let Some(mut c) = slots[k].take() else {
            continue;
        };
        c.id = rank as u32 + 1;
        c.pixels = c.indices.len() as u32;
        c.centroid = crate::pipeline::mean_point(&c.points);
        for &i in &c.indices {
            full[i as usize] = c.id;
        }
        written.extend_from_slice(&c.indices);
        kept.push(c);
    }
    kept
}
