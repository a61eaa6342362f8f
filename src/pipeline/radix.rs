//! LSD radix sort of packed `u64` keys (the voxel grid's cells, the Euclidean clusters' grid
//! cells): linear in the number of keys.

/// LSD radix sort of `v` by bits `[shift, shift + bits)`; lower bits ride along.
pub(crate) fn radix_sort(v: &mut Vec<u64>, scratch: &mut Vec<u64>, shift: u32, bits: u32) {
    if v.len() < 2 || bits == 0 {
        return;
    }
    if v.len() < 256 {
        v.sort_unstable_by_key(|x| x >> shift);
        return;
    }
    let passes = bits.div_ceil(12);
    let digit = bits.div_ceil(passes);
    let buckets = 1usize << digit;
    let dmask = (buckets - 1) as u64;
    scratch.clear();
    scratch.resize(v.len(), 0);
    let mut count = vec![0usize; buckets];
    for p in 0..passes {
        let sh = shift + p * digit;
        count.iter_mut().for_each(|c| *c = 0);
        for &x in v.iter() {
            count[((x >> sh) & dmask) as usize] += 1;
        }
        if count.contains(&v.len()) {
            continue; // every element has the same digit: nothing to do
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let t = *c;
            *c = sum;
            sum += t;
        }
        for &x in v.iter() {
            let d = ((x >> sh) & dmask) as usize;
            scratch[count[d]] = x;
            count[d] += 1;
        }
        std::mem::swap(v, scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_sort_matches_std_sort() {
        let mut v: Vec<u64> = (0..5000u64)
            .map(|i| ((i * 7919 % 3001) << 13) | i)
            .collect();
        let mut want = v.clone();
        want.sort_by_key(|x| x >> 13);
        let mut s = Vec::new();
        radix_sort(&mut v, &mut s, 13, 12);
        assert_eq!(
            v.iter().map(|x| x >> 13).collect::<Vec<_>>(),
            want.iter().map(|x| x >> 13).collect::<Vec<_>>()
        );
        // stable: ties keep the original (index) order
        for w in v.windows(2) {
            if w[0] >> 13 == w[1] >> 13 {
                assert!(w[0] < w[1]);
            }
        }
    }
}
