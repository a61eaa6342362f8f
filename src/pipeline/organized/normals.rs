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
//! column and row the tangents use are valid. Elsewhere it is "unknown" (NaN), or, with
//! shifted normals on, the normal of the nearest pixel within r whose window is one surface
//! (a window shifted off the pixel that still holds it: a pixel beside a depth discontinuity
//! gets the normal of its own side, from a window of the same size, hence as little noise).
//! Normals point towards the camera.

use crate::geometry::vec3::{cross, dot, normalize, scale};

/// A rectangle of pixels, half-open: columns `c0..c1`, rows `r0..r1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rect {
    pub c0: usize,
    pub c1: usize,
    pub r0: usize,
    pub r1: usize,
}

impl Rect {
    /// Grown by `m` on every side, clipped to a `w` × `h` image.
    pub fn grow(self, m: usize, w: usize, h: usize) -> Rect {
        Rect {
            c0: self.c0.saturating_sub(m),
            c1: (self.c1 + m).min(w),
            r0: self.r0.saturating_sub(m),
            r1: (self.r1 + m).min(h),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.c0 >= self.c1 || self.r0 >= self.r1
    }
}

/// Normals of the last image, row-major, NaN where unknown.
#[derive(Debug, Default)]
pub struct Normals {
    pub nx: Vec<f32>,
    pub ny: Vec<f32>,
    pub nz: Vec<f32>,
    /// Vertical window sums of x, y, z, of valid pixels and of `bad`.
    cs: [Vec<f32>; 3],
    cc: Vec<u16>,
    cb: Vec<u16>,
    /// Horizontal window sums of x, y, z and of valid pixels.
    rs: [Vec<f32>; 3],
    rc: Vec<u16>,
    /// Per row of the last rectangle: the columns from its first to its last wanted pixel.
    extent: Vec<(usize, usize)>,
    /// Window shifts (du, dv), nearest first, for the last radius.
    shifts: Vec<(isize, isize)>,
    /// 1 where the normal came from a shifted window.
    shifted: Vec<u8>,
    /// The shifts as index offsets, the wanted pixels left unknown, and the pixel each takes
    /// its normal from (itself: none).
    flat: Vec<isize>,
    fill: Vec<u32>,
    source: Vec<u32>,
    /// Where the last image's normals were computed (reset there next time), and its size.
    last: Rect,
    dims: (usize, usize),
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

    /// True where the normal at `i` came from a window shifted off the pixel.
    #[inline]
    pub fn shifted(&self, i: usize) -> bool {
        self.shifted[i] != 0
    }

