//! The "unknown object" hypothesis: how unlike the training clouds of each class a cloud is,
//! in what a depth camera measures directly.
//!
//! **Description.** Twenty values of the cloud that do not depend on its pose or on the
//! brightness of the light: the log of its extents along the principal axes (3) and of its
//! robust 5–95 % extents (3), the log of its point count (occupied 2.5 mm voxels, i.e. visible
//! area), its damped chromaticity (median r and g chromaticity, chroma, damped saturation;
//! [`crate::features::chromaticity::damped`]), and how its surface fills and spreads over its
//! footprint: family J's density and mean height off the principal plane, family M's three
//! principal spreads, their three ratios and the spread of the distance to the centroid. Size
//! is what separates a cereal box from a profile; logs make a tolerance relative (a 1 cm error
//! matters on a nut, not on a container). The first eleven alone were the description of
//! models trained before 2026-12-22 (such files load and score on those eleven): a box of a
//! profile's length but three times its width scored like a profile seen from an odd angle,
//! because one decisive value is diluted by ten that agree; the spreads and the fill make it
//! two or three decisive values (measured on the shared unknown scenes: at a rate of 0.05 the
//! unknown objects that pass went from 16.7 % to 5.8 %, known objects lost stayed at 4.7 %).
//!
//! **Score.** For a class `c`, the distance to the nearest training cloud of `c` (clean clouds,
//! no augmented copies), each value divided by that class's own spread of it (its standard
//! deviation over the class's training clouds, at least the median of that over all classes):
//! `s_c(x) = min_t sqrt(mean_d ((z_d(x) − z_d(t)) / σ_{c,d})²)`. Class-conditional, because a
//! global distance calls every profile-sized box known; nearest-neighbour, because a class's
//! clouds come in a few distinct poses (a tube standing or lying).
//!
//! **Calibration.** Every training cloud is scored against the other placements of its own class
//! (its placement held out of both the nearest-neighbour search and the spreads): what a known
//! object at a new placement scores. Those scores, sorted, are stored; the p-value of a score `s` is the
//! fraction of them at least as large ((1 + #{≥ s}) / (n + 1), continued by an exponential tail
//! beyond the largest). When the model is taught in place (a site source), only the site's
//! clouds are held out for the calibration: that is where the daemon will meet its objects.
//!
//! **Combination** ([`Combination::Gate`], models trained since 2026-12-22). With `π_c` the
//! p-value of `s_c(x)`, `p(c | x)` the classifier's calibrated probabilities and
//! `ρ = rate · (1 − t) / t` (`t` the model's decision threshold), one pass's hypotheses are
//!
//! ```text
//! S = Σ_c p(c | x) · π_c(x)      P(unknown | x) = ρ / (S + ρ)      P(c | x) = p(c | x) · (1 − P(unknown | x))
//! ```
//!
//! The classifier decides which class, the novelty rule only whether any: a cloud whose
//! likely classes all fit it badly goes to "unknown", and a known object whose p-value is below
//! `rate` can no longer reach `t`, so known objects at new placements lose their label to the
//! novelty rule at about `rate`, by construction and measured on the held-out placements.
//! Models written before 2026-12-22 weigh each class by its own p-value instead
//! ([`Combination::PerClass`]: `P(c | x) ∝ p(c | x) · π_c(x)`, `P(unknown | x) ∝ ρ`), which
//! can hand a true class's probability to a wrong class whose description happens to fit
//! better: on atwork dev that rule made a third of the default model's confident errors.

use crate::features::{chromaticity, extents, grid, radial, spread, Family, FeatureSet, Prepared};
use serde::{Deserialize, Serialize};

/// Number of values of the description.
pub const DIMS: usize = 20;
/// Values of the first description (models trained before 2026-12-22): its first [`DIMS_V1`]
/// names, the rest of the description appended after them.
pub const DIMS_V1: usize = 11;
/// Default rate of known objects (at new placements) that the rule may call unknown: the
/// smallest of 0.03, 0.05 and 0.1 with which neither the model taught elsewhere nor the one
/// taught in place named more than 1 % of the shared unknown scenes' objects (2026-12-22).
pub const DEFAULT_RATE: f64 = 0.05;

