//! The payload codecs' filters (left-neighbour and up-neighbour deltas, zig-zag coding) and
//! deflate / inflate.

use flate2::{read::DeflateDecoder, write::DeflateEncoder, Compression};
use std::io::{Read, Write};

pub(super) fn zigzag(d: i16) -> u16 {
    ((d << 1) ^ (d >> 15)) as u16
}
pub(super) fn unzigzag(z: u16) -> i16 {
    ((z >> 1) as i16) ^ -((z & 1) as i16)
}

/// Depth → zig-zag coded prediction residuals, one per pixel. The prediction is the left
/// neighbour; the first pixel of a row: the pixel above; the very first pixel: 0.
pub(super) fn filter_depth(depth: &[u16], w: usize, out: &mut Vec<u16>) {
    out.clear();
    out.resize(depth.len(), 0);
    for (y, (row, res)) in depth.chunks(w).zip(out.chunks_mut(w)).enumerate() {
        let mut pred = if y > 0 { depth[(y - 1) * w] } else { 0 };
        for (&d, r) in row.iter().zip(res.iter_mut()) {
            *r = zigzag(d.wrapping_sub(pred) as i16);
            pred = d;
        }
    }
}

/// Residuals → depth (the inverse of [`filter_depth`]); `res(i)` gives pixel i's residual.
#[inline(always)]
pub(super) fn unfilter_depth_with(w: usize, depth: &mut [u16], res: impl Fn(usize) -> u16) {
    let mut above = 0u16;
    for (y, row) in depth.chunks_mut(w).enumerate() {
        let mut pred = above;
        for (x, d) in row.iter_mut().enumerate() {
            *d = pred.wrapping_add(unzigzag(res(y * w + x)) as u16);
            pred = *d;
        }
        above = row[0];
    }
}

/// Codec 2's planes (all low bytes, then all high bytes) → depth.
pub(super) fn unfilter_depth_planes(planes: &[u8], w: usize, depth: &mut [u16]) {
    let (lo, hi) = planes.split_at(depth.len());
    unfilter_depth_with(w, depth, |i| lo[i] as u16 | (hi[i] as u16) << 8)
}

/// Codec 2's depth planes from the residuals.
pub(super) fn planes_of(res: &[u16], out: &mut Vec<u8>) {
    let n = res.len();
    out.clear();
    out.resize(2 * n, 0);
    let (lo, hi) = out.split_at_mut(n);
    for ((l, h), &z) in lo.iter_mut().zip(hi.iter_mut()).zip(res) {
        *l = z as u8;
        *h = (z >> 8) as u8;
    }
}

/// Codec 2's colour filter, RGB888 → per-channel byte residuals: each byte minus the same
/// channel of the left pixel (first pixel of a row: of the pixel above; very first pixel: 0),
/// wrapping.
pub(super) fn filter_color(rgb: &[u8], w: usize, out: &mut Vec<u8>) {
    let stride = 3 * w;
    out.clear();
    out.resize(rgb.len(), 0);
    for (y, (row, res)) in rgb.chunks(stride).zip(out.chunks_mut(stride)).enumerate() {
        for c in 0..3.min(row.len()) {
            let pred = if y > 0 { rgb[(y - 1) * stride + c] } else { 0 };
            res[c] = row[c].wrapping_sub(pred);
        }
        for i in 3..row.len() {
            res[i] = row[i].wrapping_sub(row[i - 3]);
        }
    }
}

/// The inverse of [`filter_color`], in place. The running prediction of each channel stays
/// in a register (reading it back from the byte just written, 3 bytes earlier, would wait on
/// store-to-load forwarding for every byte).
pub(super) fn unfilter_color(buf: &mut [u8], w: usize) {
    let mut above = [0u8; 3];
    for row in buf.chunks_mut(3 * w) {
        let [mut r, mut g, mut b] = above;
        for px in row.chunks_exact_mut(3) {
            r = r.wrapping_add(px[0]);
            g = g.wrapping_add(px[1]);
            b = b.wrapping_add(px[2]);
            px[0] = r;
            px[1] = g;
            px[2] = b;
        }
        if row.len() >= 3 {
            above = [row[0], row[1], row[2]];
        }
    }
}

/// Codec 3's filter: each value minus the one directly above it (first row: minus the one
/// `left` places before it, i.e. the same channel of the left pixel; the first pixel: 0),
/// zig-zag coded. `stride` values make a row. Predicting from above makes the inverse a
/// plain element-wise sum of two rows, which vectorises: decoding is bound by memory, not by
/// a chain of additions along the row.
pub(super) fn filter_up<T: UpLane>(v: &[T], stride: usize, left: usize, out: &mut Vec<T>) {
    out.clear();
    out.resize(v.len(), T::ZERO);
    let first = stride.min(v.len());
    for i in 0..first {
        let pred = if i >= left { v[i - left] } else { T::ZERO };
        out[i] = v[i].residual(pred);
    }
    for ((res, row), above) in out[first..]
        .chunks_mut(stride)
        .zip(v[first..].chunks(stride))
        .zip(v.chunks(stride))
    {
        for ((r, &x), &a) in res.iter_mut().zip(row).zip(above) {
            *r = x.residual(a);
        }
    }
}

/// The inverse of [`filter_up`], in place.
pub(super) fn unfilter_up<T: UpLane>(v: &mut [T], stride: usize, left: usize) {
    let first = stride.min(v.len());
    for i in 0..first {
        let pred = if i >= left { v[i - left] } else { T::ZERO };
        v[i] = v[i].restore(pred);
    }
    let mut y = 1;
    while y * stride < v.len() {
        let (done, rest) = v.split_at_mut(y * stride);
        let above = &done[(y - 1) * stride..];
        let n = stride.min(rest.len());
        let row = &mut rest[..n];
        for (x, &a) in row.iter_mut().zip(above) {
            *x = x.restore(a);
        }
        y += 1;
    }
}

