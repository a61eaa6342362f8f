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
    /// finite bounds (a crop box) that a valid point may pass. Its three coordinates are
    /// finite exactly when [`Pixels::point`] gives a point.
    fn probe(&self, u: usize, v: usize) -> [f32; 3];
    /// The coordinates of pixels (0, v), (s, v), (2s, v), … of row `v`, as stored (not
    /// validated: see [`Pixels::valid_point`]), one per element of `x`, `y` and `z` (of one length,
    /// at most ⌈width / s⌉).
    fn gather_row(&self, v: usize, s: usize, x: &mut [f32], y: &mut [f32], z: &mut [f32]);
    /// True when a stored point (as [`Pixels::gather_row`] gives it) is a valid one, the
    /// test [`Pixels::point`] makes.
    fn valid_point(x: f32, y: f32, z: f32) -> bool;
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
    fn valid_point(_: f32, _: f32, z: f32) -> bool {
        // NaN without depth (and finite with it)
        !z.is_nan()
    }

    #[inline(always)]
    fn gather_row(&self, v: usize, s: usize, x: &mut [f32], y: &mut [f32], z: &mut [f32]) {
        let w = self.view.width() as usize;
        let [cx, cy, cz] = self.view.columns();
        let (cx, cy, cz) = (&cx[v * w..][..w], &cy[v * w..][..w], &cz[v * w..][..w]);
        let columns = cx.chunks(s).zip(cy.chunks(s)).zip(cz.chunks(s));
        for (((px, py), pz), ((a, b), c)) in
            columns.zip(x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut()))
        {
            *a = px[0];
            *b = py[0];
            *c = pz[0];
        }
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
    #[allow(clippy::eq_op)] // a − a is the test, not a mistake
    fn valid_point(x: f32, y: f32, z: f32) -> bool {
        // every coordinate finite (a − a is 0 for a finite a and NaN otherwise: one
        // subtraction, not a mask and a comparison per coordinate) and z not zero
        ((x - x) + (y - y) + (z - z) == 0.0) & (z != 0.0)
    }

    #[inline(always)]
    fn gather_row(&self, v: usize, s: usize, x: &mut [f32], y: &mut [f32], z: &mut [f32]) {
        let row = &self.points[v * self.width..][..self.width];
        for (p, ((a, b), c)) in row
            .chunks(s)
            .zip(x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut()))
        {
            let p = p[0];
            *a = p[0];
            *b = p[1];
            *c = p[2];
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::view::ViewTables;
    use xtiond_client::frame::RawFrame;

    /// Every s-th pixel of every row, gathered and tested as the working image does, against
    /// [`Pixels::point`].
    fn gathered_agree_with_point<S: Pixels>(src: S) {
        let (w, h) = src.size();
        for s in 1..=3 {
            let n = w.div_ceil(s);
            let (mut x, mut y, mut z) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
            for v in 0..h {
                src.gather_row(v, s, &mut x, &mut y, &mut z);
                for k in 0..n {
                    let p = src.point(k * s, v);
                    assert_eq!(S::valid_point(x[k], y[k], z[k]), p.is_some(), "({k}, {v})");
                    if let Some(p) = p {
                        assert_eq!([x[k], y[k], z[k]], p, "({k}, {v})");
                    }
                }
            }
        }
    }

    #[test]
    fn a_gathered_row_is_valid_where_point_gives_one() {
        // a cloud 7 wide (odd: the last pixel of a row is in a stride's short last step) with
        // each kind of invalid point: NaN or infinite coordinates, z = 0
        let bad = [
            [f32::NAN, 0.1, 1.0],
            [0.1, f32::INFINITY, 1.0],
            [0.1, 0.2, f32::NEG_INFINITY],
            [0.1, 0.2, 0.0],
            [0.0, 0.0, f32::NAN],
        ];
        let points: Vec<[f32; 3]> = (0..7 * 5)
            .map(|i| match i % 4 {
                0 => bad[(i / 4) % bad.len()],
                _ => [
                    i as f32 * 0.01,
                    -0.2,
                    0.5 + i as f32 * 0.01 * if i % 3 == 0 { -1.0 } else { 1.0 },
                ],
            })
            .collect();
        gathered_agree_with_point(CloudPixels {
            points: &points,
            colors: &[],
            width: 7,
            height: 5,
        });
        // a depth frame 9 × 4 with holes
        let mut f = RawFrame::boxed_zeroed();
        (f.header.depth_width, f.header.depth_height) = (9, 4);
        for (i, d) in f.depth_mut().iter_mut().enumerate().take(36) {
            *d = if i % 3 == 1 { 0 } else { 500 + i as u16 };
        }
        let mut t = ViewTables::default();
        let view = t.view(&f).unwrap();
        gathered_agree_with_point(DepthPixels { view });
    }
}