/// A cloud's description: [`DIMS`] values, named by [`NAMES`].
pub type Description = [f32; DIMS];

/// Names of the description's values.
pub const NAMES: [&str; DIMS] = [
    "log_length",
    "log_width",
    "log_height",
    "log_robust_length",
    "log_robust_width",
    "log_robust_height",
    "log_points",
    "median_r_chromaticity",
    "median_g_chromaticity",
    "median_chroma",
    "median_damped_saturation",
    // Since 2026-12-22: how the visible surface fills its footprint and spreads (family J's
    // density and mean height, family M).
    "density",
    "mean_abs_height",
    "spread_axis0",
    "spread_axis1",
    "spread_axis2",
    "spread_ratio_1_0",
    "spread_ratio_2_0",
    "spread_ratio_2_1",
    "std_centroid_distance",
];

/// The description of a cloud (see the module docs).
pub fn describe(p: &Prepared) -> Description {
    describe_with(p, None)
}

/// [`describe`], taking the extents, robust extents, damped chromaticity, grid density and
/// spreads from the cloud's feature vector `f` of `set` when it has those families (the
/// description then costs little beyond the classifier's features).
pub fn describe_with(p: &Prepared, features: Option<(&FeatureSet, &[f32])>) -> Description {
    let ln = |v: f32| v.max(1e-3).ln();
    let (mut e, mut r, mut c, mut g, mut m) = (None, None, None, None, None);
    if let Some((set, f)) = features {
        let at = taken();
        let pick = |v: &[f32], names: &[usize]| -> Option<Vec<f32>> {
            names.iter().map(|&i| v.get(i).copied()).collect()
        };
        let mut start = 0;
        for fam in set.families() {
            let n = fam.len();
            let Some(v) = f.get(start..start + n) else {
                break;
            };
            let got = match fam {
                Family::Extents => pick(v, &at.extents),
                Family::Radial => pick(v, &at.robust),
                Family::DampedChromaticity => pick(v, &at.chroma),
                Family::Grid => pick(v, &at.fill),
                Family::SpreadRatios => pick(v, &at.spread),
                _ => None,
            };
            if let Some(x) = got {
                match fam {
                    Family::Extents => e = x.try_into().ok(),
                    Family::Radial => r = x.try_into().ok(),
                    Family::DampedChromaticity => c = x.try_into().ok(),
                    Family::Grid => g = x.try_into().ok(),
                    Family::SpreadRatios => m = x.try_into().ok(),
                    _ => {}
                }
            }
            start += n;
        }
    }
    let e = e.unwrap_or_else(|| extents::values(p));
    let r = r.unwrap_or_else(|| radial::robust_extents(p));
    let c = c.unwrap_or_else(|| {
        let d = chromaticity::damped::values(p.colors);
        [d[0], d[1], d[2], d[3]]
    });
    let g = g.unwrap_or_else(|| {
        let v = grid::values(p);
        [v[grid::LEN - 2], v[grid::LEN - 1]]
    });
    let m: [f32; spread::ratios::LEN] = m.unwrap_or_else(|| spread::ratios::values(p));
    [
        ln(e[0]),
        ln(e[1]),
        ln(e[2]),
        ln(r[0]),
        ln(r[1]),
        ln(r[2]),
        (p.local.len().max(1) as f32).ln(),
        c[0],
        c[1],
        c[2],
        c[3],
        g[0],
        g[1],
        m[0],
        m[1],
        m[2],
        m[3],
        m[4],
        m[5],
        m[6],
    ]
}

/// Where, in its family's values, each value the description takes from a feature vector sits:
/// looked up once by the values' names ([`Family::names`]), so a family whose values are
/// reordered cannot hand the description the wrong ones.
struct Taken {
    extents: Vec<usize>,
    robust: Vec<usize>,
    chroma: Vec<usize>,
    fill: Vec<usize>,
    spread: Vec<usize>,
}

