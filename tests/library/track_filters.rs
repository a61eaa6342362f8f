//! Naive Bayes filter and Kalman filter of the tracking stage (src/track/bayes.rs, kalman.rs).

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::PI;
use xtiond::track::{BayesFilter, BayesParams, KalmanParams, PoseFilter};

fn normal(rng: &mut impl Rng) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// A noisy classifier output for `truth`: random weights, the true class a bit heavier.
fn noisy_vector(rng: &mut impl Rng, k: usize, truth: usize, bias: f32) -> Vec<f32> {
    let mut v: Vec<f32> = (0..k).map(|_| rng.gen::<f32>()).collect();
    v[truth] += bias;
    let s: f32 = v.iter().sum();
    v.iter().map(|x| x / s).collect()
}

#[test]
fn bayes_converges_to_the_true_class_from_noisy_passes() {
    let k = 6;
    let mut single_correct = 0;
    let mut single_total = 0;
    for seed in 0..20u64 {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let truth = (seed as usize) % k;
        let mut f = BayesFilter::new(k, BayesParams::default());
        for _ in 0..40 {
            let v = noisy_vector(&mut rng, k, truth, 0.4);
            let argmax = (0..k).max_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap();
            single_correct += (argmax == truth) as u32;
            single_total += 1;
            f.update(&v).unwrap();
        }
        let post = f.posterior();
        assert_eq!(f.passes(), 40);
        assert!((post.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        assert!(
            post[truth] > 0.99,
            "seed {seed}: posterior {post:?} did not converge to class {truth}"
        );
        assert_eq!(f.decide(0.9), Some(truth));
    }
    // The single passes really are noisy: the fusion is doing the work.
    let acc = single_correct as f64 / single_total as f64;
    assert!(
        acc < 0.75,
        "single-pass accuracy {acc} is too easy for this test"
    );
}

#[test]
fn bayes_floor_prevents_collapse() {
    let floors = BayesParams {
        likelihood_floor: 0.01,
        ..BayesParams::default()
    };
    let mut floored = BayesFilter::new(3, floors);
    let mut raw = BayesFilter::new(
        3,
        BayesParams {
            likelihood_floor: 1e-12,
            posterior_floor: 1e-12,
            ..BayesParams::default()
        },
    );
    for f in [&mut floored, &mut raw] {
        f.update(&[0.0, 1.0, 0.0]).unwrap();
    }
    let p = floored.posterior();
    // 0.01 / (0.01 + 1 + 0.01)
    assert!(
        p[0] > 0.009 && p[2] > 0.009,
        "floored posterior collapsed: {p:?}"
    );
    assert!(
        raw.posterior()[0] < 1e-9,
        "without the floor the class is zeroed"
    );
    // Many one-sided passes: the posterior floor keeps every class alive.
    for _ in 0..500 {
        floored.update(&[0.0, 1.0, 0.0]).unwrap();
    }
    let p = floored.posterior();
    let floor = BayesParams::default().posterior_floor;
    assert!(p[0] >= 0.99 * floor, "{p:?}");
    assert!(p[1] < 1.0 && p[1] > 0.999, "{p:?}");
}

#[test]
fn bayes_recovers_from_a_confident_wrong_pass() {
    let good = [0.7, 0.2, 0.1];
    let wrong = [0.0, 1.0, 0.0];
    let run = |params: BayesParams| {
        let mut f = BayesFilter::new(3, params);
        f.update(&good).unwrap();
        f.update(&wrong).unwrap();
        let after_wrong = f.decide(0.5);
        f.update(&good).unwrap();
        f.update(&good).unwrap();
        f.update(&good).unwrap();
        (after_wrong, f.decide(0.5), f.posterior())
    };
    // A floor of 0.01: one pass can shift a class against another by at most 100x.
    let floored = BayesParams {
        likelihood_floor: 0.01,
        ..BayesParams::default()
    };
    let (after_wrong, end, post) = run(floored);
    assert_eq!(after_wrong, Some(1), "the wrong pass did win for a moment");
    assert_eq!(end, Some(0), "not recovered after 3 good passes: {post:?}");
    // The same sequence without the floor never recovers: the floor is what makes it work.
    let (_, end, post) = run(BayesParams {
        likelihood_floor: 1e-12,
        posterior_floor: 1e-12,
        ..floored
    });
    assert_eq!(end, Some(1), "{post:?}");
}

#[test]
fn kalman_constant_position_converges_and_variance_decreases() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let truth = [0.12f64, -0.05, 0.91];
    let params = KalmanParams::default(); // R = 1e-4 m²: σ = 1 cm
    let sigma = params.r_pos.sqrt();
    let meas = |rng: &mut Xoshiro256PlusPlus| truth.map(|t| (t + sigma * normal(rng)) as f32);
    let mut f = PoseFilter::new(meas(&mut rng), None, params);
    let mut variances = vec![f.position_variance()[0]];
    let (mut raw_se, mut filt_se) = (0.0, 0.0);
    for i in 0..400 {
        f.predict();
        let z = meas(&mut rng);
        f.update_position(z);
        variances.push(f.position_variance()[0]);
        if i >= 200 {
            for a in 0..3 {
                raw_se += (z[a] as f64 - truth[a]).powi(2);
                filt_se += (f.position()[a] as f64 - truth[a]).powi(2);
            }
        }
    }
    // Variance never increases across predict+update here and ends far below R.
    for w in variances.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-9), "{} -> {}", w[0], w[1]);
    }
    assert!(variances.last().unwrap() * 5.0 < variances[0]);
    let (raw, filt) = ((raw_se / 600.0).sqrt(), (filt_se / 600.0).sqrt());
    assert!(filt < 0.4 * raw, "filtered rms {filt} vs raw {raw}");
    let err: f64 = (0..3)
        .map(|a| (f.position()[a] as f64 - truth[a]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 0.006, "final error {err} m");
}

