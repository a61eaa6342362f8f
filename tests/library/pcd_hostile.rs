//! Hostile PCD files: whatever a file puts in its header (NUL bytes, terminal escapes,
//! megabytes on one line), an error is one short line that names the file and quotes none of
//! it raw; paths that are not regular files are refused without reading them.

use xtiond::formats::pcd;

/// The error of reading `bytes` from a file, checked for what it must and must not hold.
fn error_of(dir: &std::path::Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    let e = pcd::read(&p).unwrap_err().to_string();
    assert!(
        e.contains(&pcd::quote(p.to_str().unwrap())),
        "names no file: {e}"
    );
    assert!(
        !e.chars().any(|c| c.is_control()),
        "raw control characters in {e:?}"
    );
    assert!(
        e.len() < 600,
        "{} bytes of error: {}...",
        e.len(),
        &e[..200]
    );
    e
}

#[test]
fn hostile_headers_give_short_clean_errors_that_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let head = |fields: &str| {
        format!(
            "VERSION 0.7\nFIELDS {fields}\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2\n"
        )
    };
    // Fields named with NUL and an escape sequence, so no x: "no 'x' field (fields: ...)".
    let e = error_of(dir.path(), "nul.pcd", head("x\0\x1b[2J y\x07").as_bytes());
    assert!(e.contains("no 'x' field") && e.contains("\\u{0}"), "{e}");
    // A megabyte of fields on one line.
    let many: Vec<String> = (0..200_000).map(|i| format!("f{i}")).collect();
    error_of(dir.path(), "wide.pcd", head(&many.join(" ")).as_bytes());
    // A VERSION line of megabytes.
    let long = format!("VERSION {}\nDATA ascii\n", "v ".repeat(1_000_000));
    let e = error_of(dir.path(), "long.pcd", long.as_bytes());
    assert!(e.contains("VERSION needs exactly one value"), "{e}");
    assert!(e.contains("more characters"), "{e}");
    // A TYPE with a NUL, and an ascii value with a terminal escape.
    error_of(
        dir.path(),
        "type.pcd",
        b"FIELDS x y z\nSIZE 4 4 4\nTYPE F \0 F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n",
    );
    let e = error_of(
        dir.path(),
        "value.pcd",
        b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 \x1b]0;pwned\x07 3\n",
    );
    assert!(e.contains("is not a number"), "{e}");
    // A file named with control characters is named, escaped.
    let e = error_of(dir.path(), "bad\nname\x1b.pcd", b"nonsense");
    assert!(e.contains("bad\\nname\\u{1b}.pcd"), "{e}");
}

#[test]
fn devices_and_fifos_are_refused_without_reading() {
    let e = pcd::read("/dev/zero").unwrap_err().to_string();
    assert!(
        e.contains("/dev/zero") && e.contains("character device"),
        "{e}"
    );
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("cloud.pcd");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo in our own temporary directory.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let e = pcd::read(&fifo).unwrap_err().to_string();
    assert!(e.contains("FIFO"), "{e}");
}
