//! One checked view of a depth + colour frame, built once per frame and handed to every stage
//! that reads the frame (the segmenter, the classification cloud, the drawing): its size, its
//! intrinsics (all-zero header intrinsics: the nominal Kinect-class VGA values), the ray tables,
//! the depth, the colour (only when the header says it has one of the depth image's size) and
//! every pixel's 3-D point.
//!
//! Every pixel is back-projected here, once a frame (`x = (u − cx)/fx · z` through
//! [`Rays`]): the stages read [`FrameView::point`] by pixel index and never back-project
//! themselves, so a pixel has the same position in every stage. A pixel without depth has the
//! point `[NaN; 3]` (the convention of organized clouds). The points are kept as three
//! coordinate columns, which the back-projection fills several pixels at a time (an AVX2
//! build of the same code when the CPU has it: the same arithmetic, the same bits).

use crate::geometry::{BadIntrinsics, Rays};
use xtiond_client::frame::{flags, FrameHeader, Intrinsics, RawFrame, MAX_HEIGHT, MAX_WIDTH};

/// A frame that cannot be viewed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ViewError {
    #[error("depth size {width}x{height} outside 1x1..={MAX_WIDTH}x{MAX_HEIGHT}")]
    Size { width: u32, height: u32 },
    #[error("depth image has {pixels} pixels, header says {width}x{height}")]
    DepthLength {
        pixels: usize,
        width: u32,
        height: u32,
    },
    #[error(transparent)]
    Intrinsics(#[from] BadIntrinsics),
}

/// The tables behind a view, kept between frames: a steady stream of frames of one size
/// allocates nothing.
#[derive(Debug, Default)]
pub struct ViewTables {
    rays: Rays,
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// What the last view found: its frame's header, intrinsics and colour gate.
    last: Option<(FrameHeader, Intrinsics, bool)>,
}

/// One frame, checked, with its derived tables. Cheap to copy (references only); only
/// [`ViewTables::view`] makes one, so every view has passed the checks.
#[derive(Clone, Copy)]
pub struct FrameView<'a> {
    frame: &'a RawFrame,
    width: u32,
    height: u32,
    intrinsics: Intrinsics,
    depth: &'a [u16],
    color: Option<&'a [u8]>,
    rays: &'a Rays,
    x: &'a [f32],
    y: &'a [f32],
    z: &'a [f32],
}

#[cfg(test)]
thread_local! {
    // Pixels back-projected by `ViewTables::view` on this thread (tests count them).
    pub(crate) static BACK_PROJECTED: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

impl ViewTables {
    /// The checked view of `frame`: its tables filled (the ray tables only when the size or the
    /// intrinsics changed, the points every frame).
    pub fn view<'a>(&'a mut self, frame: &'a RawFrame) -> Result<FrameView<'a>, ViewError> {
        self.last = None;
        let h = &frame.header;
        let (w, ht) = (h.depth_width, h.depth_height);
        if w == 0 || ht == 0 || w as usize > MAX_WIDTH || ht as usize > MAX_HEIGHT {
            return Err(ViewError::Size {
                width: w,
                height: ht,
            });
        }
        let k = if h.intrinsics == Intrinsics::default() {
            Intrinsics::nominal(w, ht)
        } else {
            h.intrinsics
        };
        let depth = frame.depth();
        let n = w as usize * ht as usize;
        if depth.len() != n {
            return Err(ViewError::DepthLength {
                pixels: depth.len(),
                width: w,
                height: ht,
            });
        }
        self.rays.update(w, ht, &k)?;
        let color = (h.flags & flags::HAS_COLOR != 0 && h.color_width == w && h.color_height == ht)
            .then(|| frame.color())
            .filter(|c| c.len() == n * 3);
        for c in [&mut self.x, &mut self.y, &mut self.z] {
            // fully overwritten below: resizing writes only when it grows
            c.resize(n, 0.0);
        }
        back_project(
            &self.rays,
            depth,
            w as usize,
            [&mut self.x, &mut self.y, &mut self.z],
        );
        self.last = Some((*h, k, color.is_some()));
        Ok(self.make(frame, k, color))
    }

    /// The view [`ViewTables::view`] last made, again, for later stages of the same frame
    /// (nothing checked or computed again); `None` unless `frame` is that frame (same header).
    pub fn last<'a>(&'a self, frame: &'a RawFrame) -> Option<FrameView<'a>> {
        let (h, k, has_color) = self.last?;
        (h == frame.header).then(|| self.make(frame, k, has_color.then(|| frame.color())))
    }

    fn make<'a>(
        &'a self,
        frame: &'a RawFrame,
        k: Intrinsics,
        color: Option<&'a [u8]>,
    ) -> FrameView<'a> {
        FrameView {
            frame,
            width: frame.header.depth_width,
            height: frame.header.depth_height,
            intrinsics: k,
            depth: frame.depth(),
            color,
            rays: &self.rays,
            x: &self.x,
            y: &self.y,
            z: &self.z,
        }
    }
}

