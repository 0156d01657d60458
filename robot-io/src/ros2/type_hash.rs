//! RIHS01 type hashes (REP 2011, `rosidl_generator_type_description`):
//! SHA-256 of the type's full description as JSON — the type's fields
//! (name, type id, capacity, string capacity, nested type name; no default
//! values), then every type it references, directly or not, sorted by name
//! — written as Python's `json.dumps(separators=(", ", ": "))` writes it.
//! rmw_zenoh puts the hash in every key expression and liveliness token, so
//! a ROS 2 Jazzy subscriber only matches a publisher whose hash is exactly
//! its own. The descriptions below are the Jazzy `.msg` definitions of the
//! types the robot speaks; the tests check the hashes they give against the
//! ones ROS 2's code generator wrote into public generated sources.

use std::collections::BTreeSet;
use std::fmt::Write;

/// `type_description_interfaces/msg/FieldType` ids used here.
pub mod field_type {
    pub const NESTED: u8 = 1;
    pub const INT32: u8 = 6;
    pub const UINT8: u8 = 3;
    pub const UINT32: u8 = 7;
    pub const DOUBLE: u8 = 11;
    pub const BOOLEAN: u8 = 15;
    pub const STRING: u8 = 17;
    /// Offsets added for fixed arrays and unbounded sequences.
    pub const ARRAY: u8 = 48;
    pub const SEQUENCE: u8 = 144;
}

/// One field: name, type id, array capacity (fixed arrays), nested type.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    pub type_id: u8,
    pub capacity: u32,
    pub nested: &'static str,
}

const fn f(name: &'static str, type_id: u8) -> Field {
    Field { name, type_id, capacity: 0, nested: "" }
}
const fn nested(name: &'static str, ty: &'static str) -> Field {
    Field { name, type_id: field_type::NESTED, capacity: 0, nested: ty }
}
const fn nested_seq(name: &'static str, ty: &'static str) -> Field {
    Field { name, type_id: field_type::NESTED + field_type::SEQUENCE, capacity: 0, nested: ty }
}

use field_type::*;

