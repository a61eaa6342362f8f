//! **Colour boundaries**: two boxes side by side, touching, their fronts in one plane, give
//! the depth image nothing to cut (no step, no crease); only the colour changes. Printed
//! packaging changes colour too, inside one object, so a colour boundary alone is no cut. A
//! region is split in two when
//! - its colours fall in two groups (two-means in RGB) that differ by more than twice their
//!   summed spreads (standard deviations): two paints, not a print's shades;
//! - the largest connected piece of each group, grown through the rest of the region (each
//!   pixel to the nearer piece), gives two parts of at least `min_pixels` each;
//! - and each part is more convex in the image than the region: the region's concavity (its
//!   convex hull's area not covered) exceeds the parts' concavities by at least
//!   [`NOTCH_FRACTION`] of the smaller part. Side-by-side objects rarely line up: the union
//!   shows a notch where their outlines meet; one object's face is convex whatever is printed
//!   on it (and is never split);
//! - and each part (and each colour group) stands on the support: its lowest point is within
//!   [`TOUCH`] plane distances of it. Objects side by side each rest on the table; a part of one object in
//!   another colour (a cap, a lid, a handle, a label) does not reach it. Without a support
//!   plane the cue is not computed.

use super::hull::concavity;
use super::Frame;

/// The notch (in the region's hull, not in its parts' hulls) that makes a split, as a
/// fraction of the smaller part.
pub const NOTCH_FRACTION: f32 = 0.1;

/// How near the support (in `plane_distance`s) a part's lowest point must be for it to stand
/// on it: the lowest candidates of an object standing on the table lie just above one plane
/// distance (the candidates' threshold), blurred by the depth noise; a mug's handle starts a
/// couple of centimetres up.
pub const TOUCH: f32 = 1.5;

/// Two-means iterations.
const ITERATIONS: usize = 6;

fn dist2(a: [f32; 3], b: [u8; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k] as f32).powi(2)).sum()
}

/// Split the regions (their pixels `px[r]`, ascending) that a colour boundary divides (see
/// the module); the new labels of the rectangle's pixels and the number of regions, or None
/// when nothing was split.
pub fn split(f: &Frame<'_>, px: &[Vec<u32>]) -> Option<(Vec<u32>, usize)> {
    let nreg = px.len() - 1;
    let min = (f.o.min_pixels as usize)
        .div_ceil(f.stride * f.stride)
        .max(1);
    let mut labels: Option<Vec<u32>> = None;
    let mut next = nreg as u32;
    for region in &px[1..] {
        if region.len() < 2 * min {
            continue;
        }
        let Some(part) = two_parts(f, region, min) else {
            continue;
        };
        let lab = labels.get_or_insert_with(|| f.label.to_vec());
        next += 1;
        for (k, &i) in region.iter().enumerate() {
            if part[k] {
                lab[i as usize] = next;
            }
        }
    }
    labels.map(|l| (l, next as usize))
}

/// At most this many pixels of a region (evenly spaced) make its two colour groups.
const SAMPLES: usize = 256;

