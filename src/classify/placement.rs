//! Placements of an object in a labelled dataset, and the cross-validation folds built on them.
//!
//! A dataset like atwork records each placement of an object as a short run of consecutive
//! files (near-identical frames of a still object); a new placement shows as a jump of the
//! cloud's centroid. Folds that hold out whole placements make cross-validation measure what a
//! new placement gives; plain stratified folds leak frames of one placement to both sides.

use super::dataset::Dataset;
use crate::geometry::vec3;
use rand::seq::SliceRandom;
use rand::SeedableRng;

/// The placements (group ids) of class `c`, ascending, each once.
pub(crate) fn class_placements(labels: &[usize], groups: &[usize], c: usize) -> Vec<usize> {
    let mut ids: Vec<usize> = (0..labels.len())
        .filter(|&i| labels[i] == c)
        .map(|i| groups[i])
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// Stratified fold assignment (deterministic in `seed`).
pub fn folds(labels: &[usize], n_classes: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut f = vec![0usize; labels.len()];
    for (offset, c) in (0..n_classes).enumerate() {
        let mut idx: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == c).collect();
        idx.shuffle(&mut rng);
        for (r, i) in idx.into_iter().enumerate() {
            f[i] = (r + offset) % k;
        }
    }
    f
}

/// Centroid distance (m) between consecutive files of a class above which a new placement
/// starts.
pub const PLACEMENT_GAP: f32 = 0.015;

/// Placement groups: within each class, in file order, a maximal run of clouds with consecutive
/// file numbers whose centroids move at most [`PLACEMENT_GAP`] from one file to the next is one
/// placement of the object (the atwork training split is 2-5 such runs of near-identical frames
/// per class, except the profiles). Files without a number follow the centroid rule only. No
/// placement spans two sources (folders recorded apart are different placements whatever
/// their file names). Returns a group id per sample (ids unique across classes and sources),
/// in sample order.
pub fn placement_groups(ds: &Dataset) -> Vec<usize> {
    let mut out = vec![0usize; ds.samples.len()];
    let mut next = 0usize;
    let mut prev: Option<(usize, usize, [f32; 3], Option<u64>)> = None;
    for (i, s) in ds.samples.iter().enumerate() {
        let n = s.points.len().max(1) as f32;
        let mut c = [0.0f32; 3];
        for p in &s.points {
            c = vec3::add(c, [p[0] / n, p[1] / n, p[2] / n]);
        }
        let num = file_number(&s.path);
        let same = prev.is_some_and(|(src, l, q, pn)| {
            let consecutive = match (pn, num) {
                (Some(a), Some(b)) => b == a + 1,
                _ => true,
            };
            src == s.source
                && l == s.label
                && consecutive
                && vec3::dist2(c, q).sqrt() <= PLACEMENT_GAP
        });
        if !same && prev.is_some() {
            next += 1;
        }
        out[i] = next;
        prev = Some((s.source, s.label, c, num));
    }
    out
}

/// The number a file is named by (`17.pcd` → 17), if any.
fn file_number(p: &std::path::Path) -> Option<u64> {
    p.file_stem()?.to_str()?.parse().ok()
}

/// Group-aware stratified folds: within each class the groups are shuffled (deterministic in
/// `seed`) and dealt to folds, the next group always to the fold holding the fewest samples of
/// that class; a class's rotation starts at a class-dependent fold so folds stay balanced.
pub fn grouped_folds(
    labels: &[usize],
    groups: &[usize],
    n_classes: usize,
    k: usize,
    seed: u64,
) -> Vec<usize> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut f = vec![0usize; labels.len()];
    for c in 0..n_classes {
        let mut ids = class_placements(labels, groups, c);
        ids.shuffle(&mut rng);
        let mut load = vec![0usize; k];
        for (r, g) in ids.into_iter().enumerate() {
            let members: Vec<usize> = (0..labels.len())
                .filter(|&i| labels[i] == c && groups[i] == g)
                .collect();
            // Fewest samples first; ties broken by a class-dependent rotation.
            let target = (0..k)
                .min_by_key(|&j| (load[j], (j + k - (r + c) % k) % k))
                .unwrap_or(0);
            load[target] += members.len();
            for i in members {
                f[i] = target;
            }
        }
    }
    f
}
