//! Feature values on hand-made clouds with known answers.

use xtiond::features::circles::paper as circle;
use xtiond::features::cph::{self, CphParams};
use xtiond::features::{FeatureSet, Prepared};

/// Rotation matrix from Euler angles (rad), applied as R·p + t.
fn rigid(points: &[[f32; 3]], ax: f32, ay: f32, az: f32, t: [f32; 3]) -> Vec<[f32; 3]> {
    let (sx, cx) = ax.sin_cos();
    let (sy, cy) = ay.sin_cos();
    let (sz, cz) = az.sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    let mul = |m: &[[f32; 3]; 3], p: [f32; 3]| {
        [
            m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2],
            m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2],
            m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2],
        ]
    };
    points
        .iter()
        .map(|&p| {
            let q = mul(&rz, mul(&ry, mul(&rx, p)));
            [q[0] + t[0], q[1] + t[1], q[2] + t[2]]
        })
        .collect()
}

/// Surface of a cylinder of radius r and length l along x: `rings` rings of `per` points.
fn cylinder(r: f32, l: f32, rings: usize, per: usize) -> Vec<[f32; 3]> {
    let mut v = Vec::new();
    for i in 0..rings {
        let x = l * i as f32 / (rings - 1) as f32;
        for j in 0..per {
            let a = std::f32::consts::TAU * (j as f32 + 0.5) / per as f32;
            v.push([x, r * a.cos(), r * a.sin()]);
        }
    }
    v
}

/// A solid grid box with `n` points per axis spanning the extents.
fn grid_box(e: [f32; 3], n: [usize; 3]) -> Vec<[f32; 3]> {
    let mut v = Vec::new();
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let f = |e: f32, i: usize, n: usize| {
                    if n > 1 {
                        e * i as f32 / (n - 1) as f32
                    } else {
                        0.0
                    }
                };
                v.push([f(e[0], i, n[0]), f(e[1], j, n[1]), f(e[2], k, n[2])]);
            }
        }
    }
    v
}

fn grey(n: usize) -> Vec<[u8; 3]> {
    vec![[128, 128, 128]; n]
}

#[test]
fn box_extents_are_length_width_height_in_any_pose() {
    let b = grid_box([0.10, 0.05, 0.02], [21, 11, 5]);
    let c = grey(b.len());
    let set = FeatureSet::parse("A,C").unwrap();
    for (ax, ay, az) in [(0.0, 0.0, 0.0), (0.3, -1.1, 2.0), (1.5, 0.2, -0.7)] {
        let moved = rigid(&b, ax, ay, az, [0.7, -0.1, 0.9]);
        let f = set.compute(&moved, &c);
        assert!((f[0] - 0.10).abs() < 1e-4, "length {}", f[0]);
        assert!((f[1] - 0.05).abs() < 1e-4, "width {}", f[1]);
        assert!((f[2] - 0.02).abs() < 1e-4, "height {}", f[2]);
        assert_eq!(f[3], b.len() as f32);
    }
}

#[test]
fn cylinder_radius_density_and_error_ratio() {
    let r = 0.015;
    let cyl = cylinder(r, 0.12, 25, 360);
    let moved = rigid(&cyl, 0.4, 0.9, -0.3, [0.6, 0.2, 0.07]);
    let c = grey(moved.len());
    let p = Prepared::new(&moved, &c);
    let fits = circle::fits(&p);
    // Whole cloud: the full ring, radius exactly r, every angular bin equally filled.
    assert!(
        (fits[0].radius - r).abs() < 1e-4,
        "radius {}",
        fits[0].radius
    );
    assert!((fits[0].radial_density - 1.0).abs() < 1e-3);
    // Every slice is the same ring.
    for s in &fits[1..] {
        assert!((s.radius - r).abs() < 1e-4, "slice radius {}", s.radius);
        assert!(s.radial_density > 0.8, "slice density {}", s.radial_density);
    }
    // Error ratio of a ring of thickness 2δ (two concentric rings).
    let mut thick = cylinder(r - 0.002, 0.12, 25, 36);
    thick.extend(cylinder(r + 0.002, 0.12, 25, 36));
    let gc = grey(thick.len());
    let p = Prepared::new(&thick, &gc);
    let f = circle::fits(&p)[0];
    // rms radius = sqrt(r² + δ²) = r + ε, so outside error δ - ε over inside error δ + ε.
    let d = 0.002f32;
    let eps = (r * r + d * d).sqrt() - r;
    let want = (d - eps) / (d + eps);
    assert!(
        (f.error_ratio - want).abs() < 2e-3,
        "ratio {} want {want}",
        f.error_ratio
    );
}

