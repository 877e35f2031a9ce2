//! ROS 2 interop: `sensor_msgs/msg/PointCloud2` and `geometry_msgs/msg/PoseArray` messages in
//! MCAP files (rosbag2's default storage since Iron; what Foxglove opens), with `ros2msg`
//! schemas and `cdr` messages. Crates above this one write and read their own message types
//! through the same machinery: [`Ros2McapWriter::write_message`] with a definition from
//! [`ros2msg_definition`], [`CdrWriter`] / [`CdrReader`], and [`read_ros2_message_mcap`].
//!
//! Reading streams the file (memory follows the largest chunk, not the file) through zstd-
//! and lz4-compressed chunks, unchunked data sections and the summary; a message is counted
//! in file order on its topic, which is log-time order for bags that rosbag2 records. Only
//! the selected message is decoded, so the first message of a long bag is quick to get.
//! Points are in the message's `header.frame_id` frame, in metres if the producer follows
//! REP 103 (every ROS 2 camera and lidar driver does).
//!
//! Writing ([`Ros2McapWriter`]) produces what `ros2 bag record` would for the same messages:
//! profile `ros2`, zstd chunks, chunk and message indexes, one schema per message type with
//! the full `ros2msg` definition text (dependencies after `====` lines, see
//! [`point_cloud2_message_definition`]), little-endian CDR, log and publish time from the
//! header stamp. The file is replaced atomically ([`super::write_file_atomically`]).
//! Poses are written as [`Ros2Pose`]: `float64` metres and a unit quaternion in ROS order
//! (`x, y, z, w`), normalised in `f64`.
//!
//! Nothing here panics on a truncated or corrupt file: container problems are
//! [`CloudError::Parse`], message problems [`CloudError::Ros2Message`] with the file, topic,
//! message index and byte offset.

mod cdr;
mod definition;
mod geometry;
mod point_cloud2;
mod writer;

use std::collections::HashMap;
use std::io::Read;
use std::ops::ControlFlow;
use std::path::Path;

use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

pub use cdr::{CdrEndianness, CdrError, CdrReader, CdrResult, CdrWriter};
pub use definition::{
    POINT_CLOUD2_SCHEMA_NAME, POSE_ARRAY_SCHEMA_NAME, ROS2_MESSAGE_ENCODING, ROS2_SCHEMA_ENCODING,
    point_cloud2_message_definition, pose_array_message_definition, ros2msg_definition,
};
pub use geometry::{
    POSE_CDR_LEN, PoseArray, Ros2Pose, UNIT_QUATERNION_TOLERANCE, cdr_length, read_header,
    read_poses, write_header,
};
pub use point_cloud2::{PointCloud2, PointField, PointFieldDatatype, Ros2Header, Ros2Time};
pub use writer::Ros2McapWriter;

use super::write_file_atomically;
use crate::error::{CloudError, Location, Result};
use crate::point_cloud::PointCloud;

/// One channel of an MCAP file.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct McapTopic {
    /// Topic name, e.g. `/camera/depth/points`.
    pub topic: String,
    /// Empty for a channel without a schema.
    pub schema_name: String,
    /// Encoding of the schema (`ros2msg`, ...).
    pub schema_encoding: String,
    /// Encoding of the messages (`cdr` for ROS 2).
    pub message_encoding: String,
    /// Messages on the channel in the data section.
    pub message_count: usize,
}

impl McapTopic {
    /// Whether the channel's schema is `sensor_msgs/msg/PointCloud2` (or the pre-Humble
    /// spelling `sensor_msgs/PointCloud2`).
    pub fn is_point_cloud2(&self) -> bool {
        self.schema_name == POINT_CLOUD2_SCHEMA_NAME
            || self.schema_name == definition::POINT_CLOUD2_SCHEMA_NAME_OLD
    }

    fn describe(&self) -> String {
        let schema = if self.schema_name.is_empty() {
            "no schema"
        } else {
            &self.schema_name
        };
        format!(
            "{} ({schema}, {}, {} messages)",
            self.topic, self.message_encoding, self.message_count
        )
    }
}

/// Every channel of the MCAP file at `path`, in the order their records appear.
pub fn list_mcap_topics(path: &Path) -> Result<Vec<McapTopic>> {
    let (file, limit) = open(path)?;
    Ok(scan(file, limit, path, |_, _| ControlFlow::Continue(()))?.topics())
}

/// The channels of `path` that carry `sensor_msgs/msg/PointCloud2`.
pub fn list_point_cloud2_topics(path: &Path) -> Result<Vec<McapTopic>> {
    let mut topics = list_mcap_topics(path)?;
    topics.retain(McapTopic::is_point_cloud2);
    Ok(topics)
}

