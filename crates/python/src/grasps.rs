//! `propose_grasps` (GPG, ranked: `grasp_quality::GraspPlanner`) and `simulate_grasps`
//! (rapier trials: `grasp_sim::GraspTrials`).
//!
//! A grasp is GPG's: position = the palm centre between the finger bases (the hand frame's
//! origin), quaternion `(w, x, y, z)` of the hand frame (x approach, y closing), width the
//! opening between the fingers; metres, the cloud's frame. The same as `cargo xtask grasps
//! --json`.

use std::path::PathBuf;

use cloud::PointCloud;
use grasp_proposal::{GpgConfig, Grasp, HandGeometry, NormalOrientation, SupportPlane};
use grasp_quality::pointnetgpd::PointNetGpd;
use grasp_quality::{GraspPlanner, ObjectForQuality, Scorer};
use grasp_sim::{
    BuiltinGripper, GraspTrials, GripperModel, GripperPlanning, MAX_OBJECT_DIAGONAL_M,
    MIN_OBJECT_DIAGONAL_M,
};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{self, rows};
use crate::errors::{cloud_error, value_error};

/// Most GPG seed points one call takes (as `cargo xtask grasps --samples`).
const MAX_SAMPLES: usize = 100_000;

fn scorer(name: &str, mesh: Option<PathBuf>, checkpoint: Option<PathBuf>) -> PyResult<Scorer> {
    match (name, mesh, checkpoint) {
        ("none", None, None) => Ok(Scorer::None),
        ("analytic", None, None) => Ok(Scorer::Analytic),
        ("analytic", Some(path), None) => {
            let mesh = cloud::io::read_triangle_mesh(&path).map_err(cloud_error)?;
            let object = ObjectForQuality::new(&mesh)
                .map_err(|e| value_error(format!("mesh {}: {e}", path.display())))?;
            Ok(Scorer::AnalyticOnMesh(Box::new(object)))
        }
        ("pointnetgpd", None, Some(path)) => {
            let net = PointNetGpd::load(&path).map_err(|e| {
                value_error(format!(
                    "loading PointNetGPD checkpoint {}: {e}",
                    path.display()
                ))
            })?;
            Ok(Scorer::PointNetGpd(Box::new(net)))
        }
        ("pointnetgpd", _, None) => Err(PyValueError::new_err(
            "scorer=\"pointnetgpd\" needs checkpoint= (a PointNetGPD checkpoint)",
        )),
        ("analytic" | "none", _, Some(_)) => Err(PyValueError::new_err(
            "checkpoint= is for scorer=\"pointnetgpd\"",
        )),
        ("none" | "pointnetgpd", Some(_), _) => Err(PyValueError::new_err(
            "mesh= is for scorer=\"analytic\" (contacts on the mesh instead of the cloud)",
        )),
        (other, _, _) => Err(PyValueError::new_err(format!(
            "scorer: expected \"analytic\", \"pointnetgpd\" or \"none\", got {other:?}"
        ))),
    }
}

/// `gripper=`: a shipped gripper's planning model, as `cargo xtask grasps --gripper`.
fn gripper_planning(name: &str) -> PyResult<GripperPlanning> {
    let kind = BuiltinGripper::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "gripper: expected \"parallel\", \"three-finger\" or \"barrett\", got {name:?}"
        ))
    })?;
    GripperModel::builtin(kind)
        .and_then(|model| model.planning())
        .map_err(|e| value_error(format!("gripper {name:?}: {e}")))
}

