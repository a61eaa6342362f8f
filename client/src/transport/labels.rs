//! The label table: the names behind `Object::label_id`, published once with history 1 so a
//! client that connects later still gets it.

use super::channel::{Message, MessagePublisher, MessageSubscriber};
use super::{get_str, put_str, PubSubSpec};
use iceoryx2::prelude::*;

pub const SERVICE: &str = "labels";
/// Classes a label table carries: a model with more cannot be published whole.
pub const MAX_LABELS: usize = 64;
/// Bytes per name slot, NUL included: names are at most `LABEL_LEN - 1` (47) bytes.
pub const LABEL_LEN: usize = 48;

/// Whether `names` can be published as a label table exactly as they are: at most
/// [`MAX_LABELS`] of them, each at most `LABEL_LEN - 1` bytes of UTF-8, none of them a name a
/// client prints for something else (`unknown`, `unclassified`, `label#N`, in any case), no
/// two alike. The error names the class and the limit. A model is refused with it when it is
/// trained and when it is loaded: a cut name could publish two classes as one, and a class
/// past the table would reach clients as `label#N`.
pub fn check_names(names: &[String]) -> Result<(), String> {
    if names.len() > MAX_LABELS {
        return Err(format!(
            "{} classes, over the label table's limit of {MAX_LABELS} (class {} \"{}\" and after \
             could not be named to clients)",
            names.len(),
            MAX_LABELS + 1,
            names[MAX_LABELS].escape_debug()
        ));
    }
    let mut seen = std::collections::HashSet::new();
    for (i, n) in names.iter().enumerate() {
        if n.len() > LABEL_LEN - 1 {
            return Err(format!(
                "class {} \"{}\" is {} bytes long, over the label table's limit of {} bytes \
                 (clients would get it cut)",
                i,
                n.escape_debug(),
                n.len(),
                LABEL_LEN - 1
            ));
        }
        if let Some(why) = reserved(n) {
            return Err(format!(
                "class {i} \"{}\" is a name clients print for {why}: rename the class",
                n.escape_debug()
            ));
        }
        if !seen.insert(n.as_str()) {
            return Err(format!(
                "class {i} \"{}\" appears twice: clients could not tell the two apart",
                n.escape_debug()
            ));
        }
    }
    Ok(())
}

/// What a reserved name stands for when clients print it, if `name` is one.
fn reserved(name: &str) -> Option<&'static str> {
    let lower = name.trim().to_ascii_lowercase();
    match lower.as_str() {
        "unknown" => Some("an object that is none of the model's classes (label id -2)"),
        "unclassified" => Some("an object below the decision threshold (label id -1)"),
        _ => lower
            .strip_prefix("label#")
            .is_some_and(|rest| {
                rest.is_empty()
                    || rest
                        .trim_start_matches('-')
                        .chars()
                        .all(|c| c.is_ascii_digit())
            })
            .then_some("a label id the table does not have"),
    }
}

/// Label names, NUL-padded UTF-8.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("xtiond::LabelTable")]
pub struct LabelTable {
    /// Bumped whenever the daemon loads another model.
    pub version: u32,
    pub count: u32,
    pub names: [[u8; LABEL_LEN]; MAX_LABELS],
}

impl LabelTable {
    pub fn new(version: u32, names: &[String]) -> Self {
        let mut t = LabelTable {
            version,
            count: names.len().min(MAX_LABELS) as u32,
            names: [[0; LABEL_LEN]; MAX_LABELS],
        };
        for (slot, n) in t.names.iter_mut().zip(names) {
            put_str(slot, n);
        }
        t
    }
    pub fn names(&self) -> Vec<String> {
        self.names[..(self.count as usize).min(MAX_LABELS)]
            .iter()
            .map(|n| get_str(n))
            .collect()
    }
}

impl Message for LabelTable {
    const SPEC: PubSubSpec = PubSubSpec {
        what: SERVICE,
        buffer: 2,
        history: 1,
        borrowed: None,
        loaned: None,
        receive_buffer: None,
        per_client: 2,
    };
}

/// The daemon's end: [`MessagePublisher::publish`] a table, and
/// [`MessagePublisher::update_connections`] to serve it to subscribers that came later.
pub type LabelsPublisher = MessagePublisher<LabelTable>;
/// A client's end: [`MessageSubscriber::latest`] is the newest table received.
pub type LabelsSubscriber = MessageSubscriber<LabelTable>;
