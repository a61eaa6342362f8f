//! Segmentation quality against mOSD ground truth, with exactly the rule of the PCL baseline
//! (`../shared/bench/pcl-baseline/README.md`):
//!
//! - ground-truth objects are labels ≥ 20 divided by 10; only valid points (x, y and z finite)
//!   count; every valid point carries the cluster id of its voxel (0 = none);
//! - objects with fewer than 100 valid points are ignored;
//! - **recall**: objects with some cluster of IoU ≥ 0.5, over all objects;
//! - **over**: objects split into ≥ 2 clusters that each hold ≥ 20 % of the object's points;
//! - **under**: clusters that each hold ≥ 20 % of the points of each of ≥ 2 (counted) objects.
//!
//! Two additions, not in the baseline's rule:
//! - **over1**: `over` counted only for objects annotated as one part (a single label value
//!   over all their valid points). mOSD gives the separate pieces of an occluded object their
//!   own label values (30, 31, ...) and the rule above merges them into one object, so a
//!   segmentation that correctly keeps the pieces apart scores them as "over";
//! - **overlap P/R/F** of the learning-based papers (UOIS-Net's protocol): clusters are matched
//!   one-to-one to objects by the Hungarian method, maximising the summed per-pair F-measure;
//!   precision = matched intersection / all cluster points, recall = matched intersection /
//!   all object points, F = 2PR/(P+R); per frame, then averaged over frames.

use std::collections::BTreeMap;

pub const MIN_OBJECT_PX: u64 = 100;
pub const IOU_MATCH: f64 = 0.5;
pub const COVER_FRAC: f64 = 0.2;

