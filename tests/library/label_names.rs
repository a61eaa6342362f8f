//! Class names the label table cannot publish as they are — over 47 bytes (cut, so two
//! classes could become one name), past the table's 64 entries (clients would print
//! `label#65`), a name clients print for something else (`unknown`, `unclassified`,
//! `label#7`), the same name twice — are refused when a model file loads, naming the class
//! and the limit; names that fit pass untouched.

use crate::common::fixture;
use std::path::Path;
use xtiond::classify::Model;
use xtiond_client::transport::labels::{check_names, LabelTable};

/// A model file's text for `m` with a correct checksum.
fn seal(m: &Model) -> String {
    use sha2::Digest;
    let body = serde_json::to_string(m).unwrap();
    let hash = xtiond::classify::model::hex(&sha2::Sha256::digest(body.as_bytes()));
    format!(
        "{{\"format\":\"xtiond-classifier\",\"version\":3,\"sha256\":\"{hash}\",\"model\":{body}}}"
    )
}

/// The demo model with class `i` renamed `name`.
fn renamed(i: usize, name: &str) -> Model {
    let mut m = Model::load(&fixture("demo.model.json")).unwrap();
    m.classes[i] = name.to_string();
    m
}

fn refused(m: &Model, says: &[&str]) {
    let e = Model::from_json(&seal(m), Path::new("named.model.json"))
        .expect_err("accepted")
        .to_string();
    for s in says {
        assert!(e.contains(s), "`{s}` not in: {e}");
    }
}

#[test]
fn names_the_label_table_cannot_carry_are_refused_at_load() {
    // 47 bytes: published whole. 48: refused, with the class, its length and the limit.
    let fits = "m".repeat(41) + "_12mm";
    assert_eq!(fits.len(), 46);
    let m = renamed(0, &(fits.clone() + "x"));
    Model::from_json(&seal(&m), Path::new("named.model.json")).unwrap();
    let t = LabelTable::new(1, &m.classes);
    assert_eq!(
        t.names()[0],
        m.classes[0],
        "a 47-byte name must come out whole"
    );
    let long_a = "hex_bolt_with_a_long_name_from_a_catalogue_m8x40_12mm".to_string();
    let long_b = long_a.replace("_12mm", "_16mm");
    // Cut to 47 bytes, the two would be published as one name.
    assert!(long_a.len() > 47 && long_a[..47] == long_b[..47]);
    let mut m = renamed(0, &long_a);
    m.classes[1] = long_b;
    let len = format!("{} bytes", long_a.len());
    refused(&m, &[&long_a, &len, "limit of 47 bytes"]);
    // Names clients print for something else, in any case.
    for name in ["unknown", "Unclassified", "label#7", "label#-2"] {
        refused(&renamed(2, name), &[name, "rename the class"]);
    }
    // The same name twice.
    refused(&renamed(1, "blue_can"), &["blue_can", "twice"]);
    // Names near the reserved ones are fine.
    for name in ["unknown_part", "label#7b", "labels"] {
        Model::from_json(&seal(&renamed(2, name)), Path::new("ok.model.json")).unwrap();
    }
}

#[test]
fn more_classes_than_the_table_holds_are_refused_naming_the_first_one_past_it() {
    let names: Vec<String> = (0..65).map(|i| format!("part_{i:02}")).collect();
    let e = check_names(&names).unwrap_err();
    assert!(
        e.contains("65 classes") && e.contains("limit of 64") && e.contains("part_64"),
        "{e}"
    );
    assert!(check_names(&names[..64]).is_ok());
    // In a model file: refused before anything else about the model is looked at.
    let mut m = Model::load(&fixture("demo.model.json")).unwrap();
    m.classes = names;
    refused(&m, &["65 classes", "limit of 64"]);
}
