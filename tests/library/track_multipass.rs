//! Offline multi-pass evaluation (src/track/multipass.rs).

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use xtiond::track::multipass::{evaluate, fuse_with, Counts};
use xtiond::track::{BayesFilter, BayesParams, TrackError};

const K: usize = 15;

/// A simulated classifier of known single-pass accuracy: with probability `acc` its peak is on
/// the true class, otherwise on a random wrong one; the peak holds 40-90 % of the mass, the rest
/// is spread at random.
fn simulated(seed: u64, per_class: usize, acc: f64) -> Vec<(usize, Vec<f32>)> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut v = Vec::new();
    for c in 0..K {
        for _ in 0..per_class {
            let peak = if rng.gen_bool(acc) {
                c
            } else {
                (c + rng.gen_range(1..K)) % K
            };
            let mass: f32 = rng.gen_range(0.4..0.9);
            let mut rest: Vec<f32> = (0..K).map(|_| rng.gen::<f32>()).collect();
            rest[peak] = 0.0;
            let s: f32 = rest.iter().sum();
            let mut p: Vec<f32> = rest.iter().map(|r| r / s * (1.0 - mass)).collect();
            p[peak] = mass;
            v.push((c, p));
        }
    }
    v
}

#[test]
fn deterministic_for_a_seed() {
    let preds = simulated(11, 20, 0.7);
    let a = evaluate(BayesParams::default(), &preds, K, 3, 42, 0.5).unwrap();
    let b = evaluate(BayesParams::default(), &preds, K, 3, 42, 0.5).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), preds.len());
    assert!(
        a.iter().zip(&preds).all(|(d, p)| d.0 == p.0),
        "true classes in input order"
    );
    // Another seed draws other partners: some decisions differ.
    let c = evaluate(BayesParams::default(), &preds, K, 3, 43, 0.5).unwrap();
    assert_ne!(a, c);
    // The draws do not depend on the threshold: a decision at 0.5 is the top class at 0.
    let top = evaluate(BayesParams::default(), &preds, K, 3, 42, 0.0).unwrap();
    for (d, t) in a.iter().zip(&top) {
        assert!(t.1.is_some());
        if d.1.is_some() {
            assert_eq!(d.1, t.1);
        }
    }
    // ...and the fused filters behind them are the same ones.
    let fused = fuse_with(BayesParams::default(), &preds, K, 3, 42).unwrap();
    for (d, (t, f)) in a.iter().zip(&fused) {
        assert_eq!(f.passes(), 3);
        assert_eq!(*d, (*t, f.decide(0.5)));
    }
}

#[test]
fn one_pass_is_the_filter_on_each_cloud_alone() {
    let preds = simulated(5, 10, 0.8);
    let got = evaluate(BayesParams::default(), &preds, K, 1, 0, 0.5).unwrap();
    for (i, (c, p)) in preds.iter().enumerate() {
        let mut f = BayesFilter::new(K, BayesParams::default());
        f.update(p).unwrap();
        assert_eq!(got[i], (*c, f.decide(0.5)), "cloud {i}");
    }
}

#[test]
fn fused_accuracy_rises_with_passes() {
    let preds = simulated(1, 20, 0.8);
    let acc: Vec<f64> = [1, 2, 3, 5]
        .iter()
        .map(|&n| {
            Counts::of(&evaluate(BayesParams::default(), &preds, K, n, 7, 0.5).unwrap()).accuracy()
        })
        .collect();
    eprintln!("fused accuracy for 1, 2, 3, 5 passes: {acc:?}");
    // 80 % of the peaks are right, but peaks under 0.5 stay unclassified on their own.
    assert!(acc[0] > 0.5 && acc[0] < 0.8, "single pass: {}", acc[0]);
    assert!(acc[0] < acc[2] && acc[2] < acc[3], "{acc:?}");
    assert!(acc[1] > acc[0] - 0.02, "{acc:?}");
    assert!(acc[3] >= 0.97, "5 passes of an 80 % classifier: {acc:?}");
    let c5 = Counts::of(&evaluate(BayesParams::default(), &preds, K, 5, 7, 0.5).unwrap());
    assert!(c5.wrong as f64 / c5.total as f64 <= 0.01, "{c5:?}");
}

#[test]
fn partners_are_other_clouds_of_the_same_class() {
    // Class 0: one cloud confidently wrong (says class 1), four right. Class 1: all right.
    let right0 = vec![0.8, 0.1, 0.1];
    let wrong0 = vec![0.02, 0.96, 0.02];
    let right1 = vec![0.1, 0.8, 0.1];
    let mut preds = vec![(0, wrong0)];
    preds.extend((0..4).map(|_| (0, right0.clone())));
    preds.extend((0..5).map(|_| (1, right1.clone())));
    let one = evaluate(BayesParams::default(), &preds, 3, 1, 9, 0.5).unwrap();
    assert_eq!(one[0], (0, Some(1)), "alone, the bad cloud is wrong");
    let five = evaluate(BayesParams::default(), &preds, 3, 5, 9, 0.5).unwrap();
    assert_eq!(
        five[0],
        (0, Some(0)),
        "fused with its 4 classmates it is right"
    );
    assert!(five[5..].iter().all(|&(t, d)| d == Some(t)), "{five:?}");
    // A cloud alone in its class is fused alone; more passes than classmates reuse them.
    let lonely = vec![
        (0, vec![0.3, 0.7]),
        (1, vec![0.2, 0.8]),
        (1, vec![0.4, 0.6]),
    ];
    let d = evaluate(BayesParams::default(), &lonely, 2, 5, 1, 0.5).unwrap();
    assert_eq!(d, vec![(0, Some(1)), (1, Some(1)), (1, Some(1))]);
}

#[test]
fn bad_input_is_a_typed_error() {
    let preds = vec![(0, vec![0.5, 0.5]), (2, vec![0.5, 0.5])];
    let e = evaluate(BayesParams::default(), &preds, 2, 3, 0, 0.5).unwrap_err();
    assert!(matches!(e, TrackError::Multipass(_)));
    assert!(e.to_string().contains("cloud 1"), "{e}");
    assert!(
        evaluate(BayesParams::default(), &preds[..1], 2, 0, 0, 0.5).is_err(),
        "0 passes"
    );
    assert!(evaluate(
        BayesParams::default(),
        &[(0, vec![0.5, f32::NAN])],
        2,
        2,
        0,
        0.5
    )
    .is_err());
    assert!(
        evaluate(BayesParams::default(), &[(0, vec![1.0])], 2, 2, 0, 0.5).is_err(),
        "wrong length"
    );
    assert!(
        evaluate(BayesParams::default(), &preds[..1], 2, 2, 0, 1.5).is_err(),
        "threshold"
    );
    // Explicit parameters: a huge floor makes a single pass less decisive.
    let strict = evaluate(
        BayesParams {
            likelihood_floor: 0.5,
            posterior_floor: 1e-4,
            ..BayesParams::default()
        },
        &[(0, vec![0.7, 0.3])],
        2,
        1,
        0,
        0.6,
    )
    .unwrap();
    assert_eq!(strict, vec![(0, None)]);
}
