//! The `ros2msg` schema texts of `sensor_msgs/msg/PointCloud2` and `geometry_msgs/msg/PoseArray`
//! (and, through [`ros2msg_definition`], of messages defined above this crate), laid out as
//! rosbag2's MCAP storage plugin writes them: the root definition, then each dependency once,
//! depth first in the sorted order of their names, each after a line of 80 `=` and a
//! `MSG: package/Name` line. Foxglove and `ros2 bag` parse the message layout from this text.
//!
//! The `.msg` texts are those of ros2/common_interfaces (`sensor_msgs`, `std_msgs`,
//! `geometry_msgs`; identical on the humble, jazzy and rolling branches) and of the
//! `builtin_interfaces/Time` that the rosbag2 test bag `topics_and_services.mcap` embeds,
//! byte for byte.

use crate::error::{CloudError, Result};

/// The MCAP schema name of PointCloud2 messages (rosbag2's `package/msg/Name` spelling).
pub const POINT_CLOUD2_SCHEMA_NAME: &str = "sensor_msgs/msg/PointCloud2";

/// The spelling of the schema name in bags from before ROS 2 Humble, also accepted when reading.
pub(crate) const POINT_CLOUD2_SCHEMA_NAME_OLD: &str = "sensor_msgs/PointCloud2";

/// The MCAP schema name of PoseArray messages.
pub const POSE_ARRAY_SCHEMA_NAME: &str = "geometry_msgs/msg/PoseArray";

/// The pre-Humble spelling of [`POSE_ARRAY_SCHEMA_NAME`], also accepted when reading.
pub(crate) const POSE_ARRAY_SCHEMA_NAME_OLD: &str = "geometry_msgs/PoseArray";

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

/// `geometry_msgs/msg/PoseArray.msg`.
const POSE_ARRAY_MSG: &str = r#"# An array of poses with a header for global reference.

std_msgs/Header header

Pose[] poses
"#;
/// `geometry_msgs/msg/Pose.msg`.
const POSE_MSG: &str = r#"# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
"#;
/// `geometry_msgs/msg/Point.msg`.
const POINT_MSG: &str = r#"# This contains the position of a point in free space
float64 x
float64 y
float64 z
"#;
/// `geometry_msgs/msg/Quaternion.msg`.
const QUATERNION_MSG: &str = r#"# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
"#;

/// The standard messages a definition here may depend on: name (as after `MSG:`), text, and
/// the names of the messages it uses in turn, sorted.
const STANDARD_MESSAGES: [(&str, &str, &[&str]); 6] = [
    ("builtin_interfaces/Time", TIME_MSG, &[]),
    ("geometry_msgs/Point", POINT_MSG, &[]),
    (
        "geometry_msgs/Pose",
        POSE_MSG,
        &["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    ),
    ("geometry_msgs/Quaternion", QUATERNION_MSG, &[]),
    ("sensor_msgs/PointField", POINT_FIELD_MSG, &[]),
    ("std_msgs/Header", HEADER_MSG, &["builtin_interfaces/Time"]),
];

/// The full `ros2msg` text of a message whose own `.msg` text is `root` and which uses the
/// standard messages `dependencies` (`package/Name`, e.g. `std_msgs/Header`,
/// `geometry_msgs/Pose`): `root`, then each dependency and theirs, once, depth first in the
/// sorted order of the names, as rosbag2 writes them. Known dependencies are
/// `builtin_interfaces/Time`, `geometry_msgs/{Point, Pose, Quaternion}`,
/// `sensor_msgs/PointField` and `std_msgs/Header`; another name is
/// [`CloudError::InvalidParameter`].
pub fn ros2msg_definition(root: &str, dependencies: &[&str]) -> Result<String> {
    fn append(text: &mut String, seen: &mut Vec<&'static str>, names: &[&str]) -> Result<()> {
        let mut names = names.to_vec();
        names.sort_unstable();
        for name in names {
            let Some(&(known, msg, deps)) = STANDARD_MESSAGES.iter().find(|m| m.0 == name) else {
                return Err(CloudError::invalid(
                    "ROS 2 message definition",
                    format!("dependency `{name}` is not one of the standard messages known here"),
                ));
            };
            if seen.contains(&known) {
                continue;
            }
            seen.push(known);
            // rosbag2 appends "\n" + delimiter + "MSG: name\n" + text for each dependency.
            text.push('\n');
            text.push_str(DELIMITER);
            text.push_str("MSG: ");
            text.push_str(known);
            text.push('\n');
            text.push_str(msg);
            append(text, seen, deps)?;
        }
        Ok(())
    }
    let mut text = String::from(root);
    append(&mut text, &mut Vec::new(), dependencies)?;
    Ok(text)
}

/// The full `ros2msg` text of `sensor_msgs/msg/PointCloud2` with its dependencies
/// (`sensor_msgs/PointField`, `std_msgs/Header`, `builtin_interfaces/Time`).
pub fn point_cloud2_message_definition() -> String {
    definition_of(
        POINT_CLOUD2_MSG,
        &["sensor_msgs/PointField", "std_msgs/Header"],
    )
}

/// The full `ros2msg` text of `geometry_msgs/msg/PoseArray` with its dependencies
/// (`geometry_msgs/Pose`, `Point`, `Quaternion`, `std_msgs/Header`, `builtin_interfaces/Time`).
pub fn pose_array_message_definition() -> String {
    definition_of(POSE_ARRAY_MSG, &["geometry_msgs/Pose", "std_msgs/Header"])
}

/// [`ros2msg_definition`] of dependencies that are all in [`STANDARD_MESSAGES`].
fn definition_of(root: &str, dependencies: &[&str]) -> String {
    ros2msg_definition(root, dependencies).unwrap_or_else(|_| root.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependencies_come_once_depth_first_in_sorted_order() {
        let text = pose_array_message_definition();
        let order: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            order,
            [
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
                "std_msgs/Header",
                "builtin_interfaces/Time"
            ]
        );
        assert!(text.starts_with(POSE_ARRAY_MSG));
        let cloud = point_cloud2_message_definition();
        let order: Vec<&str> = cloud
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            order,
            [
                "sensor_msgs/PointField",
                "std_msgs/Header",
                "builtin_interfaces/Time"
            ]
        );
        // A dependency named twice (directly and through another) appears once.
        let both =
            ros2msg_definition("x", &["std_msgs/Header", "builtin_interfaces/Time"]).unwrap();
        assert_eq!(both.matches("MSG: builtin_interfaces/Time").count(), 1);
        let e = ros2msg_definition("x", &["nav_msgs/Odometry"]).unwrap_err();
        assert!(e.to_string().contains("nav_msgs/Odometry"), "{e}");
    }
}
