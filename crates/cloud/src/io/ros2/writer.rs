//! [`Ros2McapWriter`]: an MCAP file of ROS 2 messages of any type, in memory, as
//! `ros2 bag record` writes it (profile `ros2`, zstd chunks, indexes, one `ros2msg` schema per
//! message type with its full definition text, `cdr` messages).

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::io::Cursor;
use std::path::Path;

use super::cdr::CdrEndianness;
use super::definition::{
    POINT_CLOUD2_SCHEMA_NAME, POSE_ARRAY_SCHEMA_NAME, ROS2_MESSAGE_ENCODING, ROS2_SCHEMA_ENCODING,
    point_cloud2_message_definition, pose_array_message_definition,
};
use super::geometry::PoseArray;
use super::point_cloud2::{PointCloud2, Ros2Time};
use crate::error::{CloudError, Result};
use crate::io::write_file_atomically;

/// An MCAP file of ROS 2 messages being built in memory. Messages are written in the order
/// given, each topic on one channel (sequence numbers from 0 per channel), log and publish
/// time from the message's stamp. [`Ros2McapWriter::finish`] gives the bytes,
/// [`Ros2McapWriter::write_to`] replaces a file with them atomically: nothing is on disk
/// until the whole recording is.
pub struct Ros2McapWriter {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    /// Schema name → id.
    schemas: HashMap<String, u16>,
    /// Topic → channel id, next sequence number, schema name.
    channels: HashMap<String, (u16, u32, String)>,
}

impl std::fmt::Debug for Ros2McapWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2McapWriter")
            .field("schemas", &self.schemas.len())
            .field("channels", &self.channels.len())
            .finish()
    }
}

fn internal(e: mcap::McapError) -> CloudError {
    CloudError::invalid("MCAP writer", format!("writing to memory failed: {e}"))
}

impl Ros2McapWriter {
    /// An empty recording.
    pub fn new() -> Result<Ros2McapWriter> {
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .create(Cursor::new(Vec::new()))
            .map_err(internal)?;
        Ok(Ros2McapWriter {
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
        })
    }

    /// Registers the schema `name` (`package/msg/Name`) with its full `ros2msg` `definition`
    /// unless it is already; its id.
    pub fn add_schema(&mut self, name: &str, definition: &str) -> Result<u16> {
        if let Some(&id) = self.schemas.get(name) {
            return Ok(id);
        }
        let id = self
            .writer
            .add_schema(name, ROS2_SCHEMA_ENCODING, definition.as_bytes())
            .map_err(internal)?;
        self.schemas.insert(name.to_owned(), id);
        Ok(id)
    }

