//! ROS 2 `sensor_msgs/msg/PointCloud2` in MCAP: real rosbag2 recordings (topics and counts
//! checked against the metadata.yaml rosbag2 wrote beside them, schema text against theirs),
//! hand-laid CDR bytes (little- and big-endian), padded and organised layouts, write→read
//! round trips, typed errors, and truncated or mutated files that must not panic.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use cloud::io::ros2::{
    CdrEndianness, POINT_CLOUD2_SCHEMA_NAME, PointCloud2, PointField, PointFieldDatatype,
    Ros2Header, Ros2Time, encode_point_cloud2_mcap, list_mcap_topics, list_point_cloud2_topics,
    parse_mcap_topics, parse_point_cloud2_mcap, point_cloud2_message_definition,
    read_point_cloud2_mcap, read_point_cloud2_message_mcap, write_point_cloud2_mcap,
    write_point_cloud2_messages_mcap,
};
use cloud::nalgebra::{Point3, Vector3};
use cloud::{CloudError, PointCloud};
use proptest::prelude::*;

mod common;

const FLOAT32: u8 = PointFieldDatatype::Float32 as u8;
const FLOAT64: u8 = PointFieldDatatype::Float64 as u8;

fn field(name: &str, offset: u32, datatype: u8) -> PointField {
    PointField {
        name: name.into(),
        offset,
        datatype,
        count: 1,
    }
}

fn header(sec: i32, nanosec: u32, frame: &str) -> Ros2Header {
    Ros2Header {
        stamp: Ros2Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

fn rosbag_dir() -> Option<std::path::PathBuf> {
    Some(common::shared_data_dir()?.join("formats/mcap/rosbag2"))
}

// ---------------------------------------------------------------- real rosbag2 recordings

#[test]
fn real_bags_list_the_topics_and_counts_rosbag2_recorded() {
    let Some(dir) = rosbag_dir() else { return };
    // (file, [(topic, type, messages)]) from talker_metadata.yaml / cdr_test_metadata.yaml.
    type Topics = &'static [(&'static str, &'static str, usize)];
    let expected: &[(&str, Topics)] = &[
        (
            "talker.mcap",
            &[
                ("/topic", "std_msgs/msg/String", 10),
                ("/rosout", "rcl_interfaces/msg/Log", 10),
                ("/parameter_events", "rcl_interfaces/msg/ParameterEvent", 0),
            ],
        ),
        (
            "cdr_test_0.mcap",
            &[
                ("/array_topic", "test_msgs/msg/Arrays", 4),
                ("/test_topic", "test_msgs/msg/BasicTypes", 3),
            ],
        ),
    ];
    for (file, topics) in expected {
        let mut got = list_mcap_topics(&dir.join(file)).unwrap();
        got.sort_by(|a, b| a.topic.cmp(&b.topic));
        let mut want = topics.to_vec();
        want.sort();
        assert_eq!(got.len(), want.len(), "{file}: {got:?}");
        for (g, (topic, ty, n)) in got.iter().zip(want) {
            assert_eq!((g.topic.as_str(), g.schema_name.as_str()), (topic, ty));
            assert_eq!(g.message_count, n, "{file} {topic}");
            assert_eq!(g.message_encoding, "cdr");
            assert_eq!(g.schema_encoding, "ros2msg");
        }
    }
}

#[test]
fn every_real_bag_scans_and_none_has_a_point_cloud() {
    let Some(dir) = rosbag_dir() else { return };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 6, "SOURCES.md lists 6 rosbag2 MCAP files");
    for path in &files {
        let topics = list_mcap_topics(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!topics.is_empty(), "{}", path.display());
        assert!(list_point_cloud2_topics(path).unwrap().is_empty());
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(parse_mcap_topics(&bytes, path).unwrap(), topics);
    }
    // The deliberately broken recording: channels whose encoding is not CDR.
    let wrong = list_mcap_topics(&dir.join("wrong_rmw_test_0.mcap")).unwrap();
    assert!(wrong.iter().all(|t| t.message_encoding == "wrong_format"));
    // Old-style schema name without /msg/.
    let seek = list_mcap_topics(&dir.join("test_bag_for_seek_0.mcap")).unwrap();
    assert_eq!(seek[0].schema_name, "test_msgs/BasicTypes");
    assert_eq!(seek[0].message_count, 5);
}

#[test]
fn asking_a_real_bag_for_a_missing_topic_lists_the_topics_it_has() {
    let Some(dir) = rosbag_dir() else { return };
    let path = dir.join("talker.mcap");
    for topic in ["/camera/points", "/topic"] {
        match read_point_cloud2_mcap(&path, topic, 0) {
            Err(CloudError::TopicNotFound {
                path: p,
                topic: t,
                available,
                ..
            }) => {
                assert_eq!((p.as_path(), t.as_str()), (path.as_path(), topic));
                assert_eq!(available.len(), 3);
                assert!(
                    available.contains(&"/topic (std_msgs/msg/String, cdr, 10 messages)".into()),
                    "{available:?}"
                );
            }
            other => panic!("{other:?}"),
        }
    }
    let msg = read_point_cloud2_mcap(&path, "/x", 0)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("talker.mcap") && msg.contains("/rosout"),
        "{msg}"
    );
}

