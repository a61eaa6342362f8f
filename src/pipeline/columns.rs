//! Points as three coordinate columns (structure of arrays), the form the plane fit reads:
//! the cropped voxels of the Euclidean method and the support samples of the organized one.

/// `x[i], y[i], z[i]` is point `i`.
#[derive(Debug, Default, Clone)]
pub struct Columns {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
}

impl Columns {
    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
    }

    /// Appends one point.
    #[inline]
    pub fn push(&mut self, p: [f32; 3]) {
        self.x.push(p[0]);
        self.y.push(p[1]);
        self.z.push(p[2]);
    }

    /// Point `i`.
    #[inline]
    pub fn get(&self, i: usize) -> [f32; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Keeps the points `i` with `keep[i]`, in order.
    pub fn retain(&mut self, keep: &[bool]) {
        let mut j = 0;
        for (i, &k) in keep.iter().enumerate().take(self.len()) {
            if k {
                self.x[j] = self.x[i];
                self.y[j] = self.y[i];
                self.z[j] = self.z[i];
                j += 1;
            }
        }
        self.x.truncate(j);
        self.y.truncate(j);
        self.z.truncate(j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_go_in_and_out_by_index_and_retain_keeps_order() {
        let mut c = Columns::default();
        for i in 0..4 {
            c.push([i as f32, 10.0 + i as f32, 20.0 + i as f32]);
        }
        assert_eq!(c.len(), 4);
        assert_eq!(c.get(2), [2.0, 12.0, 22.0]);
        c.retain(&[false, true, false, true]);
        assert_eq!(
            (c.x.as_slice(), c.z.as_slice()),
            (&[1.0, 3.0][..], &[21.0, 23.0][..])
        );
        c.clear();
        assert!(c.is_empty());
    }
}
