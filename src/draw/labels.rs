//! Label placement: every object's label in the image, none over another, none outside, each
//! as close to its object as the others allow, with a leader line when it had to move away.
//!
//! Greedy, in order of the objects' tops (top first): a label tries the spots next to its
//! box (above, below, right, left), moved inside the image; the first clear of the labels
//! already placed, of the reserved areas (the header) and of the objects' boxes (its own
//! too) wins. Failing all of them, the spot nearest to "above its box" (square rings of
//! growing radius, a 2-pixel lattice over the whole image) clear of labels and boxes, else
//! the nearest clear of labels only. A label that fits nowhere is not placed
//! ([`Placement::rect`] None): the caller can retry with smaller labels.

use super::image::{Image, Rect, Rgb};

/// Where one label went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    /// The label's rectangle (corners inclusive), None if it fits nowhere.
    pub rect: Option<Rect>,
    /// True when the label is away from its box (a leader line joins them).
    pub moved: bool,
}

fn overlaps(a: &Rect, b: &Rect) -> bool {
    a.x0 <= b.x1 && b.x0 <= a.x1 && a.y0 <= b.y1 && b.y0 <= a.y1
}

/// Gap between two rectangles in pixels (0 when they touch or overlap), Chebyshev.
fn gap(a: &Rect, b: &Rect) -> i32 {
    let dx = (b.x0 - a.x1).max(a.x0 - b.x1).max(0);
    let dy = (b.y0 - a.y1).max(a.y0 - b.y1).max(0);
    dx.max(dy)
}

/// Place labels of `sizes[i] = (w, h)` for objects whose boxes are `anchors[i]` in a
/// `width`×`height` image, keeping clear of `reserved`.
pub fn place(
    anchors: &[Rect],
    sizes: &[(i32, i32)],
    width: i32,
    height: i32,
    reserved: &[Rect],
) -> Vec<Placement> {
    let mut order: Vec<usize> = (0..anchors.len()).collect();
    order.sort_by_key(|&i| (anchors[i].y0, anchors[i].x0, i));
    let mut placed: Vec<Rect> = reserved.to_vec();
    let mut out = vec![
        Placement {
            rect: None,
            moved: false,
        };
        anchors.len()
    ];
    for &i in &order {
        let (w, h) = sizes[i];
        let a = anchors[i];
        if w > width || h > height {
            continue;
        }
        let at = |x: i32, y: i32| Rect {
            x0: x.clamp(0, width - w),
            y0: y.clamp(0, height - h),
            x1: x.clamp(0, width - w) + w - 1,
            y1: y.clamp(0, height - h) + h - 1,
        };
        let free = |r: &Rect| !placed.iter().any(|p| overlaps(p, r));
        // Covering a box hides it, its own included.
        let covers = |r: &Rect| anchors.iter().any(|b| overlaps(r, b));
        let near = [
            at(a.x0, a.y0 - h - 1),
            at(a.x0, a.y1 + 2),
            at(a.x1 + 2, a.y0),
            at(a.x0 - w - 2, a.y0),
        ];
        let chosen = near
            .iter()
            .find(|r| free(r) && !covers(r))
            .copied()
            .map(|r| (r, false))
            .or_else(|| {
                // Square rings of growing radius around "above the box": the first free spot
                // clear of other boxes wins, else the first free one.
                let want = near[0];
                let mut fallback = None;
                let fits =
                    |x: i32, y: i32| (0..=width - w).contains(&x) && (0..=height - h).contains(&y);
                let radius = width.max(height);
                for rho in (0..=radius).step_by(2) {
                    let mut ring = Vec::new();
                    for k in (-rho..=rho).step_by(2) {
                        ring.extend([(k, -rho), (k, rho), (-rho, k), (rho, k)]);
                    }
                    for (dx, dy) in ring {
                        let (x, y) = (want.x0 + dx, want.y0 + dy);
                        if !fits(x, y) {
                            continue;
                        }
                        let r = at(x, y);
                        if !free(&r) {
                            continue;
                        }
                        if !covers(&r) {
                            return Some((r, true));
                        }
                        fallback.get_or_insert(r);
                    }
                }
                fallback.map(|r| (r, true))
            });
        if let Some((r, moved)) = chosen {
            placed.push(r);
            out[i] = Placement {
                rect: Some(r),
                moved: moved || gap(&r, &a) > 3,
            };
        }
    }
    out
}

