//! Extremely randomized trees (Geurts, Ernst & Wehenkel 2006), this crate's own implementation.
//!
//! Each tree is grown on all training rows (no bootstrap). At a node, up to `max_features`
//! features that are not constant on the node's rows are drawn at random; for each a threshold
//! is drawn uniformly between its minimum and maximum on the node; the candidate with the lowest
//! weighted Gini impurity whose two sides keep at least `min_leaf` rows is the split. A node
//! that is pure, has fewer than `2 · min_leaf` rows or finds no valid split is a leaf. A class's
//! probability is the mean over the trees of the leaves' class fractions (not a majority vote).
//!
//! Trees need no standardisation. Training is deterministic in the seed: tree `t` draws from
//! its own xoshiro256++ stream (seed, t), so the forest is the same whether its trees are grown
//! on one thread or several.
//!
//! Storage (model file): per tree, nodes in preorder — node `i`'s left child is `i + 1`, its right
//! child `right[i]`; a leaf has `feature = LEAF` and `right` = its leaf number; a leaf's rows'
//! labels are kept (`leaf_labels[leaf_end[k − 1]..leaf_end[k]]`), which is smaller than a dense
//! class distribution per leaf. [`FastForest`] unpacks that at load into one contiguous array
//! of 8-byte nodes and sparse leaf fractions for prediction.

use crate::features::FeatureSet;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// `feature` value of a leaf.
pub const LEAF: u16 = u16::MAX;
/// Most training rows (a tree of n rows has at most 2n − 1 nodes, indexed by `u16`).
pub const MAX_ROWS: usize = 32_767;

/// Forest hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TreeParams {
    /// Number of trees.
    pub trees: usize,
    /// Features drawn per split; 0 = √d (rounded, the usual choice for classification).
    pub max_features: usize,
    /// Least rows in a leaf.
    pub min_leaf: usize,
    pub seed: u64,
}

impl Default for TreeParams {
    fn default() -> Self {
        TreeParams {
            trees: 200,
            max_features: 0,
            min_leaf: 1,
            seed: 1,
        }
    }
}

impl TreeParams {
    /// The number of features drawn per split for `d` features.
    pub fn features_per_split(&self, d: usize) -> usize {
        let m = if self.max_features == 0 {
            ((d as f64).sqrt().round() as usize).max(1)
        } else {
            self.max_features
        };
        m.clamp(1, d.max(1))
    }
}

/// One tree (see the module docs for the layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    pub feature: Vec<u16>,
    /// Go left when `x[feature] <= threshold`.
    pub threshold: Vec<f32>,
    pub right: Vec<u32>,
    pub leaf_end: Vec<u32>,
    pub leaf_labels: Vec<u16>,
}

/// A trained forest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreesModel {
    pub features: FeatureSet,
    pub params: TreeParams,
    pub n_features: usize,
    pub n_classes: usize,
    pub trees: Vec<Tree>,
}

/// Training failures.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TreeTrainError {
    #[error("invalid tree parameters: {0}")]
    BadParams(String),
    #[error("{rows} rows but {labels} labels")]
    Shape { rows: usize, labels: usize },
    #[error("row {row} has {got} features, expected {want}")]
    Width { row: usize, got: usize, want: usize },
    #[error("feature {0} of a row is not finite")]
    NotFinite(usize),
    #[error("label {label} outside 0..{n_classes}")]
    Label { label: usize, n_classes: usize },
}

struct Grower<'a> {
    x: &'a [Vec<f32>],
    y: &'a [usize],
    nc: usize,
    mf: usize,
    min_leaf: usize,
    rng: Xoshiro256PlusPlus,
    tree: Tree,
    counts: Vec<usize>,
    feats: Vec<usize>,
}

