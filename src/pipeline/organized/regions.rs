//! Regions of the organized method: pixels joined across the edges that do not separate
//! surfaces, in one union-find pass; then the pixels that could not be judged are shared out.
//!
//! The caller classifies every candidate pixel as
//! - [`CORE`]: its surface continues smoothly (or convexly) across it in both directions,
//! - [`CREASE`]: it lies on a concave crease, or
//! - [`UNKNOWN`]: its normals could not be known (near a depth discontinuity or a hole);
//!
//! the last two are the *band*. It also marks which 4-neighbour pairs are *joinable*
//! (depth-continuous, and of similar colour when colour is used). Then:
//! 1. core pixels join their joinable core neighbours (union-find, one raster pass);
//! 2. band pixels go to the nearest region through joinable neighbours (a breadth-first
//!    growth from all regions at once, so a crease band is split down its middle and never
//!    joins the two sides);
//! 3. band pixels no region reaches form their own regions (small or thin objects that are all
//!    band);
//! 4. neighbouring regions whose joinable boundary is mostly *not* on crease pixels are one
//!    surface cut up by unknown normals (a thin strip along an occluder, say) and merge,
//!    cleanest boundary first; merged regions add up their boundaries, so a crease that
//!    divides two surfaces keeps dividing them;
//! 5. regions smaller than `min_size` join the neighbouring region they share the most
//!    joinable boundary with (noise specks at a region's rim, pieces of a crease band), if any.
//!
//! Regions only ever absorb band pixels and pieces without a crease between them, so a concave
//! crease that is band along its length always separates the two surfaces it divides.

use super::normals::Rect;
use crate::pipeline::reset;

/// Not a candidate pixel.
pub const NONE: u8 = 0;
/// A candidate whose surface continues across it.
pub const CORE: u8 = 1;
/// A candidate whose normals could not be known (near a depth discontinuity or a hole).
pub const UNKNOWN: u8 = 2;
/// A candidate on a concave crease.
pub const CREASE: u8 = 3;

/// Bit in the edge flags: the pixel and its right neighbour may join.
pub const JOIN_RIGHT: u8 = 1 << 2;
/// Bit in the edge flags: the pixel and its lower neighbour may join.
pub const JOIN_DOWN: u8 = 1 << 3;

/// Region labelling with its buffers.
#[derive(Debug, Default)]
pub struct Regions {
    /// Region of every pixel (0 = none), 1..=count.
    pub label: Vec<u32>,
    /// Pixels of region k at index k - 1.
    pub sizes: Vec<u32>,
    parent: Vec<u32>,
    /// The breadth-first growth's pixels with their columns (no division a pixel).
    queue: Vec<(u32, u32)>,
    /// The band pixels (neither core nor outside) of the rectangle in raster order, with
    /// their columns: the unreached ones are found among them, not in the whole rectangle.
    band: Vec<(u32, u32)>,
    root_label: Vec<u32>,
    /// Boundary edges: (smaller region, larger region, 0 = smooth, 1 = crease, 2 = not joinable).
    adj: Vec<(u32, u32, u8)>,
    merged: Vec<u32>,
    /// The rectangle labelled last (cleared before the next image) and its image's width.
    last: Rect,
    last_w: usize,
}

/// The row-major index ranges of the rows of `r` in an image `w` wide. Walked as two
/// nested loops (a range per row): the inner loop has no per-pixel row test (a flat
/// iterator over the rectangle, and the flat_map of ranges before it, cost more).
fn rect_rows(r: Rect, w: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    let (c0, c1) = (r.c0, r.c1.max(r.c0));
    (r.r0..r.r1).map(move |v| v * w + c0..v * w + c1)
}

#[inline]
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

#[inline]
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // the smaller index becomes the root: roots are the first pixel in raster order
        if ra < rb {
            parent[rb as usize] = ra;
        } else {
            parent[ra as usize] = rb;
        }
    }
}

/// A band pixel (neither core nor outside) that no region has reached.
#[inline(always)]
fn unreached(class: &[u8], label: &[u32], i: usize) -> bool {
    class[i] != NONE && label[i] == 0
}

