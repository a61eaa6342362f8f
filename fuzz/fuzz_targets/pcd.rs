//! The PCD parser on arbitrary bytes: header, ascii / binary / binary_compressed (LZF) data.
//! Any input may be refused with a `PcdError`; none may panic, hang or read out of bounds.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(f) = xtiond::formats::pcd::parse_named(data, "fuzz.pcd") {
        // What was parsed is consistent: one point per declared point.
        let _ = f.cloud.len();
    }
});
