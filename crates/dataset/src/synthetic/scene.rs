//! Synthetic table-top scenes and camera trajectories, written as YCB-Video
//! frames so synthetic and real data go through the same reader.
//!
//! World frame: metres, z up, the table top is the plane z = 0 centred on the
//! origin. A scene draws 3–6 objects ([`SceneConfig::objects`]) from an
//! [`ObjectCatalog`] (the procedural families, or mesh models such as YCB's),
//! each entry at most once so the label value (the entry's class index)
//! identifies the instance, as YCB-Video's class labels do.
//!
//! Placement is physical: each object is released from a seeded random pose
//! (uniform random orientation; its bounding sphere's centre uniform over the
//! table, or with probability [`STACK_PROBABILITY`] over an object released
//! before it; at a height where its bounding sphere clears the spheres of
//! earlier objects it overlaps in plan by [`DROP_CLEARANCE_M`]) and rapier
//! settles all of them together ([`crate::synthetic::physics`]), so objects
//! lie on their sides, lean on and stack over each other. Objects that fall
//! off the table are left out of the scene. The settled poses are the
//! objects' `world_from_object`.
//!
//! The camera moves on a circular arc around the table centre at a seeded
//! radius and height, always looking at the table centre with image up
//! towards world +z, as a hand-held sweep of a YCB-Video sequence.

use std::f32::consts::TAU;
use std::path::Path;
use std::sync::Arc;

use cloud::camera::{PinholeCamera, look_at};
use cloud::procedural::ProceduralObject;
use cloud::{FaceDiagonal, TriangleMesh};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d::shape::SharedShape;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{DatasetError, Result};
use crate::synthetic::models::{ObjectCatalog, ObjectSource, convex_hull_collider};
use crate::synthetic::physics::{
    DropObject, PhysicsConfig, bounding_sphere, settle_on_table, uniform_rotation,
};
use crate::synthetic::render::{LabeledMesh, RenderedView, render_labeled};
use crate::synthetic::sensor::SensorModel;
use crate::ycb::{FrameMeta, GrayImage, YcbFrame, isometry_to_pose};

/// Chance that an object is released over an earlier one rather than
/// anywhere over the table.
pub const STACK_PROBABILITY: f32 = 0.35;
/// Vertical gap between the bounding spheres of objects released one above
/// the other, metres.
pub const DROP_CLEARANCE_M: f32 = 0.01;

/// Parameters of scene generation; [`Default`] gives the documented values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// Objects per scene, drawn uniformly in this range, both ends capped at
    /// the catalogue's size; fewer remain if some fall off the table.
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
    /// Intrinsics of the rendering camera.
    pub camera: PinholeCamera,
    /// Rigid-body settling of the dropped objects.
    pub physics: PhysicsConfig,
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
            physics: PhysicsConfig::default(),
        }
    }
}

/// One object of a scene.
#[derive(Debug, Clone)]
pub struct SceneObject {
    /// The catalogue entry's name (procedural family or model directory).
    pub name: String,
    /// The procedural family, `None` for a mesh model.
    pub family: Option<ProceduralObject>,
    /// Seed of a procedural object's shape parameters (0 for mesh models,
    /// whose shape is fixed).
    pub shape_seed: u64,
    /// Label value and meta `cls_indexes` entry: the catalogue's class index.
    pub class_index: u32,
    /// The settled pose.
    pub world_from_object: Isometry3<f32>,
    /// Render mesh, object frame (shared with the catalogue for mesh models).
    pub mesh: Arc<TriangleMesh>,
    /// Collision shape used for settling, object frame.
    pub collider: SharedShape,
}

/// A generated scene: table, objects and camera trajectory.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The table's mesh, world frame; its top is at z = 0.
    pub table: TriangleMesh,
    /// The objects settled on it.
    pub objects: Vec<SceneObject>,
    /// `world_from_camera` of each frame.
    pub trajectory: Vec<Isometry3<f32>>,
    /// Intrinsics of the camera.
    pub camera: PinholeCamera,
    /// Steps the settling simulation ran, and whether it ended at rest (the
    /// alternative being the step cap).
    pub settle_steps: u32,
    /// Whether the settling ended at rest.
    pub at_rest: bool,
}

/// The class index procedural family `family` gets (its index in
/// [`ProceduralObject::ALL`] plus one).
pub fn procedural_class_index(family: ProceduralObject) -> u32 {
    ProceduralObject::ALL
        .iter()
        .position(|&f| f == family)
        .map_or(0, |i| i as u32 + 1)
}

/// An axis-aligned box mesh with its top face at z = 0, each face split along its
/// mixed diagonal as the table always was (rendered depth depends on the split).
fn table_mesh(sx: f32, sy: f32, thickness: f32) -> Result<TriangleMesh> {
    let (x, y) = (sx / 2.0, sy / 2.0);
    Ok(TriangleMesh::axis_aligned_box(
        Point3::new(-x, -y, -thickness),
        Point3::new(x, y, 0.0),
        FaceDiagonal::Mixed,
    )?)
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f32, f32)) -> f32 {
    lo + (hi - lo) * rng.random::<f32>()
}