impl Regions {
    /// Union-find over the joinable neighbours that are both core pixels, every pixel of the
    /// rectangle made its own set (without a label) as the walk reaches it. The walk looks
    /// back: a core pixel joined to its left neighbour joins that neighbour's set, whose root
    /// the walk has just found (no search), and then the set of the pixel above.
    #[inline(always)]
    fn join_core(&mut self, w: usize, rect: Rect, class: &[u8], edges: &[u8]) {
        let parent = &mut self.parent;
        for v in rect.r0..rect.r1 {
            let row = v * w;
            self.root_label[row + rect.c0..row + rect.c1].fill(0);
            // the root of the left neighbour's set, when it is a core pixel
            let mut left = u32::MAX;
            for u in rect.c0..rect.c1 {
                let i = row + u;
                if class[i] != CORE {
                    parent[i] = i as u32;
                    left = u32::MAX;
                    continue;
                }
                // (a pixel outside the rectangle is never core)
                let mut r = if left != u32::MAX && edges[i - 1] & JOIN_RIGHT != 0 {
                    left
                } else {
                    i as u32
                };
                parent[i] = r;
                if v > rect.r0 && edges[i - w] & JOIN_DOWN != 0 && class[i - w] == CORE {
                    let up = find(parent, (i - w) as u32);
                    if up != r {
                        let (lo, hi) = if up < r { (up, r) } else { (r, up) };
                        parent[hi as usize] = lo;
                        r = lo;
                    }
                }
                left = r;
            }
        }
    }