/// Splits a `ros2msg` text into (name, body) sections as rosbag2 writes them.
fn sections(text: &str) -> Vec<(String, String)> {
    let delimiter = format!("\n{}\nMSG: ", "=".repeat(80));
    let mut parts = text.split(delimiter.as_str());
    let mut out = vec![(String::new(), parts.next().unwrap().to_owned())];
    for part in parts {
        let (name, body) = part.split_once('\n').unwrap();
        out.push((name.to_owned(), body.to_owned()));
    }
    out
}

#[test]
fn schema_text_is_laid_out_like_the_real_bags() {
    let ours = point_cloud2_message_definition();
    let ours = sections(&ours);
    let names: Vec<&str> = ours.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "",
            "sensor_msgs/PointField",
            "std_msgs/Header",
            "builtin_interfaces/Time"
        ]
    );
    // Every non-primitive type used is defined in a later section, so a parser such as
    // Foxglove's can lay out the message from the text alone.
    let primitives = ["bool", "uint8", "uint32", "int32", "string"];
    for (name, body) in &ours {
        assert!(body.ends_with('\n'), "{name}");
        for line in body.lines() {
            let line = line.split('#').next().unwrap().trim();
            let Some((ty, rest)) = line.split_once(char::is_whitespace) else {
                continue;
            };
            if rest.contains('=') {
                continue; // a constant
            }
            let ty = ty.trim_end_matches("[]");
            if primitives.contains(&ty) {
                continue;
            }
            let full = if ty.contains('/') {
                ty.to_owned()
            } else {
                format!("sensor_msgs/{ty}")
            };
            assert!(names.contains(&full.as_str()), "{name}: {full} undefined");
        }
    }
    let fields: Vec<&str> = ours[0]
        .1
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| l.split('#').next().unwrap().trim())
        .collect();
    assert_eq!(
        fields,
        [
            "std_msgs/Header header",
            "uint32 height",
            "uint32 width",
            "PointField[] fields",
            "bool    is_bigendian",
            "uint32  point_step",
            "uint32  row_step",
            "uint8[] data",
            "bool is_dense"
        ]
    );

    // The builtin_interfaces/Time section is byte for byte the one rosbag2 wrote into
    // rcl_interfaces/msg/ParameterEvent in a real recording, delimiters included.
    let Some(dir) = rosbag_dir() else { return };
    let bytes = std::fs::read(dir.join("topics_and_services.mcap")).unwrap();
    let schema = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .find(|m| m.channel.topic == "/parameter_events")
        .and_then(|m| m.channel.schema.clone())
        .unwrap();
    assert_eq!(schema.encoding, "ros2msg");
    let theirs = sections(std::str::from_utf8(&schema.data).unwrap());
    let their_time = theirs
        .iter()
        .find(|(n, _)| n == "builtin_interfaces/Time")
        .unwrap();
    assert_eq!(&ours[3], their_time);
}

