//! Offline multi-pass evaluation (`xtiond eval --passes N --views placement|random`).
//!
//! What a "pass" is: one look at an object, i.e. one classifier output for one segmented cloud
//! of it. In the daemon every frame in which a track gets class probabilities is a pass; offline
//! the test set has no tracks, so a track of N passes is simulated from N test clouds, in one
//! of two ways ([`Views`]); every test cloud starts exactly one track, so each counts once and
//! the class balance of the test set is kept.
//!
//! **Placement views** (what a robot looking at a still object gets): the track of cloud `i`
//! cycles through the clouds of `i`'s placement in file order, starting at `i` (`i`, `i+1`, …,
//! wrapping round; a placement of 8 clouds fused over 40 passes sees each 5 times). Placements
//! are given per cloud ([`crate::classify::placement::placement_groups`]).
//!
//! **Random views** (several placements of the class, as if the object were moved between
//! looks): for every test cloud `i` (true class `c`), draw N−1 *other* test clouds of class `c`
//! with the seeded generator, fuse the probability vectors of `i` and of the drawn clouds (in
//! that order) through the same [`BayesFilter`] the daemon's tracker uses (same floors), and
//! decide with the threshold: the fused best class if its posterior ≥ threshold, else
//! unclassified. Every test cloud is the first pass of exactly one fused track, so each cloud
//! counts once and the class balance of the test set is kept.
//!
//! Drawing: without replacement when class `c` has at least N−1 other clouds (the usual case:
//! atwork dev has 20 per class); with replacement when it has fewer; a cloud that is alone in
//! its class is fused alone (1 pass). One `Xoshiro256PlusPlus` stream seeded with `seed`, the
//! clouds taken in input order: the same input and seed give the same result.

use super::bayes::{validate_probabilities, BayesFilter, BayesParams, ViewKey};
use super::TrackError;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Multi-pass decisions of random views through a filter with `params` (the daemon's:
/// [`BayesParams::default`], i.e. `TrackConfig::default()`'s floors, or e.g.
/// `BayesParams::from(&config.track)`); see the module docs.
///
/// `predictions`: one entry per test cloud, (true class index, class probability vector).
/// Returns one `(true class, decided class or None)` per test cloud, in input order.
pub fn evaluate(
    params: BayesParams,
    predictions: &[(usize, Vec<f32>)],
    num_classes: usize,
    passes: usize,
    seed: u64,
    threshold: f32,
) -> Result<Vec<(usize, Option<usize>)>, TrackError> {
    if !(0.0..=1.0).contains(&threshold) {
        return Err(TrackError::Multipass(format!(
            "threshold must be in [0, 1], got {threshold}"
        )));
    }
    Ok(fuse_with(params, predictions, num_classes, passes, seed)?
        .into_iter()
        .map(|(t, f)| (t, f.decide(threshold)))
        .collect())
}

/// How the passes of a simulated track are chosen (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Views {
    /// Cycle through the clouds of the first cloud's placement, in file order.
    Placement,
    /// Draw other clouds of the same class (seeded).
    Random,
}

