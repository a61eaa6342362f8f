//! The DDS side: one participant in the configured domain, restricted to the configured local
//! addresses (`ros2.networks`), one ROS 2 node `xtiond_ros2` in the namespace, and a writer per
//! topic with its QoS:
//!
//! | topic | type | QoS |
//! |---|---|---|
//! | `ros2.detections_topic` | `vision_msgs/msg/Detection3DArray` | reliable, volatile, keep last 10 |
//! | `ros2.markers_topic` | `visualization_msgs/msg/MarkerArray` | reliable, transient local, keep last 10 (a late rviz2 gets the scene at once) |
//! | `ros2.status_topic` | `diagnostic_msgs/msg/DiagnosticArray` | reliable, volatile, keep last 10 |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | reliable, transient local, keep last 1 (as tf2's static broadcaster) |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | reliable, volatile, keep last 100 (as tf2's broadcaster) |
//!
//! Reliable writers never wait for a slow reader: a sample that does not fit is dropped and
//! counted ([`WhenFull::Fail`]); the daemon's next frame follows 33 ms later anyway. Each
//! writer keeps at most its history depth of samples (DDS `ResourceLimits`): RustDDS
//! otherwise keeps up to 8192 samples of a writer no reader has acknowledged, which is every
//! writer nobody reads (the bridge's memory grew by 100 kB/s with no reader).

use crate::msgs::diagnostic_msgs::DiagnosticArray;
use crate::msgs::tf2_msgs::TFMessage;
use crate::msgs::vision_msgs::Detection3DArray;
use crate::msgs::visualization_msgs::MarkerArray;
use crate::msgs::RosType;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
};
use rustdds::{policy, QosPolicies, QosPolicyBuilder, TopicKind};
use serde::Serialize;
use xtiond::config::Ros2Config;

/// The bridge's ROS 2 node name.
pub const NODE_NAME: &str = "xtiond_ros2";

/// Errors setting DDS up, naming what failed.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    #[error("DDS participant in domain {domain}: {message}")]
    Participant { domain: u16, message: String },
    #[error("ros2.networks: {0}")]
    Networks(String),
    #[error("ROS 2 node {namespace}/{NODE_NAME}: {message}")]
    Node { namespace: String, message: String },
    #[error("topic {topic}: {message}")]
    Topic { topic: String, message: String },
}

fn qos(durability: Durability, depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(durability)
        .history(History::KeepLast { depth })
}

/// The node and its writers.
pub struct Dds {
    pub detections: Publisher<Detection3DArray>,
    pub markers: Publisher<MarkerArray>,
    pub status: Publisher<DiagnosticArray>,
    pub tf_static: Publisher<TFMessage>,
    pub tf: Publisher<TFMessage>,
    /// The fully qualified topic names, in the order above.
    pub topics: [String; 5],
    pub domain: u16,
    // Dropped last: the writers belong to it.
    _node: Node,
    _context: Context,
}

/// The local IPv4 addresses of this machine's interfaces.
pub fn local_addresses() -> Vec<std::net::Ipv4Addr> {
    let mut out = Vec::new();
    let mut ifs: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills a list we walk read-only and free with freeifaddrs.
    unsafe {
        if libc::getifaddrs(&mut ifs) != 0 {
            return out;
        }
        let mut p = ifs;
        while !p.is_null() {
            let a = (*p).ifa_addr;
            if !a.is_null() && (*a).sa_family as i32 == libc::AF_INET {
                let sin = &*(a as *const libc::sockaddr_in);
                out.push(std::net::Ipv4Addr::from(u32::from_be(sin.sin_addr.s_addr)));
            }
            p = (*p).ifa_next;
        }
        libc::freeifaddrs(ifs);
    }
    out
}

impl Dds {
    pub fn new(cfg: &Ros2Config, domain: u16) -> Result<Dds, DdsError> {
        let nets = cfg.network_addrs();
        let mut builder = rustdds::DomainParticipantBuilder::new(domain);
        if !nets.is_empty() {
            let local = local_addresses();
            if let Some(n) = nets.iter().find(|n| !local.contains(n)) {
                return Err(DdsError::Networks(format!(
                    "{n} is not an address of this machine (its IPv4 addresses: {})",
                    local
                        .iter()
                        .map(|a| a.to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
            builder = builder.with_only_networks(nets.iter().copied());
        }
        let participant = builder.build().map_err(|e| DdsError::Participant {
            domain,
            message: e.to_string(),
        })?;
        let context =
            Context::from_domain_participant(participant).map_err(|e| DdsError::Participant {
                domain,
                message: e.to_string(),
            })?;
        let namespace = cfg.namespace_path();
        let node_err = |message: String| DdsError::Node {
            namespace: namespace.clone(),
            message,
        };
        let name = NodeName::new(&namespace, NODE_NAME).map_err(|e| node_err(e.to_string()))?;
        let mut node = context
            .new_node(name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| node_err(format!("{e:?}")))?;
        let topics = [
            cfg.full_topic(&cfg.detections_topic),
            cfg.full_topic(&cfg.markers_topic),
            cfg.full_topic(&cfg.status_topic),
            "/tf_static".to_string(),
            "/tf".to_string(),
        ];
        let detections = writer(&context, &mut node, &topics[0], Durability::Volatile, 10)?;
        let markers = writer(
            &context,
            &mut node,
            &topics[1],
            Durability::TransientLocal,
            10,
        )?;
        let status = writer(&context, &mut node, &topics[2], Durability::Volatile, 10)?;
        let tf_static = writer(
            &context,
            &mut node,
            &topics[3],
            Durability::TransientLocal,
            1,
        )?;
        let tf = writer(&context, &mut node, &topics[4], Durability::Volatile, 100)?;
        Ok(Dds {
            detections,
            markers,
            status,
            tf_static,
            tf,
            topics,
            domain,
            _node: node,
            _context: context,
        })
    }
}

/// A writer of `M` on the fully qualified topic `full`: reliable, `durability`, keep last
/// `depth`, and no more than `depth` samples kept (the topic carries the limit, which the
/// writer takes from it; ros2-client's QoS profile has no resource limits).
fn writer<M: Serialize + RosType>(
    context: &Context,
    node: &mut Node,
    full: &str,
    durability: Durability,
    depth: usize,
) -> Result<Publisher<M>, DdsError> {
    let err = |message: String| DdsError::Topic {
        topic: full.to_string(),
        message,
    };
    // Checked as ROS 2 names are; an absolute name `/a/b` is the DDS topic `rt/a/b`.
    Name::parse(full).map_err(|e| err(e.to_string()))?;
    let limits = QosPolicyBuilder::new()
        .resource_limits(policy::ResourceLimits {
            max_samples: depth as i32,
            max_instances: 1,
            max_samples_per_instance: depth as i32,
        })
        .build();
    let dds_qos = QosPolicies::from(&qos(durability, depth)).modify_by(&limits);
    let topic = context
        .domain_participant()
        .create_topic(
            format!("rt{full}"),
            MessageTypeName::new(M::PACKAGE, M::NAME).dds_msg_type(),
            &dds_qos,
            TopicKind::NoKey,
        )
        .map_err(|e| err(e.to_string()))?;
    node.create_publisher::<M>(&topic, None)
        .map_err(|e| err(e.to_string()))
}
