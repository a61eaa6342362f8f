//! Block bit-packing of small unsigned integers: the entropy stage of the `.xrec` recording
//! codec 3 ("delta + bit-pack", see `docs/recording-format.md`).
//!
//! Values are taken in blocks of [`BLOCK`] (the last block is padded with zeros). Each block is
//! one byte `b`, the bit width of its largest value (0 ..= the value type's width), followed by
//! `BLOCK * b / 8 = 4 b` bytes holding the block's values at `b` bits each, least significant
//! bit first: value `j` occupies bits `j·b .. (j+1)·b` of the block's little-endian bit string.
//!
//! Why not deflate: the prediction residuals of a depth or colour image are small, noisy
//! numbers that an LZ stage cannot match; bit-packing them costs a fraction of a bit per value
//! more than Huffman coding, and decodes an order of magnitude faster (no Huffman tables, no
//! back references; every block's width is known up front, so its unpacking is unrolled).
//!
//! [`unpack_u16`] / [`unpack_u8`] check every length and width: corrupt input is a
//! [`PackError`], never a panic or an out-of-bounds access.

/// Values per block.
pub const BLOCK: usize = 32;

/// Decoding errors, with the input offset where the problem was found.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PackError {
    #[error("bit-packed block at input offset {at} has width {width} bits, at most {max} allowed")]
    Width { at: usize, width: u8, max: u8 },
    #[error("bit-packed block at input offset {at} is cut off by the end of the input")]
    Truncated { at: usize },
    #[error("bit-packed data has {extra} bytes after the last block")]
    Trailing { extra: usize },
}

/// Bytes of a block's body at `width` bits a value.
fn block_bytes(width: u32) -> usize {
    BLOCK * width as usize / 8
}

/// Append the packed form of `values` to `out`.
pub fn pack_u16(values: &[u16], out: &mut Vec<u8>) {
    pack(values.iter().map(|&v| v as u32), values.len(), out)
}

/// Append the packed form of `values` to `out`.
pub fn pack_u8(values: &[u8], out: &mut Vec<u8>) {
    pack(values.iter().map(|&v| v as u32), values.len(), out)
}

fn pack(values: impl Iterator<Item = u32>, n: usize, out: &mut Vec<u8>) {
    let mut it = values;
    let mut block = [0u32; BLOCK];
    let mut done = 0;
    while done < n {
        let k = (n - done).min(BLOCK);
        block.fill(0);
        for slot in block.iter_mut().take(k) {
            *slot = it.next().unwrap_or(0);
        }
        done += k;
        let max = block.iter().fold(0, |m, &v| m | v);
        let width = 32 - max.leading_zeros();
        out.push(width as u8);
        let mut acc: u64 = 0;
        let mut bits = 0u32;
        for &v in &block {
            acc |= (v as u64) << bits;
            bits += width;
            while bits >= 8 {
                out.push(acc as u8);
                acc >>= 8;
                bits -= 8;
            }
        }
        debug_assert_eq!(bits, 0, "BLOCK * width is a multiple of 8");
    }
}

/// `match w { 0 => fill 0, 1 => unpack_block::<1>, ..., _ => the widest }` for one lane type.
macro_rules! unpack_by_width {
    ($b:expr, $w:expr, $dst:expr; $($n:literal)*; $widest:literal) => {
        match $w {
            0 => $dst.fill(0),
            $($n => unpack_block::<$n, _>($b, $dst),)*
            _ => unpack_block::<$widest, _>($b, $dst),
        }
    };
}

/// Unpack exactly `out.len()` values from `src` (all of it: trailing bytes are an error).
pub fn unpack_u16(src: &[u8], out: &mut [u16]) -> Result<(), PackError> {
    unpack(
        src,
        out,
        16,
        |b, w, dst: &mut [u16]| unpack_by_width!(b, w, dst; 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15; 16),
    )
}

/// Unpack exactly `out.len()` values from `src` (all of it: trailing bytes are an error).
pub fn unpack_u8(src: &[u8], out: &mut [u8]) -> Result<(), PackError> {
    unpack(
        src,
        out,
        8,
        |b, w, dst: &mut [u8]| unpack_by_width!(b, w, dst; 1 2 3 4 5 6 7; 8),
    )
}

/// A value type blocks unpack into.
trait Lane: Copy {
    fn from_u32(v: u32) -> Self;
}
impl Lane for u16 {
    fn from_u32(v: u32) -> Self {
        v as u16
    }
}
impl Lane for u8 {
    fn from_u32(v: u32) -> Self {
        v as u8
    }
}