impl Grower<'_> {
    fn leaf(&mut self, rows: &[usize]) {
        let k = self.tree.leaf_end.len() as u32;
        self.tree.feature.push(LEAF);
        self.tree.threshold.push(0.0);
        self.tree.right.push(k);
        self.tree
            .leaf_labels
            .extend(rows.iter().map(|&r| self.y[r] as u16));
        self.tree.leaf_end.push(self.tree.leaf_labels.len() as u32);
    }

    /// Grows the subtree of `rows` (reordered in place: left rows first).
    fn grow(&mut self, rows: &mut [usize]) {
        let n = rows.len();
        let first = self.y[rows[0]];
        if n < 2 * self.min_leaf || rows.iter().all(|&r| self.y[r] == first) {
            self.leaf(rows);
            return;
        }
        let d = self.x[0].len();
        // Draw features without replacement (partial Fisher-Yates over all features), keeping
        // those not constant on this node, until `mf` are found or all were visited.
        for (i, f) in self.feats.iter_mut().enumerate() {
            *f = i;
        }
        let mut best: Option<(f64, usize, f32)> = None;
        let mut found = 0;
        let mut left_counts = vec![0usize; self.nc];
        for visited in 0..d {
            if found >= self.mf {
                break;
            }
            let j = self.rng.gen_range(visited..d);
            self.feats.swap(visited, j);
            let f = self.feats[visited];
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for &r in rows.iter() {
                let v = self.x[r][f];
                lo = lo.min(v);
                hi = hi.max(v);
            }
            if hi <= lo {
                continue;
            }
            found += 1;
            let u: f32 = self.rng.gen();
            let mut t = lo + u * (hi - lo);
            if t >= hi {
                t = lo;
            }
            left_counts.iter_mut().for_each(|c| *c = 0);
            let mut nl = 0usize;
            for &r in rows.iter() {
                if self.x[r][f] <= t {
                    left_counts[self.y[r]] += 1;
                    nl += 1;
                }
            }
            let nr = n - nl;
            if nl < self.min_leaf || nr < self.min_leaf {
                continue;
            }
            // Minimising n_L·gini_L + n_R·gini_R = maximising Σ n_Lc²/n_L + Σ n_Rc²/n_R.
            let (mut sl, mut sr) = (0f64, 0f64);
            for (c, &l) in left_counts.iter().enumerate() {
                let r = self.counts[c] - l;
                sl += (l * l) as f64;
                sr += (r * r) as f64;
            }
            let score = sl / nl as f64 + sr / nr as f64;
            if best.is_none_or(|b| score > b.0) {
                best = Some((score, f, t));
            }
        }
        let Some((_, f, t)) = best else {
            self.leaf(rows);
            return;
        };
        // Partition: left rows first (stable order is not needed, but keep it deterministic).
        let mut i = 0;
        for j in 0..n {
            if self.x[rows[j]][f] <= t {
                rows.swap(i, j);
                i += 1;
            }
        }
        let me = self.tree.feature.len();
        self.tree.feature.push(f as u16);
        self.tree.threshold.push(t);
        self.tree.right.push(0);
        let (l, r) = rows.split_at_mut(i);
        self.with_counts(l);
        self.grow(l);
        self.tree.right[me] = self.tree.feature.len() as u32;
        self.with_counts(r);
        self.grow(r);
    }

    fn with_counts(&mut self, rows: &[usize]) {
        self.counts.iter_mut().for_each(|c| *c = 0);
        for &r in rows {
            self.counts[self.y[r]] += 1;
        }
    }
}

fn grow_tree(
    x: &[Vec<f32>],
    y: &[usize],
    nc: usize,
    p: &TreeParams,
    mf: usize,
    index: usize,
) -> Tree {
    let seed = p
        .seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(index as u64 + 1);
    let mut g = Grower {
        x,
        y,
        nc,
        mf,
        min_leaf: p.min_leaf,
        rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        tree: Tree {
            feature: Vec::new(),
            threshold: Vec::new(),
            right: Vec::new(),
            leaf_end: Vec::new(),
            leaf_labels: Vec::new(),
        },
        counts: vec![0; nc],
        feats: vec![0; x[0].len()],
    };
    let mut rows: Vec<usize> = (0..x.len()).collect();
    g.with_counts(&rows);
    g.grow(&mut rows);
    g.tree
}

