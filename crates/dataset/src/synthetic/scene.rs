//! Procedural table-top scenes and camera trajectories, written as YCB-Video
//! frames so synthetic and real data go through the same reader.
//!
//! World frame: metres, z up, the table top is the plane z = 0 centred on the
//! origin. Objects are [`ProceduralObject`]s resting on the table (their frame
//! has the base at z = 0), each family at most once per scene so the label
//! value (family index + 1) identifies the instance, as YCB-Video's class
//! labels do. Placement is seeded rejection sampling of non-overlapping
//! bounding circles; objects stand upright with a random yaw. There is no
//! physics yet: objects never lean on or stack over each other (settling with
//! a rigid-body engine is a later step).
//!
//! The camera moves on a circular arc around the table centre at a seeded
//! radius and height, always looking at the table centre with image up
//! towards world +z, as a hand-held sweep of a YCB-Video sequence.

use std::f32::consts::TAU;
use std::path::Path;

use cloud::TriangleMesh;
use cloud::camera::{PinholeCamera, look_at};
use cloud::procedural::ProceduralObject;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{DatasetError, Result};
use crate::synthetic::render::{LabeledMesh, RenderedView, render_labeled};
use crate::synthetic::sensor::SensorModel;
use crate::ycb::{FrameMeta, GrayImage, YcbFrame, isometry_to_pose};

/// Gap kept between the bounding circles of neighbouring objects, metres.
pub const PLACEMENT_GAP_M: f32 = 0.01;
/// Placement attempts per object before the scene keeps fewer objects.
pub const PLACEMENT_ATTEMPTS: usize = 500;

/// Parameters of scene generation; [`Default`] gives the documented values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// Objects per scene, drawn uniformly in this range (at most 8 families).
    pub objects: (usize, usize),
    /// Table top extent along x and y, metres.
    pub table_size_m: (f32, f32),
    /// Table thickness, metres.
    pub table_thickness_m: f32,
    /// Frames of the camera trajectory.
    pub frames: u32,
    /// Horizontal distance of the camera from the table centre, metres.
    pub camera_radius_m: (f32, f32),
    /// Camera height above the table, metres.
    pub camera_height_m: (f32, f32),
    /// Azimuth swept by the trajectory, radians.
    pub sweep_rad: f32,
    pub camera: PinholeCamera,
}

impl Default for SceneConfig {
    fn default() -> Self {
        SceneConfig {
            objects: (3, 6),
            table_size_m: (0.9, 0.6),
            table_thickness_m: 0.03,
            frames: 50,
            camera_radius_m: (0.5, 0.8),
            camera_height_m: (0.35, 0.6),
            sweep_rad: 1.5,
            camera: PinholeCamera::ycb_video(),
        }
    }
}

/// One object of a scene.
#[derive(Debug, Clone)]
pub struct SceneObject {
    pub family: ProceduralObject,
    /// Seed of the object's shape parameters.
    pub shape_seed: u64,
    /// Label value and meta `cls_indexes` entry: family index + 1.
    pub class_index: u32,
    pub world_from_object: Isometry3<f32>,
    pub mesh: TriangleMesh,
}

/// A generated scene: table, objects and camera trajectory.
#[derive(Debug, Clone)]
pub struct Scene {
    pub table: TriangleMesh,
    pub objects: Vec<SceneObject>,
    /// `world_from_camera` of each frame.
    pub trajectory: Vec<Isometry3<f32>>,
    pub camera: PinholeCamera,
}

/// The class index procedural family `family` gets (its index in
/// [`ProceduralObject::ALL`] plus one).
pub fn procedural_class_index(family: ProceduralObject) -> u32 {
    ProceduralObject::ALL
        .iter()
        .position(|&f| f == family)
        .map_or(0, |i| i as u32 + 1)
}

/// An axis-aligned box mesh with its top face at z = 0.
fn table_mesh(sx: f32, sy: f32, thickness: f32) -> Result<TriangleMesh> {
    let (x, y, z) = (sx / 2.0, sy / 2.0, -thickness);
    let v = |i: u32| {
        Point3::new(
            if i & 1 == 0 { -x } else { x },
            if i & 2 == 0 { -y } else { y },
            if i & 4 == 0 { z } else { 0.0 },
        )
    };
    let vertices = (0..8).map(v).collect();
    let triangles = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    Ok(TriangleMesh::new(vertices, triangles)?)
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f32, f32)) -> f32 {
    lo + (hi - lo) * rng.random::<f32>()
}

