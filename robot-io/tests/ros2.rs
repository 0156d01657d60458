//! The ROS 2 face on loopback: a second Zenoh session (as an rmw_zenoh node
//! would be) finds the robot's node and publishers by their liveliness
//! tokens, receives the simulator's sweeps, camera frames and frames
//! transforms on rmw_zenoh's keys with rmw_zenoh's attachment, and decodes
//! them as the ROS 2 messages they claim to be, value for value against
//! what the simulator produced; Twist from that session reaches the teleop
//! inbox only when teleoperation is on; hostile CDR is an error, never a
//! panic.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::ros2::graph::{self, Attachment};
use sheepdog_robot_io::ros2::messages::{CompressedImage, PointCloud2, RosMessage, TfMessage, Twist, Vector3};
use sheepdog_robot_io::ros2::{peer, RobotTopics, Ros2Node, Ros2Options};
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::types::{LidarSweep, VelocityCommand};
use zenoh::Wait;

fn free_endpoint() -> String {
    peer::free_loopback_endpoint().unwrap()
}

/// A client session connected to the robot's router (retried while it starts).
fn client(endpoint: &str) -> zenoh::Session {
    peer::connect_client(endpoint, Duration::from_secs(20)).unwrap()
}

fn key(topic: &str, type_name: &str) -> String {
    peer::topic_key(0, topic, type_name).unwrap()
}

fn collect(session: &zenoh::Session, key: &str) -> (zenoh::pubsub::Subscriber<()>, peer::Inbox) {
    peer::collect(session, key).unwrap()
}

