//! Stage 5: Euclidean clustering.
//!
//! Clusters are the connected components of the graph that links two points closer than the
//! tolerance (what PCL's `EuclideanClusterExtraction` computes); components with fewer than
//! `min` or more than `max` points are dropped, the rest are numbered 1, 2, ... largest first.
//!
//! Two ways to get the same components:
//! - [`ClusterMethod::KdTree`]: the faithful reference, breadth-first search with radius
//!   queries on a kiddo k-d tree;
//! - [`ClusterMethod::Grid`]: cells of edge `tol / √3` (so all points of a cell are within the
//!   tolerance of each other and form one set), a union-find over cells, and for each pair of
//!   cells at most two cells apart a point-pair test that stops at the first link and is skipped
//!   when the two cells are already joined. Exact, and several times faster.

use crate::geometry::vec3::{dist2, norm2};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

pub use crate::config::ClusterMethod;

/// Largest dense cell grid the grid method allocates (cells); beyond it the k-d tree runs.
const GRID_LIMIT: u64 = 1 << 24;

#[derive(Debug, Default)]
pub struct Clustering {
    /// Per input point: 0 = in no kept cluster, k = member of cluster k (1-based, largest first).
    pub label: Vec<u32>,
    /// Size of cluster k at index k - 1.
    pub sizes: Vec<u32>,
    comp: Vec<u32>,
    // grid method buffers
    keys: Vec<u64>,
    scratch: Vec<u64>,
    sorted: Vec<[f32; 3]>,
    /// Bounding box of the points of each cell.
    cell_box: Vec<([f32; 3], [f32; 3])>,
    order: Vec<u32>,
    cell_start: Vec<u32>,
    cell_key: Vec<u64>,
    parent: Vec<u32>,
    grid: Vec<u32>,
    // k-d tree method buffers
    queue: Vec<u32>,
    // finishing
    comp_size: Vec<u32>,
    comp_first: Vec<u32>,
    comp_label: Vec<u32>,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

impl Clustering {
    /// Cluster `pts` (all finite) with tolerance `tol`, keeping sizes in `[min, max]`.
    pub fn run(&mut self, pts: &[[f32; 3]], tol: f32, min: u32, max: u32, method: ClusterMethod) {
        self.label.clear();
        self.sizes.clear();
        let n = pts.len();
        if n == 0 || !(tol.is_finite() && tol > 0.0) {
            self.label.resize(n, 0);
            return;
        }
        let done = match method {
            ClusterMethod::Grid => self.components_grid(pts, tol),
            ClusterMethod::KdTree => false,
        };
        if !done {
            self.components_kdtree(pts, tol);
        }
        self.finish(min, max);
    }

    /// Component id per point (any numbering, < n) into `self.comp`.
    fn components_kdtree(&mut self, pts: &[[f32; 3]], tol: f32) {
        let n = pts.len();
        const UNSET: u32 = u32::MAX;
        self.comp.clear();
        self.comp.resize(n, UNSET);
        let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(pts) else {
            // cannot build a tree: every point is its own component
            self.comp
                .iter_mut()
                .enumerate()
                .for_each(|(i, c)| *c = i as u32);
            return;
        };
        let r2 = tol * tol;
        for seed in 0..n {
            if self.comp[seed] != UNSET {
                continue;
            }
            let id = seed as u32;
            self.comp[seed] = id;
            self.queue.clear();
            self.queue.push(seed as u32);
            let mut head = 0;
            while head < self.queue.len() {
                let q = pts[self.queue[head] as usize];
                head += 1;
                let comp = &mut self.comp;
                let queue = &mut self.queue;
                tree.query(&q)
                    .within::<SquaredEuclidean<f32>>(r2)
                    .unsorted()
                    .visit(|hit| {
                        let j = hit.item as usize;
                        if comp[j] == UNSET {
                            comp[j] = id;
                            queue.push(j as u32);
                        }
                    });
            }
        }
    }