/// Generates procedural scene `seed` (objects from
/// [`ObjectCatalog::procedural`]): the same seed and config give the same
/// scene.
pub fn generate_scene(config: &SceneConfig, seed: u64) -> Result<Scene> {
    generate_scene_from(&ObjectCatalog::procedural(), config, seed)
}

/// Generates scene `seed` with objects from `catalog`: the same catalogue,
/// seed and config give the same scene, bit for bit.
pub fn generate_scene_from(
    catalog: &ObjectCatalog,
    config: &SceneConfig,
    seed: u64,
) -> Result<Scene> {
    let (lo, hi) = config.objects;
    if lo == 0 || lo > hi || catalog.is_empty() {
        return Err(DatasetError::invalid(
            "objects",
            format!(
                "({lo}, {hi}) is not a range of at least one object, or the catalogue ({}) is empty",
                catalog.len()
            ),
        ));
    }
    // A catalogue smaller than the range (e.g. `--objects mug,can`) puts all of it in
    // every scene rather than refusing.
    let (lo, hi) = (lo.min(catalog.len()), hi.min(catalog.len()));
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
    let count = rng.random_range(lo..=hi).min(catalog.len());
    let mut entries: Vec<_> = catalog.entries().iter().collect();
    entries.shuffle(&mut rng);
    let (half_x, half_y) = (config.table_size_m.0 / 2.0, config.table_size_m.1 / 2.0);

    let mut objects = Vec::with_capacity(count);
    let mut drops = Vec::with_capacity(count);
    // Released bounding spheres: centre (world) and radius.
    let mut spheres: Vec<(Vector3<f32>, f32)> = Vec::with_capacity(count);
    for entry in entries.into_iter().take(count) {
        let shape_seed: u64 = rng.random();
        let (family, shape_seed, mesh, collider) = match &entry.source {
            ObjectSource::Procedural(f) => {
                let mesh = f.generate(shape_seed);
                let collider = convex_hull_collider(&mesh, Path::new(f.name()))?;
                (Some(*f), shape_seed, Arc::new(mesh), collider)
            }
            ObjectSource::Mesh(m) => (None, 0, m.mesh.clone(), m.collider.clone()),
        };
        // Every draw happens whatever the branch, so the stream stays aligned.
        let rotation = uniform_rotation([rng.random(), rng.random(), rng.random()]);
        let (u, v): (f32, f32) = (rng.random(), rng.random());
        let stack: f32 = rng.random();
        let over: usize = rng.random_range(0..spheres.len().max(1));
        let (ox, oy): (f32, f32) = (rng.random(), rng.random());
        let (centre, radius) = bounding_sphere(&collider);
        let (mx, my) = ((half_x - radius).max(0.0), (half_y - radius).max(0.0));
        let mut at = Vector3::new(mx * (2.0 * u - 1.0), my * (2.0 * v - 1.0), 0.0);
        if let Some((below, r_below)) = spheres.get(over).filter(|_| stack < STACK_PROBABILITY) {
            let reach = 0.5 * r_below;
            at.x = (below.x + reach * (2.0 * ox - 1.0)).clamp(-mx, mx);
            at.y = (below.y + reach * (2.0 * oy - 1.0)).clamp(-my, my);
        }
        at.z = radius + DROP_CLEARANCE_M;
        for (c, r) in &spheres {
            if (c.xy() - at.xy()).norm() < r + radius {
                at.z = at.z.max(c.z + r + radius + DROP_CLEARANCE_M);
            }
        }
        spheres.push((at, radius));
        let world_from_object =
            Isometry3::from_parts(Translation3::from(at - rotation * centre), rotation);
        drops.push(DropObject {
            collider: collider.clone(),
            world_from_object,
        });
        objects.push(SceneObject {
            name: entry.name.clone(),
            family,
            shape_seed,
            class_index: entry.class_index,
            world_from_object,
            mesh,
            collider,
        });
    }
    let settled = settle_on_table(config.table_size_m, &drops, &config.physics)?;
    let (settle_steps, at_rest) = (settled.steps, settled.at_rest);
    if settled.poses.iter().all(Option::is_none) {
        return Err(DatasetError::FellOffTable {
            table_size_m: config.table_size_m,
            objects: objects.iter().map(|o| o.name.clone()).collect(),
        });
    }
    let objects: Vec<SceneObject> = objects
        .into_iter()
        .zip(settled.poses)
        .filter_map(|(o, pose)| {
            pose.map(|world_from_object| SceneObject {
                world_from_object,
                ..o
            })
        })
        .collect();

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
        objects,
        trajectory,
        camera: config.camera,
        settle_steps,
        at_rest,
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