/// [`list_mcap_topics`] of a file already in memory; `path` only names it in errors.
pub fn parse_mcap_topics(bytes: &[u8], path: &Path) -> Result<Vec<McapTopic>> {
    Ok(scan(bytes, record_limit(bytes.len() as u64), path, |_, _| {
        ControlFlow::Continue(())
    })?
    .topics())
}

/// The message number `index` (0-based, file order) on the PointCloud2 topic `topic`.
pub fn read_point_cloud2_message_mcap(
    path: &Path,
    topic: &str,
    index: usize,
) -> Result<PointCloud2> {
    let (file, limit) = open(path)?;
    select_message(file, limit, path, topic, index)
}

/// The cloud of message `index` (0-based, file order) on `topic`, without its non-finite
/// points (see [`PointCloud2::to_point_cloud`]), and the message's header (stamp and frame).
pub fn read_point_cloud2_mcap(
    path: &Path,
    topic: &str,
    index: usize,
) -> Result<(PointCloud, Ros2Header)> {
    let message = read_point_cloud2_message_mcap(path, topic, index)?;
    to_cloud(message, path, topic, index)
}

/// [`read_point_cloud2_mcap`] of a file already in memory; `path` only names it in errors.
pub fn parse_point_cloud2_mcap(
    bytes: &[u8],
    path: &Path,
    topic: &str,
    index: usize,
) -> Result<(PointCloud, Ros2Header)> {
    let message = select_message(bytes, record_limit(bytes.len() as u64), path, topic, index)?;
    to_cloud(message, path, topic, index)
}

/// Writes one PointCloud2 message per `(header, cloud)` on `topic` (see
/// [`PointCloud2::from_point_cloud`] for the layout).
pub fn write_point_cloud2_mcap(
    path: &Path,
    topic: &str,
    frames: &[(Ros2Header, &PointCloud)],
) -> Result<()> {
    let messages: Vec<PointCloud2> = frames
        .iter()
        .map(|(header, cloud)| PointCloud2::from_point_cloud(header.clone(), cloud))
        .collect::<Result<_>>()?;
    let refs: Vec<(&str, &PointCloud2)> = messages.iter().map(|m| (topic, m)).collect();
    write_point_cloud2_messages_mcap(path, &refs)
}

/// Writes PointCloud2 messages on any number of topics, in the given order (one channel per
/// topic, sequence numbers counted per channel). A stamp before 1970 is an error: MCAP log
/// times are unsigned nanoseconds.
pub fn write_point_cloud2_messages_mcap(
    path: &Path,
    messages: &[(&str, &PointCloud2)],
) -> Result<()> {
    let bytes = encode_point_cloud2_mcap(messages)?;
    write_file_atomically(path, |w| w.write_all(&bytes))
}

/// The bytes [`write_point_cloud2_messages_mcap`] writes.
pub fn encode_point_cloud2_mcap(messages: &[(&str, &PointCloud2)]) -> Result<Vec<u8>> {
    let mut writer = Ros2McapWriter::new()?;
    writer.add_schema(POINT_CLOUD2_SCHEMA_NAME, &point_cloud2_message_definition())?;
    for (topic, message) in messages {
        writer.write_point_cloud2(topic, message)?;
    }
    writer.finish()
}

/// The `geometry_msgs/msg/PoseArray` message number `index` (0-based, file order) on `topic`.
pub fn read_pose_array_mcap(path: &Path, topic: &str, index: usize) -> Result<PoseArray> {
    read_ros2_message_mcap(
        path,
        topic,
        &[
            POSE_ARRAY_SCHEMA_NAME,
            definition::POSE_ARRAY_SCHEMA_NAME_OLD,
        ],
        index,
        PoseArray::from_cdr,
    )
}

/// Message number `index` (0-based, file order) on `topic`, whose schema must be one of
/// `schema_names` (the first names it in errors) and whose encoding must be `cdr`, decoded by
/// `decode` from its CDR bytes. A decoding error ([`CloudError::Ros2Message`]) gets the file,
/// topic and index added. This is how crates above this one read their own message types.
pub fn read_ros2_message_mcap<T>(
    path: &Path,
    topic: &str,
    schema_names: &[&str],
    index: usize,
    decode: impl FnOnce(&[u8]) -> Result<T>,
) -> Result<T> {
    let (file, limit) = open(path)?;
    let data = select_raw(file, limit, path, topic, schema_names, index)?;
    decode(&data).map_err(|e| in_message(e, path, topic, index))
}

fn to_cloud(
    message: PointCloud2,
    path: &Path,
    topic: &str,
    index: usize,
) -> Result<(PointCloud, Ros2Header)> {
    let cloud = message
        .to_point_cloud()
        .map_err(|e| in_message(e, path, topic, index))?;
    Ok((cloud, message.header))
}

