//! The live view on loopback: a WebSocket client speaking Foxglove's
//! protocol sees the recorder's channels advertised with their schemas,
//! subscribes to the point cloud and decodes the sweep it was sent.

use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use sheepdog_robot_io::mcap::live::FoxgloveLive;
use sheepdog_robot_io::mcap::{Recorder, TOPIC_LOG, TOPIC_POINTS};
use sheepdog_robot_io::types::{LidarPoint, LidarSweep};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::stream::MaybeTlsStream;
use tokio_tungstenite::tungstenite::{connect, Message, WebSocket};

fn sweep() -> LidarSweep {
    let points = (0..500)
        .map(|i| LidarPoint {
            x: i as f32 * 0.01,
            y: -1.5,
            z: 0.25,
            intensity: (i % 200) as u8,
            ring: (i % 16) as u8,
            azimuth: 0.0,
            time: 0.0,
        })
        .collect();
    LidarSweep { stamp: 1.5, points }
}

fn next_text(ws: &mut WebSocket<MaybeTlsStream<TcpStream>>) -> serde_json::Value {
    loop {
        if let Message::Text(t) = ws.read().expect("read from the live view") {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

#[test]
fn a_foxglove_client_on_loopback_decodes_the_live_point_cloud() {
    let live = FoxgloveLive::start("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = live.addr();
    let mut rec = Recorder::live_only(Box::new(live));
    rec.cloud = sheepdog_robot_io::mcap::fox::CloudOptions::full();
    // the first messages create the channels
    rec.sweep(1.0, &sweep()).unwrap();
    rec.log(1.0, "hello").unwrap();

    let done = Arc::new(AtomicBool::new(false));
    let client_done = done.clone();
    let client = std::thread::spawn(move || {
        let mut req = format!("ws://{addr}").into_client_request().unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, resp) = connect(req).expect("connect to the live view");
        assert_eq!(
            resp.headers()
                .get("Sec-WebSocket-Protocol")
                .map(|v| v.to_str().unwrap()),
            Some("foxglove.sdk.v1")
        );
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        }
        let info = next_text(&mut ws);
        assert_eq!(info["op"], "serverInfo");
        let mut channels = Vec::new();
        while channels.len() < 2 {
            let adv = next_text(&mut ws);
            if adv["op"] == "advertise" {
                channels.extend(adv["channels"].as_array().unwrap().iter().cloned());
            }
        }
        let cloud = channels
            .iter()
            .find(|c| c["topic"] == TOPIC_POINTS)
            .expect("the point cloud advertised");
        assert_eq!(cloud["schemaName"], "foxglove.PointCloud");
        assert_eq!(cloud["encoding"], "protobuf");
        assert_eq!(cloud["schemaEncoding"], "protobuf");
        assert!(channels
            .iter()
            .any(|c| c["topic"] == TOPIC_LOG && c["schemaName"] == "foxglove.Log"));
        let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": cloud["id"]}]});
        ws.send(Message::Text(sub.to_string().into())).unwrap();
        loop {
            if let Message::Binary(b) = ws.read().expect("a message data frame") {
                // opcode 1 (message data), subscription id, log time, payload
                assert_eq!(b[0], 1);
                assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 9);
                let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let pc = <foxglove::messages::PointCloud as foxglove::Decode>::decode(&b[13..])
                    .expect("a foxglove.PointCloud");
                client_done.store(true, Ordering::SeqCst);
                return (log_time, pc);
            }
        }
    });
    let t0 = Instant::now();
    while !done.load(Ordering::SeqCst)
        && t0.elapsed() < Duration::from_secs(20)
        && !client.is_finished()
    {
        rec.sweep(2.0, &sweep()).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    let (log_time, pc) = client.join().expect("client thread");
    assert_eq!(log_time, 2_000_000_000);
    assert_eq!(pc.frame_id, "lidar");
    assert_eq!(pc.point_stride, 14);
    let s = sweep();
    assert_eq!(pc.data.len(), s.points.len() * 14);
    let p = &pc.data[14 * 123..14 * 124];
    assert_eq!(
        f32::from_le_bytes(p[0..4].try_into().unwrap()),
        s.points[123].x
    );
    assert_eq!(f32::from_le_bytes(p[4..8].try_into().unwrap()), -1.5);
    assert_eq!((p[12], p[13]), (123, 123 % 16));
}