/// A value [`filter_up`] works on: wrapping difference, zig-zag coded.
pub(super) trait UpLane: Copy {
    const ZERO: Self;
    fn residual(self, pred: Self) -> Self;
    fn restore(self, pred: Self) -> Self;
}

/// Wrapping difference to the prediction, zig-zag coded with `$zig` (and back with `$unzig`).
macro_rules! up_lane {
    ($t:ty, $signed:ty, $zig:ident, $unzig:ident) => {
        impl UpLane for $t {
            const ZERO: $t = 0;
            #[inline(always)]
            fn residual(self, pred: $t) -> $t {
                $zig(self.wrapping_sub(pred) as $signed)
            }
            #[inline(always)]
            fn restore(self, pred: $t) -> $t {
                pred.wrapping_add($unzig(self) as $t)
            }
        }
    };
}
up_lane!(u16, i16, zigzag, unzigzag);
up_lane!(u8, i8, zigzag8, unzigzag8);

fn zigzag8(d: i8) -> u8 {
    ((d << 1) ^ (d >> 7)) as u8
}
fn unzigzag8(z: u8) -> i8 {
    ((z >> 1) as i8) ^ -((z & 1) as i8)
}

pub(super) fn deflate(data: &[u8], level: Compression, out: &mut Vec<u8>) -> std::io::Result<()> {
    out.clear();
    let mut e = DeflateEncoder::new(std::mem::take(out), level);
    e.write_all(data)?;
    *out = e.finish()?;
    Ok(())
}

/// Inflate `src` into exactly `dst.len()` bytes, with nothing left over.
pub(super) fn inflate_exact(src: &[u8], dst: &mut [u8]) -> Result<(), String> {
    let mut d = DeflateDecoder::new(src);
    let mut n = 0;
    while n < dst.len() {
        match d.read(&mut dst[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(format!("deflate: {e}")),
        }
    }
    if n < dst.len() {
        return Err(format!("decompresses to {n} bytes, expected {}", dst.len()));
    }
    let mut extra = [0u8; 1];
    match d.read(&mut extra) {
        Ok(0) => Ok(()),
        Ok(_) => Err(format!("decompresses to more than {} bytes", dst.len())),
        Err(e) => Err(format!("deflate: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_invert() {
        let w = 7;
        let depth: Vec<u16> = (0..w * 5)
            .map(|i| {
                if i % 11 == 0 {
                    0
                } else {
                    500 + (i * 37 % 900) as u16
                }
            })
            .collect();
        let mut res = Vec::new();
        filter_depth(&depth, w, &mut res);
        let mut up = Vec::new();
        filter_up(&depth, w, 1, &mut up);
        unfilter_up(&mut up, w, 1);
        assert_eq!(up, depth);
        let mut planes = Vec::new();
        planes_of(&res, &mut planes);
        let mut back = vec![0u16; depth.len()];
        unfilter_depth_planes(&planes, w, &mut back);
        assert_eq!(back, depth);
        let rgb: Vec<u8> = (0..w * 5 * 3).map(|i| (i * 91 % 256) as u8).collect();
        let mut f = Vec::new();
        filter_color(&rgb, w, &mut f);
        unfilter_color(&mut f, w);
        assert_eq!(f, rgb);
        filter_up(&rgb, 3 * w, 3, &mut f);
        unfilter_up(&mut f, 3 * w, 3);
        assert_eq!(f, rgb);
        // A last row shorter than the others, and a single row.
        filter_up(&rgb[..3 * w * 2 + 6], 3 * w, 3, &mut f);
        unfilter_up(&mut f, 3 * w, 3);
        assert_eq!(f, &rgb[..3 * w * 2 + 6]);
        filter_up(&rgb[..3 * w], 3 * w, 3, &mut f);
        unfilter_up(&mut f, 3 * w, 3);
        assert_eq!(f, &rgb[..3 * w]);
        for d in [0i16, 1, -1, 1000, -1000, i16::MAX, i16::MIN] {
            assert_eq!(unzigzag(zigzag(d)), d);
        }
        for d in i8::MIN..=i8::MAX {
            assert_eq!(unzigzag8(zigzag8(d)), d);
        }
    }

    /// The filters are the ones version 1 documented (codec 2): the old byte-by-byte
    /// definitions give the same residuals.
    #[test]
    fn filters_match_the_version_1_definition() {
        let w = 5;
        let depth: Vec<u16> = (0..w * 4).map(|i| (i * 7919 % 3000) as u16).collect();
        let mut res = Vec::new();
        filter_depth(&depth, w, &mut res);
        for i in 0..depth.len() {
            let pred = if i % w != 0 {
                depth[i - 1]
            } else if i >= w {
                depth[i - w]
            } else {
                0
            };
            assert_eq!(
                res[i],
                zigzag(depth[i].wrapping_sub(pred) as i16),
                "pixel {i}"
            );
        }
        let rgb: Vec<u8> = (0..w * 4 * 3).map(|i| (i * 53 % 256) as u8).collect();
        let mut f = Vec::new();
        filter_color(&rgb, w, &mut f);
        let stride = 3 * w;
        for i in 0..rgb.len() {
            let pred = if i % stride >= 3 {
                rgb[i - 3]
            } else if i >= stride {
                rgb[i - stride]
            } else {
                0
            };
            assert_eq!(f[i], rgb[i].wrapping_sub(pred), "byte {i}");
        }
    }
}