/// GPG grasps on `points` (one object, metres), ranked best first; a dict of numpy arrays
/// that `transsc.propose_grasps` turns into a `Grasps`.
#[pyfunction]
#[pyo3(signature = (
    points, table=None, approach_cone=None, top=None, scorer="analytic", mesh=None,
    checkpoint=None, hand=None, viewpoint=None, samples=100, seed=0, threads=None,
    fill_below=None, gripper=None
))]
#[allow(clippy::too_many_arguments)]
pub fn propose_grasps<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    table: Option<[f32; 4]>,
    approach_cone: Option<f32>,
    top: Option<usize>,
    scorer: &str,
    mesh: Option<PathBuf>,
    checkpoint: Option<PathBuf>,
    hand: Option<PathBuf>,
    viewpoint: Option<[f32; 3]>,
    samples: usize,
    seed: u64,
    threads: Option<usize>,
    fill_below: Option<f32>,
    gripper: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let cloud = PointCloud::new(arrays::points(points, "points")?);
    if top == Some(0) {
        return Err(PyValueError::new_err(
            "top: expected at least 1 (or None for all)",
        ));
    }
    if samples == 0 || samples > MAX_SAMPLES {
        return Err(PyValueError::new_err(format!(
            "samples: expected 1 to {MAX_SAMPLES} GPG seed points, got {samples}"
        )));
    }
    if approach_cone.is_some() && table.is_none() {
        return Err(PyValueError::new_err("approach_cone= needs table="));
    }
    if fill_below.is_some() && table.is_none() {
        return Err(PyValueError::new_err("fill_below= needs table="));
    }
    let gripper = match gripper {
        Some(_) if hand.is_some() => {
            return Err(PyValueError::new_err(
                "gripper= plans with that gripper's own hand: give it or hand=, not both",
            ));
        }
        Some(_) if mesh.is_some() => {
            return Err(PyValueError::new_err(
                "gripper= reads each finger's contact on the cloud; mesh= scores one contact \
                 a side on the mesh: give one of them",
            ));
        }
        Some(name) => Some(gripper_planning(name)?),
        None => None,
    };
    let hand = match (&gripper, &hand) {
        (Some(g), _) => g.hand,
        (None, Some(path)) => HandGeometry::from_json_file(path).map_err(value_error)?,
        (None, None) => HandGeometry::default(),
    };
    let support = match table {
        Some(plane) => {
            let mut t = SupportPlane::from_coefficients(plane)
                .map_err(|e| value_error(format!("table: {e}")))?;
            if let Some(cone) = approach_cone {
                t.approach_cone_rad = cone;
            }
            t.validate()
                .map_err(|e| value_error(format!("table / approach_cone: {e}")))?;
            Some(t)
        }
        None => None,
    };
    let config = GpgConfig {
        support,
        num_samples: samples,
        normal_orientation: match viewpoint {
            Some(v) => NormalOrientation::TowardsViewpoint(v),
            None => NormalOrientation::AwayFromCentroid,
        },
        min_closing_height: gripper.as_ref().map_or(0.0, |g| g.min_closing_height),
        ..GpgConfig::default()
    };
    let scorer = match (self::scorer(scorer, mesh, checkpoint)?, gripper) {
        (Scorer::Analytic, Some(g)) => Scorer::AnalyticPerFinger(g.fingers),
        (other, _) => other,
    };
    let planned = py.detach(|| {
        let mut planner = GraspPlanner::new(hand).with_gpg(config).with_scorer(scorer);
        if let Some(step) = fill_below {
            planner = planner.with_fill_below(step);
        }
        if let Some(n) = threads {
            planner = planner.with_threads(n)?;
        }
        planner.plan(&cloud, seed)
    });
    let planned = planned.map_err(value_error)?;
    let keep = top
        .unwrap_or(usize::MAX)
        .min(planned.proposals.grasps.len());
    let grasps = &planned.proposals.grasps[..keep];
    let positions: Vec<f32> = grasps
        .iter()
        .flat_map(|g| {
            let t = g.pose.translation.vector;
            [t.x, t.y, t.z]
        })
        .collect();
    let quaternions: Vec<f32> = grasps.iter().flat_map(|g| g.rotation_wxyz()).collect();
    let widths: Vec<f32> = grasps.iter().map(|g| g.width).collect();
    let scores: Vec<f32> = planned.scores[..keep]
        .iter()
        .map(|s| s.unwrap_or(f32::NAN))
        .collect();
    let out = PyDict::new(py);
    out.set_item("positions", rows(py, positions, 3))?;
    out.set_item("quaternions", rows(py, quaternions, 4))?;
    out.set_item("widths", PyArray1::from_vec(py, widths))?;
    out.set_item("scores", PyArray1::from_vec(py, scores))?;
    out.set_item("rejected", planned.proposals.rejected.clone())?;
    out.set_item("candidates", planned.proposals.candidates)?;
    out.set_item("kept", planned.proposals.grasps.len())?;
    Ok(out)
}

