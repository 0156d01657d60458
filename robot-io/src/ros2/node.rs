//! The robot as one ROS 2 node on Zenoh: a Zenoh session in router mode
//! listening on one endpoint (by default `tcp/127.0.0.1:7447`, where
//! rmw_zenoh's nodes look for their router), a liveliness token for the
//! node, and for every topic a Zenoh publisher on rmw_zenoh's key with its
//! liveliness token and the attachment on every sample. Multicast scouting
//! is off and nothing is connected to: the only way in is the endpoint.
//!
//! Teleoperation (geometry_msgs/Twist in) is a security boundary: nothing
//! from outside the robot's own computer may move the robot. It is off
//! unless asked for, and a node asked for it refuses to open unless its
//! endpoint resolves to loopback addresses only; the Twists it receives are
//! only kept in an inbox that the control loop reads, where they replace
//! the planner's command and go through the safety layer like it.

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

use zenoh::Wait;

use super::graph::{self, Attachment, Entity, EntityId, Qos};
use super::messages::{dds_type_name, RosMessage, Twist};
use super::type_hash;

/// Where and as whom the node talks.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Options {
    /// The Zenoh endpoint the session listens on (`tcp/HOST:PORT`).
    pub listen: String,
    /// The ROS domain id (`ROS_DOMAIN_ID`).
    pub domain: u32,
    pub node: String,
    pub namespace: String,
    /// Accept geometry_msgs/Twist on this topic (teleoperation); None: off.
    pub teleop_topic: Option<String>,
}

/// rmw_zenoh's router endpoint, where ROS 2 nodes on this machine connect.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";
/// The topic a ROS 2 teleop tool publishes to.
pub const TELEOP_TOPIC: &str = "/cmd_vel";

impl Default for Ros2Options {
    fn default() -> Self {
        Self { listen: DEFAULT_ENDPOINT.into(), domain: 0, node: "sheepdog".into(), namespace: "/".into(), teleop_topic: None }
    }
}

/// Why the node could not start or publish.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error("ROS 2 endpoint {endpoint:?}: {what}")]
    Endpoint { endpoint: String, what: String },
    #[error("teleoperation refused: the ROS 2 endpoint {endpoint:?} is reachable from outside this computer ({addrs}); nothing from outside the robot's own computer may move the robot, so --ros2-teleop needs a loopback endpoint such as tcp/127.0.0.1:7447")]
    TeleopNotLoopback { endpoint: String, addrs: String },
    #[error("ROS 2 type {0}")]
    Type(#[from] type_hash::UnknownType),
    #[error("Zenoh ({what}): {detail}")]
    Zenoh { what: &'static str, detail: String },
}

fn zerr(what: &'static str) -> impl FnOnce(zenoh::Error) -> Ros2Error {
    move |e| Ros2Error::Zenoh { what, detail: e.to_string() }
}

/// The socket addresses a `tcp/HOST:PORT` endpoint names (metadata after
/// `?` or `#` ignored). Only TCP is built in.
pub fn endpoint_addrs(endpoint: &str) -> Result<Vec<SocketAddr>, Ros2Error> {
    let bad = |what: &str| Ros2Error::Endpoint { endpoint: endpoint.to_string(), what: what.to_string() };
    let locator = endpoint.split(['?', '#']).next().unwrap_or_default();
    let Some((proto, addr)) = locator.split_once('/') else {
        return Err(bad("not PROTOCOL/HOST:PORT (e.g. tcp/127.0.0.1:7447)"));
    };
    if proto != "tcp" {
        return Err(bad("only tcp endpoints are built in"));
    }
    let addrs: Vec<SocketAddr> = addr.to_socket_addrs().map_err(|e| bad(&format!("cannot resolve {addr}: {e}")))?.collect();
    if addrs.is_empty() {
        return Err(bad("resolves to no address"));
    }
    Ok(addrs)
}

/// Whether every address the endpoint names is a loopback address (an
/// unspecified address such as 0.0.0.0 listens on every interface).
pub fn is_loopback_only(endpoint: &str) -> Result<bool, Ros2Error> {
    Ok(endpoint_addrs(endpoint)?.iter().all(|a| a.ip().is_loopback()))
}

/// The Twists that came in, the newest kept.
#[derive(Debug, Clone, Default)]
pub struct TeleopInbox(Arc<Mutex<Inbox>>);

#[derive(Debug, Default)]
struct Inbox {
    latest: Option<(Instant, Twist)>,
    received: u64,
    rejected: u64,
}

impl TeleopInbox {
    fn take_sample(&self, payload: &[u8]) {
        let Ok(mut inbox) = self.0.lock() else { return };
        match Twist::from_cdr(payload) {
            Ok(t) if t.to_command(0.0).is_some() => {
                inbox.received += 1;
                inbox.latest = Some((Instant::now(), t));
            }
            Ok(_) | Err(_) => inbox.rejected += 1,
        }
    }

    /// The newest Twist if it arrived within `max_age` (a teleop tool
    /// repeats its command; one that stops sending stops the robot's
    /// following it).
    pub fn fresh(&self, max_age: Duration) -> Option<Twist> {
        let inbox = self.0.lock().ok()?;
        inbox.latest.filter(|(at, _)| at.elapsed() <= max_age).map(|(_, t)| t)
    }

    /// (Twists taken, messages refused as malformed or non-finite).
    pub fn counts(&self) -> (u64, u64) {
        self.0.lock().map(|i| (i.received, i.rejected)).unwrap_or_default()
    }
}

struct TopicPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    gid: [u8; 16],
    sequence: i64,
}