    /// A new region (numbered from `count + 1`) for each set of core pixels; the core pixels
    /// that touch a band pixel across a joinable edge also seed the breadth-first growth
    /// (from the others it would reach nothing: every core pixel has its region). The band
    /// pixels are listed on the way, in raster order, with their columns.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn number_core(
        &mut self,
        w: usize,
        h: usize,
        rect: Rect,
        class: &[u8],
        edges: &[u8],
        count: &mut u32,
    ) {
        let band = |j: usize| class[j] != NONE && class[j] != CORE;
        for (v, row) in (rect.r0..).zip(rect_rows(rect, w)) {
            for i in row {
                let u = i - v * w;
                if class[i] != CORE {
                    if band(i) {
                        self.band.push((i as u32, u as u32));
                    }
                    continue;
                }
                let r = find(&mut self.parent, i as u32) as usize;
                if self.root_label[r] == 0 {
                    *count += 1;
                    self.root_label[r] = *count;
                }
                self.label[i] = self.root_label[r];
                let e = edges[i];
                if (u + 1 < w && e & JOIN_RIGHT != 0 && band(i + 1))
                    || (v + 1 < h && e & JOIN_DOWN != 0 && band(i + w))
                    || (u > 0 && edges[i - 1] & JOIN_RIGHT != 0 && band(i - 1))
                    || (v > 0 && edges[i - w] & JOIN_DOWN != 0 && band(i - w))
                {
                    self.queue.push((i as u32, u as u32));
                }
            }
        }
    }

    /// Union-find over the joinable neighbours that are both unreached band pixels, looked
    /// for among the listed band pixels (every unreached pixel is one), in raster order.
    fn join_unreached(&mut self, w: usize, class: &[u8], edges: &[u8]) {
        let n = self.label.len();
        for &(i, u) in &self.band {
            let (i, u) = (i as usize, u as usize);
            if !unreached(class, &self.label, i) {
                continue;
            }
            let e = edges[i];
            if u + 1 < w && e & JOIN_RIGHT != 0 && unreached(class, &self.label, i + 1) {
                union(&mut self.parent, i as u32, i as u32 + 1);
            }
            if i + w < n && e & JOIN_DOWN != 0 && unreached(class, &self.label, i + w) {
                union(&mut self.parent, i as u32, (i + w) as u32);
            }
        }
    }

    /// A new region (numbered on from `count`) for each set of unreached band pixels.
    fn number_unreached(&mut self, class: &[u8], count: &mut u32) {
        for k in 0..self.band.len() {
            let i = self.band[k].0 as usize;
            if !unreached(class, &self.label, i) {
                continue;
            }
            let r = find(&mut self.parent, i as u32) as usize;
            if self.root_label[r] == 0 {
                *count += 1;
                self.root_label[r] = *count;
            }
            self.label[i] = self.root_label[r];
        }
    }

    /// Move pixel `i` (labelled) to region `l`.
    pub fn relabel(&mut self, i: usize, l: u32) {
        let old = self.label[i];
        if old != l && old != 0 && l != 0 {
            self.sizes[old as usize - 1] -= 1;
            self.sizes[l as usize - 1] += 1;
            self.label[i] = l;
        }
    }

    /// Join regions: region `r` becomes region `map[r]` (`map[0] = 0`, every value below
    /// `map.len()`), then the regions are numbered again 1.. in order of first pixel, in the
    /// rectangle `rect` of an image `w` wide (the one [`Regions::run`] labelled).
    pub fn remap(&mut self, rect: Rect, w: usize, map: &[u32]) {
        self.renumber(rect, w, map.len(), |l| map[l as usize]);
    }

    /// Replace the labels of `rect` (an image `w` wide) by `labels` (a whole image's, values
    /// 0..=count), numbered again 1.. in order of first pixel.
    pub fn set_labels(&mut self, rect: Rect, w: usize, labels: &[u32], count: usize) {
        for row in rect_rows(rect, w) {
            self.label[row.clone()].copy_from_slice(&labels[row]);
        }
        self.renumber(rect, w, count + 1, |l| l);
    }

    /// Number the labels of `rect`, taken through `map` (all below `bound`), 1.. in order of
    /// first pixel, and count the sizes: one pass.
    fn renumber(&mut self, rect: Rect, w: usize, bound: usize, map: impl Fn(u32) -> u32) {
        let mut to = vec![0u32; bound];
        self.sizes.clear();
        for row in rect_rows(rect, w) {
            for i in row {
                let l = self.label[i];
                if l == 0 {
                    continue;
                }
                let l = map(l) as usize;
                if to[l] == 0 {
                    self.sizes.push(0);
                    to[l] = self.sizes.len() as u32;
                }
                let k = to[l];
                self.label[i] = k;
                self.sizes[k as usize - 1] += 1;
            }
        }
    }

    /// No regions (the labels of the last image are cleared).
    pub fn clear(&mut self) {
        for row in rect_rows(self.last, self.last_w) {
            for i in row {
                self.label[i] = 0;
            }
        }
        self.last = Rect::default();
        self.sizes.clear();
    }

    /// Label the `w` × `h` image: `class[i]` is [`NONE`], [`CORE`], [`UNKNOWN`] or
    /// [`CREASE`], `edges[i]` carries [`JOIN_RIGHT`] / [`JOIN_DOWN`]. Neighbouring regions
    /// whose joinable boundary has at most `max_crease_fraction` of its edges at a crease
    /// pixel are merged; regions below `min_size` pixels are attached to a neighbour where they
    /// have one.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        w: usize,
        h: usize,
        rect: Rect,
        class: &[u8],
        edges: &[u8],
        min_size: u32,
        max_crease_fraction: f32,
    ) {
        let n = w * h;
        if self.label.len() != n {
            reset(&mut self.label, n, 0);
            reset(&mut self.parent, n, 0);
            reset(&mut self.root_label, n, 0);
            self.last = Rect::default();
        }
        self.clear();
        self.last = rect;
        self.last_w = w;
        if n == 0 || rect.is_empty() {
            return;
        }
        // 1. core pixels: union-find over joinable core neighbours (every pixel of the
        // rectangle its own set, without a label, as the walk reaches its row)
        self.join_core(w, rect, class, edges);
        let mut count = 0u32;
        self.queue.clear();
        self.band.clear();
        self.number_core(w, h, rect, class, edges, &mut count);
        // 2. band pixels to the nearest region, breadth first from all regions at once
        let mut head = 0;
        while head < self.queue.len() {
            let (i, u) = self.queue[head];
            let (i, u) = (i as usize, u as usize);
            head += 1;
            let l = self.label[i];
            let e = edges[i];
            let visit = |j: usize, uj: usize, label: &mut Vec<u32>, queue: &mut Vec<(u32, u32)>| {
                if class[j] != NONE && label[j] == 0 {
                    label[j] = l;
                    queue.push((j as u32, uj as u32));
                }
            };
            if u + 1 < w && e & JOIN_RIGHT != 0 {
                visit(i + 1, u + 1, &mut self.label, &mut self.queue);
            }
            if i + w < n && e & JOIN_DOWN != 0 {
                visit(i + w, u, &mut self.label, &mut self.queue);
            }
            if u > 0 && edges[i - 1] & JOIN_RIGHT != 0 {
                visit(i - 1, u - 1, &mut self.label, &mut self.queue);
            }
            if i >= w && edges[i - w] & JOIN_DOWN != 0 {
                visit(i - w, u, &mut self.label, &mut self.queue);
            }
        }
        // 3. band pixels no region reached: their own regions
        self.join_unreached(w, class, edges);
        self.number_unreached(class, &mut count);
        // 4. the region adjacency graph: the boundary edges between regions, and how many of
        // them separate (a depth or colour edge, or a crease pixel on either side)
        let nr = count as usize;
        // (the regions' sizes in the same pass)
        let mut sizes = vec![0u32; nr + 1];
        self.adj.clear();
        for v in rect.r0..rect.r1 {
            let row = v * w;
            for u in rect.c0..rect.c1 {
                let i = row + u;
                let a = self.label[i];
                sizes[a as usize] += 1;
                if a == 0 {
                    continue;
                }
                let e = edges[i];
                for (j, ok, joinable) in [
                    (i + 1, u + 1 < w, e & JOIN_RIGHT != 0),
                    (i + w, v + 1 < h, e & JOIN_DOWN != 0),
                ] {
                    if !ok {
                        continue;
                    }
                    let b = self.label[j];
                    if b != 0 && b != a {
                        // what separates them here: a depth (or colour) edge, or a crease
                        let kind = if !joinable {
                            2
                        } else if class[i] == CREASE || class[j] == CREASE {
                            1
                        } else {
                            0
                        };
                        self.adj.push((a.min(b), a.max(b), kind));
                    }
                }
            }
        }
        self.adj.sort_unstable();
        let mut graph = Graph::new(nr, sizes);
        for g in self.adj.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
            let apart = g.iter().filter(|e| e.2 != 0).count() as u32;
            let joinable = g.iter().filter(|e| e.2 != 2).count() as u32;
            graph.add(g[0].0, g[0].1, [g.len() as u32, apart, joinable]);
        }
        // 5. regions that meet with (almost) nothing separating them are one surface (the
        // pieces of a thin strip whose normals were unknown): merge them, the cleanest
        // boundary first; merged regions add up their boundaries, so a crease or a depth edge
        // still separates what it divides
        graph.merge_smooth(max_crease_fraction);
        // 6. small pieces join the neighbour they share the most boundary with
        graph.merge_small(min_size);
        self.merged.clear();
        self.merged.extend(0..=count);
        for r in 1..=count {
            self.merged[r as usize] = graph.root(r);
        }
        // final numbering 1..: in order of first pixel
        let mut final_label = vec![0u32; nr + 1];
        let mut next = 0u32;
        for row in rect_rows(rect, w) {
            for i in row {
                let l = self.label[i];
                if l == 0 {
                    continue;
                }
                let r = self.merged[l as usize] as usize;
                if final_label[r] == 0 {
                    next += 1;
                    final_label[r] = next;
                    self.sizes.push(0);
                }
                let k = final_label[r];
                self.label[i] = k;
                self.sizes[k as usize - 1] += 1;
            }
        }
    }
}