// ------------------------------------------------------------------- hand-laid CDR bytes

/// PointCloud2 of two points `(1, 2, 3)`, `(-0.5, 0.25, 4)` with stamp 5 s 7 ns in frame
/// `cam`, laid out by hand: every offset below is relative to the end of the 4-byte
/// encapsulation header, and padding is written out where CDR needs it.
fn hand_laid_cdr(big: bool) -> Vec<u8> {
    let u32b = |v: u32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let f32b = |v: f32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let mut m = vec![0, u8::from(!big), 0, 0];
    m.extend(u32b(5)); // 0 stamp.sec
    m.extend(u32b(7)); // 4 stamp.nanosec
    m.extend(u32b(4)); // 8 frame_id length incl. NUL
    m.extend(b"cam\0"); // 12
    m.extend(u32b(1)); // 16 height
    m.extend(u32b(2)); // 20 width
    m.extend(u32b(3)); // 24 fields length
    for (name, offset) in [(b'x', 0), (b'y', 4), (b'z', 8)] {
        m.extend(u32b(2)); // name length
        m.extend([name, 0, 0, 0]); // name, NUL, 2 bytes padding to the u32
        m.extend(u32b(offset));
        m.extend([7, 0, 0, 0]); // datatype FLOAT32, 3 bytes padding
        m.extend(u32b(1)); // count
    }
    m.push(u8::from(big)); // 88 is_bigendian
    m.extend([0, 0, 0]); // padding
    m.extend(u32b(12)); // 92 point_step
    m.extend(u32b(24)); // 96 row_step
    m.extend(u32b(24)); // 100 data length
    for v in [1.0, 2.0, 3.0, -0.5, 0.25, 4.0] {
        m.extend(f32b(v));
    }
    m.push(1); // 128 is_dense
    m
}

#[test]
fn hand_laid_little_and_big_endian_messages_decode() {
    for big in [false, true] {
        let bytes = hand_laid_cdr(big);
        assert_eq!(bytes.len(), 4 + 129);
        let msg = PointCloud2::from_cdr(&bytes).unwrap();
        assert_eq!(msg.header, header(5, 7, "cam"));
        assert_eq!(
            (msg.height, msg.width, msg.point_step, msg.row_step),
            (1, 2, 12, 24)
        );
        assert_eq!(msg.is_bigendian, big);
        assert!(msg.is_dense);
        assert_eq!(
            msg.fields,
            [field("x", 0, 7), field("y", 4, 7), field("z", 8, 7)]
        );
        let cloud = msg.to_point_cloud().unwrap();
        assert_eq!(
            cloud.points(),
            [Point3::new(1.0, 2.0, 3.0), Point3::new(-0.5, 0.25, 4.0)]
        );
        // Our encoder lays the same bytes out.
        let endianness = if big {
            CdrEndianness::Big
        } else {
            CdrEndianness::Little
        };
        assert_eq!(msg.to_cdr(endianness).unwrap(), bytes);
    }
    // Writers may pad the message to a multiple of 4; trailing bytes are ignored.
    let mut padded = hand_laid_cdr(false);
    padded.extend([0, 0, 0]);
    assert_eq!(
        PointCloud2::from_cdr(&padded).unwrap(),
        PointCloud2::from_cdr(&hand_laid_cdr(false)).unwrap()
    );
}

#[test]
fn every_truncation_of_a_message_is_an_error_with_a_byte_offset() {
    let bytes = hand_laid_cdr(true);
    for len in 0..bytes.len() {
        match PointCloud2::from_cdr(&bytes[..len]) {
            Err(CloudError::Ros2Message {
                byte: Some(b),
                message,
                ..
            }) => assert!(b <= len, "{len}: byte {b}: {message}"),
            other => panic!("prefix {len} gave {other:?}"),
        }
    }
}

