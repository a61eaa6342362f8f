//! Stage 1: depth image (or PCD cloud) → 3-D points with colour.
//!
//! Only valid measurements are kept (depth > 0; for clouds all three coordinates finite: some
//! mOSD frames have x = y = 0 with only z NaN). Each point remembers the index of the pixel (or
//! input point) it came from, so that later stages can map results back to the image.

use super::SegmentError;
use crate::geometry::pointcloud::PointCloud;
use crate::geometry::Rays;
use xtiond_client::frame::Intrinsics;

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
    /// Back-projection tables, cached per intrinsics.
    rays: Rays,
}

impl Points {
    fn clear(&mut self) {
        self.xyz.clear();
        self.rgb.clear();
        self.src.clear();
        self.n_input = 0;
        self.organized = None;
    }

    /// Check a depth image's size and intrinsics and prepare the back-projection tables
    /// ([`Points::rays`]) without producing any point: for the fused voxel pass.
    pub fn prepare_depth(
        &mut self,
        depth_len: usize,
        width: u32,
        height: u32,
        k: &Intrinsics,
    ) -> Result<(), SegmentError> {
        self.clear();
        let (w, h) = (width as usize, height as usize);
        if depth_len != w * h {
            return Err(SegmentError::BadFrame(format!(
                "depth image has {depth_len} pixels, header says {width}x{height}"
            )));
        }
        self.rays
            .update(width, height, k)
            .map_err(|e| SegmentError::BadFrame(e.to_string()))?;
        self.n_input = w * h;
        self.organized = Some((width, height));
        Ok(())
    }

    /// The back-projection of the last prepared image.
    pub fn rays(&self) -> &Rays {
        &self.rays
    }

    /// Back-project a depth image in millimetres (0 = no measurement) with pinhole intrinsics.
    /// `color` is RGB888 of the same size, or `None`.
    pub fn from_depth(
        &mut self,
        depth: &[u16],
        color: Option<&[u8]>,
        width: u32,
        height: u32,
        k: &Intrinsics,
    ) -> Result<(), SegmentError> {
        self.prepare_depth(depth.len(), width, height, k)?;
        let (w, h) = (width as usize, height as usize);
        let color = color.filter(|c| c.len() == w * h * 3);
        self.xyz.reserve(w * h);
        self.src.reserve(w * h);
        self.rgb.reserve(w * h);
        for v in 0..h {
            let row = &depth[v * w..(v + 1) * w];
            for (u, &d) in row.iter().enumerate() {
                if d == 0 {
                    continue;
                }
                let i = v * w + u;
                self.xyz.push(self.rays.point_mm(u, v, d));
                self.src.push(i as u32);
                self.rgb.push(match color {
                    Some(c) => [c[3 * i], c[3 * i + 1], c[3 * i + 2]],
                    None => [0, 0, 0],
                });
            }
        }
        Ok(())
    }

    /// Check a cloud (point count, one colour per point or none) without copying it: for the
    /// fused voxel pass.
    pub fn prepare_cloud(&mut self, cloud: &PointCloud) -> Result<(), SegmentError> {
        self.clear();
        let n = cloud.points.len();
        if n > u32::MAX as usize - 1 {
            return Err(SegmentError::BadFrame(format!("{n} points is too many")));
        }
        if !cloud.colors.is_empty() && cloud.colors.len() != n {
            return Err(SegmentError::BadFrame(format!(
                "cloud has {n} points but {} colours",
                cloud.colors.len()
            )));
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
    fn depth_back_projects_with_the_pinhole_model() {
        let k = Intrinsics {
            fx: 525.0,
            fy: 525.0,
            cx: 1.5,
            cy: 0.5,
        };
        let depth = [1000u16, 0, 2000, 0, 0, 0, 0, 500];
        let color: Vec<u8> = (0..24).collect();
        let mut p = Points::default();
        p.from_depth(&depth, Some(&color), 4, 2, &k).unwrap();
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
    fn bad_depth_frames_are_errors() {
        let mut p = Points::default();
        let k = Intrinsics::nominal(4, 2);
        assert!(p.from_depth(&[0u16; 7], None, 4, 2, &k).is_err());
        let bad = Intrinsics { fx: 0.0, ..k };
        assert!(p.from_depth(&[0u16; 8], None, 4, 2, &bad).is_err());
        let nan = Intrinsics { cx: f32::NAN, ..k };
        assert!(p.from_depth(&[0u16; 8], None, 4, 2, &nan).is_err());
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
