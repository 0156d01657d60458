#!/usr/bin/env python3
"""An independent ROS 2 side for `sheepdog sim --ros2`: the Zenoh Python API
(eclipse-zenoh) as the transport and rosbags' pure-Python CDR codec and
RIHS01 type hashes (REP 2011) as the message layer, so that nothing of
sheepdog's own ROS 2 code takes part in reading it back.

usage: ros2_peer.py ENDPOINT --out FILE.json [--seconds 8] [--twist VX,WZ]

Connects as a Zenoh client to ENDPOINT (retrying until the node listens),
then for --seconds:
  - lists the node's liveliness tokens (rmw_zenoh's graph: `@ros2_lv/...`)
    and checks every publisher's RIHS01 hash against rosbags' own hash of
    the type's Jazzy definition;
  - decodes every /lidar/points PointCloud2 and every
    /camera/*/detections Detection2DArray with rosbags;
  - with --twist, publishes geometry_msgs/Twist (serialised by rosbags) on
    /cmd_vel every 50 ms.
Writes one JSON object: {"tokens": [...], "hash_mismatches": [...],
"clouds": [...], "detections": [...], "twists_sent": N}.
Prints {"error": ...} and exits 3 when a package is missing.
"""
import argparse
import json
import sys
import threading
import time

try:
    import numpy as np
    import zenoh
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
except ImportError as e:
    print(json.dumps({"error": f"{e}; pip install eclipse-zenoh rosbags numpy"}))
    sys.exit(3)

# vision_msgs 4.x (Jazzy) as published upstream: rosbags' stores carry the
# core messages only.
VISION_MSGS = {
    "vision_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "vision_msgs/msg/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/msg/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/Detection2D": "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\nvision_msgs/BoundingBox2D bbox\nstring id\n",
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
}

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
DETECTIONS = "vision_msgs/msg/Detection2DArray"
TWIST = "geometry_msgs/msg/Twist"


def typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def ros_type(dds_name):
    """`sensor_msgs::msg::dds_::PointCloud2_` -> `sensor_msgs/msg/PointCloud2`."""
    pkg, kind, _dds, name = dds_name.split("::")
    return f"{pkg}/{kind}/{name.rstrip('_')}"


def dds_type(name):
    pkg, kind, short = name.split("/")
    return f"{pkg}::{kind}::dds_::{short}_"


def topic_key(ts, domain, topic, name):
    return f"{domain}/{topic.strip('/')}/{dds_type(name)}/{ts.hash_rihs01(name)}"


def open_client(endpoint, deadline_s):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    end = time.monotonic() + deadline_s
    while True:
        try:
            return zenoh.open(conf)
        except Exception as e:  # the node is not listening yet
            if time.monotonic() > end:
                raise SystemExit(json.dumps({"error": f"no Zenoh router at {endpoint}: {e}"}))
            time.sleep(0.2)


def read_tokens(session, ts):
    """rmw_zenoh's liveliness tokens: @ros2_lv/domain/zid/nid/eid/kind/enclave/ns/node[/topic/type/hash/qos]."""
    tokens, mismatches = [], []
    for reply in session.liveliness().get("@ros2_lv/**", timeout=5.0):
        if reply.ok is None:
            continue
        parts = str(reply.ok.key_expr).split("/")
        token = {"kind": parts[5], "node": parts[8]}
        if len(parts) >= 13:
            token.update({"topic": parts[9].replace("%", "/"), "type": ros_type(parts[10]), "hash": parts[11]})
            try:
                expected = ts.hash_rihs01(token["type"])
            except Exception as e:  # a type rosbags does not know
                expected = f"unknown type: {e}"
            if expected != token["hash"]:
                mismatches.append({"topic": token["topic"], "type": token["type"], "theirs": token["hash"], "rosbags": expected})
        tokens.append(token)
    return tokens, mismatches


