//! Held-out single-object views for downstream evaluation (grasping): one
//! object dropped alone onto the table, seen once by the sensor model, its
//! partial cloud cut exactly as training pairs are ([`crate::pairs`]), with
//! everything a grasp experiment needs to put the true object back: its mesh,
//! its settled pose and the camera pose.
//!
//! Each view is its own scene ([`generate_scene_from`] with one object and a
//! one-frame trajectory), so views differ in how the object came to rest and
//! where the camera stands. A view whose partial keeps fewer than
//! [`PairConfig::min_visible_points`] points, or (by default) whose object runs
//! off the image ([`PairConfig::skip_off_image`]: a robot looking at an object
//! to grasp has it in frame), is drawn again with the next seed (up to
//! [`MAX_ATTEMPTS_PER_VIEW`] times per view).
//!
//! Frames: `world` has its origin at the table centre, z up, the table top at
//! z = 0; `camera` is OpenCV's (x right, y down, z forward); `object` is the
//! mesh's own frame. Metres.

use std::sync::Arc;

use cloud::TriangleMesh;
use nalgebra::{Isometry3, Point3};

use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, PairConfig, PairFrame, extract_pairs, sample_seed};
use crate::synthetic::scene::frame_seed;
use crate::synthetic::{ObjectCatalog, SceneConfig, SensorModel, generate_scene_from};

/// Draws per requested view before giving up on an object.
pub const MAX_ATTEMPTS_PER_VIEW: usize = 10;

/// How views are made; [`Default`] is the training data's scene, sensor and
/// pair settings with one object and one frame per scene, and objects running off
/// the image drawn again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewConfig {
    /// How the one-object scene is laid out.
    pub scene: SceneConfig,
    /// The depth-sensor model.
    pub sensor: SensorModel,
    /// How the partial and ground truth are cut.
    pub pair: PairConfig,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            scene: SceneConfig {
                objects: (1, 1),
                frames: 1,
                ..SceneConfig::default()
            },
            sensor: SensorModel::default(),
            pair: PairConfig {
                skip_off_image: true,
                ..PairConfig::default()
            },
        }
    }
}

/// One object seen once.
#[derive(Debug, Clone)]
pub struct ObjectView {
    /// Model name.
    pub object: String,
    /// Class index of the object.
    pub class_index: u32,
    /// Seed of the view's scene.
    pub scene_seed: u64,
    /// The true shape, object frame.
    pub mesh: Arc<TriangleMesh>,
    /// Where it came to rest.
    pub world_from_object: Isometry3<f32>,
    /// Pose of the camera, metres.
    pub world_from_camera: Isometry3<f32>,
    /// The partial cloud, camera frame, as training pairs cut it (outliers
    /// removed, resampled to [`PairConfig::points`]).
    pub partial_camera: Vec<Point3<f32>>,
    /// Ground-truth points ([`PairConfig::points`] FPS points of the mesh), object frame.
    pub complete_object: Vec<Point3<f32>>,
    /// Label pixels of the object with a depth value, of all its label pixels.
    pub depth_points: usize,
    /// All label pixels of the object.
    pub mask_pixels: usize,
}

impl ObjectView {
    /// Pose of the object in the camera frame, `world_from_camera⁻¹ · world_from_object`.
    pub fn camera_from_object(&self) -> Isometry3<f32> {
        self.world_from_camera.inverse() * self.world_from_object
    }

    /// The partial in the object frame (the paper's canonical alignment).
    pub fn partial_object(&self) -> Vec<Point3<f32>> {
        let object_from_camera = self.camera_from_object().inverse();
        self.partial_camera
            .iter()
            .map(|p| object_from_camera * p)
            .collect()
    }
}