fn taken() -> &'static Taken {
    static AT: std::sync::OnceLock<Taken> = std::sync::OnceLock::new();
    AT.get_or_init(|| {
        let of = |f: Family, names: &[&str]| -> Vec<usize> {
            names
                .iter()
                .map(|n| {
                    f.value_index(n)
                        .unwrap_or_else(|| panic!("family {} has no value {n}", f.name()))
                })
                .collect()
        };
        Taken {
            extents: of(Family::Extents, &["length", "width", "height"]),
            robust: of(
                Family::Radial,
                &["robust_length", "robust_width", "robust_height"],
            ),
            chroma: of(Family::DampedChromaticity, &NAMES[7..11]),
            fill: of(Family::Grid, &["density", "mean_abs_z"]),
            // All of family M, in its own order.
            spread: (0..Family::SpreadRatios.len()).collect(),
        }
    })
}

/// The fitted unknown-object hypothesis, stored in the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Novelty {
    /// Names of the description's values (checked on load): the first [`DIMS_V1`] or all
    /// [`DIMS`] of [`NAMES`].
    pub description: Vec<String>,
    pub n_classes: usize,
    /// Reference clouds' descriptions, row-major (`reference_class.len()` × [`DIMS`]).
    pub reference: Vec<f32>,
    pub reference_class: Vec<u16>,
    /// Per class and value, the spread the score divides by (`n_classes` × [`DIMS`]).
    pub scale: Vec<f32>,
    /// Scores of training clouds held out by placement, ascending.
    pub calibration: Vec<f32>,
    /// The rate of known objects the rule may call unknown.
    pub rate: f64,
    /// The score whose p-value is `rate`.
    pub threshold: f32,
    /// Length of the exponential tail of the p-value beyond the largest calibration score.
    pub tail: f32,
    /// ρ, the unknown hypothesis's weight per pass (see the module docs).
    pub rho: f64,
    /// How the calibration scores were held out ("placement").
    pub folds: String,
    /// How the p-values enter one pass's hypotheses ([`Combination`]); files written before
    /// the field existed weigh each class by its own p-value.
    #[serde(default)]
    pub combination: Combination,
}

/// How a pass's class probabilities and the classes' p-values make its hypotheses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Combination {
    /// `P(c) ∝ p(c) · π_c`, `P(unknown) ∝ ρ`: each class weighed by its own p-value. A true
    /// class at an unusual placement (low π) hands its probability to a wrong class whose
    /// description happens to fit: confident errors the classifier itself did not make.
    #[default]
    PerClass,
    /// `P(unknown) = ρ / (S + ρ)` with `S = Σ_c p(c) · π_c`, the p-value expected under the
    /// classifier's own probabilities, and `P(c) = p(c) · (1 − P(unknown))`: the classifier
    /// decides which class, the novelty rule only whether any.
    Gate,
}

/// A cloud's novelty: its score against its most probable class and the per-pass hypotheses.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessment {
    /// Score against the classifier's top class.
    pub score: f32,
    /// Its p-value under the calibration.
    pub p_value: f64,
    /// P(unknown | x) of this pass.
    pub p_unknown: f32,
    /// The K classes' probabilities with the unknown hypothesis last (K + 1, sum 1).
    pub hypotheses: Vec<f32>,
}

/// Spread per class and value: standard deviation over the class's rows, at least `floor`.
fn spreads(rows: &[[f32; DIMS]], labels: &[usize], n_classes: usize) -> Vec<[f64; DIMS]> {
    let mut out = vec![[0.0f64; DIMS]; n_classes];
    for (c, o) in out.iter_mut().enumerate() {
        let r: Vec<&[f32; DIMS]> = rows
            .iter()
            .zip(labels)
            .filter(|(_, &l)| l == c)
            .map(|(r, _)| r)
            .collect();
        if r.is_empty() {
            continue;
        }
        let n = r.len() as f64;
        for d in 0..DIMS {
            let m = r.iter().map(|x| x[d] as f64).sum::<f64>() / n;
            let v = r.iter().map(|x| (x[d] as f64 - m).powi(2)).sum::<f64>() / n;
            o[d] = v.sqrt();
        }
    }
    out
}