impl TreesModel {
    /// Grows the forest on rows `x` (all the same width, finite) with labels `y` in
    /// 0..n_classes. Uses up to two threads; the result does not depend on how many.
    pub fn train(
        features: FeatureSet,
        x: &[Vec<f32>],
        y: &[usize],
        n_classes: usize,
        params: TreeParams,
    ) -> Result<TreesModel, TreeTrainError> {
        if params.trees == 0 || params.trees > 100_000 || params.min_leaf == 0 {
            return Err(TreeTrainError::BadParams(format!("{params:?}")));
        }
        if n_classes < 2 || n_classes >= LEAF as usize {
            return Err(TreeTrainError::BadParams(format!("{n_classes} classes")));
        }
        if x.len() > MAX_ROWS {
            return Err(TreeTrainError::BadParams(format!(
                "{} rows; at most {MAX_ROWS} (a tree's node indices are 16-bit)",
                x.len()
            )));
        }
        if x.len() != y.len() || x.is_empty() {
            return Err(TreeTrainError::Shape {
                rows: x.len(),
                labels: y.len(),
            });
        }
        let d = x[0].len();
        if d == 0 || d >= LEAF as usize {
            return Err(TreeTrainError::BadParams(format!("{d} features")));
        }
        for (i, r) in x.iter().enumerate() {
            if r.len() != d {
                return Err(TreeTrainError::Width {
                    row: i,
                    got: r.len(),
                    want: d,
                });
            }
            if let Some(f) = r.iter().position(|v| !v.is_finite()) {
                return Err(TreeTrainError::NotFinite(f));
            }
        }
        if let Some(&l) = y.iter().find(|&&l| l >= n_classes) {
            return Err(TreeTrainError::Label {
                label: l,
                n_classes,
            });
        }
        let mf = params.features_per_split(d);
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .clamp(1, 2);
        let mut trees: Vec<Option<Tree>> = vec![None; params.trees];
        std::thread::scope(|s| {
            for (k, chunk) in trees.chunks_mut(params.trees.div_ceil(threads)).enumerate() {
                let start = k * params.trees.div_ceil(threads);
                s.spawn(move || {
                    for (i, slot) in chunk.iter_mut().enumerate() {
                        *slot = Some(grow_tree(x, y, n_classes, &params, mf, start + i));
                    }
                });
            }
        });
        Ok(TreesModel {
            features,
            params,
            n_features: d,
            n_classes,
            trees: trees.into_iter().flatten().collect(),
        })
    }

    /// Checks the stored trees (indices in range, preorder layout, labels below n_classes).
    pub fn validate(&self) -> Result<(), String> {
        if self.n_features != self.features.len() {
            return Err(format!(
                "forest has {} features, feature set {} has {}",
                self.n_features,
                self.features,
                self.features.len()
            ));
        }
        if self.trees.is_empty() {
            return Err("forest has no tree".into());
        }
        for (t, tr) in self.trees.iter().enumerate() {
            let n = tr.feature.len();
            let bad = |m: &str| Err(format!("tree {t}: {m}"));
            if n == 0 || tr.threshold.len() != n || tr.right.len() != n {
                return bad("node arrays of different lengths");
            }
            if n > u16::MAX as usize {
                return bad("more than 65535 nodes");
            }
            let leaves = tr.feature.iter().filter(|&&f| f == LEAF).count();
            if leaves != tr.leaf_end.len() || 2 * leaves != n + 1 {
                return bad("leaf count does not match the nodes");
            }
            let mut prev = 0u32;
            for &e in &tr.leaf_end {
                if e <= prev || e as usize > tr.leaf_labels.len() {
                    return bad("leaf label ranges not increasing");
                }
                prev = e;
            }
            if prev as usize != tr.leaf_labels.len() {
                return bad("leaf labels beyond the last leaf");
            }
            if tr.leaf_labels.iter().any(|&l| l as usize >= self.n_classes) {
                return bad("leaf label outside the classes");
            }
            for i in 0..n {
                let f = tr.feature[i];
                if f == LEAF {
                    if tr.right[i] as usize >= leaves {
                        return bad("leaf number out of range");
                    }
                } else if f as usize >= self.n_features
                    || (tr.right[i] as usize) <= i + 1
                    || tr.right[i] as usize >= n
                    || !tr.threshold[i].is_finite()
                {
                    return bad("split node out of range");
                }
            }
        }
        Ok(())
    }

    /// Mean leaf class fractions of a feature row (slow path; [`FastForest`] is what the
    /// daemon uses).
    pub fn probabilities(&self, x: &[f32]) -> Vec<f32> {
        FastForest::new(self).probabilities(x)
    }
}

/// Trees walked together in lock step by [`FastForest::probabilities`].
pub const LANES: usize = 8;

