//! Fusion of class probability vectors over passes, respecting that passes of one still view
//! are not independent.
//!
//! Each pass's vector `p_t` (the classifier's calibrated class probabilities, and with a
//! novelty model the unknown-object hypothesis as the last entry) is floored and taken in log
//! space, `l_t(h) = ln max(p_t(h) / Σ p_t, likelihood_floor)`.
//!
//! **Views.** A depth camera that looks at a still object sees the same surface from the same
//! place every frame: consecutive frames differ by sensor noise, not by new information, and a
//! classifier's errors on them are the same errors (a whole placement of a known object is
//! misclassified together, and an unknown object is called the same wrong class every frame).
//! So the filter groups its passes into *views*: a pass belongs to an existing view when its
//! cluster's centroid and each of its extents are within `view_step` (default 15 mm) of those of
//! the view's first pass, else it opens a new view. 15 mm is the step at which a labelled
//! dataset's consecutive frames are counted as a new placement of the object
//! ([`crate::classify::placement::PLACEMENT_GAP`]): below it, frames are the same placement.
//! Within a view the passes are averaged (an exponentially weighted mean over the last `memory`
//! passes of the view), and distinct views multiply as independent evidence:
//!
//! ```text
//! m_v = weighted mean of l_t over the passes t of view v
//! posterior(h) ∝ exp(Σ_v m_v(h))          (then every h raised to posterior_floor)
//! ```
//!
//! Forty identical frames give exactly the posterior of one; an object seen from several places
//! (the camera or the object moved) gathers evidence view by view, like the naive Bayes product
//! of the classical filter. A pass without view information (`update`) is a view of its own. A
//! view not updated during the last `memory` passes is forgotten, so a swapped object takes a
//! track over within about `ln 2 · memory` passes (21 at the default 30) even when it looks
//! the same size.
//!
//! The posterior floor keeps every hypothesis alive and caps the reported confidence at
//! `1 − (H−1)·posterior_floor`.

use super::TrackError;
use crate::config::TrackConfig;

/// The parameters of [`BayesFilter`], from `[track]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BayesParams {
    pub likelihood_floor: f32,
    pub posterior_floor: f32,
    /// Passes a view's mean remembers (λ = 1 − 1/memory; ≥ 1, `f32::INFINITY` = all), and
    /// passes after which a view not seen again is forgotten.
    pub memory: f32,
    /// Centroid and extent change (m) that makes a pass a new view.
    pub view_step: f32,
}

impl Default for BayesParams {
    fn default() -> Self {
        BayesParams::from(&TrackConfig::default())
    }
}

impl From<&TrackConfig> for BayesParams {
    fn from(c: &TrackConfig) -> Self {
        BayesParams {
            likelihood_floor: c.likelihood_floor,
            posterior_floor: c.posterior_floor,
            memory: c.memory,
            view_step: c.view_step,
        }
    }
}

/// Where a pass was seen from: the cluster's centroid (m, camera frame) and extents (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewKey {
    pub centroid: [f32; 3],
    pub extents: [f32; 3],
}

impl ViewKey {
    /// True when `other` is within `step` of this view in centroid distance and every extent.
    pub fn same_view(&self, other: &ViewKey, step: f32) -> bool {
        let d2: f32 = (0..3)
            .map(|i| (self.centroid[i] - other.centroid[i]).powi(2))
            .sum();
        d2.sqrt() < step && (0..3).all(|i| (self.extents[i] - other.extents[i]).abs() < step)
    }

    fn finite(&self) -> bool {
        self.centroid
            .iter()
            .chain(&self.extents)
            .all(|v| v.is_finite())
    }
}

/// Check a probability vector: `expected` entries, each finite and ≥ 0, not all zero.
pub fn validate_probabilities(p: &[f32], expected: usize) -> Result<(), TrackError> {
    if p.len() != expected {
        return Err(TrackError::ProbabilityLength {
            expected,
            got: p.len(),
        });
    }
    if let Some((i, v)) = p
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || **v < 0.0)
    {
        return Err(TrackError::InvalidProbability(format!(
            "entry {i} is {v} (must be finite and >= 0)"
        )));
    }
    if expected > 0 && p.iter().map(|&v| v as f64).sum::<f64>() <= 0.0 {
        return Err(TrackError::InvalidProbability("all entries are 0".into()));
    }
    Ok(())
}

/// One view of a track: its first pass's key, the weighted mean of its passes' floored
/// log-likelihoods, their total weight, and the pass count at its last update.
#[derive(Debug, Clone, PartialEq)]
struct View {
    key: Option<ViewKey>,
    mean: Vec<f64>,
    weight: f64,
    last: u32,
}

/// Per-track posterior over the hypotheses (classes, and "unknown" last when the model has a
/// novelty part), fused over passes view by view. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct BayesFilter {
    views: Vec<View>,
    /// The normalised, floored log posterior (kept up to date by `update`).
    log_post: Vec<f64>,
    passes: u32,
    params: BayesParams,
}

