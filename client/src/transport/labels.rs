//! The label table: the names behind `Object::label_id`, published once with history 1 so a
//! client that connects later still gets it.

use super::{get_str, latest, port_error, publisher_error, pubsub, put_str, IpcError, PubSubSpec};
use crate::IpcConfig;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

pub const SERVICE: &str = "labels";
pub const MAX_LABELS: usize = 64;
pub const LABEL_LEN: usize = 48;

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
                .map_err(port)?,
        ))
    }
    /// The newest table received, if any.
    pub fn latest(&self) -> Result<Option<LabelTable>, IpcError> {
        latest(&self.0, SERVICE)
    }
}
