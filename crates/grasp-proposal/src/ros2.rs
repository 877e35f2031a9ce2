//! Ranked grasps as ROS 2 messages in MCAP files: a `geometry_msgs/msg/PoseArray` (what RViz,
//! Foxglove and MoveIt take as they are) and a `transsc_msgs/msg/GraspArray` carrying the
//! same poses with each grasp's width and score. The GraspArray's `ros2msg` definition
//! ([`grasp_array_message_definition`]) is stored in the file, so any ROS 2 tool decodes it
//! from the file alone, without the package installed.
//!
//! **Pose convention** (the grasps JSON's, [`crate::grasp`]): each pose is the hand frame in
//! the frame of `header.frame_id`, the frame of the cloud the grasps were planned on:
//! - origin: the centre of the palm face between the two finger bases (GPG's hand "bottom");
//! - x axis: the approach direction, palm → fingertips, pointing into the object (RViz draws
//!   a PoseArray's arrows along x, so they show the approach);
//! - y axis: the closing direction, along which the fingers move towards each other;
//! - z axis: x × y (right-handed).
//!
//! The centre of the closing region is at `origin + finger_length/2 · x`, the point between
//! the fingertips at `origin + finger_length · x` (`finger_length` is the hand's
//! [`HandGeometry::hand_depth`], written in the message). Positions are metres; orientations
//! unit quaternions (normalised in `f64`), written in ROS order `x, y, z, w`.

use std::path::Path;

use cloud::PointCloud;
use cloud::io::ros2::{
    CdrEndianness, CdrReader, CdrWriter, POSE_CDR_LEN, PointCloud2, PoseArray, Ros2Header,
    Ros2McapWriter, Ros2Pose, cdr_length, read_header, read_poses, read_ros2_message_mcap,
    ros2msg_definition, write_header,
};

use crate::error::{GraspError, Result};
use crate::grasp::Grasp;
use crate::hand::HandGeometry;

/// The MCAP schema name of [`GraspArray`] messages.
pub const GRASP_ARRAY_SCHEMA_NAME: &str = "transsc_msgs/msg/GraspArray";

/// The PointCloud2 topic of the cloud in a grasps file ([`write_grasps_mcap`]).
pub const CLOUD_TOPIC: &str = "/transsc/cloud";

/// The base topic of the grasps in a grasps file: the PoseArray is on
/// `/transsc/grasps/poses`, the GraspArray on `/transsc/grasps/grasp_array`
/// ([`grasp_topics`]).
pub const GRASPS_TOPIC: &str = "/transsc/grasps";

/// `transsc_msgs/msg/GraspArray.msg`.
const GRASP_ARRAY_MSG: &str = r#"# Ranked parallel-jaw grasps from transsc-rs, best first, in the frame of
# header.frame_id: the frame of the point cloud they were planned on. Metres.
#
# Pose convention (that of `cargo xtask grasps --output grasps.json`):
# - origin: the centre of the palm face between the two finger bases;
# - x axis: the approach direction, palm to fingertips, pointing into the object;
# - y axis: the closing direction, along which the fingers move towards each other;
# - z axis: x cross y.
# The centre of the closing region is at origin + (finger_length / 2) * x, the point
# between the fingertips at origin + finger_length * x.

std_msgs/Header header

# One pose per grasp, best first; the same poses as the geometry_msgs/PoseArray beside it.
geometry_msgs/Pose[] poses

# Opening between the inner finger faces, metres; one per pose.
float64[] widths

# Quality score, higher is better; one per pose, NaN where a grasp was not scored, or
# empty when none was.
float64[] scores

# Finger length along x, palm face to fingertip, metres (the hand planned for).
float64 finger_length
"#;

/// The full `ros2msg` text of `transsc_msgs/msg/GraspArray` with its dependencies
/// (`geometry_msgs/Pose`, `Point`, `Quaternion`, `std_msgs/Header`, `builtin_interfaces/Time`).
pub fn grasp_array_message_definition() -> Result<String> {
    Ok(ros2msg_definition(
        GRASP_ARRAY_MSG,
        &["geometry_msgs/Pose", "std_msgs/Header"],
    )?)
}

/// The PoseArray and GraspArray topics of grasps on `base`: `{base}/poses` and
/// `{base}/grasp_array`.
pub fn grasp_topics(base: &str) -> (String, String) {
    let base = base.trim_end_matches('/');
    (format!("{base}/poses"), format!("{base}/grasp_array"))
}