/// Grasps from arrays: positions `(K, 3)`, quaternions `(K, 4)` as `(w, x, y, z)` of unit
/// norm (within 1e-3), widths `(K,)` > 0; errors name the row.
fn grasps_from_arrays(
    positions: &Bound<'_, PyAny>,
    quaternions: &Bound<'_, PyAny>,
    widths: &Bound<'_, PyAny>,
) -> PyResult<Vec<Grasp>> {
    let positions = arrays::matrix(positions, "positions", 3)?;
    let quaternions = arrays::matrix(quaternions, "quaternions", 4)?;
    let widths = arrays::vector(widths, "widths")?;
    let k = widths.len();
    if positions.len() != 3 * k || quaternions.len() != 4 * k {
        return Err(PyValueError::new_err(format!(
            "positions, quaternions and widths must describe as many grasps: {}, {} and {k}",
            positions.len() / 3,
            quaternions.len() / 4
        )));
    }
    (0..k)
        .map(|i| {
            let p = &positions[3 * i..3 * i + 3];
            let [w, x, y, z] = [
                quaternions[4 * i],
                quaternions[4 * i + 1],
                quaternions[4 * i + 2],
                quaternions[4 * i + 3],
            ];
            if !p.iter().all(|v| v.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "positions[{i}]: expected finite metres, got {p:?}"
                )));
            }
            let norm = (w * w + x * x + y * y + z * z).sqrt();
            // NaN fails this too.
            let unit = (norm - 1.0).abs() <= 1e-3;
            if !unit {
                return Err(PyValueError::new_err(format!(
                    "quaternions[{i}]: expected a unit quaternion (w, x, y, z), got norm {norm}"
                )));
            }
            if !(widths[i].is_finite() && widths[i] > 0.0) {
                return Err(PyValueError::new_err(format!(
                    "widths[{i}]: expected a finite opening > 0 m, got {}",
                    widths[i]
                )));
            }
            Ok(Grasp {
                pose: Isometry3::from_parts(
                    Translation3::new(p[0], p[1], p[2]),
                    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
                ),
                width: widths[i],
            })
        })
        .collect()
}

/// One rapier trial per grasp (approach, close, lift, shake, hold) of `gripper` on the mesh
/// at `mesh_path` (metres, the grasps' frame; it stands on a table under its lowest point).
/// Returns each trial's report as JSON text (`transsc.simulate_grasps` parses it).
#[pyfunction]
#[pyo3(signature = (mesh_path, positions, quaternions, widths, gripper="parallel", seed=0, threads=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_grasps(
    py: Python<'_>,
    mesh_path: PathBuf,
    positions: &Bound<'_, PyAny>,
    quaternions: &Bound<'_, PyAny>,
    widths: &Bound<'_, PyAny>,
    gripper: &str,
    seed: u64,
    threads: Option<usize>,
) -> PyResult<String> {
    let grasps = grasps_from_arrays(positions, quaternions, widths)?;
    let kind = BuiltinGripper::from_name(gripper).ok_or_else(|| {
        let names: Vec<&str> = BuiltinGripper::ALL.iter().map(|g| g.name()).collect();
        PyValueError::new_err(format!(
            "gripper: expected one of {}, got {gripper:?}",
            names.join(", ")
        ))
    })?;
    let mesh = py
        .detach(|| cloud::io::read_triangle_mesh(&mesh_path))
        .map_err(cloud_error)?;
    let diagonal = grasp_sim::object_diagonal_m(&mesh);
    if !(MIN_OBJECT_DIAGONAL_M..=MAX_OBJECT_DIAGONAL_M).contains(&diagonal) {
        return Err(PyValueError::new_err(format!(
            "{}: the mesh is {diagonal:.3e} m across; expected an object between {} m and {} m \
             in metres (scale a mesh in millimetres by 0.001)",
            mesh_path.display(),
            MIN_OBJECT_DIAGONAL_M,
            MAX_OBJECT_DIAGONAL_M
        )));
    }
    let reports = py.detach(|| {
        let mut trials = GraspTrials::new(GripperModel::builtin(kind)?, &mesh)?;
        if let Some(n) = threads {
            trials = trials.with_threads(n)?;
        }
        trials.run(&grasps, seed)
    });
    let reports = reports.map_err(|e| value_error(format!("{}: {e}", mesh_path.display())))?;
    serde_json::to_string(&reports).map_err(value_error)
}