/// Adds the file, topic and index to a message error.
fn in_message(e: CloudError, path: &Path, topic: &str, index: usize) -> CloudError {
    match e {
        CloudError::Ros2Message { byte, message, .. } => CloudError::Ros2Message {
            path: Some(path.to_path_buf()),
            topic: Some(topic.to_owned()),
            index: Some(index),
            byte,
            message,
        },
        other => other,
    }
}

fn open(path: &Path) -> Result<(std::io::BufReader<std::fs::File>, usize)> {
    let file = std::fs::File::open(path).map_err(|e| CloudError::io(path, e))?;
    let len = file.metadata().map_err(|e| CloudError::io(path, e))?.len();
    Ok((std::io::BufReader::new(file), record_limit(len)))
}

/// The largest record or decompressed chunk accepted: a corrupt length field must not make
/// the reader allocate without bound, but a compressed chunk may legitimately decompress to
/// many times the file's size (organised clouds full of NaN compress very well).
fn record_limit(file_len: u64) -> usize {
    let limit = file_len.saturating_mul(64).max(64 << 20);
    usize::try_from(limit).unwrap_or(usize::MAX)
}

fn select_message(
    source: impl Read,
    limit: usize,
    path: &Path,
    topic: &str,
    index: usize,
) -> Result<PointCloud2> {
    let schemas = [
        POINT_CLOUD2_SCHEMA_NAME,
        definition::POINT_CLOUD2_SCHEMA_NAME_OLD,
    ];
    let data = select_raw(source, limit, path, topic, &schemas, index)?;
    PointCloud2::from_cdr(&data).map_err(|e| in_message(e, path, topic, index))
}

/// The CDR bytes of message `index` on the channel `topic` whose schema is one of
/// `schema_names`.
fn select_raw(
    source: impl Read,
    limit: usize,
    path: &Path,
    topic: &str,
    schema_names: &[&str],
    index: usize,
) -> Result<Vec<u8>> {
    let wanted = |t: &McapTopic| t.topic == topic && schema_names.contains(&t.schema_name.as_str());
    let mut seen = 0usize;
    let mut found: Option<(McapTopic, Vec<u8>)> = None;
    let scanned = scan(source, limit, path, |channel, data| {
        if !wanted(channel) {
            return ControlFlow::Continue(());
        }
        if seen == index {
            found = Some((channel.clone(), data.to_vec()));
            return ControlFlow::Break(());
        }
        seen += 1;
        ControlFlow::Continue(())
    })?;
    let Some((channel, data)) = found else {
        return Err(if scanned.topics.iter().any(|(_, t)| wanted(t)) {
            CloudError::MessageIndex {
                path: path.to_path_buf(),
                topic: topic.to_owned(),
                index,
                count: seen,
            }
        } else {
            CloudError::TopicNotFound {
                path: path.to_path_buf(),
                topic: topic.to_owned(),
                schema: schema_names.first().copied().unwrap_or("").to_owned(),
                available: scanned.topics.iter().map(|(_, t)| t.describe()).collect(),
            }
        });
    };
    if channel.message_encoding != ROS2_MESSAGE_ENCODING {
        return Err(CloudError::Unsupported {
            path: path.to_path_buf(),
            message: format!(
                "topic `{topic}` has message encoding `{}`; only `{ROS2_MESSAGE_ENCODING}` \
                 (ROS 2) messages are read",
                channel.message_encoding
            ),
        });
    }
    Ok(data)
}

/// Channels seen by [`scan`], by id, in the order of their first record.
struct Scanned {
    topics: Vec<(u16, McapTopic)>,
}

impl Scanned {
    fn topics(self) -> Vec<McapTopic> {
        self.topics.into_iter().map(|(_, t)| t).collect()
    }
}

fn mcap_error(path: &Path, e: mcap::McapError) -> CloudError {
    match e {
        mcap::McapError::Io(e) => CloudError::io(path, e),
        e => CloudError::parse(path, Location::File, format!("MCAP: {e}")),
    }
}

