//! Convex hulls of pixel sets in the image (the colour and rim cues compare shapes by how
//! much of their hull they fill).

/// The convex hull (counter-clockwise, pixel corners) of a pixel set given as its per-row
/// extents (v, first u, last u), rows in ascending order ([`rows`]).
pub fn hull(rows: &[(i64, i64, i64)]) -> Vec<(i64, i64)> {
    debug_assert!(
        rows.windows(2).all(|w| w[0].0 < w[1].0),
        "rows in ascending order, as `rows` gives them"
    );
    // Each row's pixels span the corners u0..=u1+1 on the lines v and v + 1. On one line only
    // the leftmost and rightmost corners can be vertices (the others lie between them), and
    // with the rows in ascending order the lines come in ascending order too: the corners,
    // taken as (v, u), arrive sorted, and the monotone chain needs no sort.
    let mut lines: Vec<(i64, i64, i64)> = Vec::with_capacity(2 * rows.len());
    for &(v, u0, u1) in rows {
        for y in [v, v + 1] {
            match lines.last_mut() {
                Some(l) if l.0 == y => {
                    l.1 = l.1.min(u0);
                    l.2 = l.2.max(u1 + 1);
                }
                _ => lines.push((y, u0, u1 + 1)),
            }
        }
    }
    let mut swapped: Vec<(i64, i64)> = Vec::with_capacity(2 * lines.len());
    for &(y, a, b) in &lines {
        swapped.push((y, a));
        if b != a {
            swapped.push((y, b));
        }
    }
    // the hull of the mirrored points, mirrored back: the same vertices, turning the other
    // way, so reversed to stay counter-clockwise
    let mut h = monotone_chain(&swapped);
    h.reverse();
    h.iter().map(|&(y, x)| (x, y)).collect()
}

/// The convex hull of two hulls together (the hull of the union of two pixel sets).
pub fn joined(a: &[(i64, i64)], b: &[(i64, i64)]) -> Vec<(i64, i64)> {
    hull_of(a.iter().chain(b).copied().collect())
}

/// The convex hull of points (Andrew's monotone chain).
fn hull_of(mut pts: Vec<(i64, i64)>) -> Vec<(i64, i64)> {
    pts.sort_unstable();
    pts.dedup();
    monotone_chain(&pts)
}

/// The convex hull of points sorted and without repeats (Andrew's monotone chain).
fn monotone_chain(pts: &[(i64, i64)]) -> Vec<(i64, i64)> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let cross = |o: (i64, i64), a: (i64, i64), b: (i64, i64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut h: Vec<(i64, i64)> = Vec::with_capacity(pts.len() + 1);
    for pass in 0..2 {
        let start = h.len();
        let push = |p: (i64, i64), h: &mut Vec<(i64, i64)>| {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0 {
                h.pop();
            }
            h.push(p);
        };
        if pass == 0 {
            pts.iter().for_each(|&p| push(p, &mut h));
        } else {
            pts.iter().rev().for_each(|&p| push(p, &mut h));
        }
        h.pop();
    }
    h
}

/// Area of a polygon (shoelace).
pub fn area(poly: &[(i64, i64)]) -> f64 {
    if poly.len() < 3 {
        return 0.0;
    }
    let mut a2 = 0i64;
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        a2 += p.0 * q.1 - q.0 * p.1;
    }
    a2.abs() as f64 / 2.0
}

#[cfg(test)]
/// True if the centre of pixel (u, v) is inside the convex polygon `poly` (counter-clockwise
/// as [`hull`] makes it, in image coordinates).
pub fn contains(poly: &[(i64, i64)], u: i64, v: i64) -> bool {
    if poly.len() < 3 {
        return false;
    }
    // doubled coordinates: the pixel centre is (2u + 1, 2v + 1)
    let (x, y) = (2 * u + 1, 2 * v + 1);
    let mut sign = 0i64;
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        let c = (2 * q.0 - 2 * p.0) * (y - 2 * p.1) - (2 * q.1 - 2 * p.1) * (x - 2 * p.0);
        if c != 0 {
            if sign != 0 && c.signum() != sign {
                return false;
            }
            sign = c.signum();
        }
    }
    true
}