/// A struct of counts and sums with `add`, which adds another's field by field: the fields
/// are listed once, so none can be left out of the sum over frames.
macro_rules! summed {
    ($(#[$m:meta])* pub struct $name:ident { $($(#[$fm:meta])* pub $f:ident: $t:ty,)* }) => {
        $(#[$m])*
        pub struct $name {
            $($(#[$fm])* pub $f: $t,)*
        }

        impl $name {
            /// Adds `o`'s counts and sums to these (frames to a total).
            pub fn add(&mut self, o: &$name) {
                $(self.$f += o.$f;)*
            }
        }
    };
}

summed! {
    /// Scores of one frame (or sums over frames).
    #[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
    pub struct Quality {
        pub frames: u32,
        /// Ground-truth objects with ≥ 100 valid points.
        pub objects: u32,
        pub small_ignored: u32,
        /// Objects with a cluster of IoU ≥ 0.5.
        pub matched: u32,
        pub over_seg: u32,
        /// Over-segmentations of objects annotated as one part.
        pub over_seg_one_part: u32,
        pub under_seg: u32,
        pub clusters: u32,
        /// Clusters with IoU < 0.5 against every object.
        pub unmatched_clusters: u32,
        pub sum_best_iou: f64,
        /// Sums over frames of the overlap precision, recall and F-measure (UOIS-Net's protocol);
        /// see [`Quality::overlap`].
        pub sum_overlap_p: f64,
        pub sum_overlap_r: f64,
        pub sum_overlap_f: f64,
    }
}

impl Quality {
    pub fn recall(&self) -> f64 {
        if self.objects == 0 {
            f64::NAN
        } else {
            self.matched as f64 / self.objects as f64
        }
    }

    pub fn mean_best_iou(&self) -> f64 {
        if self.objects == 0 {
            f64::NAN
        } else {
            self.sum_best_iou / self.objects as f64
        }
    }

    /// Mean overlap (precision, recall, F-measure) over the frames, in [0, 1].
    pub fn overlap(&self) -> (f64, f64, f64) {
        let n = self.frames.max(1) as f64;
        (
            self.sum_overlap_p / n,
            self.sum_overlap_r / n,
            self.sum_overlap_f / n,
        )
    }
}

/// One ground-truth object of a frame, as the rule saw it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ObjectDetail {
    /// Object id: the mOSD label divided by 10.
    pub object: u32,
    /// Valid points.
    pub points: u64,
    /// Counted (at least [`MIN_OBJECT_PX`] points).
    pub counted: bool,
    /// Annotated as one part (one label value).
    pub one_part: bool,
    /// The cluster of the best IoU (0 = none) and that IoU.
    pub best_cluster: u32,
    pub best_iou: f64,
    /// Clusters holding at least [`COVER_FRAC`] of the object: (cluster id, share).
    pub covering: Vec<(u32, f64)>,
}

impl ObjectDetail {
    /// No cluster with IoU ≥ [`IOU_MATCH`].
    pub fn missed(&self) -> bool {
        self.counted && self.best_iou < IOU_MATCH
    }
    /// Split into two or more clusters (`over`).
    pub fn over(&self) -> bool {
        self.counted && self.covering.len() >= 2
    }
}

/// What went right and wrong in one frame: every object, and the under-segmenting clusters
/// with the counted objects each holds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FrameDetail {
    pub objects: Vec<ObjectDetail>,
    pub under: Vec<(u32, Vec<u32>)>,
}

/// Score one frame. `points` are the original points (validity = all three coordinates
/// finite), `gt` their labels, `pred` the cluster id of each point (0 = none), all the same
/// length.
pub fn score<T: Copy + Into<u32>>(points: &[[f32; 3]], gt: &[u32], pred: &[T]) -> Quality {
    score_detailed(points, gt, pred).0
}

/// [`score`], and per object and cluster what the score is made of.
pub fn score_detailed<T: Copy + Into<u32>>(
    points: &[[f32; 3]],
    gt: &[u32],
    pred: &[T],
) -> (Quality, FrameDetail) {
    let n = points.len().min(gt.len()).min(pred.len());
    let valid = |i: usize| {
        let p = &points[i];
        p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
    };
    let mut obj_index: BTreeMap<u32, usize> = BTreeMap::new();
    // the label value of each object's first valid point, and whether all agree
    let mut first_label: BTreeMap<u32, (u32, bool)> = BTreeMap::new();
    let mut nc = 0usize;
    for i in 0..n {
        if !valid(i) {
            continue;
        }
        if gt[i] >= 20 {
            obj_index.entry(gt[i] / 10).or_insert(0);
            let e = first_label.entry(gt[i] / 10).or_insert((gt[i], true));
            e.1 &= e.0 == gt[i];
        }
        nc = nc.max(pred[i].into() as usize);
    }
    for (k, v) in obj_index.values_mut().enumerate() {
        *v = k;
    }
    let one_part: Vec<bool> = first_label.values().map(|e| e.1).collect();
    let no = obj_index.len();
    let mut osize = vec![0u64; no];
    let mut csize = vec![0u64; nc];
    let mut inter = vec![0u64; no * nc];
    for i in 0..n {
        if !valid(i) {
            continue;
        }
        let c = pred[i].into() as usize;
        let o = (gt[i] >= 20).then(|| obj_index[&(gt[i] / 10)]);
        if let Some(o) = o {
            osize[o] += 1;
        }
        if c > 0 {
            csize[c - 1] += 1;
            if let Some(o) = o {
                inter[o * nc + c - 1] += 1;
            }
        }
    }
    let iou = |o: usize, c: usize| {
        let i = inter[o * nc + c] as f64;
        let u = (osize[o] + csize[c]) as f64 - i;
        if u > 0.0 {
            i / u
        } else {
            0.0
        }
    };
    let mut q = Quality {
        frames: 1,
        clusters: nc as u32,
        ..Default::default()
    };
    let mut counted = vec![false; no];
    let mut detail = FrameDetail::default();
    let ids: Vec<u32> = obj_index.keys().copied().collect();
    for o in 0..no {
        let mut best = 0f64;
        let mut best_c = 0u32;
        let mut covering = 0;
        let mut cover = Vec::new();
        for c in 0..nc {
            let v = iou(o, c);
            if v > best {
                best = v;
                best_c = c as u32 + 1;
            }
            if inter[o * nc + c] as f64 >= COVER_FRAC * osize[o] as f64 {
                covering += 1;
                cover.push((c as u32 + 1, inter[o * nc + c] as f64 / osize[o] as f64));
            }
        }
        detail.objects.push(ObjectDetail {
            object: ids[o],
            points: osize[o],
            counted: osize[o] >= MIN_OBJECT_PX,
            one_part: one_part[o],
            best_cluster: best_c,
            best_iou: best,
            covering: cover,
        });
        if osize[o] < MIN_OBJECT_PX {
            q.small_ignored += 1;
            continue;
        }
        counted[o] = true;
        q.objects += 1;
        q.sum_best_iou += best;
        if best >= IOU_MATCH {
            q.matched += 1;
        }
        if covering >= 2 {
            q.over_seg += 1;
            if one_part[o] {
                q.over_seg_one_part += 1;
            }
        }
    }
    for c in 0..nc {
        let mut covered = Vec::new();
        let mut best = 0f64;
        for o in 0..no {
            best = best.max(iou(o, c));
            if counted[o] && inter[o * nc + c] as f64 >= COVER_FRAC * osize[o] as f64 {
                covered.push(ids[o]);
            }
        }
        if covered.len() >= 2 {
            q.under_seg += 1;
            detail.under.push((c as u32 + 1, covered));
        }
        if best < IOU_MATCH {
            q.unmatched_clusters += 1;
        }
    }
    // overlap P/R/F: Hungarian matching on the per-pair F-measure (all objects, as UOIS-Net)
    let (op, or) = {
        let f = |o: usize, c: usize| {
            let i = inter[o * nc + c] as f64;
            if i == 0.0 {
                0.0
            } else {
                2.0 * i / (osize[o] + csize[c]) as f64
            }
        };
        let weights: Vec<f64> = (0..no * nc)
            .map(|k| f(k / nc.max(1), k % nc.max(1)))
            .collect();
        let pairs = max_weight_matching(no, nc, &weights);
        let matched: u64 = pairs.iter().map(|&(o, c)| inter[o * nc + c]).sum();
        let (sc, so): (u64, u64) = (csize.iter().sum(), osize.iter().sum());
        (
            if sc > 0 {
                matched as f64 / sc as f64
            } else {
                0.0
            },
            if so > 0 {
                matched as f64 / so as f64
            } else {
                0.0
            },
        )
    };
    q.sum_overlap_p = op;
    q.sum_overlap_r = or;
    q.sum_overlap_f = if op + or > 0.0 {
        2.0 * op * or / (op + or)
    } else {
        0.0
    };
    (q, detail)
}

/// A one-to-one matching of rows to columns that maximises the summed weight (`weights` is
/// `rows` × `cols`, row-major, all ≥ 0): the Hungarian method (Kuhn–Munkres with potentials,
/// O(n³)) on the square matrix padded with zeros. Pairs of zero weight are left out.
pub fn max_weight_matching(rows: usize, cols: usize, weights: &[f64]) -> Vec<(usize, usize)> {
    let n = rows.max(cols);
    if n == 0 {
        return Vec::new();
    }
    let wmax = weights.iter().copied().fold(0.0f64, f64::max);
    // minimise cost = wmax - weight; 1-based arrays as in the classic formulation
    let cost = |i: usize, j: usize| {
        if i <= rows && j <= cols {
            wmax - weights[(i - 1) * cols + (j - 1)]
        } else {
            wmax
        }
    };
    let mut u = vec![0f64; n + 1];
    let mut v = vec![0f64; n + 1];
    let mut p = vec![0usize; n + 1]; // p[j] = row matched to column j
    let mut way = vec![0usize; n + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0usize;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=n {
                if used[j] {
                    continue;
                }
                let cur = cost(i0, j) - u[i0] - v[j];
                if cur < minv[j] {
                    minv[j] = cur;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    (1..=n)
        .filter(|&j| p[j] >= 1 && p[j] <= rows && j <= cols)
        .map(|j| (p[j] - 1, j - 1))
        .filter(|&(r, c)| weights[r * cols + c] > 0.0)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_split_and_merged_segmentations_score_as_defined() {
        // object 2 (labels 20, 21: two parts of one object) = points 0..200,
        // object 3 = 200..400, table = 400..500, an invalid point at the end
        let mut pts = vec![[0.0f32, 0.0, 1.0]; 501];
        pts[500] = [0.0, 0.0, f32::NAN];
        let mut gt = vec![0u32; 501];
        gt[..100].fill(20);
        gt[100..200].fill(21);
        gt[200..400].fill(30);
        gt[400..500].fill(1);
        gt[500] = 30;
        let mut pred = vec![0u16; 501];
        pred[..200].fill(1);
        pred[200..400].fill(2);
        pred[500] = 3; // invalid: ignored
        let q = score(&pts, &gt, &pred);
        assert_eq!(
            (q.objects, q.matched, q.over_seg, q.under_seg),
            (2, 2, 0, 0)
        );
        assert_eq!(q.clusters, 2);
        assert!((q.mean_best_iou() - 1.0).abs() < 1e-12);
        // one cluster for both objects: IoU 0.5 each -> still matched; one under-segmentation
        pred[..400].fill(1);
        let q = score(&pts, &gt, &pred);
        assert_eq!((q.matched, q.over_seg, q.under_seg), (2, 0, 1));
        // object 2 split 40/60, object 3 missing
        pred.fill(0);
        pred[..80].fill(1);
        pred[80..200].fill(2);
        let q = score(&pts, &gt, &pred);
        assert_eq!((q.matched, q.over_seg, q.under_seg), (1, 1, 0));
        assert!((q.recall() - 0.5).abs() < 1e-12);
        // the details name what failed: object 2 over (clusters 1, 2), object 3 missed
        let (_, d) = score_detailed(&pts, &gt, &pred);
        let o2 = d.objects.iter().find(|o| o.object == 2).unwrap();
        assert!(o2.over() && !o2.missed() && !o2.one_part);
        assert_eq!(
            o2.covering.iter().map(|c| c.0).collect::<Vec<_>>(),
            vec![1, 2]
        );
        assert_eq!((o2.best_cluster, o2.points), (2, 200));
        let o3 = d.objects.iter().find(|o| o.object == 3).unwrap();
        assert!(o3.missed() && !o3.over() && o3.best_cluster == 0);
        pred[..400].fill(1);
        let (_, d) = score_detailed(&pts, &gt, &pred);
        assert_eq!(d.under, vec![(1, vec![2, 3])]);
        // a small object is ignored
        gt[200..400].fill(0);
        gt[200..250].fill(40);
        let q = score(&pts, &gt, &pred);
        assert_eq!((q.objects, q.small_ignored), (1, 1));
    }

    #[test]
    fn over1_counts_only_objects_of_one_part_and_overlap_is_one_when_perfect() {
        // object 2 = two parts (20, 21), object 3 = one part (30); each split in two clusters
        let pts = vec![[0.0f32, 0.0, 1.0]; 400];
        let mut gt = vec![0u32; 400];
        gt[..100].fill(20);
        gt[100..200].fill(21);
        gt[200..400].fill(30);
        let mut pred = vec![0u32; 400];
        pred[..100].fill(1);
        pred[100..200].fill(2);
        pred[200..300].fill(3);
        pred[300..400].fill(4);
        let q = score(&pts, &gt, &pred);
        assert_eq!((q.over_seg, q.over_seg_one_part), (2, 1));
        // perfect: P = R = F = 1
        pred[..200].fill(1);
        pred[200..400].fill(2);
        let q = score(&pts, &gt, &pred);
        let (p, r, f) = q.overlap();
        assert!((p - 1.0).abs() < 1e-12 && (r - 1.0).abs() < 1e-12 && (f - 1.0).abs() < 1e-12);
        // object 3 split 150/50: the matching takes the 150 piece; P = 350/400, R = 350/400
        pred[350..400].fill(3);
        let q = score(&pts, &gt, &pred);
        let (p, r, _) = q.overlap();
        assert!((p - 350.0 / 400.0).abs() < 1e-12, "{p}");
        assert!((r - 350.0 / 400.0).abs() < 1e-12, "{r}");
        // a spurious cluster on the table lowers precision only
        gt[..50].fill(1);
        let q = score(&pts, &gt, &pred);
        let (p, r, _) = q.overlap();
        assert!((p - 300.0 / 400.0).abs() < 1e-12, "{p}");
        assert!((r - 300.0 / 350.0).abs() < 1e-12, "{r}");
    }

    #[test]
    fn the_hungarian_matching_finds_the_best_assignment() {
        // greedy would take (0, 0) = 0.9 and then (1, 1) = 0.1; the best is 0.8 + 0.8
        let w = [0.9, 0.8, 0.8, 0.1];
        let mut m = max_weight_matching(2, 2, &w);
        m.sort();
        assert_eq!(m, vec![(0, 1), (1, 0)]);
        // rectangular, and zero-weight pairs left out
        let w = [0.0, 0.5, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(max_weight_matching(2, 3, &w), vec![(0, 1)]);
        let w = [0.2, 0.0, 0.7];
        assert_eq!(max_weight_matching(3, 1, &w), vec![(2, 0)]);
        assert!(max_weight_matching(0, 4, &[]).is_empty());
        // brute force on random 5 x 4 matrices
        let mut seed = 12345u64;
        for _ in 0..200 {
            let w: Vec<f64> = (0..20)
                .map(|_| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (seed >> 40) as f64 / (1u64 << 24) as f64
                })
                .collect();
            let got: f64 = max_weight_matching(5, 4, &w)
                .iter()
                .map(|&(r, c)| w[r * 4 + c])
                .sum();
            let mut best = 0f64;
            let cols: Vec<usize> = (0..4).collect();
            // every injective map of the 4 columns to 5 rows
            for a in 0..5 {
                for b in 0..5 {
                    for c in 0..5 {
                        for d in 0..5 {
                            let r = [a, b, c, d];
                            if (0..4).any(|i| (i + 1..4).any(|j| r[i] == r[j])) {
                                continue;
                            }
                            best = best.max(cols.iter().map(|&k| w[r[k] * 4 + k]).sum());
                        }
                    }
                }
            }
            assert!((got - best).abs() < 1e-9, "{got} vs {best}");
        }
    }
}