/// Region adjacency graph with union-find merging: per region its size and, per neighbour,
/// the joinable boundary edges and how many of them touch a crease pixel.
struct Graph {
    parent: Vec<u32>,
    size: Vec<u32>,
    /// Neighbour lists of the roots: (neighbour, [boundary edges, edges that separate,
    /// joinable edges]).
    nb: Vec<Vec<(u32, [u32; 3])>>,
}

impl Graph {
    fn new(n: usize, sizes: Vec<u32>) -> Self {
        Graph {
            parent: (0..=n as u32).collect(),
            size: sizes,
            nb: vec![Vec::new(); n + 1],
        }
    }

    fn add(&mut self, a: u32, b: u32, counts: [u32; 3]) {
        self.nb[a as usize].push((b, counts));
        self.nb[b as usize].push((a, counts));
    }

    fn root(&mut self, r: u32) -> u32 {
        find(&mut self.parent, r)
    }

    /// Merge `b` into `a` (both roots): sizes and boundaries add up.
    fn merge(&mut self, a: u32, b: u32) {
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
        let nb = std::mem::take(&mut self.nb[b as usize]);
        let mut all = std::mem::take(&mut self.nb[a as usize]);
        all.extend(nb);
        self.nb[a as usize] = self.canonical(a, all);
    }

