//! Segmentation quality against mOSD ground truth, with exactly the rule of the PCL baseline
//! (`../shared/bench/pcl-baseline/README.md`):
//!
//! - ground-truth objects are labels ≥ 20 divided by 10; only valid points (x, y and z finite)
//!   count; every valid point carries the cluster id of its voxel (0 = none);
//! - objects with fewer than 100 valid points are ignored;
//! - **recall**: objects with some cluster of IoU ≥ 0.5, over all objects;
//! - **over**: objects split into ≥ 2 clusters that each hold ≥ 20 % of the object's points;
//! - **under**: clusters that each hold ≥ 20 % of the points of each of ≥ 2 (counted) objects.

use std::collections::BTreeMap;

pub const MIN_OBJECT_PX: u64 = 100;
pub const IOU_MATCH: f64 = 0.5;
pub const COVER_FRAC: f64 = 0.2;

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
    pub under_seg: u32,
    pub clusters: u32,
    /// Clusters with IoU < 0.5 against every object.
    pub unmatched_clusters: u32,
    pub sum_best_iou: f64,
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

    pub fn add(&mut self, o: &Quality) {
        self.frames += o.frames;
        self.objects += o.objects;
        self.small_ignored += o.small_ignored;
        self.matched += o.matched;
        self.over_seg += o.over_seg;
        self.under_seg += o.under_seg;
        self.clusters += o.clusters;
        self.unmatched_clusters += o.unmatched_clusters;
        self.sum_best_iou += o.sum_best_iou;
    }
}

/// Score one frame. `points` are the original points (validity = all three coordinates
/// finite), `gt` their labels, `pred` the cluster id of each point (0 = none), all the same
/// length.
pub fn score<T: Copy + Into<u32>>(points: &[[f32; 3]], gt: &[u32], pred: &[T]) -> Quality {
    let n = points.len().min(gt.len()).min(pred.len());
    let valid = |i: usize| {
        let p = &points[i];
        p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
    };
    let mut obj_index: BTreeMap<u32, usize> = BTreeMap::new();
    let mut nc = 0usize;
    for i in 0..n {
        if !valid(i) {
            continue;
        }
        if gt[i] >= 20 {
            obj_index.entry(gt[i] / 10).or_insert(0);
        }
        nc = nc.max(pred[i].into() as usize);
    }
    for (k, v) in obj_index.values_mut().enumerate() {
        *v = k;
    }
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
    for o in 0..no {
        let mut best = 0f64;
        let mut covering = 0;
        for c in 0..nc {
            best = best.max(iou(o, c));
            if inter[o * nc + c] as f64 >= COVER_FRAC * osize[o] as f64 {
                covering += 1;
            }
        }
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
        }
    }
    for c in 0..nc {
        let mut covered = 0;
        let mut best = 0f64;
        for o in 0..no {
            best = best.max(iou(o, c));
            if counted[o] && inter[o * nc + c] as f64 >= COVER_FRAC * osize[o] as f64 {
                covered += 1;
            }
        }
        if covered >= 2 {
            q.under_seg += 1;
        }
        if best < IOU_MATCH {
            q.unmatched_clusters += 1;
        }
    }
    q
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
        // a small object is ignored
        gt[200..400].fill(0);
        gt[200..250].fill(40);
        let q = score(&pts, &gt, &pred);
        assert_eq!((q.objects, q.small_ignored), (1, 1));
    }
}