    /// Writes one CDR message of type `schema_name` (whose definition text is `definition`)
    /// on `topic` at `stamp`. A topic carries one type: a second type on it is an error, as
    /// is a stamp before 1970 (MCAP log times are unsigned nanoseconds).
    pub fn write_message(
        &mut self,
        topic: &str,
        schema_name: &str,
        definition: &str,
        stamp: Ros2Time,
        cdr: &[u8],
    ) -> Result<()> {
        let time = stamp.as_nanos().ok_or_else(|| {
            CloudError::invalid(
                "stamp",
                format!("{stamp:?} on `{topic}` is before 1970; MCAP log times are unsigned"),
            )
        })?;
        let schema = self.add_schema(schema_name, definition)?;
        let (channel_id, sequence, name) = match self.channels.entry(topic.to_owned()) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => {
                let id = self
                    .writer
                    .add_channel(schema, topic, ROS2_MESSAGE_ENCODING, &Default::default())
                    .map_err(internal)?;
                e.insert((id, 0, schema_name.to_owned()))
            }
        };
        if name != schema_name {
            return Err(CloudError::invalid(
                "topic",
                format!("`{topic}` carries {name}, not {schema_name}"),
            ));
        }
        let header = mcap::records::MessageHeader {
            channel_id: *channel_id,
            sequence: *sequence,
            log_time: time,
            publish_time: time,
        };
        *sequence = sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, cdr)
            .map_err(internal)
    }

    /// Writes a `sensor_msgs/msg/PointCloud2` (little-endian CDR).
    pub fn write_point_cloud2(&mut self, topic: &str, message: &PointCloud2) -> Result<()> {
        let cdr = message.to_cdr(CdrEndianness::Little)?;
        self.write_message(
            topic,
            POINT_CLOUD2_SCHEMA_NAME,
            &point_cloud2_message_definition(),
            message.header.stamp,
            &cdr,
        )
    }

    /// Writes a `geometry_msgs/msg/PoseArray` (little-endian CDR).
    pub fn write_pose_array(&mut self, topic: &str, message: &PoseArray) -> Result<()> {
        let cdr = message.to_cdr(CdrEndianness::Little)?;
        self.write_message(
            topic,
            POSE_ARRAY_SCHEMA_NAME,
            &pose_array_message_definition(),
            message.header.stamp,
            &cdr,
        )
    }

    /// The finished file's bytes (summary and indexes written).
    pub fn finish(mut self) -> Result<Vec<u8>> {
        self.writer.finish().map_err(internal)?;
        Ok(self.writer.into_inner().into_inner())
    }

    /// Finishes the file and replaces `path` with it atomically
    /// ([`write_file_atomically`]): on any error `path` is left as it was.
    pub fn write_to(self, path: &Path) -> Result<()> {
        let bytes = self.finish()?;
        write_file_atomically(path, |w| w.write_all(&bytes))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PointCloud;
    use crate::io::ros2::{
        Ros2Header, Ros2Pose, list_mcap_topics, read_point_cloud2_mcap, read_pose_array_mcap,
    };
    use nalgebra::{Isometry3, Point3, Vector3};

    #[test]
    fn clouds_and_poses_share_a_file_and_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.mcap");
        let header = Ros2Header {
            stamp: Ros2Time {
                sec: 3,
                nanosec: 250,
            },
            frame_id: "table".into(),
        };
        let cloud = PointCloud::new(vec![Point3::new(0.1, 0.2, 0.3), Point3::new(0.0, 0.1, 0.0)]);
        let poses = PoseArray {
            header: header.clone(),
            poses: vec![Ros2Pose::from_isometry(&Isometry3::new(
                Vector3::new(0.01, 0.02, 0.03),
                Vector3::new(0.5, 0.0, -0.2),
            ))],
        };
        let mut w = Ros2McapWriter::new().unwrap();
        w.write_point_cloud2(
            "/c",
            &PointCloud2::from_point_cloud(header.clone(), &cloud).unwrap(),
        )
        .unwrap();
        w.write_pose_array("/p", &poses).unwrap();
        // One type per topic.
        let e = w.write_pose_array("/c", &poses).unwrap_err().to_string();
        assert!(
            e.contains("`/c` carries sensor_msgs/msg/PointCloud2"),
            "{e}"
        );
        w.write_to(&path).unwrap();

        let topics = list_mcap_topics(&path).unwrap();
        let names: Vec<(&str, &str)> = topics
            .iter()
            .map(|t| (t.topic.as_str(), t.schema_name.as_str()))
            .collect();
        assert_eq!(
            names,
            [
                ("/c", POINT_CLOUD2_SCHEMA_NAME),
                ("/p", POSE_ARRAY_SCHEMA_NAME)
            ]
        );
        assert_eq!(read_pose_array_mcap(&path, "/p", 0).unwrap(), poses);
        let (back, h) = read_point_cloud2_mcap(&path, "/c", 0).unwrap();
        assert_eq!((back.points(), h), (cloud.points(), header));
        // The cloud's topic is not a PoseArray topic; there is no second message.
        let e = read_pose_array_mcap(&path, "/c", 0).unwrap_err();
        assert!(
            matches!(&e, CloudError::TopicNotFound { schema, .. } if schema == POSE_ARRAY_SCHEMA_NAME),
            "{e:?}"
        );
        assert!(matches!(
            read_pose_array_mcap(&path, "/p", 1),
            Err(CloudError::MessageIndex { count: 1, .. })
        ));
        // The same messages give the same bytes.
        let again = || {
            let mut w = Ros2McapWriter::new().unwrap();
            w.write_pose_array("/p", &poses).unwrap();
            w.finish().unwrap()
        };
        assert_eq!(again(), again());
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("g.mcap");
        let w = Ros2McapWriter::new().unwrap();
        assert!(matches!(w.write_to(&path), Err(CloudError::Io { .. })));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let mut w = Ros2McapWriter::new().unwrap();
        let early = PoseArray {
            header: Ros2Header {
                stamp: Ros2Time {
                    sec: -1,
                    nanosec: 0,
                },
                frame_id: String::new(),
            },
            poses: Vec::new(),
        };
        let e = w.write_pose_array("/p", &early).unwrap_err().to_string();
        assert!(e.contains("before 1970"), "{e}");
    }
}
