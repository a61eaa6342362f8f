//! The organized input, full resolution: a depth frame (its points as the frame's view
//! back-projected them, [`crate::pipeline::FrameView`]) or an organized cloud. One [`Pixels`] implementation per kind of input, so that
//! the per-pixel loops of the stages are compiled for each (no dispatch per pixel).

use crate::geometry::{vec3, Rays};

/// The input of one frame.
#[derive(Clone, Copy)]
pub(crate) enum Source<'a> {
    Depth(DepthPixels<'a>),
    Cloud(CloudPixels<'a>),
}

impl Source<'_> {
    pub(crate) fn size(&self) -> (usize, usize) {
        match self {
            Source::Depth(d) => d.size(),
            Source::Cloud(c) => c.size(),
        }
    }
}

/// Pixel access.
pub(crate) trait Pixels: Copy {
    fn size(&self) -> (usize, usize);
    /// The point at pixel (u, v), if valid.
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]>;
    /// The colour of pixel `i` (row-major); black without colour.
    fn color(&self, i: usize) -> [u8; 3];
    /// True when the input has a colour image.
    fn has_color(&self) -> bool;
    /// The focal length in pixels (sizes in metres from sizes in pixels).
    fn focal(&self) -> f32;
}

/// A depth frame's points (`[NaN; 3]` without depth), optional RGB888, and its ray tables.
#[derive(Clone, Copy)]
pub(crate) struct DepthPixels<'a> {
    pub points: &'a [[f32; 3]],
    pub color: Option<&'a [u8]>,
    pub width: usize,
    pub height: usize,
    pub rays: &'a Rays,
}

impl Pixels for DepthPixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    #[inline(always)]
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]> {
        let p = self.points[v * self.width + u];
        (!p[2].is_nan()).then_some(p)
    }

    #[inline(always)]
    fn color(&self, i: usize) -> [u8; 3] {
        match self.color {
            Some(c) => [c[3 * i], c[3 * i + 1], c[3 * i + 2]],
            None => [0, 0, 0],
        }
    }

    fn has_color(&self) -> bool {
        self.color.is_some()
    }

    fn focal(&self) -> f32 {
        // the ray tables step by 1/fx per column
        match (self.rays.x.first(), self.rays.x.get(1)) {
            (Some(a), Some(b)) if b > a => 1.0 / (b - a),
            _ => 525.0 * self.width as f32 / 640.0,
        }
    }
}

/// An organized cloud (metres; invalid points have a non-finite coordinate or z = 0; z may be
/// negative, for clouds stored z-negative).
#[derive(Clone, Copy)]
pub(crate) struct CloudPixels<'a> {
    pub points: &'a [[f32; 3]],
    pub colors: &'a [[u8; 3]],
    pub width: usize,
    pub height: usize,
}

impl Pixels for CloudPixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    #[inline(always)]
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]> {
        let p = self.points[v * self.width + u];
        (vec3::is_finite(p) && p[2] != 0.0).then_some(p)
    }

    #[inline(always)]
    fn color(&self, i: usize) -> [u8; 3] {
        self.colors.get(i).copied().unwrap_or([0, 0, 0])
    }

    fn has_color(&self) -> bool {
        self.colors.len() == self.width * self.height && self.width * self.height > 0
    }

    fn focal(&self) -> f32 {
        // an organized cloud carries no intrinsics: the Kinect-class nominal value
        525.0 * self.width as f32 / 640.0
    }
}
