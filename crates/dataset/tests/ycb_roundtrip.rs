//! A YCB-Video-layout fixture written by this crate (PNGs via `png`, meta via
//! matrw) reads back exactly through the reader (matfile), and bad files give
//! errors naming the field.

use dataset::DatasetError;
use dataset::ycb::{FrameMeta, GrayImage, YcbFrame, isometry_to_pose, read_meta};
use nalgebra::{Isometry3, Vector3};

fn fixture() -> YcbFrame {
    let (w, h) = (64u32, 48u32);
    let depth: Vec<u16> = (0..w * h)
        .map(|i| {
            if i % 7 == 0 {
                0
            } else {
                (5000 + i * 13) as u16
            }
        })
        .collect();
    let label: Vec<u8> = (0..w * h)
        .map(|i| [0u8, 3, 14, 21][(i % 4) as usize])
        .collect();
    let poses = [
        Isometry3::new(Vector3::new(0.1, -0.05, 0.8), Vector3::new(0.3, -1.2, 2.0)),
        Isometry3::new(Vector3::new(-0.2, 0.1, 1.1), Vector3::new(0.0, 0.0, 0.5)),
        Isometry3::new(Vector3::new(0.0, 0.0, 0.6), Vector3::new(3.0, 0.1, -0.2)),
    ];
    YcbFrame {
        depth: GrayImage {
            width: w,
            height: h,
            data: depth,
        },
        label: GrayImage {
            width: w,
            height: h,
            data: label,
        },
        meta: FrameMeta {
            cls_indexes: vec![3, 14, 21],
            poses: poses.iter().map(isometry_to_pose).collect(),
            intrinsic_matrix: [
                [1066.778, 0.0, 312.9869],
                [0.0, 1067.487, 241.3109],
                [0.0, 0.0, 1.0],
            ],
            factor_depth: 10000.0,
        },
    }
}

#[test]
fn written_fixture_reads_back_exactly_and_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let frame = fixture();
    frame.write(dir.path(), 42).unwrap();
    let back = YcbFrame::read(dir.path(), 42).unwrap();
    assert_eq!(back, frame);
    // Poses survive as isometries too.
    let iso = back.meta.camera_from_object(0).unwrap();
    assert!((iso.translation.vector - Vector3::new(0.1, -0.05, 0.8)).norm() < 1e-6);

    // Same content, same bytes: no timestamp leaks into the MAT header.
    let first = std::fs::read(dir.path().join("000042-meta.mat")).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1100));
    frame.write(dir.path(), 42).unwrap();
    assert_eq!(
        std::fs::read(dir.path().join("000042-meta.mat")).unwrap(),
        first
    );
    // Only the four frame files are left: no scratch directories.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
}

#[test]
fn single_object_meta_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let mut frame = fixture();
    frame.meta.cls_indexes.truncate(1);
    frame.meta.poses.truncate(1);
    let path = dir.path().join("x-meta.mat");
    dataset::ycb::write_meta(&path, &frame.meta).unwrap();
    assert_eq!(read_meta(&path).unwrap(), frame.meta);
}

#[test]
fn bad_files_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    // Not a rotation: the writer's read-back check refuses it, naming `poses`.
    let mut meta = fixture().meta;
    meta.poses[1][0][0] = 2.0;
    let err = dataset::ycb::write_meta(&dir.path().join("bad-meta.mat"), &meta).unwrap_err();
    assert!(
        matches!(&err, DatasetError::BadField { field, .. } if field == "poses"),
        "{err}"
    );

    let frame = fixture();
    frame.write(dir.path(), 1).unwrap();
    // Garbage meta.
    std::fs::write(dir.path().join("000001-meta.mat"), b"not a mat file").unwrap();
    let err = YcbFrame::read(dir.path(), 1).unwrap_err();
    assert!(matches!(err, DatasetError::Mat { .. }), "{err}");
    // Depth written as 8-bit: refused as the wrong pixel format.
    dataset::ycb::write_u8_png(&dir.path().join("000001-depth.png"), &frame.label).unwrap();
    let err = YcbFrame::read(dir.path(), 1).unwrap_err();
    assert!(err.to_string().contains("16"), "{err}");
    // Missing file: an I/O error naming it.
    let err = YcbFrame::read(dir.path(), 7).unwrap_err();
    assert!(err.to_string().contains("000007-depth.png"), "{err}");
}

/// Writes a MAT file with the given `(name, dims, values)` doubles via matrw.
fn write_raw_mat(path: &std::path::Path, vars: &[(&str, Vec<usize>, Vec<f64>)]) {
    let mut mat = matrw::MatFile::new();
    for (name, dims, values) in vars {
        let array =
            matrw::NumericArray::new(dims.clone(), matrw::MatlabType::F64(values.clone()), None)
                .unwrap();
        mat.insert(name, matrw::MatVariable::NumericArray(array));
    }
    matrw::save_matfile_v7(path.to_str().unwrap(), mat, true).unwrap();
}

#[test]
fn inconsistent_meta_fields_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m-meta.mat");
    let identity_pose = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5];
    let k = vec![1000.0, 0.0, 0.0, 0.0, 1000.0, 0.0, 320.0, 240.0, 1.0];
    let good = |cls: Vec<f64>, poses: (Vec<usize>, Vec<f64>), k: Vec<f64>, factor: Vec<f64>| {
        vec![
            ("cls_indexes", vec![cls.len(), 1], cls),
            ("poses", poses.0, poses.1),
            ("intrinsic_matrix", vec![3, 3], k),
            ("factor_depth", vec![1, 1], factor),
        ]
    };
    let field_of = |vars: &[(&str, Vec<usize>, Vec<f64>)]| {
        write_raw_mat(&path, vars);
        match read_meta(&path) {
            Err(DatasetError::BadField { field, .. }) => field,
            Err(DatasetError::MissingField { field, .. }) => format!("missing {field}"),
            other => panic!("expected a field error, got {other:?}"),
        }
    };
    // A valid single-object file (3×4 poses) reads.
    write_raw_mat(
        &path,
        &good(
            vec![5.0],
            (vec![3, 4], identity_pose.clone()),
            k.clone(),
            vec![10000.0],
        ),
    );
    let meta = read_meta(&path).unwrap();
    assert_eq!(meta.cls_indexes, vec![5]);
    assert_eq!(meta.poses[0][2][3], 0.5);
    assert_eq!(meta.intrinsic_matrix[0][2], 320.0);
    // Two classes, one pose.
    assert_eq!(
        field_of(&good(
            vec![5.0, 6.0],
            (vec![3, 4, 1], identity_pose.clone()),
            k.clone(),
            vec![1e4]
        )),
        "poses"
    );
    // A class index that is no label value.
    assert_eq!(
        field_of(&good(
            vec![5.5],
            (vec![3, 4], identity_pose.clone()),
            k.clone(),
            vec![1e4]
        )),
        "cls_indexes"
    );
    // Skewed camera matrix.
    let mut skew = k.clone();
    skew[3] = 2.0;
    assert_eq!(
        field_of(&good(
            vec![5.0],
            (vec![3, 4], identity_pose.clone()),
            skew,
            vec![1e4]
        )),
        "intrinsic_matrix"
    );
    // Zero depth factor.
    assert_eq!(
        field_of(&good(
            vec![5.0],
            (vec![3, 4], identity_pose.clone()),
            k.clone(),
            vec![0.0]
        )),
        "factor_depth"
    );
    // A missing variable.
    let mut vars = good(vec![5.0], (vec![3, 4], identity_pose), k, vec![1e4]);
    vars.remove(3);
    assert_eq!(field_of(&vars), "missing factor_depth");
}
