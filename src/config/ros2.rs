//! `[ros2]`: the ROS 2 bridge (`xtiond-ros2`, crate `ros2/`): its DDS domain, the local
//! addresses DDS may use, the topic names and the `header.frame_id` of each output frame.
//! The daemon itself does not read it: the section lives here so that one file serves the
//! daemon and its bridge, checked by the same code (`xtiond-ros2 --config FILE --set ...`).
//!
//! Names are checked as ROS 2 checks them (rmw's topic and namespace rules): tokens of
//! letters, digits and `_`, not starting with a digit, separated by single `/`, no trailing
//! `/`, at most 247 characters for a whole topic name. Repeated underscores are refused too
//! (ROS 2's naming design reserves them, and ros2-client refuses them).

use super::{ConfigError, Keys, Section};
use serde::{Deserialize, Serialize};

/// The longest ROS 2 topic name (rmw's `RMW_TOPIC_MAX_NAME_LENGTH`, 255 − 8).
pub const TOPIC_MAX_LEN: usize = 247;

/// DDS domain ids ROS 2 allows on Linux (the RTPS port mapping runs out above 232).
pub const DOMAIN_MAX: u16 = 232;

/// The environment variable ROS 2 takes the domain from when `ros2.domain_id` is unset.
pub const DOMAIN_ENV: &str = "ROS_DOMAIN_ID";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// The node's namespace: topics are `/<namespace>/<topic>` (`xtiond` gives
    /// `/xtiond/detections`); "" or "/" puts them at the root. A leading `/` is optional.
    pub namespace: String,
    /// DDS domain, 0..=232. None: `ROS_DOMAIN_ID` from the environment, else 0 (as ROS 2).
    /// (Any integer parses, so that a negative one is refused naming this key.)
    pub domain_id: Option<i64>,
    /// The local IPv4 addresses DDS may use, e.g. `["127.0.0.1"]` (this machine only) or the
    /// robot network's interface address. Empty: every interface, as ROS 2 does.
    pub networks: Vec<String>,
    /// `vision_msgs/msg/Detection3DArray`, every frame (relative to the namespace unless it
    /// starts with `/`).
    pub detections_topic: String,
    /// `visualization_msgs/msg/MarkerArray`: a box and a label per object, for rviz2.
    pub markers_topic: String,
    /// `diagnostic_msgs/msg/DiagnosticArray`, once a second: the daemon's and the bridge's
    /// state.
    pub status_topic: String,
    /// `header.frame_id` of each output frame (`output.frame`).
    pub frame_id: FrameIds,
}

/// The ROS 2 frame names (`header.frame_id`, tf frames) of the three output frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrameIds {
    /// The camera's optical frame (x right, y down, z forward).
    pub camera: String,
    /// The table frame (z up from the support plane).
    pub table: String,
    /// The robot's base frame (`output.base_from_camera`).
    pub base: String,
}

impl Default for FrameIds {
    fn default() -> Self {
        FrameIds {
            camera: "camera_depth_optical_frame".into(),
            table: "table".into(),
            base: "base_link".into(),
        }
    }
}

impl Default for Ros2Config {
    fn default() -> Self {
        Ros2Config {
            namespace: "xtiond".into(),
            domain_id: None,
            networks: Vec::new(),
            detections_topic: "detections".into(),
            markers_topic: "markers".into(),
            status_topic: "status".into(),
            frame_id: FrameIds::default(),
        }
    }
}

impl Ros2Config {
    /// The namespace as ROS 2 writes it: `/xtiond`, or `/` for the root.
    pub fn namespace_path(&self) -> String {
        format!("/{}", self.namespace.trim_start_matches('/'))
    }

    /// The fully qualified name of `topic` (one of the `*_topic` values): itself when it
    /// starts with `/`, else under the namespace.
    pub fn full_topic(&self, topic: &str) -> String {
        if topic.starts_with('/') {
            return topic.to_string();
        }
        let ns = self.namespace.trim_start_matches('/');
        if ns.is_empty() {
            format!("/{topic}")
        } else {
            format!("/{ns}/{topic}")
        }
    }