/// Fused tracks with views of either kind: `groups[i]` is cloud `i`'s placement (used by
/// [`Views::Placement`]; clouds of one placement are taken in input order), `keys[i]` where it
/// was seen from (centroid and extents: the filter's views, as the daemon's tracker forms
/// them; empty = every pass a view of its own). One `(true class, filter)` per cloud, in
/// input order.
#[allow(clippy::too_many_arguments)]
pub fn fuse_views(
    params: BayesParams,
    predictions: &[(usize, Vec<f32>)],
    keys: &[ViewKey],
    groups: &[usize],
    num_classes: usize,
    passes: usize,
    views: Views,
    seed: u64,
) -> Result<Vec<(usize, BayesFilter)>, TrackError> {
    let err = |m: String| Err(TrackError::Multipass(m));
    if !keys.is_empty() && keys.len() != predictions.len() {
        return err(format!(
            "{} view keys for {} clouds",
            keys.len(),
            predictions.len()
        ));
    }
    if views == Views::Random {
        return fuse_random(params, predictions, keys, num_classes, passes, seed);
    }
    if passes == 0 {
        return err("passes must be at least 1".into());
    }
    if groups.len() != predictions.len() {
        return err(format!(
            "{} placement ids for {} clouds",
            groups.len(),
            predictions.len()
        ));
    }
    check_clouds(predictions, num_classes)?;
    let mut members: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for (i, &g) in groups.iter().enumerate() {
        members.entry(g).or_default().push(i);
    }
    let mut out = Vec::with_capacity(predictions.len());
    for (i, (c, _)) in predictions.iter().enumerate() {
        let run = &members[&groups[i]];
        let start = run.iter().position(|&j| j == i).unwrap_or(0);
        let mut f = BayesFilter::new(num_classes, params);
        for k in 0..passes {
            let j = run[(start + k) % run.len()];
            f.update_view(&predictions[j].1, keys.get(j).copied())?;
        }
        out.push((*c, f));
    }
    Ok(out)
}

/// The fused filters of random views, one `(true class, BayesFilter after N passes)` per test
/// cloud in input order, for callers that want the fused posterior (`posterior()`, `best()`)
/// rather than only the decision. The draws depend only on the input, `passes` and `seed` (not
/// on any threshold), so decisions at different thresholds come from the same fused tracks.
pub fn fuse_with(
    params: BayesParams,
    predictions: &[(usize, Vec<f32>)],
    num_classes: usize,
    passes: usize,
    seed: u64,
) -> Result<Vec<(usize, BayesFilter)>, TrackError> {
    fuse_random(params, predictions, &[], num_classes, passes, seed)
}

/// [`fuse_with`] with each cloud's view key (`keys` empty: none).
fn fuse_random(
    params: BayesParams,
    predictions: &[(usize, Vec<f32>)],
    keys: &[ViewKey],
    num_classes: usize,
    passes: usize,
    seed: u64,
) -> Result<Vec<(usize, BayesFilter)>, TrackError> {
    let key = |j: usize| keys.get(j).copied();
    let err = |m: String| Err(TrackError::Multipass(m));
    if passes == 0 {
        return err("passes must be at least 1".into());
    }
    if num_classes == 0 {
        return err("num_classes must be at least 1".into());
    }
    check_clouds(predictions, num_classes)?;
    let mut by_class: Vec<Vec<usize>> = vec![Vec::new(); num_classes];
    for (i, (c, _)) in predictions.iter().enumerate() {
        by_class[*c].push(i);
    }

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut out = Vec::with_capacity(predictions.len());
    let mut pool: Vec<usize> = Vec::new();
    for (i, (c, p)) in predictions.iter().enumerate() {
        let mut f = BayesFilter::new(num_classes, params);
        f.update_view(p, key(i))?;
        pool.clear();
        pool.extend(by_class[*c].iter().copied().filter(|&j| j != i));
        let extra = passes - 1;
        if !pool.is_empty() {
            if pool.len() >= extra {
                // Partial Fisher–Yates: the first `extra` entries become a uniform sample.
                for k in 0..extra {
                    let j = rng.gen_range(k..pool.len());
                    pool.swap(k, j);
                    f.update_view(&predictions[pool[k]].1, key(pool[k]))?;
                }
            } else {
                for _ in 0..extra {
                    let j = pool[rng.gen_range(0..pool.len())];
                    f.update_view(&predictions[j].1, key(j))?;
                }
            }
        }
        out.push((*c, f));
    }
    Ok(out)
}

/// Every cloud's true class is below `num_classes` and its probabilities are a distribution
/// over them; else the first cloud that is not, and why.
fn check_clouds(predictions: &[(usize, Vec<f32>)], num_classes: usize) -> Result<(), TrackError> {
    let err = |m: String| Err(TrackError::Multipass(m));
    for (i, (c, p)) in predictions.iter().enumerate() {
        if *c >= num_classes {
            return err(format!(
                "cloud {i}: true class {c} out of range (num_classes {num_classes})"
            ));
        }
        if let Err(e) = validate_probabilities(p, num_classes) {
            return err(format!("cloud {i}: {e}"));
        }
    }
    Ok(())
}