/// The median over classes of each value's spread: the least spread a class is given (a class
/// recorded in one or two near-identical placements would otherwise call every new view new).
fn floor_of(s: &[[f64; DIMS]]) -> [f64; DIMS] {
    let mut f = [0.0f64; DIMS];
    for (d, v) in f.iter_mut().enumerate() {
        let mut col: Vec<f64> = s.iter().map(|x| x[d]).collect();
        col.sort_by(f64::total_cmp);
        *v = col.get(col.len() / 2).copied().unwrap_or(0.0).max(1e-6);
    }
    f
}

/// `sqrt(mean_d ((a_d − b_d) / s_d)²)` over the first `dims` values.
#[inline]
fn distance(a: &[f32], b: &[f32], inv_scale: &[f32], dims: usize) -> f32 {
    let mut acc = 0.0f32;
    for d in 0..dims {
        let t = (a[d] - b[d]) * inv_scale[d];
        acc += t * t;
    }
    (acc / dims as f32).sqrt()
}

impl Novelty {
    /// Fits the hypothesis on training clouds' descriptions `rows` (clean, one per cloud),
    /// their classes and placement groups; `threshold` is the model's decision threshold.
    /// The calibration holds out the placements of the rows `calibrate_on` marks (all when
    /// None: a site's clouds, when the model is taught in place). Also returns each row's
    /// held-out score against its own class (None for a class with a single placement). Fails
    /// when no marked class has two placements (nothing to calibrate on) or on bad input.
    pub fn fit(
        rows: &[[f32; DIMS]],
        labels: &[usize],
        groups: &[usize],
        calibrate_on: Option<&[bool]>,
        n_classes: usize,
        rate: f64,
        threshold: f32,
    ) -> Result<(Novelty, Vec<Option<f32>>), String> {
        if rows.len() != labels.len() || rows.len() != groups.len() {
            return Err("rows, labels and groups differ in length".into());
        }
        if calibrate_on.is_some_and(|m| m.len() != rows.len()) {
            return Err("calibration mask and rows differ in length".into());
        }
        if !(rate > 0.0 && rate < 0.5) {
            return Err(format!("novelty rate {rate} outside (0, 0.5)"));
        }
        if n_classes == 0 || n_classes > u16::MAX as usize || labels.iter().any(|&l| l >= n_classes)
        {
            return Err("class labels out of range".into());
        }
        if rows.iter().any(|r| r.iter().any(|v| !v.is_finite())) {
            return Err("a training cloud's description is not finite".into());
        }
        let all = spreads(rows, labels, n_classes);
        let floor = floor_of(&all);
        let scale_of =
            |s: &[f64; DIMS]| -> [f32; DIMS] { std::array::from_fn(|d| s[d].max(floor[d]) as f32) };
        // Scores of each placement against the rest of its class, divided by the spread of
        // the rest (floored like every class's): exactly what the deployed model does with a
        // placement it has never seen. (A spread that included the held-out placement would
        // leak it: held-out scores came out small and new placements were then called unknown
        // at 9x the rate asked for.)
        let mut calibration = Vec::new();
        let mut held_out = vec![None; rows.len()];
        for c in 0..n_classes {
            let gs = super::placement::class_placements(labels, groups, c);
            if gs.len() < 2 {
                continue;
            }
            for &g in &gs {
                let rest: Vec<usize> = (0..rows.len())
                    .filter(|&i| labels[i] == c && groups[i] != g)
                    .collect();
                let rr: Vec<[f32; DIMS]> = rest.iter().map(|&i| rows[i]).collect();
                let spread = spreads(&rr, &vec![0; rr.len()], 1)[0];
                let inv = scale_of(&spread).map(|v| 1.0 / v);
                for i in (0..rows.len()).filter(|&i| labels[i] == c && groups[i] == g) {
                    let best = rr
                        .iter()
                        .map(|r| distance(&rows[i], r, &inv, DIMS))
                        .fold(f32::INFINITY, f32::min);
                    if calibrate_on.is_none_or(|m| m[i]) {
                        calibration.push(best);
                    }
                    held_out[i] = Some(best);
                }
            }
        }
        if calibration.is_empty() {
            return Err(
                "no class has two placements to hold one out among the clouds it is calibrated on"
                    .into(),
            );
        }
        calibration.sort_by(f32::total_cmp);
        let n = calibration.len();
        // The smallest calibration score whose p-value is at most the rate.
        let k = ((rate * (n + 1) as f64).floor() as usize).clamp(1, n);
        let thr = calibration[n - k];
        let median = calibration[n / 2];
        let tail = (calibration[n - 1] - median).max(1e-3);
        let t = threshold.clamp(0.5, 0.99) as f64;
        let mut scale = Vec::with_capacity(n_classes * DIMS);
        for s in &all {
            scale.extend_from_slice(&scale_of(s));
        }
        let novelty = Novelty {
            description: NAMES.iter().map(|s| s.to_string()).collect(),
            n_classes,
            reference: rows.iter().flatten().copied().collect(),
            reference_class: labels.iter().map(|&l| l as u16).collect(),
            scale,
            calibration,
            rate,
            threshold: thr,
            tail,
            rho: rate * (1.0 - t) / t,
            folds: "placement".into(),
            combination: Combination::Gate,
        };
        novelty.validate()?;
        Ok((novelty, held_out))
    }

