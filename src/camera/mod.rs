//! Cameras: the `Camera` trait and its implementations.
//!
//! - [`openni`]: the safe layer over `openni2-sys` (context, devices, streams, frames,
//!   recorder), whose types own OpenNI2 handles and release them on drop.
//! - [`openni_camera`]: `Camera` for an OpenNI2 device (a real Xtion, the `Dummy` test driver, or an
//!   `.oni` file played by OpenNI2).
//! - [`fake`]: `Camera` for this project's own recording format (`recording`), the
//!   file-backed fake device used by tests and the demo.

pub mod fake;
pub mod openni;
pub mod openni_camera;
pub mod zero_copy;

use crate::config::fake_uri;

use xtiond_client::frame::{Intrinsics, RawFrame};

/// What a camera says about itself.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CameraInfo {
    /// Human-readable device name ("PrimeSense Carmine", "Dummy", "recording:table.xrec").
    pub name: String,
    /// The URI it was opened with (for a camera chosen by serial: the URI it was found at).
    pub uri: String,
    /// The device's serial number ("" when it reports none, or for a recording).
    pub serial: String,
    pub depth_width: u32,
    pub depth_height: u32,
    pub color_width: u32,
    pub color_height: u32,
    /// Nominal frame rate.
    pub fps: f32,
    pub intrinsics: Intrinsics,
    /// Whether depth is registered to colour.
    pub registered: bool,
}

/// Errors from any camera.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    // Neither is `#[from]`: that would also make it the error's source, and `{:#}` chains
    // would print its message twice.
    #[error("OpenNI2: {0}")]
    OpenNi(openni::OniError),
    #[error("recording: {0}")]
    Recording(crate::formats::recording::RecordingError),
    #[error("no frame within {0:?} (camera stalled)")]
    Timeout(std::time::Duration),
    #[error("camera disconnected: {0}")]
    Disconnected(String),
    #[error("end of recording")]
    EndOfStream,
    #[error("frame of {w}x{h} does not fit the {max_w}x{max_h} shared-memory frame")]
    TooLarge {
        w: u32,
        h: u32,
        max_w: usize,
        max_h: usize,
    },
    #[error("cannot open camera '{uri}': {reason}")]
    Open { uri: String, reason: String },
    /// A recording that cannot be played and will not heal by reopening it (a whole pass
    /// over it gave no intact frame): the daemon ends instead of retrying.
    #[error("cannot play '{uri}': {reason}")]
    Unplayable { uri: String, reason: String },
    /// The device is already open in this process and one of the two opens wants custom
    /// frame buffers: OpenNI2 keeps one allocator per sensor, so both would get the other's
    /// buffers (and could read them after they are gone).
    #[error(
        "camera '{0}' is already open in this process, and OpenNI2 shares frame-buffer \
         allocators between the streams of a sensor: open it once, or without zero copy"
    )]
    InUse(String),
}

impl From<openni::OniError> for CameraError {
    fn from(e: openni::OniError) -> Self {
        CameraError::OpenNi(e)
    }
}

impl From<crate::formats::recording::RecordingError> for CameraError {
    fn from(e: crate::formats::recording::RecordingError) -> Self {
        CameraError::Recording(e)
    }
}

/// What a camera has counted, since it was opened, of the frames its source produced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Source frames lost between grabs (e.g. OpenNI2 keeps only the newest frame).
    pub skipped: u64,
    /// Frames the source produced that were corrupt (bad CRC, undecodable, wrong format or
    /// size) and were skipped: counted, never delivered, and not a reason to reopen.
    pub corrupt: u64,
    /// Frames delivered with another timestamp than the source gave them, because theirs was
    /// not after the previous frame's (a recording with equal or decreasing timestamps is
    /// paced at its nominal rate).
    pub retimed: u64,
}

/// "Give me the next synchronised depth+colour frame pair."
///
/// `grab` writes the pair straight into `dst` (in the daemon, a loaned shared-memory sample),
/// filling `dst.header` (index, device timestamp, sizes, intrinsics, flags, copies) and the
/// valid part of the pixel arrays. It blocks until a pair is available or `timeout` passes.
pub trait Camera: Send {
    /// What the camera is and what it has counted so far.
    fn state(&self) -> &CameraState;
    fn grab(&mut self, dst: &mut RawFrame, timeout: std::time::Duration)
        -> Result<(), CameraError>;
    /// What the camera is: its URI, name, modes and intrinsics.
    fn info(&self) -> &CameraInfo {
        &self.state().info
    }
    /// What the camera has counted so far.
    fn counts(&self) -> FrameCounts {
        self.state().counts
    }
}

/// What every camera keeps about itself: what it is, and what it has counted since it was
/// opened.
#[derive(Debug, Clone)]
pub struct CameraState {
    pub info: CameraInfo,
    pub counts: FrameCounts,
}

impl CameraState {
    /// A camera just opened: nothing counted yet.
    pub fn new(info: CameraInfo) -> CameraState {
        CameraState {
            info,
            counts: FrameCounts::default(),
        }
    }
}

/// Open a camera by URI: a path ending in `.xrec` (optionally followed by `?` and faults to
/// inject, see [`fake`]) is played by the fake device, a path ending in `.oni` is played by
/// OpenNI2's file driver, anything else is an OpenNI2 device URI (`Dummy`, a USB URI) and the
/// empty string means the first device; with `opts.serial` set, the OpenNI2 device with that
/// serial number is opened whatever `uri` says.
pub fn open(uri: &str, opts: &crate::config::CameraConfig) -> Result<Box<dyn Camera>, CameraError> {
    if fake_uri(uri).is_some() {
        Ok(Box::new(fake::FakeCamera::open_uri(uri, opts)?))
    } else {
        Ok(Box::new(openni_camera::OpenNiCamera::open(uri, opts)?))
    }
}
