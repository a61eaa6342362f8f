//! The detections service: one message per processed frame, what robot controllers read.
//! Layout documented field by field in `docs/ipc.md`.

pub use super::channel::PublisherLiveness;
use super::channel::{Message, MessagePublisher, MessageSubscriber};
use super::{event, port_error, receive_timeout, IpcError, PubSubSpec};
use crate::IpcConfig;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::time::Duration;

pub const SERVICE: &str = "detections";
/// Objects carried per message at most; more are counted in `Detections::truncated`.
pub const MAX_OBJECTS: usize = 64;

/// `label_id` of an object whose classifier was not confident enough ("unclassified").
pub const LABEL_UNCLASSIFIED: i32 = -1;
/// `label_id` of an object that is none of the objects the model knows (the model's
/// unknown-object hypothesis is sure enough), or of every object when the daemon runs without a
/// classifier model ("unknown").
pub const LABEL_UNKNOWN: i32 = -2;

/// The layout of [`Detections`] this crate reads and writes, also in its iceoryx2 type name
/// ([`TYPE_NAME`]): a client built for another layout cannot open the service (the daemon's
/// iceoryx2 refuses it, [`crate::transport::IpcError::Incompatible`]), and `layout` lets a
/// reader of raw shared memory check too. History: 1 = camera frame only; 2 = output frames,
/// `p_unknown`.
pub const LAYOUT_VERSION: u32 = 2;
/// The iceoryx2 type name of [`Detections`], with its layout version.
pub const TYPE_NAME: &str = "xtiond::Detections.v2";

/// `frame` of a message whose numbers are in the camera's optical frame.
pub const FRAME_CAMERA: u32 = 0;
/// ... in the table frame (z up from the support plane, see docs/ipc.md).
pub const FRAME_TABLE: u32 = 1;
/// ... in the robot's base frame (`output.base_from_camera`).
pub const FRAME_BASE: u32 = 2;

/// The name of a frame id: "camera", "table", "base", or "frame#N".
pub fn frame_name(id: u32) -> String {
    match id {
        FRAME_CAMERA => "camera".into(),
        FRAME_TABLE => "table".into(),
        FRAME_BASE => "base".into(),
        n => format!("frame#{n}"),
    }
}

/// The row-major 3×4 identity `[R | t]`.
pub const IDENTITY_3X4: [f32; 12] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// One object on the work surface, in the message's `frame` (metres, radians).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct Object {
    /// Stable across frames while the object is tracked.
    pub track_id: u32,
    /// Index into the label table (`<prefix>/labels`), or LABEL_UNCLASSIFIED / LABEL_UNKNOWN.
    pub label_id: i32,
    /// Probability of `label_id` after fusing `passes` observations (0 when unknown).
    pub probability: f32,
    /// Probability that the object is none of the known classes (0 until the daemon
    /// estimates it).
    pub p_unknown: f32,
    /// Frames in which this track was observed.
    pub passes: u32,
    /// Filtered centroid, metres.
    pub position: [f32; 3],
    /// Filtered yaw, radians (0 when no view matched): camera frame, about the support-plane
    /// normal from the camera's x axis projected onto the plane; table and base frames, about
    /// their z axis from their x axis.
    pub yaw: f32,
    /// Box extents along the object's principal axes (length, width, height), metres.
    pub extents: [f32; 3],
    /// Axis-aligned bounding box in the message's frame, metres.
    pub box_min: [f32; 3],
    pub box_max: [f32; 3],
    /// Points of the cluster after the voxel grid.
    pub points: u32,
    /// Image pixels of the cluster.
    pub pixels: u32,
}

/// One processed frame's detections.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("xtiond::Detections.v2")]
pub struct Detections {
    /// [`LAYOUT_VERSION`] of the publisher.
    pub layout: u32,
    /// The frame the positions, boxes and yaws are in: FRAME_CAMERA, FRAME_TABLE, FRAME_BASE.
    pub frame: u32,
    /// Source frame index (device or recording).
    pub frame_index: u64,
    /// The daemon's frame sequence number (gaps = frames the pipeline dropped, counted in status).
    pub sequence: u64,
    /// Device timestamp of the depth frame, µs.
    pub device_timestamp_us: u64,
    /// Wall clock when the frame pair was grabbed, ns since the epoch.
    pub grab_time_ns: u64,
    /// Wall clock when this message was published, ns since the epoch.
    pub publish_time_ns: u64,
    /// Grab → publish latency on the monotonic clock, µs.
    pub latency_us: u32,
    /// Valid entries in `objects`.
    pub num_objects: u32,
    /// Objects found beyond MAX_OBJECTS (not carried).
    pub truncated: u32,
    /// Version of the label table the label ids refer to.
    pub labels_version: u32,
    /// Support plane a·x + b·y + c·z + d = 0, camera frame (all zero when none was found).
    pub plane: [f32; 4],
    /// The camera→`frame` transform used, row-major 3×4 `[R | t]`: p_frame = R·p_camera + t
    /// (the identity in the camera frame). Camera coordinates are Rᵀ·(p − t).
    pub output_from_camera: [f32; 12],
    /// 1 when the table frame was asked for but this frame has no support plane: the numbers
    /// are then in the camera frame (`frame` = FRAME_CAMERA, the identity transform), never
    /// an older frame's table.
    pub no_plane: u32,
    pub _pad: u32,
    pub objects: [Object; MAX_OBJECTS],
}

