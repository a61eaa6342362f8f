//! LZF (Marc Lehmann's liblzf format), as used by PCD `DATA binary_compressed`.
//!
//! The stream is a sequence of chunks, each starting with a control byte `c`:
//! - `c < 32`: a literal run, the next `c + 1` bytes are copied verbatim;
//! - otherwise a back reference: `len = c >> 5` (if 7, add the next byte), offset
//!   `((c & 0x1f) << 8) + next byte + 1` back from the current output end, `len + 2` bytes copied
//!   (the source may overlap the destination, like RLE).
//!
//! [`decompress`] checks every read and write: corrupt input gives an [`LzfError`], never a panic
//! or an out-of-bounds access. [`compress`] is a small greedy hash-chain-free compressor (one
//! hash slot per 3-byte prefix), enough for writing test files.

/// Decompression errors, with the input offset where the problem was found.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LzfError {
    #[error("LZF literal run of {len} bytes at input offset {at} runs past the end of the input")]
    LiteralPastInput { at: usize, len: usize },
    #[error("LZF back reference at input offset {at} is cut off by the end of the input")]
    RefPastInput { at: usize },
    #[error(
        "LZF back reference at input offset {at} points {offset} bytes back, but only {written} \
         bytes have been produced"
    )]
    RefBeforeStart {
        at: usize,
        offset: usize,
        written: usize,
    },
    #[error("LZF output would exceed the expected {expected} bytes (chunk at input offset {at})")]
    OutputOverflow { at: usize, expected: usize },
    #[error("LZF output is {got} bytes, expected {expected}")]
    WrongLength { got: usize, expected: usize },
}

/// Decompress `input`, which must expand to exactly `expected_len` bytes.
pub fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>, LzfError> {
    // Never trust the declared size for the allocation beyond what the input can produce
    // (a back reference yields at most 264 bytes from 3 input bytes).
    let mut out =
        Vec::with_capacity(expected_len.min(input.len().saturating_mul(90).saturating_add(64)));
    decompress_into(input, expected_len, &mut out)?;
    Ok(out)
}

/// Decompress `input` appending to `out`; exactly `expected_len` bytes must be produced.
pub fn decompress_into(
    input: &[u8],
    expected_len: usize,
    out: &mut Vec<u8>,
) -> Result<(), LzfError> {
    let base = out.len();
    let mut ip = 0usize;
    while ip < input.len() {
        let at = ip;
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            if ip + len > input.len() {
                return Err(LzfError::LiteralPastInput { at, len });
            }
            if out.len() - base + len > expected_len {
                return Err(LzfError::OutputOverflow {
                    at,
                    expected: expected_len,
                });
            }
            out.extend_from_slice(&input[ip..ip + len]);
            ip += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let Some(&b) = input.get(ip) else {
                    return Err(LzfError::RefPastInput { at });
                };
                len += b as usize;
                ip += 1;
            }
            let Some(&lo) = input.get(ip) else {
                return Err(LzfError::RefPastInput { at });
            };
            ip += 1;
            let offset = ((ctrl & 0x1f) << 8) + lo as usize + 1;
            let len = len + 2;
            let written = out.len() - base;
            if offset > written {
                return Err(LzfError::RefBeforeStart {
                    at,
                    offset,
                    written,
                });
            }
            if written + len > expected_len {
                return Err(LzfError::OutputOverflow {
                    at,
                    expected: expected_len,
                });
            }
            let start = out.len() - offset;
            if offset >= len {
                out.extend_from_within(start..start + len);
            } else {
                // Overlapping copy: byte by byte.
                for k in 0..len {
                    let b = out[start + k];
                    out.push(b);
                }
            }
        }
    }
    let got = out.len() - base;
    if got != expected_len {
        return Err(LzfError::WrongLength {
            got,
            expected: expected_len,
        });
    }
    Ok(())
}

const HASH_BITS: u32 = 14;
const MAX_OFF: usize = 1 << 13;
const MAX_REF: usize = (1 << 8) + (1 << 3); // 264
const MAX_LIT: usize = 1 << 5; // 32