/// `transsc_msgs/msg/GraspArray`: ranked grasps with their widths and scores (see the
/// module documentation for the pose convention).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspArray {
    /// Stamp, and the frame of the cloud the grasps were planned on.
    pub header: Ros2Header,
    /// Hand frame of each grasp, best first.
    pub poses: Vec<Ros2Pose>,
    /// Opening between the inner finger faces, metres; one per pose.
    pub widths: Vec<f64>,
    /// Score of each pose (NaN: not scored), or empty when no grasp was scored.
    pub scores: Vec<f64>,
    /// Palm face to fingertip along x, metres.
    pub finger_length: f64,
}

fn invalid(message: String) -> GraspError {
    GraspError::InvalidInput {
        what: "grasp array",
        message,
    }
}

impl GraspArray {
    /// The message of `grasps` (best first) planned for `hand`, with their `scores` (one
    /// per grasp, or none: all `None` gives an empty `scores`).
    pub fn from_grasps(
        header: Ros2Header,
        grasps: &[Grasp],
        scores: &[Option<f32>],
        hand: &HandGeometry,
    ) -> Result<GraspArray> {
        if !scores.is_empty() && scores.len() != grasps.len() {
            return Err(invalid(format!(
                "{} scores for {} grasps",
                scores.len(),
                grasps.len()
            )));
        }
        let scores = if scores.iter().all(Option::is_none) {
            Vec::new()
        } else {
            scores
                .iter()
                .map(|s| s.map_or(f64::NAN, f64::from))
                .collect()
        };
        let array = GraspArray {
            header,
            poses: grasps
                .iter()
                .map(|g| Ros2Pose::from_isometry(&g.pose))
                .collect(),
            widths: grasps.iter().map(|g| f64::from(g.width)).collect(),
            scores,
            finger_length: f64::from(hand.hand_depth),
        };
        array.validate()?;
        Ok(array)
    }

    /// The grasps as [`Grasp`]s (`f32`), best first.
    pub fn to_grasps(&self) -> Vec<Grasp> {
        self.poses
            .iter()
            .zip(&self.widths)
            .map(|(p, &w)| Grasp {
                pose: p.to_isometry(),
                width: w as f32,
            })
            .collect()
    }

    /// The `geometry_msgs/msg/PoseArray` of the same header and poses.
    pub fn pose_array(&self) -> PoseArray {
        PoseArray {
            header: self.header.clone(),
            poses: self.poses.clone(),
        }
    }

    /// An error unless there is one width per pose and one score per pose (or none), every
    /// pose is finite with a unit quaternion, every width and the finger length are finite
    /// and positive, and no score is infinite.
    pub fn validate(&self) -> Result<()> {
        let n = self.poses.len();
        if self.widths.len() != n {
            return Err(invalid(format!(
                "{} widths for {n} poses",
                self.widths.len()
            )));
        }
        if !self.scores.is_empty() && self.scores.len() != n {
            return Err(invalid(format!(
                "{} scores for {n} poses (expected {n}, or none)",
                self.scores.len()
            )));
        }
        for (i, p) in self.poses.iter().enumerate() {
            p.validate(&format!("poses[{i}]"))?;
        }
        if let Some((i, w)) = self
            .widths
            .iter()
            .enumerate()
            .find(|(_, w)| !(w.is_finite() && **w > 0.0))
        {
            return Err(invalid(format!(
                "widths[{i}] is {w}; expected a finite length > 0 m"
            )));
        }
        if let Some((i, s)) = self
            .scores
            .iter()
            .enumerate()
            .find(|(_, s)| s.is_infinite())
        {
            return Err(invalid(format!("scores[{i}] is {s}")));
        }
        if !(self.finger_length.is_finite() && self.finger_length > 0.0) {
            return Err(invalid(format!(
                "finger_length is {}; expected a finite length > 0 m",
                self.finger_length
            )));
        }
        Ok(())
    }

    /// Serialises the message as CDR after [`GraspArray::validate`].
    pub fn to_cdr(&self, endianness: CdrEndianness) -> Result<Vec<u8>> {
        self.validate()?;
        cdr_length("header.frame_id", self.header.frame_id.len())?;
        cdr_length("poses", self.poses.len())?;
        let n = self.poses.len();
        let mut w = CdrWriter::new(
            endianness,
            48 + self.header.frame_id.len() + (POSE_CDR_LEN + 16) * n,
        );
        write_header(&mut w, &self.header);
        w.u32(n as u32);
        for p in &self.poses {
            p.write_cdr(&mut w);
        }
        w.f64_sequence(&self.widths);
        w.f64_sequence(&self.scores);
        w.f64(self.finger_length);
        Ok(w.finish())
    }

