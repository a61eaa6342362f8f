//! Surface normals of an organized image of points.
//!
//! The normal at pixel (u, v) is the cross product of two tangents averaged over the
//! (2r+1)² window around it, the way integral-image normal estimation averages 3-D
//! gradients: the horizontal tangent is the mean point of the window's column u+r minus that
//! of its column u−r, the vertical one the mean of row v+r minus that of row v−r. Averaging
//! 2r+1 differences over a 2r-pixel baseline is what gets a normal above the
//! Kinect's depth quantisation (2–4 mm steps at 1 m, against 2 mm between pixels).
//!
//! A normal is only computed where the whole window is one surface: no depth discontinuity
//! inside it (the caller marks them in `bad`), and at least half of the pixels of each
//! column and row the tangents use are valid. Elsewhere it is "unknown" (NaN). Normals point
//! towards the camera.

/// Normals of the last image, row-major, NaN where unknown.
#[derive(Debug, Default)]
pub struct Normals {
    pub nx: Vec<f32>,
    pub ny: Vec<f32>,
    pub nz: Vec<f32>,
    /// Vertical window sums of x, y, z and of `bad`.
    cs: [Vec<f32>; 3],
    cb: Vec<u16>,
    /// Vertical window counts of valid pixels.
    cc: Vec<u16>,
}

impl Normals {
    /// True where the normal at `i` is known.
    #[inline]
    pub fn known(&self, i: usize) -> bool {
        !self.nz[i].is_nan()
    }

    #[inline]
    pub fn get(&self, i: usize) -> [f32; 3] {
        [self.nx[i], self.ny[i], self.nz[i]]
    }