    /// Normals of the pixels in `want` with `need[i] != 0` of the `w` × `h` image of points
    /// `x, y, z` (z = 0 where invalid); `bad[i] != 0` where pixel `i` is not
    /// depth-continuous with its right or lower neighbour (read within `want` grown by `r`).
    /// Every other normal is unknown.
    ///
    /// Holes (invalid pixels) do not spoil a window: each tangent is the difference of the
    /// mean points of two window columns (rows), which lies in the surface whichever of their
    /// pixels are missing, as long as at least half of each are valid.
    ///
    /// `shift`: a wanted pixel whose own window is not one surface takes the normal of the
    /// nearest wanted pixel within `r` whose window is (a window shifted off the pixel that
    /// still holds it).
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
        want: Rect,
        need: &[u8],
        shift: bool,
    ) {
        let n = w * h;
        if self.dims != (w, h) {
            self.dims = (w, h);
            for v in [&mut self.nx, &mut self.ny, &mut self.nz] {
                v.clear();
                v.resize(n, f32::NAN);
            }
            for v in self.cs.iter_mut().chain(self.rs.iter_mut()) {
                v.clear();
                v.resize(n, 0.0);
            }
            for v in [&mut self.cc, &mut self.cb, &mut self.rc] {
                v.clear();
                v.resize(n, 0);
            }
            self.shifted.clear();
            self.shifted.resize(n, 0);
            self.last = Rect::default();
        }
        // forget the last image's normals
        let l = self.last;
        for v in l.r0..l.r1 {
            for a in [&mut self.nx, &mut self.ny, &mut self.nz] {
                a[v * w + l.c0..v * w + l.c1].fill(f32::NAN);
            }
            self.shifted[v * w + l.c0..v * w + l.c1].fill(0);
        }
        // pixels whose whole window is inside the image
        let c = Rect {
            c0: want.c0.max(r),
            c1: want.c1.min(w.saturating_sub(r)),
            r0: want.r0.max(r),
            r1: want.r1.min(h.saturating_sub(r)),
        };
        self.last = c;
        if c.is_empty() {
            return;
        }
        let src = [x, y, z];
        // per row of `c`, the columns from its first to its last pixel that gets a normal:
        // the window sums are needed only around them
        self.extent.clear();
        for v in c.r0..c.r1 {
            let row = v * w;
            let wanted = |u: &usize| need[row + u] != 0 && z[row + u] != 0.0;
            let first = (c.c0..c.c1).find(wanted);
            let last = (c.c0..c.c1).rev().find(wanted);
            self.extent.push(match (first, last) {
                (Some(a), Some(b)) => (a, b + 1),
                _ => (0, 0),
            });
        }
        let extent = |v: usize| -> (usize, usize) {
            if (c.r0..c.r1).contains(&v) {
                self.extent[v - c.r0]
            } else {
                (0, 0)
            }
        };
        // vertical sums over rows v-r..=v+r, for the columns a-r..b+r around the row's
        // wanted pixels a..b
        for v in c.r0..c.r1 {
            let (a, b) = extent(v);
            if a >= b {
                continue;
            }
            let (u0, u1) = (a - r, b + r);
            let row = v * w;
            for (k, s) in src.iter().enumerate() {
                let out = &mut self.cs[k][row + u0..row + u1];
                let top = (v - r) * w;
                out.copy_from_slice(&s[top + u0..top + u1]);
                for dv in 1..=2 * r {
                    let o = (v - r + dv) * w;
                    for (a, b) in out.iter_mut().zip(&s[o + u0..o + u1]) {
                        *a += *b;
                    }
                }
            }
            let cc = &mut self.cc[row + u0..row + u1];
            let cb = &mut self.cb[row + u0..row + u1];
            cc.fill(0);
            cb.fill(0);
            for dv in 0..=2 * r {
                let o = (v - r + dv) * w;
                for ((a, b), (&zz, &bb)) in cc
                    .iter_mut()
                    .zip(cb.iter_mut())
                    .zip(z[o + u0..o + u1].iter().zip(&bad[o + u0..o + u1]))
                {
                    *a += (zz != 0.0) as u16;
                    *b += bb as u16;
                }
            }
        }
        // horizontal sums over columns u-r..=u+r, for the rows r0-r..r1+r: row v serves the
        // wanted pixels of rows v-r and v+r, in their columns
        for v in c.r0 - r..c.r1 + r {
            let (above, below) = (extent(v.wrapping_sub(r)), extent(v + r));
            let (c0, c1) = match (above.0 < above.1, below.0 < below.1) {
                (true, true) => (above.0.min(below.0), above.1.max(below.1)),
                (true, false) => above,
                (false, true) => below,
                (false, false) => continue,
            };
            let row = v * w;
            for (k, s) in src.iter().enumerate() {
                let out = &mut self.rs[k][row + c0..row + c1];
                out.copy_from_slice(&s[row + c0 - r..row + c1 - r]);
                for du in 1..=2 * r {
                    let o = row + c0 - r + du;
                    for (a, b) in out.iter_mut().zip(&s[o..o + (c1 - c0)]) {
                        *a += *b;
                    }
                }
            }
            let rc = &mut self.rc[row + c0..row + c1];
            rc.fill(0);
            for du in 0..=2 * r {
                let o = row + c0 - r + du;
                for (a, &zz) in rc.iter_mut().zip(&z[o..o + (c1 - c0)]) {
                    *a += (zz != 0.0) as u16;
                }
            }
        }
        let min_valid = r as u16 + 1;
        self.fill.clear();
        let [csx, csy, csz] = &self.cs;
        let [rsx, rsy, rsz] = &self.rs;
        for v in c.r0..c.r1 {
            let (a, b) = self.extent[v - c.r0];
            if a >= b {
                continue;
            }
            // the row's wanted span a..b, and what each pixel reads, as slices of its length:
            // the columns r to the left and right, the rows r above and below
            let n = b - a;
            let i0 = v * w + a;
            let (left, right, above, below) = (i0 - r, i0 + r, i0 - r * w, i0 + r * w);
            let (need, x, y, z) = (
                &need[i0..][..n],
                &x[i0..][..n],
                &y[i0..][..n],
                &z[i0..][..n],
            );
            let cb = &self.cb[left..][..n + 2 * r];
            let (ccl, ccr) = (&self.cc[left..][..n], &self.cc[right..][..n]);
            let (rct, rcb) = (&self.rc[above..][..n], &self.rc[below..][..n]);
            let csl = [&csx[left..][..n], &csy[left..][..n], &csz[left..][..n]];
            let csr = [&csx[right..][..n], &csy[right..][..n], &csz[right..][..n]];
            let rst = [&rsx[above..][..n], &rsy[above..][..n], &rsz[above..][..n]];
            let rsb = [&rsx[below..][..n], &rsy[below..][..n], &rsz[below..][..n]];
            let nx = &mut self.nx[i0..][..n];
            let ny = &mut self.ny[i0..][..n];
            let nz = &mut self.nz[i0..][..n];
            for k in 0..n {
                if need[k] == 0 || z[k] == 0.0 {
                    continue;
                }
                let normal = 'n: {
                    // the whole window must be one surface
                    if cb[k..=k + 2 * r].iter().any(|&c| c != 0) {
                        break 'n None;
                    }
                    // horizontal tangent: mean point of the column r to the right minus that
                    // of the column r to the left; vertical: of the row r below minus the row
                    // r above
                    let (cr, cl, rb, rt) = (ccr[k], ccl[k], rcb[k], rct[k]);
                    if cr < min_valid || cl < min_valid || rb < min_valid || rt < min_valid {
                        break 'n None;
                    }
                    let (fr, fl) = (1.0 / cr as f32, 1.0 / cl as f32);
                    let (fb, ft) = (1.0 / rb as f32, 1.0 / rt as f32);
                    let mut t1 = [0f32; 3];
                    let mut t2 = [0f32; 3];
                    for d in 0..3 {
                        t1[d] = csr[d][k] * fr - csl[d][k] * fl;
                        t2[d] = rsb[d][k] * fb - rst[d][k] * ft;
                    }
                    oriented(t1, t2, [x[k], y[k], z[k]])
                };
                match normal {
                    Some(nn) => {
                        nx[k] = nn[0];
                        ny[k] = nn[1];
                        nz[k] = nn[2];
                    }
                    None if shift => self.fill.push((i0 + k) as u32),
                    None => {}
                }
            }
        }
        if shift {
            self.shift_windows(w, r, c);
        }
    }

    /// For each wanted pixel of `c` left unknown (listed in `fill`): the normal of the
    /// nearest wanted pixel within `r` (a window shifted by up to `r`, so one that holds the
    /// pixel) whose own window is one surface.
    fn shift_windows(&mut self, w: usize, r: usize, c: Rect) {
        let ri = r as isize;
        if self.shifts.len() != ((2 * r + 1) * (2 * r + 1) - 1) {
            self.shifts.clear();
            for dv in -ri..=ri {
                for du in -ri..=ri {
                    if (du, dv) != (0, 0) {
                        self.shifts.push((du, dv));
                    }
                }
            }
            // nearest first; ties in a fixed order
            self.shifts
                .sort_by_key(|&(du, dv)| (du * du + dv * dv, dv, du));
        }
        let wi = w as isize;
        self.flat.clear();
        self.flat
            .extend(self.shifts.iter().map(|&(du, dv)| dv * wi + du));
        // each pixel's source first, then the copies: a source is a normal of its own window
        let (rows, cols) = (
            c.r0 + r..c.r1.saturating_sub(r),
            c.c0 + r..c.c1.saturating_sub(r),
        );
        let nz = &self.nz;
        let known = |q: usize| !nz[q].is_nan();
        self.source.clear();
        for &f in &self.fill {
            let i = f as usize;
            let (u, v) = (i % w, i / w);
            let found = if rows.contains(&v) && cols.contains(&u) {
                self.flat
                    .iter()
                    .map(|&d| (i as isize + d) as usize)
                    .find(|&q| known(q))
            } else {
                self.shifts.iter().find_map(|&(du, dv)| {
                    let (qu, qv) = (u as isize + du, v as isize + dv);
                    let inside = qu >= c.c0 as isize
                        && qu < c.c1 as isize
                        && qv >= c.r0 as isize
                        && qv < c.r1 as isize;
                    let q = (qv * wi + qu) as usize;
                    (inside && known(q)).then_some(q)
                })
            };
            // (itself: none)
            self.source.push(found.unwrap_or(i) as u32);
        }
        for (&i, &q) in self.fill.iter().zip(&self.source) {
            let (i, q) = (i as usize, q as usize);
            if q != i {
                self.nx[i] = self.nx[q];
                self.ny[i] = self.ny[q];
                self.nz[i] = self.nz[q];
                self.shifted[i] = 1;
            }
        }
    }
}