    /// Decodes a CDR-serialised message (encapsulation header included), as on the wire
    /// (not validated). Errors are `cloud::CloudError::Ros2Message` with the byte offset.
    pub fn from_cdr(message: &[u8]) -> Result<GraspArray> {
        Ok(decode(message)?)
    }
}

fn decode(message: &[u8]) -> cloud::Result<GraspArray> {
    let mut r = CdrReader::new(message)?;
    let header = read_header(&mut r)?;
    let poses = read_poses(&mut r, "poses")?;
    let widths = r.f64_sequence("widths")?;
    let scores = r.f64_sequence("scores")?;
    let finger_length = r.f64("finger_length")?;
    Ok(GraspArray {
        header,
        poses,
        widths,
        scores,
        finger_length,
    })
}

/// Writes `array` on `base`'s topics ([`grasp_topics`]): its PoseArray, then the GraspArray.
pub fn write_grasp_array(
    writer: &mut Ros2McapWriter,
    base: &str,
    array: &GraspArray,
) -> Result<()> {
    let (poses_topic, array_topic) = grasp_topics(base);
    writer.write_pose_array(&poses_topic, &array.pose_array())?;
    writer.write_message(
        &array_topic,
        GRASP_ARRAY_SCHEMA_NAME,
        &grasp_array_message_definition()?,
        array.header.stamp,
        &array.to_cdr(CdrEndianness::Little)?,
    )?;
    Ok(())
}

/// Writes a grasps file: `cloud` as a `sensor_msgs/msg/PointCloud2` on [`CLOUD_TOPIC`] and
/// `array` on [`GRASPS_TOPIC`]'s topics, all with `array.header` (so the poses are in the
/// cloud's frame). `path` is replaced atomically: on any error it is left as it was.
pub fn write_grasps_mcap(path: &Path, cloud: &PointCloud, array: &GraspArray) -> Result<()> {
    let mut writer = Ros2McapWriter::new()?;
    writer.write_point_cloud2(
        CLOUD_TOPIC,
        &PointCloud2::from_point_cloud(array.header.clone(), cloud)?,
    )?;
    write_grasp_array(&mut writer, GRASPS_TOPIC, array)?;
    writer.write_to(path)?;
    Ok(())
}

