//! The "unknown object" hypothesis: how unlike the training clouds of each class a cloud is,
//! in what a depth camera measures directly.
//!
//! **Description.** Eleven values of the cloud that do not depend on its pose or on the
//! brightness of the light: the log of its extents along the principal axes (3) and of its
//! robust 5–95 % extents (3), the log of its point count (occupied 2.5 mm voxels, i.e. visible
//! area), and its damped chromaticity (median r and g chromaticity, chroma, damped saturation;
//! [`crate::features::chromaticity::damped`]). Size is what separates a cereal box from a
//! profile; logs make a tolerance relative (a 1 cm error matters on a nut, not on a container).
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
//! beyond the largest). The unknown hypothesis of one pass is then
//!
//! ```text
//! P(c | x) ∝ p(c | x) · π_c(x)      P(unknown | x) ∝ ρ
//! ```
//!
//! with `π_c` the p-value of `s_c(x)`, `p(c | x)` the classifier's calibrated probabilities and
//! `ρ = rate · (1 − t) / t` (`t` the model's decision threshold): a known object whose p-value
//! is below `rate` can no longer reach `t`, so known objects at new placements lose their label
//! to the novelty rule at about `rate` (0.02 by default), by construction and measured on the
//! held-out placements.

use crate::features::{chromaticity, extents, radial, Family, FeatureSet, Prepared};
use serde::{Deserialize, Serialize};

/// Number of values of the description.
pub const DIMS: usize = 11;
/// Default rate of known objects (at new placements) that the rule may call unknown.
pub const DEFAULT_RATE: f64 = 0.1;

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
];

/// The description of a cloud (see the module docs).
pub fn describe(p: &Prepared) -> [f32; DIMS] {
    describe_with(p, None)
}

/// [`describe`], taking the extents, robust extents and damped chromaticity from the cloud's
/// feature vector `f` of `set` when it has those families (the default model's do: the
/// description then costs almost nothing beyond the classifier's features).
pub fn describe_with(p: &Prepared, features: Option<(&FeatureSet, &[f32])>) -> [f32; DIMS] {
    let ln = |v: f32| v.max(1e-3).ln();
    let (mut e, mut r, mut c) = (None, None, None);
    if let Some((set, f)) = features {
        let mut at = 0;
        for fam in set.families() {
            let n = fam.len();
            let Some(v) = f.get(at..at + n) else { break };
            match fam {
                Family::Extents => e = Some([v[0], v[1], v[2]]),
                Family::Radial => r = Some([v[n - 3], v[n - 2], v[n - 1]]),
                Family::DampedChromaticity => c = Some([v[0], v[1], v[2], v[3]]),
                _ => {}
            }
            at += n;
        }
    }
    let e = e.unwrap_or_else(|| extents::values(p));
    let r = r.unwrap_or_else(|| radial::robust_extents(p));
    let c = c.unwrap_or_else(|| {
        let d = chromaticity::damped::values(p.colors);
        [d[0], d[1], d[2], d[3]]
    });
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
    ]
}

/// The fitted unknown-object hypothesis, stored in the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Novelty {
    /// Names of the description's values (checked on load).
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

/// `sqrt(mean_d ((a_d − b_d) / s_d)²)`.
#[inline]
fn distance(a: &[f32], b: &[f32], inv_scale: &[f32]) -> f32 {
    let mut acc = 0.0f32;
    for d in 0..DIMS {
        let t = (a[d] - b[d]) * inv_scale[d];
        acc += t * t;
    }
    (acc / DIMS as f32).sqrt()
}

impl Novelty {
    /// Fits the hypothesis on training clouds' descriptions `rows` (clean, one per cloud),
    /// their classes and placement groups; `threshold` is the model's decision threshold.
    /// Also returns each row's held-out score against its own class (None for a class with a
    /// single placement). Fails when no class has two placements (nothing to calibrate on) or
    /// on bad input.
    pub fn fit(
        rows: &[[f32; DIMS]],
        labels: &[usize],
        groups: &[usize],
        n_classes: usize,
        rate: f64,
        threshold: f32,
    ) -> Result<(Novelty, Vec<Option<f32>>), String> {
        if rows.len() != labels.len() || rows.len() != groups.len() {
            return Err("rows, labels and groups differ in length".into());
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
                        .map(|r| distance(&rows[i], r, &inv))
                        .fold(f32::INFINITY, f32::min);
                    calibration.push(best);
                    held_out[i] = Some(best);
                }
            }
        }
        if calibration.is_empty() {
            return Err("no class has two placements to hold one out".into());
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
        z: &[f32; DIMS],
        label: usize,
        held_out: Option<f32>,
    ) -> Vec<f32> {
        let s = self.scores(z);
        let mut h: Vec<f64> = probabilities
            .iter()
            .zip(&s)
            .enumerate()
            .map(|(c, (&p, &sc))| {
                let pv = if c == label {
                    held_out.map_or(0.5, |v| self.p_value(v))
                } else {
                    self.p_value(sc)
                };
                p.max(0.0) as f64 * pv
            })
            .collect();
        h.push(self.rho);
        let sum: f64 = h.iter().sum();
        h.iter().map(|v| (v / sum) as f32).collect()
    }

    /// Structural and numeric checks of a loaded hypothesis (each failure names what is wrong).
    pub fn validate(&self) -> Result<(), String> {
        let bad = |m: String| Err(format!("novelty calibration: {m}"));
        if self.description.len() != DIMS || self.description.iter().zip(NAMES).any(|(a, b)| a != b)
        {
            return bad(format!(
                "describes {:?}, this xtiond computes {:?}",
                self.description, NAMES
            ));
        }
        let n = self.reference_class.len();
        if n == 0 || self.reference.len() != n * DIMS {
            return bad(format!(
                "{} reference values for {n} clouds of {DIMS}",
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
        if self.scale.len() != self.n_classes * DIMS {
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
    pub fn scores(&self, z: &[f32; DIMS]) -> Vec<f32> {
        let mut best = vec![f32::INFINITY; self.n_classes];
        let inv: Vec<f32> = self.scale.iter().map(|v| 1.0 / v).collect();
        for (r, &c) in self.reference.chunks_exact(DIMS).zip(&self.reference_class) {
            let c = c as usize;
            let d = distance(z, r, &inv[c * DIMS..(c + 1) * DIMS]);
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
    pub fn assess(&self, probabilities: &[f32], z: &[f32; DIMS]) -> Option<Assessment> {
        if z.iter().any(|v| !v.is_finite()) || probabilities.len() != self.n_classes {
            return None;
        }
        let s = self.scores(z);
        let mut h: Vec<f64> = probabilities
            .iter()
            .zip(&s)
            .map(|(&p, &sc)| p.max(0.0) as f64 * self.p_value(sc))
            .collect();
        h.push(self.rho);
        let sum: f64 = h.iter().sum();
        let top = super::knn::argmax(probabilities);
        let hypotheses: Vec<f32> = h.iter().map(|v| (v / sum) as f32).collect();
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
        let set = FeatureSet::parse("A,B,C,G,H").unwrap();
        let f = set.compute_prepared(&p);
        assert_eq!(describe_with(&p, Some((&set, &f))), describe(&p));
        // A set without those families computes them.
        let other = FeatureSet::parse("B,C").unwrap();
        let g = other.compute_prepared(&p);
        assert_eq!(describe_with(&p, Some((&other, &g))), describe(&p));
    }
}
