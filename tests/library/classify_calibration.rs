//! Calibration on synthetic scores with a known class overlap: the temperature recovers a known
//! over-confidence, the calibrated probabilities match observed frequencies, and the threshold
//! is the lowest one whose false-positive rate meets the target.

use xtiond::classify::calibrate::{self, apply_temperature, FLOOR};

/// xorshift64*, uniform in (0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(2685821657736338717) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller).
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next(), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Two classes with x ~ N(±½, 1): the true posterior of class 1 is σ(x). The classifier's
/// scores are over- (k > 1) or under-confident (k < 1) by a factor `k` in log-odds:
/// p = σ(kx). Returns (label, raw probabilities, true posterior of the label).
fn overlap(n: usize, k: f64, seed: u64) -> Vec<(usize, Vec<f32>, f64)> {
    let mut r = Rng(seed);
    (0..n)
        .map(|i| {
            let y = i % 2;
            let x = if y == 1 { 0.5 } else { -0.5 } + r.normal();
            let s = |z: f64| 1.0 / (1.0 + (-z).exp());
            let p1 = s(k * x);
            let q1 = s(x);
            let truth = if y == 1 { q1 } else { 1.0 - q1 };
            (y, vec![(1.0 - p1) as f32, p1 as f32], truth)
        })
        .collect()
}

#[test]
fn temperature_recovers_a_known_over_confidence() {
    for k in [2.5, 0.5] {
        let data = overlap(20_000, k, 11);
        let scores: Vec<(usize, Vec<f32>)> = data.iter().map(|(y, p, _)| (*y, p.clone())).collect();
        let t = calibrate::fit_temperature(&scores, FLOOR);
        // Temperature on log-probabilities divides the log-odds by T: T = k undoes it (the floor
        // caps the rare most extreme scores, so allow a few per cent).
        assert!((t - k).abs() < 0.05 * k, "k = {k}: fitted T = {t}");
        assert!(
            calibrate::nll(&scores, t, FLOOR) < calibrate::nll(&scores, 1.0, FLOOR),
            "the fit must lower the NLL"
        );
    }
}

#[test]
fn calibrated_probabilities_match_observed_frequencies() {
    let data = overlap(40_000, 2.5, 5);
    let scores: Vec<(usize, Vec<f32>)> = data.iter().map(|(y, p, _)| (*y, p.clone())).collect();
    let cal = calibrate::fit(&scores, 0.01);
    // Reliability: in each bin of the calibrated top probability, the fraction correct equals
    // the mean predicted probability (raw scores are far off: they claim ~0.99 where 0.9 holds).
    let mut bins = [(0.0f64, 0.0f64, 0usize); 5];
    let mut raw_gap = 0.0f64;
    for (y, p, _) in &data {
        let q = cal.apply(p);
        let best = if q[1] > q[0] { 1 } else { 0 };
        let b = (((q[best] - 0.5) / 0.1) as usize).min(4);
        bins[b].0 += q[best] as f64;
        bins[b].1 += (best == *y) as u8 as f64;
        bins[b].2 += 1;
        let rb = if p[1] > p[0] { 1 } else { 0 };
        raw_gap += p[rb] as f64 - (rb == *y) as u8 as f64;
    }
    for (i, (sp, sc, n)) in bins.iter().enumerate() {
        if *n < 500 {
            continue;
        }
        let (pred, obs) = (sp / *n as f64, sc / *n as f64);
        assert!(
            (pred - obs).abs() < 0.03,
            "bin {i}: predicted {pred:.3}, observed {obs:.3} (n {n})"
        );
    }
    assert!(
        raw_gap / data.len() as f64 > 0.05,
        "the raw scores were over-confident"
    );
    // Calibrated = the known true posterior of the top class.
    let mut err = 0.0f64;
    for (_, p, _) in data.iter().take(2000) {
        let q = cal.apply(p);
        let x_logit = ((p[1] as f64 + FLOOR) / (p[0] as f64 + FLOOR)).ln() / 2.5;
        let truth1 = 1.0 / (1.0 + (-x_logit).exp());
        err += (q[1] as f64 - truth1).abs();
    }
    assert!(err / 2000.0 < 0.02, "mean |q - posterior| {}", err / 2000.0);
}

#[test]
fn the_threshold_is_the_lowest_meeting_the_fpr_target() {
    let data = overlap(20_000, 2.5, 9);
    let scores: Vec<(usize, Vec<f32>)> = data.iter().map(|(y, p, _)| (*y, p.clone())).collect();
    for target in [0.01, 0.03] {
        let cal = calibrate::fit(&scores, target);
        assert!(cal.target_met);
        let calibrated: Vec<(usize, Vec<f32>)> = scores
            .iter()
            .map(|(y, p)| (*y, apply_temperature(p, cal.temperature, cal.floor)))
            .collect();
        let (tpr, fpr, uncl) = calibrate::rates(&calibrated, cal.threshold);
        assert!(fpr <= target, "FPR {fpr} at {}", cal.threshold);
        assert_eq!((tpr, fpr, uncl), (cal.tpr, cal.fpr, cal.unclassified));
        let lower = cal.threshold - 0.01;
        if lower >= 0.5 {
            let (_, f, _) = calibrate::rates(&calibrated, lower - 1e-6);
            assert!(f > target, "a lower threshold {lower} also met {target}");
        }
        // Known overlap: the error rate among decisions at posterior ≥ t is about 1 − t on
        // average, so a 1 % FPR needs a threshold well above 0.5.
        if target == 0.01 {
            assert!(cal.threshold > 0.8, "threshold {}", cal.threshold);
        }
    }
    // Scores that carry no information calibrate to ~uniform, and the rule then decides
    // nothing rather than guess.
    let noise: Vec<(usize, Vec<f32>)> = (0..1000).map(|i| (i % 2, vec![0.4, 0.6])).collect();
    let cal = calibrate::fit(&noise, 0.01);
    assert!(cal.temperature > 5.0, "T {}", cal.temperature);
    assert_eq!((cal.tpr, cal.fpr, cal.unclassified), (0.0, 0.0, 1.0));
}
