//! One publish-subscribe channel per message type: a message type names its service and how
//! the service is sized ([`Message::SPEC`]), and [`MessagePublisher`] / [`MessageSubscriber`]
//! are both of its ends, for every such type (labels, status, detections), so the daemon and a
//! client open a service the same way and report its errors alike.

use super::{
    latest, port_error, publisher_error, pubsub, subscriber_error, subscriber_slots, IpcError,
    PubSubSpec,
};
use crate::IpcConfig;
use iceoryx2::node::NodeView;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

/// A message the daemon publishes on a service of its own.
pub trait Message: std::fmt::Debug + ZeroCopySend + IceoryxSend + Copy + 'static {
    /// The service's name under the prefix and its sizes.
    const SPEC: PubSubSpec;
}

fn port<M: Message>(e: impl std::fmt::Debug) -> IpcError {
    port_error(M::SPEC.what)(&e)
}

/// The daemon's end of `M`'s service (it creates the service).
pub struct MessagePublisher<M: Message>(Publisher<ipc::Service, M, ()>);

impl<M: Message> MessagePublisher<M> {
    pub fn create(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        let spec = &M::SPEC;
        let service = pubsub::<M>(node, cfg, spec, true)?;
        let mut b = service
            .publisher_builder()
            .set_degradation_handler(super::on_degradation(spec.what));
        if let Some(n) = spec.loaned {
            b = b.max_loaned_samples(n);
        }
        Ok(MessagePublisher(
            b.create().map_err(publisher_error(cfg, spec.what))?,
        ))
    }

    /// Publish a copy of `m`.
    pub fn publish(&self, m: &M) -> Result<(), IpcError> {
        self.0.send_copy(*m).map_err(port::<M>)?;
        Ok(())
    }

    /// Publish `init` after `fill` has written into it in place, in the shared memory.
    pub fn publish_in_place(&self, init: M, fill: impl FnOnce(&mut M)) -> Result<(), IpcError> {
        let sample = self.0.loan_uninit().map_err(port::<M>)?;
        let mut sample = sample.write_payload(init);
        fill(sample.payload_mut());
        sample.send().map_err(port::<M>)?;
        Ok(())
    }

    /// Serve the history to subscribers that connected after the last publish.
    pub fn update_connections(&self) {
        let _ = self.0.update_connections();
    }
}

/// A client's end of `M`'s service (it opens, never creates, the service).
pub struct MessageSubscriber<M: Message> {
    port: Subscriber<ipc::Service, M, ()>,
    service: PubSubFactory<ipc::Service, M, ()>,
}

impl<M: Message> MessageSubscriber<M> {
    pub fn open(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        let spec = &M::SPEC;
        let service = pubsub::<M>(node, cfg, spec, false)?;
        let mut b = service.subscriber_builder();
        if let Some(n) = spec.receive_buffer {
            b = b.buffer_size(n);
        }
        let port = b.create().map_err(subscriber_error(
            cfg,
            spec.what,
            subscriber_slots(cfg, spec.per_client),
        ))?;
        Ok(MessageSubscriber { port, service })
    }

    /// The next message received, if one is waiting.
    pub fn try_receive(&self) -> Result<Option<Sample<ipc::Service, M, ()>>, IpcError> {
        self.port.receive().map_err(port::<M>)
    }

    /// The newest message received, if any (the older ones are passed over).
    pub fn latest(&self) -> Result<Option<M>, IpcError> {
        latest(&self.port, M::SPEC.what)
    }

    /// Whether a live process publishes on the service. After a SIGKILL the dead daemon's
    /// publisher stays registered (until a new daemon, or anyone, cleans up after it);
    /// iceoryx2 can tell that its node is dead.
    pub fn publisher(&self) -> PublisherLiveness {
        let mut nodes = Vec::new();
        self.service.dynamic_config().list_publishers(|p| {
            nodes.push(p.node_id);
            CallbackProgression::Continue
        });
        if nodes.is_empty() {
            return PublisherLiveness::None;
        }
        let mut dead = 0;
        let listed = self.service.nodes(|state| {
            if let NodeState::Dead(view) = &state {
                if nodes.contains(view.id()) {
                    dead += 1;
                }
            }
            CallbackProgression::Continue
        });
        if listed.is_ok() && dead == nodes.len() {
            PublisherLiveness::Dead
        } else {
            PublisherLiveness::Alive
        }
    }
}

/// See [`MessageSubscriber::publisher`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PublisherLiveness {
    /// A publisher whose process is alive (or whose state cannot be read).
    Alive,
    /// Publishers are registered, and every one of their processes is dead.
    Dead,
    /// No publisher is registered (the daemon withdrew its services).
    None,
}
