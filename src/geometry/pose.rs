//! Rigid transforms between the camera's optical frame and the frames detections are published
//! in (`[output] frame`): the table frame built from the support plane, and the robot's base
//! frame given by a hand-eye calibration (`base_from_camera`).
//!
//! A [`Pose`] maps points of one frame into another: `p_out = r·p + t`. Every detection of a
//! frame goes through one pose (positions, axis-aligned boxes, yaw), so the cost per frame is a
//! few multiplications per cluster point (see `xtiond bench frame`).

use super::vec3::{self, V3};

/// A rigid transform: rotation `r` (rows) and translation `t`, `p_out = r·p + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub r: [V3; 3],
    pub t: V3,
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

/// Why a quaternion cannot be a rotation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuaternionError {
    #[error("a component is not finite: {0:?}")]
    NotFinite([f64; 4]),
    #[error("its length is zero: {0:?}")]
    ZeroLength([f64; 4]),
}

/// `q = [qx, qy, qz, qw]` scaled to unit length; refused when not finite or (nearly) zero.
pub fn normalize_quaternion(q: [f64; 4]) -> Result<[f64; 4], QuaternionError> {
    if !q.iter().all(|v| v.is_finite()) {
        return Err(QuaternionError::NotFinite(q));
    }
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n <= 1e-9 || !n.is_finite() {
        return Err(QuaternionError::ZeroLength(q));
    }
    Ok([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// The pose of translation `t` (metres) and unit quaternion `q = [qx, qy, qz, qw]`
    /// (normalised here; refused when it cannot be).
    pub fn from_quaternion(t: [f64; 3], q: [f64; 4]) -> Result<Pose, QuaternionError> {
        let [x, y, z, w] = normalize_quaternion(q)?;
        let r = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        Ok(Pose {
            r: r.map(|row| row.map(|v| v as f32)),
            t: t.map(|v| v as f32),
        })
    }

    /// The unit quaternion `[qx, qy, qz, qw]` of the rotation (qw ≥ 0).
    pub fn quaternion(&self) -> [f64; 4] {
        let m = self.r.map(|row| row.map(|v| v as f64));
        let tr = m[0][0] + m[1][1] + m[2][2];
        let q = if tr > 0.0 {
            let s = (tr + 1.0).sqrt() * 2.0;
            [
                (m[2][1] - m[1][2]) / s,
                (m[0][2] - m[2][0]) / s,
                (m[1][0] - m[0][1]) / s,
                0.25 * s,
            ]
        } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
            let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
            [
                0.25 * s,
                (m[0][1] + m[1][0]) / s,
                (m[0][2] + m[2][0]) / s,
                (m[2][1] - m[1][2]) / s,
            ]
        } else if m[1][1] > m[2][2] {
            let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
            [
                (m[0][1] + m[1][0]) / s,
                0.25 * s,
                (m[1][2] + m[2][1]) / s,
                (m[0][2] - m[2][0]) / s,
            ]
        } else {
            let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
            [
                (m[0][2] + m[2][0]) / s,
                (m[1][2] + m[2][1]) / s,
                0.25 * s,
                (m[1][0] - m[0][1]) / s,
            ]
        };
        let q = normalize_quaternion(q).unwrap_or([0.0, 0.0, 0.0, 1.0]);
        if q[3] < 0.0 {
            q.map(|v| -v)
        } else {
            q
        }
    }

    /// `r·p + t`.
    #[inline(always)]
    pub fn apply(&self, p: V3) -> V3 {
        vec3::add(self.rotate(p), self.t)
    }

    /// `r·v` (directions).
    #[inline(always)]
    pub fn rotate(&self, v: V3) -> V3 {
        [
            vec3::dot(self.r[0], v),
            vec3::dot(self.r[1], v),
            vec3::dot(self.r[2], v),
        ]
    }

    /// The inverse transform (`rᵀ`, `−rᵀ·t`).
    pub fn inverse(&self) -> Pose {
        let r = &self.r;
        let rt = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let inv = Pose { r: rt, t: [0.0; 3] };
        let t = inv.rotate(self.t);
        Pose {
            r: rt,
            t: vec3::scale(t, -1.0),
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn then_from(&self, other: &Pose) -> Pose {
        let col = |j: usize| [other.r[0][j], other.r[1][j], other.r[2][j]];
        let c = [
            self.rotate(col(0)),
            self.rotate(col(1)),
            self.rotate(col(2)),
        ];
        Pose {
            r: [
                [c[0][0], c[1][0], c[2][0]],
                [c[0][1], c[1][1], c[2][1]],
                [c[0][2], c[1][2], c[2][2]],
            ],
            t: self.apply(other.t),
        }
    }

    /// Row-major 3×4 `[r | t]`, as the detections message carries it.
    pub fn to_rows(&self) -> [f32; 12] {
        let (r, t) = (&self.r, &self.t);
        [
            r[0][0], r[0][1], r[0][2], t[0], r[1][0], r[1][1], r[1][2], t[1], r[2][0], r[2][1],
            r[2][2], t[2],
        ]
    }

    /// The pose of a row-major 3×4 `[r | t]` (see [`Pose::to_rows`]).
    pub fn from_rows(m: &[f32; 12]) -> Pose {
        Pose {
            r: [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]],
            t: [m[3], m[7], m[11]],
        }
    }

    /// True when this is exactly the identity (a camera-frame output).
    pub fn is_identity(&self) -> bool {
        *self == Pose::IDENTITY
    }

    /// The axis-aligned box, in the output frame, of `points` (camera frame); None when empty.
    /// Eight points at a time in eight lanes, so the compiler keeps them in vector registers
    /// (the cost of the table and base frames is this loop: `xtiond bench frame`).
    pub fn bounds(&self, points: &[V3]) -> Option<(V3, V3)> {
        if points.is_empty() {
            return None;
        }
        const L: usize = 8;
        let r = &self.r;
        let mut lo = [[f32::INFINITY; L]; 3];
        let mut hi = [[f32::NEG_INFINITY; L]; 3];
        let chunks = points.chunks_exact(L);
        let rest = chunks.remainder();
        for c in chunks {
            for k in 0..3 {
                let mut q = [0.0f32; L];
                for j in 0..L {
                    q[j] = r[k][0] * c[j][0] + r[k][1] * c[j][1] + r[k][2] * c[j][2];
                }
                for j in 0..L {
                    // Compare-and-select (not f32::min) vectorises; the points are finite.
                    lo[k][j] = if q[j] < lo[k][j] { q[j] } else { lo[k][j] };
                    hi[k][j] = if q[j] > hi[k][j] { q[j] } else { hi[k][j] };
                }
            }
        }
        let mut l = [f32::INFINITY; 3];
        let mut h = [f32::NEG_INFINITY; 3];
        for k in 0..3 {
            for j in 0..L {
                l[k] = l[k].min(lo[k][j]);
                h[k] = h[k].max(hi[k][j]);
            }
        }
        for p in rest {
            let q = self.rotate(*p);
            for k in 0..3 {
                l[k] = l[k].min(q[k]);
                h[k] = h[k].max(q[k]);
            }
        }
        Some((vec3::add(l, self.t), vec3::add(h, self.t)))
    }

    /// [`Pose::bounds`] of a cluster's points, or its camera-frame box `camera_box` itself
    /// when this is the identity (so a camera-frame box is bit for bit the cluster's).
    pub fn cluster_bounds(&self, points: &[V3], camera_box: (V3, V3)) -> (V3, V3) {
        if self.is_identity() {
            return camera_box;
        }
        let (lo, hi) = camera_box;
        let corners: [V3; 8] = std::array::from_fn(|c| {
            [
                if c & 1 == 0 { lo[0] } else { hi[0] },
                if c & 2 == 0 { lo[1] } else { hi[1] },
                if c & 4 == 0 { lo[2] } else { hi[2] },
            ]
        });
        self.bounds(points)
            .or_else(|| self.bounds(&corners))
            .unwrap_or(camera_box)
    }

    /// A yaw measured about `up` (camera frame) in [`horizontal_basis`]`(up)` as the yaw about
    /// this frame's z axis, from this frame's x axis, in (−π, π].
    pub fn yaw(&self, yaw: f32, up: V3) -> f32 {
        let Some(up) = vec3::normalize(up) else {
            return yaw;
        };
        let (e1, e2) = horizontal_basis(up);
        let h = vec3::add(vec3::scale(e1, yaw.cos()), vec3::scale(e2, yaw.sin()));
        let h = self.rotate(h);
        if h[0] == 0.0 && h[1] == 0.0 {
            return yaw;
        }
        h[1].atan2(h[0])
    }
}

/// The horizontal basis of a plane with unit normal `up`: `e1` = the frame's x axis projected
/// onto the plane (its y axis when x is within ~18° of `up`), `e2 = up × e1`. Yaw angles about
/// `up` are measured from `e1` towards `e2`; the table frame's x and y axes are these two.
pub fn horizontal_basis(up: V3) -> (V3, V3) {
    // Divided, not multiplied by the reciprocal: the CPH models were trained on these values.
    let unit = |v: V3| {
        let n = vec3::norm(v);
        (n > 1e-9 && n.is_finite()).then(|| [v[0] / n, v[1] / n, v[2] / n])
    };
    let project = |a: V3| vec3::sub(a, vec3::scale(up, vec3::dot(a, up)));
    let e1 = unit(project([1.0, 0.0, 0.0]))
        .filter(|_| vec3::dot([1.0, 0.0, 0.0], up).abs() < 0.95)
        .or_else(|| unit(project([0.0, 1.0, 0.0])))
        .unwrap_or([1.0, 0.0, 0.0]);
    let e2 = vec3::cross(up, e1);
    (e1, e2)
}

/// The table frame of a support plane `a·x + b·y + c·z + d = 0` (camera frame): z along the
/// plane's normal on the camera's side, origin the camera centre projected onto the plane,
/// x the camera's x axis projected onto the plane ([`horizontal_basis`]). Returns
/// table←camera; None for a plane that is not finite or has no normal.
pub fn table_from_camera(plane: [f32; 4]) -> Option<Pose> {
    let n = vec3::normalize([plane[0], plane[1], plane[2]])?;
    let len = vec3::norm([plane[0], plane[1], plane[2]]);
    let mut d = plane[3] / len;
    if !d.is_finite() {
        return None;
    }
    // The normal towards the camera (at the origin): the camera's signed distance d ≥ 0.
    let n = if d < 0.0 {
        d = -d;
        vec3::scale(n, -1.0)
    } else {
        n
    };
    let (x, y) = horizontal_basis(n);
    // p_table = R·(p − o), o = −d·n: t = R·(d·n) = (0, 0, d).
    Some(Pose {
        r: [x, y, n],
        t: [0.0, 0.0, d],
    })
}

/// The mean of several observations of one plane (each oriented towards the camera first):
/// the normalised mean normal and the mean camera distance, with their spread.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MeanPlane {
    /// `a·x + b·y + c·z + d = 0`, unit normal towards the camera.
    pub plane: [f32; 4],
    /// Planes averaged.
    pub count: usize,
    /// Root-mean-square angle between each plane's normal and the mean, degrees.
    pub normal_rms_deg: f32,
    /// Standard deviation of the camera's distance to each plane, metres.
    pub distance_std_m: f32,
}

/// [`MeanPlane`] of `planes`; None when none is usable (finite, with a normal).
pub fn mean_plane(planes: &[[f32; 4]]) -> Option<MeanPlane> {
    let oriented: Vec<(V3, f64)> = planes
        .iter()
        .filter_map(|p| {
            let t = table_from_camera(*p)?;
            Some((t.r[2], t.t[2] as f64))
        })
        .collect();
    if oriented.is_empty() {
        return None;
    }
    let k = oriented.len() as f64;
    let mut n = [0.0f64; 3];
    let mut d = 0.0f64;
    for (m, di) in &oriented {
        for j in 0..3 {
            n[j] += m[j] as f64;
        }
        d += di;
    }
    let n = vec3::normalize(n.map(|v| (v / k) as f32))?;
    let d = d / k;
    let (mut a2, mut d2) = (0.0f64, 0.0f64);
    for (m, di) in &oriented {
        // atan2 of |cross| and dot: exact for small angles (acos of f32 is not).
        let a = (vec3::norm(vec3::cross(*m, n)) as f64)
            .atan2(vec3::dot(*m, n) as f64)
            .to_degrees();
        a2 += a * a;
        d2 += (di - d) * (di - d);
    }
    Some(MeanPlane {
        plane: [n[0], n[1], n[2], d as f32],
        count: oriented.len(),
        normal_rms_deg: (a2 / k).sqrt() as f32,
        distance_std_m: (d2 / k).sqrt() as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: V3, b: V3, tol: f32) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
    }

    #[test]
    fn quaternions_are_normalised_or_refused() {
        let p = Pose::from_quaternion([0.1, 0.2, 0.3], [0.0, 0.0, 2.0, 2.0]).unwrap();
        // 90° about z: x → y.
        assert!(close(p.rotate([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-6));
        assert!(close(p.apply([0.0; 3]), [0.1, 0.2, 0.3], 1e-7));
        let q = p.quaternion();
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[2] - s).abs() < 1e-6 && (q[3] - s).abs() < 1e-6, "{q:?}");
        assert!(matches!(
            Pose::from_quaternion([0.0; 3], [0.0; 4]),
            Err(QuaternionError::ZeroLength(_))
        ));
        assert!(matches!(
            Pose::from_quaternion([0.0; 3], [f64::NAN, 0.0, 0.0, 1.0]),
            Err(QuaternionError::NotFinite(_))
        ));
        assert!(Pose::from_quaternion([0.0; 3], [0.0, f64::INFINITY, 0.0, 1.0]).is_err());
    }

    #[test]
    fn inverse_and_composition_round_trip() {
        let p = Pose::from_quaternion([0.5, -0.2, 1.0], [0.3, -0.4, 0.1, 0.8]).unwrap();
        let x = [0.12, -0.3, 0.9];
        assert!(close(p.inverse().apply(p.apply(x)), x, 1e-6));
        let both = p.inverse().then_from(&p);
        assert!(close(both.apply(x), x, 1e-6));
        assert_eq!(Pose::from_rows(&p.to_rows()), p);
        let back = Pose::from_quaternion([0.5, -0.2, 1.0], p.quaternion()).unwrap();
        for k in 0..3 {
            assert!(close(back.r[k], p.r[k], 1e-6));
        }
    }

    #[test]
    fn the_table_frame_puts_the_plane_at_z_0_and_the_camera_above_its_origin() {
        // A table 0.8 m in front of a camera tilted 30° down: normal towards the camera.
        let a = 30f32.to_radians();
        let n = [0.0, -a.cos(), -a.sin()];
        let on_plane = [0.05, 0.2, 0.9f32];
        let d = -vec3::dot(n, on_plane);
        let t = table_from_camera([n[0], n[1], n[2], d]).unwrap();
        assert!(t.apply(on_plane)[2].abs() < 1e-6);
        // The camera centre: above the origin at its distance to the plane.
        assert!(close(t.apply([0.0; 3]), [0.0, 0.0, d], 1e-6));
        // A point 5 cm on the camera's side of the plane has z = +5 cm.
        let above = vec3::add(on_plane, vec3::scale(n, 0.05));
        assert!((t.apply(above)[2] - 0.05).abs() < 1e-6);
        // The camera's x axis lies in this plane: it is the table's x axis.
        assert!(close(t.rotate([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0], 1e-6));
        // The same plane with its sign flipped gives the same frame.
        let flipped = table_from_camera([-n[0], -n[1], -n[2], -d]).unwrap();
        assert!(close(flipped.apply(above), t.apply(above), 1e-6));
        assert!(table_from_camera([0.0, 0.0, 0.0, 1.0]).is_none());
        assert!(table_from_camera([f32::NAN, 1.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn yaw_follows_the_heading_into_the_output_frame() {
        let a = 30f32.to_radians();
        let n = [0.0, -a.cos(), -a.sin()];
        let table = table_from_camera([n[0], n[1], n[2], 0.7]).unwrap();
        // The table frame's x, y are the yaw basis: yaw is unchanged.
        for y in [-2.0f32, -0.3, 0.0, 1.0, 3.0] {
            assert!((table.yaw(y, n) - y).abs() < 1e-5, "{y}");
        }
        // A base frame rotated 90° about the table's z: yaw + 90°.
        let turn = Pose::from_quaternion([0.3, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]).unwrap();
        let base = turn.then_from(&table);
        let got = base.yaw(0.2, n);
        assert!(
            (got - (0.2 + std::f32::consts::FRAC_PI_2)).abs() < 1e-5,
            "{got}"
        );
    }

    #[test]
    fn planes_average_after_orienting_them_towards_the_camera() {
        let a = [0.0, -0.6, -0.8, 0.7];
        let b = [0.0, 0.6, 0.8, -0.7]; // the same plane, flipped
        let c = [0.0, -0.8, -0.6, 0.8];
        let m = mean_plane(&[a, b, c, [0.0; 4]]).unwrap();
        assert_eq!(m.count, 3);
        let n = vec3::normalize([0.0, -2.0 * 0.6 - 0.8, -2.0 * 0.8 - 0.6]).unwrap();
        assert!(
            close([m.plane[0], m.plane[1], m.plane[2]], n, 1e-6),
            "{m:?}"
        );
        assert!((m.plane[3] - (0.7 + 0.7 + 0.8) / 3.0).abs() < 1e-6);
        assert!(m.normal_rms_deg > 1.0 && m.distance_std_m > 0.01, "{m:?}");
        let same = mean_plane(&[a, a]).unwrap();
        assert!(
            same.normal_rms_deg < 1e-3 && same.distance_std_m < 1e-7,
            "{same:?}"
        );
        assert!(mean_plane(&[[0.0; 4]]).is_none());
    }

    #[test]
    fn bounds_are_the_box_of_the_moved_points() {
        let p = Pose::from_quaternion([0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]).unwrap();
        let pts = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]];
        let (lo, hi) = p.bounds(&pts).unwrap();
        assert!(close(lo, [-2.0, 0.0, 1.0], 1e-6), "{lo:?}");
        assert!(close(hi, [0.0, 1.0, 4.0], 1e-6), "{hi:?}");
        assert!(p.bounds(&[]).is_none());
        // Many points (the eight-lane loop and its remainder): the box of each point moved.
        let many: Vec<V3> = (0..37)
            .map(|i| {
                let f = i as f32;
                [(f * 0.37).sin(), (f * 0.11).cos() * 2.0, f * 0.01 - 0.2]
            })
            .collect();
        let (lo, hi) = p.bounds(&many).unwrap();
        for k in 0..3 {
            let want_lo = many
                .iter()
                .map(|q| p.apply(*q)[k])
                .fold(f32::INFINITY, f32::min);
            let want_hi = many
                .iter()
                .map(|q| p.apply(*q)[k])
                .fold(f32::NEG_INFINITY, f32::max);
            assert!((lo[k] - want_lo).abs() < 1e-6 && (hi[k] - want_hi).abs() < 1e-6);
        }
    }
}
