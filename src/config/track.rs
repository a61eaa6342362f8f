//! `[track]`: association gate, track expiry, Kalman and class filter parameters.

use super::{ConfigError, Keys, Section};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// A cluster joins a track whose predicted centroid is within this distance, metres.
    pub gate: f32,
    /// A track unseen for this many frames is dropped.
    pub expire_frames: u32,
    /// Kalman process noise (position, m² per frame).
    pub process_noise_pos: f32,
    /// Kalman measurement noise (position, m²).
    pub measurement_noise_pos: f32,
    /// Kalman process noise (yaw, rad² per frame).
    pub process_noise_yaw: f32,
    /// Kalman measurement noise (yaw, rad²).
    pub measurement_noise_yaw: f32,
    /// Naive Bayes filter: each pass's class probabilities are raised to at least this before
    /// they multiply the posterior, so one bad pass cannot zero a class (bounds one pass's
    /// likelihood ratio to 1/floor). In (0, 0.5].
    pub likelihood_floor: f32,
    /// Class filter: no hypothesis's posterior drops below this. In (0, 0.01].
    pub posterior_floor: f32,
    /// Class filter: the passes it remembers (an exponentially weighted mean of the last this
    /// many passes' log-likelihoods in each view; a swapped object takes about ln 2 · memory
    /// passes to take over its track, and a view unseen for this many passes is forgotten).
    /// In [1, 100000].
    pub memory: f32,
    /// Class filter: a pass whose cluster centroid or any extent differs by this much (m) from
    /// every view the track has is a new view (independent evidence); closer passes are the
    /// same view and are averaged. 0: every pass is a view of its own (the classical naive
    /// Bayes product). In [0, 1].
    pub view_step: f32,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            gate: 0.05,
            expire_frames: 15,
            process_noise_pos: 1e-6,
            measurement_noise_pos: 1e-4,
            process_noise_yaw: 1e-3,
            measurement_noise_yaw: 0.05,
            likelihood_floor: 1e-3,
            posterior_floor: 1e-4,
            memory: 30.0,
            view_step: 0.015,
        }
    }
}

impl Section for TrackConfig {
    const NAME: &'static str = "track";

    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        k.positive("gate", self.gate)?;
        k.ensure(self.expire_frames > 0, "expire_frames", || {
            "must be at least 1"
        })?;
        k.positive("process_noise_pos", self.process_noise_pos)?;
        k.positive("measurement_noise_pos", self.measurement_noise_pos)?;
        k.positive("process_noise_yaw", self.process_noise_yaw)?;
        k.positive("measurement_noise_yaw", self.measurement_noise_yaw)?;
        k.ensure(self.gate <= 10.0, "gate", || {
            format!("{} m is absurdly large (max 10)", self.gate)
        })?;
        let f = self.likelihood_floor;
        k.ensure(f > 0.0 && f <= 0.5, "likelihood_floor", || {
            format!("must be in (0, 0.5], got {f}")
        })?;
        let f = self.posterior_floor;
        k.ensure(f > 0.0 && f <= 0.01, "posterior_floor", || {
            format!("must be in (0, 0.01], got {f}")
        })?;
        let m = self.memory;
        k.ensure((1.0..=100_000.0).contains(&m), "memory", || {
            format!("must be in [1, 100000] passes, got {m}")
        })?;
        let v = self.view_step;
        k.ensure((0.0..=1.0).contains(&v), "view_step", || {
            format!("must be in [0, 1] m, got {v}")
        })
    }
}
