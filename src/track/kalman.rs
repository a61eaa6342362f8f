//! Per-track Kalman filter on position (3-D) and yaw, constant-position model.
//!
//! State: position `x` (m, camera frame) and yaw `θ` (rad, in (-π, π]); each coordinate is an
//! independent scalar filter (the model, the process noise and the measurement noise are
//! isotropic and diagonal, so a full covariance would stay diagonal anyway):
//!
//! ```text
//! predict (every frame):  P ← P + Q                 (x unchanged: constant position)
//! update  (when seen):    K = P / (P + R);  x ← x + K·(z − x);  P ← (1 − K)·P
//! ```
//!
//! The glovebox paper omitted the prediction step; we keep it (with the constant-position model
//! it only inflates `P`), so a track's gain never drops to zero and it follows a slowly moved
//! object. The steady-state gain is about `√(Q/R)` (0.1 for the default position noises, i.e.
//! smoothing over ~10 frames).
//!
//! Yaw is an angle: the innovation is `wrap(z − θ)` in (-π, π] and the estimate is wrapped
//! after every update, so measurements on both sides of ±π average to ±π, not to 0.
//!
//! Symmetric objects: a shape with `m`-fold rotational symmetry about the vertical axis (a box
//! or profile seen from above: `m = 2`) has its CPH best-matching training view ambiguous by
//! multiples of `2π/m`. With a symmetry order `m ≥ 2` the innovation is wrapped to
//! (-π/m, π/m] instead: a measurement that is off by a symmetric turn is treated as the same
//! pose, so the estimate stays on the branch of the first measurement instead of flipping (or
//! averaging two branches into a pose that is neither). `m = 0` means rotationally symmetric
//! (nut, bearing, tube): yaw carries no information and is not filtered; it is reported as 0.

use crate::config::TrackConfig;
use std::f64::consts::PI;

/// Wrap an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let mut w = a.rem_euclid(2.0 * PI); // [0, 2π)
    if w > PI {
        w -= 2.0 * PI;
    }
    w
}

/// Wrap an angle to (-π/m, π/m] (m ≥ 1).
pub fn wrap_symmetric(a: f64, m: u32) -> f64 {
    let m = m.max(1) as f64;
    wrap_angle(a * m) / m
}

/// The noises of [`PoseFilter`] (from the `track.*_noise_*` keys): variances, m² and rad².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanParams {
    /// Process noise added to the position variance every frame, m².
    pub q_pos: f64,
    /// Position measurement noise, m².
    pub r_pos: f64,
    /// Process noise added to the yaw variance every frame, rad².
    pub q_yaw: f64,
    /// Yaw measurement noise, rad².
    pub r_yaw: f64,
}

impl Default for KalmanParams {
    fn default() -> Self {
        KalmanParams::from(&TrackConfig::default())
    }
}

impl From<&TrackConfig> for KalmanParams {
    fn from(c: &TrackConfig) -> Self {
        KalmanParams {
            q_pos: c.process_noise_pos as f64,
            r_pos: c.measurement_noise_pos as f64,
            q_yaw: c.process_noise_yaw as f64,
            r_yaw: c.measurement_noise_yaw as f64,
        }
    }
}

/// Position + yaw filter of one track. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseFilter {
    pos: [f64; 3],
    var_pos: [f64; 3],
    yaw: f64,
    var_yaw: f64,
    /// False until the first yaw measurement.
    has_yaw: bool,
    params: KalmanParams,
}

impl PoseFilter {
    /// Initialised from a first position measurement (variance = measurement noise) and, if
    /// given, a first yaw measurement.
    pub fn new(position: [f32; 3], yaw: Option<f32>, params: KalmanParams) -> Self {
        let mut f = PoseFilter {
            pos: position.map(|v| v as f64),
            var_pos: [params.r_pos; 3],
            yaw: 0.0,
            var_yaw: PI * PI / 3.0, // variance of a uniform angle
            has_yaw: false,
            params,
        };
        if let Some(y) = yaw {
            f.yaw = wrap_angle(y as f64);
            f.var_yaw = params.r_yaw;
            f.has_yaw = true;
        }
        f
    }

