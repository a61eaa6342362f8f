//! The label table: the names behind `Object::label_id`, published once with history 1 so a
//! client that connects later still gets it.

use super::{
    get_str, latest, port_error, publisher_error, pubsub, put_str, subscriber_error,
    subscriber_slots, IpcError, PubSubSpec,
};
use crate::IpcConfig;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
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

const SPEC: PubSubSpec = PubSubSpec {
    what: SERVICE,
    buffer: 2,
    history: 1,
    borrowed: None,
    per_client: 2,
};

fn port(e: impl std::fmt::Debug) -> IpcError {
    port_error(SERVICE)(&e)
}

pub struct LabelsPublisher(Publisher<ipc::Service, LabelTable, ()>);

impl LabelsPublisher {
    pub fn create(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        Ok(LabelsPublisher(
            pubsub::<LabelTable>(node, cfg, &SPEC, true)?
                .publisher_builder()
                .set_degradation_handler(super::on_degradation(SERVICE))
                .create()
                .map_err(publisher_error(cfg, SERVICE))?,
        ))
    }
    pub fn publish(&self, table: &LabelTable) -> Result<(), IpcError> {
        self.0.send_copy(*table).map_err(port)?;
        Ok(())
    }
    /// Serve the history to subscribers that connected after the last publish.
    pub fn update_connections(&self) {
        let _ = self.0.update_connections();
    }
}

pub struct LabelsSubscriber(Subscriber<ipc::Service, LabelTable, ()>);

impl LabelsSubscriber {
    pub fn open(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        Ok(LabelsSubscriber(
            pubsub::<LabelTable>(node, cfg, &SPEC, false)?
                .subscriber_builder()
                .create()
                .map_err(subscriber_error(
                    cfg,
                    SERVICE,
                    subscriber_slots(cfg, SPEC.per_client),
                ))?,
        ))
    }
    /// The newest table received, if any.
    pub fn latest(&self) -> Result<Option<LabelTable>, IpcError> {
        latest(&self.0, SERVICE)
    }
}