    /// Grid method; false when the grid would be too large (the caller falls back).
    fn components_grid(&mut self, pts: &[[f32; 3]], tol: f32) -> bool {
        let n = pts.len();
        let s = tol / 3f32.sqrt() * (1.0 - 1e-5);
        let inv = 1.0 / s;
        let (lo, hi) = crate::geometry::vec3::bounds(pts);
        let mut dims = [0u64; 3];
        for a in 0..3 {
            let c = ((hi[a] - lo[a]) * inv).floor();
            if !(c.is_finite() && c < 1e9) {
                return false;
            }
            // two empty cells of padding on each side: neighbour offsets need no bounds checks
            dims[a] = c as u64 + 1 + 4;
        }
        let cells = dims[0] as u128 * dims[1] as u128 * dims[2] as u128;
        if cells > GRID_LIMIT as u128 {
            return false;
        }
        let cells = cells as u64;
        let key_bits = 64 - (cells.max(1) - 1).leading_zeros();
        let idx_bits = 64 - ((n.max(1) - 1) as u64).leading_zeros();
        if key_bits + idx_bits > 64 {
            return false;
        }
        let (nx, nxy) = (dims[0], dims[0] * dims[1]);
        let cell_of = |p: &[f32; 3]| -> [u64; 3] {
            let mut c = [0u64; 3];
            for a in 0..3 {
                // non-negative: truncation = floor
                c[a] = (((p[a] - lo[a]) * inv).max(0.0) as u64).min(dims[a] - 5) + 2;
            }
            c
        };
        self.keys.clear();
        for (i, p) in pts.iter().enumerate() {
            let c = cell_of(p);
            let key = c[2] * nxy + c[1] * nx + c[0];
            self.keys.push((key << idx_bits) | i as u64);
        }
        super::radix::radix_sort(&mut self.keys, &mut self.scratch, idx_bits, key_bits);
        let mask = (1u64 << idx_bits) - 1;
        self.sorted.clear();
        self.order.clear();
        self.cell_start.clear();
        self.cell_key.clear();
        let mut prev = u64::MAX;
        for (j, &k) in self.keys.iter().enumerate() {
            let key = k >> idx_bits;
            let i = (k & mask) as usize;
            if key != prev {
                self.cell_start.push(j as u32);
                self.cell_key.push(key);
                prev = key;
            }
            self.sorted.push(pts[i]);
            self.order.push(i as u32);
        }
        let nc = self.cell_key.len();
        self.cell_start.push(n as u32);
        self.cell_box.clear();
        for c in 0..nc {
            let pts = &self.sorted[self.cell_start[c] as usize..self.cell_start[c + 1] as usize];
            let (mut lo, mut hi) = (pts[0], pts[0]);
            for p in &pts[1..] {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            self.cell_box.push((lo, hi));
        }
        if self.grid.len() < cells as usize {
            self.grid.resize(cells as usize, u32::MAX);
        }
        for (c, &k) in self.cell_key.iter().enumerate() {
            self.grid[k as usize] = c as u32;
        }
        self.parent.clear();
        self.parent.extend(0..nc as u32);
        let r2 = tol * tol;
        // forward half of the 5x5x5 neighbourhood, (dz, dy, dx) > (0, 0, 0) lexicographically,
        // as key offsets (all positive; the padding keeps them inside the grid)
        let mut offsets = [0u64; 62];
        let mut m = 0;
        for dz in 0..=2i64 {
            for dy in -2..=2i64 {
                for dx in -2..=2i64 {
                    if (dz, dy, dx) > (0, 0, 0) {
                        offsets[m] = (dz * nxy as i64 + dy * nx as i64 + dx) as u64;
                        m += 1;
                    }
                }
            }
        }
        debug_assert_eq!(m, 62);
        for c in 0..nc {
            let key = self.cell_key[c];
            let (c0, c1) = (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
            let mut ra = find(&mut self.parent, c as u32);
            for &off in &offsets {
                let d = self.grid[(key + off) as usize];
                if d == u32::MAX {
                    continue;
                }
                let rb = find(&mut self.parent, d);
                if ra == rb {
                    continue;
                }
                // the boxes' distance bounds every pair's from below (computed the same way:
                // the float operations are monotonic), so a far box rules out every pair
                let ((lc, hc), (ld, hd)) = (self.cell_box[c], self.cell_box[d as usize]);
                let g = [0, 1, 2].map(|a| (ld[a] - hc[a]).max(lc[a] - hd[a]).max(0.0));
                if norm2(g) > r2 {
                    continue;
                }
                let (d0, d1) = (
                    self.cell_start[d as usize] as usize,
                    self.cell_start[d as usize + 1] as usize,
                );
                let linked = self.sorted[c0..c1]
                    .iter()
                    .any(|p| self.sorted[d0..d1].iter().any(|&q| dist2(*p, q) <= r2));
                if linked {
                    let (a, b) = if ra < rb { (ra, rb) } else { (rb, ra) };
                    self.parent[b as usize] = a;
                    ra = a;
                }
            }
        }
        for &k in &self.cell_key {
            self.grid[k as usize] = u32::MAX;
        }
        self.comp.clear();
        self.comp.resize(n, 0);
        for c in 0..nc {
            let root = find(&mut self.parent, c as u32);
            // component id: the first sorted point of the root cell, mapped back to input order
            let id = self.order[self.cell_start[root as usize] as usize];
            for j in self.cell_start[c] as usize..self.cell_start[c + 1] as usize {
                self.comp[self.order[j] as usize] = id;
            }
        }
        true
    }

    /// From component ids to size-filtered clusters numbered largest first.
    fn finish(&mut self, min: u32, max: u32) {
        let n = self.comp.len();
        self.comp_size.clear();
        self.comp_size.resize(n, 0);
        self.comp_first.clear();
        for (i, &c) in self.comp.iter().enumerate() {
            if self.comp_size[c as usize] == 0 {
                self.comp_first.push(i as u32);
            }
            self.comp_size[c as usize] += 1;
        }
        // kept components: (size desc, first point asc)
        let mut kept: Vec<(u32, u32, u32)> = self
            .comp_first
            .iter()
            .map(|&f| {
                let c = self.comp[f as usize];
                (self.comp_size[c as usize], f, c)
            })
            .filter(|&(s, _, _)| s >= min && s <= max)
            .collect();
        kept.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        self.comp_label.clear();
        self.comp_label.resize(n, 0);
        for (k, &(s, _, c)) in kept.iter().enumerate() {
            self.comp_label[c as usize] = k as u32 + 1;
            self.sizes.push(s);
        }
        self.label.clear();
        self.label
            .extend(self.comp.iter().map(|&c| self.comp_label[c as usize]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(c: [f32; 3], n: usize, step: f32) -> Vec<[f32; 3]> {
        let mut v = vec![];
        for i in 0..n {
            for j in 0..n {
                v.push([c[0] + i as f32 * step, c[1] + j as f32 * step, c[2]]);
            }
        }
        v
    }

    #[test]
    fn separate_blobs_become_clusters_largest_first() {
        for method in [ClusterMethod::KdTree, ClusterMethod::Grid] {
            let mut pts = blob([0.0, 0.0, 1.0], 10, 0.005);
            pts.extend(blob([0.2, 0.0, 1.0], 12, 0.005));
            pts.extend(blob([0.5, 0.5, 1.0], 2, 0.005)); // too small
            let mut c = Clustering::default();
            c.run(&pts, 0.02, 10, 1000, method);
            assert_eq!(c.sizes, vec![144, 100], "{method:?}");
            assert!(c.label[..100].iter().all(|&l| l == 2));
            assert!(c.label[100..244].iter().all(|&l| l == 1));
            assert!(c.label[244..].iter().all(|&l| l == 0));
            // max size drops the big one
            c.run(&pts, 0.02, 10, 120, method);
            assert_eq!(c.sizes, vec![100]);
        }
    }

    #[test]
    fn a_chain_with_steps_below_the_tolerance_is_one_cluster() {
        let pts: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 * 0.019, 0.0, 1.0]).collect();
        for method in [ClusterMethod::KdTree, ClusterMethod::Grid] {
            let mut c = Clustering::default();
            c.run(&pts, 0.02, 1, 1000, method);
            assert_eq!(c.sizes, vec![200]);
            c.run(&pts, 0.018, 1, 1000, method);
            assert_eq!(c.sizes.len(), 200);
        }
    }

    #[test]
    fn absurd_parameters_give_empty_results() {
        let pts = blob([0.0, 0.0, 1.0], 5, 0.005);
        let mut c = Clustering::default();
        c.run(&pts, 0.0, 1, 100, ClusterMethod::Grid);
        assert!(c.sizes.is_empty());
        assert_eq!(c.label.len(), 25);
        c.run(&pts, 0.02, 50, 10, ClusterMethod::Grid);
        assert!(c.sizes.is_empty());
        // a tiny tolerance over a wide spread: grid too large -> k-d tree fallback
        let wide = vec![[0.0, 0.0, 0.0], [1000.0, 1000.0, 1000.0]];
        c.run(&wide, 1e-6, 1, 10, ClusterMethod::Grid);
        assert_eq!(c.sizes, vec![1, 1]);
    }
}