    /// New noises; they apply from the next predict/update.
    pub fn set_params(&mut self, params: KalmanParams) {
        self.params = params;
    }

    /// One frame passes: variances grow by the process noise (the state stays: constant
    /// position).
    pub fn predict(&mut self) {
        for v in &mut self.var_pos {
            *v += self.params.q_pos;
        }
        if self.has_yaw {
            self.var_yaw = (self.var_yaw + self.params.q_yaw).min(PI * PI / 3.0);
        }
    }

    /// Fuse a position measurement.
    pub fn update_position(&mut self, z: [f32; 3]) {
        for ((x, p), z) in self.pos.iter_mut().zip(&mut self.var_pos).zip(z) {
            let k = *p / (*p + self.params.r_pos);
            *x += k * (z as f64 - *x);
            *p *= 1.0 - k;
        }
    }

    /// Fuse a yaw measurement of an object with `symmetry`-fold rotational symmetry (1 = none,
    /// 0 = rotationally symmetric: ignored). See the module docs.
    pub fn update_yaw(&mut self, z: f32, symmetry: u32) {
        if symmetry == 0 {
            return;
        }
        let z = wrap_angle(z as f64);
        if !self.has_yaw {
            self.yaw = z;
            self.var_yaw = self.params.r_yaw;
            self.has_yaw = true;
            return;
        }
        let innovation = wrap_symmetric(z - self.yaw, symmetry);
        let k = self.var_yaw / (self.var_yaw + self.params.r_yaw);
        self.yaw = wrap_angle(self.yaw + k * innovation);
        self.var_yaw *= 1.0 - k;
    }

    pub fn position(&self) -> [f32; 3] {
        self.pos.map(|v| v as f32)
    }

    /// Position variance per axis, m².
    pub fn position_variance(&self) -> [f64; 3] {
        self.var_pos
    }

    /// Filtered yaw in (-π, π]; 0 before the first yaw measurement.
    pub fn yaw(&self) -> f32 {
        self.yaw as f32
    }

    /// Yaw variance, rad² (π²/3, the variance of a uniform angle, before any measurement).
    pub fn yaw_variance(&self) -> f64 {
        self.var_yaw
    }

    /// Whether a yaw measurement has been fused.
    pub fn has_yaw(&self) -> bool {
        self.has_yaw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12, "-π maps to π");
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(7.0 * PI) - PI).abs() < 1e-9);
        assert!((wrap_angle(-0.25) + 0.25).abs() < 1e-12);
        assert!((wrap_symmetric(0.9 * PI, 2) + 0.1 * PI).abs() < 1e-9);
    }

    #[test]
    fn steady_state_gain_is_about_sqrt_q_over_r() {
        let p = KalmanParams::default();
        let mut f = PoseFilter::new([0.0; 3], None, p);
        for _ in 0..2000 {
            f.predict();
            f.update_position([0.0; 3]);
        }
        // Steady state of P⁻ = P + Q, P = P⁻R/(P⁻+R): P⁻ = (Q + √(Q² + 4QR))/2.
        let pm = (p.q_pos + (p.q_pos * p.q_pos + 4.0 * p.q_pos * p.r_pos).sqrt()) / 2.0;
        let expect = pm * p.r_pos / (pm + p.r_pos);
        let got = f.position_variance()[0];
        assert!((got - expect).abs() / expect < 1e-6, "{got} vs {expect}");
    }

    #[test]
    fn rotationally_symmetric_objects_ignore_yaw() {
        let mut f = PoseFilter::new([0.0; 3], None, KalmanParams::default());
        f.update_yaw(1.0, 0);
        assert!(!f.has_yaw());
        assert_eq!(f.yaw(), 0.0);
    }
}
