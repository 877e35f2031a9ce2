//! Trials per second: one parallel-jaw trial on a box (held to the end, the
//! slowest outcome), and a batch of 16 on rayon with every thread.
//!
//! `cargo bench -p transsc-grasp-sim -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use grasp_proposal::Grasp;
use grasp_sim::{
    BuiltinGripper, GripperModel, ObjectOptions, SimObject, TrialConfig, simulate_grasp,
    simulate_grasps,
};
use nalgebra::{Point3, Vector3};

fn box_object() -> SimObject {
    let mesh = cloud::TriangleMesh::cuboid([0.05, 0.05, 0.1]).expect("box mesh");
    let options = ObjectOptions {
        density_kg_m3: 800.0,
        ..ObjectOptions::default()
    };
    SimObject::from_mesh(&mesh, &options).expect("box object")
}

fn grasp(dy: f32) -> Grasp {
    Grasp::from_axes(
        Point3::new(-0.035, dy, 0.0),
        Vector3::x(),
        Vector3::y(),
        0.05,
    )
    .expect("grasp")
}

fn trials(c: &mut Criterion) {
    let object = box_object();
    let config = TrialConfig::default();
    let mut group = c.benchmark_group("trials");
    group.sample_size(10);
    for kind in BuiltinGripper::ALL {
        let hand = GripperModel::builtin(kind).expect("gripper");
        group.throughput(Throughput::Elements(1));
        group.bench_function(format!("{}_held", kind.name()), |b| {
            b.iter(|| simulate_grasp(&object, &grasp(0.0), &hand, &config).expect("trial"))
        });
    }
    let hand = GripperModel::builtin(BuiltinGripper::ParallelJaw).expect("gripper");
    let batch: Vec<Grasp> = (0..16).map(|i| grasp(0.002 * (i % 4) as f32)).collect();
    group.throughput(Throughput::Elements(batch.len() as u64));
    group.bench_function("parallel_batch16_rayon", |b| {
        b.iter(|| simulate_grasps(&object, &batch, &hand, &config, &|| {}))
    });
    group.finish();
}

criterion_group!(benches, trials);
criterion_main!(benches);