    /// The hypotheses a training cloud would get at a new placement: its classifier
    /// probabilities `probabilities` (out-of-fold), its own class's p-value from its held-out
    /// score (`held_out`, from [`Novelty::fit`]; 0.5 when its class has one placement), the other
    /// classes' from its scores against them.
    pub fn held_out_hypotheses(
        &self,
        probabilities: &[f32],
        z: &Description,
        label: usize,
        held_out: Option<f32>,
    ) -> Vec<f32> {
        let s = self.scores(z);
        let pv: Vec<f64> = s
            .iter()
            .enumerate()
            .map(|(c, &sc)| {
                if c == label {
                    held_out.map_or(0.5, |v| self.p_value(v))
                } else {
                    self.p_value(sc)
                }
            })
            .collect();
        self.combine(probabilities, &pv)
    }

    /// One pass's hypotheses (K classes, then unknown; sum 1) from the classifier's
    /// probabilities and the classes' p-values, by [`Novelty::combination`].
    fn combine(&self, probabilities: &[f32], p_values: &[f64]) -> Vec<f32> {
        let weighed: Vec<f64> = probabilities
            .iter()
            .zip(p_values)
            .map(|(&p, &pv)| p.max(0.0) as f64 * pv)
            .collect();
        match self.combination {
            Combination::PerClass => {
                let mut h = weighed;
                h.push(self.rho);
                let sum: f64 = h.iter().sum();
                h.iter().map(|v| (v / sum) as f32).collect()
            }
            Combination::Gate => {
                let s: f64 = weighed.iter().sum();
                let total: f64 = probabilities.iter().map(|&p| p.max(0.0) as f64).sum();
                let unknown = self.rho / (s + self.rho);
                let mut h: Vec<f32> = probabilities
                    .iter()
                    .map(|&p| {
                        (p.max(0.0) as f64 / total.max(f64::MIN_POSITIVE) * (1.0 - unknown)) as f32
                    })
                    .collect();
                h.push(unknown as f32);
                h
            }
        }
    }

    /// Structural and numeric checks of a loaded hypothesis (each failure names what is wrong).
    /// Values of the description this hypothesis was fitted on ([`DIMS_V1`] or [`DIMS`]).
    pub fn dims(&self) -> usize {
        self.description.len()
    }

