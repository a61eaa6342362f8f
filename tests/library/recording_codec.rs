//! The recording codecs: codec 3 (delta + bit-pack, the default since format version 2) and
//! codec 2 (delta + deflate, version 1's) decode to the same pixels; version-1 files stay
//! readable; a corrupt bit-packed payload is an error naming the frame, never a panic.
use xtiond::formats::recording::{
    Codec, RecordingError, RecordingHeader, RecordingReader, RecordingWriter, FRAME_HEADER_LEN,
    VERSION,
};
use xtiond_client::frame::{flags, Intrinsics, RawFrame};

const W: u32 = 96;
const H: u32 = 64;

fn header() -> RecordingHeader {
    let mut hd = RecordingHeader::vga("codec test", Intrinsics::nominal(W, H));
    hd.depth_width = W;
    hd.depth_height = H;
    hd.color_width = W;
    hd.color_height = H;
    hd
}

/// Depth with holes, steps and noise; colour with edges and noise (frame `k`).
fn frame(k: u64) -> Box<RawFrame> {
    let mut f = RawFrame::boxed_zeroed();
    let h = &mut f.header;
    h.depth_width = W;
    h.depth_height = H;
    h.color_width = W;
    h.color_height = H;
    h.index = 3 + k;
    h.device_timestamp_us = 1000 + 33_333 * k;
    h.flags = flags::REGISTERED | flags::HAS_COLOR;
    let mut s = 0x2545F4914F6CDD1Du64 ^ k;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    for (i, d) in f.depth_mut().iter_mut().enumerate() {
        let (x, y) = (i as u32 % W, i as u32 / W);
        let r = rnd();
        *d = if r % 17 == 0 {
            0
        } else if (20..50).contains(&x) && (10..40).contains(&y) {
            650 + (r % 7) as u16
        } else {
            (900 + y * 3) as u16 + (r % 4) as u16
        };
    }
    for (i, c) in f.color_mut().iter_mut().enumerate() {
        let x = (i / 3) as u32 % W;
        *c = if x < 40 { 30 } else { 200 } + (rnd() % 9) as u8 + (i % 3) as u8 * 10;
    }
    f
}

fn write(path: &std::path::Path, codec: Codec, n: u64) -> Vec<Box<RawFrame>> {
    let mut wr = RecordingWriter::create(path, &header()).unwrap();
    wr.set_codec(codec).unwrap();
    let frames: Vec<_> = (0..n).map(frame).collect();
    for f in &frames {
        wr.write_frame(f).unwrap();
    }
    wr.finish().unwrap();
    frames
}

fn read_all(path: &std::path::Path) -> Vec<Box<RawFrame>> {
    let mut r = RecordingReader::open(path).unwrap();
    let mut out = Vec::new();
    loop {
        let mut f = RawFrame::boxed_zeroed();
        if r.read_frame_into(&mut f).unwrap().is_none() {
            return out;
        }
        out.push(f);
    }
}

fn assert_same(a: &[Box<RawFrame>], b: &[Box<RawFrame>]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.header.index, y.header.index);
        assert_eq!(x.header.device_timestamp_us, y.header.device_timestamp_us);
        assert!(x.depth() == y.depth(), "depth differs");
        assert!(x.color() == y.color(), "colour differs");
    }
}

/// The codec bytes of the first frame record (depth, colour).
fn first_codecs(bytes: &[u8]) -> (u8, u8) {
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let rec = 20 + json_len;
    (bytes[rec + 24], bytes[rec + 25])
}

#[test]
fn both_codecs_decode_to_the_same_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let (p3, p2) = (
        dir.path().join("pack.xrec"),
        dir.path().join("deflate.xrec"),
    );
    let frames = write(&p3, Codec::DeltaPack, 4);
    write(&p2, Codec::DeltaDeflate, 4);
    assert_eq!(first_codecs(&std::fs::read(&p3).unwrap()), (3, 3));
    assert_eq!(first_codecs(&std::fs::read(&p2).unwrap()), (2, 2));
    assert_same(&read_all(&p3), &frames);
    assert_same(&read_all(&p2), &frames);
    // The default is codec 3, written as format version 2.
    let pd = dir.path().join("default.xrec");
    let mut wr = RecordingWriter::create(&pd, &header()).unwrap();
    wr.write_frame(&frames[0]).unwrap();
    wr.finish().unwrap();
    let b = std::fs::read(&pd).unwrap();
    assert_eq!(first_codecs(&b), (3, 3));
    assert_eq!(u32::from_le_bytes(b[8..12].try_into().unwrap()), VERSION);
    assert_eq!(VERSION, 2);
}

#[test]
fn a_version_1_file_still_reads() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v1.xrec");
    let frames = write(&p, Codec::DeltaDeflate, 3);
    // Make it exactly what version 1 wrote: version field 1, header CRC recomputed.
    let mut b = std::fs::read(&p).unwrap();
    b[8..12].copy_from_slice(&1u32.to_le_bytes());
    let json_len = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
    let crc = crc32fast::hash(&b[..16 + json_len]);
    b[16 + json_len..20 + json_len].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    assert_same(&read_all(&p), &frames);
    // A future version is refused by name.
    b[8..12].copy_from_slice(&3u32.to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    match RecordingReader::open(&p) {
        Err(RecordingError::Version {
            found, supported, ..
        }) => assert_eq!((found, supported), (3, 2)),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("version 3 opened"),
    }
}

#[test]
fn a_corrupt_packed_payload_is_an_error_naming_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.xrec");
    write(&p, Codec::DeltaPack, 2);
    let b = std::fs::read(&p).unwrap();
    let json_len = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
    let rec = 20 + json_len;
    let depth_len = u32::from_le_bytes(b[rec + 28..rec + 32].try_into().unwrap()) as usize;
    // A block width of 200 bits, with the record's CRC made right again: only the decoder
    // can tell.
    let mut bad = b.clone();
    bad[rec + FRAME_HEADER_LEN] = 200;
    let color_len = u32::from_le_bytes(b[rec + 32..rec + 36].try_into().unwrap()) as usize;
    let end = rec + FRAME_HEADER_LEN + depth_len + color_len;
    let crc = crc32fast::hash(&bad[rec..end]);
    bad[end..end + 4].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(&p, &bad).unwrap();
    let mut r = RecordingReader::open(&p).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let e = r.read_frame_into(&mut f).unwrap_err();
    assert!(matches!(e, RecordingError::Corrupt { frame: 0, .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("frame 0") && msg.contains("width 200"),
        "{msg}"
    );
    assert_eq!(msg.matches("c.xrec").count(), 1, "file named once: {msg}");
}