impl Default for Detections {
    fn default() -> Self {
        Detections {
            layout: LAYOUT_VERSION,
            frame: FRAME_CAMERA,
            frame_index: 0,
            sequence: 0,
            device_timestamp_us: 0,
            grab_time_ns: 0,
            publish_time_ns: 0,
            latency_us: 0,
            num_objects: 0,
            truncated: 0,
            labels_version: 0,
            plane: [0.0; 4],
            output_from_camera: IDENTITY_3X4,
            no_plane: 0,
            _pad: 0,
            objects: [Object::default(); MAX_OBJECTS],
        }
    }
}

impl Detections {
    /// The valid objects.
    pub fn objects(&self) -> &[Object] {
        &self.objects[..(self.num_objects as usize).min(MAX_OBJECTS)]
    }
}

impl Message for Detections {
    const SPEC: PubSubSpec = PubSubSpec {
        what: SERVICE,
        buffer: 64,
        history: 1,
        borrowed: None,
        loaned: Some(2),
        receive_buffer: Some(64),
        per_client: 1,
    };
}

fn port(e: impl std::fmt::Debug) -> IpcError {
    port_error(SERVICE)(&e)
}

/// The pipeline thread's end: the message, and an event that wakes waiting clients.
pub struct DetectionsPublisher {
    publisher: MessagePublisher<Detections>,
    notifier: Notifier<ipc::Service>,
}

impl DetectionsPublisher {
    /// Ports on the caller's node (the pipeline thread's).
    pub fn create(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        let publisher = MessagePublisher::create(node, cfg)?;
        let notifier = event(node, cfg, SERVICE, true)?
            .notifier_builder()
            .create()
            .map_err(port)?;
        Ok(DetectionsPublisher {
            publisher,
            notifier,
        })
    }

    /// Fill a loaned message in place and publish it; `publish_time_ns` is set here.
    pub fn publish(&self, fill: impl FnOnce(&mut Detections)) -> Result<(), IpcError> {
        self.publisher
            .publish_in_place(Detections::default(), |d| {
                fill(d);
                d.publish_time_ns = crate::frame::wall_now_ns();
            })?;
        let _ = self.notifier.notify();
        Ok(())
    }
}

/// A detections subscriber with a blocking wait (event service).
pub struct DetectionsSubscriber {
    subscriber: MessageSubscriber<Detections>,
    listener: Listener<ipc::Service>,
}

impl DetectionsSubscriber {
    pub fn open(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        let subscriber = MessageSubscriber::open(node, cfg)?;
        let listener = event(node, cfg, SERVICE, false)?
            .listener_builder()
            .create()
            .map_err(port)?;
        Ok(DetectionsSubscriber {
            subscriber,
            listener,
        })
    }

    pub fn try_receive(&self) -> Result<Option<Sample<ipc::Service, Detections, ()>>, IpcError> {
        self.subscriber.try_receive()
    }

    /// The next message, waiting up to `timeout`.
    pub fn receive_timeout(
        &self,
        timeout: Duration,
    ) -> Result<Option<Sample<ipc::Service, Detections, ()>>, IpcError> {
        receive_timeout(&self.listener, SERVICE, timeout, || self.try_receive())
    }

    /// Wait up to `timeout` for the daemon's "detections were published" event (or a signal);
    /// then [`DetectionsSubscriber::try_receive`] until it returns nothing.
    pub fn wait_notified(&self, timeout: Duration) -> Result<(), IpcError> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(port(e)),
        }
    }

    /// Whether a live process publishes the detections (see
    /// [`MessageSubscriber::publisher`]).
    pub fn publisher(&self) -> PublisherLiveness {
        self.subscriber.publisher()
    }
}
