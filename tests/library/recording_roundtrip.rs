//! Recordings written by `RecordingWriter` read back identically, as a stream, with rewind;
//! corrupt recordings (truncated, flipped bytes, bad magic/version, oversize) give errors naming
//! the file, the frame and its byte offset.
use xtiond::formats::recording::{
    RecordingError, RecordingHeader, RecordingReader, RecordingWriter,
};
use xtiond_client::frame::{flags, Intrinsics, RawFrame};

fn header(w: u32, h: u32, color: bool) -> RecordingHeader {
    let mut hd = RecordingHeader::vga("test", Intrinsics::nominal(w, h));
    hd.depth_width = w;
    hd.depth_height = h;
    hd.color_width = if color { w } else { 0 };
    hd.color_height = if color { h } else { 0 };
    hd.flags = flags::REGISTERED | if color { flags::HAS_COLOR } else { 0 };
    hd.fps = 30.0;
    hd.created.by = "recording_roundtrip test".into();
    hd
}

/// A noisy depth ramp with holes, and a colour gradient, different per frame `k`.
fn fill(f: &mut RawFrame, w: u32, h: u32, k: u64, color: bool) {
    f.header.depth_width = w;
    f.header.depth_height = h;
    f.header.color_width = if color { w } else { 0 };
    f.header.color_height = if color { h } else { 0 };
    f.header.index = 100 + k;
    f.header.device_timestamp_us = 5_000_000 + k * 33_333;
    f.header.flags = flags::REGISTERED | if color { flags::HAS_COLOR } else { 0 };
    let mut s = 0x9E3779B97F4A7C15u64 ^ k;
    for (i, d) in f.depth_mut().iter_mut().enumerate() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        *d = if s.is_multiple_of(23) {
            0
        } else {
            (700 + (i as u64 % w as u64) + (s % 5)) as u16
        };
    }
    for (i, c) in f.color_mut().iter_mut().enumerate() {
        *c = ((i / 3) as u64 * 7 + k * 13 + (i % 3) as u64 * 50) as u8;
    }
}

fn write_rec(path: &std::path::Path, w: u32, h: u32, n: u64, color: bool) -> Vec<Box<RawFrame>> {
    let mut wr = RecordingWriter::create(path, &header(w, h, color)).unwrap();
    let mut frames = Vec::new();
    for k in 0..n {
        let mut f = RawFrame::boxed_zeroed();
        fill(&mut f, w, h, k, color);
        wr.write_frame(&f).unwrap();
        frames.push(f);
    }
    assert_eq!(wr.frames_written(), n);
    wr.finish().unwrap();
    frames
}

fn assert_same(a: &RawFrame, b: &RawFrame) {
    assert_eq!(a.header.index, b.header.index);
    assert_eq!(a.header.device_timestamp_us, b.header.device_timestamp_us);
    assert_eq!(a.header.depth_width, b.header.depth_width);
    assert_eq!(a.header.color_width, b.header.color_width);
    assert_eq!(a.header.flags, b.header.flags);
    assert!(a.depth() == b.depth(), "depth differs");
    assert!(a.color() == b.color(), "colour differs");
}

/// [`write_rec`] of `n` frames of `size` into `name` in a folder of its own: the folder, the
/// file and the frames written.
fn written(
    name: &str,
    size: (u32, u32),
    n: u64,
    color: bool,
) -> (tempfile::TempDir, std::path::PathBuf, Vec<Box<RawFrame>>) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    let frames = write_rec(&p, size.0, size.1, n, color);
    (dir, p, frames)
}

#[test]
fn round_trip_vga_with_colour_and_rewind() {
    let (_dir, p, frames) = written("a.xrec", (640, 480), 4, true);
    let mut r = RecordingReader::open(&p).unwrap();
    assert_eq!(r.header(), &header(640, 480, true));
    let mut dst = RawFrame::boxed_zeroed();
    for pass in 0..2 {
        for (k, f) in frames.iter().enumerate() {
            let info = r.read_frame_into(&mut dst).unwrap().expect("a frame");
            assert_eq!(info.ordinal, k as u64, "pass {pass}");
            assert_eq!(info.index, 100 + k as u64);
            assert_eq!(dst.header.intrinsics, Intrinsics::nominal(640, 480));
            assert_same(&dst, f);
        }
        assert!(r.read_frame_into(&mut dst).unwrap().is_none());
        r.rewind().unwrap();
    }
    // Smaller than raw (1.5 MB a frame). This content is the bit-packing codec's worst case
    // (a pixel in 23 a random hole, colour a perfect horizontal gradient that the "up"
    // prediction cannot see): ~1.38 MB a frame, where deflate made under half. Real frames:
    // docs/recording-format.md, "Sizes".
    let size = std::fs::metadata(&p).unwrap().len();
    assert!(size < 4 * 1_536_000 * 95 / 100, "{size} bytes for 4 frames");
}

#[test]
fn round_trip_small_depth_only() {
    let (_dir, p, frames) = written("d.xrec", (320, 240), 3, false);
    let mut r = RecordingReader::open(&p).unwrap();
    assert!(!r.header().has_color());
    let infos = r.scan().unwrap();
    assert_eq!(infos.len(), 3);
    r.rewind().unwrap();
    let mut dst = RawFrame::boxed_zeroed();
    for f in &frames {
        r.read_frame_into(&mut dst).unwrap().unwrap();
        assert_same(&dst, f);
        assert_eq!(dst.header.flags & flags::HAS_COLOR, 0);
    }
}

