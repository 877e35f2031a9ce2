//! Parallel-jaw hand geometry, as PointNetGPD's gripper `params.json` gives it.
//!
//! The hand frame is the one [`Grasp`](crate::Grasp) documents: origin at the
//! centre of the palm face between the finger bases, x the approach direction
//! (palm → fingertips), y the closing direction, z = x × y. In that frame, for a
//! grasp of opening `w`:
//! - the closing region is x ∈ [0, hand_depth], |y| ≤ w/2, |z| ≤ hand_height/2;
//! - each finger is x ∈ [0, hand_depth], w/2 ≤ |y| ≤ w/2 + finger_width,
//!   |z| ≤ hand_height/2;
//! - the palm is x ∈ [−finger_width, 0], |y| ≤ w/2 + finger_width,
//!   |z| ≤ hand_height/2 (GPG models the base as deep as a finger is wide).
//!
//! All lengths are metres.

use std::path::Path;

use serde_json::{Map, Value};

use crate::error::{GraspError, Result};

/// The geometry of a parallel-jaw hand (metres).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandGeometry {
    /// Smallest opening between the inner finger faces.
    pub min_width: f32,
    /// Largest opening between the inner finger faces.
    pub max_width: f32,
    /// Thickness of one finger along the closing direction.
    pub finger_width: f32,
    /// Finger length along the approach direction, palm face to fingertip.
    pub hand_depth: f32,
    /// Finger extent along the hand's z axis (the "height" of GPG).
    pub hand_height: f32,
    /// How far the fingertips must at least reach past the first object point
    /// along the approach (GPG's initial bite).
    pub init_bite: f32,
    /// Largest closing force, newtons, when the file gives one.
    pub force_limit_n: Option<f32>,
}

impl HandGeometry {
    /// PointNetGPD's Robotiq 2F-85 values (its `dex-net/data/grippers/robotiq_85/params.json`).
    pub const ROBOTIQ_2F85: HandGeometry = HandGeometry {
        min_width: 0.0,
        max_width: 0.085,
        finger_width: 0.0255,
        hand_depth: 0.125,
        hand_height: 0.030,
        init_bite: 0.01,
        force_limit_n: Some(235.0),
    };

    /// The longest hand dimension [`HandGeometry::validate`] accepts, metres.
    pub const MAX_LENGTH_M: f32 = 1.0;

