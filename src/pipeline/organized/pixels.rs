//! The organized input, full resolution: a depth frame (its points as the frame's view
//! back-projected them, [`crate::pipeline::FrameView`]) or an organized cloud. One [`Pixels`] implementation per kind of input, so that
//! the per-pixel loops of the stages are compiled for each (no dispatch per pixel).

use crate::geometry::vec3;
use crate::pipeline::FrameView;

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
    /// The point at pixel (u, v) without a validity test: where the pixel is invalid, its
    /// depth is NaN or one of its coordinates is not finite, so it fails every test against
    /// finite bounds (a crop box) that a valid point may pass.
    fn probe(&self, u: usize, v: usize) -> [f32; 3];
    /// The colour of pixel `i` (row-major); black without colour.
    fn color(&self, i: usize) -> [u8; 3];
    /// True when the input has a colour image.
    fn has_color(&self) -> bool;
    /// The focal length in pixels (sizes in metres from sizes in pixels).
    fn focal(&self) -> f32;
}

/// A depth frame's view: its points (NaN without depth), optional RGB888, its ray tables.
#[derive(Clone, Copy)]
pub(crate) struct DepthPixels<'a> {
    pub view: FrameView<'a>,
}

impl Pixels for DepthPixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.view.width() as usize, self.view.height() as usize)
    }

    #[inline(always)]
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]> {
        let i = v * self.view.width() as usize + u;
        self.view.valid(i).then(|| self.view.point(i))
    }

    #[inline(always)]
    fn probe(&self, u: usize, v: usize) -> [f32; 3] {
        // the view's points are NaN without depth
        self.view.point(v * self.view.width() as usize + u)
    }

    #[inline(always)]
    fn color(&self, i: usize) -> [u8; 3] {
        self.view.color_at(i)
    }

    fn has_color(&self) -> bool {
        self.view.color().is_some()
    }

    fn focal(&self) -> f32 {
        // the ray tables step by 1/fx per column
        let x = &self.view.rays().x;
        match (x.first(), x.get(1)) {
            (Some(a), Some(b)) if b > a => 1.0 / (b - a),
            _ => 525.0 * self.view.width() as f32 / 640.0,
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
    fn probe(&self, u: usize, v: usize) -> [f32; 3] {
        let p = self.points[v * self.width + u];
        // z = 0 marks an invalid point too
        if p[2] == 0.0 {
            [p[0], p[1], f32::NAN]
        } else {
            p
        }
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