/// The individual type descriptions (fields in `.msg` order).
pub const TYPES: &[(&str, &[Field])] = &[
    ("builtin_interfaces/msg/Time", &[f("sec", INT32), f("nanosec", UINT32)]),
    ("std_msgs/msg/Header", &[nested("stamp", "builtin_interfaces/msg/Time"), f("frame_id", STRING)]),
    ("std_msgs/msg/String", &[f("data", STRING)]),
    ("sensor_msgs/msg/PointField", &[f("name", STRING), f("offset", UINT32), f("datatype", UINT8), f("count", UINT32)]),
    (
        "sensor_msgs/msg/PointCloud2",
        &[
            nested("header", "std_msgs/msg/Header"),
            f("height", UINT32),
            f("width", UINT32),
            nested_seq("fields", "sensor_msgs/msg/PointField"),
            f("is_bigendian", BOOLEAN),
            f("point_step", UINT32),
            f("row_step", UINT32),
            f("data", UINT8 + SEQUENCE),
            f("is_dense", BOOLEAN),
        ],
    ),
    ("sensor_msgs/msg/CompressedImage", &[nested("header", "std_msgs/msg/Header"), f("format", STRING), f("data", UINT8 + SEQUENCE)]),
    ("geometry_msgs/msg/Vector3", &[f("x", DOUBLE), f("y", DOUBLE), f("z", DOUBLE)]),
    ("geometry_msgs/msg/Point", &[f("x", DOUBLE), f("y", DOUBLE), f("z", DOUBLE)]),
    ("geometry_msgs/msg/Quaternion", &[f("x", DOUBLE), f("y", DOUBLE), f("z", DOUBLE), f("w", DOUBLE)]),
    ("geometry_msgs/msg/Pose", &[nested("position", "geometry_msgs/msg/Point"), nested("orientation", "geometry_msgs/msg/Quaternion")]),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        &[nested("pose", "geometry_msgs/msg/Pose"), Field { name: "covariance", type_id: DOUBLE + ARRAY, capacity: 36, nested: "" }],
    ),
    ("geometry_msgs/msg/Transform", &[nested("translation", "geometry_msgs/msg/Vector3"), nested("rotation", "geometry_msgs/msg/Quaternion")]),
    (
        "geometry_msgs/msg/TransformStamped",
        &[nested("header", "std_msgs/msg/Header"), f("child_frame_id", STRING), nested("transform", "geometry_msgs/msg/Transform")],
    ),
    ("tf2_msgs/msg/TFMessage", &[nested_seq("transforms", "geometry_msgs/msg/TransformStamped")]),
    ("geometry_msgs/msg/Twist", &[nested("linear", "geometry_msgs/msg/Vector3"), nested("angular", "geometry_msgs/msg/Vector3")]),
    ("vision_msgs/msg/ObjectHypothesis", &[f("class_id", STRING), f("score", DOUBLE)]),
    (
        "vision_msgs/msg/ObjectHypothesisWithPose",
        &[nested("hypothesis", "vision_msgs/msg/ObjectHypothesis"), nested("pose", "geometry_msgs/msg/PoseWithCovariance")],
    ),
    ("vision_msgs/msg/Point2D", &[f("x", DOUBLE), f("y", DOUBLE)]),
    ("vision_msgs/msg/Pose2D", &[nested("position", "vision_msgs/msg/Point2D"), f("theta", DOUBLE)]),
    ("vision_msgs/msg/BoundingBox2D", &[nested("center", "vision_msgs/msg/Pose2D"), f("size_x", DOUBLE), f("size_y", DOUBLE)]),
    (
        "vision_msgs/msg/Detection2D",
        &[
            nested("header", "std_msgs/msg/Header"),
            nested_seq("results", "vision_msgs/msg/ObjectHypothesisWithPose"),
            nested("bbox", "vision_msgs/msg/BoundingBox2D"),
            f("id", STRING),
        ],
    ),
    ("vision_msgs/msg/Detection2DArray", &[nested("header", "std_msgs/msg/Header"), nested_seq("detections", "vision_msgs/msg/Detection2D")]),
];

/// Why a hash could not be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("type {0} has no description here")]
pub struct UnknownType(pub String);

fn fields_of<'a>(types: &'a [(&'a str, &'a [Field])], name: &str) -> Result<&'a [Field], UnknownType> {
    types.iter().find(|(n, _)| *n == name).map(|(_, f)| *f).ok_or_else(|| UnknownType(name.to_string()))
}

fn individual_json(out: &mut String, name: &str, fields: &[Field]) {
    let _ = write!(out, "{{\"type_name\": \"{name}\", \"fields\": [");
    for (i, fl) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
            fl.name, fl.type_id, fl.capacity, fl.nested
        );
    }
    out.push_str("]}");
}

/// The hashed JSON of `type_name` over the descriptions `types`.
pub fn hashable_json(types: &[(&str, &[Field])], type_name: &str) -> Result<String, UnknownType> {
    let top = fields_of(types, type_name)?;
    // every type reachable from the top one, sorted by name
    let mut refs = BTreeSet::new();
    let mut queue: Vec<&str> = top.iter().filter(|f| !f.nested.is_empty()).map(|f| f.nested).collect();
    while let Some(t) = queue.pop() {
        if refs.insert(t) {
            queue.extend(fields_of(types, t)?.iter().filter(|f| !f.nested.is_empty()).map(|f| f.nested));
        }
    }
    let mut out = String::from("{\"type_description\": ");
    individual_json(&mut out, type_name, top);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in refs.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        individual_json(&mut out, r, fields_of(types, r)?);
    }
    out.push_str("]}");
    Ok(out)
}

