//! The raw frame service: the grab thread writes each frame pair once into a loaned
//! shared-memory sample; any local process may subscribe without a copy.

use super::{event, node, port_error, pubsub, receive_timeout, IpcError, PubSubSpec};
use crate::config::IpcConfig;
use crate::frame::RawFrame;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::time::Duration;

pub const SERVICE: &str = "frames";

fn spec(cfg: &IpcConfig) -> PubSubSpec {
    let n = cfg.frame_buffer.max(1);
    PubSubSpec {
        what: SERVICE,
        buffer: n,
        history: 0,
        borrowed: Some(n + 1),
    }
}

/// The grab thread's end: loan, fill in place, send, notify.
pub struct FramePublisher {
    publisher: Publisher<ipc::Service, RawFrame, ()>,
    notifier: Notifier<ipc::Service>,
    _node: Node<ipc::Service>,
    sequence: u64,
}

impl FramePublisher {
    pub fn create(cfg: &IpcConfig) -> Result<Self, IpcError> {
        let node = node(cfg, "xtiond-grab")?;
        let port = port_error(SERVICE);
        let publisher = pubsub::<RawFrame>(&node, cfg, &spec(cfg), true)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| port(&e))?;
        let notifier = event(&node, cfg, SERVICE, true)?
            .notifier_builder()
            .create()
            .map_err(|e| port(&e))?;
        Ok(FramePublisher {
            publisher,
            notifier,
            _node: node,
            sequence: 0,
        })
    }

    /// Loan a sample, let `fill` write the frame pair straight into shared memory, then send it
    /// (only if `fill` succeeded: a failed grab sends nothing). Returns `fill`'s result.
    pub fn publish_with<E>(
        &mut self,
        fill: impl FnOnce(&mut RawFrame) -> Result<(), E>,
    ) -> Result<Result<u64, E>, IpcError> {
        let mut sample = self.publisher.loan_uninit().map_err(|e| IpcError::Port {
            service: SERVICE.into(),
            message: format!("loan: {e:?}"),
        })?;
        // SAFETY: RawFrame is plain old data (integers and floats only), so every bit pattern is a
        // valid value; the shared-memory segment is zero-filled by the OS when created and samples
        // are only ever written with RawFrame values, so the memory is initialised.
        let frame: &mut RawFrame = unsafe { &mut *sample.payload_mut().as_mut_ptr() };
        match fill(frame) {
            Ok(()) => {
                frame.header.sequence = self.sequence;
                if frame.header.grab_mono_ns == 0 {
                    frame.header.grab_mono_ns = crate::frame::mono_now_ns();
                    frame.header.grab_time_ns = crate::frame::wall_now_ns();
                }
                let seq = self.sequence;
                self.sequence += 1;
                // SAFETY: see above; `fill` has written the header and the valid pixels.
                let sample = unsafe { sample.assume_init() };
                sample.send().map_err(|e| IpcError::Port {
                    service: SERVICE.into(),
                    message: format!("send: {e:?}"),
                })?;
                let _ = self.notifier.notify();
                Ok(Ok(seq))
            }
            Err(e) => Ok(Err(e)),
        }
    }

    /// Frames published so far.
    pub fn published(&self) -> u64 {
        self.sequence
    }
}

/// A frame subscriber: waits for the "frame published" event and hands out samples in place.
pub struct FrameSubscriber {
    subscriber: Subscriber<ipc::Service, RawFrame, ()>,
    listener: Listener<ipc::Service>,
    _node: Node<ipc::Service>,
}

impl FrameSubscriber {
    /// Open the frames service of a running daemon (or of the grab thread in this process).
    pub fn open(cfg: &IpcConfig, node_name: &str) -> Result<Self, IpcError> {
        Self::open_impl(cfg, node_name, false)
    }

    /// Open or create (the daemon's pipeline thread may start before the grab thread).
    pub fn open_or_create(cfg: &IpcConfig, node_name: &str) -> Result<Self, IpcError> {
        Self::open_impl(cfg, node_name, true)
    }

    fn open_impl(cfg: &IpcConfig, node_name: &str, create: bool) -> Result<Self, IpcError> {
        let node = node(cfg, node_name)?;
        let port = port_error(SERVICE);
        let subscriber = pubsub::<RawFrame>(&node, cfg, &spec(cfg), create)?
            .subscriber_builder()
            .buffer_size(cfg.frame_buffer.max(1))
            .create()
            .map_err(|e| port(&e))?;
        let listener = event(&node, cfg, SERVICE, create)?
            .listener_builder()
            .create()
            .map_err(|e| port(&e))?;
        Ok(FrameSubscriber {
            subscriber,
            listener,
            _node: node,
        })
    }

    /// The next frame already received, without waiting.
    pub fn try_receive(&self) -> Result<Option<Sample<ipc::Service, RawFrame, ()>>, IpcError> {
        self.subscriber.receive().map_err(|e| IpcError::Port {
            service: SERVICE.into(),
            message: format!("receive: {e:?}"),
        })
    }

    /// The next frame, waiting up to `timeout` for one to be published.
    pub fn receive_timeout(
        &self,
        timeout: Duration,
    ) -> Result<Option<Sample<ipc::Service, RawFrame, ()>>, IpcError> {
        receive_timeout(&self.listener, SERVICE, timeout, || self.try_receive())
    }
}
