//! Sensor kinds, pixel formats and video modes.

use super::sys;
use std::ffi::c_int;

/// Sensor kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SensorType {
    Depth,
    Color,
    Ir,
}

impl SensorType {
    pub(super) fn raw(self) -> sys::OniSensorType {
        match self {
            SensorType::Depth => sys::OniSensorType_ONI_SENSOR_DEPTH,
            SensorType::Color => sys::OniSensorType_ONI_SENSOR_COLOR,
            SensorType::Ir => sys::OniSensorType_ONI_SENSOR_IR,
        }
    }

    pub(super) fn from_raw(t: sys::OniSensorType) -> Option<Self> {
        match t {
            sys::OniSensorType_ONI_SENSOR_DEPTH => Some(SensorType::Depth),
            sys::OniSensorType_ONI_SENSOR_COLOR => Some(SensorType::Color),
            sys::OniSensorType_ONI_SENSOR_IR => Some(SensorType::Ir),
            _ => None,
        }
    }
}

/// Pixel formats this layer knows by name (others are kept as `Other(raw)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    Depth1Mm,
    Depth100Um,
    Shift9_2,
    Shift9_3,
    Rgb888,
    Yuv422,
    Gray8,
    Gray16,
    Jpeg,
    Yuyv,
    Other(u32),
}

impl PixelFormat {
    pub(super) fn from_raw(f: sys::OniPixelFormat) -> Self {
        match f {
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_1_MM => PixelFormat::Depth1Mm,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_100_UM => PixelFormat::Depth100Um,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_2 => PixelFormat::Shift9_2,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_3 => PixelFormat::Shift9_3,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_RGB888 => PixelFormat::Rgb888,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUV422 => PixelFormat::Yuv422,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY8 => PixelFormat::Gray8,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY16 => PixelFormat::Gray16,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_JPEG => PixelFormat::Jpeg,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUYV => PixelFormat::Yuyv,
            other => PixelFormat::Other(other),
        }
    }

    pub(super) fn raw(self) -> sys::OniPixelFormat {
        match self {
            PixelFormat::Depth1Mm => sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_1_MM,
            PixelFormat::Depth100Um => sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_100_UM,
            PixelFormat::Shift9_2 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_2,
            PixelFormat::Shift9_3 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_3,
            PixelFormat::Rgb888 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_RGB888,
            PixelFormat::Yuv422 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUV422,
            PixelFormat::Gray8 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY8,
            PixelFormat::Gray16 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY16,
            PixelFormat::Jpeg => sys::OniPixelFormat_ONI_PIXEL_FORMAT_JPEG,
            PixelFormat::Yuyv => sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUYV,
            PixelFormat::Other(r) => r,
        }
    }

    /// Bytes per pixel for fixed-size formats.
    pub fn bytes_per_pixel(self) -> Option<usize> {
        match self {
            PixelFormat::Depth1Mm
            | PixelFormat::Depth100Um
            | PixelFormat::Shift9_2
            | PixelFormat::Shift9_3
            | PixelFormat::Gray16 => Some(2),
            PixelFormat::Rgb888 => Some(3),
            PixelFormat::Gray8 => Some(1),
            PixelFormat::Yuv422 | PixelFormat::Yuyv => Some(2),
            PixelFormat::Jpeg | PixelFormat::Other(_) => None,
        }
    }
}

/// A video mode: pixel format, resolution, frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct VideoMode {
    pub format: PixelFormat,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
}

impl VideoMode {
    pub(super) fn from_raw(m: &sys::OniVideoMode) -> Self {
        VideoMode {
            format: PixelFormat::from_raw(m.pixelFormat),
            width: m.resolutionX.max(0) as u32,
            height: m.resolutionY.max(0) as u32,
            fps: m.fps.max(0) as u32,
        }
    }

    pub(super) fn raw(&self) -> sys::OniVideoMode {
        sys::OniVideoMode {
            pixelFormat: self.format.raw(),
            resolutionX: self.width as c_int,
            resolutionY: self.height as c_int,
            fps: self.fps as c_int,
        }
    }