/// `count` views of catalogue entry `name`, drawn from `seed`; the same
/// arguments give the same views, bit for bit.
pub fn render_object_views(
    catalog: &ObjectCatalog,
    name: &str,
    count: usize,
    config: &ViewConfig,
    seed: u64,
) -> Result<Vec<ObjectView>> {
    let single = catalog.select(&[name.to_string()])?;
    let scene_config = SceneConfig {
        objects: (1, 1),
        frames: 1,
        ..config.scene
    };
    let mut views = Vec::with_capacity(count);
    let mut attempt = 0u32;
    let mut fell_off = 0u32;
    while views.len() < count {
        if attempt as usize >= MAX_ATTEMPTS_PER_VIEW * count.max(1) {
            return Err(DatasetError::TooFewViews {
                object: name.to_string(),
                kept: views.len(),
                wanted: count,
                min_points: config.pair.min_visible_points,
                inside_image: config.pair.skip_off_image,
                draws: attempt,
                fell_off,
            });
        }
        let scene_seed = sample_seed(seed, name, attempt, 0);
        attempt += 1;
        // A lone object can still bounce off the table: draw again, and count it. An
        // object too large for the table falls off in every draw, and is then an object
        // no view can be kept of, as one the camera cannot see whole.
        let scene = match generate_scene_from(&single, &scene_config, scene_seed) {
            Ok(scene) => scene,
            Err(DatasetError::FellOffTable { .. }) => {
                fell_off += 1;
                continue;
            }
            Err(e) => return Err(e),
        };
        let Some(object) = scene.objects.first() else {
            continue;
        };
        let mut library = ModelLibrary::new();
        library.insert_mesh(
            object.class_index,
            &object.name,
            &object.mesh,
            config.pair.points,
            object.shape_seed,
        )?;
        let frame = scene.frame(0, &config.sensor, frame_seed(scene_seed, 0))?;
        let extraction = extract_pairs(
            &frame,
            &library,
            &config.pair,
            &[PairFrame::Camera],
            name,
            1,
            scene_seed,
        )?;
        let Some(sample) = extraction.samples.into_iter().next() else {
            continue;
        };
        let (_, complete) = library
            .get(object.class_index)
            .ok_or_else(|| DatasetError::invalid("views", "model missing from its library"))?;
        let partial_camera = sample
            .partial
            .iter()
            .map(|p| sample.normalization.undo_point(p))
            .collect();
        views.push(ObjectView {
            object: object.name.clone(),
            class_index: object.class_index,
            scene_seed,
            mesh: object.mesh.clone(),
            world_from_object: object.world_from_object,
            world_from_camera: scene.trajectory[0],
            partial_camera,
            complete_object: complete.to_vec(),
            depth_points: sample.depth_points,
            mask_pixels: sample.mask_pixels,
        });
    }
    Ok(views)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_are_deterministic_and_partials_lie_on_the_true_surface() {
        let catalog = ObjectCatalog::procedural();
        let config = ViewConfig::default();
        let a = render_object_views(&catalog, "box", 2, &config, 3).unwrap();
        let b = render_object_views(&catalog, "box", 2, &config, 3).unwrap();
        assert_eq!(a.len(), 2);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.partial_camera, y.partial_camera);
            assert_eq!(x.world_from_object, y.world_from_object);
        }
        assert_ne!(a[0].partial_camera, a[1].partial_camera);
        for view in &a {
            assert_eq!(view.partial_camera.len(), config.pair.points);
            // In the object frame the partial is on the mesh surface (sensor
            // noise is millimetres): compare against the dense ground truth.
            let tree = cloud::kdtree::KdTree::build(&view.complete_object);
            let partial = view.partial_object();
            let mut d: Vec<f32> = partial
                .iter()
                .map(|p| tree.nearest(p).map_or(f32::INFINITY, |(_, d2)| d2.sqrt()))
                .collect();
            d.sort_by(f32::total_cmp);
            let median = d[d.len() / 2];
            assert!(
                median < 0.01,
                "median distance to the true surface {median} m"
            );
            // The object rests on the table top.
            let lowest = view
                .mesh
                .vertices()
                .iter()
                .map(|v| (view.world_from_object * v).z)
                .fold(f32::INFINITY, f32::min);
            assert!(lowest.abs() < 0.01, "lowest point at z = {lowest}");
        }
    }

    /// How far (pixels) the true object's projection reaches outside the image.
    fn pixels_off_image(view: &ObjectView, camera: &cloud::camera::PinholeCamera) -> f32 {
        let camera_from_object = view.camera_from_object();
        let (w, h) = (camera.width as f32, camera.height as f32);
        view.complete_object
            .iter()
            .map(|p| {
                let (u, v) = camera.project(&(camera_from_object * p)).unwrap();
                (-u).max(u - w).max(-v).max(v - h).max(0.0)
            })
            .fold(0.0, f32::max)
    }

    #[test]
    fn default_views_hold_the_whole_object_in_the_image() {
        let catalog = ObjectCatalog::procedural();
        let config = ViewConfig::default();
        let camera = config.scene.camera;
        assert!(config.pair.skip_off_image);
        let inside = render_object_views(&catalog, "bottle", 8, &config, 5).unwrap();
        for view in &inside {
            // The truth projects into the object's silhouette, a pixel's rounding aside.
            let off = pixels_off_image(view, &camera);
            assert!(off <= 1.5, "the true object reaches {off} px off the image");
        }
        // Without the rule the same draws include objects cut by the image edge.
        let any = ViewConfig {
            pair: PairConfig::default(),
            ..config
        };
        let all = render_object_views(&catalog, "bottle", 8, &any, 5).unwrap();
        assert!(
            all.iter().any(|v| pixels_off_image(v, &camera) > 10.0),
            "no view of 8 ran off the image: the test shows nothing"
        );
    }

    #[test]
    fn an_unknown_object_is_named_in_the_error() {
        let e = render_object_views(
            &ObjectCatalog::procedural(),
            "teapot",
            1,
            &ViewConfig::default(),
            0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("teapot"), "{e}");
    }

    /// No view can keep more points than the sensor has pixels: every draw fails, and the
    /// error says which object, how many views of how many, and after how many draws.
    #[test]
    fn an_object_no_view_keeps_enough_points_of_is_a_typed_error() {
        let catalog = ObjectCatalog::procedural();
        let mut config = ViewConfig::default();
        config.pair.min_visible_points = usize::MAX;
        let e = render_object_views(&catalog, "box", 2, &config, 3).unwrap_err();
        match &e {
            DatasetError::TooFewViews {
                object,
                kept,
                wanted,
                inside_image,
                draws,
                ..
            } => {
                assert_eq!(
                    (object.as_str(), *kept, *wanted, *inside_image),
                    ("box", 0, 2, true)
                );
                assert_eq!(*draws as usize, 2 * MAX_ATTEMPTS_PER_VIEW);
            }
            other => panic!("expected TooFewViews, got {other}"),
        }
        let text = e.to_string();
        assert!(
            text.starts_with("box: only 0 of 2 views kept") && text.contains("inside the image"),
            "{text}"
        );
        assert!(!text.contains("fell off"), "{text}");
    }

    /// On a table smaller than the object, every draw falls off: the typed error counts
    /// them, and a scene setting no draw can satisfy still fails at once with its own error.
    #[test]
    fn an_object_that_falls_off_every_draw_is_a_typed_error() {
        let catalog = ObjectCatalog::procedural();
        let mut config = ViewConfig::default();
        config.scene.table_size_m = (0.01, 0.01);
        let e = render_object_views(&catalog, "box", 1, &config, 3).unwrap_err();
        let DatasetError::TooFewViews {
            kept,
            draws,
            fell_off,
            ..
        } = &e
        else {
            panic!("expected TooFewViews, got {e}");
        };
        assert_eq!((*kept, *draws as usize), (0, MAX_ATTEMPTS_PER_VIEW));
        assert_eq!(*fell_off, *draws);
        assert!(
            e.to_string().contains("10 of them fell off the table"),
            "{e}"
        );
        config.scene.table_size_m = (0.0, 0.6);
        let e = render_object_views(&catalog, "box", 1, &config, 3).unwrap_err();
        assert!(
            matches!(
                e,
                DatasetError::InvalidParameter {
                    name: "table_size_m",
                    ..
                }
            ),
            "{e}"
        );
    }
}
