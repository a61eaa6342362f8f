//! Where the real datasets are: `../shared/datasets/` beside the project (override with the
//! environment variable `XTIOND_SHARED`, the folder that holds `datasets/` and `bench/`).
//!
//! Tests and benchmarks that need the data call [`shared_dir`] and skip, saying what is
//! missing, when it returns `None`.

use std::path::PathBuf;

/// The `shared/` folder, if present.
pub fn shared_dir() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("XTIOND_SHARED") {
        let p = PathBuf::from(p);
        return p.join("datasets").is_dir().then_some(p);
    }
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let candidates = [manifest.join("../shared"), PathBuf::from("../shared")];
    candidates.into_iter().find(|p| p.join("datasets").is_dir())
}

/// `shared/datasets/<sub>` if present; otherwise prints why a test skips and returns `None`.
pub fn dataset(sub: &str) -> Option<PathBuf> {
    match shared_dir().map(|s| s.join("datasets").join(sub)) {
        Some(p) if p.exists() => Some(p),
        _ => {
            eprintln!(
                "SKIP: ../shared/datasets/{sub} is absent (set XTIOND_SHARED to the folder holding \
                 datasets/); the public originals are sthoduka/atwork_object_dataset and \
                 PointCloudLibrary/data (segmentation/mOSD, tutorials)"
            );
            None
        }
    }
}