/// The GraspArray message number `index` (0-based, file order) on `topic` of an MCAP file.
pub fn read_grasp_array_mcap(path: &Path, topic: &str, index: usize) -> Result<GraspArray> {
    Ok(read_ros2_message_mcap(
        path,
        topic,
        &[GRASP_ARRAY_SCHEMA_NAME],
        index,
        decode,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cloud::io::ros2::{Ros2Time, read_point_cloud2_mcap, read_pose_array_mcap};
    use nalgebra::{Point3, Vector3};

    fn grasps() -> Vec<Grasp> {
        vec![
            Grasp::from_axes(
                Point3::new(0.1, -0.2, 0.3),
                Vector3::new(1.0, 2.0, -0.5),
                Vector3::new(0.0, 0.3, 1.0),
                0.05,
            )
            .unwrap(),
            Grasp::from_axes(
                Point3::new(0.0, 0.0, 0.2),
                Vector3::new(0.0, 0.0, -1.0),
                Vector3::new(1.0, 0.0, 0.0),
                0.03,
            )
            .unwrap(),
        ]
    }

    fn header() -> Ros2Header {
        Ros2Header {
            stamp: Ros2Time {
                sec: 12,
                nanosec: 34,
            },
            frame_id: "camera_depth_optical_frame".into(),
        }
    }

    #[test]
    fn grasp_arrays_round_trip_and_keep_the_convention() {
        let hand = HandGeometry::default();
        let gs = grasps();
        let array = GraspArray::from_grasps(header(), &gs, &[Some(0.9), Some(0.4)], &hand).unwrap();
        for e in [CdrEndianness::Little, CdrEndianness::Big] {
            assert_eq!(
                GraspArray::from_cdr(&array.to_cdr(e).unwrap()).unwrap(),
                array
            );
        }
        assert_eq!(array.scores, [0.9f32 as f64, 0.4f32 as f64]);
        assert_eq!(array.finger_length, hand.hand_depth as f64);
        for (g, back) in gs.iter().zip(array.to_grasps()) {
            assert!((g.approach() - back.approach()).norm() < 1e-6);
            assert!((g.closing() - back.closing()).norm() < 1e-6);
            assert!((g.bottom() - back.bottom()).norm() < 1e-7);
            assert_eq!(g.width, back.width);
        }
        // x of the pose's orientation is the approach, y the closing direction; x y z w.
        let p = array.poses[1];
        assert!(p.orientation_norm_error() < 1e-15);
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            p.orientation[3],
            p.orientation[0],
            p.orientation[1],
            p.orientation[2],
        ));
        assert!((q * Vector3::x() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
        assert!((q * Vector3::y() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-6);
        // Unscored grasps have no scores.
        let unscored = GraspArray::from_grasps(header(), &gs, &[None, None], &hand).unwrap();
        assert!(unscored.scores.is_empty());
        let back = GraspArray::from_cdr(&unscored.to_cdr(CdrEndianness::Little).unwrap());
        assert_eq!(back.unwrap(), unscored);
        // No grasp at all is a valid, empty message.
        let none = GraspArray::from_grasps(header(), &[], &[], &hand).unwrap();
        let bytes = none.to_cdr(CdrEndianness::Little).unwrap();
        assert_eq!(GraspArray::from_cdr(&bytes).unwrap(), none);
    }

    #[test]
    fn inconsistent_arrays_and_bad_bytes_are_errors() {
        let hand = HandGeometry::default();
        let gs = grasps();
        let e = GraspArray::from_grasps(header(), &gs, &[Some(1.0)], &hand).unwrap_err();
        assert!(e.to_string().contains("1 scores for 2 grasps"), "{e}");
        let good = GraspArray::from_grasps(header(), &gs, &[Some(1.0), None], &hand).unwrap();
        assert!(good.scores[1].is_nan());
        let mut bad = good.clone();
        bad.widths.pop();
        assert!(bad.to_cdr(CdrEndianness::Little).is_err());
        let mut bad = good.clone();
        bad.poses[0].orientation = [0.0, 0.0, 0.0, 0.5];
        let e = bad.to_cdr(CdrEndianness::Little).unwrap_err().to_string();
        assert!(e.contains("poses[0]"), "{e}");
        let bytes = good.to_cdr(CdrEndianness::Little).unwrap();
        for cut in [0, 10, 60, bytes.len() - 1] {
            let e = GraspArray::from_cdr(&bytes[..cut]).unwrap_err();
            assert!(
                matches!(e, GraspError::Cloud(cloud::CloudError::Ros2Message { .. })),
                "{cut}: {e:?}"
            );
        }
    }

    #[test]
    fn grasps_files_hold_the_cloud_and_both_messages_in_one_frame() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("grasps.mcap");
        let cloud = PointCloud::new(vec![
            Point3::new(0.0, 0.0, 0.1),
            Point3::new(0.02, 0.0, 0.1),
        ]);
        let array = GraspArray::from_grasps(
            header(),
            &grasps(),
            &[Some(0.9), Some(0.4)],
            &HandGeometry::default(),
        )
        .unwrap();
        write_grasps_mcap(&path, &cloud, &array).unwrap();
        let (poses_topic, array_topic) = grasp_topics(GRASPS_TOPIC);
        assert_eq!(
            read_grasp_array_mcap(&path, &array_topic, 0).unwrap(),
            array
        );
        let poses = read_pose_array_mcap(&path, &poses_topic, 0).unwrap();
        assert_eq!(poses, array.pose_array());
        let (points, h) = read_point_cloud2_mcap(&path, CLOUD_TOPIC, 0).unwrap();
        assert_eq!((points.points(), &h), (cloud.points(), &array.header));
        let first = std::fs::read(&path).unwrap();
        write_grasps_mcap(&path, &cloud, &array).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), first, "deterministic bytes");

        // A failure leaves the old file untouched and no temporary file behind.
        let mut bad = array.clone();
        bad.widths[0] = -1.0;
        assert!(write_grasps_mcap(&path, &cloud, &bad).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), first);
        let missing = dir.path().join("no").join("g.mcap");
        let e = write_grasps_mcap(&missing, &cloud, &array).unwrap_err();
        assert!(e.to_string().contains("g.mcap"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
