//! How rmw_zenoh (ROS 2 Jazzy, `rmw_zenoh_cpp` 0.2.4 and later) names
//! things on Zenoh, so a ROS 2 machine sees the robot's topics as if a ROS
//! node published them:
//!
//! - data: key `<domain>/<topic>/<DDS type name>/<RIHS01 type hash>`, the
//!   topic without its leading slash;
//! - discovery: a liveliness token per node (`NN`), publisher (`MP`) and
//!   subscription (`MS`):
//!   `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<kind>/<enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`,
//!   every `/` inside a name replaced by `%` (so `/` alone is `%`);
//! - the entity's GID: XXH3-128 of its liveliness key, low then high 64 bits
//!   little-endian;
//! - every sample's attachment, written as zenoh-ext's serializer writes
//!   it: sequence number (i64 LE), source timestamp (i64 LE, ns since the
//!   Unix epoch), source GID (a 16-byte array: LEB128 length 16, the bytes).

/// The liveliness admin space of rmw_zenoh.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// The kind of a ROS 2 graph entity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entity {
    Node,
    Publisher,
    Subscription,
}

impl Entity {
    fn as_str(self) -> &'static str {
        match self {
            Entity::Node => "NN",
            Entity::Publisher => "MP",
            Entity::Subscription => "MS",
        }
    }
}

/// A topic's QoS as far as the graph shows it (reliability, durability,
/// keep-last depth; deadline, lifespan and liveliness left at the defaults).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliable: bool,
    pub transient_local: bool,
    pub depth: u32,
}

impl Qos {
    /// The default of `rclcpp::QoS(10)`: reliable, volatile, keep last 10.
    pub const DEFAULT: Qos = Qos { reliable: true, transient_local: false, depth: 10 };
    /// `rclcpp::SensorDataQoS()`: best effort, volatile, keep last 5.
    pub const SENSOR_DATA: Qos = Qos { reliable: false, transient_local: false, depth: 5 };

    /// rmw_zenoh's QoS component:
    /// `reliability:durability:history,depth:deadline:lifespan:liveliness`,
    /// every value written out (rmw_zenoh's parser takes explicit values
    /// whatever its own defaults are), the durations left empty (infinite).
    pub fn keyexpr(&self) -> String {
        let reliability = if self.reliable { 1 } else { 2 };
        let durability = if self.transient_local { 1 } else { 2 };
        format!("{reliability}:{durability}:1,{}:,:,:,,", self.depth)
    }
}

/// A name with every `/` replaced by `%`, as rmw_zenoh mangles them.
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The data key of a topic: `0/lidar/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_...`.
pub fn topic_keyexpr(domain: u32, topic: &str, dds_type: &str, type_hash: &str) -> String {
    format!("{domain}/{}/{dds_type}/{type_hash}", topic.trim_matches('/'))
}

/// Who owns a liveliness token: the session, the node, the entity.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EntityId<'a> {
    pub domain: u32,
    /// The Zenoh session id as Zenoh prints it.
    pub zid: &'a str,
    pub node_id: u32,
    pub entity_id: u32,
    pub namespace: &'a str,
    pub node: &'a str,
}

/// The liveliness key of a node (`topic`: None) or of a publisher or
/// subscription on `topic` with its type, hash and QoS.
pub fn liveliness_keyexpr(id: &EntityId<'_>, kind: Entity, topic: Option<(&str, &str, &str, Qos)>) -> String {
    let mut k = format!("{ADMIN_SPACE}/{}/{}/{}/{}/{}/%/{}/{}", id.domain, id.zid, id.node_id, id.entity_id, kind.as_str(), mangle(id.namespace), mangle(id.node));
    if let Some((name, dds_type, hash, qos)) = topic {
        k.push_str(&format!("/{}/{}/{}/{}", mangle(name), mangle(dds_type), mangle(hash), qos.keyexpr()));
    }
    k
}

/// The GID rmw_zenoh derives from an entity's liveliness key.
pub fn gid(liveliness_key: &str) -> [u8; 16] {
    twox_hash::XxHash3_128::oneshot(liveliness_key.as_bytes()).to_le_bytes()
}

