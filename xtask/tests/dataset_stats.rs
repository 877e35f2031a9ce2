//! `cargo xtask dataset-stats` on a small procedural build: its counts and
//! histogram agree with the manifest (recounted here from the JSON), its
//! previews decode with the documented sizes and show what the frame holds,
//! and missing or broken inputs fail naming the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use serde_json::Value;

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

/// Three procedural scenes, one frame each (two train, one test), built once.
fn dataset() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let run = xtask()
            .args([
                "build-dataset",
                "--procedural",
                "--scenes",
                "3",
                "--frames",
                "5",
                "--every",
                "5",
                "--jobs",
                "1",
                "--out",
            ])
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        dir
    })
    .path()
}

fn stats(dir: &Path, extra: &[&str]) -> Output {
    xtask()
        .arg("dataset-stats")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap()
}

fn manifest(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

/// Decodes a PNG: (width, height, colour type, bytes).
fn decode(path: &Path) -> (u32, u32, png::ColorType, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, info.color_type, buf)
}

#[test]
fn json_counts_agree_with_the_manifest_and_previews_decode() {
    let src = dataset();
    // A copy, so the previews written here do not race other tests.
    let work = tempfile::tempdir().unwrap();
    let dir = work.path();
    copy_dir(src, dir);
    let run = stats(dir, &["--json"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let out: Value = serde_json::from_slice(&run.stdout).unwrap();
    let m = manifest(dir);
    let samples = m["samples"].as_array().unwrap();
    assert!(samples.len() >= 6);
    assert_eq!(out["samples"], samples.len());

    // Per object and split, recounted.
    let mut per_object: BTreeMap<(String, String), u64> = BTreeMap::new();
    let mut per_variant: BTreeMap<(String, String), u64> = BTreeMap::new();
    for s in samples {
        let split = s["split"].as_str().unwrap().to_string();
        *per_object
            .entry((s["object"].as_str().unwrap().into(), split.clone()))
            .or_default() += 1;
        *per_variant
            .entry((s["frame_variant"].as_str().unwrap().into(), split))
            .or_default() += 1;
    }
    let splits: Vec<&str> = samples
        .iter()
        .map(|s| s["split"].as_str().unwrap())
        .collect();
    assert!(splits.contains(&"train") && splits.contains(&"test"));
    for (table, key) in [
        (&per_object, "per_object"),
        (&per_variant, "per_frame_variant"),
    ] {
        let reported = out[key].as_object().unwrap();
        let mut total = 0;
        for ((name, split), &n) in table {
            assert_eq!(reported[name][split], n, "{key} {name} {split}");
            total += n;
        }
        let reported_total: u64 = reported
            .values()
            .map(|v| v["total"].as_u64().unwrap())
            .sum();
        assert_eq!(reported_total, total);
        assert_eq!(total, samples.len() as u64);
    }

    // Histogram: floor(10·v), 1.0 in the last bin, null as unknown.
    let mut bins = [0u64; 11];
    for s in samples {
        match s["visible_fraction"].as_f64() {
            Some(v) => bins[((v * 10.0) as usize).min(9)] += 1,
            None => bins[10] += 1,
        }
    }
    let hist = out["visible_fraction_histogram"].as_array().unwrap();
    assert_eq!(hist.len(), 11);
    assert_eq!(hist[10]["bin"], "unknown");
    for (b, expected) in hist.iter().zip(bins) {
        assert_eq!(b["count"], expected, "{b}");
    }

    // Kept-point quantiles, nearest rank.
    let mut kept: Vec<u64> = samples
        .iter()
        .map(|s| s["kept_points"].as_u64().unwrap())
        .collect();
    kept.sort_unstable();
    let n = kept.len();
    assert_eq!(out["kept_points"]["min"], kept[0]);
    assert_eq!(out["kept_points"]["max"], kept[n - 1]);
    assert_eq!(out["kept_points"]["median"], kept[n.div_ceil(2) - 1]);

    // Previews: the frame of the first sample and 4 pairs (the default).
    let previews = dir.join("previews");
    let first = &samples[0];
    let frame_dir = dir
        .join("frames/data")
        .join(first["scene"].as_str().unwrap());
    let frame = first["frame"].as_u64().unwrap();
    let (w, h, color, depth_rgb) = decode(&previews.join("depth.png"));
    assert_eq!((w, h, color), (640, 480, png::ColorType::Rgb));
    let (_, _, _, raw_depth) = decode(&frame_dir.join(format!("{frame:06}-depth.png")));
    let (lw, lh, lcolor, label_rgb) = decode(&previews.join("label.png"));
    assert_eq!((lw, lh, lcolor), (640, 480, png::ColorType::Rgb));
    let (_, _, _, raw_label) = decode(&frame_dir.join(format!("{frame:06}-label.png")));
    for i in 0..(w * h) as usize {
        let no_depth = raw_depth[2 * i] == 0 && raw_depth[2 * i + 1] == 0;
        let black = |img: &[u8]| img[3 * i..3 * i + 3] == [0, 0, 0];
        assert_eq!(black(&depth_rgb), no_depth, "depth pixel {i}");
        assert_eq!(black(&label_rgb), raw_label[i] == 0, "label pixel {i}");
    }
    for i in 0..4 {
        let (pw, ph, pcolor, rgb) = decode(&previews.join(format!("pair-{i:02}.png")));
        assert_eq!((pw, ph, pcolor), (513, 256, png::ColorType::Rgb));
        let count = |c: [u8; 3]| rgb.chunks_exact(3).filter(|p| *p == c).count();
        assert!(count([255, 127, 14]) > 100, "pair {i} shows no partial");
        assert!(count([31, 119, 180]) > 100, "pair {i} shows no complete");
    }
    assert!(!previews.join("pair-04.png").exists());
    let listed: Vec<String> = out["previews"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["file"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(listed.len(), 6);
    let readme = std::fs::read_to_string(previews.join("README.md")).unwrap();
    assert!(readme.contains("pair-03.png") && readme.contains("depth.png"));

    // Fewer previews later: the stale pair files go.
    let run = stats(dir, &["--previews", "2"]);
    assert!(run.status.success());
    assert!(previews.join("pair-01.png").exists());
    assert!(!previews.join("pair-02.png").exists());
}

#[test]
fn markdown_tables_show_totals() {
    let work = tempfile::tempdir().unwrap();
    copy_dir(dataset(), work.path());
    let run = stats(work.path(), &["--previews", "0"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = String::from_utf8(run.stdout).unwrap();
    let n = manifest(work.path())["samples"].as_array().unwrap().len();
    assert!(text.contains("## Samples per object"));
    assert!(text.contains("## Occlusion"));
    assert!(text.contains("| unknown"));
    let totals: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("| **total**"))
        .collect();
    assert_eq!(totals.len(), 2, "{text}");
    for t in totals {
        let cells: Vec<&str> = t.split('|').map(str::trim).collect();
        assert_eq!(cells[cells.len() - 2], n.to_string(), "{t}");
    }
    assert!(!work.path().join("previews").exists());
}

#[test]
fn missing_or_broken_inputs_name_the_file() {
    let empty = tempfile::tempdir().unwrap();
    let run = stats(empty.path(), &[]);
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("manifest.json"));

    std::fs::write(
        empty.path().join("manifest.json"),
        "{\"schema_version\": 1,\n \"samples\": [ {\"object\": ",
    )
    .unwrap();
    let run = stats(empty.path(), &[]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("manifest.json") && err.contains("line 2"),
        "{err}"
    );

    std::fs::write(
        empty.path().join("manifest.json"),
        "{\"schema_version\": 1}",
    )
    .unwrap();
    let err = String::from_utf8_lossy(&stats(empty.path(), &[]).stderr).to_string();
    assert!(err.contains("samples"), "{err}");

    // A manifest whose shards are gone.
    let m = manifest(dataset());
    // Shards are checked in name order: the first to be missed is the least.
    let shard = m["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["shard"].as_str().unwrap())
        .min()
        .unwrap()
        .to_string();
    std::fs::copy(
        dataset().join("manifest.json"),
        empty.path().join("manifest.json"),
    )
    .unwrap();
    let run = stats(empty.path(), &[]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains(&format!("{shard}-partial.npy")), "{err}");
}

fn copy_dir(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target: PathBuf = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}
