//! The `.xrec` reader on arbitrary bytes: header (magic, version, JSON, CRC), then every frame
//! record (codecs 1-3, CRCs, resynchronisation after damaged framing) until the end or the
//! 64th record. Errors are fine; panics, hangs and out-of-bounds accesses are not.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::Mutex;
use xtiond::formats::recording::RecordingReader;
use xtiond::RawFrame;

// One 1.5 MB frame for all runs (allocating it per input would dominate the run time).
static FRAME: Mutex<Option<Box<RawFrame>>> = Mutex::new(None);

fuzz_target!(|data: &[u8]| {
    let Ok(mut r) = RecordingReader::new(std::io::Cursor::new(data), "fuzz.xrec") else {
        return;
    };
    let mut g = FRAME.lock().unwrap_or_else(|e| e.into_inner());
    let frame = g.get_or_insert_with(RawFrame::boxed_zeroed);
    for _ in 0..64 {
        match r.read_frame_into(frame) {
            Ok(Some(_)) => {}
            Ok(None) => break,
            Err(e) if e.is_frame_error() => {}
            Err(_) => break,
        }
    }
    let _ = r.rewind();
});