#[test]
fn half_ring_has_half_radial_density() {
    // Only half the circumference seen: 18 of 36 bins filled equally -> mean/max = 0.5.
    let mut v = Vec::new();
    for i in 0..30 {
        for j in 0..180 {
            let a = std::f32::consts::PI * (j as f32 + 0.5) / 180.0;
            v.push([i as f32 * 0.01, 0.02 * a.cos(), 0.02 * a.sin()]);
        }
    }
    let f = circle::fit(v.iter().map(|p| [p[1], p[2]]));
    // Centre = mean is off the true centre, so the density is not exactly 0.5, but near it.
    assert!(
        f.radial_density > 0.3 && f.radial_density < 0.7,
        "{}",
        f.radial_density
    );
}

#[test]
fn centre_of_mass_offset_known_value() {
    // 30 points at x = 0 and 10 at x = 0.1 on a line with a tiny spread: centroid 0.025, box
    // centre 0.05 -> offset 0.025.
    let mut v = Vec::new();
    for i in 0..30 {
        v.push([0.0, 0.001 * (i % 3) as f32, 0.0005 * (i % 2) as f32]);
    }
    for i in 0..10 {
        v.push([0.1, 0.001 * (i % 3) as f32, 0.0005 * (i % 2) as f32]);
    }
    let set = FeatureSet::parse("D").unwrap();
    let f = set.compute(&v, &grey(v.len()));
    assert!((f[0] - 0.025).abs() < 1e-4, "offset {}", f[0]);
}

#[test]
fn paper_vector_is_34_and_pose_invariant() {
    let mut cloud = cylinder(0.02, 0.08, 17, 24);
    cloud.extend(grid_box([0.03, 0.03, 0.01], [7, 7, 3]));
    let colors: Vec<[u8; 3]> = (0..cloud.len())
        .map(|i| [(i * 7 % 256) as u8, (i * 3 % 256) as u8, 90])
        .collect();
    let set = FeatureSet::parse("A,B,C,D,E,F,G,H,I,J,K,L,M").unwrap();
    let f0 = set.compute(&cloud, &colors);
    assert_eq!(FeatureSet::paper_full().len(), 34);
    assert_eq!(f0.len(), set.len());
    assert_eq!(set.names().len(), set.len());
    let moved = rigid(&cloud, -0.8, 0.5, 2.4, [0.5, -0.3, 0.8]);
    let f1 = set.compute(&moved, &colors);
    for (i, (a, b)) in f0.iter().zip(&f1).enumerate() {
        assert!(
            (a - b).abs() <= 2e-3 * a.abs().max(1.0),
            "feature {} ({}) changed under a rigid motion: {a} vs {b}",
            i,
            set.names()[i]
        );
    }
}

#[test]
fn paper_colour_is_packed_median_and_mean() {
    let pts = grid_box([0.01, 0.01, 0.01], [3, 1, 1]);
    let colors = vec![[255, 0, 0], [0, 0, 255], [0, 255, 0]];
    let f = FeatureSet::parse("B").unwrap().compute(&pts, &colors);
    let packed = |c: u32| c as f32 / 16_777_216.0;
    // median of {0xFF0000, 0x0000FF, 0x00FF00} is 0x00FF00; the mean is dominated by red.
    assert_eq!(f[0], packed(0x00FF00));
    let mean = (0xFF0000u32 + 0xFF + 0xFF00) as f32 / 3.0 / 16_777_216.0;
    assert!((f[1] - mean).abs() < 1e-6);
}