/// The forest unpacked for prediction, compact and walked without branches:
/// - one 8-byte node (threshold, feature, right child relative to the tree's first node) per
///   node, trees concatenated; a leaf is a node that loops to itself (threshold NaN, so
///   `x <= threshold` is false and the walk takes the "right" child, which is the leaf);
/// - trees are walked [`LANES`] at a time in lock step, a fixed number of steps (the deepest
///   tree of the group; groups are formed of trees of similar depth), each step a conditional
///   select, so the CPU overlaps the lanes' loads and mispredicts nothing;
/// - each tree's leaf is then looked up (`leaf_of`) and its sparse (class, fraction / trees)
///   entries added **in tree order**, so the sums are bit for bit those of walking the stored
///   trees one by one (adding only the non-zero fractions changes nothing: +0.0).
#[derive(Debug, Clone, PartialEq)]
pub struct FastForest {
    nodes: Vec<Node>,
    /// Global leaf number of each node (leaves only; read once per tree).
    leaf_of: Vec<u32>,
    roots: Vec<u32>,
    /// Trees in walking order (by depth) and the steps of each group of [`LANES`].
    order: Vec<u32>,
    steps: Vec<u16>,
    /// Per leaf number (global): start of its entries in `entries`, end = next start.
    leaf_start: Vec<u32>,
    entries: Vec<(u16, f32)>,
    nc: usize,
    d: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    /// Split: the threshold; leaf: NaN.
    threshold: f32,
    /// Split: the feature; leaf: 0.
    feature: u16,
    /// Split: right child − the tree's first node; leaf: its own index − the first node.
    right: u16,
}

/// Depth (edges on the longest root-leaf path) of a preorder tree.
fn depth(t: &Tree) -> usize {
    // Preorder: a node's depth is known when it is reached; the right child's depth is pushed.
    let n = t.feature.len();
    let mut d = vec![0usize; n];
    let mut max = 0;
    for i in 0..n {
        max = max.max(d[i]);
        if t.feature[i] != LEAF {
            if i + 1 < n {
                d[i + 1] = d[i] + 1;
            }
            let di = d[i];
            if let Some(r) = d.get_mut(t.right[i] as usize) {
                *r = di + 1;
            }
        }
    }
    max
}

impl FastForest {
    /// Unpacks a validated model.
    pub fn new(m: &TreesModel) -> FastForest {
        let nc = m.n_classes;
        let mut nodes = Vec::new();
        let mut leaf_of = Vec::new();
        let mut roots = Vec::with_capacity(m.trees.len());
        let mut leaf_start = Vec::new();
        let mut entries = Vec::new();
        let scale = 1.0 / m.trees.len() as f32;
        let mut depths = Vec::with_capacity(m.trees.len());
        for t in &m.trees {
            let base = nodes.len() as u32;
            roots.push(base);
            depths.push(depth(t));
            let leaf_base = leaf_start.len() as u32;
            let mut start = 0usize;
            for &e in &t.leaf_end {
                let labels = &t.leaf_labels[start..e as usize];
                let mut dist = vec![0f32; nc];
                for &l in labels {
                    dist[l as usize] += 1.0;
                }
                let w = scale / labels.len().max(1) as f32;
                leaf_start.push(entries.len() as u32);
                for (c, v) in dist.iter().enumerate() {
                    if *v > 0.0 {
                        entries.push((c as u16, v * w));
                    }
                }
                start = e as usize;
            }
            for i in 0..t.feature.len() {
                let leaf = t.feature[i] == LEAF;
                let own = |k: usize| k.min(u16::MAX as usize) as u16;
                nodes.push(if leaf {
                    Node {
                        threshold: f32::NAN,
                        feature: 0,
                        right: own(i),
                    }
                } else {
                    Node {
                        threshold: t.threshold[i],
                        feature: t.feature[i],
                        right: own(t.right[i] as usize),
                    }
                });
                leaf_of.push(if leaf { leaf_base + t.right[i] } else { 0 });
            }
        }
        leaf_start.push(entries.len() as u32);
        let mut order: Vec<u32> = (0..m.trees.len() as u32).collect();
        order.sort_by_key(|&t| (depths[t as usize], t));
        let steps = order
            .chunks(LANES)
            .map(|g| {
                g.iter()
                    .map(|&t| depths[t as usize])
                    .max()
                    .unwrap_or(0)
                    .min(u16::MAX as usize) as u16
            })
            .collect();
        FastForest {
            nodes,
            leaf_of,
            roots,
            order,
            steps,
            leaf_start,
            entries,
            nc,
            d: m.n_features,
        }
    }