/// The split of one region's pixels `px` into two parts (true = the second), if its colours
/// and shapes call for one.
fn two_parts(f: &Frame<'_>, px: &[u32], min: usize) -> Option<Vec<bool>> {
    let rgb = &f.img.rgb;
    let gw = f.img.gw;
    let n = px.len();
    // two-means on an even sample, started from the colour farthest from the mean and the
    // one farthest from it
    let sample: Vec<[u8; 3]> = px
        .iter()
        .step_by(n.div_ceil(SAMPLES).max(1))
        .map(|&i| rgb[i as usize])
        .collect();
    let mut mean = [0f32; 3];
    for c in &sample {
        for k in 0..3 {
            mean[k] += c[k] as f32;
        }
    }
    mean.iter_mut().for_each(|m| *m /= sample.len() as f32);
    let far = |c: [f32; 3]| {
        let i = sample
            .iter()
            .max_by(|a, b| dist2(c, **a).total_cmp(&dist2(c, **b)))?;
        Some(i.map(|v| v as f32))
    };
    let c0 = far(mean)?;
    let c1 = far(c0)?;
    let mut centre = [c0, c1];
    let mut var = [0f32; 2];
    let mut cnt = [0f32; 2];
    // the groups of the last pass: when a pass gives the same groups as the one before, its
    // sums are the same, so are the centres it makes, and every later pass repeats it (the
    // result of all the passes, reached sooner)
    let mut groups = vec![2u8; sample.len()];
    for it in 0..=ITERATIONS {
        let mut sum = [[0f32; 3]; 2];
        var = [0.0; 2];
        cnt = [0.0; 2];
        let mut changed = false;
        for (c, last) in sample.iter().zip(groups.iter_mut()) {
            let g = (dist2(centre[1], *c) < dist2(centre[0], *c)) as usize;
            changed |= *last != g as u8;
            *last = g as u8;
            cnt[g] += 1.0;
            var[g] += dist2(centre[g], *c);
            for ch in 0..3 {
                sum[g][ch] += c[ch] as f32;
            }
        }
        if cnt[0] == 0.0 || cnt[1] == 0.0 {
            return None;
        }
        if !changed {
            break;
        }
        if it < ITERATIONS {
            for g in 0..2 {
                centre[g] = sum[g].map(|s| s / cnt[g]);
            }
        }
    }
    // two paints: the groups' means apart by more than twice their summed spreads
    let spread = (var[0] / cnt[0]).sqrt() + (var[1] / cnt[1]).sqrt();
    let apart = (0..3)
        .map(|k| (centre[0][k] - centre[1][k]).powi(2))
        .sum::<f32>()
        .sqrt();
    if apart <= 2.0 * spread {
        return None;
    }
    // each group must reach the support (see below): checked first, it is cheap
    let m = f.support?;
    let touch = TOUCH * f.plane_distance;
    let mut reaches = [false; 2];
    let class: Vec<bool> = px
        .iter()
        .map(|&i| {
            let c = rgb[i as usize];
            let g = dist2(centre[1], c) < dist2(centre[0], c);
            if !reaches[g as usize] {
                let p = f.img.point(i as usize);
                reaches[g as usize] = m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3] <= touch;
            }
            g
        })
        .collect();
    if !(reaches[0] && reaches[1]) {
        return None;
    }
    // the region's pixels on a grid over its box: pixel index -> position in px
    let (mut u0, mut u1, mut v0, mut v1) = (usize::MAX, 0, usize::MAX, 0);
    for &i in px {
        let (u, v) = (i as usize % gw, i as usize / gw);
        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
    }
    let bw = u1 - u0 + 1;
    let mut grid = vec![u32::MAX; bw * (v1 - v0 + 1)];
    for (k, &i) in px.iter().enumerate() {
        grid[(i as usize / gw - v0) * bw + i as usize % gw - u0] = k as u32;
    }
    let neighbours = |k: usize| {
        let i = px[k] as usize;
        let (u, v) = (i % gw - u0, i / gw - v0);
        let g = v * bw + u;
        [
            (u > 0).then(|| grid[g - 1]),
            (u + 1 < bw).then(|| grid[g + 1]),
            (v > 0).then(|| grid[g - bw]),
            (v + v0 < v1).then(|| grid[g + bw]),
        ]
        .into_iter()
        .flatten()
        .filter(|&q| q != u32::MAX)
        .map(|q| q as usize)
    };
    // connected pieces of one group (4-neighbours within the region)
    let mut piece = vec![u32::MAX; n];
    let mut sizes: Vec<(usize, bool)> = Vec::new();
    let mut stack = Vec::new();
    for s in 0..n {
        if piece[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        piece[s] = id;
        stack.push(s);
        let mut size = 0;
        while let Some(k) = stack.pop() {
            size += 1;
            for q in neighbours(k) {
                if piece[q] == u32::MAX && class[q] == class[s] {
                    piece[q] = id;
                    stack.push(q);
                }
            }
        }
        sizes.push((size, class[s]));
    }
    // the largest piece of each group, grown through the region (breadth first)
    let best = |g: bool| {
        sizes
            .iter()
            .enumerate()
            .filter(|(_, s)| s.1 == g)
            .max_by_key(|(_, s)| s.0)
            .map(|(k, _)| k as u32)
    };
    let (p0, p1) = (best(false)?, best(true)?);
    let mut part = vec![u8::MAX; n];
    let mut queue = Vec::with_capacity(n);
    for k in 0..n {
        if piece[k] == p0 || piece[k] == p1 {
            part[k] = (piece[k] == p1) as u8;
            queue.push(k);
        }
    }
    let mut head = 0;
    while head < queue.len() {
        let k = queue[head];
        head += 1;
        for q in neighbours(k) {
            if part[q] == u8::MAX {
                part[q] = part[k];
                queue.push(q);
            }
        }
    }
    let second: Vec<u32> = (0..n).filter(|&k| part[k] == 1).map(|k| px[k]).collect();
    let first: Vec<u32> = (0..n).filter(|&k| part[k] != 1).map(|k| px[k]).collect();
    if first.len() < min || second.len() < min {
        return None;
    }
    // both stand on the support
    let stands = |part: &[u32]| {
        part.iter().any(|&i| {
            let p = f.img.point(i as usize);
            m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3] <= touch
        })
    };
    if !(stands(&first) && stands(&second)) {
        return None;
    }
    // each part more convex than the whole
    let notch = concavity(px, gw) - concavity(&first, gw) - concavity(&second, gw);
    let smaller = first.len().min(second.len()) as f64;
    (notch >= NOTCH_FRACTION as f64 * smaller).then(|| part.iter().map(|&p| p == 1).collect())
}
