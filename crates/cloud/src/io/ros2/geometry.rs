//! `geometry_msgs/msg/Pose` and `geometry_msgs/msg/PoseArray`: poses as ROS 2 sends them
//! (float64 position in metres, float64 unit quaternion in ROS order `x, y, z, w`), their
//! CDR (de)serialisation, and conversion from and to nalgebra's [`Isometry3`].

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::cdr::{CdrEndianness, CdrReader, CdrResult, CdrWriter};
use super::point_cloud2::Ros2Header;
use crate::error::{CloudError, Result};

/// Largest deviation of a pose's quaternion norm from 1 that [`PoseArray::to_cdr`] accepts.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;

/// `geometry_msgs/msg/Pose`: where a frame is and how it is turned, in the frame of the
/// message's header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ros2Pose {
    /// `position.x, .y, .z`, metres.
    pub position: [f64; 3],
    /// `orientation.x, .y, .z, .w`: a unit quaternion in ROS order (scalar last).
    pub orientation: [f64; 4],
}

impl Ros2Pose {
    /// The pose of `iso` (child frame → parent frame), widened to `f64` and the quaternion
    /// normalised again in `f64`, so that its norm is 1 to `f64` precision rather than to the
    /// `f32` precision of `iso`. Its sign is that of `iso`'s quaternion.
    pub fn from_isometry(iso: &Isometry3<f32>) -> Ros2Pose {
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        let (x, y, z, w) = (q.i as f64, q.j as f64, q.k as f64, q.w as f64);
        let norm = (x * x + y * y + z * z + w * w).sqrt();
        let orientation = if norm.is_finite() && norm > 0.0 {
            [x / norm, y / norm, z / norm, w / norm]
        } else {
            [0.0, 0.0, 0.0, 1.0]
        };
        Ros2Pose {
            position: [t.x as f64, t.y as f64, t.z as f64],
            orientation,
        }
    }

    /// The pose as an `f32` isometry (the quaternion normalised).
    pub fn to_isometry(&self) -> Isometry3<f32> {
        let [px, py, pz] = self.position;
        let [x, y, z, w] = self.orientation;
        Isometry3::from_parts(
            Translation3::new(px as f32, py as f32, pz as f32),
            UnitQuaternion::from_quaternion(Quaternion::new(
                w as f32, x as f32, y as f32, z as f32,
            )),
        )
    }

    /// `|q| − 1` of the orientation.
    pub fn orientation_norm_error(&self) -> f64 {
        let n: f64 = self.orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        (n - 1.0).abs()
    }

    /// An error unless every number is finite and the orientation is a unit quaternion
    /// (within [`UNIT_QUATERNION_TOLERANCE`]); `what` names the pose (`poses[3]`).
    pub fn validate(&self, what: &str) -> Result<()> {
        if !self
            .position
            .iter()
            .chain(&self.orientation)
            .all(|v| v.is_finite())
        {
            return Err(CloudError::invalid(
                "pose",
                format!("{what} is not finite: {self:?}"),
            ));
        }
        let e = self.orientation_norm_error();
        if e > UNIT_QUATERNION_TOLERANCE {
            return Err(CloudError::invalid(
                "pose",
                format!(
                    "{what}.orientation {:?} is not a unit quaternion (|q| − 1 = {e:e})",
                    self.orientation
                ),
            ));
        }
        Ok(())
    }

    /// Appends the pose's seven `float64` fields.
    pub fn write_cdr(&self, w: &mut CdrWriter) {
        for v in self.position.iter().chain(&self.orientation) {
            w.f64(*v);
        }
    }

    /// Reads the pose's seven `float64` fields; `what` names it in errors.
    pub fn read_cdr(r: &mut CdrReader<'_>, what: &str) -> CdrResult<Ros2Pose> {
        let mut v = [0.0f64; 7];
        let fields = [
            "position.x",
            "position.y",
            "position.z",
            "orientation.x",
            "orientation.y",
            "orientation.z",
            "orientation.w",
        ];
        for (slot, field) in v.iter_mut().zip(fields) {
            *slot = r.f64(&format!("{what}.{field}"))?;
        }
        Ok(Ros2Pose {
            position: [v[0], v[1], v[2]],
            orientation: [v[3], v[4], v[5], v[6]],
        })
    }
}

/// The bytes of one `geometry_msgs/Pose` in CDR: seven `float64`.
pub const POSE_CDR_LEN: usize = 7 * 8;

/// `geometry_msgs/msg/PoseArray`: poses in the frame of `header.frame_id`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseArray {
    /// Stamp and frame of the poses.
    pub header: Ros2Header,
    /// The poses.
    pub poses: Vec<Ros2Pose>,
}

impl PoseArray {
    /// Serialises the message as CDR. Every pose must be finite with a unit quaternion
    /// ([`Ros2Pose::validate`]); lengths must fit CDR's 32 bits.
    pub fn to_cdr(&self, endianness: CdrEndianness) -> Result<Vec<u8>> {
        cdr_length("header.frame_id", self.header.frame_id.len())?;
        cdr_length("poses", self.poses.len())?;
        for (i, p) in self.poses.iter().enumerate() {
            p.validate(&format!("poses[{i}]"))?;
        }
        let mut w = CdrWriter::new(
            endianness,
            16 + self.header.frame_id.len() + 8 + POSE_CDR_LEN * self.poses.len(),
        );
        write_header(&mut w, &self.header);
        w.u32(self.poses.len() as u32);
        for p in &self.poses {
            p.write_cdr(&mut w);
        }
        Ok(w.finish())
    }