#[test]
fn robust_colour_hue_separates_red_and_blue() {
    let pts = grid_box([0.01, 0.01, 0.01], [4, 1, 1]);
    let e = FeatureSet::parse("E").unwrap();
    let red = e.compute(&pts, &[[200, 20, 20]; 4]);
    let dark_red = e.compute(&pts, &[[120, 10, 10]; 4]);
    let blue = e.compute(&pts, &[[20, 40, 200]; 4]);
    // [med r, med g, med b, mean s, mean v, hue cos·s, hue sin·s]
    assert!((red[0] - 200.0 / 255.0).abs() < 1e-6);
    assert!(
        red[5] > 0.8 && red[6].abs() < 1e-3,
        "red hue vector {:?}",
        &red[5..]
    );
    assert!(
        blue[5] < -0.3 && blue[6] < -0.5,
        "blue hue vector {:?}",
        &blue[5..]
    );
    // A darker red keeps its hue direction.
    assert!(dark_red[5] > 0.8 && dark_red[6].abs() < 1e-3);
    assert!(dark_red[4] < red[4]);
}

#[test]
fn cph_scaling_extents_and_yaw() {
    let p = CphParams::default();
    // A 10 x 4 x 3 cm box lying on a table (z up), long side along frame x.
    let b = grid_box([0.10, 0.04, 0.03], [21, 9, 7]);
    let d = cph::compute(&b, [0.0, 0.0, 1.0], p);
    assert_eq!(d.values.len(), 363);
    let hist = &d.values[..360];
    let max = hist.iter().cloned().fold(0.0f32, f32::max);
    assert!((max - 100.0 * 0.10).abs() < 1e-3, "tallest bin {max}");
    assert!((d.values[360] - 10.0).abs() < 1e-3);
    assert!((d.values[361] - 4.0).abs() < 1e-3);
    assert!((d.values[362] - 3.0).abs() < 1e-3);
    // Canonical axis along ±x.
    assert!(d.yaw.sin().abs() < 1e-3, "yaw {}", d.yaw);
    // Rotated by 30° about the vertical (and moved): the yaw changes by 30° modulo a half turn,
    // the extents stay.
    let rot = rigid(&b, 0.0, 0.0, 30f32.to_radians(), [0.6, 0.1, 0.05]);
    let d2 = cph::compute(&rot, [0.0, 0.0, 1.0], p);
    let dy = (d2.yaw - d.yaw).rem_euclid(std::f32::consts::PI);
    assert!((dy - 30f32.to_radians()).abs() < 1e-2, "yaw change {dy}");
    for k in 360..363 {
        assert!((d2.values[k] - d.values[k]).abs() < 0.05);
    }
    // The half-turn view is the histogram shifted by half the bins.
    let h = cph::rotated_half_turn(&d.values, p);
    assert_eq!(h[36], d.values[0]);
    assert_eq!(h[72 + 40], d.values[72 + 4]);
}

#[test]
fn cph_vertical_axis_from_up() {
    // The same box in a frame where "up" is -y: extents must match the z-up result.
    let b = grid_box([0.10, 0.04, 0.03], [21, 9, 7]);
    let turned: Vec<[f32; 3]> = b.iter().map(|p| [p[0], -p[2], p[1]]).collect();
    let a = cph::compute(&b, [0.0, 0.0, 1.0], CphParams::default());
    let c = cph::compute(&turned, [0.0, -1.0, 0.0], CphParams::default());
    for k in 360..363 {
        assert!((a.values[k] - c.values[k]).abs() < 1e-3, "{k}");
    }
}

