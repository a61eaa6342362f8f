//! Convex hulls of pixel sets in the image (the colour and rim cues compare shapes by how
//! much of their hull they fill).

/// The convex hull (counter-clockwise, pixel corners) of a pixel set given as its per-row
/// extents (v, first u, last u).
pub fn hull(rows: &[(i64, i64, i64)]) -> Vec<(i64, i64)> {
    let mut pts: Vec<(i64, i64)> = Vec::with_capacity(4 * rows.len());
    for &(v, u0, u1) in rows {
        pts.extend([(u0, v), (u1 + 1, v), (u0, v + 1), (u1 + 1, v + 1)]);
    }
    pts.sort_unstable();
    pts.dedup();
    if pts.len() < 3 {
        return pts;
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

/// The per-row extents of the pixels `px` (indices, ascending) of an image `gw` wide.
pub fn rows(px: &[u32], gw: usize) -> Vec<(i64, i64, i64)> {
    let mut rows: Vec<(i64, i64, i64)> = Vec::new();
    for &i in px {
        let (u, v) = ((i as usize % gw) as i64, (i as usize / gw) as i64);
        match rows.last_mut() {
            Some(r) if r.0 == v => {
                r.1 = r.1.min(u);
                r.2 = r.2.max(u);
            }
            _ => rows.push((v, u, u)),
        }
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
        assert_eq!(area(&hull(&[])), 0.0);
    }
}