/// Walks every record of an MCAP stream (chunks decompressed), calling `on_message` with the
/// channel and CDR bytes of each message until it breaks.
fn scan(
    mut source: impl Read,
    record_length_limit: usize,
    path: &Path,
    mut on_message: impl FnMut(&McapTopic, &[u8]) -> ControlFlow<()>,
) -> Result<Scanned> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(false)
            .with_record_length_limit(record_length_limit),
    );
    let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
    let mut scanned = Scanned { topics: Vec::new() };
    let mut by_id: HashMap<u16, usize> = HashMap::new();
    loop {
        // mcap 0.26's linear reader subtracts a chunk's inner record length from what is
        // left of the chunk unchecked: a corrupt length panics on overflow in debug builds
        // (and wraps in release). A reader must not panic on input, so that becomes an error.
        let reader_ref = &mut reader;
        let event = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
            let r = reader_ref;
            r.next_event()
        }))
        .map_err(|_| {
            CloudError::parse(
                path,
                Location::File,
                "MCAP: a record runs past the end of its chunk (corrupt or truncated file)",
            )
        })?;
        let need = match event {
            None => break,
            Some(Err(e)) => return Err(mcap_error(path, e)),
            Some(Ok(LinearReadEvent::ReadRequest(need))) => need,
            Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                match mcap::parse_record(opcode, data).map_err(|e| mcap_error(path, e))? {
                    mcap::records::Record::Schema { header, .. } => {
                        schemas
                            .entry(header.id)
                            .or_insert((header.name, header.encoding));
                    }
                    mcap::records::Record::Channel(channel) => {
                        if by_id.contains_key(&channel.id) {
                            continue;
                        }
                        let (schema_name, schema_encoding) = if channel.schema_id == 0 {
                            Default::default()
                        } else {
                            schemas.get(&channel.schema_id).cloned().ok_or_else(|| {
                                CloudError::parse(
                                    path,
                                    Location::File,
                                    format!(
                                        "MCAP: channel {} (`{}`) refers to schema {}, which no \
                                         Schema record defines before it",
                                        channel.id, channel.topic, channel.schema_id
                                    ),
                                )
                            })?
                        };
                        by_id.insert(channel.id, scanned.topics.len());
                        scanned.topics.push((
                            channel.id,
                            McapTopic {
                                topic: channel.topic,
                                schema_name,
                                schema_encoding,
                                message_encoding: channel.message_encoding,
                                message_count: 0,
                            },
                        ));
                    }
                    mcap::records::Record::Message { header, data } => {
                        let Some(&i) = by_id.get(&header.channel_id) else {
                            return Err(CloudError::parse(
                                path,
                                Location::File,
                                format!(
                                    "MCAP: a message refers to channel {}, which no Channel \
                                     record defines before it",
                                    header.channel_id
                                ),
                            ));
                        };
                        let (_, channel) = &mut scanned.topics[i];
                        channel.message_count += 1;
                        if on_message(channel, &data).is_break() {
                            return Ok(scanned);
                        }
                    }
                    _ => {}
                }
                continue;
            }
        };
        let buf = reader.insert(need);
        let read = loop {
            match source.read(buf) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(CloudError::io(path, e)),
            }
        };
        reader.notify_read(read);
    }
    Ok(scanned)
}

#[cfg(test)]
mod tests {
    use super::cdr::CdrReader;
    use super::*;

    fn talker_bag() -> Option<std::path::PathBuf> {
        let dir = std::env::var_os("TRANSSC_SHARED_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data").into());
        let path = dir.join("formats/mcap/rosbag2/talker.mcap");
        if path.is_file() {
            Some(path)
        } else if std::env::var_os("CI").is_some() {
            panic!("{} is missing but CI is set", path.display());
        } else {
            eprintln!("skipping: {} not found", path.display());
            None
        }
    }

    /// The CDR reader on bytes a real rmw wrote: rcl_interfaces/msg/Log (Time, a u8, then
    /// strings that must be re-aligned to 4) from the rosbag2 talker recording.
    #[test]
    fn decodes_real_rosout_messages() {
        let Some(path) = talker_bag() else { return };
        let (file, limit) = open(&path).unwrap();
        let mut logs = Vec::new();
        scan(file, limit, &path, |channel, data| {
            if channel.topic == "/rosout" {
                logs.push(data.to_vec());
            }
            ControlFlow::Continue(())
        })
        .unwrap();
        assert_eq!(logs.len(), 10);
        for (k, bytes) in logs.iter().enumerate() {
            let mut r = CdrReader::new(bytes).unwrap();
            let sec = r.i32("sec").unwrap();
            let nanosec = r.u32("nanosec").unwrap();
            assert!(sec > 1_500_000_000 && nanosec < 1_000_000_000);
            assert_eq!(r.u8("level").unwrap(), 20, "INFO");
            assert_eq!(r.string("name").unwrap(), "minimal_publisher");
            assert_eq!(
                r.string("msg").unwrap(),
                format!("Publishing: 'Hello, world! {k}'")
            );
            assert!(
                r.string("file")
                    .unwrap()
                    .ends_with("minimal_publisher/lambda.cpp")
            );
            assert_eq!(r.string("function").unwrap(), "operator()");
            assert_eq!(r.u32("line").unwrap(), 38);
        }
    }
}