fn unpack<T: Lane>(
    src: &[u8],
    out: &mut [T],
    max_width: u8,
    block: impl Fn(&[u8], u8, &mut [T]),
) -> Result<(), PackError> {
    let mut at = 0;
    let mut tail = [T::from_u32(0); BLOCK];
    for chunk in out.chunks_mut(BLOCK) {
        let width = *src.get(at).ok_or(PackError::Truncated { at })?;
        if width > max_width {
            return Err(PackError::Width {
                at,
                width,
                max: max_width,
            });
        }
        let len = block_bytes(width as u32);
        let body = src
            .get(at + 1..at + 1 + len)
            .ok_or(PackError::Truncated { at })?;
        if chunk.len() == BLOCK {
            block(body, width, chunk);
        } else {
            // The last, padded block.
            block(body, width, &mut tail);
            chunk.copy_from_slice(&tail[..chunk.len()]);
        }
        at += 1 + len;
    }
    if at != src.len() {
        return Err(PackError::Trailing {
            extra: src.len() - at,
        });
    }
    Ok(())
}

/// Unpack one full block of `W`-bit values (`body` is `4 W` bytes, `dst` [`BLOCK`] values).
/// Eight values take exactly `W` bytes, so the block is four groups, each read with one load
/// and split with constant shifts (`W` is a constant: the loops unroll).
#[inline(always)]
fn unpack_block<const W: usize, T: Lane>(body: &[u8], dst: &mut [T]) {
    let (body, dst) = (&body[..4 * W], &mut dst[..BLOCK]);
    for (src, out) in body.chunks_exact(W).zip(dst.chunks_exact_mut(8)) {
        if W <= 8 {
            let mut b = [0u8; 8];
            b[..W].copy_from_slice(src);
            let word = u64::from_le_bytes(b);
            let mask = (1u64 << W) - 1;
            for (k, o) in out.iter_mut().enumerate() {
                *o = T::from_u32(((word >> (k * W)) & mask) as u32);
            }
        } else {
            let mut b = [0u8; 16];
            b[..W].copy_from_slice(src);
            let word = u128::from_le_bytes(b);
            let mask = (1u128 << W) - 1;
            for (k, o) in out.iter_mut().enumerate() {
                *o = T::from_u32(((word >> (k * W)) & mask) as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_every_width_and_length() {
        for n in [0usize, 1, 31, 32, 33, 64, 100] {
            for width in 0..=16u32 {
                let v: Vec<u16> = (0..n)
                    .map(|i| {
                        ((i as u32).wrapping_mul(2654435761) >> 7) as u16
                            & ((1u32 << width) - 1) as u16
                    })
                    .collect();
                let mut p = Vec::new();
                pack_u16(&v, &mut p);
                assert!(
                    p.len() <= n.div_ceil(BLOCK) * (1 + 4 * width as usize),
                    "size"
                );
                let mut back = vec![0u16; n];
                unpack_u16(&p, &mut back).unwrap();
                assert_eq!(back, v, "n {n} width {width}");
            }
            let v: Vec<u8> = (0..n).map(|i| (i * 37 % 256) as u8).collect();
            let mut p = Vec::new();
            pack_u8(&v, &mut p);
            let mut back = vec![0u8; n];
            unpack_u8(&p, &mut back).unwrap();
            assert_eq!(back, v);
        }
    }

    #[test]
    fn the_block_width_is_the_largest_value_width() {
        let mut v = vec![0u16; 64];
        v[3] = 5; // 3 bits in the first block
        let mut p = Vec::new();
        pack_u16(&v, &mut p);
        assert_eq!(p[0], 3);
        assert_eq!(p[1 + 12], 0, "second block all zero");
        assert_eq!(p.len(), 1 + 12 + 1);
    }

    #[test]
    fn corrupt_input_is_an_error_not_a_panic() {
        let v: Vec<u16> = (0..40).collect();
        let mut p = Vec::new();
        pack_u16(&v, &mut p);
        let mut out = vec![0u16; 40];
        // Cut anywhere: truncated.
        for cut in 0..p.len() {
            assert!(unpack_u16(&p[..cut], &mut out).is_err(), "cut at {cut}");
        }
        // Too wide a block.
        let mut bad = p.clone();
        bad[0] = 17;
        assert_eq!(
            unpack_u16(&bad, &mut out),
            Err(PackError::Width {
                at: 0,
                width: 17,
                max: 16
            })
        );
        let mut u8s = vec![0u8; 40];
        let mut q = Vec::new();
        pack_u8(&u8s.clone(), &mut q);
        q[0] = 9;
        assert!(matches!(
            unpack_u8(&q, &mut u8s),
            Err(PackError::Width { .. })
        ));
        // Extra bytes.
        p.push(0);
        assert_eq!(
            unpack_u16(&p, &mut out),
            Err(PackError::Trailing { extra: 1 })
        );
    }
}