/// Angular distance in [0, π].
fn ang_dist(a: f64, b: f64) -> f64 {
    xtiond::track::wrap_angle(a - b).abs()
}

#[test]
fn kalman_yaw_wraps_around_pi() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let truth = PI - 0.03; // measurements land on both sides of ±π
    let m =
        |rng: &mut Xoshiro256PlusPlus| xtiond::track::wrap_angle(truth + 0.15 * normal(rng)) as f32;
    let mut f = PoseFilter::new([0.0; 3], Some(m(&mut rng)), KalmanParams::default());
    let (mut neg, mut pos) = (0, 0);
    let v0 = f.yaw_variance();
    for _ in 0..300 {
        f.predict();
        let z = m(&mut rng);
        if z < 0.0 {
            neg += 1
        } else {
            pos += 1
        }
        f.update_yaw(z, 1);
        let y = f.yaw() as f64;
        assert!(y > -PI && y <= PI, "yaw {y} outside (-π, π]");
    }
    assert!(
        neg > 30 && pos > 30,
        "measurements must straddle ±π ({neg}/{pos})"
    );
    let y = f.yaw() as f64;
    assert!(ang_dist(y, truth) < 0.08, "yaw {y} vs {truth}");
    assert!(f.yaw_variance() < v0);
    // A naive (non-angular) mean of such measurements would be near 0: far from the truth.
}

#[test]
fn kalman_symmetric_yaw_stays_on_one_branch() {
    let truth = 0.4f64;
    let mut f = PoseFilter::new([0.0; 3], Some(truth as f32), KalmanParams::default());
    let mut g = f.clone();
    for i in 0..100 {
        f.predict();
        g.predict();
        // The best-matching view flips by a half turn every other frame (a box seen from above).
        let z = if i % 2 == 0 { truth } else { truth - PI } as f32;
        f.update_yaw(z, 2);
        g.update_yaw(z, 1);
    }
    assert!(ang_dist(f.yaw() as f64, truth) < 0.02, "{}", f.yaw());
    // Without declaring the symmetry the flips drag the estimate off both branches.
    let d = ang_dist(g.yaw() as f64, truth).min(ang_dist(g.yaw() as f64, truth - PI));
    assert!(d > 0.3, "unexpected: {}", g.yaw());
}

mod properties {
    use proptest::prelude::*;
    use xtiond::track::{wrap_angle, BayesFilter, BayesParams, Observation, Tracker};

    proptest! {
        #[test]
        fn wrap_angle_lands_in_range_and_keeps_the_angle(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            let turns = (a - w) / (2.0 * std::f64::consts::PI);
            prop_assert!((turns - turns.round()).abs() < 1e-9);
        }

        #[test]
        fn posterior_stays_a_floored_distribution(
            passes in prop::collection::vec(prop::collection::vec(0.0f32..1.0, 5), 1..60)
        ) {
            let params = BayesParams::default();
            let mut f = BayesFilter::new(5, params);
            for p in &passes {
                if p.iter().sum::<f32>() > 0.0 {
                    f.update(p).unwrap();
                }
            }
            let post = f.posterior();
            prop_assert!((post.iter().sum::<f32>() - 1.0).abs() < 1e-4);
            for v in post {
                prop_assert!(v.is_finite() && v >= 0.99 * params.posterior_floor);
            }
        }

        #[test]
        fn live_track_ids_are_unique(
            frames in prop::collection::vec(
                prop::collection::vec((-0.3f32..0.3, -0.3f32..0.3), 0..6), 1..30)
        ) {
            let mut tr = Tracker::new(&Default::default(), 0);
            for f in &frames {
                let obs: Vec<Observation> = f.iter().map(|&(x, y)| Observation {
                    position: [x, y, 1.0], extents: [0.0; 3], points: 1,
                    probabilities: None, yaw: None,
                }).collect();
                let out = tr.update(&obs, 0.5);
                prop_assert_eq!(out.len(), obs.len());
                let mut ids: Vec<u32> = tr.tracks(0.5).iter().map(|t| t.id).collect();
                let n = ids.len();
                ids.dedup();
                prop_assert_eq!(ids.len(), n);
                prop_assert!(ids.iter().all(|&i| i >= 1));
            }
        }
    }
}