    pub fn validate(&self) -> Result<(), String> {
        let bad = |m: String| Err(format!("novelty calibration: {m}"));
        let dims = self.dims();
        if !(dims == DIMS || dims == DIMS_V1)
            || self.description.iter().zip(NAMES).any(|(a, b)| a != b)
        {
            return bad(format!(
                "describes {:?}, this xtiond computes {:?} (or its first {DIMS_V1})",
                self.description, NAMES
            ));
        }
        let n = self.reference_class.len();
        if n == 0 || self.reference.len() != n * dims {
            return bad(format!(
                "{} reference values for {n} clouds of {dims}",
                self.reference.len()
            ));
        }
        if self
            .reference_class
            .iter()
            .any(|&c| c as usize >= self.n_classes)
        {
            return bad("a reference cloud's class is out of range".into());
        }
        if self.scale.len() != self.n_classes * dims {
            return bad(format!(
                "{} scales for {} classes",
                self.scale.len(),
                self.n_classes
            ));
        }
        if self.reference.iter().any(|v| !v.is_finite())
            || self.scale.iter().any(|v| !(v.is_finite() && *v > 0.0))
        {
            return bad("non-finite reference or non-positive scale".into());
        }
        if self.calibration.is_empty()
            || self
                .calibration
                .iter()
                .any(|v| !(v.is_finite() && *v >= 0.0))
            || self.calibration.windows(2).any(|w| w[0] > w[1])
        {
            return bad("calibration scores missing, negative, not finite or not sorted".into());
        }
        if !(self.rate > 0.0 && self.rate < 0.5) {
            return bad(format!("rate {} outside (0, 0.5)", self.rate));
        }
        if !(self.rho.is_finite() && self.rho > 0.0 && self.rho < 1.0) {
            return bad(format!("rho {} outside (0, 1)", self.rho));
        }
        let finite = self.threshold.is_finite() && self.tail.is_finite();
        if !(finite && self.threshold >= 0.0 && self.tail > 0.0) {
            return bad(format!(
                "threshold {} / tail {} not finite and positive",
                self.threshold, self.tail
            ));
        }
        Ok(())
    }

    /// Scores of a description against every class (see the module docs).
    pub fn scores(&self, z: &Description) -> Vec<f32> {
        let dims = self.dims();
        let mut best = vec![f32::INFINITY; self.n_classes];
        let inv: Vec<f32> = self.scale.iter().map(|v| 1.0 / v).collect();
        for (r, &c) in self.reference.chunks_exact(dims).zip(&self.reference_class) {
            let c = c as usize;
            let d = distance(z, r, &inv[c * dims..(c + 1) * dims], dims);
            if d < best[c] {
                best[c] = d;
            }
        }
        best
    }

    /// The p-value of a score: the fraction of held-out known clouds scoring at least as much.
    pub fn p_value(&self, s: f32) -> f64 {
        let n = self.calibration.len();
        let last = self.calibration[n - 1];
        if s.is_nan() {
            return 1.0 / (n + 1) as f64;
        }
        if s > last {
            return (-(s - last) as f64 / self.tail as f64).exp() / (n + 1) as f64;
        }
        let below = self.calibration.partition_point(|&c| c < s);
        (1 + n - below) as f64 / (n + 1) as f64
    }

