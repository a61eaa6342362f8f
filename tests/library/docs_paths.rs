//! Every test file the README, the docs and the source comments name exists (files move between
//! the harnesses; a stale path sends a reader nowhere).

use std::path::{Path, PathBuf};

/// `tests/…/*.rs` paths written in `text`.
fn named_test_files(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let b = text.as_bytes();
    let mut i = 0;
    while let Some(k) = text[i..].find("tests/") {
        let start = i + k;
        // A path starts the word (not e.g. "contests/").
        let word_start =
            start == 0 || !(b[start - 1].is_ascii_alphanumeric() || b[start - 1] == b'_');
        let mut end = start;
        while end < b.len() && (b[end].is_ascii_alphanumeric() || b"_/.-".contains(&b[end])) {
            end += 1;
        }
        let p = text[start..end].trim_end_matches('.');
        if word_start && p.ends_with(".rs") {
            out.push(p.to_string());
        }
        i = end.max(start + 1);
    }
    out
}

fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

#[test]
fn every_test_file_the_docs_name_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut sources = vec![root.join("README.md")];
    files(&root.join("docs"), "md", &mut sources);
    files(&root.join("src"), "rs", &mut sources);
    files(&root.join("client"), "rs", &mut sources);
    let mut missing = Vec::new();
    let mut seen = 0;
    for f in &sources {
        let text = std::fs::read_to_string(f).unwrap();
        for p in named_test_files(&text) {
            seen += 1;
            if !root.join(&p).is_file() {
                missing.push(format!(
                    "{} names {p}",
                    f.strip_prefix(root).unwrap().display()
                ));
            }
        }
    }
    assert!(
        seen > 20,
        "only {seen} test paths found: is the scan broken?"
    );
    assert!(
        missing.is_empty(),
        "stale test paths:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_scan_finds_paths_and_only_paths() {
    assert_eq!(
        named_test_files("see `tests/e2e/smoke.rs::x`, tests/library/a_b.rs. and contests/x.rs"),
        vec!["tests/e2e/smoke.rs", "tests/library/a_b.rs"]
    );
}
