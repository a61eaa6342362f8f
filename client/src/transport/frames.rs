//! The raw frame service: the grab thread writes each frame pair once into a loaned
//! shared-memory sample; any local process may subscribe without a copy.

use super::{
    client_node, event, node, open_error, port_error, publisher_error, receive_timeout,
    service_name, IpcError,
};
use crate::frame::RawFrame;
use crate::IpcConfig;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use std::mem::MaybeUninit;
use std::time::Duration;

pub const SERVICE: &str = "frames";

/// Alignment of frame payloads in shared memory. OpenNI2 drivers get the depth and colour
/// arrays as frame buffers (zero copy), and OpenNI2's own buffers are 16-byte aligned:
/// iceoryx2's default (the type's, 8) put the arrays at 8 mod 16. 64: a cache line. Clients
/// that open the service with the type's own alignment are compatible (iceoryx2 accepts a
/// smaller requirement than the service's).
pub const PAYLOAD_ALIGNMENT: usize = 64;

/// Open (or, for the daemon, create) `<prefix>/frames`: buffer `ipc.frame_buffer`, borrowed
/// samples one more, no history, safe overflow, one publisher.
fn frames_service(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
    create: bool,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, RawFrame, ()>,
    IpcError,
> {
    let n = cfg.frame_buffer.max(1);
    let alignment = payload_alignment(PAYLOAD_ALIGNMENT)?;
    let b = node
        .service_builder(&service_name(cfg, SERVICE)?)
        .publish_subscribe::<RawFrame>()
        .payload_alignment(alignment)
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(n)
        .history_size(0)
        .max_subscribers(cfg.max_subscribers)
        .max_nodes(super::node_slots(cfg.max_subscribers))
        .max_publishers(1)
        .subscriber_max_borrowed_samples(n + 1);
    if create {
        b.open_or_create().map_err(|e| open_error(cfg, SERVICE, e))
    } else {
        b.open().map_err(|e| open_error(cfg, SERVICE, e))
    }
}

fn payload_alignment(a: usize) -> Result<Alignment, IpcError> {
    Alignment::new(a).ok_or_else(|| IpcError::Setup {
        what: super::SetupItem::Alignment(a),
        message: "not a power of 2".into(),
    })
}

/// Samples a publisher may hold loaned at once on the copying path (one being filled, one
/// spare).
pub const COPY_LOANS: usize = 2;

/// The grab thread's end: loan, fill in place, send, notify.
pub struct FramePublisher {
    publisher: Publisher<ipc::Service, RawFrame, ()>,
    notifier: Notifier<ipc::Service>,
    _node: Node<ipc::Service>,
    sequence: u64,
}

/// A loaned, not yet sent frame sample. Its memory stays valid (and ours) until it is sent
/// or dropped (dropping returns it to the publisher unsent). Only the thread that owns the
/// publisher may hold it (iceoryx2's `ipc` samples are not `Send`), but its address may be
/// handed to other writers, such as OpenNI2 drivers (see `camera::zero_copy`).
pub struct FrameSlot {
    sample: SampleMutUninit<ipc::Service, MaybeUninit<RawFrame>, ()>,
    ptr: *mut RawFrame,
}

impl std::fmt::Debug for FrameSlot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FrameSlot({:p})", self.ptr)
    }
}

impl FrameSlot {
    /// Where the frame lives in shared memory.
    pub fn as_ptr(&self) -> *mut RawFrame {
        self.ptr
    }
}

impl FramePublisher {
    /// The publisher for the copying path ([`COPY_LOANS`] loans).
    pub fn create(cfg: &IpcConfig) -> Result<Self, IpcError> {
        Self::create_with_loans(cfg, COPY_LOANS)
    }

    /// A publisher that may hold `max_loans` samples loaned at once (the zero-copy path keeps
    /// a pool of them handed to the driver). Each one is a 1.5 MB chunk of the publisher's
    /// shared-memory segment.
    pub fn create_with_loans(cfg: &IpcConfig, max_loans: usize) -> Result<Self, IpcError> {
        let node = node(cfg, "xtiond-grab")?;
        let port = port_error(SERVICE);
        let publisher = frames_service(&node, cfg, true)?
            .publisher_builder()
            .set_degradation_handler(super::on_degradation(SERVICE))
            .max_loaned_samples(max_loans.max(1))
            .create()
            .map_err(publisher_error(cfg, SERVICE))?;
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

    /// Loan a sample to be filled in place (by us or by a driver) and sent with
    /// [`FramePublisher::send_slot`]. Fails when all loans are out.
    pub fn loan_slot(&mut self) -> Result<FrameSlot, IpcError> {
        let mut sample = self.publisher.loan_uninit().map_err(|e| IpcError::Port {
            service: SERVICE.into(),
            message: format!("loan: {e:?}"),
        })?;
        let ptr = sample.payload_mut().as_mut_ptr();
        Ok(FrameSlot { sample, ptr })
    }

    /// Send a filled slot: sets `header.sequence` (and the grab time if the filler left it
    /// 0), sends, notifies. Returns the sequence number.
    ///
    /// # Safety
    /// The slot's header and the valid part of its pixel arrays must have been written, and
    /// nothing may write its memory any more (no driver still holds it).
    pub unsafe fn send_slot(&mut self, slot: FrameSlot) -> Result<u64, IpcError> {
        let FrameSlot { sample, ptr } = slot;
        let seq = self.sequence;
        // SAFETY: `ptr` is the sample's payload, which we still own (not sent); only the
        // header is touched, through the raw pointer.
        unsafe {
            let h = std::ptr::addr_of_mut!((*ptr).header);
            (*h).sequence = seq;
            if (*h).grab_mono_ns == 0 {
                (*h).grab_mono_ns = crate::frame::mono_now_ns();
                (*h).grab_time_ns = crate::frame::wall_now_ns();
            }
        }
        // SAFETY: RawFrame is plain old data (integers and floats only), so every bit pattern
        // is a valid value; the shared-memory segment is zero-filled by the OS when created and
        // samples are only ever written with RawFrame values, so the memory is initialised;
        // the caller guarantees the frame was written.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| IpcError::Port {
            service: SERVICE.into(),
            message: format!("send: {e:?}"),
        })?;
        self.sequence += 1;
        let _ = self.notifier.notify();
        Ok(seq)
    }

    /// Loan a sample, let `fill` write the frame pair straight into shared memory, then send it
    /// (only if `fill` succeeded: a failed grab sends nothing). Returns `fill`'s result.
    pub fn publish_with<E>(
        &mut self,
        fill: impl FnOnce(&mut RawFrame) -> Result<(), E>,
    ) -> Result<Result<u64, E>, IpcError> {
        let slot = self.loan_slot()?;
        // SAFETY: RawFrame is plain old data and the sample memory initialised (see
        // `send_slot`); the slot is ours alone until sent, nobody else has its address.
        let frame: &mut RawFrame = unsafe { &mut *slot.as_ptr() };
        match fill(frame) {
            // SAFETY: `fill` has written the header and the valid pixels; nobody else writes.
            Ok(()) => Ok(Ok(unsafe { self.send_slot(slot) }?)),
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
        let node = if create {
            node(cfg, node_name)?
        } else {
            client_node(cfg, node_name, SERVICE)?
        };
        let port = port_error(SERVICE);
        let subscriber = frames_service(&node, cfg, create)?
            .subscriber_builder()
            .set_degradation_handler(super::on_degradation(SERVICE))
            .buffer_size(cfg.frame_buffer.max(1))
            .create()
            .map_err(super::subscriber_error(cfg, SERVICE, cfg.max_subscribers))?;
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
