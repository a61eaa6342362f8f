//! Hand-made PCD files in every DATA kind round-trip; corrupt and truncated files are errors.
use crate::common;
use proptest::prelude::*;
use xtiond::formats::pcd::{self, DataKind, PcdError};

/// Every data kind a PCD file may have.
const KINDS: [DataKind; 3] = [
    DataKind::Ascii,
    DataKind::Binary,
    DataKind::BinaryCompressed,
];
use xtiond::PointCloud;

fn organized_cloud(w: u32, h: u32, seed: u32) -> PointCloud {
    let n = (w * h) as usize;
    let mut c = common::labelled_cloud(w, h);
    for i in 0..n {
        let k = (i as u32).wrapping_mul(2654435761).wrapping_add(seed);
        if k.is_multiple_of(7) {
            c.points.push([f32::NAN; 3]);
        } else {
            c.points.push([
                (i % w as usize) as f32 * 0.001 - 0.3,
                (i / w as usize) as f32 * 0.0013 - 0.2,
                0.5 + (k % 1000) as f32 * 1e-4,
            ]);
        }
        c.colors
            .push([(k >> 8) as u8, (k >> 16) as u8, (k >> 24) as u8]);
        c.labels.as_mut().unwrap().push(k % 40);
    }
    c
}

fn same(a: &PointCloud, b: &PointCloud) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    assert_eq!(a.colors, b.colors);
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        for i in 0..3 {
            assert!(
                p[i].to_bits() == q[i].to_bits() || (p[i].is_nan() && q[i].is_nan()),
                "{p:?} vs {q:?}"
            );
        }
    }
}

#[test]
fn every_data_kind_round_trips() {
    let c = organized_cloud(32, 24, 1);
    for kind in KINDS {
        let bytes = pcd::to_bytes(&c, kind);
        let f = pcd::parse_named(&bytes, "t.pcd").unwrap();
        assert_eq!(f.header.data, kind);
        assert!(f.cloud.is_organized());
        same(&f.cloud, &c);
    }
    // Through the file system too.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.pcd");
    pcd::write(&p, &c, DataKind::BinaryCompressed).unwrap();
    same(&pcd::read(&p).unwrap(), &c);
}

#[test]
fn ascii_packed_colour_as_float_or_integer_and_extra_fields() {
    // rgb as a float (PCL's packed float) and as the integer; an unknown field with COUNT 3
    // sits between x y z and rgb and must be skipped; label last.
    let red_green = 0x00_12_34_56u32;
    let as_float = f32::from_bits(red_green);
    let text = format!(
        "# hand made\nVERSION 0.7\nFIELDS x y z normal rgb label\nSIZE 4 4 4 4 4 4\n\
         TYPE F F F F F U\nCOUNT 1 1 1 3 1 1\nWIDTH 2\nHEIGHT 2\nVIEWPOINT 0 0 0 1 0 0 0\n\
         POINTS 4\nDATA ascii\n\
         0.1 0.2 0.3 9 9 9 {as_float:e} 7\n\
         nan nan nan 0 0 1 {red_green} 0\n\
         -0.1 0.25 1.5 0 1 0 4286611584 2\n\
         0 0 NaN 0 0 0 0 3\n"
    );
    let c = pcd::parse(text.as_bytes()).unwrap();
    assert!(c.is_organized());
    assert_eq!(c.colors[0], [0x12, 0x34, 0x56]);
    assert_eq!(c.colors[1], [0x12, 0x34, 0x56]);
    assert_eq!(c.colors[2], [0x80, 0x80, 0x80]); // 0xFF808080 with alpha, as an integer
    assert_eq!(c.points[0], [0.1, 0.2, 0.3]);
    assert!(c.points[1].iter().all(|v| v.is_nan()));
    assert!(!PointCloud::is_valid(&c.points[3]));
    assert_eq!(c.labels, Some(vec![7, 0, 2, 3]));
}

