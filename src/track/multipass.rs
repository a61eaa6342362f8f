//! Offline multi-pass evaluation (`xtiond eval --passes N --seed S`).
//!
//! What a "pass" is: one look at an object, i.e. one classifier output for one segmented cloud
//! of it. In the daemon every frame in which a track gets class probabilities is a pass; offline
//! the test set has no tracks, so a track of N passes is simulated by fusing N test clouds of the
//! same true class.
//!
//! Rule: for every test cloud `i` (true class `c`), draw N−1 *other* test clouds of class `c`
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

use super::bayes::{validate_probabilities, BayesFilter, BayesParams};
use super::TrackError;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Multi-pass decisions with the daemon's default filter parameters
/// ([`BayesParams::default`], i.e. `TrackConfig::default()`'s floors); see the module docs.
///
/// `predictions`: one entry per test cloud, (true class index, class probability vector).
/// Returns one `(true class, decided class or None)` per test cloud, in input order.
pub fn evaluate(
    predictions: &[(usize, Vec<f32>)],
    num_classes: usize,
    passes: usize,
    seed: u64,
    threshold: f32,
) -> Result<Vec<(usize, Option<usize>)>, TrackError> {
    evaluate_with(
        BayesParams::default(),
        predictions,
        num_classes,
        passes,
        seed,
        threshold,
    )
}

/// [`evaluate`] with explicit filter parameters (e.g. `BayesParams::from(&config.track)`).
pub fn evaluate_with(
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

/// The fused filters themselves, one `(true class, BayesFilter after N passes)` per test cloud
/// in input order, for callers that want the fused posterior (`posterior()`, `best()`) rather
/// than only the decision. The draws depend only on the input, `passes` and `seed` (not on
/// any threshold), so decisions at different thresholds come from the same fused tracks.
pub fn fuse_with(
    params: BayesParams,
    predictions: &[(usize, Vec<f32>)],
    num_classes: usize,
    passes: usize,
    seed: u64,
) -> Result<Vec<(usize, BayesFilter)>, TrackError> {
    let err = |m: String| Err(TrackError::Multipass(m));
    if passes == 0 {
        return err("passes must be at least 1".into());
    }
    if num_classes == 0 {
        return err("num_classes must be at least 1".into());
    }
    let mut by_class: Vec<Vec<usize>> = vec![Vec::new(); num_classes];
    for (i, (c, p)) in predictions.iter().enumerate() {
        if *c >= num_classes {
            return err(format!(
                "cloud {i}: true class {c} out of range (num_classes {num_classes})"
            ));
        }
        if let Err(e) = validate_probabilities(p, num_classes) {
            return err(format!("cloud {i}: {e}"));
        }
        by_class[*c].push(i);
    }

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut out = Vec::with_capacity(predictions.len());
    let mut pool: Vec<usize> = Vec::new();
    for (i, (c, p)) in predictions.iter().enumerate() {
        let mut f = BayesFilter::new(num_classes, params);
        f.update(p)?;
        pool.clear();
        pool.extend(by_class[*c].iter().copied().filter(|&j| j != i));
        let extra = passes - 1;
        if !pool.is_empty() {
            if pool.len() >= extra {
                // Partial Fisher–Yates: the first `extra` entries become a uniform sample.
                for k in 0..extra {
                    let j = rng.gen_range(k..pool.len());
                    pool.swap(k, j);
                    f.update(&predictions[pool[k]].1)?;
                }
            } else {
                for _ in 0..extra {
                    let j = pool[rng.gen_range(0..pool.len())];
                    f.update(&predictions[j].1)?;
                }
            }
        }
        out.push((*c, f));
    }
    Ok(out)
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
