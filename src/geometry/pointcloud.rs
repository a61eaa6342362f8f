//! A point cloud with colour, optionally organized (an image of points) and labelled.

/// Points in metres with RGB colour. When `height > 1` the cloud is organized: `width * height`
/// points in row-major image order, invalid ones NaN.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    pub points: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    /// Per-point label (e.g. mOSD ground truth), if the source had one.
    pub labels: Option<Vec<u32>>,
    pub width: u32,
    pub height: u32,
}

impl PointCloud {
    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    pub fn is_organized(&self) -> bool {
        self.height > 1 && (self.width as usize * self.height as usize) == self.points.len()
    }
    /// True if all three coordinates are finite.
    pub fn is_valid(p: &[f32; 3]) -> bool {
        p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
    }
    /// An unorganized cloud of the valid points only.
    pub fn valid_only(&self) -> PointCloud {
        let mut out = PointCloud::default();
        for (i, p) in self.points.iter().enumerate() {
            if Self::is_valid(p) {
                out.points.push(*p);
                out.colors
                    .push(self.colors.get(i).copied().unwrap_or([0, 0, 0]));
                if let Some(l) = &self.labels {
                    out.labels.get_or_insert_with(Vec::new).push(l[i]);
                }
            }
        }
        out.width = out.points.len() as u32;
        out.height = 1;
        out
    }
}
