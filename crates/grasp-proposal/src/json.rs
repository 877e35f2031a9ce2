//! The grasps JSON file every tool reads and writes:
//! `{"grasps": [{"position": [x, y, z], "rotation": [w, x, y, z], "width": w, "score": s}],
//!   "rejected": {"FILTER": count}}`.
//!
//! `position` is the palm centre (the [`Grasp`] pose's origin) and `rotation` the unit
//! quaternion of the hand frame (x approach, y closing), both in the cloud's frame; `width`
//! is the finger opening. Metres throughout. `score` is optional (absent or `null` when the
//! grasps were not scored); `rejected` is optional on reading.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{GraspError, Result};
use crate::grasp::Grasp;

/// One grasp as written in the JSON file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspRecord {
    /// Palm centre, metres.
    pub position: [f32; 3],
    /// Hand-frame orientation as a unit quaternion `[w, x, y, z]`.
    pub rotation: [f32; 4],
    /// Finger opening, metres.
    pub width: f32,
    /// Quality score, higher is better; `None` when unscored.
    pub score: Option<f32>,
}

impl GraspRecord {
    /// The record of `grasp` with an optional quality `score`.
    pub fn from_grasp(grasp: &Grasp, score: Option<f32>) -> GraspRecord {
        let t = grasp.pose.translation.vector;
        GraspRecord {
            position: [t.x, t.y, t.z],
            rotation: grasp.rotation_wxyz(),
            width: grasp.width,
            score,
        }
    }
}

/// A whole grasps file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GraspsFile {
    /// The grasps, in file order.
    pub grasps: Vec<GraspRecord>,
    /// Candidates each filter removed (see `Filter::name`).
    #[serde(default)]
    pub rejected: BTreeMap<String, usize>,
    /// Points of the input file dropped for a NaN or infinite coordinate before planning
    /// (absent when none were).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub input_non_finite_dropped: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl GraspsFile {
    /// The grasps as [`Grasp`]s (scores dropped), in file order.
    pub fn to_grasps(&self) -> Vec<Grasp> {
        self.grasps.iter().map(record_to_grasp).collect()
    }
}