    /// Class probabilities (sum 1) of a feature row. A missing or NaN feature goes right, like
    /// any value above the threshold.
    pub fn probabilities(&self, x: &[f32]) -> Vec<f32> {
        debug_assert_eq!(x.len(), self.d);
        let mut leaf = vec![0u32; self.roots.len()];
        let at = |f: u16| x.get(f as usize).copied().unwrap_or(f32::NAN);
        for (g, &steps) in self.order.chunks(LANES).zip(&self.steps) {
            let mut base = [0usize; LANES];
            for (l, b) in base.iter_mut().enumerate() {
                // A short last group repeats its first tree in the spare lanes.
                *b = self.roots[g.get(l).copied().unwrap_or(g[0]) as usize] as usize;
            }
            let mut idx = base;
            for _ in 0..steps {
                for l in 0..LANES {
                    let n = self.nodes[idx[l]];
                    let left = idx[l] + 1;
                    let right = base[l] + n.right as usize;
                    // A select by mask: a data-dependent branch here would mispredict half
                    // the time.
                    let m = ((at(n.feature) <= n.threshold) as usize).wrapping_neg();
                    idx[l] = (left & m) | (right & !m);
                }
            }
            for (l, &t) in g.iter().enumerate() {
                leaf[t as usize] = self.leaf_of[idx[l]];
            }
        }
        let mut p = vec![0f32; self.nc];
        for &l in &leaf {
            let l = l as usize;
            let (a, b) = (self.leaf_start[l] as usize, self.leaf_start[l + 1] as usize);
            for &(c, v) in &self.entries[a..b] {
                p[c as usize] += v;
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set() -> FeatureSet {
        FeatureSet::parse("A,C").unwrap()
    }

    /// The knobs the tests turn: trees, least rows per leaf, seed (√d features per split).
    fn params(trees: usize, min_leaf: usize, seed: u64) -> TreeParams {
        TreeParams {
            trees,
            min_leaf,
            seed,
            ..Default::default()
        }
    }

    /// A forest of the three test classes on `set()`.
    fn fit(x: &[Vec<f32>], y: &[usize], p: TreeParams) -> TreesModel {
        TreesModel::train(set(), x, y, 3, p).unwrap()
    }

    /// Two noisy Gaussian-ish blobs per class in 4-D (class c near (c, c, 0, 0)).
    fn data(n: usize, seed: u64) -> (Vec<Vec<f32>>, Vec<usize>) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let c = i % 3;
            let mut r = vec![0f32; 4];
            for (k, v) in r.iter_mut().enumerate() {
                let centre = if k < 2 { c as f32 } else { 0.0 };
                *v = centre + 0.3 * (rng.gen::<f32>() - 0.5) * 2.0;
            }
            x.push(r);
            y.push(c);
        }
        (x, y)
    }

    #[test]
    fn separable_classes_are_learnt_and_probabilities_sum_to_one() {
        let (x, y) = data(150, 3);
        let m = fit(&x, &y, params(50, 1, 1));
        assert_eq!(m.trees.len(), 50);
        let (xt, yt) = data(60, 4);
        let fast = FastForest::new(&m);
        let mut ok = 0;
        for (r, &c) in xt.iter().zip(&yt) {
            let pr = fast.probabilities(r);
            assert!((pr.iter().sum::<f32>() - 1.0).abs() < 1e-4);
            let best = (0..3).max_by(|&a, &b| pr[a].total_cmp(&pr[b])).unwrap();
            ok += (best == c) as usize;
        }
        assert_eq!(ok, 60);
        // Fully grown: every training row is classified correctly by its own leaves.
        for (r, &c) in x.iter().zip(&y) {
            assert!(fast.probabilities(r)[c] > 0.5);
        }
    }

    #[test]
    fn deterministic_in_the_seed_and_validated_layout() {
        let (x, y) = data(90, 5);
        let p = params(9, 1, 7);
        let a = fit(&x, &y, p);
        let b = fit(&x, &y, p);
        assert_eq!(a, b);
        let c = fit(&x, &y, TreeParams { seed: 8, ..p });
        assert_ne!(a.trees, c.trees);
        // Every tree is a valid preorder binary tree holding each row once (A,C has 4 values,
        // the rows have 4 features).
        for t in &a.trees {
            assert_eq!(t.leaf_labels.len(), 90);
            assert_eq!(2 * t.leaf_end.len(), t.feature.len() + 1);
        }
        assert_eq!(a.validate(), Ok(()));
        for (what, f) in [
            ("right child before its parent", 0usize),
            ("leaf number out of range", 1),
            ("label outside the classes", 2),
            ("feature out of range", 3),
        ] {
            let mut broken = a.clone();
            let t = &mut broken.trees[0];
            let leaf = t.feature.iter().position(|&f| f == LEAF).unwrap();
            match f {
                0 => t.right[0] = 0,
                1 => t.right[leaf] = 10_000,
                2 => t.leaf_labels[0] = 3,
                _ => t.feature[0] = 4,
            }
            assert!(broken.validate().is_err(), "{what} accepted");
        }
    }

    /// The plain reading of the stored trees: walk each, average its leaf's label fractions.
    fn reference(m: &TreesModel, x: &[f32]) -> Vec<f32> {
        let mut p = vec![0f32; m.n_classes];
        for t in &m.trees {
            let mut i = 0usize;
            while t.feature[i] != LEAF {
                i = if x[t.feature[i] as usize] <= t.threshold[i] {
                    i + 1
                } else {
                    t.right[i] as usize
                };
            }
            let k = t.right[i] as usize;
            let a = if k == 0 {
                0
            } else {
                t.leaf_end[k - 1] as usize
            };
            let labels = &t.leaf_labels[a..t.leaf_end[k] as usize];
            let mut dist = vec![0f32; m.n_classes];
            for &l in labels {
                dist[l as usize] += 1.0;
            }
            let w = (1.0 / m.trees.len() as f32) / labels.len() as f32;
            for (q, d) in p.iter_mut().zip(&dist) {
                *q += d * w;
            }
        }
        p
    }

    #[test]
    fn compact_forest_predicts_exactly_like_the_stored_trees() {
        let (x, y) = data(120, 8);
        let p = params(25, 2, 1);
        let m = fit(&x, &y, p);
        let fast = FastForest::new(&m);
        let (xt, _) = data(50, 9);
        for r in x.iter().chain(&xt) {
            assert_eq!(fast.probabilities(r), reference(&m, r));
        }
    }

    #[test]
    fn lock_step_forest_gives_exactly_the_stored_trees_probabilities() {
        // Fully grown trees on overlapping classes have very different depths; 43 trees leave
        // a short last group of lanes. Rows: the training rows, new rows, rows with NaN and
        // infinite features (NaN goes right, as in the reference walk).
        let (mut x, y) = data(200, 21);
        for r in x.iter_mut() {
            r[0] += 2.0 * (r[3] - 0.1 * r[2]);
        }
        let p = params(43, 1, 3);
        let m = fit(&x, &y, p);
        let depths: Vec<usize> = m.trees.iter().map(depth).collect();
        assert!(depths.iter().max() > depths.iter().min(), "{depths:?}");
        const { assert!(43 % LANES != 0) };
        let fast = FastForest::new(&m);
        let (xt, _) = data(80, 22);
        let mut odd = Vec::new();
        for (i, r) in xt.iter().take(8).enumerate() {
            let mut r = r.clone();
            r[i % 4] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::NAN][i % 4];
            odd.push(r);
        }
        for r in x.iter().chain(&xt).chain(&odd) {
            assert_eq!(fast.probabilities(r), reference(&m, r), "row {r:?}");
        }
        // A forest of single leaves (one class only) walks no step.
        let one = fit(&x[..10], &[1; 10], p);
        assert!(one.trees.iter().all(|t| t.feature.len() == 1));
        let p1 = FastForest::new(&one).probabilities(&x[0]);
        assert_eq!(p1, reference(&one, &x[0]));
        assert!(
            p1[0] == 0.0 && p1[2] == 0.0 && (p1[1] - 1.0).abs() < 1e-6,
            "{p1:?}"
        );
    }

    #[test]
    fn min_leaf_bounds_the_leaves_and_bad_input_is_refused() {
        let (x, y) = data(90, 6);
        let p = params(5, 5, 1);
        let m = fit(&x, &y, p);
        for t in &m.trees {
            let mut s = 0u32;
            for &e in &t.leaf_end {
                assert!(e - s >= 5, "leaf of {} rows", e - s);
                s = e;
            }
        }
        let p0 = TreeParams { trees: 0, ..p };
        assert!(TreesModel::train(set(), &x, &y, 3, p0).is_err());
        let mut xn = x.clone();
        xn[3][1] = f32::NAN;
        assert_eq!(
            TreesModel::train(set(), &xn, &y, 3, p),
            Err(TreeTrainError::NotFinite(1))
        );
        assert!(TreesModel::train(set(), &x, &y[1..], 3, p).is_err());
        assert!(TreesModel::train(set(), &x, &y, 2, p).is_err());
    }
}
