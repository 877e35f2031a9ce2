//! Recordings for Foxglove: an MCAP file of protobuf messages in Foxglove's
//! own schemas (`foxglove.SceneUpdate`, `foxglove.FrameTransforms`,
//! `foxglove.PointCloud`), which Foxglove's 3D panel opens as it is, and, on
//! their own topics, ROS 2 messages (`ros2msg` schemas, `cdr`) that ROS 2
//! readers decode: clouds as `sensor_msgs/msg/PointCloud2`, ranked grasps as
//! `geometry_msgs/msg/PoseArray` and `transsc_msgs/msg/GraspArray`
//! ([`McapRecorder::log_ros2_grasps`]).
//!
//! [`McapRecorder`] writes one file. Messages go to a temporary file beside
//! the target (`.<name>.<pid>.<n>.tmp`, so the rename cannot cross file
//! systems), and [`McapRecorder::finish`] renames it into place: a reader
//! never sees half a recording, and a failed or dropped recorder leaves
//! whatever was at the path before untouched. It streams rather than
//! buffering the recording in memory (a long batch of trials is many
//! megabytes of poses), so it holds a `cloud::io::TempFileBeside` (the
//! temporary file of `cloud::io::write_file_atomically`, whose writer is a
//! closure) for the whole recording.
//!
//! Times are nanoseconds on the recording's own timeline (the simulation's
//! clock for trials, see [`crate::trial_record`]); a message's MCAP log and
//! publish times are both that time, and so is its `timestamp` field.
//! Lengths are metres, frames are named by strings (`world`, `object`, ...),
//! rotations are unit quaternions.
//!
//! Each topic gets its schema from the first message logged on it; a later
//! message of another type on the same topic is refused.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use foxglove::schemas::{
    Color, FrameTransform, FrameTransforms, LinePrimitive, PackedElementField, PointCloud, Pose,
    Quaternion, SceneEntity, SceneUpdate, Timestamp, TriangleListPrimitive, Vector3,
    line_primitive, packed_element_field,
};
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::{Isometry3, Point3};
use parry3d::shape::Shape;

use cloud::io::TempFileBeside;
use cloud::io::ros2::{
    CdrEndianness, POINT_CLOUD2_SCHEMA_NAME, POSE_ARRAY_SCHEMA_NAME, PointCloud2,
    ROS2_MESSAGE_ENCODING, ROS2_SCHEMA_ENCODING, Ros2Header, Ros2Time,
    point_cloud2_message_definition, pose_array_message_definition,
};
use grasp_proposal::ros2::{
    GRASP_ARRAY_SCHEMA_NAME, GraspArray, grasp_array_message_definition, grasp_topics,
};

use crate::error::{Result, SimError};

/// An MCAP file being written (see the module doc).
pub struct McapRecorder {
    path: PathBuf,
    /// Declared before `temp`: dropped first, so an unfinished writer's
    /// last flush goes into the temporary file before it is removed.
    writer: Option<mcap::Writer<BufWriter<File>>>,
    temp: TempFileBeside,
    /// Topic → MCAP channel id and the schema name it was opened with.
    channels: HashMap<String, (u16, String)>,
    sequences: HashMap<u16, u32>,
    messages: u64,
}

impl std::fmt::Debug for McapRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapRecorder")
            .field("path", &self.path)
            .field("channels", &self.channels.len())
            .field("messages", &self.messages)
            .finish()
    }
}

