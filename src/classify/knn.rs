//! CPH k-nearest-neighbour classifier (glovebox paper). Every training cloud contributes two
//! views: its canonical CPH (view angle 0) and the same rotated by half a turn (view angle π),
//! so an object whose canonical axis came out reversed still finds its match, and the matched
//! view's angle added to the query's canonical-axis angle gives the object's yaw.
//!
//! Matching is a brute-force scan (at 363 dimensions a k-d tree degenerates into one: the scan
//! over a contiguous f32 array is what `xtiond bench classify` measures). The k nearest views
//! vote with weight 1 / (distance + δ); the votes normalised are the class probabilities.

use crate::features::cph::{self, CphParams};
use serde::{Deserialize, Serialize};

/// A trained k-NN model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnnModel {
    pub cph: CphParams,
    pub k: usize,
    /// Number of values per view (= cph.len()).
    pub dims: usize,
    /// All views' descriptors, row-major (views × dims).
    pub views: Vec<f32>,
    pub view_class: Vec<u32>,
    /// View angle (rad) relative to its training cloud's canonical axis.
    pub view_angle: Vec<f32>,
    pub n_classes: usize,
}

/// Distance offset of the vote weights (descriptor units; bins are ~0..100 × extent in m).
const DELTA: f32 = 1e-3;

/// Result of a k-NN query.
#[derive(Debug, Clone, PartialEq)]
pub struct KnnResult {
    pub probabilities: Vec<f32>,
    /// View angle of the nearest view of the winning class.
    pub view_angle: f32,
}

impl KnnModel {
    /// Builds the model from training descriptors (`cph::compute` outputs) and labels.
    pub fn train(
        cph_params: CphParams,
        k: usize,
        descriptors: &[Vec<f32>],
        labels: &[usize],
        n_classes: usize,
    ) -> KnnModel {
        let dims = cph_params.len();
        let mut m = KnnModel {
            cph: cph_params,
            k: k.max(1),
            dims,
            views: Vec::with_capacity(descriptors.len() * dims * 2),
            view_class: Vec::new(),
            view_angle: Vec::new(),
            n_classes,
        };
        for (d, &l) in descriptors.iter().zip(labels) {
            m.views.extend_from_slice(d);
            m.view_class.push(l as u32);
            m.view_angle.push(0.0);
            if cph_params.bins.is_multiple_of(2) {
                m.views
                    .extend_from_slice(&cph::rotated_half_turn(d, cph_params));
                m.view_class.push(l as u32);
                m.view_angle.push(std::f32::consts::PI);
            }
        }
        m
    }

    pub fn n_views(&self) -> usize {
        self.view_class.len()
    }

    /// Classifies one descriptor.
    pub fn query(&self, q: &[f32]) -> KnnResult {
        let k = self.k.min(self.n_views()).max(1);
        // The k best (squared distance, view), kept sorted ascending.
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
        for (v, row) in self.views.chunks_exact(self.dims).enumerate() {
            let mut s = 0.0f32;
            let bound = if best.len() == k {
                best[k - 1].0
            } else {
                f32::INFINITY
            };
            // 8 accumulators for vectorisation; early exit per 64-value block.
            for (qa, ra) in q.chunks(64).zip(row.chunks(64)) {
                let mut acc = [0.0f32; 8];
                let mut qi = qa.chunks_exact(8);
                let mut ri = ra.chunks_exact(8);
                for (qq, rr) in (&mut qi).zip(&mut ri) {
                    for j in 0..8 {
                        let d = qq[j] - rr[j];
                        acc[j] += d * d;
                    }
                }
                for (a, b) in qi.remainder().iter().zip(ri.remainder()) {
                    s += (a - b) * (a - b);
                }
                s += acc.iter().sum::<f32>();
                if s >= bound {
                    break;
                }
            }
            if s < bound {
                let pos = best.partition_point(|e| e.0 <= s);
                best.insert(pos, (s, v));
                best.truncate(k);
            }
        }
        let mut votes = vec![0.0f32; self.n_classes];
        for &(d2, v) in &best {
            votes[self.view_class[v] as usize] += 1.0 / (d2.sqrt() + DELTA);
        }
        let total: f32 = votes.iter().sum();
        let probabilities = if total > 0.0 {
            votes.iter().map(|v| v / total).collect()
        } else {
            vec![1.0 / self.n_classes.max(1) as f32; self.n_classes]
        };
        let win = argmax(&probabilities);
        let view_angle = best
            .iter()
            .find(|&&(_, v)| self.view_class[v] as usize == win)
            .map_or(0.0, |&(_, v)| self.view_angle[v]);
        KnnResult {
            probabilities,
            view_angle,
        }
    }
}

/// Index of the largest value (first on ties; 0 when empty).
pub fn argmax(v: &[f32]) -> usize {
    let mut b = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[b] {
            b = i;
        }
    }
    b
}