/// Counts of what the node sent.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Ros2Stats {
    pub messages: u64,
    pub bytes: u64,
    /// (messages, bytes) per topic.
    pub by_topic: BTreeMap<String, (u64, u64)>,
}

/// One ROS 2 node on its own Zenoh session.
pub struct Ros2Node {
    session: zenoh::Session,
    zid: String,
    options: Ros2Options,
    _node_token: zenoh::liveliness::LivelinessToken,
    publishers: BTreeMap<String, TopicPublisher>,
    next_entity: u32,
    teleop: Option<(TeleopInbox, zenoh::pubsub::Subscriber<()>, zenoh::liveliness::LivelinessToken)>,
    pub stats: Ros2Stats,
}

impl Ros2Node {
    /// Opens the session and announces the node; with a teleop topic, also
    /// the Twist subscription (refused unless the endpoint is loopback only).
    pub fn open(options: Ros2Options) -> Result<Self, Ros2Error> {
        let addrs = endpoint_addrs(&options.listen)?;
        if options.teleop_topic.is_some() && !addrs.iter().all(|a| a.ip().is_loopback()) {
            let list: Vec<String> = addrs.iter().map(|a| a.ip()).filter(|ip: &IpAddr| !ip.is_loopback()).map(|ip| ip.to_string()).collect();
            return Err(Ros2Error::TeleopNotLoopback { endpoint: options.listen.clone(), addrs: list.join(", ") });
        }
        let mut config = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, key: &str, value: &str| c.insert_json5(key, value).map_err(zerr("configuration"));
        // a router, so rmw_zenoh nodes that look for one find it; reachable
        // only through the one endpoint
        set(&mut config, "mode", "\"router\"")?;
        set(&mut config, "listen/endpoints", &serde_json::to_string(&[&options.listen]).unwrap_or_default())?;
        set(&mut config, "connect/endpoints", "[]")?;
        set(&mut config, "scouting/multicast/enabled", "false")?;
        let session = zenoh::open(config).wait().map_err(|e| Ros2Error::Endpoint { endpoint: options.listen.clone(), what: format!("cannot open a Zenoh session there: {e}") })?;
        let zid = session.zid().to_string();
        let id = EntityId { domain: options.domain, zid: &zid, node_id: 0, entity_id: 0, namespace: &options.namespace, node: &options.node };
        let node_token = session.liveliness().declare_token(graph::liveliness_keyexpr(&id, Entity::Node, None)).wait().map_err(zerr("node token"))?;
        let mut node = Self { session, zid, options, _node_token: node_token, publishers: BTreeMap::new(), next_entity: 1, teleop: None, stats: Ros2Stats::default() };
        if let Some(topic) = node.options.teleop_topic.clone() {
            node.teleop = Some(node.subscribe_teleop(&topic)?);
        }
        Ok(node)
    }

    /// The Zenoh session id as tokens carry it.
    pub fn zid(&self) -> &str {
        &self.zid
    }

    pub fn options(&self) -> &Ros2Options {
        &self.options
    }

    /// The teleop inbox (None: teleoperation off).
    pub fn teleop(&self) -> Option<TeleopInbox> {
        self.teleop.as_ref().map(|(inbox, _, _)| inbox.clone())
    }

