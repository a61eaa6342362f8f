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
mod ipc;
mod output;
mod ros2;
mod segment;
mod size;
mod track;
mod ui;

pub use camera::{fake_uri, is_file_uri, CameraConfig};
pub use classify::ClassifyConfig;
pub use output::{OutputConfig, OutputFrame};
pub use ros2::{FrameIds, Ros2Config};
pub use segment::{ClusterMethod, OrganizedConfig, PlaneMode, SegmentConfig, SegmentMethod};
pub use size::MAX_VALUE_BYTES;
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
    /// A command line's `--set` with a key that is not a full dotted key, and the full keys it
    /// may have meant.
    #[error("unknown config key `{key}`{hint}")]
    UnknownSetKey { key: String, hint: String },
    #[error("--set needs KEY=VALUE, got `{0}`")]
    NotAssignment(String),
    /// A whole section named where one key is meant (`segment={}`).
    #[error(
        "`{0}` is a section, not a key: set its keys one at a time (`{0}.KEY=VALUE`; \
         `xtiond get {0}` lists them)"
    )]
    Section(String),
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

/// A section of the configuration file (`[camera]`, `[segment]`, `[segment.organized]`, ...):
/// it checks its own values, and its errors name the key as `NAME.key`.
pub trait Section {
    /// The section's name in the file.
    const NAME: &'static str;
    /// Check every value's range (and how values of this section fit together).
    fn validate(&self) -> Result<(), ConfigError>;
}

/// The range checks of one section: each error names its key as `section.key`.
struct Keys(&'static str);

impl Keys {
    fn of<S: Section>(_: &S) -> Keys {
        Keys(S::NAME)
    }

    /// The error for `key` of this section.
    fn invalid(&self, key: &str, reason: impl Into<String>) -> ConfigError {
        invalid(&format!("{}.{key}", self.0), reason)
    }

    /// `ok`, or the error for `key` with the reason `why()` gives.
    fn ensure<R: Into<String>>(
        &self,
        ok: bool,
        key: &str,
        why: impl FnOnce() -> R,
    ) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(self.invalid(key, why()))
        }
    }

    /// A positive finite number.
    fn positive(&self, key: &str, v: f32) -> Result<(), ConfigError> {
        self.ensure(v.is_finite() && v > 0.0, key, || {
            format!("must be a positive finite number, got {v}")
        })
    }

    /// A length the depth sensor can resolve: at least [`segment::MIN_LENGTH`].
    fn resolvable(&self, key: &str, v: f32) -> Result<(), ConfigError> {
        let min = segment::MIN_LENGTH;
        self.ensure(v >= min, key, || {
            format!(
                "{v} m is finer than the depth sensor resolves (its depth step is about 0.7 mm \
                 at 0.5 m); at least {min} m"
            )
        })
    }

    /// A whole number in `range`: the error says the range and the value.
    fn in_range<T>(
        &self,
        key: &str,
        v: T,
        range: std::ops::RangeInclusive<T>,
    ) -> Result<(), ConfigError>
    where
        T: PartialOrd + std::fmt::Display,
    {
        self.ensure(range.contains(&v), key, || {
            format!("must be in {}..={}, got {v}", range.start(), range.end())
        })
    }

    /// A finite number in [0, max].
    fn within(&self, key: &str, v: f32, max: f32) -> Result<(), ConfigError> {
        self.ensure(v.is_finite() && (0.0..=max).contains(&v), key, || {
            format!("must be in [0, {max}], got {v}")
        })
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
    pub output: OutputConfig,
    /// The ROS 2 bridge's (`xtiond-ros2`); the daemon does not read it.
    pub ros2: Ros2Config,
}

impl Config {
    /// Load a TOML file; unknown keys and invalid values are errors that name the key.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text =
            crate::formats::file::read_regular_text(path, crate::formats::file::MAX_CONFIG_BYTES)
                .map_err(|source| ConfigError::Io {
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
        Ok(cfg.normalized())
    }

    /// The same configuration with its values in canonical form (the base quaternion of unit
    /// length); call after [`Config::validate`].
    pub fn normalized(mut self) -> Config {
        self.output = self.output.normalized();
        self
    }

    /// Check every value's range, section by section (each [`Section`] checks its own keys).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.segment.validate()?;
        self.classify.validate()?;
        self.track.validate()?;
        self.camera.validate()?;
        self.ipc.validate()?;
        self.ui.validate()?;
        self.output.validate()?;
        self.ros2.validate()?;
        size::check(self)
    }