/// The point of `r` nearest to `p`.
fn nearest_on(r: &Rect, p: (i32, i32)) -> (i32, i32) {
    (p.0.clamp(r.x0, r.x1), p.1.clamp(r.y0, r.y1))
}

/// A leader line from a label to its object's box: between their nearest points, 1 px, with
/// a dot on the box end.
pub fn leader(img: &mut Image, label: &Rect, anchor: &Rect, c: Rgb) {
    let centre = ((anchor.x0 + anchor.x1) / 2, (anchor.y0 + anchor.y1) / 2);
    let from = nearest_on(label, centre);
    let to = nearest_on(anchor, from);
    line(img, from, to, c);
    img.fill_rect(to.0 - 1, to.1 - 1, to.0 + 1, to.1 + 1, c);
}

/// A 1-pixel line (Bresenham).
pub fn line(img: &mut Image, a: (i32, i32), b: (i32, i32), c: Rgb) {
    let (mut x, mut y) = a;
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = (
        if a.0 < b.0 { 1 } else { -1 },
        if a.1 < b.1 { 1 } else { -1 },
    );
    let mut err = dx + dy;
    loop {
        img.put(x, y, c);
        if (x, y) == b {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(x0: i32, y0: i32, x1: i32, y1: i32) -> Rect {
        Rect { x0, y0, x1, y1 }
    }

    #[test]
    fn a_lone_label_sits_above_its_box() {
        let p = place(&[r(100, 100, 150, 140)], &[(80, 20)], 640, 480, &[]);
        assert_eq!(p[0].rect, Some(r(100, 79, 179, 98)));
        assert!(!p[0].moved);
    }

    #[test]
    fn crowded_labels_never_overlap_and_stay_inside() {
        // 30 boxes piled in one corner, labels wider than the boxes.
        let anchors: Vec<Rect> = (0..30)
            .map(|k| {
                let (x, y) = (600 + (k % 3) * 5, 440 + (k / 3) * 3);
                r(x, y, x + 30, y + 20)
            })
            .collect();
        let sizes = vec![(120, 24); 30];
        let header = r(0, 0, 200, 10);
        let p = place(&anchors, &sizes, 640, 480, &[header]);
        let rects: Vec<Rect> = p.iter().map(|p| p.rect.expect("placed")).collect();
        for (i, a) in rects.iter().enumerate() {
            assert!(a.x0 >= 0 && a.y0 >= 0 && a.x1 < 640 && a.y1 < 480, "{a:?}");
            assert!(!overlaps(a, &header));
            for b in &rects[i + 1..] {
                assert!(!overlaps(a, b), "{a:?} {b:?}");
            }
        }
        assert!(p.iter().any(|p| p.moved));
    }

    #[test]
    fn a_label_that_fits_nowhere_is_left_out() {
        let p = place(
            &[r(0, 0, 5, 5), r(10, 10, 20, 20)],
            &[(60, 40), (60, 40)],
            64,
            48,
            &[],
        );
        assert_eq!(p.iter().filter(|p| p.rect.is_some()).count(), 1);
    }

    #[test]
    fn the_leader_line_joins_label_and_box() {
        let mut img = Image::new(100, 100);
        leader(&mut img, &r(0, 0, 10, 10), &r(50, 50, 60, 60), [255, 0, 0]);
        let red = |x: usize, y: usize| img.rgb[(y * 100 + x) * 3] == 255;
        assert!(red(10, 10) && red(50, 50) && red(30, 30));
    }
}