fn record_to_grasp(r: &GraspRecord) -> Grasp {
    let [w, x, y, z] = r.rotation;
    Grasp {
        pose: Isometry3::from_parts(
            Translation3::new(r.position[0], r.position[1], r.position[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        ),
        width: r.width,
    }
}

/// Reads and checks a grasps file: every element must have the documented fields, finite
/// values, a width > 0 and a rotation of unit norm (within 1e-3). Errors name the file and
/// the element, e.g. `grasps[3].rotation`.
pub fn read_grasps_json(path: &Path) -> Result<GraspsFile> {
    let text = std::fs::read_to_string(path).map_err(|source| GraspError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |message: String| GraspError::GraspsFile {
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
    let list = value
        .get("grasps")
        .and_then(Value::as_array)
        .ok_or_else(|| bad("expected an object with a `grasps` array".into()))?;
    let mut grasps = Vec::with_capacity(list.len());
    for (i, item) in list.iter().enumerate() {
        grasps.push(parse_record(item).map_err(|m| bad(format!("grasps[{i}].{m}")))?);
    }
    let mut rejected = BTreeMap::new();
    if let Some(r) = value.get("rejected") {
        let map = r
            .as_object()
            .ok_or_else(|| bad("`rejected`: expected an object of counts".into()))?;
        for (k, v) in map {
            let n = v
                .as_u64()
                .ok_or_else(|| bad(format!("rejected.{k}: expected a count, found {v}")))?;
            rejected.insert(k.clone(), n as usize);
        }
    }
    let input_non_finite_dropped = match value.get("input_non_finite_dropped") {
        None => 0,
        Some(v) => v.as_u64().ok_or_else(|| {
            bad(format!(
                "input_non_finite_dropped: expected a count, found {v}"
            ))
        })? as usize,
    };
    Ok(GraspsFile {
        grasps,
        rejected,
        input_non_finite_dropped,
    })
}

fn parse_record(item: &Value) -> std::result::Result<GraspRecord, String> {
    let numbers = |field: &str, n: usize| -> std::result::Result<Vec<f32>, String> {
        let arr = item
            .get(field)
            .and_then(Value::as_array)
            .filter(|a| a.len() == n)
            .ok_or_else(|| format!("{field}: expected an array of {n} numbers"))?;
        arr.iter()
            .map(|v| {
                v.as_f64()
                    .map(|x| x as f32)
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("{field}: expected finite numbers, found {v}"))
            })
            .collect()
    };
    let p = numbers("position", 3)?;
    let q = numbers("rotation", 4)?;
    let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(format!(
            "rotation: expected a unit quaternion [w, x, y, z], found norm {norm}"
        ));
    }
    let width = item
        .get("width")
        .and_then(Value::as_f64)
        .map(|w| w as f32)
        .filter(|w| w.is_finite() && *w > 0.0)
        .ok_or_else(|| "width: expected a finite length > 0 m".to_string())?;
    let score = match item.get("score") {
        None | Some(Value::Null) => None,
        Some(v) => Some(
            v.as_f64()
                .map(|s| s as f32)
                .filter(|s| s.is_finite())
                .ok_or_else(|| format!("score: expected a finite number or null, found {v}"))?,
        ),
    };
    Ok(GraspRecord {
        position: [p[0], p[1], p[2]],
        rotation: [q[0], q[1], q[2], q[3]],
        width,
        score,
    })
}

/// Writes a grasps file atomically (pretty-printed JSON).
pub fn write_grasps_json(path: &Path, file: &GraspsFile) -> Result<()> {
    let text = serde_json::to_string_pretty(file).map_err(|e| GraspError::GraspsFile {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    cloud::io::write_file_atomically(path, |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn round_trip_and_element_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.json");
        let g = Grasp::from_axes(
            Point3::new(0.1, -0.2, 0.3),
            Vector3::new(1.0, 2.0, -0.5),
            Vector3::new(0.0, 0.3, 1.0),
            0.05,
        )
        .unwrap();
        let file = GraspsFile {
            grasps: vec![
                GraspRecord::from_grasp(&g, Some(0.75)),
                GraspRecord::from_grasp(&g, None),
            ],
            rejected: BTreeMap::from([("collision".to_string(), 7)]),
            input_non_finite_dropped: 3,
        };
        write_grasps_json(&path, &file).unwrap();
        let back = read_grasps_json(&path).unwrap();
        assert_eq!(back, file);
        let h = back.to_grasps()[0];
        assert!((h.approach() - g.approach()).norm() < 1e-6);
        assert!((h.closing() - g.closing()).norm() < 1e-6);
        assert!((h.bottom() - g.bottom()).norm() < 1e-7);

        let cases = [
            (
                r#"{"grasps": [{"position": [0,0], "rotation": [1,0,0,0], "width": 0.01}]}"#,
                "grasps[0].position",
            ),
            (
                r#"{"grasps": [{"position": [0,0,0], "rotation": [2,0,0,0], "width": 0.01}]}"#,
                "grasps[0].rotation",
            ),
            (
                r#"{"grasps": [{"position": [0,0,0], "rotation": [1,0,0,0], "width": 0.01},
                            {"position": [0,0,0], "rotation": [1,0,0,0], "width": -1}]}"#,
                "grasps[1].width",
            ),
            (r#"{"grasp": []}"#, "`grasps` array"),
            (r#"{"grasps": [], "rejected": {"x": -1}}"#, "rejected.x"),
            ("{", "line 1"),
        ];
        for (text, want) in cases {
            std::fs::write(&path, text).unwrap();
            let e = read_grasps_json(&path).unwrap_err().to_string();
            assert!(e.contains("g.json") && e.contains(want), "{want}: {e}");
        }
    }
}