/// Every pixel of `depth` (rows of `width`) through `rays` into the columns `out` (as long as
/// `depth`).
fn back_project(rays: &Rays, depth: &[u16], width: usize, out: [&mut [f32]; 3]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked at run time)
        unsafe { back_project_avx2(rays, depth, width, out) };
        #[cfg(test)]
        BACK_PROJECTED.with(|c| c.set(c.get() + depth.len() as u64));
        return;
    }
    back_project_generic(rays, depth, width, out);
    #[cfg(test)]
    BACK_PROJECTED.with(|c| c.set(c.get() + depth.len() as u64));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn back_project_avx2(rays: &Rays, depth: &[u16], width: usize, out: [&mut [f32]; 3]) {
    back_project_generic(rays, depth, width, out)
}

#[inline(always)]
fn back_project_generic(rays: &Rays, depth: &[u16], width: usize, out: [&mut [f32]; 3]) {
    let [xs, ys, zs] = out;
    let tx = &rays.x[..width];
    for (v, &ty) in rays.y.iter().enumerate().take(depth.len() / width) {
        let row = v * width..(v + 1) * width;
        let (d, x, y, z) = (
            &depth[row.clone()],
            &mut xs[row.clone()],
            &mut ys[row.clone()],
            &mut zs[row],
        );
        // indexed over equal lengths: the loop vectorises
        #[allow(clippy::needless_range_loop)]
        for u in 0..width {
            // as `Rays`' tables say: [z·x[u], z·y[v], z], with NaN for a pixel without depth
            let zu = if d[u] == 0 {
                f32::NAN
            } else {
                d[u] as f32 * 0.001
            };
            x[u] = zu * tx[u];
            y[u] = zu * ty;
            z[u] = zu;
        }
    }
}

