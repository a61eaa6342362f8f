//! `Camera` for a recording (fake device).
use super::{Camera, CameraError, CameraInfo};
use crate::frame::RawFrame;

pub struct FakeCamera {
    info: CameraInfo,
}

impl FakeCamera {
    pub fn open(
        path: &std::path::Path,
        _opts: &crate::config::CameraConfig,
    ) -> Result<Self, CameraError> {
        Err(CameraError::Open {
            uri: path.display().to_string(),
            reason: "not implemented".into(),
        })
    }
}

impl Camera for FakeCamera {
    fn info(&self) -> &CameraInfo {
        &self.info
    }
    fn grab(&mut self, _dst: &mut RawFrame, _t: std::time::Duration) -> Result<(), CameraError> {
        Err(CameraError::EndOfStream)
    }
}
