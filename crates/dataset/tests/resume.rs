//! Resuming is safe: a build of other parameters is refused by name (`--seed`, `--objects`,
//! `--frames`, ...), `force` rebuilds it, a shard damaged after it was written is built again,
//! directories without a parameter record are judged by their manifest, and the temporary
//! files of a killed run are removed. The regression cases of "no silently wrong result".

mod common;

use std::path::Path;

use common::snapshot;

use dataset::build::{BUILD_PARAMS_FILE, BuildConfig, BuildOptions, Source, build_dataset_with};
use dataset::pairs::{PairConfig, PairFrame};
use dataset::synthetic::{SceneConfig, SensorModel};
use dataset::{DatasetError, merge::merge_pieces};

fn config(out: &Path) -> BuildConfig {
    BuildConfig {
        out: out.to_path_buf(),
        source: Source::Procedural,
        scenes: 2,
        every: 5,
        variants: vec![PairFrame::Camera],
        seed: 0,
        pair: PairConfig::default(),
        scene: SceneConfig {
            frames: 6,
            ..SceneConfig::default()
        },
        sensor: SensorModel::default(),
        objects: Vec::new(),
        jobs: 2,
    }
}

fn build(c: &BuildConfig) -> Result<dataset::build::BuildReport, DatasetError> {
    build_dataset_with(c, &BuildOptions::default(), &|| {})
}

#[test]
fn other_parameters_are_refused_by_name_and_force_rebuilds() {
    let out = tempfile::tempdir().unwrap();
    let c = config(out.path());
    build(&c).unwrap();
    let before = snapshot(out.path());
    assert!(before.contains_key(BUILD_PARAMS_FILE));

    // The three cases of the issue, each named with both values; nothing is touched.
    let cases: [(&str, &str, &str, BuildConfig); 3] = [
        (
            "--seed",
            "0",
            "5",
            BuildConfig {
                seed: 5,
                ..c.clone()
            },
        ),
        (
            "--objects",
            "[]",
            "[\"box\",\"can\"]",
            BuildConfig {
                objects: vec!["box".into(), "can".into()],
                ..c.clone()
            },
        ),
        (
            "--frames",
            "6",
            "10",
            BuildConfig {
                scene: SceneConfig {
                    frames: 10,
                    ..c.scene
                },
                ..c.clone()
            },
        ),
    ];
    for (flag, was, now, other) in &cases {
        let e = build(other).unwrap_err();
        let DatasetError::ResumeMismatch {
            key,
            recorded,
            requested,
            ..
        } = &e
        else {
            panic!("{flag}: {e}");
        };
        assert_eq!(
            (key.as_str(), recorded.as_str(), requested.as_str()),
            (*flag, *was, *now)
        );
        assert!(e.to_string().contains("(`force`)"), "{e}");
        assert_eq!(snapshot(out.path()), before, "{flag} changed the directory");
    }

    // The job count and the piece change no byte, so they are not parameters.
    build(&BuildConfig {
        jobs: 1,
        ..c.clone()
    })
    .unwrap();

    // force: the old build goes, the new one equals a fresh build of seed 5 byte for byte;
    // a file of the user's own stays.
    std::fs::write(out.path().join("notes.txt"), "mine").unwrap();
    let seed5 = BuildConfig {
        seed: 5,
        ..c.clone()
    };
    let forced = BuildOptions {
        force: true,
        ..BuildOptions::default()
    };
    build_dataset_with(&seed5, &forced, &|| {}).unwrap();
    let fresh = tempfile::tempdir().unwrap();
    build(&BuildConfig {
        out: fresh.path().to_path_buf(),
        ..seed5
    })
    .unwrap();
    let mut got = snapshot(out.path());
    assert_eq!(got.remove("notes.txt").as_deref(), Some(&b"mine"[..]));
    let want = snapshot(fresh.path());
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>()
    );
    assert!(got == want, "forced rebuild differs from a fresh one");
}