impl<'a> FrameView<'a> {
    /// The frame itself (header fields such as index and sequence; the drawing's image).
    pub fn frame(&self) -> &'a RawFrame {
        self.frame
    }

    /// Depth image size (pixels); 1x1 to 640x480.
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The intrinsics used (the header's, or the nominal ones when they are all zero).
    pub fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    /// Depth in millimetres (0 = none), `width × height`.
    pub fn depth(&self) -> &'a [u16] {
        self.depth
    }

    /// RGB888 of the depth image's size, registered to it; `None` when the frame has none.
    pub fn color(&self) -> Option<&'a [u8]> {
        self.color
    }

    /// Back-projection tables of the intrinsics.
    pub fn rays(&self) -> &'a Rays {
        self.rays
    }

    /// Every pixel's point (metres, camera frame) as coordinate columns x, y, z, row-major;
    /// NaN without depth ([`FrameView::point`] reads one pixel).
    pub fn columns(&self) -> [&'a [f32]; 3] {
        [self.x, self.y, self.z]
    }

    /// Pixels (`width × height`).
    pub fn len(&self) -> usize {
        self.z.len()
    }

    pub fn is_empty(&self) -> bool {
        self.z.is_empty()
    }

    /// The point of pixel `i` (row-major); `[NaN; 3]` without depth.
    #[inline(always)]
    pub fn point(&self, i: usize) -> [f32; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    /// True if pixel `i` has a depth (and so a point).
    #[inline(always)]
    pub fn valid(&self, i: usize) -> bool {
        !self.z[i].is_nan()
    }

    /// The colour of pixel `i` (row-major); black without colour.
    #[inline(always)]
    pub fn color_at(&self, i: usize) -> [u8; 3] {
        match self.color {
            Some(c) => [c[3 * i], c[3 * i + 1], c[3 * i + 2]],
            None => [0, 0, 0],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::rays::project;

    fn frame(w: u32, h: u32) -> Box<RawFrame> {
        let mut f = RawFrame::boxed_zeroed();
        (f.header.depth_width, f.header.depth_height) = (w, h);
        f
    }

    #[test]
    fn points_invert_the_projection_and_holes_are_nan() {
        let mut f = frame(640, 480);
        f.header.intrinsics = Intrinsics {
            fx: 525.0,
            fy: 520.0,
            cx: 319.5,
            cy: 239.5,
        };
        f.depth_mut()[400 * 640 + 100] = 1234;
        let mut t = ViewTables::default();
        let v = t.view(&f).unwrap();
        assert_eq!((v.width(), v.height(), v.len()), (640, 480, 640 * 480));
        let p = v.point(400 * 640 + 100);
        let uv = project(&v.intrinsics(), p);
        assert!(
            (uv[0] - 100.0).abs() < 1e-3 && (uv[1] - 400.0).abs() < 1e-3,
            "{uv:?}"
        );
        assert_eq!(p[2], 1234.0 * 0.001);
        assert!(v.point(0).iter().all(|x| x.is_nan()) && !v.valid(0));
        assert!(v.valid(400 * 640 + 100));
        assert!(v.color().is_none(), "no colour flag");
    }

    #[test]
    fn zero_intrinsics_are_the_nominal_ones_and_colour_needs_the_depth_size() {
        let mut f = frame(320, 240);
        f.header.flags = flags::HAS_COLOR;
        (f.header.color_width, f.header.color_height) = (640, 480);
        let mut t = ViewTables::default();
        let v = t.view(&f).unwrap();
        assert_eq!(v.intrinsics(), Intrinsics::nominal(320, 240));
        assert!(v.color().is_none(), "colour of another size");
        (f.header.color_width, f.header.color_height) = (320, 240);
        f.color_mut()[3..6].copy_from_slice(&[7, 8, 9]);
        let v = t.view(&f).unwrap();
        assert_eq!(v.color_at(1), [7, 8, 9]);
        assert_eq!(t.last(&f).map(|v| v.color_at(1)), Some([7, 8, 9]));
    }

    #[test]
    fn bad_frames_are_errors_that_name_the_problem() {
        let mut t = ViewTables::default();
        let e = t.view(&frame(0, 480)).err().unwrap();
        assert_eq!(
            e,
            ViewError::Size {
                width: 0,
                height: 480
            }
        );
        assert!(e.to_string().contains("0x480"), "{e}");
        assert!(t.view(&frame(641, 480)).is_err());
        let mut f = frame(4, 2);
        f.header.intrinsics = Intrinsics {
            fx: 0.0,
            ..Intrinsics::nominal(4, 2)
        };
        assert!(matches!(t.view(&f), Err(ViewError::Intrinsics(_))));
        f.header.intrinsics.cx = f32::NAN;
        assert!(t.view(&f).is_err());
        assert!(t.last(&f).is_none(), "no view of a refused frame");
    }
}