    /// Every dotted key (`camera.uri`, ..., `segment.organized.stride`, ...), optional ones
    /// (`classify.model`, `ipc.root`, `ui.listen`, ...) included, sorted.
    pub fn keys() -> Vec<String> {
        let all = Config::with_optionals();
        fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
            for (k, v) in v.as_table().into_iter().flatten() {
                match v {
                    toml::Value::Table(_) => leaves(&format!("{prefix}{k}."), v, out),
                    _ => out.push(format!("{prefix}{k}")),
                }
            }
        }
        let mut out = Vec::new();
        if let Ok(root) = toml::Value::try_from(&all) {
            leaves("", &root, &mut out);
        }
        out
    }

    /// The defaults with every optional key set to a placeholder of its type.
    fn with_optionals() -> Config {
        let mut all = Config::default();
        all.classify.model = Some(PathBuf::new());
        all.classify.pose_model = Some(PathBuf::new());
        all.ipc.root = Some(PathBuf::new());
        all.ui.listen = Some(String::new());
        all.ros2.domain_id = Some(0);
        all
    }

    /// A copy with the `key=value` lines of a control SET applied, all or nothing (blank lines
    /// ignored); keys that cannot change at run time are refused by name, a key without its
    /// section with the full keys it may mean, and a key given twice (which of the two would
    /// hold is anyone's guess) by name.
    pub fn with_assignments(&self, text: &str) -> Result<Config, String> {
        let mut next = self.clone();
        let mut seen: Vec<&str> = Vec::new();
        for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
            let (k, v) = line
                .split_once('=')
                .ok_or_else(|| format!("`{}` is not key=value", line.escape_debug()))?;
            let (k, v) = (k.trim(), v.trim());
            if k.starts_with("ros2.") {
                return Err(format!(
                    "`{k}` is the ROS 2 bridge's: xtiond-ros2 reads it from its configuration \
                     file at its start (change the file, restart xtiond-ros2)"
                ));
            }
            if Config::is_fixed_key(k) {
                return Err(format!(
                    "`{k}` cannot be changed at run time (restart the daemon)"
                ));
            }
            if seen.contains(&k) {
                return Err(format!(
                    "`{}` is given twice in one change: give each key once",
                    k.escape_debug()
                ));
            }
            seen.push(k);
            next = next.with_set(k, v).map_err(|e| match e {
                ConfigError::UnknownKey(_) => match Config::full_keys(k) {
                    Some(full) => format!("{e} (the full key: {})", full.join(" or ")),
                    None => e.to_string(),
                },
                e => e.to_string(),
            })?;
        }
        if seen.is_empty() {
            return Err("no key=value given".into());
        }
        Ok(next)
    }

    /// For a key given without its section (`plane_mode`): the full keys it may mean
    /// (`` `segment.plane_mode` ``), quoted; None for a dotted key or a name no key ends in.
    pub fn full_keys(key: &str) -> Option<Vec<String>> {
        if key.contains('.') {
            return None;
        }
        let full: Vec<String> = Config::keys()
            .into_iter()
            .filter(|k| k.rsplit('.').next() == Some(key))
            .map(|k| format!("`{k}`"))
            .collect();
        (!full.is_empty()).then_some(full)
    }

    /// Keys that cannot change while the daemon runs (`set` and a reload refuse them):
    /// `camera.uri`, every `ipc.*` (the services exist) and every `ui.*` (the page listens).
    pub fn is_fixed_key(key: &str) -> bool {
        key == "camera.uri" || key.starts_with("ipc.") || key.starts_with("ui.")
    }

    /// The dotted keys whose values differ between `self` and `other`, sorted (an optional
    /// key set in one and not the other counts).
    pub fn changed_keys(&self, other: &Config) -> Vec<String> {
        let (a, b) = (self.flat(), other.flat());
        let mut keys: Vec<String> = a
            .iter()
            .filter(|(k, v)| b.get(*k) != Some(v))
            .map(|(k, _)| k.clone())
            .chain(b.keys().filter(|k| !a.contains_key(*k)).cloned())
            .collect();
        keys.sort();
        keys.dedup();
        keys
    }

    /// The dotted keys that have a value in `self` (unset optional keys left out).
    fn keys_set(&self) -> std::collections::BTreeSet<String> {
        self.flat().into_keys().collect()
    }

    /// Every set key and its value as TOML text.
    fn flat(&self) -> std::collections::BTreeMap<String, String> {
        fn leaves(
            prefix: &str,
            v: &toml::Value,
            out: &mut std::collections::BTreeMap<String, String>,
        ) {
            for (k, v) in v.as_table().into_iter().flatten() {
                match v {
                    toml::Value::Table(_) => leaves(&format!("{prefix}{k}."), v, out),
                    _ => {
                        out.insert(format!("{prefix}{k}"), v.to_string());
                    }
                }
            }
        }
        let mut out = std::collections::BTreeMap::new();
        if let Ok(root) = toml::Value::try_from(self) {
            leaves("", &root, &mut out);
        }
        out
    }

    /// The dotted keys a TOML text sets (whatever their values), e.g. to see which keys a
    /// configuration file spells out. Text that is not TOML sets none.
    pub fn keys_in(text: &str) -> Vec<String> {
        fn leaves(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
            for (k, v) in t {
                match v {
                    toml::Value::Table(t) => leaves(&format!("{prefix}{k}."), t, out),
                    _ => out.push(format!("{prefix}{k}")),
                }
            }
        }
        let mut out = Vec::new();
        if let Ok(t) = toml::from_str::<toml::Table>(text) {
            leaves("", &t, &mut out);
        }
        out.sort();
        out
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

    /// A copy with each `KEY=VALUE` of a command line's `--set`s applied in order (each
    /// validated); a key without its section is refused with the full keys it may mean.
    pub fn with_sets(mut self, sets: &[String]) -> Result<Config, ConfigError> {
        for kv in sets {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| ConfigError::NotAssignment(kv.clone()))?;
            let k = k.trim();
            self = self.with_set(k, v.trim()).map_err(|e| match e {
                ConfigError::UnknownKey(_) => ConfigError::UnknownSetKey {
                    key: k.to_string(),
                    hint: full_key_hint(k),
                },
                e => e,
            })?;
        }
        Ok(self)
    }

    /// A copy with `key` set to `value` (TOML syntax; a bare word is taken as a string), validated.
    /// `self` is untouched on error.
    pub fn with_set(&self, key: &str, value: &str) -> Result<Config, ConfigError> {
        let mut root =
            toml::Value::try_from(self).map_err(|e| invalid("<config>", e.to_string()))?;
        let parts: Vec<&str> = key.split('.').collect();
        // An optional key that is unset (`classify.pose_model`) is not in the tree yet: put it
        // there with a placeholder of its type.
        let optional =
            !Config::keys_set(self).contains(key) && Config::keys().iter().any(|k| k == key);
        let placeholder = || {
            optional
                .then(|| Config::with_optionals().get(Some(key)).ok())
                .flatten()
                .and_then(|text| toml::from_str::<toml::Table>(&format!("v = {text}")).ok())
                .and_then(|mut t| t.remove("v"))
                .unwrap_or(toml::Value::String(String::new()))
        };
        let mut slot = &mut root;
        for (i, part) in parts.iter().enumerate() {
            let table = slot
                .as_table_mut()
                .ok_or_else(|| ConfigError::UnknownKey(key.to_string()))?;
            if optional && i + 1 == parts.len() {
                table.entry(part.to_string()).or_insert_with(placeholder);
            }
            slot = table
                .get_mut(*part)
                .ok_or_else(|| ConfigError::UnknownKey(key.to_string()))?;
        }
        // A section replaced whole would put every key of it that the value leaves out back
        // to its default, silently.
        if slot.is_table() {
            return Err(ConfigError::Section(key.to_string()));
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
            // the message alone: its text also names the key, on lines of its own
            .map_err(|e: toml::de::Error| invalid(key, e.message().trim()))?;
        cfg.validate()?;
        Ok(cfg.normalized())
    }
}

