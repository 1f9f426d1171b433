//! QoS profiles matching rclpy's, set explicitly (ros2-client's defaults are best-effort, depth 1,
//! which does not match rclpy's reliable defaults).

use ros2_client::qos::{Durability, History, QosProfile, WhenFull};

/// rclpy's default for publishers and subscriptions: reliable, volatile, keep-last 10.
pub fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Latched: reliable, transient-local, keep-last `depth`. Late joiners that subscribe
/// transient-local get the last `depth` messages; a volatile subscriber matches but gets no history
/// (the reverse, a volatile publisher and a transient-local subscriber, does not match at all).
/// Use for `/tf_static`, map lists and markers.
pub fn latched(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
}

/// Services (both request and response topics): rclpy's `qos_profile_services_default`, i.e.
/// reliable, volatile, keep-last 10.
pub fn services() -> QosProfile {
    reliable()
}
