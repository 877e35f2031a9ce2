//! What a recorded trial ([`crate::simulate_grasp_recorded`]) writes into an
//! [`McapRecorder`], on the simulation's clock: step `n` of a trial that
//! starts at [`TrialRecording::start_ns`] is at `start_ns + n · dt`.
//!
//! - [`SCENE_TOPIC`] (`foxglove.SceneUpdate`), once at the trial's start:
//!   entity `table` (a box in [`WORLD_FRAME`]), entity `object` (its
//!   collider's triangles, in [`OBJECT_FRAME`]) and one entity per gripper
//!   body (its collision shapes' triangles, in `gripper/<first link>`); the
//!   object and gripper entities are frame-locked, so they move with their
//!   frames. Every trial re-sends them under the same ids, replacing the
//!   last trial's.
//! - [`TF_TOPIC`] (`foxglove.FrameTransforms`): the pose in [`WORLD_FRAME`]
//!   of the object and of every gripper body, at step 0, every
//!   [`TrialRecording::rate_hz`]-th of a second of simulated time, and at
//!   the trial's last step.
//! - [`GRASP_TOPIC`] (`foxglove.SceneUpdate`), at the start: the planned
//!   grasp in the world (where the hand frame is at the end of an
//!   unobstructed approach), drawn as [`McapRecorder::log_grasps`] does with
//!   the Robotiq 2F-85's 12.5 cm finger depth.
//! - [`TRIAL_TOPIC`] (`foxglove.SceneUpdate`), at the trial's last step: a
//!   text entity `trial` above the table saying how it ended.
//!
//! Recording reads the simulation and never writes it, so a recorded and an
//! unrecorded trial give the same report; unrecorded trials carry no
//! recording code but one `Option` test per step.

use foxglove::schemas::{Color, CubePrimitive, SceneEntity, TextPrimitive};
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::Isometry3;

use crate::error::{Result, SimError};
use crate::gripper::GripperModel;
use crate::object::SimObject;
use crate::record::{McapRecorder, shape_triangles, timestamp, to_pose};
use crate::scene::{Scene, TABLE_DEPTH_M, TABLE_HALF_EXTENT_M};
use crate::trial::{TrialConfig, TrialReport};

/// Scene entities: table, object and gripper meshes.
pub const SCENE_TOPIC: &str = "/sim/scene";
/// Poses of the object and the gripper bodies.
pub const TF_TOPIC: &str = "/tf";
/// The planned grasp of each trial.
pub const GRASP_TOPIC: &str = "/sim/grasp";
/// How each trial ended.
pub const TRIAL_TOPIC: &str = "/sim/trial";
/// The world frame (z up, table top at z = 0).
pub const WORLD_FRAME: &str = "world";
/// The object's own frame (the mesh's frame).
pub const OBJECT_FRAME: &str = "object";

/// Where on the recording's timeline a trial goes, and how densely.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRecording {
    /// Recording time of the trial's step 0, nanoseconds.
    pub start_ns: u64,
    /// Pose samples per second of simulated time (rounded to a whole
    /// number of steps; 60 at dt = 1/240 s is every 4th step).
    pub rate_hz: f32,
    /// Shown in the trial's outcome text, e.g. `trial 3`.
    pub label: String,
}

impl Default for TrialRecording {
    fn default() -> Self {
        TrialRecording {
            start_ns: 0,
            rate_hz: 60.0,
            label: "trial".into(),
        }
    }
}

impl TrialRecording {
    pub(crate) fn validate(&self) -> Result<()> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(SimError::invalid(
                "rate_hz",
                format!("{} must be a rate > 0 Hz", self.rate_hz),
            ));
        }
        Ok(())
    }

    /// Recording time of the trial's last step, nanoseconds.
    pub fn end_ns(&self, report: &TrialReport, config: &TrialConfig) -> u64 {
        self.start_ns + config.sim_time_ns(report.steps)
    }
}

const TABLE_COLOR: Color = Color {
    r: 0.55,
    g: 0.45,
    b: 0.35,
    a: 1.0,
};
const OBJECT_COLOR: Color = Color {
    r: 0.2,
    g: 0.55,
    b: 0.9,
    a: 1.0,
};
const GRIPPER_COLOR: Color = Color {
    r: 0.6,
    g: 0.6,
    b: 0.6,
    a: 1.0,
};

/// Records one trial's steps; errors are kept until [`StepRecorder::finish`]
/// (the trial loop has no error path), and nothing more is written after one.
pub(crate) struct StepRecorder<'r> {
    recorder: &'r mut McapRecorder,
    start_ns: u64,
    config: TrialConfig,
    stride: u32,
    label: String,
    /// `gripper/<first link>` per gripper body.
    frames: Vec<String>,
    last_logged: u32,
    error: Option<SimError>,
}