/// For a key without its section: the full keys it may have meant.
fn full_key_hint(key: &str) -> String {
    if key.contains('.') {
        return String::new();
    }
    match Config::full_keys(key) {
        None => " (--set takes the full key, section.key)".into(),
        Some(full) => format!(" (--set takes the full key: {})", full.join(" or ")),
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

    /// A change names keys, one each: a whole section would reset what it leaves out, a key
    /// given twice is ambiguous, and a key without its section gets the full keys it may mean.
    #[test]
    fn a_change_names_each_key_once_and_in_full() {
        let c = Config::default()
            .with_set("segment.plane_distance", "0.02")
            .unwrap();
        for (text, want) in [
            (
                "segment={}",
                "`segment` is a section, not a key: set its keys one at a time",
            ),
            (
                "segment.organized={ stride = 1 }",
                "`segment.organized` is a section",
            ),
            (
                "classify.threshold=0.6\nclassify.threshold=0.7",
                "`classify.threshold` is given twice in one change",
            ),
            (
                "plane_mode=single",
                "unknown config key `plane_mode` (the full key: `segment.plane_mode`)",
            ),
            ("uri=x.xrec", "(the full key: `camera.uri`)"),
            ("no_such_thing=1", "unknown config key `no_such_thing`"),
        ] {
            let e = c.with_assignments(text).unwrap_err();
            assert!(e.contains(want), "{text}: {e}");
        }
        // Nothing was reset by the refused section.
        assert_eq!(c.segment.plane_distance, 0.02);
        let e = c.with_set("segment", "{}").unwrap_err();
        assert!(matches!(e, ConfigError::Section(_)), "{e}");
        // Arrays are values, not sections.
        c.with_set("segment.crop_min", "[-1.0, -1.0, 0.2]").unwrap();
        // A value of the right type but the wrong shape: one line, the key named once.
        let e = c
            .with_set("segment.organized.crop_max", "[0.5, 0.5]")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "invalid value for `segment.organized.crop_max`: invalid length 2, expected an array of length 3"
        );
    }

    /// Each section refuses its own bad values with the message the whole file gets, naming
    /// the key `section.key`.
    #[test]
    fn each_section_names_its_own_keys() {
        let cases = [
            (
                "[segment]\nvoxel_leaf = -0.01",
                "invalid value for `segment.voxel_leaf`: must be a positive finite number, got -0.01",
            ),
            (
                "[segment]\ncrop_min = [0.0, 0.0, 2.0]",
                "invalid value for `segment.crop_min`: crop_min[2] = 2 must be finite and below crop_max[2] = 1.4",
            ),
            (
                "[segment.organized]\ncrop_max = [0.9, 0.7, 0.1]",
                "invalid value for `segment.organized.crop_min`: crop_min[2] = 0.2 must be finite and below crop_max[2] = 0.1",
            ),
            (
                "[segment.organized]\nstride = 9",
                "invalid value for `segment.organized.stride`: must be in 1..=4, got 9",
            ),
            (
                "[segment.organized]\ncolour_edge = 500.0",
                "invalid value for `segment.organized.colour_edge`: must be in [0, 442], got 500",
            ),
            (
                "[classify]\nthreshold = 2.0",
                "invalid value for `classify.threshold`: must be in [0, 1], got 2",
            ),
            (
                "[track]\ngate = 20.0",
                "invalid value for `track.gate`: 20 m is absurdly large (max 10)",
            ),
            (
                "[track]\nexpire_frames = 0",
                "invalid value for `track.expire_frames`: must be at least 1",
            ),
            (
                "[camera]\nfps = 0",
                "invalid value for `camera.fps`: must be in 1..=120, got 0",
            ),
            (
                "[camera]\nwidth = 1280",
                "invalid value for `camera.width`: 1280x480 outside 1x1..=640x480",
            ),
            (
                "[camera]\nheight = 100000",
                "invalid value for `camera.height`: 640x100000 outside 1x1..=640x480",
            ),
            (
                "[segment]\nvoxel_leaf = 1e-30",
                "invalid value for `segment.voxel_leaf`: 0.000000000000000000000000000001 m is finer than the depth sensor resolves (its depth step is about 0.7 mm at 0.5 m); at least 0.0005 m",
            ),
            (
                "[camera]\nreconnect_interval_ms = 200\nreconnect_max_ms = 100",
                "invalid value for `camera.reconnect_max_ms`: must be in reconnect_interval_ms (200)..=600000, got 100",
            ),
            (
                "[camera]\nserial = \"1207240044\"\nuri = \"scene.xrec?faults=1\"",
                "invalid value for `camera.serial`: selects an OpenNI2 device, but camera.uri is the file 'scene.xrec?faults=1' (set one of them)",
            ),
            (
                "[ipc]\nprefix = \"\"",
                "invalid value for `ipc.prefix`: must be 1..=64 characters",
            ),
            (
                "[output]\nbase_from_camera = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
                "invalid value for `output.base_from_camera`: the quaternion [qx, qy, qz, qw] has zero length ([0.0, 0.0, 0.0, 0.0]); the identity is [0, 0, 0, 1]",
            ),
            (
                "[output]\nbase_from_camera = [0.0, 0.0, 1e300, 0.0, 0.0, 0.0, 1.0]",
                "invalid value for `output.base_from_camera`: the translation [tx, ty, tz] must be finite metres within ±100, got [0.0, 0.0, 1e300]",
            ),
            (
                "[ipc]\nframe_buffer = 0",
                "invalid value for `ipc.frame_buffer`: must be in 1..=16, got 0",
            ),
        ];
        for (text, want) in cases {
            let cfg: Config = toml::from_str(text).unwrap();
            let whole = Config::from_toml_str(text).unwrap_err().to_string();
            assert_eq!(whole, want, "{text}");
            // The section alone says the same.
            let section = [
                cfg.segment.validate(),
                cfg.classify.validate(),
                cfg.track.validate(),
                cfg.camera.validate(),
                cfg.ipc.validate(),
                cfg.ui.validate(),
                cfg.output.validate(),
            ]
            .into_iter()
            .find_map(Result::err)
            .unwrap();
            assert_eq!(section.to_string(), want, "{text}");
        }
        // The organized sub-section checks itself too.
        let o = OrganizedConfig {
            min_pixels: 0,
            ..OrganizedConfig::default()
        };
        assert_eq!(
            o.validate().unwrap_err().to_string(),
            "invalid value for `segment.organized.min_pixels`: must be in 1..=max_pixels (200000), got 0"
        );
        for s in [
            Config::default().segment.validate(),
            Config::default().camera.validate(),
            Config::default().ipc.validate(),
        ] {
            s.unwrap();
        }
    }

    /// Every key, optional ones included, is spelled out in `config/xtiond.toml` (optional
    /// ones commented out, as `# key = ...`), under its own section.
    #[test]
    fn the_bundled_file_lists_every_key() {
        let text = include_str!("../../config/xtiond.toml");
        let keys: Vec<(String, String)> = Config::keys()
            .into_iter()
            .map(|k| {
                let (section, key) = k.rsplit_once('.').unwrap();
                (section.to_string(), key.to_string())
            })
            .collect();
        assert!(keys.len() > 50, "{}", keys.len());
        // The file's lines by section: `[a.b]` starts section `a.b`.
        let mut section = String::new();
        let mut listed = std::collections::HashSet::new();
        for line in text.lines() {
            let l = line.trim();
            if let Some(rest) = l.strip_prefix('[') {
                section = rest.split(']').next().unwrap().to_string();
                continue;
            }
            let l = l.trim_start_matches('#').trim();
            if let Some((k, _)) = l.split_once('=') {
                listed.insert((section.clone(), k.trim().to_string()));
            }
        }
        let missing: Vec<_> = keys.iter().filter(|k| !listed.contains(*k)).collect();
        assert!(missing.is_empty(), "not in config/xtiond.toml: {missing:?}");
    }
}