    /// The current neighbours of root `a`, as roots, with summed boundaries.
    fn neighbours(&mut self, a: u32) -> Vec<(u32, [u32; 3])> {
        let v = std::mem::take(&mut self.nb[a as usize]);
        let out = self.canonical(a, v);
        self.nb[a as usize] = out.clone();
        out
    }

    /// A neighbour list of root `a` as current roots, one entry per root with the boundary
    /// counts summed, without `a` itself (nor anything merged into it).
    fn canonical(&mut self, a: u32, mut v: Vec<(u32, [u32; 3])>) -> Vec<(u32, [u32; 3])> {
        for e in v.iter_mut() {
            e.0 = find(&mut self.parent, e.0);
        }
        v.retain(|e| e.0 != a);
        v.sort_unstable_by_key(|e| e.0);
        let mut out: Vec<(u32, [u32; 3])> = Vec::with_capacity(v.len());
        for e in v {
            match out.last_mut() {
                Some(l) if l.0 == e.0 => (0..3).for_each(|k| l.1[k] += e.1[k]),
                _ => out.push(e),
            }
        }
        out
    }

    fn merge_smooth(&mut self, max_fraction: f32) {
        loop {
            // the cleanest mergeable boundary of the whole graph
            let mut best: Option<(f32, u32, u32, u32)> = None;
            for a in 1..self.parent.len() as u32 {
                if self.root(a) != a {
                    continue;
                }
                for (b, [e, c, _]) in self.neighbours(a) {
                    if b < a {
                        continue;
                    }
                    let f = c as f32 / e as f32;
                    if f <= max_fraction
                        && best.is_none_or(|(bf, be, _, _)| f < bf || (f == bf && e > be))
                    {
                        best = Some((f, e, a, b));
                    }
                }
            }
            let Some((_, _, a, b)) = best else { break };
            let (keep, gone) = if self.size[b as usize] > self.size[a as usize] {
                (b, a)
            } else {
                (a, b)
            };
            self.merge(keep, gone);
        }
    }