/// Counts over multi-pass decisions (the classification metrics proper, per class and with
/// their false-positive rate, are `xtiond eval`'s).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    pub total: usize,
    /// Decided and right.
    pub correct: usize,
    /// Decided and wrong.
    pub wrong: usize,
    /// Not decided (below the threshold).
    pub unclassified: usize,
}

impl Counts {
    pub fn of(decisions: &[(usize, Option<usize>)]) -> Counts {
        let mut c = Counts {
            total: decisions.len(),
            ..Counts::default()
        };
        for &(t, d) in decisions {
            match d {
                Some(d) if d == t => c.correct += 1,
                Some(_) => c.wrong += 1,
                None => c.unclassified += 1,
            }
        }
        c
    }

    /// Fraction decided and right.
    pub fn accuracy(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            self.correct as f64 / self.total as f64
        }
    }
}

/// Reliability of fused tracks: how often the published (top) hypothesis is right, against the
/// probability the filter gives it.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Reliability {
    /// Per equal-width bin of the top probability: (mean top probability, fraction right, tracks).
    pub bins: Vec<(f64, f64, usize)>,
    /// Expected calibration error: Σ_bins n_b / n · |accuracy_b − confidence_b|.
    pub ece: f64,
    /// Tracks whose top probability is ≥ 0.9, and how many of those are right.
    pub at_09: usize,
    pub right_at_09: usize,
    pub tracks: usize,
    /// Mean number of distinct views per track (the independent evidence the filter counted).
    pub mean_views: f64,
}

impl Reliability {
    /// Of `(true class, fused filter)` tracks, in `bins` bins of the top probability. A track
    /// whose top hypothesis is not a class (`>= classes`, the unknown hypothesis) counts as wrong.
    pub fn of(tracks: &[(usize, BayesFilter)], bins: usize) -> Reliability {
        let bins = bins.max(1);
        let mut acc = vec![(0.0f64, 0usize, 0usize); bins];
        let (mut at, mut right_at) = (0usize, 0usize);
        for (t, f) in tracks {
            let Some((b, p)) = f.best() else { continue };
            let k = ((p as f64 * bins as f64) as usize).min(bins - 1);
            let ok = b == *t;
            acc[k].0 += p as f64;
            acc[k].1 += ok as usize;
            acc[k].2 += 1;
            if p >= 0.9 {
                at += 1;
                right_at += ok as usize;
            }
        }
        let n: usize = acc.iter().map(|a| a.2).sum();
        let mut ece = 0.0;
        let bins: Vec<(f64, f64, usize)> = acc
            .iter()
            .map(|&(s, ok, m)| {
                if m == 0 {
                    return (0.0, 0.0, 0);
                }
                let (conf, a) = (s / m as f64, ok as f64 / m as f64);
                ece += m as f64 / n.max(1) as f64 * (a - conf).abs();
                (conf, a, m)
            })
            .collect();
        Reliability {
            bins,
            ece,
            at_09: at,
            right_at_09: right_at,
            tracks: n,
            mean_views: tracks.iter().map(|(_, f)| f.views() as f64).sum::<f64>()
                / tracks.len().max(1) as f64,
        }
    }
}

/// Where each cloud of `ds` was seen from, for the tracker's views: its centroid (m, camera
/// frame) and its extents along its principal axes (m).
pub fn view_keys(ds: &crate::classify::dataset::Dataset) -> Vec<super::bayes::ViewKey> {
    ds.samples
        .iter()
        .map(|s| {
            let n = s.points.len().max(1) as f32;
            let mut c = [0.0f32; 3];
            for p in &s.points {
                c = crate::geometry::vec3::add(c, *p);
            }
            super::bayes::ViewKey {
                centroid: c.map(|v| v / n),
                extents: crate::features::extents::values(&crate::features::Prepared::new(
                    &s.points, &s.colors,
                )),
            }
        })
        .collect()
}