impl McapRecorder {
    /// Starts a recording that [`McapRecorder::finish`] will put at `path`.
    /// Fails at once (naming `path`) when its directory is missing or not
    /// writable.
    pub fn create(path: impl AsRef<Path>) -> Result<McapRecorder> {
        let path = path.as_ref().to_path_buf();
        let (file, temp) = temp_beside(&path)?;
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("transsc grasp-sim {}", env!("CARGO_PKG_VERSION")));
        let writer = options
            .create(BufWriter::new(file))
            .map_err(|e| SimError::recording(&path, e))?;
        Ok(McapRecorder {
            path,
            temp,
            writer: Some(writer),
            channels: HashMap::new(),
            sequences: HashMap::new(),
            messages: 0,
        })
    }

    /// Where [`McapRecorder::finish`] puts the file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages logged so far, all topics.
    pub fn message_count(&self) -> u64 {
        self.messages
    }

    /// Logs `message` (any Foxglove schema type) on `topic` at `time_ns`.
    pub fn log<M: Encode>(&mut self, topic: &str, time_ns: u64, message: &M) -> Result<()> {
        let schema = M::get_schema();
        let mut data = Vec::with_capacity(message.encoded_len().unwrap_or(256));
        message
            .encode(&mut data)
            .map_err(|err| SimError::Recording {
                path: self.path.clone(),
                message: format!("encoding a message: {err}"),
            })?;
        let schema = schema
            .as_ref()
            .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
        self.log_encoded(topic, time_ns, schema, &M::get_message_encoding(), &data)
    }

    /// Logs one ROS 2 message (CDR bytes `cdr`, encapsulation header included) of type
    /// `schema_name` whose full `ros2msg` text is `definition` (see
    /// `cloud::io::ros2::ros2msg_definition`), so that ROS 2 readers (mcap-ros2-support,
    /// Foxglove, rosbags) decode it from the file alone.
    pub fn log_ros2(
        &mut self,
        topic: &str,
        time_ns: u64,
        schema_name: &str,
        definition: &str,
        cdr: &[u8],
    ) -> Result<()> {
        self.log_encoded(
            topic,
            time_ns,
            Some((schema_name, ROS2_SCHEMA_ENCODING, definition.as_bytes())),
            ROS2_MESSAGE_ENCODING,
            cdr,
        )
    }

    /// Logs `points` (metres, in `frame_id`) as a ROS 2 `sensor_msgs/msg/PointCloud2`
    /// stamped `time_ns` (unorganised, float32 `x y z`).
    pub fn log_point_cloud2(
        &mut self,
        topic: &str,
        time_ns: u64,
        points: &[Point3<f32>],
        frame_id: &str,
    ) -> Result<()> {
        let header = Ros2Header {
            stamp: Ros2Time::from_nanos(time_ns)?,
            frame_id: frame_id.to_string(),
        };
        let message =
            PointCloud2::from_point_cloud(header, &cloud::PointCloud::new(points.to_vec()))?;
        self.log_ros2(
            topic,
            time_ns,
            POINT_CLOUD2_SCHEMA_NAME,
            &point_cloud2_message_definition(),
            &message.to_cdr(CdrEndianness::Little)?,
        )
    }

    /// Logs ranked grasps as ROS 2 messages on `base`'s topics
    /// (`grasp_proposal::ros2::grasp_topics`): a `geometry_msgs/msg/PoseArray` and a
    /// `transsc_msgs/msg/GraspArray` (widths, scores), stamped `time_ns`, in
    /// `array.header.frame_id`.
    pub fn log_ros2_grasps(&mut self, base: &str, time_ns: u64, array: &GraspArray) -> Result<()> {
        let (poses_topic, array_topic) = grasp_topics(base);
        let mut array = array.clone();
        array.header.stamp = Ros2Time::from_nanos(time_ns)?;
        let poses = array.pose_array().to_cdr(CdrEndianness::Little)?;
        self.log_ros2(
            &poses_topic,
            time_ns,
            POSE_ARRAY_SCHEMA_NAME,
            &pose_array_message_definition(),
            &poses,
        )?;
        let cdr = array
            .to_cdr(CdrEndianness::Little)
            .map_err(SimError::GraspMessage)?;
        let definition = grasp_array_message_definition().map_err(SimError::GraspMessage)?;
        self.log_ros2(
            &array_topic,
            time_ns,
            GRASP_ARRAY_SCHEMA_NAME,
            &definition,
            &cdr,
        )
    }

    /// Logs encoded bytes on `topic`; `schema` is `(name, encoding, data)`, `None` for a
    /// schemaless channel.
    fn log_encoded(
        &mut self,
        topic: &str,
        time_ns: u64,
        schema: Option<(&str, &str, &[u8])>,
        message_encoding: &str,
        data: &[u8],
    ) -> Result<()> {
        let path = self.path.clone();
        let writer = self.writer.as_mut().ok_or_else(|| SimError::Recording {
            path: path.clone(),
            message: "the recorder was already finished".into(),
        })?;
        let schema_name = schema.map_or("", |s| s.0).to_string();
        let channel = match self.channels.entry(topic.to_string()) {
            Entry::Occupied(e) => {
                let (id, name) = e.get();
                if *name != schema_name {
                    return Err(SimError::invalid(
                        "topic",
                        format!("`{topic}` carries {name}, not {schema_name}"),
                    ));
                }
                *id
            }
            Entry::Vacant(e) => {
                let schema_id = match schema {
                    Some((name, encoding, data)) => writer
                        .add_schema(name, encoding, data)
                        .map_err(|err| SimError::recording(&path, err))?,
                    None => 0,
                };
                let id = writer
                    .add_channel(schema_id, topic, message_encoding, &Default::default())
                    .map_err(|err| SimError::recording(&path, err))?;
                e.insert((id, schema_name));
                id
            }
        };
        let sequence = self.sequences.entry(channel).or_insert(0);
        *sequence += 1;
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: *sequence,
                    log_time: time_ns,
                    publish_time: time_ns,
                },
                data,
            )
            .map_err(|err| SimError::recording(&path, err))?;
        self.messages += 1;
        Ok(())
    }

    /// Logs scene entities (meshes, boxes, lines) as one `foxglove.SceneUpdate`;
    /// an entity replaces an earlier one with the same id.
    pub fn log_scene(
        &mut self,
        topic: &str,
        time_ns: u64,
        entities: Vec<SceneEntity>,
    ) -> Result<()> {
        self.log(
            topic,
            time_ns,
            &SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        )
    }

    /// Logs where each child frame is in `parent` (one
    /// `foxglove.FrameTransforms` message).
    pub fn log_frame_transforms(
        &mut self,
        topic: &str,
        time_ns: u64,
        parent: &str,
        children: &[(&str, Isometry3<f32>)],
    ) -> Result<()> {
        let transforms = children
            .iter()
            .map(|(child, pose)| {
                let p = to_pose(pose);
                FrameTransform {
                    timestamp: Some(timestamp(time_ns)),
                    parent_frame_id: parent.to_string(),
                    child_frame_id: child.to_string(),
                    translation: p.position,
                    rotation: p.orientation,
                }
            })
            .collect();
        self.log(topic, time_ns, &FrameTransforms { transforms })
    }

    /// Logs `points` (metres, in `frame_id`) as a `foxglove.PointCloud` of
    /// packed little-endian float32 `x, y, z` (12 bytes a point).
    pub fn log_point_cloud(
        &mut self,
        topic: &str,
        time_ns: u64,
        points: &[Point3<f32>],
        frame_id: &str,
    ) -> Result<()> {
        let mut data = Vec::with_capacity(points.len() * 12);
        for p in points {
            for c in [p.x, p.y, p.z] {
                data.extend_from_slice(&c.to_le_bytes());
            }
        }
        let field = |name: &str, offset: u32| PackedElementField {
            name: name.to_string(),
            offset,
            r#type: packed_element_field::NumericType::Float32 as i32,
        };
        let cloud = PointCloud {
            timestamp: Some(timestamp(time_ns)),
            frame_id: frame_id.to_string(),
            pose: Some(to_pose(&Isometry3::identity())),
            point_stride: 12,
            fields: vec![field("x", 0), field("y", 4), field("z", 8)],
            data: data.into(),
        };
        self.log(topic, time_ns, &cloud)
    }

    /// Logs `grasps` (GPG hand frames in `frame_id`, metres) as one scene
    /// entity `grasps` of line segments: per grasp a U of the two fingers
    /// (`hand.hand_depth` long, `width` apart along the closing axis) joined
    /// at the palm, and a stem of half that depth behind the palm showing
    /// where the hand comes from.
    pub fn log_grasps(
        &mut self,
        topic: &str,
        time_ns: u64,
        grasps: &[Grasp],
        hand: &HandGeometry,
        frame_id: &str,
    ) -> Result<()> {
        let entity = SceneEntity {
            timestamp: Some(timestamp(time_ns)),
            frame_id: frame_id.to_string(),
            id: "grasps".into(),
            lines: vec![grasp_lines(grasps, hand, GRASP_COLOR)],
            ..Default::default()
        };
        self.log_scene(topic, time_ns, vec![entity])
    }

    /// Writes the MCAP summary and index, then renames the file into place;
    /// returns its path.
    pub fn finish(mut self) -> Result<PathBuf> {
        let path = self.path.clone();
        let mut writer = self.writer.take().ok_or_else(|| SimError::Recording {
            path: path.clone(),
            message: "the recorder was already finished".into(),
        })?;
        writer
            .finish()
            .map_err(|err| SimError::recording(&path, err))?;
        let file = writer.into_inner().into_inner().map_err(|e| SimError::Io {
            path: path.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(|source| SimError::Io {
            path: path.clone(),
            source,
        })?;
        drop(file);
        self.temp.persist(&path).map_err(|source| SimError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }
}

/// Colour of grasp markers (orange).
pub const GRASP_COLOR: Color = Color {
    r: 1.0,
    g: 0.55,
    b: 0.0,
    a: 1.0,
};

/// Line width of grasp markers, metres.
pub const GRASP_LINE_M: f64 = 0.002;

fn grasp_lines(grasps: &[Grasp], hand: &HandGeometry, color: Color) -> LinePrimitive {
    let mut points = Vec::with_capacity(grasps.len() * 12);
    for g in grasps {
        let half = 0.5 * g.width;
        let depth = hand.hand_depth;
        let local = [
            // palm
            [0.0, -half, 0.0],
            [0.0, half, 0.0],
            // fingers
            [0.0, -half, 0.0],
            [depth, -half, 0.0],
            [0.0, half, 0.0],
            [depth, half, 0.0],
            // stem
            [0.0, 0.0, 0.0],
            [-0.5 * depth, 0.0, 0.0],
        ];
        for [x, y, z] in local {
            points.push(to_point(&(g.pose * Point3::new(x, y, z))));
        }
    }
    LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(to_pose(&Isometry3::identity())),
        thickness: GRASP_LINE_M,
        scale_invariant: false,
        points,
        color: Some(color),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The triangles of a collider (a cuboid, ball, cylinder, capsule, convex
/// polyhedron, triangle mesh or a compound of them), placed at `pose` in
/// the entity's frame; `None` for a shape of another kind.
pub fn shape_triangles(
    shape: &dyn Shape,
    pose: &Isometry3<f32>,
    color: Color,
) -> Option<Vec<TriangleListPrimitive>> {
    if let Some(compound) = shape.as_compound() {
        let mut out = Vec::new();
        for (p, s) in compound.shapes() {
            out.extend(shape_triangles(
                s.as_ref(),
                &(pose * crate::convert::pose_from_rapier(p)),
                color,
            )?);
        }
        return Some(out);
    }
    let (vertices, triangles) = if let Some(s) = shape.as_cuboid() {
        s.to_trimesh()
    } else if let Some(s) = shape.as_ball() {
        s.to_trimesh(16, 8)
    } else if let Some(s) = shape.as_cylinder() {
        s.to_trimesh(24)
    } else if let Some(s) = shape.as_capsule() {
        s.to_trimesh(16, 8)
    } else if let Some(s) = shape.as_convex_polyhedron() {
        s.to_trimesh()
    } else if let Some(s) = shape.as_trimesh() {
        (s.vertices().to_vec(), s.indices().to_vec())
    } else {
        return None;
    };
    Some(vec![TriangleListPrimitive {
        pose: Some(to_pose(pose)),
        points: vertices
            .iter()
            .map(|v| Point3::new(v.x, v.y, v.z))
            .map(|p| to_point(&p))
            .collect(),
        color: Some(color),
        colors: Vec::new(),
        indices: triangles.iter().flatten().copied().collect(),
    }])
}

/// The triangles of a [`cloud::TriangleMesh`] (its own frame, metres).
pub fn mesh_triangles(mesh: &cloud::TriangleMesh, color: Color) -> TriangleListPrimitive {
    TriangleListPrimitive {
        pose: Some(to_pose(&Isometry3::identity())),
        points: mesh.vertices().iter().map(to_point).collect(),
        color: Some(color),
        colors: Vec::new(),
        indices: mesh.triangles().iter().flatten().copied().collect(),
    }
}

/// A Foxglove timestamp of `ns` nanoseconds (saturating at its u32 seconds).
pub fn timestamp(ns: u64) -> Timestamp {
    let sec = (ns / 1_000_000_000).min(u32::MAX as u64) as u32;
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

/// A nalgebra pose as a Foxglove pose.
pub fn to_pose(p: &Isometry3<f32>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose {
        position: Some(Vector3 {
            x: t.x as f64,
            y: t.y as f64,
            z: t.z as f64,
        }),
        orientation: Some(Quaternion {
            x: q.i as f64,
            y: q.j as f64,
            z: q.k as f64,
            w: q.w as f64,
        }),
    }
}

fn to_point(p: &Point3<f32>) -> foxglove::schemas::Point3 {
    foxglove::schemas::Point3 {
        x: p.x as f64,
        y: p.y as f64,
        z: p.z as f64,
    }
}

/// A temporary file beside `target`, removed on drop unless persisted;
/// refuses a missing directory up front, naming it.
fn temp_beside(target: &Path) -> Result<(File, TempFileBeside)> {
    let io_error = |source| SimError::Io {
        path: target.to_path_buf(),
        source,
    };
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(io_error(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            format!("directory {} does not exist", dir.display()),
        )));
    }
    TempFileBeside::create(target).map_err(io_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_split_seconds_and_nanoseconds() {
        let t = timestamp(3_250_000_007);
        assert_eq!((t.sec(), t.nsec()), (3, 250_000_007));
        assert_eq!(timestamp(u64::MAX).sec(), u32::MAX);
    }

    #[test]
    fn grasp_marker_is_a_u_of_the_width_and_depth() {
        let g = Grasp::from_axes(
            Point3::new(0.1, 0.0, 0.0),
            nalgebra::Vector3::z(),
            nalgebra::Vector3::y(),
            0.04,
        )
        .unwrap();
        let hand = HandGeometry::ROBOTIQ_2F85;
        let lines = grasp_lines(&[g], &hand, GRASP_COLOR);
        assert_eq!(lines.points.len(), 8);
        // The finger tips: approach is +z here, so depth goes up z.
        let tip = &lines.points[3];
        assert!((tip.x - 0.1).abs() < 1e-6, "{tip:?}");
        assert!((tip.y + 0.02).abs() < 1e-6, "{tip:?}");
        assert!((tip.z - hand.hand_depth as f64).abs() < 1e-6, "{tip:?}");
    }
}