/// The attachment rmw_zenoh sends and expects with every sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    pub sequence_number: i64,
    /// Nanoseconds since the Unix epoch when the sample was published.
    pub source_timestamp: i64,
    pub source_gid: [u8; 16],
}

/// Length of an encoded attachment: two i64, the array's LEB128 length, 16 bytes.
pub const ATTACHMENT_BYTES: usize = 8 + 8 + 1 + 16;

impl Attachment {
    pub fn encode(&self) -> [u8; ATTACHMENT_BYTES] {
        let mut b = [0u8; ATTACHMENT_BYTES];
        b[..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        b[8..16].copy_from_slice(&self.source_timestamp.to_le_bytes());
        b[16] = 16;
        b[17..].copy_from_slice(&self.source_gid);
        b
    }

    /// `None` unless it is exactly an attachment of this form.
    pub fn decode(b: &[u8]) -> Option<Self> {
        if b.len() != ATTACHMENT_BYTES || b[16] != 16 {
            return None;
        }
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&b[17..]);
        Some(Self { sequence_number: i64::from_le_bytes(b[..8].try_into().ok()?), source_timestamp: i64::from_le_bytes(b[8..16].try_into().ok()?), source_gid: gid })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_tokens_are_spelled_as_rmw_zenoh_spells_them() {
        assert_eq!(
            topic_keyexpr(0, "/cmd_vel", "geometry_msgs::msg::dds_::Twist_", "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
            "0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
        );
        let id = EntityId { domain: 0, zid: "1f08f47d73e62323", node_id: 0, entity_id: 11, namespace: "/", node: "static_transform_publisher_QjRTOJWJVsBx8onc" };
        // a token of this shape was captured from rmw_zenoh (tf_static, transient local, depth 1)
        let tf_static = Qos { reliable: true, transient_local: true, depth: 1 };
        assert_eq!(
            liveliness_keyexpr(&id, Entity::Publisher, Some(("/tf_static", "tf2_msgs::msg::dds_::TFMessage_", "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087", tf_static))),
            "@ros2_lv/0/1f08f47d73e62323/0/11/MP/%/%/static_transform_publisher_QjRTOJWJVsBx8onc/%tf_static/tf2_msgs::msg::dds_::TFMessage_/RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087/1:1:1,1:,:,:,,"
        );
        assert_eq!(liveliness_keyexpr(&EntityId { entity_id: 0, node: "sheepdog", ..id }, Entity::Node, None), "@ros2_lv/0/1f08f47d73e62323/0/0/NN/%/%/sheepdog");
        assert_eq!(Qos::SENSOR_DATA.keyexpr(), "2:2:1,5:,:,:,,");
    }

    #[test]
    fn the_attachment_is_what_zenoh_ext_serializes() {
        let a = Attachment { sequence_number: 258, source_timestamp: -2, source_gid: [0xAA; 16] };
        let b = a.encode();
        let mut want = vec![2, 1, 0, 0, 0, 0, 0, 0, 0xFE, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 16];
        want.extend_from_slice(&[0xAA; 16]);
        assert_eq!(b.to_vec(), want);
        assert_eq!(Attachment::decode(&b), Some(a));
        assert_eq!(Attachment::decode(&b[..20]), None);
        // the gid is XXH3-128 of the key, low 64 bits first, little-endian:
        // XXH3-128 of the empty input is 99aa06d3014798d8 6001c324468d497f
        // (xxHash's reference test vector); the node key's as the C library
        // libxxhash 0.8.1 computes it (XXH3_128bits)
        for (key, low, high) in [("", 0x6001c324468d497fu64, 0x99aa06d3014798d8u64), ("@ros2_lv/0/1f08f47d73e62323/0/0/NN/%/%/sheepdog", 0xc38cf203816a43d6, 0x2eadd6f4e30b950a)] {
            let mut want = low.to_le_bytes().to_vec();
            want.extend_from_slice(&high.to_le_bytes());
            assert_eq!(gid(key).to_vec(), want, "{key}");
        }
    }
}
