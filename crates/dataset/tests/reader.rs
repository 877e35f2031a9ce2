//! `dataset::reader` against datasets written by hand: every row read back equals the row
//! written, whatever the cache size; splits and orders; errors name the file and field.

use std::path::Path;

use dataset::DatasetError;
use dataset::build::SampleRecord;
use dataset::reader::{DatasetReader, Half, epoch_order};
use dataset::shards::write_cloud_batch_npy;
use nalgebra::Point3;

const POINTS: usize = 5;

fn record(object: &str, split: &str, shard: &str, index: usize) -> SampleRecord {
    SampleRecord {
        object: object.into(),
        class_index: 0,
        split: split.into(),
        scene: shard.into(),
        frame: 1,
        frame_variant: "camera".into(),
        shard: shard.into(),
        index,
        center: [0.1, 0.2, 0.3],
        scale: 0.05,
        camera_from_object: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
        visible_fraction: None,
        mask_pixels: 0,
        depth_points: 0,
        kept_points: POINTS,
        seed: 0,
        schema_version: 1,
    }
}

/// A distinct value for every (shard, row, half, point, axis).
fn value(shard: usize, row: usize, half: usize, point: usize, axis: usize) -> f32 {
    (shard * 10000 + row * 100 + half * 50 + point * 3 + axis) as f32 * 1e-4
}

fn cloud(shard: usize, row: usize, half: usize) -> Vec<Point3<f32>> {
    (0..POINTS)
        .map(|p| {
            Point3::new(
                value(shard, row, half, p, 0),
                value(shard, row, half, p, 1),
                value(shard, row, half, p, 2),
            )
        })
        .collect()
}

/// Three shards of 2, 3 and 1 rows; shard 2 is the test split.
fn write_dataset(dir: &Path) -> Vec<SampleRecord> {
    std::fs::create_dir_all(dir.join("shards")).unwrap();
    let rows = [2usize, 3, 1];
    let objects = ["mug", "bowl", "mug"];
    let mut samples = Vec::new();
    for (s, &n) in rows.iter().enumerate() {
        let name = format!("{s:04}");
        for (half, suffix) in ["partial", "complete"].iter().enumerate() {
            let clouds: Vec<Vec<Point3<f32>>> = (0..n).map(|r| cloud(s, r, half)).collect();
            let refs: Vec<&[Point3<f32>]> = clouds.iter().map(Vec::as_slice).collect();
            write_cloud_batch_npy(&dir.join(format!("shards/{name}-{suffix}.npy")), &refs).unwrap();
        }
        let split = if s == 2 { "test" } else { "train" };
        for r in 0..n {
            samples.push(record(objects[(s + r) % 3], split, &name, r));
        }
    }
    write_manifest(
        dir,
        &serde_json::json!({ "points": POINTS, "samples": samples }),
    );
    samples
}

fn write_manifest(dir: &Path, value: &serde_json::Value) {
    std::fs::write(dir.join("manifest.json"), value.to_string()).unwrap();
}

fn flat(points: &[Point3<f32>]) -> Vec<f32> {
    points.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

#[test]
fn every_row_reads_back_as_written_with_any_cache_size() {
    let dir = tempfile::tempdir().unwrap();
    let samples = write_dataset(dir.path());
    for capacity in [1, 2, 8] {
        let mut reader = DatasetReader::with_capacity(dir.path(), capacity).unwrap();
        assert_eq!(reader.samples(), samples.as_slice());
        assert_eq!(reader.points(), POINTS);
        // Alternate shards so a small cache must evict and reopen.
        let order = [0usize, 5, 2, 1, 4, 3, 0];
        for &i in &order {
            let s: usize = samples[i].shard.parse().unwrap();
            let r = samples[i].index;
            assert_eq!(
                reader.read_cloud(i, Half::Partial).unwrap(),
                flat(&cloud(s, r, 0))
            );
            assert_eq!(
                reader.read_cloud(i, Half::Complete).unwrap(),
                flat(&cloud(s, r, 1))
            );
            assert!(reader.open_shards() <= capacity);
        }
        let b = reader.batch(&[3, 0]).unwrap();
        assert_eq!(
            (b.batch, b.points, b.samples.clone()),
            (2, POINTS, vec![3, 0])
        );
        let mut want = flat(&cloud(1, 1, 0));
        want.extend(flat(&cloud(0, 0, 0)));
        assert_eq!(b.partial, want);
    }
}

#[test]
fn splits_and_objects_follow_the_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let samples = write_dataset(dir.path());
    let reader = DatasetReader::open(dir.path()).unwrap();
    assert_eq!(reader.split("train"), vec![0, 1, 2, 3, 4]);
    assert_eq!(reader.split("test"), vec![5]);
    let mugs = reader.split_object("train", "mug");
    let brute: Vec<usize> = (0..samples.len())
        .filter(|&i| samples[i].split == "train" && samples[i].object == "mug")
        .collect();
    assert_eq!(mugs, brute);
    assert_eq!(
        reader.objects("train"),
        vec!["bowl".to_string(), "mug".to_string()]
    );
}

