//! Daemon configuration: TOML, `serde`, unknown keys rejected, every value validated on load
//! and on every run-time change (`Config::set`).
//!
//! The defaults are the papers' parameters (the glovebox paper's Table II for segmentation);
//! `config/xtiond.toml` spells every one of them out.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use xtiond_client::IpcConfig;

mod camera;
mod classify;
mod segment;
mod track;
mod ui;

pub use camera::CameraConfig;
pub use classify::ClassifyConfig;
pub use segment::{ClusterMethod, OrganizedConfig, PlaneMode, SegmentConfig, SegmentMethod};
pub use track::TrackConfig;
pub use ui::UiConfig;

/// Configuration errors; each names the key and the problem.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("invalid value for `{key}`: {reason}")]
    Invalid { key: String, reason: String },
    #[error("unknown config key `{0}`")]
    UnknownKey(String),
}

/// A TOML error on one line: where, then what (toml's own text spans several lines with a
/// drawing of the offending line).
fn one_line(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().replace('\n', "; ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

fn invalid(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub camera: CameraConfig,
    pub segment: SegmentConfig,
    pub classify: ClassifyConfig,
    pub track: TrackConfig,
    pub ipc: IpcConfig,
    pub ui: UiConfig,
}

impl Config {
    /// Load a TOML file; unknown keys and invalid values are errors that name the key.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            ConfigError::Parse { message, .. } => ConfigError::Parse {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })
    }

    /// Parse TOML text (see [`Config::load`]).
    pub fn from_toml_str(text: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: PathBuf::from("<string>"),
            message: one_line(text, &e),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.segment;
        let pos = |key: &str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    key,
                    format!("must be a positive finite number, got {v}"),
                ))
            }
        };
        pos("segment.voxel_leaf", s.voxel_leaf)?;
        if s.voxel_leaf > 0.5 {
            return Err(invalid(
                "segment.voxel_leaf",
                format!("{} m is absurdly large (max 0.5)", s.voxel_leaf),
            ));
        }
        for i in 0..3 {
            if !(s.crop_min[i].is_finite() && s.crop_max[i].is_finite())
                || s.crop_min[i] >= s.crop_max[i]
            {
                return Err(invalid(
                    "segment.crop_min",
                    format!(
                        "crop_min[{i}] = {} must be finite and below crop_max[{i}] = {}",
                        s.crop_min[i], s.crop_max[i]
                    ),
                ));
            }
        }
        if s.plane_iterations == 0 || s.plane_iterations > 100_000 {
            return Err(invalid(
                "segment.plane_iterations",
                format!("must be in 1..=100000, got {}", s.plane_iterations),
            ));
        }
        pos("segment.plane_distance", s.plane_distance)?;
        if !(s.plane_remaining_fraction > 0.0 && s.plane_remaining_fraction <= 1.0) {
            return Err(invalid(
                "segment.plane_remaining_fraction",
                format!("must be in (0, 1], got {}", s.plane_remaining_fraction),
            ));
        }
        pos("segment.cluster_tolerance", s.cluster_tolerance)?;
        if s.cluster_min_points == 0 {
            return Err(invalid("segment.cluster_min_points", "must be at least 1"));
        }
        if s.cluster_min_points > s.cluster_max_points {
            return Err(invalid(
                "segment.cluster_min_points",
                format!(
                    "min {} is above cluster_max_points {}",
                    s.cluster_min_points, s.cluster_max_points
                ),
            ));
        }
        let o = &s.organized;
        if !(1..=4).contains(&o.stride) {
            return Err(invalid(
                "segment.organized.stride",
                format!("must be in 1..=4, got {}", o.stride),
            ));
        }
        let nonneg = |key: &str, v: f32, max: f32| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(invalid(key, format!("must be in [0, {max}], got {v}")))
            }
        };
        nonneg("segment.organized.depth_jump_base", o.depth_jump_base, 1.0)?;
        nonneg("segment.organized.depth_jump_quad", o.depth_jump_quad, 1.0)?;
        if o.depth_jump_base + o.depth_jump_quad <= 0.0 {
            return Err(invalid(
                "segment.organized.depth_jump_base",
                "depth_jump_base and depth_jump_quad cannot both be 0 (no pixel would join)",
            ));
        }
        if !(1..=8).contains(&o.normal_radius) {
            return Err(invalid(
                "segment.organized.normal_radius",
                format!("must be in 1..=8, got {}", o.normal_radius),
            ));
        }
        if !(o.crease_angle_deg.is_finite()
            && o.crease_angle_deg > 0.0
            && o.crease_angle_deg < 180.0)
        {
            return Err(invalid(
                "segment.organized.crease_angle_deg",
                format!("must be in (0, 180) degrees, got {}", o.crease_angle_deg),
            ));
        }
        nonneg("segment.organized.colour_edge", o.colour_edge, 442.0)?;
        nonneg(
            "segment.organized.crease_boundary_fraction",
            o.crease_boundary_fraction,
            1.0,
        )?;
        if o.min_pixels == 0 || o.min_pixels > o.max_pixels {
            return Err(invalid(
                "segment.organized.min_pixels",
                format!(
                    "must be in 1..=max_pixels ({}), got {}",
                    o.max_pixels, o.min_pixels
                ),
            ));
        }
        if !(o.support_max_tilt_deg.is_finite()
            && o.support_max_tilt_deg > 0.0
            && o.support_max_tilt_deg <= 90.0)
        {
            return Err(invalid(
                "segment.organized.support_max_tilt_deg",
                format!("must be in (0, 90] degrees, got {}", o.support_max_tilt_deg),
            ));
        }
        let c = &self.classify;
        if !(c.threshold >= 0.0 && c.threshold <= 1.0) {
            return Err(invalid(
                "classify.threshold",
                format!("must be in [0, 1], got {}", c.threshold),
            ));
        }
        let t = &self.track;
        pos("track.gate", t.gate)?;
        if t.expire_frames == 0 {
            return Err(invalid("track.expire_frames", "must be at least 1"));
        }
        pos("track.process_noise_pos", t.process_noise_pos)?;
        pos("track.measurement_noise_pos", t.measurement_noise_pos)?;
        pos("track.process_noise_yaw", t.process_noise_yaw)?;
        pos("track.measurement_noise_yaw", t.measurement_noise_yaw)?;
        if t.gate > 10.0 {
            return Err(invalid(
                "track.gate",
                format!("{} m is absurdly large (max 10)", t.gate),
            ));
        }
        if !(t.likelihood_floor > 0.0 && t.likelihood_floor <= 0.5) {
            return Err(invalid(
                "track.likelihood_floor",
                format!("must be in (0, 0.5], got {}", t.likelihood_floor),
            ));
        }
        if !(t.posterior_floor > 0.0 && t.posterior_floor <= 0.01) {
            return Err(invalid(
                "track.posterior_floor",
                format!("must be in (0, 0.01], got {}", t.posterior_floor),
            ));
        }
        let cam = &self.camera;
        if cam.width == 0
            || cam.height == 0
            || cam.width as usize > xtiond_client::frame::MAX_WIDTH
            || cam.height as usize > xtiond_client::frame::MAX_HEIGHT
        {
            return Err(invalid(
                "camera.width",
                format!("{}x{} outside 1x1..=640x480", cam.width, cam.height),
            ));
        }
        if cam.fps == 0 || cam.fps > 120 {
            return Err(invalid(
                "camera.fps",
                format!("must be in 1..=120, got {}", cam.fps),
            ));
        }
        if cam.grab_timeout_ms == 0 {
            return Err(invalid("camera.grab_timeout_ms", "must be at least 1"));
        }
        if cam.reconnect_interval_ms == 0 || cam.reconnect_interval_ms > 600_000 {
            return Err(invalid(
                "camera.reconnect_interval_ms",
                format!("must be in 1..=600000, got {}", cam.reconnect_interval_ms),
            ));
        }
        if cam.reconnect_max_ms < cam.reconnect_interval_ms || cam.reconnect_max_ms > 600_000 {
            return Err(invalid(
                "camera.reconnect_max_ms",
                format!(
                    "must be in reconnect_interval_ms ({})..=600000, got {}",
                    cam.reconnect_interval_ms, cam.reconnect_max_ms
                ),
            ));
        }
        if !cam.serial.is_empty() && crate::camera::is_file_uri(&cam.uri) {
            return Err(invalid(
                "camera.serial",
                format!(
                    "selects an OpenNI2 device, but camera.uri is the file '{}' (set one of them)",
                    cam.uri
                ),
            ));
        }
        let ipc = &self.ipc;
        if ipc.prefix.is_empty() || ipc.prefix.len() > 64 {
            return Err(invalid("ipc.prefix", "must be 1..=64 characters"));
        }
        if ipc.frame_buffer == 0 || ipc.frame_buffer > 16 {
            return Err(invalid(
                "ipc.frame_buffer",
                format!("must be in 1..=16, got {}", ipc.frame_buffer),
            ));
        }
        if ipc.max_subscribers == 0 || ipc.max_subscribers > 256 {
            return Err(invalid(
                "ipc.max_subscribers",
                format!("must be in 1..=256, got {}", ipc.max_subscribers),
            ));
        }
        self.ui.address()?;
        Ok(())
    }

    /// The value at a dotted key (`segment.voxel_leaf`) as TOML text, or the whole config.
    pub fn get(&self, key: Option<&str>) -> Result<String, ConfigError> {
        let mut root =
            toml::Value::try_from(self).map_err(|e| invalid("<config>", e.to_string()))?;
        tidy_floats(&mut root);
        match key {
            None => Ok(toml::to_string(&root).unwrap_or_default()),
            Some(k) => {
                let mut v = &root;
                for part in k.split('.') {
                    v = v
                        .get(part)
                        .ok_or_else(|| ConfigError::UnknownKey(k.to_string()))?;
                }
                Ok(v.to_string())
            }
        }
    }

    /// A copy with `key` set to `value` (TOML syntax; a bare word is taken as a string), validated.
    /// `self` is untouched on error.
    pub fn with_set(&self, key: &str, value: &str) -> Result<Config, ConfigError> {
        let mut root =
            toml::Value::try_from(self).map_err(|e| invalid("<config>", e.to_string()))?;
        let parts: Vec<&str> = key.split('.').collect();
        let mut slot = &mut root;
        for part in &parts {
            slot = slot
                .as_table_mut()
                .and_then(|t| t.get_mut(*part))
                .ok_or_else(|| ConfigError::UnknownKey(key.to_string()))?;
        }
        let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or(toml::Value::String(value.to_string())),
            Err(_) => toml::Value::String(value.to_string()),
        };
        // Integers are accepted where floats are expected.
        let parsed = match (&*slot, parsed) {
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (_, p) => p,
        };
        if std::mem::discriminant(&*slot) != std::mem::discriminant(&parsed) {
            return Err(invalid(
                key,
                format!("expected a {}, got `{value}`", slot.type_str()),
            ));
        }
        *slot = parsed;
        let cfg: Config = root
            .try_into()
            .map_err(|e: toml::de::Error| invalid(key, e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Our floats are f32: print them as the shortest f32 text (0.005, not 0.004999999888241291).
fn tidy_floats(v: &mut toml::Value) {
    match v {
        toml::Value::Float(f) => {
            if let Ok(g) = (*f as f32).to_string().parse::<f64>() {
                *f = g;
            }
        }
        toml::Value::Array(a) => a.iter_mut().for_each(tidy_floats),
        toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| tidy_floats(v)),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_bundled_file() {
        Config::default().validate().unwrap();
        let text = include_str!("../../config/xtiond.toml");
        assert_eq!(Config::from_toml_str(text).unwrap(), Config::default());
    }

    #[test]
    fn unknown_keys_are_rejected_by_name() {
        let e = Config::from_toml_str("[segment]\nvoxel_leef = 0.01\n").unwrap_err();
        assert!(e.to_string().contains("voxel_leef"), "{e}");
        // One line that says where.
        assert!(e.to_string().contains("line 2, column 1"), "{e}");
        assert!(!e.to_string().contains('\n'), "{e}");
        let e = Config::from_toml_str(
            "[camera]
fps = [
",
        )
        .unwrap_err();
        assert!(!e.to_string().contains('\n'), "{e}");
    }

    #[test]
    fn out_of_range_values_are_rejected_by_name() {
        let e = Config::from_toml_str("[segment]\nvoxel_leaf = -0.01\n").unwrap_err();
        assert!(e.to_string().contains("segment.voxel_leaf"), "{e}");
        let e =
            Config::from_toml_str("[segment]\ncluster_min_points = 10\ncluster_max_points = 5\n")
                .unwrap_err();
        assert!(e.to_string().contains("cluster_min_points"), "{e}");
    }

    #[test]
    fn ui_listen_is_off_by_default_and_a_bare_port_is_loopback() {
        assert_eq!(Config::default().ui.address().unwrap(), None);
        let c = Config::from_toml_str("[ui]\nlisten = \"8080\"\n").unwrap();
        assert_eq!(
            c.ui.address().unwrap(),
            Some("127.0.0.1:8080".parse().unwrap())
        );
        let c = Config::from_toml_str("[ui]\nlisten = \"0.0.0.0:9000\"\n").unwrap();
        assert_eq!(
            c.ui.address().unwrap(),
            Some("0.0.0.0:9000".parse().unwrap())
        );
        let e = Config::from_toml_str("[ui]\nlisten = \"nowhere\"\n").unwrap_err();
        assert!(e.to_string().contains("ui.listen"), "{e}");
        let e = Config::from_toml_str("[ui]\nlisten = \"127.0.0.1:99999\"\n").unwrap_err();
        assert!(e.to_string().contains("ui.listen"), "{e}");
    }

    #[test]
    fn set_changes_one_value_and_validates() {
        let c = Config::default();
        let d = c.with_set("segment.voxel_leaf", "0.004").unwrap();
        assert_eq!(d.segment.voxel_leaf, 0.004);
        assert!(c.with_set("segment.voxel_leaf", "-1").is_err());
        assert!(c.with_set("segment.nope", "1").is_err());
        assert!(c.with_set("classify.threshold", "high").is_err());
        let d = c.with_set("segment.plane_mode", "single").unwrap();
        assert_eq!(d.segment.plane_mode, PlaneMode::Single);
        assert_eq!(c.get(Some("segment.plane_iterations")).unwrap(), "50");
        assert_eq!(c.get(Some("segment.voxel_leaf")).unwrap(), "0.005");
    }
}