impl<'r> StepRecorder<'r> {
    /// Logs the scene, the planned grasp (`grasp_in_world`) and step 0.
    pub fn begin(
        recorder: &'r mut McapRecorder,
        options: &TrialRecording,
        config: &TrialConfig,
        scene: &Scene,
        object: &SimObject,
        gripper: &GripperModel,
        grasp_in_world: &Grasp,
    ) -> Result<StepRecorder<'r>> {
        let stride = ((1.0 / (options.rate_hz * config.dt_s)).round() as u32).max(1);
        let frames: Vec<String> = gripper
            .bodies
            .iter()
            .enumerate()
            .map(|(i, b)| match b.links.first() {
                Some(l) => format!("gripper/{l}"),
                None => format!("gripper/body{i}"),
            })
            .collect();
        let t = options.start_ns;
        let mut entities = vec![
            SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: WORLD_FRAME.into(),
                id: "table".into(),
                cubes: vec![CubePrimitive {
                    pose: Some(to_pose(&Isometry3::translation(
                        0.0,
                        0.0,
                        -TABLE_DEPTH_M / 2.0,
                    ))),
                    size: Some(foxglove::schemas::Vector3 {
                        x: 2.0 * TABLE_HALF_EXTENT_M as f64,
                        y: 2.0 * TABLE_HALF_EXTENT_M as f64,
                        z: TABLE_DEPTH_M as f64,
                    }),
                    color: Some(TABLE_COLOR),
                }],
                ..Default::default()
            },
            SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: OBJECT_FRAME.into(),
                id: "object".into(),
                frame_locked: true,
                triangles: shape_triangles(
                    object.shape.as_ref(),
                    &Isometry3::identity(),
                    OBJECT_COLOR,
                )
                .unwrap_or_default(),
                ..Default::default()
            },
        ];
        for (body, frame) in gripper.bodies.iter().zip(&frames) {
            let triangles = body
                .shapes
                .iter()
                .filter_map(|(pose, shape)| shape_triangles(shape.as_ref(), pose, GRIPPER_COLOR))
                .flatten()
                .collect();
            entities.push(SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: frame.clone(),
                id: frame.clone(),
                frame_locked: true,
                triangles,
                ..Default::default()
            });
        }
        recorder.log_scene(SCENE_TOPIC, t, entities)?;
        recorder.log_grasps(
            GRASP_TOPIC,
            t,
            std::slice::from_ref(grasp_in_world),
            &HandGeometry::ROBOTIQ_2F85,
            WORLD_FRAME,
        )?;
        let mut r = StepRecorder {
            recorder,
            start_ns: t,
            config: *config,
            stride,
            label: options.label.clone(),
            frames,
            last_logged: 0,
            error: None,
        };
        r.log_poses(scene, 0);
        match r.error.take() {
            Some(e) => Err(e),
            None => Ok(r),
        }
    }

    /// Called after step `step` (1-based) of the trial.
    pub fn after_step(&mut self, scene: &Scene, step: u32) {
        if step.is_multiple_of(self.stride) {
            self.log_poses(scene, step);
        }
    }

    /// Logs the last step's poses (unless just logged) and the outcome.
    pub fn finish(mut self, scene: &Scene, step: u32, report: &TrialReport) -> Result<()> {
        if self.last_logged != step {
            self.log_poses(scene, step);
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let t = self.time_ns(step);
        let text = format!(
            "{}: {} ({:?}, slip {:.1} mm)",
            self.label,
            if report.passed { "passed" } else { "failed" },
            report.outcome,
            report.max_slip_m * 1e3
        );
        let entity = SceneEntity {
            timestamp: Some(timestamp(t)),
            frame_id: WORLD_FRAME.into(),
            id: "trial".into(),
            texts: vec![TextPrimitive {
                pose: Some(to_pose(&Isometry3::translation(0.0, 0.0, 0.3))),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: Some(if report.passed {
                    Color {
                        r: 0.1,
                        g: 0.8,
                        b: 0.2,
                        a: 1.0,
                    }
                } else {
                    Color {
                        r: 0.9,
                        g: 0.1,
                        b: 0.1,
                        a: 1.0,
                    }
                }),
                text,
            }],
            ..Default::default()
        };
        self.recorder.log_scene(TRIAL_TOPIC, t, vec![entity])
    }

    fn time_ns(&self, step: u32) -> u64 {
        self.start_ns + self.config.sim_time_ns(step)
    }

    pub fn log_poses(&mut self, scene: &Scene, step: u32) {
        if self.error.is_some() {
            return;
        }
        let object =
            crate::convert::pose_from_rapier(scene.world.bodies[scene.object_body].position());
        let mut children: Vec<(&str, Isometry3<f32>)> = Vec::with_capacity(self.frames.len() + 1);
        children.push((OBJECT_FRAME, object));
        for (i, frame) in self.frames.iter().enumerate() {
            children.push((frame.as_str(), scene.body_pose(i)));
        }
        let finite = children.iter().all(|(_, p)| {
            p.translation.vector.iter().all(|c| c.is_finite())
                && p.rotation.coords.iter().all(|c| c.is_finite())
        });
        // A blown-up simulation (reported as Unstable) logs no garbage poses.
        if !finite {
            return;
        }
        let t = self.time_ns(step);
        if let Err(e) = self
            .recorder
            .log_frame_transforms(TF_TOPIC, t, WORLD_FRAME, &children)
        {
            self.error = Some(e);
        }
        self.last_logged = step;
    }
}