// --------------------------------------------------------------- layouts read from the blob

/// Builds a blob by writing little-endian values at byte offsets.
struct Blob(Vec<u8>);

impl Blob {
    fn f32(&mut self, at: usize, v: f32) {
        self.0[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, at: usize, v: f64) {
        self.0[at..at + 8].copy_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, at: usize, v: u32) {
        self.0[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }
}

/// PCL's PointXYZRGB-like layout in an organised 2×3 cloud: x y z at 0 4 8, intensity at
/// 12, rgb at 16, point_step 32 (PCL pads points to 32 bytes), row_step 3·32 + 8 bytes of
/// row padding. Pixels (0, 1) and (1, 2) have no return (NaN).
fn organised_message() -> (PointCloud2, Vec<Point3<f32>>) {
    let (point_step, row_step) = (32usize, 3 * 32 + 8);
    let mut blob = Blob(vec![0xAB; 2 * row_step]);
    let mut kept = Vec::new();
    for row in 0..2 {
        for col in 0..3 {
            let at = row * row_step + col * point_step;
            let p = Point3::new(col as f32 * 0.1, row as f32 * 0.2, 1.0 + 0.01 * col as f32);
            let missing = (row, col) == (0, 1) || (row, col) == (1, 2);
            let q = if missing {
                Point3::new(f32::NAN, f32::NAN, f32::NAN)
            } else {
                kept.push(p);
                p
            };
            blob.f32(at, q.x);
            blob.f32(at + 4, q.y);
            blob.f32(at + 8, q.z);
            blob.f32(at + 12, 99.0);
            blob.u32(at + 16, 0x00FF_8000 + col as u32);
        }
    }
    let msg = PointCloud2 {
        header: header(1_700_000_000, 5, "camera_depth_optical_frame"),
        height: 2,
        width: 3,
        fields: vec![
            field("x", 0, FLOAT32),
            field("y", 4, FLOAT32),
            field("z", 8, FLOAT32),
            field("intensity", 12, FLOAT32),
            field("rgb", 16, FLOAT32),
        ],
        is_bigendian: false,
        point_step: point_step as u32,
        row_step: row_step as u32,
        data: blob.0,
        is_dense: false,
    };
    (msg, kept)
}

#[test]
fn organised_padded_cloud_drops_nan_pixels_and_keeps_rgb() {
    let (msg, kept) = organised_message();
    let cloud = msg.to_point_cloud().unwrap();
    assert_eq!(cloud.points(), kept.as_slice());
    assert!(cloud.normals().is_none());
    let colors = cloud.colors().unwrap();
    assert_eq!(colors.len(), 4);
    // (0,0) has blue 0, (0,2) blue 2, (1,0) blue 0, (1,1) blue 1.
    for (c, blue) in colors.iter().zip([0.0, 2.0, 0.0, 1.0]) {
        assert_eq!(*c, [1.0, 128.0 / 255.0, blue / 255.0]);
    }
}

#[test]
fn float64_coordinates_and_normals_are_read() {
    let mut blob = Blob(vec![0; 2 * 40]);
    for (i, (p, n)) in [
        ([0.1, -2.5, 3.0], [0.0, 0.0, 1.0]),
        ([1e-3, 2.0, -7.25], [1.0, 0.0, 0.0]),
    ]
    .iter()
    .enumerate()
    {
        for k in 0..3 {
            blob.f64(i * 40 + 8 * k, p[k]);
            blob.f32(i * 40 + 24 + 4 * k, n[k] as f32);
        }
    }
    let msg = PointCloud2 {
        header: Ros2Header::default(),
        height: 1,
        width: 2,
        fields: vec![
            field("x", 0, FLOAT64),
            field("y", 8, FLOAT64),
            field("z", 16, FLOAT64),
            field("normal_x", 24, FLOAT32),
            field("normal_y", 28, FLOAT32),
            field("normal_z", 32, FLOAT32),
        ],
        is_bigendian: false,
        point_step: 40,
        row_step: 80,
        data: blob.0,
        is_dense: true,
    };
    let cloud = msg.to_point_cloud().unwrap();
    assert_eq!(
        cloud.points(),
        [
            Point3::new(0.1f64 as f32, -2.5, 3.0),
            Point3::new(1e-3f64 as f32, 2.0, -7.25)
        ]
    );
    assert_eq!(cloud.normals().unwrap(), [Vector3::z(), Vector3::x()]);
}

#[test]
fn layout_errors_name_the_field_and_numbers() {
    let (base, _) = organised_message();
    let check = |msg: PointCloud2, needle: &str| match msg.to_point_cloud() {
        Err(e @ CloudError::Ros2Message { .. }) => {
            assert!(e.to_string().contains(needle), "{e} lacks {needle:?}")
        }
        other => panic!("expected a message error with {needle:?}, got {other:?}"),
    };
    let mut m = base.clone();
    m.fields.retain(|f| f.name != "x");
    check(
        m,
        "PointCloud2 field `x` missing (fields: y, z, intensity, rgb)",
    );
    let mut m = base.clone();
    m.data.truncate(100);
    check(m, "data length 100 < row_step·height 208");
    let mut m = base.clone();
    m.row_step = 90;
    check(m, "row_step 90 < width·point_step 96");
    let mut m = base.clone();
    m.fields[2].offset = 30;
    check(
        m,
        "field `z` at offset 30 (4 bytes) runs past point_step 32",
    );
    let mut m = base.clone();
    m.fields[1].datatype = PointFieldDatatype::Uint16 as u8;
    check(
        m,
        "field `y` has datatype UINT16 (4); expected FLOAT32 (7) or FLOAT64 (8)",
    );
    let mut m = base;
    m.fields[1].datatype = 0;
    check(m, "datatype unknown (0)");
}

// ------------------------------------------------------------------------ write → read

fn coloured_cloud(n: usize) -> PointCloud {
    let points = (0..n)
        .map(|i| {
            let t = i as f32 * 0.37;
            Point3::new(
                t.sin() * 0.31,
                t.cos() * 0.17 - 0.001,
                0.4 + 1e-7 * i as f32,
            )
        })
        .collect();
    let colors = (0..n)
        .map(|i| {
            [
                (i % 256) as f32 / 255.0,
                1.0,
                ((7 * i) % 256) as f32 / 255.0,
            ]
        })
        .collect();
    let normals = (0..n)
        .map(|i| Vector3::new(1.0, i as f32, -2.0).normalize())
        .collect();
    PointCloud::new(points)
        .with_colors(colors)
        .unwrap()
        .with_normals(normals)
        .unwrap()
}

#[test]
fn write_then_read_is_exact_for_every_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clouds.mcap");
    let a = coloured_cloud(300);
    let b = PointCloud::new(vec![Point3::new(-1.0, f32::MIN_POSITIVE, 1e30)]);
    let frames = [
        (header(1_700_000_000, 999_999_999, "camera_link"), &a),
        (header(1_700_000_001, 0, ""), &b),
        (header(0, 0, "world"), &PointCloud::default()),
    ];
    write_point_cloud2_mcap(&path, "/camera/points", &frames).unwrap();
    for (i, (h, cloud)) in frames.iter().enumerate() {
        let (back, back_header) = read_point_cloud2_mcap(&path, "/camera/points", i).unwrap();
        assert_eq!(&back_header, h);
        assert_eq!(&&back, cloud, "message {i}");
    }
    let topics = list_point_cloud2_topics(&path).unwrap();
    assert_eq!(topics.len(), 1);
    assert_eq!(topics[0].message_count, 3);
    match read_point_cloud2_mcap(&path, "/camera/points", 3) {
        Err(CloudError::MessageIndex {
            index: 3,
            count: 3,
            topic,
            ..
        }) => {
            assert_eq!(topic, "/camera/points")
        }
        other => panic!("{other:?}"),
    }
    // The raw message keeps the layout we documented.
    let raw = read_point_cloud2_message_mcap(&path, "/camera/points", 0).unwrap();
    let names: Vec<&str> = raw.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(
        names,
        ["x", "y", "z", "rgb", "normal_x", "normal_y", "normal_z"]
    );
    assert_eq!(
        (raw.point_step, raw.row_step, raw.height),
        (28, 28 * 300, 1)
    );
    assert!(raw.is_dense && !raw.is_bigendian);
    // Atomic replacement: rewriting leaves exactly one file.
    write_point_cloud2_mcap(&path, "/camera/points", &frames[1..2]).unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    assert_eq!(list_point_cloud2_topics(&path).unwrap()[0].message_count, 1);
}

#[test]
fn written_file_has_what_foxglove_and_rosbag2_read() {
    let a = coloured_cloud(10);
    let msg = PointCloud2::from_point_cloud(header(3, 4, "cam"), &a).unwrap();
    let bytes = encode_point_cloud2_mcap(&[("/a", &msg), ("/b", &msg), ("/a", &msg)]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two_topics.mcap");
    write_point_cloud2_messages_mcap(&path, &[("/a", &msg), ("/b", &msg), ("/a", &msg)]).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), bytes);
    let mut profile = None;
    for record in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Header(h) = record.unwrap() {
            profile = Some(h.profile);
        }
    }
    assert_eq!(profile.as_deref(), Some("ros2"));
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(!summary.chunk_indexes.is_empty());
    assert!(
        summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd")
    );
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(messages.len(), 3);
    let topics: Vec<&str> = messages.iter().map(|m| m.channel.topic.as_str()).collect();
    assert_eq!(topics, ["/a", "/b", "/a"]);
    let sequences: Vec<u32> = messages.iter().map(|m| m.sequence).collect();
    assert_eq!(sequences, [0, 0, 1]);
    for m in &messages {
        assert_eq!(m.log_time, 3_000_000_004);
        assert_eq!(m.publish_time, 3_000_000_004);
        assert_eq!(m.channel.message_encoding, "cdr");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.name, POINT_CLOUD2_SCHEMA_NAME);
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(
            schema.data.as_ref(),
            point_cloud2_message_definition().as_bytes()
        );
        assert_eq!(&m.data[..4], [0, 1, 0, 0], "little-endian CDR");
        assert_eq!(PointCloud2::from_cdr(&m.data).unwrap(), msg);
    }
    // A stamp before 1970 has no MCAP log time.
    let early = PointCloud2::from_point_cloud(header(-1, 0, "cam"), &a).unwrap();
    assert!(matches!(
        encode_point_cloud2_mcap(&[("/a", &early)]),
        Err(CloudError::InvalidParameter { name: "stamp", .. })
    ));
}