def cloud_summary(msg):
    fields = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields]
    n = msg.width * msg.height
    dtype = np.dtype({"names": ["x", "y", "z", "intensity", "ring"],
                      "formats": ["<f4", "<f4", "<f4", "<f4", "u1"],
                      "offsets": [o for _, o, _, _ in fields][:5], "itemsize": msg.point_step})
    pts = np.frombuffer(msg.data.tobytes(), dtype=dtype, count=n)
    picks = sorted({0, n // 2, n - 1}) if n else []
    return {
        "stamp": [msg.header.stamp.sec, msg.header.stamp.nanosec],
        "frame_id": msg.header.frame_id,
        "points": n,
        "point_step": msg.point_step,
        "is_bigendian": bool(msg.is_bigendian),
        "fields": [list(f) for f in fields],
        "samples": [{"index": int(i), "xyz": [float(pts["x"][i]), float(pts["y"][i]), float(pts["z"][i])],
                     "intensity": float(pts["intensity"][i]), "ring": int(pts["ring"][i])} for i in picks],
    }


def detections_summary(key, msg):
    return {
        "camera": key.split("/")[2],
        "frame_id": msg.header.frame_id,
        "stamp": [msg.header.stamp.sec, msg.header.stamp.nanosec],
        "detections": [{
            "id": d.id,
            "center": [d.bbox.center.position.x, d.bbox.center.position.y],
            "size": [d.bbox.size_x, d.bbox.size_y],
            "class_id": d.results[0].hypothesis.class_id if d.results else None,
            "score": d.results[0].hypothesis.score if d.results else None,
        } for d in msg.detections],
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("endpoint")
    p.add_argument("--out", required=True)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--twist", help="VX,WZ: publish this Twist on /cmd_vel every 50 ms")
    p.add_argument("--domain", type=int, default=0)
    a = p.parse_args()

    ts = typestore()
    session = open_client(a.endpoint, 60.0)
    lock = threading.Lock()
    clouds, detections, errors = [], [], []

    def collector(into, summarise, type_name):
        """A subscriber callback: decode with rosbags, summarise, keep; a
        sample rosbags cannot decode is kept as an error."""
        def on_sample(sample):
            key = str(sample.key_expr)
            try:
                s = summarise(key, ts.deserialize_cdr(sample.payload.to_bytes(), type_name))
            except Exception as e:
                with lock:
                    errors.append(f"{key}: {e}")
                return
            with lock:
                into.append(s)
        return on_sample

    on_cloud = collector(clouds, lambda _key, msg: cloud_summary(msg), POINTCLOUD2)
    on_detections = collector(detections, detections_summary, DETECTIONS)

    subs = [
        session.declare_subscriber(topic_key(ts, a.domain, "/lidar/points", POINTCLOUD2), on_cloud),
        session.declare_subscriber(f"{a.domain}/camera/*/detections/{dds_type(DETECTIONS)}/{ts.hash_rihs01(DETECTIONS)}", on_detections),
    ]
    publisher, twists = None, 0
    if a.twist:
        vx, wz = (float(v) for v in a.twist.split(","))
        Twist = ts.types[TWIST]
        Vector3 = ts.types["geometry_msgs/msg/Vector3"]
        payload = ts.serialize_cdr(Twist(linear=Vector3(x=vx, y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=wz)), TWIST).tobytes()
        publisher = session.declare_publisher(topic_key(ts, a.domain, "/cmd_vel", TWIST))

    # the node declares a publisher (and its token) on first use: the graph
    # is read every second and the tokens seen are kept
    tokens, mismatches = {}, {}
    end = time.monotonic() + a.seconds
    next_graph = time.monotonic() + 1.0
    while time.monotonic() < end:
        if publisher is not None:
            publisher.put(payload)
            twists += 1
        if time.monotonic() >= next_graph:
            seen, bad = read_tokens(session, ts)
            tokens.update({json.dumps(t, sort_keys=True): t for t in seen})
            mismatches.update({json.dumps(m, sort_keys=True): m for m in bad})
            next_graph = time.monotonic() + 1.0
        time.sleep(0.05)
    tokens, mismatches = list(tokens.values()), list(mismatches.values())
    for s in subs:
        s.undeclare()
    with lock:
        report = {"peer": "eclipse-zenoh + rosbags", "tokens": tokens, "hash_mismatches": mismatches,
                  "clouds": clouds, "detections": detections, "decode_errors": errors, "twists_sent": twists}
    session.close()
    with open(a.out, "w") as f:
        json.dump(report, f)


if __name__ == "__main__":
    main()