/// Generates scene `seed`: the same seed and config give the same scene.
pub fn generate_scene(config: &SceneConfig, seed: u64) -> Result<Scene> {
    let (lo, hi) = config.objects;
    if lo == 0 || lo > hi || hi > ProceduralObject::ALL.len() {
        return Err(DatasetError::invalid(
            "objects",
            format!(
                "({lo}, {hi}) is not a range within 1..={}",
                ProceduralObject::ALL.len()
            ),
        ));
    }
    if config.frames == 0 {
        return Err(DatasetError::invalid("frames", "must be at least 1"));
    }
    for (name, (a, b)) in [
        ("table_size_m", config.table_size_m),
        ("camera_radius_m", config.camera_radius_m),
        ("camera_height_m", config.camera_height_m),
    ] {
        if !(a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0) {
            return Err(DatasetError::invalid(
                name,
                format!("({a}, {b}) must be positive"),
            ));
        }
    }
    config.camera.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let count = rng.random_range(lo..=hi);
    let mut families = ProceduralObject::ALL.to_vec();
    families.shuffle(&mut rng);
    let (half_x, half_y) = (config.table_size_m.0 / 2.0, config.table_size_m.1 / 2.0);

    let mut objects: Vec<(SceneObject, f32)> = Vec::new();
    for &family in families.iter().take(count) {
        let shape_seed: u64 = rng.random();
        let mesh = family.generate(shape_seed);
        let radius = mesh
            .vertices()
            .iter()
            .map(|p| p.x.hypot(p.y))
            .fold(0.0f32, f32::max);
        let yaw = TAU * rng.random::<f32>();
        let mut placed = None;
        for _ in 0..PLACEMENT_ATTEMPTS {
            let (mx, my) = (half_x - radius, half_y - radius);
            if mx <= 0.0 || my <= 0.0 {
                break;
            }
            let x = uniform(&mut rng, (-mx, mx));
            let y = uniform(&mut rng, (-my, my));
            let free = objects.iter().all(|(o, r)| {
                let t = o.world_from_object.translation.vector;
                (t.x - x).hypot(t.y - y) > r + radius + PLACEMENT_GAP_M
            });
            if free {
                placed = Some((x, y));
                break;
            }
        }
        let Some((x, y)) = placed else {
            continue;
        };
        let world_from_object = Isometry3::from_parts(
            Translation3::new(x, y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        objects.push((
            SceneObject {
                family,
                shape_seed,
                class_index: procedural_class_index(family),
                world_from_object,
                mesh,
            },
            radius,
        ));
    }
    if objects.is_empty() {
        return Err(DatasetError::invalid(
            "table_size_m",
            "no object fits on the table",
        ));
    }

    let radius = uniform(&mut rng, config.camera_radius_m);
    let height = uniform(&mut rng, config.camera_height_m);
    let start = TAU * rng.random::<f32>();
    let target = Point3::origin();
    let trajectory = (0..config.frames)
        .map(|i| {
            let s = if config.frames > 1 {
                i as f32 / (config.frames - 1) as f32
            } else {
                0.0
            };
            let azimuth = start + config.sweep_rad * s;
            let eye = Point3::new(radius * azimuth.cos(), radius * azimuth.sin(), height);
            Ok(look_at(&eye, &target, &Vector3::z())?)
        })
        .collect::<Result<Vec<_>>>()?;

    Ok(Scene {
        table: table_mesh(
            config.table_size_m.0,
            config.table_size_m.1,
            config.table_thickness_m,
        )?,
        objects: objects.into_iter().map(|(o, _)| o).collect(),
        trajectory,
        camera: config.camera,
    })
}

impl Scene {
    /// Ideal render of frame `i` (table label 0, objects their class index).
    pub fn render(&self, i: usize) -> Result<RenderedView> {
        let world_from_camera = self.trajectory.get(i).ok_or_else(|| {
            DatasetError::invalid("frame", format!("{i} ≥ {} frames", self.trajectory.len()))
        })?;
        let mut meshes = vec![LabeledMesh {
            mesh: &self.table,
            world_from_object: Isometry3::identity(),
            label: 0,
        }];
        meshes.extend(self.objects.iter().map(|o| LabeledMesh {
            mesh: &o.mesh,
            world_from_object: o.world_from_object,
            label: o.class_index as u8,
        }));
        render_labeled(&meshes, &self.camera, world_from_camera)
    }

    /// Frame `i` as YCB-Video data: the sensor's depth, the ideal labels, the
    /// poses (`camera_from_object`) of every object and the intrinsics.
    pub fn frame(&self, i: usize, sensor: &SensorModel, seed: u64) -> Result<YcbFrame> {
        let view = self.render(i)?;
        let depth = sensor.apply(&view, self.camera.fx, seed)?;
        let camera_from_world = self.trajectory[i].inverse();
        let c = &self.camera;
        Ok(YcbFrame {
            depth,
            label: GrayImage {
                width: view.width,
                height: view.height,
                data: view.label,
            },
            meta: FrameMeta {
                cls_indexes: self.objects.iter().map(|o| o.class_index).collect(),
                poses: self
                    .objects
                    .iter()
                    .map(|o| isometry_to_pose(&(camera_from_world * o.world_from_object)))
                    .collect(),
                intrinsic_matrix: [
                    [c.fx as f64, 0.0, c.cx as f64],
                    [0.0, c.fy as f64, c.cy as f64],
                    [0.0, 0.0, 1.0],
                ],
                factor_depth: sensor.factor_depth,
            },
        })
    }

    /// Writes every frame of the trajectory into `scene_dir` (created if
    /// needed) in the YCB-Video layout; frame `i` is file `i + 1` (`000001`),
    /// as YCB-Video numbers its frames, and its sensor seed is derived from
    /// `seed` and `i`.
    pub fn write(&self, scene_dir: &Path, sensor: &SensorModel, seed: u64) -> Result<()> {
        std::fs::create_dir_all(scene_dir).map_err(|e| DatasetError::io(scene_dir, e))?;
        for i in 0..self.trajectory.len() {
            let frame = self.frame(i, sensor, frame_seed(seed, i))?;
            frame.write(scene_dir, i as u32 + 1)?;
        }
        Ok(())
    }
}

/// The sensor seed of frame `i` of a scene with seed `seed`.
pub fn frame_seed(seed: u64, i: usize) -> u64 {
    crate::pairs::sample_seed(seed, "sensor", i as u32, 0)
}