#[test]
fn binary_with_mixed_types_and_padding_field() {
    // x y z as F4, an I2 field and a U1 "_" padding field with COUNT 2, rgba as U4.
    let mut bytes = b"VERSION 0.7\nFIELDS x y z intensity _ rgba\nSIZE 4 4 4 2 1 4\n\
                      TYPE F F F I U U\nCOUNT 1 1 1 1 2 1\nWIDTH 3\nPOINTS 3\nDATA binary\n"
        .to_vec();
    for i in 0..3u32 {
        for v in [i as f32, -(i as f32), 2.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(&(-5i16).to_le_bytes());
        bytes.extend_from_slice(&[0xEE, 0xEE]);
        bytes.extend_from_slice(&(0xFF00_0000u32 | (i * 0x010203)).to_le_bytes());
    }
    let c = pcd::parse(&bytes).unwrap();
    assert_eq!(c.len(), 3);
    assert_eq!(c.points[2], [2.0, -2.0, 2.0]);
    assert_eq!(c.colors[2], [2, 4, 6]);
    assert!(c.labels.is_none());
    assert_eq!(c.height, 1, "HEIGHT defaults to 1");
}

#[test]
fn header_errors_name_the_line() {
    let cases: &[(&str, &str)] = &[
        (
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n",
            "line 4",
        ),
        (
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
            "line 6",
        ),
        (
            "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nDATA ascii\n1 2\n",
            "'z'",
        ),
        (
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nPOINTS 3\nDATA ascii\n",
            "POINTS",
        ),
        (
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA lzma\n",
            "lzma",
        ),
        (
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nBOGUS 1\nDATA ascii\n",
            "BOGUS",
        ),
        ("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\n", "DATA"),
        (
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n1 2 3\n",
            "only 1",
        ),
        (
            "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 two 3\n",
            "line 6, field 'y'",
        ),
    ];
    for (text, want) in cases {
        let e = pcd::parse_named(text.as_bytes(), "bad.pcd").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("bad.pcd") && msg.contains(want),
            "{msg:?} lacks {want:?}"
        );
    }
    let e = pcd::read("/nonexistent/x.pcd").unwrap_err();
    assert!(matches!(e, PcdError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/x.pcd"));
}

#[test]
fn huge_declared_sizes_do_not_allocate_or_panic() {
    let text =
        "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4000000000\nHEIGHT 4000000000\nDATA binary\n";
    assert!(pcd::parse(text.as_bytes()).is_err());
    let text = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 100000000\nDATA binary_compressed\n";
    let mut b = text.as_bytes().to_vec();
    b.extend_from_slice(&4u32.to_le_bytes());
    b.extend_from_slice(&1_200_000_000u32.to_le_bytes());
    b.extend_from_slice(&[0, 0, 0, 0]);
    assert!(pcd::parse(&b).is_err());
    let text = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 100000000\nDATA ascii\n1 2 3\n";
    assert!(matches!(
        pcd::parse(text.as_bytes()),
        Err(PcdError::Truncated { .. })
    ));
}

#[test]
fn every_truncation_is_an_error_not_a_panic() {
    let c = organized_cloud(8, 6, 3);
    for kind in KINDS {
        let bytes = pcd::to_bytes(&c, kind);
        let mut errors = 0;
        for n in 0..bytes.len() {
            match pcd::parse(&bytes[..n]) {
                Err(_) => errors += 1,
                // ascii: cutting inside the last number can still parse (e.g. "12" of "123").
                Ok(_) => assert_eq!(kind, DataKind::Ascii, "truncated at {n} parsed"),
            }
        }
        assert!(errors > bytes.len() * 9 / 10, "{kind:?}: {errors} errors");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn bit_flips_never_panic(pos in 0usize..100_000, bit in 0u8..8, kind in 0usize..3) {
        let kind = [DataKind::Ascii, DataKind::Binary, DataKind::BinaryCompressed][kind];
        let c = organized_cloud(10, 5, 9);
        let mut bytes = pcd::to_bytes(&c, kind);
        let pos = pos % bytes.len();
        bytes[pos] ^= 1 << bit;
        // Either an error or a cloud of the declared size; never a panic.
        if let Ok(f) = pcd::parse_named(&bytes, "flip.pcd") {
            prop_assert_eq!(f.cloud.points.len(), f.header.points);
            prop_assert_eq!(f.cloud.colors.len(), f.header.points);
        }
    }
}