/// `RIHS01_<sha256 hex>` of a type described in `types`.
pub fn rihs01_of(types: &[(&str, &[Field])], type_name: &str) -> Result<String, UnknownType> {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(hashable_json(types, type_name)?.as_bytes());
    let mut s = String::with_capacity(7 + 64);
    s.push_str("RIHS01_");
    for b in digest {
        let _ = write!(s, "{b:02x}");
    }
    Ok(s)
}

/// `RIHS01_<sha256 hex>` of one of the robot's types ([`TYPES`]).
pub fn rihs01(type_name: &str) -> Result<String, UnknownType> {
    rihs01_of(TYPES, type_name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hashes as ROS 2's generator wrote them into generated C sources
    /// (`*__description.c`, `*_EXPECTED_HASH`) and rmw_zenoh key expressions
    /// captured in public repositories.
    const GOLDEN: &[(&str, &str)] = &[
        ("builtin_interfaces/msg/Time", "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"),
        ("std_msgs/msg/Header", "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"),
        ("std_msgs/msg/String", "df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"),
        ("sensor_msgs/msg/PointCloud2", "9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"),
        ("sensor_msgs/msg/CompressedImage", "15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"),
        ("geometry_msgs/msg/Vector3", "cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d"),
        ("geometry_msgs/msg/Point", "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"),
        ("geometry_msgs/msg/Quaternion", "8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684"),
        ("geometry_msgs/msg/Pose", "d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa"),
        ("geometry_msgs/msg/PoseWithCovariance", "9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb"),
        ("tf2_msgs/msg/TFMessage", "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
        ("geometry_msgs/msg/Twist", "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
        ("vision_msgs/msg/ObjectHypothesis", "51da43cec11c01957a64d1e05a24acd18aae7745ec30b74348ad5f6d634f7f90"),
        ("vision_msgs/msg/ObjectHypothesisWithPose", "41c12344c0396c48b81df12467c192d99b2a0eb1463c5c37194e4223251c80bc"),
        ("vision_msgs/msg/Point2D", "eab0e83f44ab4de92ceaf76dd7d0e7638f2bdd1d16ffbe16c7a136c48e407247"),
        ("vision_msgs/msg/Pose2D", "b0b5d1d7b4c20dd4fcde3ed1d4b289a919290572007d67a97043814db25d3648"),
        ("vision_msgs/msg/BoundingBox2D", "008eacbb0cf8f26e83795547bed013eec3675485ef386ec056d80eaaf1c1ce2f"),
        ("vision_msgs/msg/Detection2DArray", "214274120007f4a683866481336b70310268cfa107aebe9d594a6acf75bda968"),
    ];

    #[test]
    fn the_hashes_match_the_ones_ros_2_generated() {
        for (name, hex) in GOLDEN {
            assert_eq!(rihs01(name).unwrap(), format!("RIHS01_{hex}"), "{name}");
        }
    }

    #[test]
    fn a_third_party_message_built_from_the_same_parts_hashes_as_generated() {
        // depthai_ros_msgs/msg/TrackDetection2D: a sequence of hypotheses with
        // poses, a box, a bool, a string and two int32 (hash from its generated C).
        let mut types: Vec<(&str, &[Field])> = TYPES.to_vec();
        const TRACK: &[Field] = &[
            nested_seq("results", "vision_msgs/msg/ObjectHypothesisWithPose"),
            nested("bbox", "vision_msgs/msg/BoundingBox2D"),
            f("is_tracking", BOOLEAN),
            f("tracking_id", STRING),
            f("tracking_age", INT32),
            f("tracking_status", INT32),
        ];
        types.push(("depthai_ros_msgs/msg/TrackDetection2D", TRACK));
        assert_eq!(
            rihs01_of(&types, "depthai_ros_msgs/msg/TrackDetection2D").unwrap(),
            "RIHS01_36c5873599e81457a51e8c25e73157cec7207ad51fd1399e05fb876567665dec"
        );
    }

    #[test]
    fn unknown_types_are_named() {
        assert_eq!(rihs01("no_msgs/msg/Nothing").unwrap_err(), UnknownType("no_msgs/msg/Nothing".into()));
    }
}