/// The columns `[first, last]` whose pixel centres lie in the convex polygon `poly` on row
/// `v` (None where the row misses it).
pub fn span(poly: &[(i64, i64)], v: i64) -> Option<(f64, f64)> {
    if poly.len() < 3 {
        return None;
    }
    let y = v as f64 + 0.5;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        let (py, qy) = (p.1 as f64, q.1 as f64);
        if (py <= y && y <= qy) || (qy <= y && y <= py) {
            let x = if py == qy {
                lo = lo.min(p.0 as f64);
                hi = hi.max(p.0 as f64);
                q.0 as f64
            } else {
                p.0 as f64 + (y - py) / (qy - py) * (q.0 - p.0) as f64
            };
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    // pixel u's centre is u + 0.5
    (lo <= hi).then_some((lo - 0.5, hi - 0.5))
}

/// The per-row extents of the pixels `px` (indices, ascending) of an image `gw` wide.
pub fn rows(px: &[u32], gw: usize) -> Vec<(i64, i64, i64)> {
    let mut rows: Vec<(i64, i64, i64)> = Vec::new();
    // ascending indices: a row's pixels come together, its first is its leftmost and its
    // last its rightmost, so the row's end is found by bisection
    let gw = gw.max(1);
    let mut k = 0;
    while k < px.len() {
        let v = px[k] as usize / gw;
        let (start, end) = (v * gw, (v + 1) * gw);
        let first = px[k] as usize;
        k += px[k..].partition_point(|&i| (i as usize) < end);
        let last = px[k - 1] as usize;
        rows.push((v as i64, (first - start) as i64, (last - start) as i64));
    }
    rows
}

/// Concavity (hull area minus pixel count) of the pixels `px` (indices, ascending) of an
/// image `gw` wide.
pub fn concavity(px: &[u32], gw: usize) -> f64 {
    area(&hull(&rows(px, gw))) - px.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngCore, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn hull_and_concavity_of_pixel_sets() {
        let gw = 20;
        // a 4 x 3 rectangle: convex, hull = area
        let rect: Vec<u32> = (0..3)
            .flat_map(|v| (0..4).map(move |u| (v * gw + u) as u32))
            .collect();
        assert!(concavity(&rect, gw).abs() < 1e-9);
        let h = hull(&rows(&rect, gw));
        assert!(contains(&h, 0, 0) && contains(&h, 3, 2) && !contains(&h, 4, 0));
        // an L: rows 0-1 four wide, rows 2-5 one wide: hull covers the notch
        let l: Vec<u32> = (0..6u32)
            .flat_map(|v| {
                let w = if v < 2 { 4 } else { 1 };
                (0..w).map(move |u| v * gw as u32 + u)
            })
            .collect();
        assert!(concavity(&l, gw) > 4.0, "{}", concavity(&l, gw));
        let h = hull(&rows(&l, gw));
        assert!(contains(&h, 1, 2) && !contains(&h, 3, 5));
        // the span of a row agrees with the point test
        for v in -1..8 {
            for u in -1..6 {
                let inside = span(&h, v).is_some_and(|(a, b)| (u as f64) >= a && (u as f64) <= b);
                assert_eq!(inside, contains(&h, u, v), "({u}, {v})");
            }
        }
        // the hull of two hulls is the hull of both sets
        let mut both = [rect.clone(), l.clone()].concat();
        both.sort_unstable();
        both.dedup();
        let j = joined(&hull(&rows(&rect, gw)), &h);
        assert!((area(&j) - area(&hull(&rows(&both, gw)))).abs() < 1e-9);
        assert_eq!(area(&hull(&[])), 0.0);
    }

    /// The hull of a pixel set from its rows (no sort) has the vertices, area and turning of
    /// the hull of all its pixels' corners sorted.
    #[test]
    fn the_hull_from_rows_is_the_hull_of_every_pixel_corner() {
        let gw = 40usize;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x2545_f491_4f6c_dd1du64);
        let mut next = move || rng.next_u64();
        for trial in 0..300 {
            let density = 1 + trial % 7;
            let px: Vec<u32> = (0..gw * 30)
                .filter(|_| next() % 8 < density as u64)
                .map(|i| i as u32)
                .take(1 + trial * 3)
                .collect();
            let mut corners = Vec::new();
            for &i in &px {
                let (u, v) = ((i as usize % gw) as i64, (i as usize / gw) as i64);
                corners.extend([(u, v), (u + 1, v), (u, v + 1), (u + 1, v + 1)]);
            }
            let want = hull_of(corners);
            let got = hull(&rows(&px, gw));
            let (mut a, mut b) = (want.clone(), got.clone());
            a.sort_unstable();
            b.sort_unstable();
            assert_eq!(a, b, "trial {trial}");
            assert_eq!(area(&got), area(&want));
            // counter-clockwise: every turn is to the same side as the sorted hull's
            let turn = |h: &[(i64, i64)]| {
                let n = h.len();
                (0..n).all(|k| {
                    let (o, p, q) = (h[k], h[(k + 1) % n], h[(k + 2) % n]);
                    (p.0 - o.0) * (q.1 - o.1) - (p.1 - o.1) * (q.0 - o.0) > 0
                })
            };
            assert!(turn(&want) && turn(&got), "trial {trial}: {got:?}");
        }
    }
}
