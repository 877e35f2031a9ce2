//! Synthetic YCB-Video-like data: procedural table-top scenes, a labelled
//! z-buffer renderer and a depth-sensor model, producing frames in the
//! YCB-Video layout ([`crate::ycb`]) so they go through the same reader as
//! real data.

pub mod render;
pub mod scene;
pub mod sensor;

pub use render::{LabeledMesh, RenderedView, render_labeled};
pub use scene::{Scene, SceneConfig, SceneObject, generate_scene, procedural_class_index};
pub use sensor::SensorModel;