    /// The hypotheses of one pass from the classifier's probabilities (K, sum 1) and the
    /// cloud's description; None when the description is not finite.
    pub fn assess(&self, probabilities: &[f32], z: &Description) -> Option<Assessment> {
        if z[..self.dims().min(DIMS)].iter().any(|v| !v.is_finite())
            || probabilities.len() != self.n_classes
        {
            return None;
        }
        let s = self.scores(z);
        let pv: Vec<f64> = s.iter().map(|&sc| self.p_value(sc)).collect();
        let top = super::knn::argmax(probabilities);
        let hypotheses = self.combine(probabilities, &pv);
        Some(Assessment {
            score: s[top],
            p_value: self.p_value(s[top]),
            p_unknown: hypotheses[self.n_classes],
            hypotheses,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two classes, two placements each, their descriptions apart in every value.
    fn two_classes() -> Novelty {
        let mut rows = Vec::new();
        let (mut labels, mut groups) = (Vec::new(), Vec::new());
        for c in 0..2usize {
            for g in 0..2usize {
                for k in 0..5 {
                    let v = c as f32 * 3.0 + 0.01 * (g * 5 + k) as f32;
                    rows.push([v; DIMS]);
                    labels.push(c);
                    groups.push(c * 2 + g);
                }
            }
        }
        Novelty::fit(&rows, &labels, &groups, None, 2, 0.05, 0.8)
            .unwrap()
            .0
    }

    #[test]
    fn the_gate_keeps_the_classifiers_choice_and_only_moves_probability_to_unknown() {
        let nv = two_classes();
        assert_eq!(nv.combination, Combination::Gate);
        assert_eq!(nv.dims(), DIMS);
        // The classifier leans to class 0, the description is class 1's.
        let z = [3.02f32; DIMS];
        let h = nv.assess(&[0.7, 0.3], &z).unwrap().hypotheses;
        assert_eq!(h.len(), 3);
        assert!((h.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        assert!(
            h[0] > h[1],
            "the gate handed class 0's evidence to class 1: {h:?}"
        );
        assert!((h[0] / h[1] - 0.7 / 0.3).abs() < 1e-3, "{h:?}");
        // Weighing each class by its own p-value flips the choice to the class that fits.
        let per_class = Novelty {
            combination: Combination::PerClass,
            ..nv.clone()
        };
        let q = per_class.assess(&[0.7, 0.3], &z).unwrap().hypotheses;
        assert!(q[1] > q[0], "{q:?}");
        // A description unlike both classes goes to unknown under the gate.
        let far = nv.assess(&[0.7, 0.3], &[-20.0; DIMS]).unwrap().hypotheses;
        assert!(far[2] > 0.99, "{far:?}");
        // A known-looking description keeps nearly all of the classifier's probability.
        let near = nv.assess(&[0.99, 0.01], &[0.02; DIMS]).unwrap().hypotheses;
        assert!(near[0] > 0.95 && near[2] < 0.05, "{near:?}");
    }

    #[test]
    fn a_first_description_hypothesis_scores_on_its_eleven_values() {
        let nv = two_classes();
        // The same hypothesis stored on the first eleven values, as files before 2026-12-22.
        let stride = |v: &[f32], n: usize| -> Vec<f32> {
            v.chunks_exact(DIMS).flat_map(|r| r[..n].to_vec()).collect()
        };
        let v1 = Novelty {
            description: NAMES[..DIMS_V1].iter().map(|s| s.to_string()).collect(),
            reference: stride(&nv.reference, DIMS_V1),
            scale: stride(&nv.scale, DIMS_V1),
            ..nv.clone()
        };
        v1.validate().unwrap();
        assert_eq!(v1.dims(), DIMS_V1);
        // Only the first eleven values count: the rest may be anything.
        let mut z = [0.02f32; DIMS];
        z[DIMS_V1..].iter_mut().for_each(|v| *v = 1e6);
        assert!(v1.scores(&z)[0] < 1.0, "{:?}", v1.scores(&z));
        assert!(nv.scores(&z)[0] > 1e3);
        // Other lengths, or other names, are refused.
        let mut bad = v1.clone();
        bad.description.pop();
        assert!(bad.validate().unwrap_err().contains("describes"));
        let mut renamed = nv.clone();
        renamed.description[12] = "something_else".into();
        assert!(renamed.validate().is_err());
    }

    #[test]
    fn the_description_from_the_features_is_the_description() {
        let points: Vec<[f32; 3]> = (0..400)
            .map(|i| {
                let t = i as f32;
                [
                    (t * 0.37).sin() * 0.04,
                    (t * 0.11).cos() * 0.02,
                    0.7 + (t * 0.05).sin() * 0.01,
                ]
            })
            .collect();
        let colors: Vec<[u8; 3]> = (0..400)
            .map(|i| [(i % 200) as u8, 90, (i % 50) as u8])
            .collect();
        let p = Prepared::new(&points, &colors);
        for families in ["A,B,C,G,H", "A,B,C,F,G,I,J,L,M", "A,G,H,J,M"] {
            let set = FeatureSet::parse(families).unwrap();
            let f = set.compute_prepared(&p);
            assert_eq!(
                describe_with(&p, Some((&set, &f))),
                describe(&p),
                "{families}"
            );
        }
        // A set without those families computes them.
        let other = FeatureSet::parse("B,C").unwrap();
        let g = other.compute_prepared(&p);
        assert_eq!(describe_with(&p, Some((&other, &g))), describe(&p));
    }
}