    /// The DDS domain: `domain_id`, else `ROS_DOMAIN_ID` (checked like `domain_id`, the error
    /// naming the variable), else 0.
    pub fn domain(&self) -> Result<u16, ConfigError> {
        self.domain_from(std::env::var(DOMAIN_ENV).ok().as_deref())
    }

    /// [`Ros2Config::domain`] with the environment's value given.
    pub fn domain_from(&self, env: Option<&str>) -> Result<u16, ConfigError> {
        if let Some(d) = self.domain_id {
            return u16::try_from(d)
                .ok()
                .filter(|d| *d <= DOMAIN_MAX)
                .ok_or_else(|| Keys::of(self).invalid("domain_id", domain_range(d)));
        }
        match env.map(str::trim).filter(|v| !v.is_empty()) {
            None => Ok(0),
            Some(v) => v
                .parse::<u16>()
                .ok()
                .filter(|d| *d <= DOMAIN_MAX)
                .ok_or_else(|| ConfigError::Invalid {
                    key: format!("{DOMAIN_ENV} (environment; ros2.domain_id is unset)"),
                    reason: format!("must be a whole number in 0..={DOMAIN_MAX}, got `{v}`"),
                }),
        }
    }

    /// The addresses of `networks`.
    pub fn network_addrs(&self) -> Vec<std::net::Ipv4Addr> {
        self.networks
            .iter()
            .filter_map(|n| n.parse().ok())
            .collect()
    }
}

fn domain_range(d: i64) -> String {
    format!("must be in 0..={DOMAIN_MAX} (the DDS domains ROS 2 allows), got {d}")
}

/// Why `name` is not a ROS 2 name (a namespace when `namespace`, else a topic name, relative
/// or absolute); None when it is one.
pub fn name_error(name: &str, namespace: bool) -> Option<String> {
    let rel = name.strip_prefix('/').unwrap_or(name);
    if rel.is_empty() {
        return (!namespace).then(|| "must not be empty".into());
    }
    if let Some(c) = rel
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '/'))
    {
        return Some(format!(
            "`{}` has the character {c:?}: ROS 2 names hold only letters, digits, `_` and `/`",
            name.escape_debug()
        ));
    }
    if rel.ends_with('/') {
        return Some(format!("`{name}` must not end with `/`"));
    }
    for token in rel.split('/') {
        if token.is_empty() {
            return Some(format!("`{name}` has an empty part (`//`)"));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Some(format!(
                "`{name}`: the part `{token}` starts with a digit (ROS 2 refuses that; e.g. `cam_{token}`)"
            ));
        }
        if token.contains("__") {
            return Some(format!(
                "`{name}`: the part `{token}` has repeated underscores (reserved in ROS 2 names)"
            ));
        }
    }
    None
}

/// Why `id` cannot be a tf frame id; None when it can.
fn frame_id_error(id: &str) -> Option<String> {
    if id.is_empty() {
        return Some("must not be empty".into());
    }
    if id.len() > 255 {
        return Some(format!("{} characters; at most 255", id.len()));
    }
    if let Some(c) = id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/')))
    {
        return Some(format!(
            "`{}` has the character {c:?}: a frame id holds letters, digits, `_`, `-`, `.` and `/` (no spaces)",
            id.escape_debug()
        ));
    }
    if id.starts_with('/') {
        return Some(format!(
            "`{id}` starts with `/` (tf2 refuses frame ids with a leading slash)"
        ));
    }
    None
}