/// Compress `input` into the LZF format understood by [`decompress`] (and liblzf/PCL).
pub fn compress(input: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(input.len() / 2 + 16);
    let mut table = vec![usize::MAX; 1 << HASH_BITS];
    let hash = |p: &[u8]| -> usize {
        let v = (p[0] as u32) << 16 | (p[1] as u32) << 8 | p[2] as u32;
        (v.wrapping_mul(2_654_435_761) >> (32 - HASH_BITS)) as usize
    };
    let mut lit_start = 0usize; // start of the pending literal run
    let mut ip = 0usize;
    let flush_lits = |out: &mut Vec<u8>, from: usize, to: usize| {
        let mut s = from;
        while s < to {
            let n = (to - s).min(MAX_LIT);
            out.push((n - 1) as u8);
            out.extend_from_slice(&input[s..s + n]);
            s += n;
        }
    };
    while ip + 2 < input.len() {
        let h = hash(&input[ip..ip + 3]);
        let cand = table[h];
        table[h] = ip;
        if cand != usize::MAX && ip - cand <= MAX_OFF && input[cand..cand + 3] == input[ip..ip + 3]
        {
            let max = (input.len() - ip).min(MAX_REF);
            let mut len = 3;
            while len < max && input[cand + len] == input[ip + len] {
                len += 1;
            }
            flush_lits(&mut out, lit_start, ip);
            let off = ip - cand - 1;
            let l = len - 2;
            if l < 7 {
                out.push(((l << 5) | (off >> 8)) as u8);
            } else {
                out.push(((7 << 5) | (off >> 8)) as u8);
                out.push((l - 7) as u8);
            }
            out.push((off & 0xff) as u8);
            // Index a couple of positions inside the match so later data can refer to it.
            for k in 1..len.min(4) {
                let p = ip + k;
                if p + 2 < input.len() {
                    table[hash(&input[p..p + 3])] = p;
                }
            }
            ip += len;
            lit_start = ip;
        } else {
            ip += 1;
        }
    }
    flush_lits(&mut out, lit_start, input.len());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_various_inputs() {
        let mut inputs: Vec<Vec<u8>> = vec![
            vec![],
            vec![7],
            vec![1, 2],
            vec![0; 10_000],
            (0..5000u32).map(|i| (i % 7) as u8).collect(),
            (0..20_000u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 24) as u8)
                .collect(),
        ];
        inputs.push(b"abcabcabcabcabcabcabcabcabcabc hello hello hello world".to_vec());
        for inp in inputs {
            let c = compress(&inp);
            let d = decompress(&c, inp.len()).unwrap();
            assert_eq!(d, inp);
        }
        // Repetitive data really compresses.
        assert!(compress(&[0u8; 10_000]).len() < 200);
    }

    #[test]
    fn decodes_hand_made_stream() {
        // literal "ab", then back ref offset 2 len 4 -> "abab" + "ab"? len field 2 => 4 bytes.
        let stream = [1u8, b'a', b'b', (2 << 5), 1];
        assert_eq!(decompress(&stream, 6).unwrap(), b"ababab");
    }

    #[test]
    fn corrupt_streams_are_errors() {
        assert!(matches!(
            decompress(&[5, 1, 2], 6),
            Err(LzfError::LiteralPastInput { .. })
        ));
        assert!(matches!(
            decompress(&[0, 1, 0x20], 3),
            Err(LzfError::RefPastInput { .. })
        ));
        assert!(matches!(
            decompress(&[0, 1, 0x20, 5], 4),
            Err(LzfError::RefBeforeStart { .. })
        ));
        assert!(matches!(
            decompress(&[2, 1, 2, 3], 2),
            Err(LzfError::OutputOverflow { .. })
        ));
        assert!(matches!(
            decompress(&[1, 1, 2], 3),
            Err(LzfError::WrongLength { .. })
        ));
        // Every truncation and every byte flip of a real stream: error or some output, no panic.
        let data: Vec<u8> = (0..3000u32).map(|i| ((i / 3) % 11) as u8).collect();
        let c = compress(&data);
        for n in 0..c.len() {
            let _ = decompress(&c[..n], data.len());
        }
        for i in 0..c.len() {
            let mut m = c.clone();
            m[i] ^= 0xA5;
            let _ = decompress(&m, data.len());
        }
    }
}
