//! Model files that parse, carry a correct checksum, and still could not classify anything
//! (k = 0, a probability floor that swamps every probability) or would print control
//! characters (class names): refused at load, with the reason.

use crate::common::fixture;
use std::path::Path;
use xtiond::classify::{Model, ModelKind};

/// A model file's text for `m`, with a correct checksum (as a careful forger would write it).
fn seal(m: &Model) -> String {
    use sha2::Digest;
    let body = serde_json::to_string(m).unwrap();
    let hash = xtiond::classify::model::hex(&sha2::Sha256::digest(body.as_bytes()));
    format!(
        "{{\"format\":\"xtiond-classifier\",\"version\":2,\"sha256\":\"{hash}\",\"model\":{body}}}"
    )
}

fn refused(m: &Model, says: &str) {
    let e = Model::from_json(&seal(m), Path::new("forged.model.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("forged.model.json") && e.contains(says), "{e}");
}

#[test]
fn models_that_cannot_classify_or_print_safely_are_refused_at_load() {
    let cph = Model::load(&fixture("cph.model.json")).unwrap();
    // The untouched model seals and loads (the forgery is otherwise sound).
    Model::from_json(&seal(&cph), Path::new("forged.model.json")).unwrap();
    let mut m = cph.clone();
    let ModelKind::Cph(k) = &mut m.kind else {
        panic!("not CPH")
    };
    k.k = 0;
    refused(&m, "k = 0");
    for floor in [1.0, 0.5, -1.0] {
        let mut m = cph.clone();
        m.calibration.as_mut().expect("calibrated").floor = floor;
        refused(&m, "calibration floor");
    }
    for name in ["bolt\u{1b}[2J", "", "nut\0", "  "] {
        let mut m = cph.clone();
        m.classes[0] = name.into();
        refused(&m, "control characters");
    }
}