    fn merge_small(&mut self, min_size: u32) {
        let mut small: Vec<u32> = (1..self.parent.len() as u32)
            .filter(|&r| self.size[r as usize] < min_size)
            .collect();
        small.sort_by_key(|&r| (self.size[r as usize], r));
        for r in small {
            let root = self.root(r);
            if self.size[root as usize] >= min_size {
                continue; // grew by an earlier merge
            }
            let mut best: Option<(u32, u32)> = None;
            // only across joinable (depth-continuous) boundary: a speck in front of or
            // behind a surface is not part of it
            for (b, [_, _, e]) in self.neighbours(root) {
                if e == 0 {
                    continue;
                }
                if best.is_none_or(|(bb, be)| {
                    e > be || (e == be && self.size[b as usize] > self.size[bb as usize])
                }) {
                    best = Some((b, e));
                }
            }
            if let Some((b, _)) = best {
                let (keep, gone) = if self.size[b as usize] >= self.size[root as usize] {
                    (b, root)
                } else {
                    (root, b)
                };
                self.merge(keep, gone);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngCore, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// The core pixels' sets are the connected components of the core pixels through
    /// joinable edges, on generated images (whatever order the walk joins them in).
    #[test]
    fn core_sets_are_the_joinable_components() {
        let (w, h) = (40usize, 30usize);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x9e37_79b9_7f4a_7c15u64);
        let mut next = move || rng.next_u64();
        for trial in 0..50 {
            let rect = Rect {
                c0: 2 + trial % 5,
                c1: w - 1 - trial % 3,
                r0: 1 + trial % 4,
                r1: h - trial % 2,
            };
            let mut class = vec![NONE; w * h];
            let mut edges = vec![0u8; w * h];
            for v in rect.r0..rect.r1 {
                for u in rect.c0..rect.c1 {
                    let i = v * w + u;
                    class[i] = if next() % 5 == 0 { UNKNOWN } else { CORE };
                    edges[i] = (next() % 4) as u8 * JOIN_RIGHT;
                }
            }
            let mut r = Regions::default();
            reset(&mut r.parent, w * h, 0);
            reset(&mut r.root_label, w * h, 1);
            r.join_core(w, rect, &class, &edges);
            // components by flood fill
            let mut comp = vec![usize::MAX; w * h];
            let core = |i: usize| class[i] == CORE;
            for s in 0..w * h {
                if !core(s) || comp[s] != usize::MAX {
                    continue;
                }
                comp[s] = s;
                let mut stack = vec![s];
                while let Some(i) = stack.pop() {
                    let mut nb = Vec::new();
                    if i % w + 1 < w && edges[i] & JOIN_RIGHT != 0 {
                        nb.push(i + 1);
                    }
                    if i + w < w * h && edges[i] & JOIN_DOWN != 0 {
                        nb.push(i + w);
                    }
                    if i % w > 0 && edges[i - 1] & JOIN_RIGHT != 0 {
                        nb.push(i - 1);
                    }
                    if i >= w && edges[i - w] & JOIN_DOWN != 0 {
                        nb.push(i - w);
                    }
                    for j in nb {
                        if core(j) && comp[j] == usize::MAX {
                            comp[j] = s;
                            stack.push(j);
                        }
                    }
                }
            }
            let cores: Vec<usize> = (0..w * h).filter(|&i| core(i)).collect();
            let roots: Vec<u32> = cores
                .iter()
                .map(|&i| find(&mut r.parent, i as u32))
                .collect();
            for (a, &i) in cores.iter().enumerate().step_by(7) {
                for (b, &j) in cores.iter().enumerate() {
                    assert_eq!(
                        roots[a] == roots[b],
                        comp[i] == comp[j],
                        "trial {trial}: {i} {j}"
                    );
                }
            }
            // every pixel of the rectangle has its set and no label yet
            for v in rect.r0..rect.r1 {
                for u in rect.c0..rect.c1 {
                    let i = v * w + u;
                    assert_eq!(r.root_label[i], 0);
                    if !core(i) {
                        assert_eq!(r.parent[i], i as u32);
                    }
                }
            }
        }
    }

    fn whole(w: usize, h: usize) -> Rect {
        Rect {
            c0: 0,
            c1: w,
            r0: 0,
            r1: h,
        }
    }

    /// A `w` x `h` class image: CREASE where `crease(u, v)`, CORE elsewhere.
    fn creases_where(w: usize, h: usize, crease: impl Fn(usize, usize) -> bool) -> Vec<u8> {
        (0..w * h)
            .map(|i| if crease(i % w, i / w) { CREASE } else { CORE })
            .collect()
    }

    fn all_join(w: usize, h: usize) -> Vec<u8> {
        vec![JOIN_RIGHT | JOIN_DOWN; w * h]
    }

    #[test]
    fn a_band_column_splits_two_core_areas_and_is_shared_out() {
        // 10 x 4: columns 0-3 core, 4-5 band, 6-9 core; everything joinable
        let (w, h) = (10, 4);
        let class = creases_where(w, h, |u, _| (4..6).contains(&u));
        let mut r = Regions::default();
        r.run(w, h, whole(w, h), &class, &all_join(w, h), 1, 0.5);
        assert_eq!(r.sizes, vec![20, 20]);
        for v in 0..h {
            for u in 0..w {
                let want = if u < 5 { 1 } else { 2 };
                assert_eq!(r.label[v * w + u], want, "({u}, {v})");
            }
        }
    }

    #[test]
    fn a_gap_in_the_band_joins_the_sides() {
        let (w, h) = (10, 4);
        let class = creases_where(w, h, |u, v| u == 5 && v != 2);
        let mut r = Regions::default();
        r.run(w, h, whole(w, h), &class, &all_join(w, h), 1, 0.5);
        assert_eq!(r.sizes, vec![40]);
    }

    #[test]
    fn depth_edges_separate_and_all_band_objects_are_kept() {
        // two all-band blobs with no joinable edge between them
        let (w, h) = (8, 3);
        let class = vec![UNKNOWN; w * h];
        let mut edges = all_join(w, h);
        for v in 0..h {
            edges[v * w + 3] &= !JOIN_RIGHT;
        }
        let mut r = Regions::default();
        r.run(w, h, whole(w, h), &class, &edges, 1, 0.5);
        assert_eq!(r.sizes, vec![12, 12]);
    }

    #[test]
    fn small_pieces_join_the_neighbour_they_touch_most() {
        // a 6 x 6 core region, a 1-pixel core speck separated by band from it, and an isolated
        // 2-pixel region elsewhere (no joinable neighbour: kept as it is)
        let (w, h) = (12, 6);
        let mut class = vec![NONE; w * h];
        for v in 0..6 {
            for u in 0..6 {
                class[v * w + u] = CORE;
            }
        }
        class[2 * w + 6] = CREASE;
        class[2 * w + 7] = CORE;
        class[5 * w + 10] = CORE;
        class[5 * w + 11] = CORE;
        let mut edges = all_join(w, h);
        // the speck at (7, 2) reaches the big region only through the band pixel (6, 2); cut
        // the band pixel from the big region so that the speck claims it
        edges[2 * w + 5] &= !JOIN_RIGHT;
        let mut r = Regions::default();
        r.run(w, h, whole(w, h), &class, &edges, 1, 0.5);
        assert_eq!(r.sizes.len(), 3, "{:?}", r.sizes);
        // with min_size 5 the speck (2 px with its band) has no joinable neighbour either:
        // it and the isolated pair stay
        r.run(w, h, whole(w, h), &class, &edges, 5, 0.5);
        assert_eq!(r.sizes.len(), 3);
        // joinable again: the speck's band pixel was claimed by the big region first (breadth
        // first: it is one step from both), the speck joins it as a small piece
        let edges = all_join(w, h);
        r.run(w, h, whole(w, h), &class, &edges, 5, 0.5);
        assert_eq!(r.sizes.iter().copied().max(), Some(38), "{:?}", r.sizes);
        assert_eq!(r.sizes.len(), 2);
    }

    #[test]
    fn rect_rows_walk_the_rectangle_row_by_row() {
        let flat = |r: Rect, w: usize| rect_rows(r, w).flatten().collect::<Vec<_>>();
        let rect = |c0, c1, r0, r1| Rect { c0, c1, r0, r1 };
        assert_eq!(flat(rect(1, 3, 2, 4), 5), vec![11, 12, 16, 17]);
        assert_eq!(flat(rect(0, 3, 0, 2), 3), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(flat(Rect::default(), 7).len(), 0);
        // no columns; columns the wrong way round
        assert_eq!(flat(rect(2, 2, 0, 3), 7).len(), 0);
        assert_eq!(flat(rect(4, 2, 0, 3), 7).len(), 0);
    }

    #[test]
    fn empty_and_degenerate_images() {
        let mut r = Regions::default();
        r.run(0, 0, whole(0, 0), &[], &[], 10, 0.5);
        assert!(r.sizes.is_empty());
        r.run(3, 1, whole(3, 1), &[NONE; 3], &[0; 3], 1, 0.5);
        assert!(r.sizes.is_empty() && r.label.iter().all(|&l| l == 0));
    }
}
