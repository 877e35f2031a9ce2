//! Synthetic YCB-Video-like data: table-top scenes of procedural objects or
//! mesh models settled by rigid-body physics, a labelled z-buffer renderer
//! and a depth-sensor model, producing frames in the YCB-Video layout
//! ([`crate::ycb`]) so they go through the same reader as real data.

pub mod models;
pub mod physics;
pub mod render;
pub mod scene;
pub mod sensor;

pub use models::{CatalogEntry, MeshModel, ObjectCatalog, ObjectSource};
pub use physics::{PhysicsConfig, Settled, settle_on_table};
pub use render::{LabeledMesh, RenderedView, render_labeled};
pub use scene::{
    Scene, SceneConfig, SceneObject, generate_scene, generate_scene_from, procedural_class_index,
};
pub use sensor::SensorModel;
