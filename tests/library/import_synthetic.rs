//! Import of hand-made organized clouds with known intrinsics, in every PCD DATA kind; the
//! y-up/z-negative convention; clear errors for unorganized or empty input.
use crate::common;
use std::path::PathBuf;
use xtiond::formats::import::{self, ImportError, ImportOptions};
use xtiond::formats::pcd::{self, DataKind};
use xtiond::formats::recording::RecordingReader;
use xtiond::PointCloud;
use xtiond_client::frame::RawFrame;

/// A 80x60 organized cloud of a tilted plane seen by a pinhole camera (fx=fy=100, cx=39.5,
/// cy=29.5) with a NaN border and colours by position; labels by quadrant.
fn scene(flip: bool) -> PointCloud {
    let (w, h) = (80u32, 60u32);
    let (fx, fy, cx, cy) = (100.0f32, 100.0f32, 39.5f32, 29.5f32);
    let mut c = common::labelled_cloud(w, h);
    for v in 0..h {
        for u in 0..w {
            let z = 0.8 + 0.004 * v as f32;
            let mut p = [(u as f32 - cx) / fx * z, (v as f32 - cy) / fy * z, z];
            if u < 3 || v < 2 {
                p = [f32::NAN; 3];
            }
            if flip {
                p[1] = -p[1];
                p[2] = -p[2];
            }
            c.points.push(p);
            c.colors.push([u as u8 * 3, v as u8 * 4, 200]);
            c.labels
                .as_mut()
                .unwrap()
                .push((u >= w / 2) as u32 + 2 * (v >= h / 2) as u32 + 1);
        }
    }
    c
}

#[test]
fn every_pcd_kind_imports_with_the_true_intrinsics() {
    let dir = tempfile::tempdir().unwrap();
    let mut inputs: Vec<PathBuf> = Vec::new();
    for (i, kind) in [
        DataKind::Ascii,
        DataKind::Binary,
        DataKind::BinaryCompressed,
    ]
    .into_iter()
    .enumerate()
    {
        let p = dir.path().join(format!("f{i}.pcd"));
        pcd::write(&p, &scene(false), kind).unwrap();
        inputs.push(p);
    }
    let rec = dir.path().join("r.xrec");
    let opts = ImportOptions {
        fps: 15.0,
        ..Default::default()
    };
    let rep = import::import(&inputs, &rec, &opts).unwrap();
    let k = rep.header.intrinsics;
    assert!(
        (k.fx - 100.0).abs() < 0.05 && (k.fy - 100.0).abs() < 0.05,
        "{k:?}"
    );
    assert!(
        (k.cx - 39.5).abs() < 0.05 && (k.cy - 29.5).abs() < 0.05,
        "{k:?}"
    );
    assert_eq!(rep.header.fps, 15.0);
    let mut r = RecordingReader::open(&rec).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let src = scene(false);
    for i in 0..3u64 {
        let info = r.read_frame_into(&mut f).unwrap().unwrap();
        assert_eq!(info.timestamp_us, (i as f64 * 1e6 / 15.0).round() as u64);
        assert_eq!((f.header.depth_width, f.header.depth_height), (80, 60));
        for (px, p) in src.points.iter().enumerate() {
            let want = if PointCloud::is_valid(p) {
                (p[2] * 1000.0).round() as u16
            } else {
                0
            };
            assert_eq!(f.depth()[px], want);
            assert_eq!(&f.color()[3 * px..3 * px + 3], &src.colors[px]);
        }
    }
    let lf = import::read_labels(rep.labels_file.as_ref().unwrap()).unwrap();
    assert_eq!((lf.width, lf.height, lf.frames.len()), (80, 60, 3));
    assert_eq!(lf.frames[2].1[0], 1);
    assert_eq!(lf.frames[2].1[80 * 60 - 1], 4);
}

#[test]
fn y_up_z_negative_is_mirrored() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("flip.pcd");
    pcd::write(&p, &scene(true), DataKind::Binary).unwrap();
    let f = import::frame_from_file(&p).unwrap();
    assert!(f.mirrored);
    assert!((f.fit.intrinsics.fy - 100.0).abs() < 0.05);
    assert_eq!(
        f.depth[40 * 80 + 40],
        ((0.8f32 + 0.004 * 40.0) * 1000.0).round() as u16
    );
    let g = import::frame_from_file(&{
        let q = dir.path().join("noflip.pcd");
        pcd::write(&q, &scene(false), DataKind::Binary).unwrap();
        q
    })
    .unwrap();
    assert!(!g.mirrored);
    assert_eq!(f.depth, g.depth);
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.xrec");
    assert!(matches!(
        import::import(&[], &rec, &ImportOptions::default()),
        Err(ImportError::NoInput)
    ));
    // Unorganized.
    let mut c = scene(false);
    c.height = 1;
    c.width = c.points.len() as u32;
    let p = dir.path().join("flat.pcd");
    pcd::write(&p, &c, DataKind::Binary).unwrap();
    let e = import::import(std::slice::from_ref(&p), &rec, &ImportOptions::default()).unwrap_err();
    assert!(matches!(e, ImportError::NotOrganized { .. }), "{e}");
    assert!(e.to_string().contains("flat.pcd"));
    // All invalid.
    let mut c = scene(false);
    c.points.iter_mut().for_each(|p| *p = [f32::NAN; 3]);
    let p = dir.path().join("empty.pcd");
    pcd::write(&p, &c, DataKind::Ascii).unwrap();
    let e = import::frame_from_file(&p).unwrap_err();
    assert!(matches!(e, ImportError::Fit { .. }), "{e}");
    // Not a PCD at all.
    let p = dir.path().join("junk.pcd");
    std::fs::write(&p, b"\x00\x01garbage").unwrap();
    let e = import::frame_from_file(&p).unwrap_err();
    assert!(matches!(e, ImportError::Pcd(_)), "{e}");
    // Frames of different sizes.
    let a = dir.path().join("a.pcd");
    pcd::write(&a, &scene(false), DataKind::Binary).unwrap();
    let mut small = scene(false);
    small.points.truncate(80 * 30);
    small.colors.truncate(80 * 30);
    small.labels.as_mut().unwrap().truncate(80 * 30);
    small.height = 30;
    let b = dir.path().join("b.pcd");
    pcd::write(&b, &small, DataKind::Binary).unwrap();
    let e = import::import(&[a, b], &rec, &ImportOptions::default()).unwrap_err();
    assert!(matches!(e, ImportError::SizeChanged { .. }), "{e}");
    // A corrupt label file.
    let l = dir.path().join("x.labels");
    std::fs::write(&l, b"XRECLBL1\x50\0\0\0\x3c\0\0\0\x01\x02").unwrap();
    assert!(matches!(
        import::read_labels(&l),
        Err(ImportError::LabelFile { .. })
    ));
}
