//! The other side of the wire, for tests and tools: a Zenoh client session
//! opened as an `rmw_zenoh` node opens one (client mode, one TCP endpoint,
//! no multicast scouting), the key expression a topic of a given ROS 2 type
//! is published on, and a subscriber that keeps every sample it receives.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenoh::Wait;

use super::graph;
use super::messages::dds_type_name;
use super::type_hash;

/// One sample as it arrived: its key, its payload (CDR) and the
/// attachment `rmw_zenoh` puts beside it.
#[derive(Debug, Clone)]
pub struct Received {
    pub key: String,
    pub payload: Vec<u8>,
    pub attachment: Option<Vec<u8>>,
}

/// What a [`collect`] subscriber has received so far, in arrival order.
pub type Inbox = Arc<Mutex<Vec<Received>>>;

/// A loopback TCP endpoint on a port that was free a moment ago.
pub fn free_loopback_endpoint() -> std::io::Result<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// A client session connected to the router at `endpoint`, retried for up
/// to `patience` while the router starts.
pub fn connect_client(endpoint: &str, patience: Duration) -> Result<zenoh::Session, String> {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, key: &str, value: &str| c.insert_json5(key, value).map_err(|e| format!("zenoh config {key}: {e}"));
    set(&mut config, "mode", "\"client\"")?;
    set(&mut config, "connect/endpoints", &format!("[\"{endpoint}\"]"))?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    let started = Instant::now();
    loop {
        match zenoh::open(config.clone()).wait() {
            Ok(session) => return Ok(session),
            Err(_) if started.elapsed() < patience => std::thread::sleep(Duration::from_millis(100)),
            Err(e) => return Err(format!("no Zenoh router on {endpoint} after {:.0} s: {e}", patience.as_secs_f64())),
        }
    }
}

/// The key expression `topic` of ROS 2 type `type_name` (for example
/// `sensor_msgs/msg/PointCloud2`) is published on in `domain`.
pub fn topic_key(domain: u32, topic: &str, type_name: &str) -> Result<String, String> {
    let hash = type_hash::rihs01(type_name).map_err(|e| format!("{type_name}: {e}"))?;
    Ok(graph::topic_keyexpr(domain, topic, &dds_type_name(type_name), &hash))
}

/// A subscriber on `key` that keeps every sample in the returned inbox
/// (drop the subscriber to stop).
pub fn collect(session: &zenoh::Session, key: &str) -> zenoh::Result<(zenoh::pubsub::Subscriber<()>, Inbox)> {
    let inbox: Inbox = Arc::default();
    let sink = inbox.clone();
    let subscriber = session
        .declare_subscriber(key.to_string())
        .callback(move |s| {
            let received = Received {
                key: s.key_expr().to_string(),
                payload: s.payload().to_bytes().to_vec(),
                attachment: s.attachment().map(|a| a.to_bytes().to_vec()),
            };
            sink.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).push(received);
        })
        .wait()?;
    Ok((subscriber, inbox))
}