#[test]
fn writer_rejects_mismatched_frames_and_oversize_headers() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.xrec");
    let mut wr = RecordingWriter::create(&p, &header(320, 240, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    fill(&mut f, 640, 480, 0, true);
    let e = wr.write_frame(&f).unwrap_err();
    assert!(matches!(e, RecordingError::Mismatch { .. }), "{e}");
    let mut big = header(640, 480, true);
    big.depth_width = 1280;
    let e = RecordingWriter::create(dir.path().join("b.xrec"), &big)
        .err()
        .unwrap();
    assert!(matches!(e, RecordingError::TooLarge { .. }), "{e}");
}

fn read_all(path: &std::path::Path) -> Result<usize, RecordingError> {
    let mut r = RecordingReader::open(path)?;
    let mut dst = RawFrame::boxed_zeroed();
    let mut n = 0;
    while r.read_frame_into(&mut dst)?.is_some() {
        n += 1;
    }
    Ok(n)
}

/// A 160x120 recording with colour of `frames` frames, named `name` in a folder of its own:
/// the folder, the file and its bytes.
fn small_rec(name: &str, frames: u64) -> (tempfile::TempDir, std::path::PathBuf, Vec<u8>) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    write_rec(&p, 160, 120, frames, true);
    let bytes = std::fs::read(&p).unwrap();
    (dir, p, bytes)
}

#[test]
fn truncation_names_the_frame_and_offset() {
    let (dir, p, bytes) = small_rec("t.xrec", 3);
    // Frame offsets from a clean scan.
    let infos = RecordingReader::open(&p).unwrap().scan().unwrap();
    let last = infos[2];
    let cut = dir.path().join("cut.xrec");
    std::fs::write(&cut, &bytes[..bytes.len() - 10]).unwrap();
    match read_all(&cut).unwrap_err() {
        RecordingError::Truncated {
            file,
            frame,
            offset,
            ..
        } => {
            assert_eq!(frame, 2);
            assert_eq!(offset, last.offset);
            assert!(file.ends_with("cut.xrec"));
        }
        e => panic!("expected Truncated, got {e}"),
    }
    // Every cut point: a clean stop at frame boundaries, an error elsewhere, never a panic.
    let boundaries: Vec<u64> = infos
        .iter()
        .map(|i| i.offset)
        .chain(std::iter::once(bytes.len() as u64))
        .collect();
    for n in (0..bytes.len())
        .step_by(97)
        .chain(boundaries.iter().map(|&b| b as usize))
    {
        std::fs::write(&cut, &bytes[..n]).unwrap();
        let r = read_all(&cut);
        if let Some(k) = boundaries.iter().position(|&b| b == n as u64) {
            assert_eq!(r.unwrap(), k, "cut at frame boundary {n}");
        } else {
            let e = r.unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("cut.xrec"), "{msg}");
        }
    }
}

#[test]
fn flipped_bytes_give_crc_or_header_errors() {
    let (dir, p, bytes) = small_rec("f.xrec", 3);
    let infos = RecordingReader::open(&p).unwrap().scan().unwrap();
    let bad = dir.path().join("bad.xrec");
    // A byte inside frame 1's payload.
    let mut b = bytes.clone();
    let at = (infos[1].offset + 40) as usize;
    b[at] ^= 0x10;
    std::fs::write(&bad, &b).unwrap();
    let e = read_all(&bad).unwrap_err();
    match &e {
        RecordingError::Crc { frame, offset, .. } => {
            assert_eq!(*frame, 1);
            assert_eq!(*offset, infos[1].offset);
        }
        e => panic!("expected Crc, got {e}"),
    }
    let msg = e.to_string();
    assert!(msg.contains("bad.xrec") && msg.contains("frame 1"), "{msg}");
    // Every byte of the file flipped in turn (stepping for speed): always an error, never a
    // panic and never a silently different frame.
    for at in (0..bytes.len()).step_by(53) {
        let mut b = bytes.clone();
        b[at] ^= 0x41;
        std::fs::write(&bad, &b).unwrap();
        assert!(read_all(&bad).is_err(), "flip at {at} went unnoticed");
    }
}

#[test]
fn bad_magic_version_and_header() {
    let (dir, _p, bytes) = small_rec("h.xrec", 1);
    let bad = dir.path().join("bad.xrec");

    std::fs::write(&bad, b"# .PCD v0.7 - not a recording").unwrap();
    assert!(matches!(
        read_all(&bad),
        Err(RecordingError::BadMagic { .. })
    ));

    let mut b = bytes.clone();
    b[8] = 9; // version 9
    std::fs::write(&bad, &b).unwrap();
    match read_all(&bad) {
        Err(RecordingError::Version { found: 9, .. }) => {}
        r => panic!("expected Version, got {r:?}"),
    }

    let mut b = bytes.clone();
    b[30] ^= 1; // inside the JSON
    std::fs::write(&bad, &b).unwrap();
    assert!(matches!(read_all(&bad), Err(RecordingError::Header { .. })));

    std::fs::write(&bad, &bytes[..12]).unwrap();
    assert!(matches!(read_all(&bad), Err(RecordingError::Header { .. })));

    // A header claiming a size larger than the shared-memory frame (valid CRC).
    let mut h = header(160, 120, true);
    h.depth_height = 4000;
    let json = serde_json::to_vec(&h).unwrap();
    let mut b = b"XTIONREC".to_vec();
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&(json.len() as u32).to_le_bytes());
    b.extend_from_slice(&json);
    let crc = crc32fast::hash(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    std::fs::write(&bad, &b).unwrap();
    assert!(matches!(
        read_all(&bad),
        Err(RecordingError::TooLarge { .. })
    ));

    assert!(matches!(
        read_all(&dir.path().join("missing.xrec")),
        Err(RecordingError::Io { .. })
    ));
}
