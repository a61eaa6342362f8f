//! `Camera` for an OpenNI2 device.
use super::{Camera, CameraError, CameraInfo};
use crate::frame::RawFrame;

pub struct OpenNiCamera {
    info: CameraInfo,
}

impl OpenNiCamera {
    pub fn open(uri: &str, _opts: &crate::config::CameraConfig) -> Result<Self, CameraError> {
        Err(CameraError::Open {
            uri: uri.into(),
            reason: "not implemented".into(),
        })
    }
}

impl Camera for OpenNiCamera {
    fn info(&self) -> &CameraInfo {
        &self.info
    }
    fn grab(&mut self, _dst: &mut RawFrame, _t: std::time::Duration) -> Result<(), CameraError> {
        Err(CameraError::EndOfStream)
    }
}