/// The unit normal of the tangents `t1` (horizontal) and `t2` (vertical), towards the
/// camera as seen from point `p`; None when they are parallel.
#[inline(always)]
fn oriented(t1: [f32; 3], t2: [f32; 3], p: [f32; 3]) -> Option<[f32; 3]> {
    // n = t2 x t1 points towards the camera for a surface facing it
    let nn = cross(t2, t1);
    let unit = normalize(nn)?;
    Some(if dot(nn, p) > 0.0 {
        scale(unit, -1.0)
    } else {
        unit
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [u8; 1600] = [1; 1600];

    fn full(w: usize, h: usize) -> Rect {
        Rect {
            c0: 0,
            c1: w,
            r0: 0,
            r1: h,
        }
    }

    /// The points of a `w` × `h` pinhole image (rays (u − 20, v − 15) / 100) at the depth
    /// `depth(u, ray x)` gives each pixel.
    fn image(w: usize, h: usize, depth: impl Fn(usize, f32) -> f32) -> [Vec<f32>; 3] {
        let (mut x, mut y, mut z) = (vec![0f32; w * h], vec![0f32; w * h], vec![0f32; w * h]);
        for v in 0..h {
            for u in 0..w {
                let (rx, ry) = ((u as f32 - 20.0) / 100.0, (v as f32 - 15.0) / 100.0);
                let zz = depth(u, rx);
                let i = v * w + u;
                (x[i], y[i], z[i]) = (rx * zz, ry * zz, zz);
            }
        }
        [x, y, z]
    }

    /// A plane z = 1 + 0.5 x seen by a pinhole camera: every normal is the plane's.
    #[test]
    fn a_tilted_plane_has_its_normal_everywhere_and_unknown_at_borders() {
        let (w, h) = (40usize, 30usize);
        // z = 1 + 0.5 x, x = rx z  =>  z = 1 / (1 - 0.5 rx)
        let [x, y, z] = image(w, h, |_, rx| 1.0 / (1.0 - 0.5 * rx));
        let bad = vec![0u8; w * h];
        let mut n = Normals::default();
        n.compute(w, h, &x, &y, &z, &bad, 2, full(w, h), &ALL, false);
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

    /// Two planes meeting at a depth step down column 20: a tilted one on the left
    /// (z = 1 + 0.5 x), one facing the camera 10 cm behind on the right.
    #[test]
    fn beside_a_step_shifted_windows_give_each_side_its_own_normal() {
        let (w, h) = (40usize, 30usize);
        let [x, y, z] = image(
            w,
            h,
            |u, rx| {
                if u < 20 {
                    1.0 / (1.0 - 0.5 * rx)
                } else {
                    1.2
                }
            },
        );
        let mut bad = vec![0u8; w * h];
        for v in 0..h {
            bad[v * w + 19] = 1;
        }
        let tilted = {
            let l = (0.25f32 + 1.0).sqrt();
            [0.5 / l, 0.0, -1.0 / l]
        };
        let facing = [0.0, 0.0, -1.0];
        let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let (mut plain, mut shifted) = (Normals::default(), Normals::default());
        plain.compute(w, h, &x, &y, &z, &bad, 2, full(w, h), &ALL, false);
        shifted.compute(w, h, &x, &y, &z, &bad, 2, full(w, h), &ALL, true);
        for v in 2..h - 2 {
            for u in 2..w - 2 {
                let i = v * w + u;
                // the step is marked at column 19: windows reaching it are not one surface
                let near = (17..=21).contains(&u);
                assert_eq!(plain.known(i), !near, "({u}, {v})");
                assert!(!plain.shifted(i));
                if !near {
                    // away from the step: the same normal, not shifted
                    assert_eq!(shifted.get(i), plain.get(i), "({u}, {v})");
                    assert!(!shifted.shifted(i));
                    continue;
                }
                // beside it: within r of a window on the pixel's own side (columns up to 16
                // on the left, from 22 on the right), except column 19, whose mark every
                // window holding it reads
                let side = if u < 20 { tilted } else { facing };
                if u == 19 {
                    assert!(!shifted.known(i), "({u}, {v})");
                } else {
                    assert!(shifted.shifted(i), "({u}, {v})");
                    assert!(dot(shifted.get(i), side) > 0.9999, "({u}, {v})");
                }
            }
        }
        // the image's border rows stay unknown: no window holds them
        assert!(!shifted.known(w + 5) && !shifted.shifted(w + 5));
        // a second image without the step: the shifted normals are forgotten
        shifted.compute(
            w,
            h,
            &x,
            &y,
            &vec![1.0; w * h],
            &vec![0; w * h],
            2,
            full(w, h),
            &ALL,
            true,
        );
        assert!((0..w * h).all(|i| !shifted.shifted(i)));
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
        n.compute(w, h, &x, &y, &z, &bad, 1, full(w, h), &ALL, false);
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
        n.compute(
            w,
            h,
            &x,
            &y,
            &z2,
            &vec![0u8; w * h],
            1,
            full(w, h),
            &ALL,
            false,
        );
        assert!(!n.known(10 * w + 10));
        assert!(
            (n.get(10 * w + 11)[2] + 1.0).abs() < 1e-6,
            "{:?}",
            n.get(10 * w + 11)
        );
        assert!((n.get(9 * w + 9)[2] + 1.0).abs() < 1e-6);
        // only the wanted pixels get normals, and the last image's are forgotten
        let want = Rect {
            c0: 3,
            c1: 6,
            r0: 4,
            r1: 5,
        };
        n.compute(w, h, &x, &y, &z, &bad, 1, want, &ALL, false);
        for i in 0..w * h {
            let (u, v) = (i % w, i / w);
            assert_eq!(n.known(i), (3..6).contains(&u) && v == 4, "({u}, {v})");
        }
        // too small an image, or nothing wanted: nothing known, no panic
        n.compute(
            2,
            2,
            &x[..4],
            &y[..4],
            &z[..4],
            &bad[..4],
            1,
            full(2, 2),
            &ALL,
            false,
        );
        assert!(!n.known(0));
        n.compute(
            w,
            h,
            &x,
            &y,
            &z,
            &bad,
            1,
            Rect {
                c0: 5,
                c1: 5,
                r0: 0,
                r1: h,
            },
            &ALL,
            false,
        );
        assert!((0..w * h).all(|i| !n.known(i)));
    }
}