#[test]
fn epoch_order_is_a_seeded_permutation() {
    let items: Vec<usize> = (10..60).collect();
    let a = epoch_order(&items, 3, 0);
    let mut sorted = a.clone();
    sorted.sort();
    assert_eq!(sorted, items);
    assert_eq!(a, epoch_order(&items, 3, 0));
    assert_ne!(a, epoch_order(&items, 3, 1));
    assert_ne!(a, epoch_order(&items, 4, 0));
    assert_ne!(a, items);
}

fn open_err(dir: &Path) -> DatasetError {
    DatasetReader::open(dir).unwrap_err()
}

#[test]
fn manifest_errors_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let e = open_err(dir.path());
    assert!(
        matches!(&e, DatasetError::Io { path, .. } if path.ends_with("manifest.json")),
        "{e}"
    );

    write_manifest(dir.path(), &serde_json::json!({ "points": 5 }));
    let e = open_err(dir.path());
    assert!(
        matches!(&e, DatasetError::MissingField { field, .. } if field == "samples"),
        "{e}"
    );

    write_manifest(dir.path(), &serde_json::json!({ "samples": [] }));
    assert!(open_err(dir.path()).to_string().contains("`points`"));

    write_manifest(
        dir.path(),
        &serde_json::json!({ "points": 5, "samples": [{"object": 1}] }),
    );
    let e = open_err(dir.path()).to_string();
    assert!(
        e.contains("manifest.json") && e.contains("samples[0]"),
        "{e}"
    );

    let mut bad = serde_json::to_value(record("mug", "train", "../x", 0)).unwrap();
    bad["shard"] = "../etc".into();
    write_manifest(
        dir.path(),
        &serde_json::json!({ "points": 5, "samples": [bad] }),
    );
    assert!(
        open_err(dir.path())
            .to_string()
            .contains("samples[0].shard")
    );
}

#[test]
fn shard_errors_name_the_file_and_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    write_dataset(dir.path());
    let partial = dir.path().join("shards/0001-partial.npy");
    let bytes = std::fs::read(&partial).unwrap();

    // Truncated data.
    std::fs::write(&partial, &bytes[..bytes.len() - 7]).unwrap();
    let mut reader = DatasetReader::open(dir.path()).unwrap();
    let e = reader.read_cloud(2, Half::Partial).unwrap_err().to_string();
    assert!(
        e.contains("0001-partial.npy") && e.contains("truncated"),
        "{e}"
    );
    // The other half of the same sample is intact.
    assert!(reader.read_cloud(2, Half::Complete).is_ok());

    // A non-finite coordinate: row 1, point 2.
    let mut nan = bytes.clone();
    let at = nan.len() - (3 - 1) * POINTS * 12 + 2 * 12 + 4;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&partial, &nan).unwrap();
    let mut reader = DatasetReader::open(dir.path()).unwrap();
    let e = reader.read_cloud(3, Half::Partial).unwrap_err().to_string();
    assert!(
        e.contains("0001-partial.npy") && e.contains("row 1, point 2"),
        "{e}"
    );

    // Not an NPY file.
    std::fs::write(&partial, b"hello world, not numpy").unwrap();
    let mut reader = DatasetReader::open(dir.path()).unwrap();
    let e = reader.read_cloud(2, Half::Partial).unwrap_err().to_string();
    assert!(e.contains("0001-partial.npy") && e.contains("magic"), "{e}");

    // A row the shard does not have.
    std::fs::write(&partial, &bytes).unwrap();
    let mut samples: Vec<SampleRecord> =
        DatasetReader::open(dir.path()).unwrap().samples().to_vec();
    samples[2].index = 9;
    write_manifest(
        dir.path(),
        &serde_json::json!({ "points": POINTS, "samples": samples }),
    );
    let mut reader = DatasetReader::open(dir.path()).unwrap();
    let e = reader.read_cloud(2, Half::Partial).unwrap_err().to_string();
    assert!(e.contains("0001-partial.npy") && e.contains("row 9"), "{e}");

    // The manifest's point count disagrees with the shard's shape.
    write_manifest(
        dir.path(),
        &serde_json::json!({ "points": 7, "samples": samples }),
    );
    let mut reader = DatasetReader::open(dir.path()).unwrap();
    let e = reader.read_cloud(0, Half::Partial).unwrap_err().to_string();
    assert!(
        e.contains("0000-partial.npy") && e.contains("7 points"),
        "{e}"
    );
}