    /// Checks that every length is finite and in range (positive and at most
    /// [`Self::MAX_LENGTH_M`]; `min_width` in `[0, max_width)`, `init_bite` in
    /// `[0, hand_depth)`) and the force limit, if any, is positive; otherwise
    /// [`GraspError::InvalidHand`] names the field.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("max_width", self.max_width),
            ("finger_width", self.finger_width),
            ("hand_depth", self.hand_depth),
            ("hand_height", self.hand_height),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(GraspError::InvalidHand {
                    field,
                    expected: "a finite length > 0 m",
                    found: v.to_string(),
                });
            }
            // A hand a metre deep or wide is a unit mistake (millimetres read as metres), and
            // would make every collision test sweep the whole cloud.
            if v > Self::MAX_LENGTH_M {
                return Err(GraspError::InvalidHand {
                    field,
                    expected: "a length of at most 1 m (parallel-jaw hands are a few cm; is \
                               the file in millimetres?)",
                    found: v.to_string(),
                });
            }
        }
        if !(self.min_width.is_finite() && self.min_width >= 0.0 && self.min_width < self.max_width)
        {
            return Err(GraspError::InvalidHand {
                field: "min_width",
                expected: "a finite length in [0, max_width) m",
                found: self.min_width.to_string(),
            });
        }
        if !(self.init_bite.is_finite()
            && self.init_bite >= 0.0
            && self.init_bite < self.hand_depth)
        {
            return Err(GraspError::InvalidHand {
                field: "init_bite",
                expected: "a finite length in [0, hand_depth) m",
                found: self.init_bite.to_string(),
            });
        }
        if let Some(f) = self.force_limit_n
            && !(f.is_finite() && f > 0.0)
        {
            return Err(GraspError::InvalidHand {
                field: "force_limit",
                expected: "a finite force > 0 N",
                found: f.to_string(),
            });
        }
        Ok(())
    }

    /// Reads a PointNetGPD-style `params.json`. `max_width`, `finger_width`,
    /// `hand_depth`, `hand_height` and `init_bite` are required; `min_width`
    /// defaults to 0 and `force_limit` is optional; other fields are ignored.
    pub fn from_json_file(path: &Path) -> Result<HandGeometry> {
        let text = std::fs::read_to_string(path).map_err(|source| GraspError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bad = |message: String| GraspError::HandFile {
            path: path.to_path_buf(),
            message,
        };
        let value: Value = serde_json::from_str(&text).map_err(|e| {
            bad(format!(
                "line {}, column {}: not valid JSON: {e}",
                e.line(),
                e.column()
            ))
        })?;
        let Value::Object(map) = value else {
            return Err(bad("expected a JSON object of hand parameters".into()));
        };
        let hand = Self::from_map(&map).map_err(bad)?;
        hand.validate().map_err(|e| bad(e.to_string()))?;
        Ok(hand)
    }

    fn from_map(map: &Map<String, Value>) -> std::result::Result<HandGeometry, String> {
        let get = |field: &str, required: bool| -> std::result::Result<Option<f32>, String> {
            match map.get(field) {
                None if required => Err(format!("missing field `{field}` (a length in metres)")),
                None => Ok(None),
                Some(v) => v
                    .as_f64()
                    .map(|x| Some(x as f32))
                    .ok_or_else(|| format!("field `{field}`: expected a number, found {v}")),
            }
        };
        let req = |field: &str| get(field, true).map(|v| v.unwrap_or(f32::NAN));
        Ok(HandGeometry {
            min_width: get("min_width", false)?.unwrap_or(0.0),
            max_width: req("max_width")?,
            finger_width: req("finger_width")?,
            hand_depth: req("hand_depth")?,
            hand_height: req("hand_height")?,
            init_bite: req("init_bite")?,
            force_limit_n: get("force_limit", false)?,
        })
    }
}

impl Default for HandGeometry {
    fn default() -> Self {
        Self::ROBOTIQ_2F85
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid() {
        HandGeometry::default().validate().unwrap();
    }

    #[test]
    fn a_hand_in_millimetres_is_refused_by_name() {
        let hand = HandGeometry {
            hand_depth: 1e9,
            ..HandGeometry::default()
        };
        let e = hand.validate().unwrap_err().to_string();
        assert!(e.contains("hand_depth") && e.contains("at most 1 m"), "{e}");
        let hand = HandGeometry {
            max_width: 85.0,
            ..HandGeometry::default()
        };
        assert!(
            hand.validate()
                .unwrap_err()
                .to_string()
                .contains("max_width")
        );
    }

    #[test]
    fn reads_params_and_names_missing_and_bad_fields() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("params.json");
        std::fs::write(
            &p,
            r#"{"min_width": 0.0, "force_limit": 235.0, "max_width": 0.085, "finger_width": 0.0255,
               "hand_height": 0.030, "hand_depth": 0.125, "init_bite": 0.01, "finger_radius": 0.01}"#,
        )
        .unwrap();
        assert_eq!(
            HandGeometry::from_json_file(&p).unwrap(),
            HandGeometry::ROBOTIQ_2F85
        );
        std::fs::write(&p, r#"{"max_width": 0.085, "finger_width": 0.02}"#).unwrap();
        let e = HandGeometry::from_json_file(&p).unwrap_err().to_string();
        assert!(e.contains("params.json") && e.contains("hand_depth"), "{e}");
        std::fs::write(
            &p,
            r#"{"max_width": -0.085, "finger_width": 0.02, "hand_depth": 0.1,
               "hand_height": 0.03, "init_bite": 0.01}"#,
        )
        .unwrap();
        let e = HandGeometry::from_json_file(&p).unwrap_err().to_string();
        assert!(e.contains("max_width") && e.contains("> 0"), "{e}");
        std::fs::write(&p, "[1, 2").unwrap();
        let e = HandGeometry::from_json_file(&p).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }
}