    /// Decodes a CDR-serialised message (encapsulation header included). The values are
    /// returned as they are on the wire (not checked to be unit quaternions). Errors are
    /// [`CloudError::Ros2Message`] with the byte offset.
    pub fn from_cdr(message: &[u8]) -> Result<PoseArray> {
        let mut r = CdrReader::new(message)?;
        let header = read_header(&mut r)?;
        let poses = read_poses(&mut r, "poses")?;
        Ok(PoseArray { header, poses })
    }
}

/// A `std_msgs/Header`: stamp, then frame id. The frame id's length must have been checked
/// with [`cdr_length`].
pub fn write_header(w: &mut CdrWriter, header: &Ros2Header) {
    w.i32(header.stamp.sec);
    w.u32(header.stamp.nanosec);
    w.string(&header.frame_id);
}

/// Reads a `std_msgs/Header`.
pub fn read_header(r: &mut CdrReader<'_>) -> CdrResult<Ros2Header> {
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    Ok(Ros2Header {
        stamp: super::point_cloud2::Ros2Time { sec, nanosec },
        frame_id,
    })
}

/// Reads a `geometry_msgs/Pose[]` sequence called `what`.
pub fn read_poses(r: &mut CdrReader<'_>, what: &str) -> CdrResult<Vec<Ros2Pose>> {
    let n = r.sequence_len(&format!("{what} length"), POSE_CDR_LEN)?;
    (0..n)
        .map(|i| Ros2Pose::read_cdr(r, &format!("{what}[{i}]")))
        .collect()
}

/// `len` as a CDR length (`u32`, below `u32::MAX` so that a string's NUL still fits); an
/// error naming `what` otherwise.
pub fn cdr_length(what: &str, len: usize) -> Result<u32> {
    u32::try_from(len)
        .ok()
        .filter(|&l| l < u32::MAX)
        .ok_or_else(|| {
            CloudError::invalid(
                "ROS 2 message",
                format!("{what} has {len} entries; CDR lengths are 32-bit"),
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::ros2::Ros2Time;
    use nalgebra::Vector3;

    fn sample() -> PoseArray {
        let iso = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.3, -1.1, 0.7));
        PoseArray {
            header: Ros2Header {
                stamp: Ros2Time {
                    sec: 17,
                    nanosec: 5,
                },
                frame_id: "camera_depth_optical_frame".into(),
            },
            poses: vec![
                Ros2Pose::from_isometry(&iso),
                Ros2Pose::from_isometry(&Isometry3::identity()),
            ],
        }
    }

    #[test]
    fn pose_arrays_round_trip_in_both_byte_orders() {
        let msg = sample();
        assert!(msg.poses[0].orientation_norm_error() < 1e-15);
        assert_eq!(msg.poses[1].orientation, [0.0, 0.0, 0.0, 1.0]);
        for e in [CdrEndianness::Little, CdrEndianness::Big] {
            let bytes = msg.to_cdr(e).unwrap();
            assert_eq!(PoseArray::from_cdr(&bytes).unwrap(), msg);
        }
        // Header: 4 + 4 + (4 + 27) bytes, padded to 40; then the u32 count, padded to 48
        // (f64 aligned to 8); 2 poses of 56 bytes; plus the 4-byte encapsulation.
        let bytes = msg.to_cdr(CdrEndianness::Little).unwrap();
        assert_eq!(bytes.len(), 4 + 48 + 2 * POSE_CDR_LEN);
        let iso = msg.poses[0].to_isometry();
        let back = Ros2Pose::from_isometry(&iso);
        for (a, b) in back.position.iter().zip(&msg.poses[0].position) {
            assert!((a - b).abs() < 1e-7);
        }
    }

    #[test]
    fn bad_poses_are_refused_and_bad_bytes_are_errors() {
        let mut msg = sample();
        msg.poses[1].orientation = [0.0, 0.0, 0.0, 2.0];
        let e = msg.to_cdr(CdrEndianness::Little).unwrap_err().to_string();
        assert!(
            e.contains("poses[1]") && e.contains("unit quaternion"),
            "{e}"
        );
        msg.poses[1].position[0] = f64::NAN;
        let e = msg.to_cdr(CdrEndianness::Little).unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
        let good = sample().to_cdr(CdrEndianness::Little).unwrap();
        for cut in [0, 3, 20, 50, good.len() - 1] {
            let e = PoseArray::from_cdr(&good[..cut]).unwrap_err();
            assert!(matches!(e, CloudError::Ros2Message { .. }), "{cut}: {e:?}");
        }
        // A count of 2^32 − 1 poses in a short message.
        let mut bad = good.clone();
        bad[44..48].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = PoseArray::from_cdr(&bad).unwrap_err().to_string();
        assert!(e.contains("poses length"), "{e}");
    }
}
