//! The pinhole camera: back-projection of depth pixels into camera-frame points, and projection
//! back into the image. Every stage that turns a depth image into points (the segmentation's
//! point and working-image passes, the voxel grid, the classification cloud) goes through
//! [`Rays`], so a pixel has the same 3-D position wherever it is computed.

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

    /// The point of pixel (`u`, `v`) at depth `z` metres.
    #[inline(always)]
    pub fn point(&self, u: usize, v: usize, z: f32) -> [f32; 3] {
        [z * self.x[u], z * self.y[v], z]
    }

    /// The point of pixel (`u`, `v`) with a depth in millimetres (the frame's unit).
    #[inline(always)]
    pub fn point_mm(&self, u: usize, v: usize, depth_mm: u16) -> [f32; 3] {
        self.point(u, v, depth_mm as f32 * 0.001)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_projection_inverts_projection() {
        let k = Intrinsics {
            fx: 525.0,
            fy: 520.0,
            cx: 319.5,
            cy: 239.5,
        };
        let mut r = Rays::default();
        r.update(640, 480, &k).unwrap();
        let p = r.point_mm(100, 400, 1234);
        let uv = project(&k, p);
        assert!(
            (uv[0] - 100.0).abs() < 1e-3 && (uv[1] - 400.0).abs() < 1e-3,
            "{uv:?}"
        );
        assert_eq!(p[2], 1234.0 * 0.001);
    }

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