    /// The mode among `modes` closest to `want`: the same pixel format first (required when
    /// any mode has it), then the smallest resolution difference, then the closest frame rate.
    pub fn closest(modes: &[VideoMode], want: &VideoMode) -> Option<VideoMode> {
        let same_format: Vec<&VideoMode> =
            modes.iter().filter(|m| m.format == want.format).collect();
        let pool: Vec<&VideoMode> = if same_format.is_empty() {
            modes.iter().collect()
        } else {
            same_format
        };
        pool.into_iter()
            .min_by_key(|m| {
                let dres = (m.width as i64 - want.width as i64).abs()
                    + (m.height as i64 - want.height as i64).abs();
                let dfps = (m.fps as i64 - want.fps as i64).abs();
                (dres, dfps)
            })
            .copied()
    }
}

impl std::fmt::Display for VideoMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}x{}@{} {:?}",
            self.width, self.height, self.fps, self.format
        )
    }
}

/// # Safety
/// `info` must be null or point to a valid `OniSensorInfo`.
pub(super) unsafe fn modes_of(info: *const sys::OniSensorInfo) -> Vec<VideoMode> {
    if info.is_null() {
        return Vec::new();
    }
    // SAFETY: guaranteed by the caller.
    let info = unsafe { &*info };
    if info.pSupportedVideoModes.is_null() || info.numSupportedVideoModes <= 0 {
        return Vec::new();
    }
    // SAFETY: OpenNI2 gives `numSupportedVideoModes` modes at `pSupportedVideoModes`.
    let modes = unsafe {
        std::slice::from_raw_parts(
            info.pSupportedVideoModes,
            info.numSupportedVideoModes as usize,
        )
    };
    modes.iter().map(VideoMode::from_raw).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(format: PixelFormat, width: u32, height: u32, fps: u32) -> VideoMode {
        VideoMode {
            format,
            width,
            height,
            fps,
        }
    }

    #[test]
    fn closest_mode_prefers_format_then_resolution_then_fps() {
        use PixelFormat::*;
        let modes = [
            m(Depth100Um, 640, 480, 30),
            m(Depth1Mm, 320, 240, 30),
            m(Depth1Mm, 640, 480, 60),
            m(Depth1Mm, 640, 480, 25),
            m(Depth1Mm, 1280, 1024, 30),
        ];
        let want = m(Depth1Mm, 640, 480, 30);
        assert_eq!(
            VideoMode::closest(&modes, &want),
            Some(m(Depth1Mm, 640, 480, 25))
        );
        // The Dummy driver's single mode.
        let dummy = [m(Depth1Mm, 320, 240, 30)];
        assert_eq!(VideoMode::closest(&dummy, &want), Some(dummy[0]));
        // No mode in the wanted format: the closest of the others (the caller checks format).
        let yuv = [m(Yuv422, 320, 240, 30), m(Yuv422, 640, 480, 30)];
        assert_eq!(
            VideoMode::closest(&yuv, &m(Rgb888, 640, 480, 30)),
            Some(yuv[1])
        );
        assert_eq!(VideoMode::closest(&[], &want), None);
    }

    #[test]
    fn pixel_format_round_trips_through_raw() {
        for f in [
            PixelFormat::Depth1Mm,
            PixelFormat::Depth100Um,
            PixelFormat::Rgb888,
            PixelFormat::Yuv422,
            PixelFormat::Gray16,
            PixelFormat::Other(999),
        ] {
            assert_eq!(PixelFormat::from_raw(f.raw()), f);
        }
        assert_eq!(PixelFormat::Depth1Mm.bytes_per_pixel(), Some(2));
        assert_eq!(PixelFormat::Rgb888.bytes_per_pixel(), Some(3));
        assert_eq!(PixelFormat::Jpeg.bytes_per_pixel(), None);
    }
}