impl BayesFilter {
    /// A uniform prior over `num_classes` hypotheses.
    pub fn new(num_classes: usize, params: BayesParams) -> Self {
        let mut f = BayesFilter {
            views: Vec::new(),
            log_post: Vec::new(),
            passes: 0,
            params,
        };
        f.reset(num_classes);
        f
    }

    /// Back to the uniform prior (and possibly a new number of hypotheses), 0 passes.
    pub fn reset(&mut self, num_classes: usize) {
        let u = if num_classes > 0 {
            -(num_classes as f64).ln()
        } else {
            0.0
        };
        self.views.clear();
        self.log_post = vec![u; num_classes];
        self.passes = 0;
    }

    /// New parameters; they apply from the next pass.
    pub fn set_params(&mut self, params: BayesParams) {
        self.params = params;
    }

    pub fn params(&self) -> BayesParams {
        self.params
    }

    pub fn num_classes(&self) -> usize {
        self.log_post.len()
    }

    /// Passes fused since the last reset.
    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// Distinct views the posterior rests on (the independent evidence it counts).
    pub fn views(&self) -> usize {
        self.views.len()
    }

    /// Fuse one pass without view information: it counts as a view of its own (the classical
    /// naive Bayes pass). See [`BayesFilter::update_view`].
    pub fn update(&mut self, probabilities: &[f32]) -> Result<(), TrackError> {
        self.update_view(probabilities, None)
    }

    /// Fuse one pass's probabilities (need not be normalised; one entry per hypothesis, finite,
    /// ≥ 0, not all 0) seen from `key`. On error the filter is unchanged.
    pub fn update_view(
        &mut self,
        probabilities: &[f32],
        key: Option<ViewKey>,
    ) -> Result<(), TrackError> {
        let k = self.log_post.len();
        validate_probabilities(probabilities, k)?;
        let key = key.filter(ViewKey::finite);
        self.passes += 1;
        if k == 0 {
            return Ok(());
        }
        let sum: f64 = probabilities.iter().map(|&v| v as f64).sum();
        let lf = (self.params.likelihood_floor as f64).clamp(1e-12, 1.0);
        let l = probabilities
            .iter()
            .map(|&p| ((p as f64) / sum).max(lf).ln());
        let memory = (self.params.memory as f64).max(1.0);
        let now = self.passes;
        // Views unseen for `memory` passes are forgotten.
        if memory.is_finite() {
            self.views.retain(|v| ((now - v.last) as f64) < memory);
        }
        let step = self.params.view_step;
        let same = key.and_then(|q| {
            self.views
                .iter()
                .position(|v| v.key.is_some_and(|r| r.same_view(&q, step)))
        });
        match same {
            Some(j) => {
                let v = &mut self.views[j];
                let lambda = if memory.is_finite() {
                    1.0 - 1.0 / memory
                } else {
                    1.0
                };
                v.weight = lambda * v.weight + 1.0;
                let w = v.weight;
                for (m, l) in v.mean.iter_mut().zip(l) {
                    *m += (l - *m) / w;
                }
                v.last = now;
            }
            None => self.views.push(View {
                key,
                mean: l.collect(),
                weight: 1.0,
                last: now,
            }),
        }
        self.refresh();
        Ok(())
    }

    fn refresh(&mut self) {
        let k = self.log_post.len();
        if k == 0 {
            return;
        }
        for (h, lp) in self.log_post.iter_mut().enumerate() {
            *lp = self.views.iter().map(|v| v.mean[h]).sum();
        }
        normalise(&mut self.log_post);
        // The posterior floor, kept below 1/(2K) so that it can never flatten the posterior.
        let pf = (self.params.posterior_floor as f64).min(0.5 / k as f64);
        if pf > 0.0 {
            let lpf = pf.ln();
            for lp in &mut self.log_post {
                *lp = lp.max(lpf);
            }
            normalise(&mut self.log_post);
        }
    }

    /// The posterior, one probability per hypothesis, summing to 1.
    pub fn posterior(&self) -> Vec<f32> {
        self.log_post.iter().map(|&v| v.exp() as f32).collect()
    }

    /// The most probable hypothesis and its posterior (first one on ties); None without any.
    pub fn best(&self) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f64)> = None;
        for (i, &v) in self.log_post.iter().enumerate() {
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((i, v));
            }
        }
        best.map(|(i, v)| (i, v.exp() as f32))
    }

    /// The decided hypothesis: the most probable one if at least one pass was fused and its
    /// posterior is ≥ `threshold`, else None ("unclassified").
    pub fn decide(&self, threshold: f32) -> Option<usize> {
        if self.passes == 0 {
            return None;
        }
        self.best().and_then(|(c, p)| (p >= threshold).then_some(c))
    }
}

