//! The support surface of the organized method: the one plane the objects stand on.
//!
//! Only this plane is removed; everything above it inside the crop box is a candidate object,
//! flat or not (a lying book, a box top and a tray are objects, not tables). The support is
//! the largest plane that
//! - faces the camera (its normal within `max_tilt` of the view ray to its inliers), and
//! - has the scene above it: few of the sampled points lie more than a few plane distances
//!   *below* it. A box top fails this (the table around the box is below it), the table
//!   passes (only what is beyond its edge can be below it).
//!
//! Candidates come from RANSAC ([`crate::pipeline::plane`]'s, with its least-squares refit) on a
//! subsample of the cropped pixels, largest first; a rejected candidate's inliers are taken
//! out and the next one is fitted, up to [`MAX_CANDIDATES`].

use crate::config::PlaneMode;
use crate::pipeline::columns::Columns;
use crate::pipeline::plane::{ransac, signed_distance, PlaneParams};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Planes tried before giving up on a support.
pub const MAX_CANDIDATES: usize = 4;
/// A candidate is rejected when more than this fraction of the sampled points lies below it.
pub const MAX_BELOW_FRACTION: f32 = 0.2;
/// "Below" means more than this many plane distances on the far side of the plane.
pub const BELOW_DISTANCES: f32 = 3.0;

/// The chosen support plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// `ax + by + cz + d = 0`, unit normal towards the camera (d > 0).
    pub coeffs: [f32; 4],
    /// Sampled points within the plane distance.
    pub inliers: u32,
    /// Sampled points in all.
    pub samples: u32,
}

/// Buffers for [`SupportFinder::find`].
#[derive(Debug, Default)]
pub struct SupportFinder {
    samples: Columns,
    keep: Vec<bool>,
}

impl SupportFinder {
    /// Empties the sample set.
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// Adds one sampled point.
    #[inline]
    pub fn push(&mut self, p: [f32; 3]) {
        self.samples.push(p);
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// The pushed samples, in order.
    #[cfg(test)]
    pub fn sampled(&self) -> Vec<[f32; 3]> {
        (0..self.samples.len())
            .map(|i| self.samples.get(i))
            .collect()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The support plane of the pushed samples, if any candidate qualifies.
    pub fn find(
        &mut self,
        distance: f32,
        iterations: u32,
        max_tilt_deg: f32,
        seed: u64,
    ) -> Option<Support> {
        let n = self.samples.len();
        if n < 3 {
            return None;
        }
        let p = PlaneParams {
            mode: PlaneMode::Single,
            iterations,
            distance,
            remaining_fraction: 1.0,
            seed,
        };
        let cos_tilt = max_tilt_deg.to_radians().cos();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        // the candidates' points: all samples at first, then those no rejected plane took
        let mut a = self.samples.clone();
        for _ in 0..MAX_CANDIDATES {
            if a.len() < 3 {
                return None;
            }
            let m = ransac(&a.x, &a.y, &a.z, &mut rng, &p)?;
            // inliers (among the remaining candidates' points), their centroid, and points
            // below the plane among all samples
            let (mut inl, mut c) = (0u32, [0f64; 3]);
            self.keep.clear();
            for i in 0..a.len() {
                let q = a.get(i);
                let is_in = signed_distance(&m, q).abs() <= distance;
                if is_in {
                    inl += 1;
                    c[0] += q[0] as f64;
                    c[1] += q[1] as f64;
                    c[2] += q[2] as f64;
                }
                self.keep.push(!is_in);
            }
            if inl < 3 {
                return None;
            }
            let below_t = -BELOW_DISTANCES * distance;
            let below = (0..n)
                .filter(|&i| signed_distance(&m, self.samples.get(i)) < below_t)
                .count();
            let c = [c[0] / inl as f64, c[1] / inl as f64, c[2] / inl as f64];
            let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            // the normal points towards the camera (d > 0): facing means n . (-c/|c|) large
            let facing = if len > 0.0 {
                -(m[0] as f64 * c[0] + m[1] as f64 * c[1] + m[2] as f64 * c[2]) / len
            } else {
                0.0
            };
            if facing >= cos_tilt as f64 && (below as f32) <= MAX_BELOW_FRACTION * n as f32 {
                return Some(Support {
                    coeffs: m,
                    inliers: inl,
                    samples: n as u32,
                });
            }
            // take this plane's inliers out and try the next largest
            a.retain(&self.keep);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table at y = 0.3 (camera looking along z), a box top at y = 0.2 (10 cm above it)
    /// covering a large part of the view.
    fn push_table_and_box(f: &mut SupportFinder, table: usize, top: usize) {
        for i in 0..table {
            let (a, b) = (
                (i % 97) as f32 / 97.0,
                (i / 97) as f32 / (table / 97 + 1) as f32,
            );
            f.push([-0.4 + 0.8 * a, 0.3, 0.5 + 0.8 * b]);
        }
        for i in 0..top {
            let (a, b) = (
                (i % 53) as f32 / 53.0,
                (i / 53) as f32 / (top / 53 + 1) as f32,
            );
            f.push([-0.1 + 0.2 * a, 0.2, 0.8 + 0.2 * b]);
        }
    }

    #[test]
    fn the_table_is_the_support_even_when_a_box_top_is_larger() {
        let mut f = SupportFinder::default();
        // the box top has more samples than the table: still not the support, since the
        // table lies below it
        push_table_and_box(&mut f, 3000, 4000);
        let s = f.find(0.01, 200, 85.0, 7).expect("a support");
        assert!((s.coeffs[1] + 1.0).abs() < 1e-3, "{s:?}");
        assert!((s.coeffs[3] - 0.3).abs() < 2e-3, "{s:?}");
    }

    #[test]
    fn a_plane_seen_edge_on_is_not_a_support() {
        let mut f = SupportFinder::default();
        // a plane containing the view rays (x = 0.1 for all depths): tilt 90 degrees
        for i in 0..2000 {
            let (a, b) = ((i % 40) as f32 / 40.0, (i / 40) as f32 / 50.0);
            f.push([0.1, -0.2 + 0.4 * a, 0.5 + b]);
        }
        assert!(f.find(0.01, 100, 80.0, 1).is_none());
    }

    #[test]
    fn too_few_or_degenerate_samples_give_none() {
        let mut f = SupportFinder::default();
        assert!(f.find(0.01, 50, 85.0, 1).is_none());
        for _ in 0..100 {
            f.push([0.1, 0.1, 1.0]);
        }
        assert!(f.find(0.01, 50, 85.0, 1).is_none());
    }
}
