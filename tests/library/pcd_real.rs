//! The real PCD files in ../shared parse: mOSD (binary_compressed, label x y z rgba), the PCL
//! tutorial scene and a sample of the atwork object clouds (ascii x y z rgb).
use crate::common;
use xtiond::formats::datasets::dataset;
use xtiond::formats::pcd;
use xtiond::PointCloud;

fn nan_count(c: &PointCloud) -> usize {
    c.points.iter().filter(|p| !PointCloud::is_valid(p)).count()
}

#[test]
fn mosd_frames_parse_with_labels_and_nans() {
    let Some(dir) = dataset("mosd") else { return };
    let files = common::pcd_files(&dir);
    assert_eq!(files.len(), 12, "the README promises 12 mOSD frames");
    // Parse a few fully (debug build: keep it quick), check all of them open with a header.
    for (k, f) in files.iter().enumerate() {
        let file = pcd::read_file(f).unwrap_or_else(|e| panic!("{e}"));
        let h = &file.header;
        assert_eq!(h.data, pcd::DataKind::BinaryCompressed);
        assert!(h.has_color() && h.has_label());
        let c = &file.cloud;
        assert_eq!((c.width, c.height), (640, 480));
        assert!(c.is_organized());
        assert_eq!(c.points.len(), 307_200);
        assert_eq!(c.colors.len(), 307_200);
        let nans = nan_count(c);
        // Kinect frames: some invalid pixels, most valid.
        assert!(nans > 100 && nans < 307_200 / 2, "{f:?}: {nans} NaN points");
        let labels = c.labels.as_ref().expect("labels");
        // Invalid points carry label 0; the table (1..9) and at least one object (>= 20).
        assert!(
            labels.iter().any(|&l| (1..10).contains(&l)),
            "{f:?}: no table label"
        );
        assert!(labels.iter().any(|&l| l >= 20), "{f:?}: no object label");
        let valid_z: Vec<f32> = c
            .points
            .iter()
            .filter(|p| PointCloud::is_valid(p))
            .map(|p| p[2])
            .collect();
        let median = {
            let mut z = valid_z.clone();
            z.sort_by(f32::total_cmp);
            z[z.len() / 2]
        };
        assert!(median > 0.3 && median < 3.0, "{f:?}: median z {median}");
        // Colour is not all black.
        assert!(c.colors.iter().any(|c| c.iter().any(|&v| v > 50)));
        if k == 0 {
            // The round trip through our own writer/compressor gives the same cloud.
            let bytes = pcd::to_bytes(c, pcd::DataKind::BinaryCompressed);
            let back = pcd::parse(&bytes).unwrap();
            assert_eq!(back.labels, c.labels);
            assert_eq!(back.colors, c.colors);
            for (a, b) in back.points.iter().zip(&c.points) {
                for i in 0..3 {
                    assert!(a[i].to_bits() == b[i].to_bits() || (a[i].is_nan() && b[i].is_nan()));
                }
            }
        }
    }
}

#[test]
fn pcl_scene_parses() {
    let Some(dir) = dataset("pcl-scenes") else {
        return;
    };
    let c = pcd::read(dir.join("milk_cartoon_all_small_clorox.pcd")).unwrap();
    assert_eq!((c.width, c.height), (640, 480));
    assert!(c.is_organized());
    assert!(c.labels.is_none());
    let nans = nan_count(&c);
    assert!(nans > 100 && nans < 307_200 / 2, "{nans} NaN points");
    let valid = c.points.iter().filter(|p| PointCloud::is_valid(p)).count();
    let neg = c
        .points
        .iter()
        .filter(|p| PointCloud::is_valid(p) && p[2] < 0.0)
        .count();
    // This frame is stored y-up / z-negative (import mirrors it).
    assert!(neg > valid / 2, "{neg} of {valid} valid points have z < 0");
}

#[test]
fn atwork_sample_parses() {
    let Some(dir) = dataset("atwork") else { return };
    let mut n_files = 0;
    let mut n_coloured = 0;
    for split in ["training", "dev"] {
        let mut classes: Vec<_> = std::fs::read_dir(dir.join(split))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_dir())
            .collect();
        classes.sort();
        assert_eq!(classes.len(), 15, "{split}: 15 classes");
        for class in classes {
            let files = common::pcd_files(&class);
            // Two files per class and split: a sample, but every class.
            for f in files.iter().step_by(files.len().max(2) / 2).take(2) {
                let file = pcd::read_file(f).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(file.header.data, pcd::DataKind::Ascii);
                let c = file.cloud;
                assert_eq!(c.height, 1);
                assert!(c.len() >= 20, "{f:?}: {} points", c.len());
                assert_eq!(nan_count(&c), 0, "{f:?}: segmented clouds have no NaN");
                // Packed float colour decodes to something other than black for most points.
                // (The black profiles really are mostly 0x000000.)
                let coloured = c.colors.iter().filter(|c| **c != [0, 0, 0]).count();
                if coloured > c.len() / 2 {
                    n_coloured += 1;
                }
                // Coordinates are metres within a metre or two.
                assert!(c.points.iter().all(|p| p.iter().all(|v| v.abs() < 3.0)));
                n_files += 1;
            }
        }
    }
    assert_eq!(n_files, 60);
    assert!(
        n_coloured >= 50,
        "only {n_coloured} of 60 clouds mostly non-black"
    );
}

#[test]
fn atwork_packed_float_matches_hand_decode() {
    let Some(dir) = dataset("atwork") else { return };
    let f = dir.join("dev/Axis/0.pcd");
    let text = std::fs::read_to_string(&f).unwrap();
    let first = text
        .lines()
        .skip_while(|l| !l.starts_with("DATA"))
        .nth(1)
        .unwrap();
    let packed: f32 = first.split_whitespace().nth(3).unwrap().parse().unwrap();
    let bits = packed.to_bits();
    let c = pcd::read(&f).unwrap();
    assert_eq!(
        c.colors[0],
        [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
    );
    assert_eq!(bits >> 24, 0, "packed rgb has no alpha byte");
}
