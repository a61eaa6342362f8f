//! Training rows: the feature vectors of a dataset's clouds, and the perturbed copies that
//! simulate another recording session (colour) or another segmentation (geometry).

use super::dataset::Dataset;
use super::recipe::TrainConfig;
use crate::features::cph::{self, CphParams};
use crate::features::FeatureSet;
use crate::geometry::vec3;
use rand::SeedableRng;

/// Feature rows of every sample.
pub fn svm_features(ds: &Dataset, set: &FeatureSet) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .map(|s| set.compute(&s.points, &s.colors))
        .collect()
}

/// A session-like colour change: per cloud a brightness gain in [1 - s, 1 + s], a saturation
/// gain in [1 - s, 1 + s] (each pixel's distance from its own grey level scaled) and per-channel
/// gains in [1 - s/4, 1 + s/4]; deterministic in `seed`.
pub fn perturb_colours(colors: &[[u8; 3]], seed: u64, s: f32) -> Vec<[u8; 3]> {
    use rand::Rng;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut u = |w: f32| 1.0 + w * (2.0 * rng.gen::<f32>() - 1.0);
    let gain = u(s);
    let sat = u(s);
    let ch = [u(s / 4.0), u(s / 4.0), u(s / 4.0)];
    colors
        .iter()
        .map(|c| {
            let f = [c[0] as f32, c[1] as f32, c[2] as f32];
            let grey = (f[0] + f[1] + f[2]) / 3.0;
            let mut o = [0u8; 3];
            for k in 0..3 {
                let v = (grey + (f[k] - grey) * sat) * gain * ch[k];
                o[k] = v.round().clamp(0.0, 255.0) as u8;
            }
            o
        })
        .collect()
}

/// A segmentation-like change of a cloud: a cut of up to `g / 2` of the points from one side
/// (along a random direction), then a random subset losing up to `g` of the rest; at least 8
/// points are kept. Deterministic in `seed`.
pub fn perturb_geometry(
    points: &[[f32; 3]],
    colors: &[[u8; 3]],
    seed: u64,
    g: f32,
) -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
    use rand::Rng;
    let n = points.len();
    if g <= 0.0 || n <= 8 {
        return (points.to_vec(), colors.to_vec());
    }
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0005_EED0_F6E0);
    // Random direction.
    let d = loop {
        let v = [
            2.0 * rng.gen::<f32>() - 1.0,
            2.0 * rng.gen::<f32>() - 1.0,
            2.0 * rng.gen::<f32>() - 1.0,
        ];
        let l = vec3::norm(v);
        if l > 0.1 && l <= 1.0 {
            break [v[0] / l, v[1] / l, v[2] / l];
        }
    };
    let cut = rng.gen::<f32>() * g * 0.5;
    let keep_frac = 1.0 - rng.gen::<f32>() * g;
    let mut proj: Vec<(f32, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (vec3::dot(*p, d), i))
        .collect();
    proj.sort_by(|a, b| a.0.total_cmp(&b.0));
    let start = ((n as f32 * cut) as usize).min(n - 8);
    let mut pts = Vec::with_capacity(n);
    let mut cols = Vec::with_capacity(n);
    for &(_, i) in &proj[start..] {
        if rng.gen::<f32>() < keep_frac {
            pts.push(points[i]);
            cols.push(colors.get(i).copied().unwrap_or([0, 0, 0]));
        }
    }
    if pts.len() < 8 {
        pts = proj[start..start + 8]
            .iter()
            .map(|&(_, i)| points[i])
            .collect();
        cols = proj[start..start + 8]
            .iter()
            .map(|&(_, i)| colors.get(i).copied().unwrap_or([0, 0, 0]))
            .collect();
    }
    (pts, cols)
}

/// Feature rows of every sample with perturbed colours (strength `s`) and geometry (`g`);
/// `variant` selects the perturbation.
pub fn svm_features_perturbed(
    ds: &Dataset,
    set: &FeatureSet,
    s: f32,
    g: f32,
    seed: u64,
    variant: u64,
) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .enumerate()
        .map(|(i, smp)| {
            let seed = seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(variant.wrapping_mul(1_000_003))
                .wrapping_add(i as u64);
            let (p, c) = perturb_geometry(&smp.points, &smp.colors, seed, g);
            set.compute(&p, &perturb_colours(&c, seed, s))
        })
        .collect()
}

/// CPH descriptors (canonical) of every sample.
pub fn cph_descriptors(ds: &Dataset, p: CphParams) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .map(|s| cph::compute(&s.points, s.up, p).values)
        .collect()
}

/// Training variants (clean + `augment` colour-perturbed copies) and held-out rows.
pub fn svm_rows(ds: &Dataset, cfg: &TrainConfig) -> (Vec<Vec<Vec<f32>>>, Vec<Vec<f32>>) {
    let clean = svm_features(ds, &cfg.features);
    let mut variants = vec![clean.clone()];
    for v in 0..cfg.augment {
        variants.push(svm_features_perturbed(
            ds,
            &cfg.features,
            cfg.augment_colour,
            cfg.augment_geometry,
            cfg.seed,
            v as u64 + 1,
        ));
    }
    let test = if cfg.colour_shift > 0.0 || cfg.geometry_shift > 0.0 {
        svm_features_perturbed(
            ds,
            &cfg.features,
            cfg.colour_shift,
            cfg.geometry_shift,
            cfg.seed,
            1_000,
        )
    } else {
        clean
    };
    (variants, test)
}

/// The rows a final model trains on: every training variant of [`svm_rows`] (clean first, then
/// the augmented copies), stacked, with each row's label.
pub fn stacked_training_rows(ds: &Dataset, cfg: &TrainConfig) -> (Vec<Vec<f32>>, Vec<usize>) {
    let (variants, _) = svm_rows(ds, cfg);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for v in variants {
        x.extend(v);
        y.extend(ds.samples.iter().map(|s| s.label));
    }
    (x, y)
}