#[test]
fn degenerate_clouds_give_finite_values() {
    let set = FeatureSet::parse("A,B,C,D,E,F,G,H,I,J,K,L,M").unwrap();
    for cloud in [vec![], vec![[0.5, 0.5, 0.5]], vec![[0.1, 0.0, 0.0]; 10]] {
        let c = grey(cloud.len());
        let f = set.compute(&cloud, &c);
        assert_eq!(f.len(), set.len());
        assert!(f.iter().all(|v| v.is_finite()), "{f:?}");
        let d = cph::compute(&cloud, [0.0, 0.0, 1.0], CphParams::default());
        assert!(d.values.iter().all(|v| v.is_finite()));
    }
    assert!(FeatureSet::parse("A,X").is_err());
    assert!(FeatureSet::parse("").is_err());
    assert!(CphParams {
        slices: 0,
        bins: 72
    }
    .validate()
    .is_err());
}

#[test]
fn chromaticity_survives_a_brightness_change_and_tells_black_from_grey() {
    let g = FeatureSet::parse("G").unwrap();
    let pts = grid_box([0.03, 0.02, 0.01], [7, 5, 3]);
    let red: Vec<[u8; 3]> = (0..pts.len())
        .map(|i| [180 + (i % 20) as u8, 40, 30])
        .collect();
    let dim: Vec<[u8; 3]> = red.iter().map(|c| [c[0] / 2, c[1] / 2, c[2] / 2]).collect();
    let a = g.compute(&pts, &red);
    let b = g.compute(&pts, &dim);
    assert_eq!(a.len(), 5);
    // r-chromaticity of (190, 40, 30): 200 / 290 = 0.69; halving the light moves it < 0.08.
    assert!((a[0] - 200.0 / 290.0).abs() < 0.02, "{a:?}");
    assert!(
        (a[0] - b[0]).abs() < 0.08 && (a[1] - b[1]).abs() < 0.03,
        "{a:?} {b:?}"
    );
    assert!(a[0] > 0.6 && a[1] < 0.2, "red is red: {a:?}");
    // Halving the light shifts the log intensity by about ln 2 (damped by the 0.05 offset).
    assert!((a[4] - b[4]) > 0.5 && (a[4] - b[4]) < 0.7, "{a:?} {b:?}");
    let black = g.compute(&pts, &vec![[25, 25, 28]; pts.len()]);
    let grey_ = g.compute(&pts, &grey(pts.len()));
    assert!(grey_[4] - black[4] > 1.0, "grey {grey_:?} black {black:?}");
    assert!(
        (black[0] - 1.0 / 3.0).abs() < 0.02,
        "dark pixels are near-neutral: {black:?}"
    );
}

#[test]
fn radial_histogram_tells_a_tube_from_a_rod_and_robust_extents() {
    let h = FeatureSet::parse("H").unwrap();
    // A hollow tube: every point at the largest distance from the axis -> last radial bin.
    let tube = cylinder(0.02, 0.10, 21, 36);
    let t = h.compute(&tube, &grey(tube.len()));
    assert_eq!(t.len(), 19);
    assert!((t[0] - 0.02).abs() < 1e-3, "circle radius {}", t[0]);
    let outer: f32 = (0..3).map(|a| t[4 + a * 4 + 3]).sum();
    assert!(outer > 0.99, "tube points in the outer ring: {outer}");
    let total: f32 = t[4..16].iter().sum();
    assert!((total - 1.0).abs() < 1e-4, "histogram sums to {total}");
    // A solid square rod: points at every distance from the axis.
    let rod = grid_box([0.10, 0.02, 0.02], [41, 9, 9]);
    let r = h.compute(&rod, &grey(rod.len()));
    let outer_rod: f32 = (0..3).map(|a| r[4 + a * 4 + 3]).sum();
    assert!(outer_rod < 0.5, "rod: {outer_rod}");
    // Robust 5-95 % extents of a uniform box: 90 % of each extent (grid rounding aside).
    let b = grid_box([0.10, 0.05, 0.02], [41, 21, 21]);
    let moved = rigid(&b, 0.3, -1.1, 0.7, [0.6, 0.1, 0.07]);
    let v = h.compute(&moved, &grey(b.len()));
    for (k, e) in [0.10f32, 0.05, 0.02].iter().enumerate() {
        let got = v[16 + k];
        assert!(
            (got - 0.9 * e).abs() < 0.06 * e,
            "robust extent {k}: {got} vs {}",
            0.9 * e
        );
    }
}

