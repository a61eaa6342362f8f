//! Property tests for the voxel grid and the clustering: on random clouds and parameters every
//! output point lies inside the crop box, clusters are disjoint, sizes stay within bounds, and
//! the grid clustering gives exactly the k-d tree's clusters.

use proptest::prelude::*;
use std::collections::HashSet;
use xtiond::config::{ClusterMethod, PlaneMode, SegmentConfig, SegmentMethod};
use xtiond::pipeline::cluster::Clustering;
use xtiond::pipeline::voxel::{Source, VoxelGrid, NO_VOXEL};
use xtiond::pipeline::Segmenter;
use xtiond::PointCloud;

/// Blobs of points around random centres plus uniform noise, some invalid.
fn cloud() -> impl Strategy<Value = Vec<[f32; 3]>> {
    let blob = (
        -0.5f32..0.5,
        -0.5f32..0.5,
        0.1f32..1.6,
        0.005f32..0.08,
        1usize..300,
        any::<u64>(),
    );
    (prop::collection::vec(blob, 0..6), 0usize..200, any::<u64>()).prop_map(
        |(blobs, noise, seed)| {
            let mut s = seed | 1;
            let mut rnd = move || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f32 / (1u64 << 53) as f32
            };
            let mut pts = vec![];
            for (x, y, z, r, n, _) in blobs {
                for _ in 0..n {
                    pts.push([
                        x + (rnd() - 0.5) * 2.0 * r,
                        y + (rnd() - 0.5) * 2.0 * r,
                        z + (rnd() - 0.5) * 2.0 * r,
                    ]);
                }
            }
            for _ in 0..noise {
                pts.push([rnd() - 0.5, rnd() - 0.5, rnd() * 1.6]);
            }
            for i in (0..pts.len()).step_by(17) {
                pts[i][2] = f32::NAN;
            }
            pts
        },
    )
}

fn config() -> impl Strategy<Value = SegmentConfig> {
    (
        0.002f32..0.03,
        (-0.5f32..0.0, -0.5f32..0.0, 0.0f32..0.8),
        (0.05f32..0.6, 0.05f32..0.6, 0.3f32..1.5),
        0.003f32..0.06,
        1u32..40,
        0u32..400,
        prop_oneof![Just(PlaneMode::Multi), Just(PlaneMode::Single)],
        1u32..30,
    )
        .prop_map(
            |(leaf, lo, size, tol, min, extra, mode, it)| SegmentConfig {
                voxel_leaf: leaf,
                crop_min: [lo.0, lo.1, lo.2],
                crop_max: [lo.0 + size.0, lo.1 + size.1, lo.2 + size.2],
                cluster_tolerance: tol,
                cluster_min_points: min,
                cluster_max_points: min + extra,
                plane_mode: mode,
                plane_iterations: it,
                method: SegmentMethod::Euclidean,
                ..SegmentConfig::default()
            },
        )
}

