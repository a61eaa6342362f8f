//! The binary's error lines name the file once (`X: data truncated: ...`, not
//! `reading X: X: data truncated: ...`).
use crate::common;
use common::OutputWithin;
use xtiond::formats::pcd::DataKind;
use xtiond::PointCloud;

fn cloud() -> PointCloud {
    let (w, h) = (8u32, 6u32);
    PointCloud {
        points: (0..w * h)
            .map(|i| [(i % w) as f32 * 0.01, (i / w) as f32 * 0.01, 0.8])
            .collect(),
        colors: vec![[10, 20, 30]; (w * h) as usize],
        labels: None,
        width: w,
        height: h,
    }
}

#[test]
fn a_truncated_pcd_names_the_file_once() {
    let dir = tempfile::tempdir().unwrap();
    for kind in [
        DataKind::Binary,
        DataKind::BinaryCompressed,
        DataKind::Ascii,
    ] {
        let p = dir.path().join(format!("cut-{}.pcd", kind.as_str()));
        let b = xtiond::formats::pcd::to_bytes(&cloud(), kind);
        std::fs::write(&p, &b[..b.len() - 40]).unwrap();
        // The library's error.
        let e = xtiond::formats::pcd::read(&p).unwrap_err().to_string();
        let name = p.display().to_string();
        assert_eq!(e.matches(&name).count(), 1, "{e}");
        // The binary's line.
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
            .args(["segment", p.to_str().unwrap()])
            .output_within(60)
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err
            .lines()
            .find(|l| l.starts_with("xtiond: error:"))
            .unwrap_or_else(|| panic!("no error line: {err}"));
        assert_eq!(line.matches(&name).count(), 1, "{line}");
        assert!(
            line.contains("truncated") || line.contains("line"),
            "{line}"
        );
    }
}
