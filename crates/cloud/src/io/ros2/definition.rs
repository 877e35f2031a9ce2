//! The `ros2msg` schema text of `sensor_msgs/msg/PointCloud2`, laid out as rosbag2's MCAP
//! storage plugin writes it: the root definition, then each dependency once, depth first in
//! the sorted order of their names, each after a line of 80 `=` and a `MSG: package/Name`
//! line. Foxglove and `ros2 bag` parse the message layout from this text.
//!
//! The `.msg` texts are those of ros2/common_interfaces (`sensor_msgs`, `std_msgs`; identical
//! on the humble, jazzy and rolling branches) and of the `builtin_interfaces/Time` that the
//! rosbag2 test bag `topics_and_services.mcap` embeds, byte for byte.

/// The MCAP schema name of PointCloud2 messages (rosbag2's `package/msg/Name` spelling).
pub const POINT_CLOUD2_SCHEMA_NAME: &str = "sensor_msgs/msg/PointCloud2";

/// The spelling of the schema name in bags from before ROS 2 Humble, also accepted when reading.
pub(crate) const POINT_CLOUD2_SCHEMA_NAME_OLD: &str = "sensor_msgs/PointCloud2";

/// The MCAP schema encoding of ROS 2 `.msg` definitions.
pub const ROS2_SCHEMA_ENCODING: &str = "ros2msg";

/// The MCAP message encoding of ROS 2 messages.
pub const ROS2_MESSAGE_ENCODING: &str = "cdr";

const DELIMITER: &str =
    "================================================================================\n";

/// `sensor_msgs/msg/PointCloud2.msg`.
const POINT_CLOUD2_MSG: &str = r#"# This message holds a collection of N-dimensional points, which may
# contain additional information such as normals, intensity, etc. The
# point data is stored as a binary blob, its layout described by the
# contents of the "fields" array.
#
# The point cloud data may be organized 2d (image-like) or 1d (unordered).
# Point clouds organized as 2d images may be produced by camera depth sensors
# such as stereo or time-of-flight.

# Time of sensor data acquisition, and the coordinate frame ID (for 3d points).
std_msgs/Header header

# 2D structure of the point cloud. If the cloud is unordered, height is
# 1 and width is the length of the point cloud.
uint32 height
uint32 width

# Describes the channels and their layout in the binary data blob.
PointField[] fields

bool    is_bigendian # Is this data bigendian?
uint32  point_step   # Length of a point in bytes
uint32  row_step     # Length of a row in bytes
uint8[] data         # Actual point data, size is (row_step*height)

bool is_dense        # True if there are no invalid points
"#;
/// `sensor_msgs/msg/PointField.msg`.
const POINT_FIELD_MSG: &str = r#"# This message holds the description of one point entry in the
# PointCloud2 message format.
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8

# Common PointField names are x, y, z, intensity, rgb, rgba
string name      # Name of field
uint32 offset    # Offset from start of point struct
uint8  datatype  # Datatype enumeration, see above
uint32 count     # How many elements in the field
"#;
/// `std_msgs/msg/Header.msg`.
const HEADER_MSG: &str = r#"# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"#;
/// `builtin_interfaces/msg/Time.msg`.
const TIME_MSG: &str = r#"# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
"#;

/// The full `ros2msg` text of `sensor_msgs/msg/PointCloud2` with its dependencies
/// (`sensor_msgs/PointField`, `std_msgs/Header`, `builtin_interfaces/Time`).
pub fn point_cloud2_message_definition() -> String {
    // rosbag2 appends "\n" + delimiter + "MSG: name\n" + text for each dependency.
    let mut text = String::from(POINT_CLOUD2_MSG);
    for (name, msg) in [
        ("sensor_msgs/PointField", POINT_FIELD_MSG),
        ("std_msgs/Header", HEADER_MSG),
        ("builtin_interfaces/Time", TIME_MSG),
    ] {
        text.push('\n');
        text.push_str(DELIMITER);
        text.push_str("MSG: ");
        text.push_str(name);
        text.push('\n');
        text.push_str(msg);
    }
    text
}