impl Section for Ros2Config {
    const NAME: &'static str = "ros2";

    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        if let Some(why) = name_error(&self.namespace, true) {
            return Err(k.invalid("namespace", why));
        }
        if let Some(d) = self.domain_id {
            k.ensure((0..=DOMAIN_MAX as i64).contains(&d), "domain_id", || {
                domain_range(d)
            })?;
        }
        for n in &self.networks {
            k.ensure(n.parse::<std::net::Ipv4Addr>().is_ok(), "networks", || {
                format!(
                    "`{}` is not an IPv4 address (e.g. \"127.0.0.1\", or the address of the \
                     robot network's interface)",
                    n.escape_debug()
                )
            })?;
        }
        let topics = [
            ("detections_topic", &self.detections_topic),
            ("markers_topic", &self.markers_topic),
            ("status_topic", &self.status_topic),
        ];
        for (key, topic) in topics {
            if let Some(why) = name_error(topic, false) {
                return Err(k.invalid(key, why));
            }
            let full = self.full_topic(topic);
            k.ensure(full.len() <= TOPIC_MAX_LEN, key, || {
                format!(
                    "`{full}` is {} characters; a ROS 2 topic name has at most {TOPIC_MAX_LEN}",
                    full.len()
                )
            })?;
        }
        let mut full: Vec<(&str, String)> = topics
            .iter()
            .map(|(key, t)| (*key, self.full_topic(t)))
            .collect();
        full.sort_by(|a, b| a.1.cmp(&b.1));
        if let Some(w) = full.windows(2).find(|w| w[0].1 == w[1].1) {
            return Err(k.invalid(w[1].0, format!("`{}` is also ros2.{}", w[1].1, w[0].0)));
        }
        let f = &self.frame_id;
        for (key, id) in [
            ("frame_id.camera", &f.camera),
            ("frame_id.table", &f.table),
            ("frame_id.base", &f.base),
        ] {
            if let Some(why) = frame_id_error(id) {
                return Err(k.invalid(key, why));
            }
        }
        k.ensure(f.camera != f.table && f.camera != f.base && f.table != f.base, "frame_id", || {
            format!(
                "the three frame ids must differ (camera `{}`, table `{}`, base `{}`): tf needs one name per frame",
                f.camera, f.table, f.base
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn refused(text: &str) -> String {
        Config::from_toml_str(text).unwrap_err().to_string()
    }

    #[test]
    fn defaults_give_the_documented_topics() {
        let c = Ros2Config::default();
        c.validate().unwrap();
        assert_eq!(c.full_topic(&c.detections_topic), "/xtiond/detections");
        assert_eq!(c.full_topic(&c.markers_topic), "/xtiond/markers");
        assert_eq!(c.full_topic("/tf_static"), "/tf_static");
        assert_eq!(c.namespace_path(), "/xtiond");
        // (namespace, a relative topic, its full name, the namespace's path)
        for (namespace, topic, full, path) in [
            ("/", "detections", "/detections", "/"),
            (
                "/cell2/xtiond",
                "status",
                "/cell2/xtiond/status",
                "/cell2/xtiond",
            ),
        ] {
            let c = Ros2Config {
                namespace: namespace.into(),
                ..Default::default()
            };
            c.validate().unwrap();
            assert_eq!(c.full_topic(topic), full);
            assert_eq!(c.namespace_path(), path);
        }
    }

    #[test]
    fn names_ros2_would_refuse_are_refused_naming_the_key() {
        // Each `(line, key, why)`: the line alone in `[ros2]` (a frame id as a dotted key) is
        // refused, naming the key and saying why.
        let cases = [
            (
                "namespace = \"1207240044\"",
                "ros2.namespace",
                "starts with a digit",
            ),
            (
                "namespace = \"xtiond/\"",
                "ros2.namespace",
                "must not end with `/`",
            ),
            ("namespace = \"a//b\"", "ros2.namespace", "empty part"),
            ("namespace = \"my cam\"", "ros2.namespace", "' '"),
            ("namespace = \"xt-iond\"", "ros2.namespace", "'-'"),
            (
                "namespace = \"a__b\"",
                "ros2.namespace",
                "repeated underscores",
            ),
            (
                "detections_topic = \"\"",
                "ros2.detections_topic",
                "must not be empty",
            ),
            ("markers_topic = \"~/markers\"", "ros2.markers_topic", "'~'"),
            (
                "status_topic = \"status/\"",
                "ros2.status_topic",
                "end with `/`",
            ),
            (
                "status_topic = \"detections\"",
                "ros2.status_topic",
                "is also ros2.detections_topic",
            ),
            (
                "domain_id = 233",
                "ros2.domain_id",
                "must be in 0..=232 (the DDS domains ROS 2 allows), got 233",
            ),
            ("domain_id = -1", "ros2.domain_id", "got -1"),
            (
                "networks = [\"eth0\"]",
                "ros2.networks",
                "`eth0` is not an IPv4 address",
            ),
            (
                "frame_id.camera = \"camera frame\"",
                "ros2.frame_id.camera",
                "no spaces",
            ),
            (
                "frame_id.base = \"/base_link\"",
                "ros2.frame_id.base",
                "leading slash",
            ),
            (
                "frame_id.table = \"\"",
                "ros2.frame_id.table",
                "must not be empty",
            ),
            (
                "frame_id.table = \"base_link\"",
                "ros2.frame_id",
                "must differ",
            ),
        ];
        for (line, key, why) in cases {
            let e = refused(&format!("[ros2]\n{line}\n"));
            assert!(
                e.contains(&format!("`{key}`")) && e.contains(why),
                "{line}: {e}"
            );
        }
        let long = "a".repeat(250);
        let e = refused(&format!("[ros2]\ndetections_topic = \"{long}\"\n"));
        assert!(
            e.contains("`ros2.detections_topic`") && e.contains("at most 247"),
            "{e}"
        );
        // A frame id may hold slashes, dots and dashes.
        let c = Config::from_toml_str("[ros2.frame_id]\ncamera = \"cam_1/depth.optical-frame\"\n")
            .unwrap();
        assert_eq!(c.ros2.frame_id.camera, "cam_1/depth.optical-frame");
    }

    #[test]
    fn unknown_keys_of_the_section_are_refused() {
        let e = refused("[ros2]\nnamepsace = \"x\"\n");
        assert!(e.contains("namepsace"), "{e}");
        let e = refused("[ros2.frame_id]\nworld = \"map\"\n");
        assert!(e.contains("world"), "{e}");
    }

    #[test]
    fn the_domain_comes_from_the_file_else_the_environment_else_0() {
        let unset = Ros2Config::default();
        assert_eq!(unset.domain_from(None).unwrap(), 0);
        assert_eq!(unset.domain_from(Some("")).unwrap(), 0);
        assert_eq!(unset.domain_from(Some("42")).unwrap(), 42);
        let e = unset.domain_from(Some("300")).unwrap_err().to_string();
        assert!(e.contains("ROS_DOMAIN_ID") && e.contains("`300`"), "{e}");
        let e = unset.domain_from(Some("seven")).unwrap_err().to_string();
        assert!(e.contains("ROS_DOMAIN_ID"), "{e}");
        let set = Ros2Config {
            domain_id: Some(7),
            ..Default::default()
        };
        assert_eq!(set.domain_from(Some("42")).unwrap(), 7);
        // --set reaches the optional key with its own type.
        let c = Config::default().with_set("ros2.domain_id", "12").unwrap();
        assert_eq!(c.ros2.domain_id, Some(12));
        let e = Config::default()
            .with_set("ros2.domain_id", "500")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ros2.domain_id"), "{e}");
        let c = Config::default()
            .with_set("ros2.networks", "[\"127.0.0.1\"]")
            .unwrap();
        assert_eq!(c.ros2.network_addrs(), vec![std::net::Ipv4Addr::LOCALHOST]);
    }

    #[test]
    fn the_daemon_refuses_to_set_the_bridges_keys_at_run_time() {
        let e = Config::default()
            .with_assignments("ros2.namespace=cell2")
            .unwrap_err();
        assert!(
            e.contains("ros2.namespace") && e.contains("xtiond-ros2"),
            "{e}"
        );
    }
}