#[test]
fn a_zenoh_peer_decodes_the_simulators_topics_as_ros_2_messages() {
    let endpoint = free_endpoint();
    let node = Ros2Node::open(Ros2Options { listen: endpoint.clone(), ..Default::default() }).unwrap();
    let zid = node.zid().to_string();
    let mut topics = RobotTopics::new(node);
    let scn = Scenario { seed: 7, duration_s: 3.0, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    let rig = sim.cameras().to_vec();
    topics.set_rig(sheepdog_robot_io::types::robot_from_lidar(), &rig);

    let peer = client(&endpoint);
    let (_s1, clouds) = collect(&peer, &key("/lidar/points", PointCloud2::TYPE_NAME));
    let (_s2, images) = collect(&peer, &key("/camera/front/image/compressed", CompressedImage::TYPE_NAME));
    let (_s3, statics) = collect(&peer, &key("/tf_static", TfMessage::TYPE_NAME));
    let (_s4, tfs) = collect(&peer, &key("/tf", TfMessage::TYPE_NAME));
    // the first publish declares the publishers; give the subscriptions time to reach the router
    std::thread::sleep(Duration::from_millis(500));

    let mut sweeps: BTreeMap<(i32, u32), LidarSweep> = BTreeMap::new();
    let idle = VelocityCommand::default();
    while sim.truth().time_s < scn.duration_s {
        let obs = Robot::step(&mut sim, &idle).unwrap();
        topics.observe(&obs);
        topics.estimate(obs.time_s, &sim.truth().pose_world);
        for s in &obs.sweeps {
            let t = sheepdog_robot_io::ros2::messages::Time::from_secs(obs.time_s);
            sweeps.insert((t.sec, t.nanosec), s.clone());
        }
        // the simulator runs far faster than real time; let the transport keep up
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(500));

    // discovery: the node and a publisher of every topic, with rmw_zenoh's type names and hashes
    let replies = peer.liveliness().get("@ros2_lv/0/**").timeout(Duration::from_secs(5)).wait().unwrap();
    let mut tokens = Vec::new();
    while let Ok(r) = replies.recv() {
        if let Ok(s) = r.result() {
            tokens.push(s.key_expr().to_string());
        }
    }
    assert!(tokens.contains(&format!("@ros2_lv/0/{zid}/0/0/NN/%/%/sheepdog")), "{tokens:#?}");
    let cloud_token = tokens.iter().find(|t| t.contains("/MP/") && t.contains("%lidar%points")).unwrap_or_else(|| panic!("{tokens:#?}")).clone();
    assert!(cloud_token.ends_with("/%lidar%points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5/2:2:1,5:,:,:,,"), "{cloud_token}");
    assert_eq!(tokens.iter().filter(|t| t.contains("/MP/")).count(), 4 + 1 + 1 + 1, "{tokens:#?}");

    // every sweep received is the simulator's, point for point
    let clouds = clouds.lock().unwrap();
    assert!(clouds.len() >= sweeps.len() / 2 && clouds.len() >= 10, "{} of {} sweeps received", clouds.len(), sweeps.len());
    let mut last_seq = 0;
    for peer::Received { payload, attachment, .. } in clouds.iter() {
        let pc = PointCloud2::from_cdr(payload).unwrap();
        let sweep = &sweeps[&(pc.header.stamp.sec, pc.header.stamp.nanosec)];
        assert_eq!(pc.header.frame_id, "lidar");
        assert_eq!((pc.height, pc.width as usize, pc.point_step, pc.row_step), (1, sweep.points.len(), 18, 18 * sweep.points.len() as u32));
        assert_eq!(pc.fields.iter().map(|f| (f.name.as_str(), f.offset, f.datatype)).collect::<Vec<_>>(), [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("ring", 16, 4)]);
        for i in [0, sweep.points.len() / 3, sweep.points.len() - 1] {
            let (p, b) = (&sweep.points[i], &pc.data[18 * i..18 * i + 18]);
            let f = |k: usize| f32::from_le_bytes(b[4 * k..4 * k + 4].try_into().unwrap());
            assert_eq!((f(0), f(1), f(2), f(3)), (p.x, p.y, p.z, p.intensity as f32));
            assert_eq!(u16::from_le_bytes([b[16], b[17]]), p.ring as u16);
        }
        let a = Attachment::decode(attachment.as_deref().expect("an attachment")).expect("rmw_zenoh's attachment");
        assert!(a.sequence_number > last_seq, "sequence numbers increase");
        last_seq = a.sequence_number;
        assert_eq!(a.source_gid, graph::gid(&cloud_token));
    }

    // camera frames: JPEGs of the camera's size in its optical frame
    let images = images.lock().unwrap();
    assert!(!images.is_empty());
    let img = CompressedImage::from_cdr(&images[0].payload).unwrap();
    assert_eq!((img.header.frame_id.as_str(), img.format.as_str()), ("camera_front", "jpeg"));
    let decoded = image::load_from_memory(&img.data).unwrap();
    assert_eq!((decoded.width(), decoded.height()), (rig[0].intrinsics.width, rig[0].intrinsics.height));

    // the rig once a second, world -> robot at 20 Hz
    let statics = statics.lock().unwrap();
    let rig_tf = TfMessage::from_cdr(&statics[0].payload).unwrap();
    let children: Vec<&str> = rig_tf.transforms.iter().map(|t| t.child_frame_id.as_str()).collect();
    assert_eq!(children, ["lidar", "camera_front", "camera_left", "camera_back", "camera_right"]);
    assert!(rig_tf.transforms.iter().all(|t| t.header.frame_id == "robot"));
    assert_eq!(rig_tf.transforms[0].translation.z, sheepdog_robot_io::types::LIDAR_HEIGHT_M);
    let tfs = tfs.lock().unwrap();
    assert!(tfs.len() >= 30, "{} world -> robot transforms in 3 s", tfs.len());
    let last = TfMessage::from_cdr(&tfs.last().unwrap().payload).unwrap();
    assert_eq!((last.transforms[0].header.frame_id.as_str(), last.transforms[0].child_frame_id.as_str()), ("world", "robot"));
    let stats = topics.finish().unwrap();
    assert!(stats.by_topic["/lidar/points"].0 >= sweeps.len() as u64);
}

fn twist(forward: f64, yaw: f64) -> Vec<u8> {
    Twist { linear: Vector3 { x: forward, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: yaw } }.to_cdr()
}

#[test]
fn a_twist_from_the_peer_reaches_the_inbox_only_when_teleop_is_on() {
    let cmd_vel = key("/cmd_vel", Twist::TYPE_NAME);
    for teleop in [true, false] {
        let endpoint = free_endpoint();
        let node = Ros2Node::open(Ros2Options { listen: endpoint.clone(), teleop_topic: teleop.then(|| "/cmd_vel".to_string()), ..Default::default() }).unwrap();
        let inbox = node.teleop();
        assert_eq!(inbox.is_some(), teleop);
        let peer = client(&endpoint);
        let publisher = peer.declare_publisher(cmd_vel.clone()).wait().unwrap();
        let t0 = Instant::now();
        // a teleop tool sends at 10 Hz; garbage on the same key is counted and ignored
        while t0.elapsed() < Duration::from_secs(2) {
            publisher.put(twist(0.3, -0.2)).wait().unwrap();
            publisher.put(vec![0u8, 1, 0, 0, 1, 2]).wait().unwrap();
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(100));
        match inbox {
            Some(inbox) => {
                let t = inbox.fresh(Duration::from_millis(500)).expect("the Twist arrived");
                let c = t.to_command(1.0).unwrap();
                assert_eq!((c.forward, c.yaw_rate), (0.3, -0.2));
                let (taken, refused) = inbox.counts();
                assert!(taken >= 5 && refused >= 5, "{taken} taken, {refused} refused");
                // a teleop tool that stops sending stops driving
                std::thread::sleep(Duration::from_millis(600));
                assert_eq!(inbox.fresh(Duration::from_millis(500)), None);
                // the subscription is announced as rmw_zenoh announces one
                let replies = peer.liveliness().get("@ros2_lv/0/**").timeout(Duration::from_secs(5)).wait().unwrap();
                let mut subs = 0;
                while let Ok(r) = replies.recv() {
                    subs += r.result().is_ok_and(|s| s.key_expr().as_str().contains("/MS/%/%/sheepdog/%cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45bf16")) as usize;
                }
                assert_eq!(subs, 1);
            }
            None => assert!(node.teleop().is_none()),
        }
    }
}

#[test]
fn hostile_cdr_is_an_error_for_every_message_type_never_a_panic() {
    use sheepdog_robot_io::ros2::messages::Detection2DArray;
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let point = sheepdog_robot_io::types::LidarPoint { x: 1.5, y: -0.25, z: 0.125, intensity: 9, ring: 15, azimuth: 0.0, time: 0.0 };
    let sweep = LidarSweep { stamp: 0.0, points: vec![point; 3] };
    let frame = sheepdog_robot_io::mcap::SocialFrame {
        t_s: 2.0,
        robot_xy_yaw: [0.0; 3],
        people: vec![sheepdog_robot_io::mcap::PersonRecord { id: 9, world_xy: [0.0; 2], velocity_xy: [0.0; 2], box_xyxy: Some([1.0, 2.0, 3.0, 4.0]), camera: Some("front".into()), score: Some(0.5), confirmed: true }],
        edges: vec![],
        crowds: vec![],
    };
    type Decode = fn(&[u8]) -> bool;
    let cases: Vec<(Vec<u8>, Decode)> = vec![
        (sheepdog_robot_io::ros2::messages::point_cloud2(1.0, &sweep).to_cdr(), |b| PointCloud2::from_cdr(b).is_ok()),
        (twist(1.0, 2.0), |b| Twist::from_cdr(b).is_ok()),
        (sheepdog_robot_io::ros2::messages::tf_rig(1.0, &sheepdog_robot_io::types::robot_from_lidar(), &sheepdog_robot_io::types::default_camera_rig()).to_cdr(), |b| TfMessage::from_cdr(b).is_ok()),
        (sheepdog_robot_io::ros2::messages::detections(&frame, "front").to_cdr(), |b| Detection2DArray::from_cdr(b).is_ok()),
        (CompressedImage { header: Default::default(), format: "jpeg".into(), data: vec![0xFF, 0xD8, 0xFF] }.to_cdr(), |b| CompressedImage::from_cdr(b).is_ok()),
    ];
    let all: [Decode; 5] = [|b| PointCloud2::from_cdr(b).is_ok(), |b| Twist::from_cdr(b).is_ok(), |b| TfMessage::from_cdr(b).is_ok(), |b| Detection2DArray::from_cdr(b).is_ok(), |b| CompressedImage::from_cdr(b).is_ok()];
    for (msg, own) in &cases {
        assert!(own(msg));
        // every byte belongs to a field: every truncation is an error of its own decoder
        for cut in 0..msg.len() {
            assert!(!own(&msg[..cut]), "a message cut to {cut} of {} bytes decoded", msg.len());
            for d in all {
                d(&msg[..cut]);
            }
        }
        // random corruptions decode or fail, but never panic or allocate wildly
        for _ in 0..3000 {
            let mut b = msg.clone();
            for _ in 0..1 + next() % 4 {
                let i = (next() as usize) % b.len();
                b[i] = next() as u8;
            }
            for d in all {
                d(&b);
            }
        }
    }
    // a count claiming 4 billion detections in a 24-byte message is refused by name
    let e = Detection2DArray::from_cdr(&[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF]).unwrap_err();
    assert!(e.to_string().contains("detections") && e.to_string().contains("4294967295"), "{e}");
}