    /// Normals of the `w` × `h` image of points `x, y, z` (z = 0 where invalid); `bad[i] != 0`
    /// where pixel `i` is not depth-continuous with its right or lower neighbour; `rows`
    /// limits the work to the rows whose normals are wanted (others stay unknown).
    ///
    /// Holes (invalid pixels) do not spoil a window: each tangent is the difference of the
    /// mean points of two window columns (rows), which lies in the surface whichever of their
    /// pixels are missing, as long as at least half of each are valid.
    #[allow(clippy::too_many_arguments)]
    pub fn compute(
        &mut self,
        w: usize,
        h: usize,
        x: &[f32],
        y: &[f32],
        z: &[f32],
        bad: &[u8],
        r: usize,
        rows: std::ops::Range<usize>,
    ) {
        let n = w * h;
        for v in [&mut self.nx, &mut self.ny, &mut self.nz] {
            v.clear();
            v.resize(n, f32::NAN);
        }
        if w < 2 * r + 1 || h < 2 * r + 1 {
            return;
        }
        let v0 = rows.start.max(r);
        let v1 = rows.end.min(h - r);
        if v0 >= v1 {
            return;
        }
        for c in self.cs.iter_mut() {
            c.clear();
            c.resize(n, 0.0);
        }
        self.cb.clear();
        self.cb.resize(n, 0);
        self.cc.clear();
        self.cc.resize(n, 0);
        // vertical window sums (points, valid pixels, discontinuities) of the wanted rows
        let src = [x, y, z];
        for v in v0..v1 {
            let row = v * w;
            for (c, s) in self.cs.iter_mut().zip(src) {
                let out = &mut c[row..row + w];
                out.copy_from_slice(&s[row - r * w..row - r * w + w]);
                for dv in 1..=2 * r {
                    let o = row - r * w + dv * w;
                    for (a, b) in out.iter_mut().zip(&s[o..o + w]) {
                        *a += *b;
                    }
                }
            }
            for dv in 0..=2 * r {
                let o = row - r * w + dv * w;
                let out = &mut self.cb[row..row + w];
                for (a, &b) in out.iter_mut().zip(&bad[o..o + w]) {
                    *a += b as u16;
                }
                let out = &mut self.cc[row..row + w];
                for (a, &b) in out.iter_mut().zip(&z[o..o + w]) {
                    *a += (b > 0.0) as u16;
                }
            }
        }
        let need = r as u16 + 1;
        for v in v0..v1 {
            let row = v * w;
            for u in r..w - r {
                let i = row + u;
                if z[i] <= 0.0 {
                    continue;
                }
                // the whole window must be one surface
                let mut b = 0u16;
                for du in 0..=2 * r {
                    b += self.cb[i - r + du];
                }
                if b != 0 {
                    continue;
                }
                // horizontal tangent: mean point of the column r to the right minus that of
                // the column r to the left
                let (cr, cl) = (self.cc[i + r], self.cc[i - r]);
                if cr < need || cl < need {
                    continue;
                }
                let (fr, fl) = (1.0 / cr as f32, 1.0 / cl as f32);
                let t1 = [
                    self.cs[0][i + r] * fr - self.cs[0][i - r] * fl,
                    self.cs[1][i + r] * fr - self.cs[1][i - r] * fl,
                    self.cs[2][i + r] * fr - self.cs[2][i - r] * fl,
                ];
                // vertical tangent: mean point of the row r below minus that of the row r above
                let (a, bb) = (i + r * w - r, i - r * w - r);
                let (mut na, mut nb) = (0u16, 0u16);
                let mut sa = [0f32; 3];
                let mut sb = [0f32; 3];
                for du in 0..=2 * r {
                    let (ja, jb) = (a + du, bb + du);
                    if z[ja] > 0.0 {
                        na += 1;
                        sa[0] += x[ja];
                        sa[1] += y[ja];
                        sa[2] += z[ja];
                    }
                    if z[jb] > 0.0 {
                        nb += 1;
                        sb[0] += x[jb];
                        sb[1] += y[jb];
                        sb[2] += z[jb];
                    }
                }
                if na < need || nb < need {
                    continue;
                }
                let (fa, fb) = (1.0 / na as f32, 1.0 / nb as f32);
                let t2 = [
                    sa[0] * fa - sb[0] * fb,
                    sa[1] * fa - sb[1] * fb,
                    sa[2] * fa - sb[2] * fb,
                ];
                // n = t2 x t1 points towards the camera for a surface facing it
                let mut nn = [
                    t2[1] * t1[2] - t2[2] * t1[1],
                    t2[2] * t1[0] - t2[0] * t1[2],
                    t2[0] * t1[1] - t2[1] * t1[0],
                ];
                let len = (nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]).sqrt();
                if !(len > 0.0 && len.is_finite()) {
                    continue;
                }
                let p = [x[i], y[i], z[i]];
                let s = if nn[0] * p[0] + nn[1] * p[1] + nn[2] * p[2] > 0.0 {
                    -1.0 / len
                } else {
                    1.0 / len
                };
                for c in nn.iter_mut() {
                    *c *= s;
                }
                self.nx[i] = nn[0];
                self.ny[i] = nn[1];
                self.nz[i] = nn[2];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plane z = 1 + 0.5 x seen by a pinhole camera: every normal is the plane's.
    #[test]
    fn a_tilted_plane_has_its_normal_everywhere_and_unknown_at_borders() {
        let (w, h) = (40usize, 30usize);
        let (mut x, mut y, mut z) = (vec![0f32; w * h], vec![0f32; w * h], vec![0f32; w * h]);
        for v in 0..h {
            for u in 0..w {
                let (rx, ry) = ((u as f32 - 20.0) / 100.0, (v as f32 - 15.0) / 100.0);
                // z = 1 + 0.5 x, x = rx z  =>  z = 1 / (1 - 0.5 rx)
                let zz = 1.0 / (1.0 - 0.5 * rx);
                let i = v * w + u;
                x[i] = rx * zz;
                y[i] = ry * zz;
                z[i] = zz;
            }
        }
        let bad = vec![0u8; w * h];
        let mut n = Normals::default();
        n.compute(w, h, &x, &y, &z, &bad, 2, 0..h);
        let e = {
            let l = (0.25f32 + 1.0).sqrt();
            [0.5 / l, 0.0, -1.0 / l]
        };
        let mut known = 0;
        for i in 0..w * h {
            if n.known(i) {
                known += 1;
                let g = n.get(i);
                let dot = g[0] * e[0] + g[1] * e[1] + g[2] * e[2];
                assert!(dot > 0.9999, "{g:?} vs {e:?}");
            }
        }
        assert_eq!(known, (w - 4) * (h - 4));
        assert!(!n.known(0) && !n.known(w + 1) && n.known(2 * w + 2));
    }

    #[test]
    fn a_discontinuity_makes_every_window_that_holds_it_unknown_but_a_hole_does_not() {
        let (w, h) = (20usize, 20usize);
        let x: Vec<f32> = (0..w * h).map(|i| (i % w) as f32 * 0.01).collect();
        let y: Vec<f32> = (0..w * h).map(|i| (i / w) as f32 * 0.01).collect();
        let z = vec![1f32; w * h];
        let mut bad = vec![0u8; w * h];
        bad[10 * w + 10] = 1;
        let mut n = Normals::default();
        n.compute(w, h, &x, &y, &z, &bad, 1, 0..h);
        for v in 1..h - 1 {
            for u in 1..w - 1 {
                let near = (v as i32 - 10).abs() <= 1 && (u as i32 - 10).abs() <= 1;
                assert_eq!(n.known(v * w + u), !near, "({u}, {v})");
            }
        }
        // a plane facing the camera: normal (0, 0, -1)
        assert!((n.get(5 * w + 5)[2] + 1.0).abs() < 1e-6);
        // a hole (invalid pixel) instead: every window around it still has its normal, the
        // hole itself none
        let mut z2 = z.clone();
        z2[10 * w + 10] = 0.0;
        n.compute(w, h, &x, &y, &z2, &vec![0u8; w * h], 1, 0..h);
        assert!(!n.known(10 * w + 10));
        assert!(
            (n.get(10 * w + 11)[2] + 1.0).abs() < 1e-6,
            "{:?}",
            n.get(10 * w + 11)
        );
        assert!((n.get(9 * w + 9)[2] + 1.0).abs() < 1e-6);
        // too small an image, or no rows: nothing known, no panic
        n.compute(2, 2, &x[..4], &y[..4], &z[..4], &bad[..4], 1, 0..2);
        assert!(!n.known(0));
        n.compute(w, h, &x, &y, &z, &bad, 1, 5..5);
        assert!((0..w * h).all(|i| !n.known(i)));
    }
}