fn key(p: &[f32; 3]) -> [u32; 3] {
    [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn segmentation_invariants(pts in cloud(), cfg in config()) {
        let n = pts.len() as u32;
        let cloud = PointCloud { points: pts, width: n, height: 1, ..Default::default() };
        let mut seg = Segmenter::new(&cfg).unwrap();
        let r = seg.segment_cloud(&cloud).unwrap();
        let labels = seg.point_labels();
        prop_assert_eq!(labels.len(), cloud.points.len());
        let mut seen = HashSet::new();
        let mut pixels = 0u32;
        for (k, c) in r.clusters.iter().enumerate() {
            prop_assert_eq!(c.id as usize, k + 1);
            let m = c.points.len() as u32;
            prop_assert!(m >= cfg.cluster_min_points && m <= cfg.cluster_max_points);
            prop_assert_eq!(c.colors.len(), c.points.len());
            for p in &c.points {
                for a in 0..3 {
                    prop_assert!(p[a] >= cfg.crop_min[a] && p[a] <= cfg.crop_max[a], "{:?} outside crop", p);
                    prop_assert!(p[a] >= c.min[a] && p[a] <= c.max[a]);
                }
                prop_assert!(seen.insert(key(p)), "point {:?} in two clusters", p);
            }
            pixels += c.pixels;
        }
        // every labelled input point is valid and the counts agree
        prop_assert_eq!(labels.iter().filter(|&&l| l > 0).count() as u32, pixels);
        for (i, &l) in labels.iter().enumerate() {
            if l > 0 {
                prop_assert!(PointCloud::is_valid(&cloud.points[i]));
                prop_assert!(l as usize <= r.clusters.len());
            }
        }
        // the k-d tree reference gives the same clusters
        let kd = SegmentConfig { cluster_method: ClusterMethod::KdTree, ..cfg.clone() };
        let mut seg2 = Segmenter::new(&kd).unwrap();
        let r2 = seg2.segment_cloud(&cloud).unwrap();
        prop_assert_eq!(r.clusters.len(), r2.clusters.len());
        let set = |c: &xtiond::pipeline::Cluster| {
            let mut v: Vec<[u32; 3]> = c.points.iter().map(key).collect();
            v.sort();
            v
        };
        let mut a: Vec<_> = r.clusters.iter().map(set).collect();
        let mut b: Vec<_> = r2.clusters.iter().map(set).collect();
        a.sort();
        b.sort();
        prop_assert_eq!(a, b);
    }

    #[test]
    fn voxel_centroids_stay_in_their_cell(pts in cloud(), leaf in 0.002f32..0.05) {
        let pts: Vec<[f32; 3]> = pts.into_iter().filter(PointCloud::is_valid).collect();
        let rgb = vec![[7u8, 8, 9]; pts.len()];
        let (lo, hi) = ([-0.3f32, -0.3, 0.2], [0.3f32, 0.3, 1.2]);
        let mut g = VoxelGrid::default();
        g.run(&pts, &rgb, leaf, lo, hi).unwrap();
        prop_assert_eq!(g.point_voxel.len(), pts.len());
        let inv = 1.0 / leaf;
        let mut members = vec![0u32; g.len()];
        for (i, &v) in g.point_voxel.iter().enumerate() {
            let p = pts[i];
            let cell: Vec<f32> = (0..3).map(|a| (p[a] * inv).floor()).collect();
            let touches = (0..3).all(|a| cell[a] >= (lo[a] * inv).floor() && cell[a] <= (hi[a] * inv).floor());
            if v == NO_VOXEL {
                prop_assert!(!touches, "point {:?} dropped although its cell meets the box", p);
                continue;
            }
            prop_assert!(touches);
            members[v as usize] += 1;
            let c = g.centroids[v as usize];
            for a in 0..3 {
                let (c0, c1) = (cell[a] * leaf, (cell[a] + 1.0) * leaf);
                prop_assert!(c[a] >= c0 - 1e-5 && c[a] <= c1 + 1e-5, "centroid {:?} outside the cell of {:?}", c, p);
            }
        }
        prop_assert_eq!(&members, &g.counts);
        prop_assert!(g.counts.iter().all(|&c| c > 0));
        prop_assert!(g.colors.iter().all(|&c| c == [7, 8, 9]));
    }

    #[test]
    fn the_fused_voxel_pass_forms_the_sorted_grids_voxels(pts in cloud(), leaf in 0.005f32..0.05) {
        // invalid points stay in the input (the fused pass reads clouds as they are)
        let valid: Vec<usize> = (0..pts.len()).filter(|&i| PointCloud::is_valid(&pts[i])).collect();
        let vpts: Vec<[f32; 3]> = valid.iter().map(|&i| pts[i]).collect();
        let rgb: Vec<[u8; 3]> = (0..pts.len()).map(|i| [(i % 251) as u8, (i % 7) as u8, 3]).collect();
        let vrgb: Vec<[u8; 3]> = valid.iter().map(|&i| rgb[i]).collect();
        let (lo, hi) = ([-0.4f32, -0.6, 0.2], [0.4f32, 0.35, 1.4]);
        let mut a = VoxelGrid::default();
        a.run(&vpts, &vrgb, leaf, lo, hi).unwrap();
        let mut b = VoxelGrid::default();
        let src = Source::Cloud { points: &pts, colors: &rgb };
        let n_valid = b.run_fused(src, leaf, lo, hi).unwrap().expect("a grid this size is fused");
        prop_assert_eq!(n_valid as usize, valid.len());
        prop_assert_eq!(a.len(), b.len());
        let bv = b.input_voxels(pts.len());
        let mut map = vec![u32::MAX; b.len()];
        let mut in_valid = vec![false; pts.len()];
        for (j, &i) in valid.iter().enumerate() {
            in_valid[i] = true;
            let (va, vb) = (a.point_voxel[j], bv[i]);
            prop_assert_eq!(va == NO_VOXEL, vb == NO_VOXEL);
            if va == NO_VOXEL {
                continue;
            }
            let m = &mut map[vb as usize];
            if *m == u32::MAX {
                *m = va;
            }
            prop_assert_eq!(*m, va);
            prop_assert_eq!(a.counts[va as usize], b.counts[vb as usize]);
            prop_assert_eq!(a.colors[va as usize], b.colors[vb as usize]);
            for k in 0..3 {
                let d = a.centroids[va as usize][k] - b.centroids[vb as usize][k];
                prop_assert!(d.abs() < 1e-5);
            }
        }
        for (i, &v) in bv.iter().enumerate() {
            prop_assert!(in_valid[i] || v == NO_VOXEL);
        }
    }

    #[test]
    fn clusters_partition_and_respect_sizes(pts in cloud(), tol in 0.001f32..0.1, min in 1u32..20, extra in 0u32..100) {
        let pts: Vec<[f32; 3]> = pts.into_iter().filter(PointCloud::is_valid).collect();
        let mut g = Clustering::default();
        let mut k = Clustering::default();
        g.run(&pts, tol, min, min + extra, ClusterMethod::Grid);
        k.run(&pts, tol, min, min + extra, ClusterMethod::KdTree);
        prop_assert_eq!(&g.sizes, &k.sizes);
        prop_assert_eq!(g.label.len(), pts.len());
        for (id, &s) in g.sizes.iter().enumerate() {
            prop_assert!(s >= min && s <= min + extra);
            prop_assert_eq!(g.label.iter().filter(|&&l| l == id as u32 + 1).count() as u32, s);
        }
        // points in different clusters are farther apart than the tolerance
        for i in 0..pts.len().min(300) {
            for j in i + 1..pts.len().min(300) {
                if g.label[i] > 0 && g.label[j] > 0 && g.label[i] != g.label[j] {
                    let e = [pts[i][0] - pts[j][0], pts[i][1] - pts[j][1], pts[i][2] - pts[j][2]];
                    prop_assert!(e[0] * e[0] + e[1] * e[1] + e[2] * e[2] > tol * tol);
                }
            }
        }
        // same partition as the k-d tree (labels may be permuted only among equal sizes)
        for i in 0..pts.len() {
            for j in (i + 1..pts.len()).step_by(7) {
                prop_assert_eq!(g.label[i] == g.label[j], k.label[i] == k.label[j]);
            }
        }
    }
}
