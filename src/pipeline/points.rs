//! Stage 1: depth image (or PCD cloud) → 3-D points with colour.
//!
//! Only valid measurements are kept (depth > 0; for clouds all three coordinates finite: some
//! mOSD frames have x = y = 0 with only z NaN). Each point remembers the index of the pixel (or
//! input point) it came from, so that later stages can map results back to the image.

use super::view::FrameView;
use super::SegmentError;
use crate::geometry::pointcloud::PointCloud;

/// The valid points of one frame. Buffers are reused across frames.
#[derive(Debug, Default)]
pub struct Points {
    /// Points in metres, camera frame.
    pub xyz: Vec<[f32; 3]>,
    /// Colour of each point (black when the input has none).
    pub rgb: Vec<[u8; 3]>,
    /// Index of each point in the input (pixel index `v * width + u` for images).
    pub src: Vec<u32>,
    /// Number of input points / pixels.
    pub n_input: usize,
    /// Image size for organized inputs.
    pub organized: Option<(u32, u32)>,
}

impl Points {
    fn clear(&mut self) {
        self.xyz.clear();
        self.rgb.clear();
        self.src.clear();
        self.n_input = 0;
        self.organized = None;
    }

    /// Take a frame's view (checked, its points back-projected) without producing any point:
    /// for the organized method and the fused voxel pass, which read the view itself.
    pub fn prepare_view(&mut self, view: &FrameView<'_>) {
        self.clear();
        self.n_input = view.len();
        self.organized = Some((view.width(), view.height()));
    }

    /// The valid points of a frame's view (pixels with depth), in pixel order.
    pub fn from_view(&mut self, view: &FrameView<'_>) {
        self.prepare_view(view);
        let n = view.len();
        self.xyz.reserve(n);
        self.src.reserve(n);
        self.rgb.reserve(n);
        for i in 0..n {
            if !view.valid(i) {
                continue;
            }
            self.xyz.push(view.point(i));
            self.src.push(i as u32);
            self.rgb.push(view.color_at(i));
        }
    }

    /// Check a cloud (point count, one colour per point or none) without copying it: for the
    /// fused voxel pass.
    pub fn prepare_cloud(&mut self, cloud: &PointCloud) -> Result<(), SegmentError> {
        self.clear();
        let n = cloud.points.len();
        if n > u32::MAX as usize - 1 {
            return Err(SegmentError::TooManyPoints { points: n });
        }
        if !cloud.colors.is_empty() && cloud.colors.len() != n {
            return Err(SegmentError::ColourCount {
                points: n,
                colors: cloud.colors.len(),
            });
        }
        self.n_input = n;
        if cloud.is_organized() {
            self.organized = Some((cloud.width, cloud.height));
        }
        Ok(())
    }

    /// Take the valid points of a cloud (organized or not).
    pub fn from_cloud(&mut self, cloud: &PointCloud) -> Result<(), SegmentError> {
        self.prepare_cloud(cloud)?;
        let n = cloud.points.len();
        self.xyz.reserve(n);
        self.src.reserve(n);
        self.rgb.reserve(n);
        let has_color = !cloud.colors.is_empty();
        for (i, p) in cloud.points.iter().enumerate() {
            if p[0].is_finite() && p[1].is_finite() && p[2].is_finite() {
                self.xyz.push(*p);
                self.src.push(i as u32);
                self.rgb.push(if has_color {
                    cloud.colors[i]
                } else {
                    [0, 0, 0]
                });
            }
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_gives_its_pixels_with_depth() {
        let mut f = xtiond_client::frame::RawFrame::boxed_zeroed();
        f.header.depth_width = 4;
        f.header.depth_height = 2;
        f.header.color_width = 4;
        f.header.color_height = 2;
        f.header.flags = xtiond_client::frame::flags::HAS_COLOR;
        f.header.intrinsics = xtiond_client::frame::Intrinsics {
            fx: 525.0,
            fy: 525.0,
            cx: 1.5,
            cy: 0.5,
        };
        f.depth_mut()
            .copy_from_slice(&[1000u16, 0, 2000, 0, 0, 0, 0, 500]);
        for (i, c) in f.color_mut().iter_mut().enumerate() {
            *c = i as u8;
        }
        let mut tables = crate::pipeline::ViewTables::default();
        let view = tables.view(&f).unwrap();
        let mut p = Points::default();
        p.from_view(&view);
        assert_eq!(p.len(), 3);
        assert_eq!(p.src, vec![0, 2, 7]);
        let [x, y, z] = p.xyz[1];
        assert!((z - 2.0).abs() < 1e-6);
        assert!((x - 2.0 * (2.0 - 1.5) / 525.0).abs() < 1e-6);
        assert!((y - 2.0 * (0.0 - 0.5) / 525.0).abs() < 1e-6);
        assert_eq!(p.rgb[2], [21, 22, 23]);
        assert_eq!(p.organized, Some((4, 2)));
    }

    #[test]
    fn cloud_points_need_all_three_coordinates_finite() {
        let cloud = PointCloud {
            points: vec![
                [0.0, 0.0, f32::NAN],
                [f32::NAN; 3],
                [0.1, 0.2, 0.9],
                [f32::INFINITY, 0.0, 1.0],
            ],
            colors: vec![[1, 2, 3]; 4],
            labels: None,
            width: 2,
            height: 2,
        };
        let mut p = Points::default();
        p.from_cloud(&cloud).unwrap();
        assert_eq!(p.src, vec![2]);
        assert_eq!(p.organized, Some((2, 2)));
        assert_eq!(p.n_input, 4);
    }
}