/// Subtract log-sum-exp so that the exponentials sum to 1.
fn normalise(lp: &mut [f64]) {
    let m = lp.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let lse = m + lp.iter().map(|&v| (v - m).exp()).sum::<f64>().ln();
    for v in lp {
        *v -= lse;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive() -> BayesParams {
        BayesParams {
            memory: f32::INFINITY,
            ..BayesParams::default()
        }
    }

    fn at(x: f32) -> Option<ViewKey> {
        Some(ViewKey {
            centroid: [x, 0.0, 1.0],
            extents: [0.1, 0.05, 0.02],
        })
    }

    #[test]
    fn uniform_prior_and_single_pass() {
        for params in [naive(), BayesParams::default()] {
            let mut f = BayesFilter::new(3, params);
            assert_eq!(f.decide(0.0), None, "no pass yet: unclassified");
            let p = f.posterior();
            assert!(p.iter().all(|&v| (v - 1.0 / 3.0).abs() < 1e-6));
            f.update(&[0.7, 0.2, 0.1]).unwrap();
            let p = f.posterior();
            assert!((p[0] - 0.7).abs() < 1e-5, "{p:?}");
            assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert_eq!(f.decide(0.5), Some(0));
            assert_eq!(f.decide(0.8), None);
        }
    }

    #[test]
    fn bad_vectors_are_refused_and_leave_the_filter_unchanged() {
        let mut f = BayesFilter::new(3, BayesParams::default());
        f.update(&[0.5, 0.3, 0.2]).unwrap();
        let before = f.clone();
        assert_eq!(
            f.update(&[0.5, 0.5]),
            Err(TrackError::ProbabilityLength {
                expected: 3,
                got: 2
            })
        );
        assert!(f.update(&[0.5, f32::NAN, 0.2]).is_err());
        assert!(f.update(&[0.5, -0.1, 0.2]).is_err());
        assert!(f.update(&[0.0, 0.0, 0.0]).is_err());
        assert_eq!(f, before);
    }

    #[test]
    fn passes_without_a_view_multiply_like_naive_bayes() {
        let mut f = BayesFilter::new(2, naive());
        f.update(&[0.6, 0.4]).unwrap();
        f.update(&[0.6, 0.4]).unwrap();
        // 0.36 / (0.36 + 0.16)
        assert!(
            (f.posterior()[0] - 0.36 / 0.52).abs() < 1e-6,
            "{:?}",
            f.posterior()
        );
        assert_eq!(f.views(), 2);
    }

    #[test]
    fn identical_frames_of_one_view_weigh_as_one_and_new_views_add_evidence() {
        let mut f = BayesFilter::new(2, BayesParams::default());
        for _ in 0..40 {
            f.update_view(&[0.8, 0.2], at(0.0)).unwrap();
        }
        assert_eq!(f.views(), 1);
        assert!((f.posterior()[0] - 0.8).abs() < 1e-5, "{:?}", f.posterior());
        // 5 mm away: the same view; 20 mm away: a new one.
        f.update_view(&[0.8, 0.2], at(0.005)).unwrap();
        assert_eq!(f.views(), 1);
        f.update_view(&[0.8, 0.2], at(0.02)).unwrap();
        assert_eq!(f.views(), 2);
        let want = 0.64 / (0.64 + 0.04);
        assert!(
            (f.posterior()[0] - want).abs() < 1e-4,
            "{:?}",
            f.posterior()
        );
    }

    #[test]
    fn hundreds_of_passes_stay_finite_and_floored_and_a_swap_wins_within_the_memory() {
        let mut f = BayesFilter::new(4, BayesParams::default());
        for _ in 0..1000 {
            f.update_view(&[1.0, 0.0, 0.0, 0.0], at(0.0)).unwrap();
        }
        let p = f.posterior();
        assert!(p.iter().all(|v| v.is_finite()));
        assert!(p[1] >= 0.9e-4, "posterior floor holds: {p:?}");
        // Another object of the same size at the same place.
        let memory = f.params().memory as usize;
        let mut took = None;
        for k in 1..=memory {
            f.update_view(&[0.0, 1.0, 0.0, 0.0], at(0.0)).unwrap();
            if f.decide(0.5) == Some(1) {
                took = Some(k);
                break;
            }
        }
        let k = took.expect("the new object wins within the memory");
        // The old mean halves after ln 2 · memory passes.
        let half = (std::f64::consts::LN_2 * memory as f64).ceil() as usize;
        assert!(k <= half + 1, "{k} passes");
        // Passes without views: only the last `memory` are kept.
        let mut g = BayesFilter::new(2, BayesParams::default());
        for _ in 0..100 {
            g.update(&[0.6, 0.4]).unwrap();
        }
        assert!(g.views() <= memory, "{}", g.views());
    }
}