#[test]
fn colour_statistics_of_a_two_colour_cloud() {
    let i = FeatureSet::parse("I").unwrap();
    // Half pure red (S = 1, V = 1), half mid grey (S = 0, V = 128/255).
    let pts = grid_box([0.04, 0.02, 0.01], [5, 4, 2]);
    let n = pts.len();
    let cols: Vec<[u8; 3]> = (0..n)
        .map(|k| {
            if k % 2 == 0 {
                [255, 0, 0]
            } else {
                [128, 128, 128]
            }
        })
        .collect();
    let f = i.compute(&pts, &cols);
    assert_eq!(f.len(), 13);
    assert!(
        (f[0] - (255.0 + 128.0) / 2.0 / 255.0).abs() < 1e-4,
        "mean R {}",
        f[0]
    );
    assert!((f[1] - 64.0 / 255.0).abs() < 1e-4, "mean G {}", f[1]);
    assert!((f[3] - 0.5).abs() < 1e-4, "std S {}", f[3]);
    assert!(
        (f[4] - (1.0 - 128.0 / 255.0) / 2.0).abs() < 1e-4,
        "std V {}",
        f[4]
    );
    // V histogram: half in bin 4 (128/255 = 0.502), half in the last bin.
    assert!(
        (f[5 + 4] - 0.5).abs() < 1e-6 && (f[5 + 7] - 0.5).abs() < 1e-6,
        "{f:?}"
    );
    assert!((f[5..].iter().sum::<f32>() - 1.0).abs() < 1e-5);
}

#[test]
fn slice_profile_and_occupancy_grid_of_an_l_shape() {
    let j = FeatureSet::parse("J").unwrap();
    // An L in the x-y plane: a 0.12 × 0.02 bar along x plus a 0.02 × 0.06 foot at its x end.
    let mut pts = Vec::new();
    for a in 0..=48 {
        for b in 0..=8 {
            pts.push([a as f32 * 0.0025, b as f32 * 0.0025, 0.0]);
        }
    }
    for a in 40..=48 {
        for b in 9..=24 {
            pts.push([a as f32 * 0.0025, b as f32 * 0.0025, 0.0]);
        }
    }
    let f = j.compute(&pts, &grey(pts.len()));
    assert_eq!(f.len(), 42);
    // Extents along the second axis: the foot's slice is 3x wider than the bar's slices.
    let widths: Vec<f32> = (0..8).map(|s| f[2 * s]).collect();
    let (lo, hi) = widths
        .iter()
        .fold((f32::INFINITY, 0.0f32), |(l, h), &w| (l.min(w), h.max(w)));
    assert!(hi > 2.5 * lo && lo > 0.015, "slice widths {widths:?}");
    // Flat: no third-axis extent, mean |z| ≈ 0.
    assert!((0..8).all(|s| f[2 * s + 1] < 1e-3) && f[41] < 1e-3, "{f:?}");
    // The occupancy grid sums to 1 and is uneven (the foot fills one end).
    let g = &f[16..40];
    assert!((g.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    let gmax = g.iter().cloned().fold(0.0f32, f32::max);
    assert!(gmax > 2.0 / 24.0, "grid {g:?}");
    assert!(
        g.iter().filter(|&&v| v == 0.0).count() >= 6,
        "empty cells {g:?}"
    );
    // Density: points per m² of the principal box.
    assert!(f[40] > 1000.0, "density {}", f[40]);
}