    fn entity(&mut self, kind: Entity, topic: &str, type_name: &str, qos: Qos) -> Result<(String, String), Ros2Error> {
        let (dds, hash) = (dds_type_name(type_name), type_hash::rihs01(type_name)?);
        let key = graph::topic_keyexpr(self.options.domain, topic, &dds, &hash);
        let id = EntityId { domain: self.options.domain, zid: &self.zid, node_id: 0, entity_id: self.next_entity, namespace: &self.options.namespace, node: &self.options.node };
        self.next_entity += 1;
        Ok((key, graph::liveliness_keyexpr(&id, kind, Some((topic, &dds, &hash, qos)))))
    }

    fn subscribe_teleop(&mut self, topic: &str) -> Result<(TeleopInbox, zenoh::pubsub::Subscriber<()>, zenoh::liveliness::LivelinessToken), Ros2Error> {
        let (key, token_key) = self.entity(Entity::Subscription, topic, Twist::TYPE_NAME, Qos::DEFAULT)?;
        let inbox = TeleopInbox::default();
        let sink = inbox.clone();
        let sub = self.session.declare_subscriber(key).callback(move |sample| sink.take_sample(&sample.payload().to_bytes())).wait().map_err(zerr("teleop subscriber"))?;
        let token = self.session.liveliness().declare_token(token_key).wait().map_err(zerr("teleop token"))?;
        Ok((inbox, sub, token))
    }

    /// Publishes `msg` on `topic` (the publisher and its token are declared
    /// on first use). A sample that cannot be sent is dropped, never waited
    /// for: a slow viewer must not hold up the control loop.
    pub fn publish<M: RosMessage>(&mut self, topic: &str, qos: Qos, msg: &M) -> Result<(), Ros2Error> {
        if !self.publishers.contains_key(topic) {
            let (key, token_key) = self.entity(Entity::Publisher, topic, M::TYPE_NAME, qos)?;
            let publisher = self.session.declare_publisher(key).congestion_control(zenoh::qos::CongestionControl::Drop).wait().map_err(zerr("publisher"))?;
            let gid = graph::gid(&token_key);
            let token = self.session.liveliness().declare_token(token_key).wait().map_err(zerr("publisher token"))?;
            self.publishers.insert(topic.to_string(), TopicPublisher { publisher, _token: token, gid, sequence: 0 });
        }
        let Some(p) = self.publishers.get_mut(topic) else { return Ok(()) };
        p.sequence += 1;
        let now_ns = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64);
        let attachment = Attachment { sequence_number: p.sequence, source_timestamp: now_ns, source_gid: p.gid }.encode();
        let payload = msg.to_cdr();
        let n = payload.len() as u64;
        p.publisher.put(payload).attachment(attachment.to_vec()).wait().map_err(zerr("put"))?;
        self.stats.messages += 1;
        self.stats.bytes += n;
        let e = self.stats.by_topic.entry(topic.to_string()).or_default();
        e.0 += 1;
        e.1 += n;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_parsed_and_only_loopback_counts_as_loopback() {
        assert!(is_loopback_only("tcp/127.0.0.1:7447").unwrap());
        assert!(is_loopback_only("tcp/[::1]:7447").unwrap());
        assert!(is_loopback_only("tcp/localhost:7447").unwrap());
        assert!(!is_loopback_only("tcp/0.0.0.0:7447").unwrap());
        assert!(!is_loopback_only("tcp/[::]:7447").unwrap());
        assert!(!is_loopback_only("tcp/192.168.1.102:7447").unwrap());
        for bad in ["127.0.0.1:7447", "udp/127.0.0.1:7447", "tcp/127.0.0.1", "tcp/no.such.host.invalid:7447"] {
            let e = endpoint_addrs(bad).unwrap_err();
            assert!(e.to_string().contains(bad), "{e}");
        }
    }

    #[test]
    fn teleop_on_an_outside_endpoint_is_refused_before_any_socket_opens() {
        let options = Ros2Options { listen: "tcp/0.0.0.0:7447".into(), teleop_topic: Some(TELEOP_TOPIC.into()), ..Default::default() };
        let e = Ros2Node::open(options).err().expect("refused");
        assert!(matches!(e, Ros2Error::TeleopNotLoopback { .. }), "{e}");
        assert!(e.to_string().contains("tcp/0.0.0.0:7447") && e.to_string().contains("0.0.0.0"), "{e}");
    }
}
