//! Criterion benchmarks of dataset construction on a seeded procedural scene:
//! scene generation (rapier settling included), the labelled render, the
//! sensor model, and pair extraction of one frame (both variants), whose
//! time per frame gives pairs per second.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use dataset::pairs::{ModelLibrary, PairConfig, PairFrame, extract_pairs};
use dataset::synthetic::{SceneConfig, SensorModel, generate_scene};

fn dataset(c: &mut Criterion) {
    let config = SceneConfig {
        frames: 1,
        ..SceneConfig::default()
    };
    let mut group = c.benchmark_group("scene");
    group.sample_size(10);
    group.bench_function("generate_scene_settled", |b| {
        b.iter(|| generate_scene(&config, black_box(11)).unwrap())
    });
    group.finish();
    let scene = generate_scene(&config, 11).unwrap();
    let sensor = SensorModel::default();
    c.bench_function("render_labeled_640x480_scene", |b| {
        b.iter(|| scene.render(black_box(0)).unwrap())
    });
    let view = scene.render(0).unwrap();
    c.bench_function("sensor_model_640x480", |b| {
        b.iter(|| sensor.apply(black_box(&view), scene.camera.fx, 3).unwrap())
    });
    let frame = scene.frame(0, &sensor, 3).unwrap();
    let mut library = ModelLibrary::new();
    for o in &scene.objects {
        library
            .insert_mesh(o.class_index, &o.name, &o.mesh, 2048, 1)
            .unwrap();
    }
    let pairs = extract_pairs(
        &frame,
        &library,
        &PairConfig::default(),
        &[PairFrame::Canonical],
        "b",
        0,
        0,
    )
    .unwrap()
    .samples
    .len();
    let mut group = c.benchmark_group("extract_pairs");
    group.sample_size(10);
    group.bench_function(format!("frame_with_{pairs}_objects_both_variants"), |b| {
        b.iter(|| {
            extract_pairs(
                black_box(&frame),
                &library,
                &PairConfig::default(),
                &[PairFrame::Canonical, PairFrame::Camera],
                "b",
                0,
                0,
            )
            .unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, dataset);
criterion_main!(benches);
