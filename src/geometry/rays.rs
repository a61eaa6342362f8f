//! The pinhole camera: the back-projection tables of depth pixels into camera-frame points, and
//! projection back into the image. A frame's pixels are back-projected through [`Rays`] once,
//! by the frame's view ([`crate::pipeline::FrameView`]), which every stage then reads.

use xtiond_client::frame::Intrinsics;

/// Intrinsics that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid intrinsics fx={fx} fy={fy} cx={cx} cy={cy}")]
pub struct BadIntrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

/// `Ok` if the intrinsics are finite with positive focal lengths.
pub fn check(k: &Intrinsics) -> Result<(), BadIntrinsics> {
    let ok = k.fx.is_finite()
        && k.fy.is_finite()
        && k.cx.is_finite()
        && k.cy.is_finite()
        && k.fx > 0.0
        && k.fy > 0.0;
    if ok {
        Ok(())
    } else {
        Err(BadIntrinsics {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        })
    }
}

/// The image position `[u, v]` (pixels, not rounded) of a camera-frame point with `z > 0`.
#[inline]
pub fn project(k: &Intrinsics, p: [f32; 3]) -> [f32; 2] {
    [k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy]
}

/// Back-projection tables of one image geometry: `x[u] = (u − cx)/fx` per column and
/// `y[v] = (v − cy)/fy` per row, so the point of pixel (u, v) at depth z is
/// `[z·x[u], z·y[v], z]`. Rebuilt only when the size or the intrinsics change.
#[derive(Debug, Default, Clone)]
pub struct Rays {
    key: Option<(u32, u32, [u32; 4])>,
    /// `(u − cx)/fx` per column.
    pub x: Vec<f32>,
    /// `(v − cy)/fy` per row.
    pub y: Vec<f32>,
}

impl Rays {
    /// Tables for a `width × height` image with intrinsics `k` (checked).
    pub fn update(&mut self, width: u32, height: u32, k: &Intrinsics) -> Result<(), BadIntrinsics> {
        check(k)?;
        let key = (
            width,
            height,
            [
                k.fx.to_bits(),
                k.fy.to_bits(),
                k.cx.to_bits(),
                k.cy.to_bits(),
            ],
        );
        if self.key != Some(key) {
            self.x = (0..width).map(|u| (u as f32 - k.cx) / k.fx).collect();
            self.y = (0..height).map(|v| (v as f32 - k.cy) / k.fy).collect();
            self.key = Some(key);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unusable_intrinsics_are_refused() {
        let mut r = Rays::default();
        for k in [
            Intrinsics::default(),
            Intrinsics {
                fx: f32::NAN,
                fy: 1.0,
                cx: 0.0,
                cy: 0.0,
            },
            Intrinsics {
                fx: 1.0,
                fy: -1.0,
                cx: 0.0,
                cy: 0.0,
            },
        ] {
            assert!(r.update(4, 4, &k).is_err(), "{k:?}");
        }
    }
}