#[test]
fn a_damaged_shard_is_built_again_and_temp_files_of_a_killed_run_go() {
    let out = tempfile::tempdir().unwrap();
    let c = config(out.path());
    build(&c).unwrap();
    let whole = snapshot(out.path());

    // Truncated after the build (its record still there), and one with a flipped byte.
    let shards = out.path().join("shards");
    let partial = shards.join("0000-partial.npy");
    let bytes = std::fs::read(&partial).unwrap();
    std::fs::write(&partial, &bytes[..bytes.len() - 12]).unwrap();
    let complete = shards.join("0001-complete.npy");
    let mut flipped = std::fs::read(&complete).unwrap();
    let last = flipped.len() - 1;
    flipped[last] ^= 0x40;
    std::fs::write(&complete, &flipped).unwrap();
    // What a kill -9 leaves: our pid-named temp file of a process that is gone.
    let stale = shards.join(format!(".0000-partial.npy.{}.0.tmp", u32::MAX));
    std::fs::write(&stale, b"half a shard").unwrap();

    let report = build(&c).unwrap();
    // Shards and the JSON beside them share one mode (shards used to be 0600).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&partial), mode(&shards.join("0000.json")));
        assert_eq!(mode(&complete), mode(&out.path().join("manifest.json")));
    }
    let repaired: Vec<&str> = report.repaired.iter().map(|r| r.shard.as_str()).collect();
    assert_eq!(repaired, ["0000", "0001"]);
    assert!(
        report.repaired[0].reason.contains("CRC-32"),
        "{:?}",
        report.repaired
    );
    assert_eq!((report.shards_built, report.shards_skipped), (2, 0));
    assert!(!stale.exists());
    assert_eq!(snapshot(out.path()), whole);

    // A record written before checksums were kept: checked by size against its header.
    let record_path = shards.join("0000.json");
    let mut record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&record_path).unwrap()).unwrap();
    record.as_object_mut().unwrap().remove("files");
    std::fs::write(&record_path, serde_json::to_vec(&record).unwrap()).unwrap();
    let report = build(&c).unwrap();
    assert_eq!((report.shards_built, report.shards_skipped), (0, 2));
    std::fs::write(&partial, &bytes[..bytes.len() - 12]).unwrap();
    let report = build(&c).unwrap();
    assert_eq!(report.repaired.len(), 1);
    let reason = &report.repaired[0].reason;
    assert!(
        reason.contains("0000-partial.npy") && reason.contains("truncated"),
        "{reason}"
    );
    assert_eq!(snapshot(out.path()), whole);
}

#[test]
fn directories_without_a_parameter_record_are_judged_by_their_manifest() {
    let out = tempfile::tempdir().unwrap();
    let c = config(out.path());
    build(&c).unwrap();
    // As an older version left it: no build-params.json.
    std::fs::remove_file(out.path().join(BUILD_PARAMS_FILE)).unwrap();
    let e = build(&BuildConfig {
        seed: 5,
        ..c.clone()
    })
    .unwrap_err();
    assert!(
        matches!(&e, DatasetError::ResumeMismatch { parameter, key, .. } if (parameter.as_str(), key.as_str()) == ("seed", "--seed")),
        "{e}"
    );
    // The same parameters resume (and the record is written).
    build(&c).unwrap();
    assert!(out.path().join(BUILD_PARAMS_FILE).exists());
    // Shards but neither record nor manifest: nothing says how they were built.
    std::fs::remove_file(out.path().join(BUILD_PARAMS_FILE)).unwrap();
    std::fs::remove_file(out.path().join("manifest.json")).unwrap();
    let e = build(&c).unwrap_err();
    assert!(matches!(e, DatasetError::UnrecordedBuild { .. }), "{e}");
    assert!(e.to_string().contains("(`force`)"), "{e}");
}

#[test]
fn a_merge_refuses_pieces_of_other_parameters_and_damaged_shards() {
    use dataset::build::Piece;
    let dirs: Vec<tempfile::TempDir> = (0..2).map(|_| tempfile::tempdir().unwrap()).collect();
    for (i, d) in dirs.iter().enumerate() {
        let options = BuildOptions {
            piece: Some(Piece::new(i, 2).unwrap()),
            ..BuildOptions::default()
        };
        build_dataset_with(&config(d.path()), &options, &|| {}).unwrap();
    }
    let pieces: Vec<std::path::PathBuf> = dirs.iter().map(|d| d.path().to_path_buf()).collect();
    // A shard damaged in a piece is refused, naming the file.
    let shard = dirs[1].path().join("shards/0001-partial.npy");
    let good = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &good[..good.len() - 4]).unwrap();
    let out = tempfile::tempdir().unwrap();
    let e = merge_pieces(out.path(), &pieces).unwrap_err().to_string();
    assert!(
        e.contains("0001-partial.npy") && e.contains("CRC-32"),
        "{e}"
    );
    std::fs::write(&shard, &good).unwrap();
    // The merged directory records the pieces' parameters, so a later build there resumes.
    let out = tempfile::tempdir().unwrap();
    merge_pieces(out.path(), &pieces).unwrap();
    assert_eq!(
        std::fs::read(out.path().join(BUILD_PARAMS_FILE)).unwrap(),
        std::fs::read(dirs[0].path().join(BUILD_PARAMS_FILE)).unwrap()
    );
    let report = build(&config(out.path())).unwrap();
    assert_eq!((report.shards_built, report.shards_skipped), (0, 2));
    let e = build(&BuildConfig {
        seed: 1,
        ..config(out.path())
    })
    .unwrap_err();
    assert!(matches!(e, DatasetError::ResumeMismatch { .. }), "{e}");
}
