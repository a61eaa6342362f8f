//! The real organized frames import: all 12 mOSD frames (with their labels) and the PCL
//! tutorial scene (stored y-up/z-negative, mirrored on import).
use crate::common;
use xtiond::formats::datasets::dataset;
use xtiond::formats::import::{self, ImportOptions};
use xtiond::formats::pcd;
use xtiond::formats::recording::RecordingReader;
use xtiond::PointCloud;
use xtiond_client::frame::RawFrame;

fn near(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn all_mosd_frames_import_with_fitted_intrinsics_and_labels() {
    let Some(dir) = dataset("mosd") else { return };
    let inputs = common::pcd_files(&dir);
    assert_eq!(inputs.len(), 12);
    let out = tempfile::tempdir().unwrap();
    let rec = out.path().join("mosd.xrec");
    let opts = ImportOptions {
        unix_time_s: 0,
        ..Default::default()
    };
    let rep = import::import(&inputs, &rec, &opts).unwrap();
    assert_eq!(rep.frames.len(), 12);
    let k = rep.header.intrinsics;
    assert!(near(k.fx, 525.0, 1.0) && near(k.fy, 525.0, 1.0), "{k:?}");
    assert!(near(k.cx, 319.5, 1.0) && near(k.cy, 239.5, 1.0), "{k:?}");
    for f in &rep.frames {
        assert!(!f.mirrored);
        assert!(f.fit.rms_px < 0.5, "{:?}: rms {}", f.file, f.fit.rms_px);
        assert!(f.labels.is_some());
    }
    // Read the recording back and compare sampled pixels with the source clouds.
    let mut r = RecordingReader::open(&rec).unwrap();
    assert_eq!(r.header().depth_width, 640);
    assert!(r.header().has_color());
    let mut frame = RawFrame::boxed_zeroed();
    let labels = import::read_labels(&import::labels_path(&rec)).unwrap();
    assert_eq!(labels.frames.len(), 12);
    for (i, path) in inputs.iter().enumerate() {
        let info = r.read_frame_into(&mut frame).unwrap().unwrap();
        assert_eq!(info.index, i as u64);
        assert_eq!(info.timestamp_us, (i as f64 * 1e6 / 30.0).round() as u64);
        // Re-reading every source costs ~0.1 s each in debug: check 4 of them.
        if i % 3 != 0 {
            continue;
        }
        let c = pcd::read(path).unwrap();
        let src_labels = c.labels.as_ref().unwrap();
        let mut checked = 0;
        for px in (0..c.points.len()).step_by(997) {
            let p = &c.points[px];
            let want = if PointCloud::is_valid(p) {
                (p[2] * 1000.0).round() as u16
            } else {
                0
            };
            assert_eq!(frame.depth()[px], want, "{path:?} pixel {px}");
            assert_eq!(&frame.color()[3 * px..3 * px + 3], &c.colors[px]);
            assert_eq!(labels.frames[i].1[px] as u32, src_labels[px]);
            checked += (want > 0) as usize;
        }
        assert!(checked > 100, "only {checked} valid sampled pixels");
    }
    assert!(r.read_frame_into(&mut frame).unwrap().is_none());
}

#[test]
fn pcl_scene_imports_mirrored() {
    let Some(dir) = dataset("pcl-scenes") else {
        return;
    };
    let src = dir.join("milk_cartoon_all_small_clorox.pcd");
    let out = tempfile::tempdir().unwrap();
    let rec = out.path().join("pcl.xrec");
    let rep = import::import(std::slice::from_ref(&src), &rec, &ImportOptions::default()).unwrap();
    let f = &rep.frames[0];
    assert!(f.mirrored, "the tutorial scene is stored y-up/z-negative");
    assert!(rep.labels_file.is_none());
    let k = rep.header.intrinsics;
    assert!(near(k.fx, 525.0, 2.0) && near(k.fy, 525.0, 2.0), "{k:?}");
    assert!(near(k.cx, 319.5, 2.0) && near(k.cy, 239.5, 2.0), "{k:?}");
    let c = pcd::read(&src).unwrap();
    let mut frame = RawFrame::boxed_zeroed();
    RecordingReader::open(&rec)
        .unwrap()
        .read_frame_into(&mut frame)
        .unwrap()
        .unwrap();
    let mut valid = 0;
    for px in (0..c.points.len()).step_by(499) {
        let p = &c.points[px];
        let want = if PointCloud::is_valid(p) {
            (-p[2] * 1000.0).round() as u16
        } else {
            0
        };
        assert_eq!(frame.depth()[px], want, "pixel {px}");
        valid += (want > 0) as usize;
    }
    assert!(valid > 200);
    // Depth of a tabletop scene: mostly within 0.5-2 m.
    let d: Vec<u16> = frame.depth().iter().copied().filter(|&d| d > 0).collect();
    let mid = d.iter().filter(|&&d| (500..2000).contains(&d)).count();
    assert!(mid > d.len() * 8 / 10);
}