/// An MCAP written by the mcap crate directly: lz4 chunks or none, any message encoding.
fn foreign_mcap(
    compression: Option<mcap::Compression>,
    encoding: &str,
    messages: &[Vec<u8>],
) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(compression)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w
        .add_schema(
            POINT_CLOUD2_SCHEMA_NAME,
            "ros2msg",
            point_cloud2_message_definition().as_bytes(),
        )
        .unwrap();
    let other = w
        .add_channel(0, "/other", "json", &BTreeMap::new())
        .unwrap();
    let channel = w
        .add_channel(schema, "/points", encoding, &BTreeMap::new())
        .unwrap();
    for (i, data) in messages.iter().enumerate() {
        for (ch, data) in [(other, &b"{}"[..]), (channel, data.as_slice())] {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: i as u64,
                publish_time: i as u64,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn lz4_and_unchunked_files_read_and_foreign_encodings_are_refused() {
    let p = Path::new("foreign.mcap");
    let messages = [hand_laid_cdr(false), hand_laid_cdr(true)];
    for compression in [Some(mcap::Compression::Lz4), None] {
        let bytes = foreign_mcap(compression, "cdr", &messages);
        for index in 0..2 {
            let (cloud, h) = parse_point_cloud2_mcap(&bytes, p, "/points", index).unwrap();
            assert_eq!(h, header(5, 7, "cam"));
            assert_eq!(cloud.points()[1], Point3::new(-0.5, 0.25, 4.0));
        }
    }
    let bytes = foreign_mcap(None, "ros1", &messages);
    match parse_point_cloud2_mcap(&bytes, p, "/points", 0) {
        Err(CloudError::Unsupported { path, message }) => {
            assert_eq!(path, p);
            assert!(message.contains("`ros1`"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    // A corrupt message names the file, topic, index and byte.
    let mut broken = hand_laid_cdr(false);
    broken.truncate(60);
    let bytes = foreign_mcap(None, "cdr", &[hand_laid_cdr(false), broken]);
    let e = parse_point_cloud2_mcap(&bytes, p, "/points", 1).unwrap_err();
    assert!(
        matches!(&e, CloudError::Ros2Message { path: Some(f), topic: Some(t), index: Some(1), byte: Some(_), .. } if f == p && t == "/points"),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .starts_with("foreign.mcap: topic `/points` message 1: byte "),
        "{e}"
    );
}

// ----------------------------------------------------------- truncated and corrupt files

fn sample_files() -> Vec<Vec<u8>> {
    let cloud = coloured_cloud(40);
    let msg = PointCloud2::from_point_cloud(header(1, 2, "cam"), &cloud).unwrap();
    let (organised, _) = organised_message();
    vec![
        encode_point_cloud2_mcap(&[("/p", &msg), ("/p", &organised)]).unwrap(),
        foreign_mcap(
            None,
            "cdr",
            &[msg.to_cdr(CdrEndianness::Big).unwrap(), hand_laid_cdr(true)],
        ),
        foreign_mcap(
            Some(mcap::Compression::Lz4),
            "cdr",
            &[organised.to_cdr(CdrEndianness::Little).unwrap()],
        ),
    ]
}

#[test]
fn every_truncated_file_is_an_error_naming_it() {
    let p = Path::new("cut.mcap");
    for bytes in sample_files() {
        for len in (0..bytes.len()).step_by(7) {
            let cut = &bytes[..len];
            match parse_mcap_topics(cut, p) {
                Err(CloudError::Parse { path, .. }) => assert_eq!(path, p),
                other => panic!("prefix {len}: {other:?}"),
            }
            // Reading may succeed when the message lies before the cut.
            if let Err(e) = parse_point_cloud2_mcap(cut, p, "/p", 1) {
                assert!(e.to_string().contains("cut.mcap"), "{e}");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn mutated_files_never_panic(
        file in 0usize..3,
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
    ) {
        let mut bytes = sample_files().swap_remove(file);
        for (at, v) in edits {
            let i = at.index(bytes.len());
            bytes[i] = v;
        }
        let p = Path::new("m.mcap");
        let _ = parse_mcap_topics(&bytes, p);
        for (topic, index) in [("/p", 0), ("/points", 1), ("/points", 0)] {
            if let Err(e) = parse_point_cloud2_mcap(&bytes, p, topic, index) {
                prop_assert!(e.to_string().contains("m.mcap"), "{}", e);
            }
        }
    }

    #[test]
    fn mutated_messages_never_panic(
        big in any::<bool>(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let (organised, _) = organised_message();
        let endianness = if big { CdrEndianness::Big } else { CdrEndianness::Little };
        let mut bytes = organised.to_cdr(endianness).unwrap();
        for (at, v) in edits {
            let i = at.index(bytes.len());
            bytes[i] = v;
        }
        if let Ok(msg) = PointCloud2::from_cdr(&bytes) {
            let _ = msg.to_point_cloud();
        }
    }
}
