//! `tf2_msgs`: what `/tf` and `/tf_static` carry.

use super::geometry_msgs::TransformStamped;
use super::{ros_type, Serialize};

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

ros_type!(TFMessage, "tf2_msgs", "TFMessage");
