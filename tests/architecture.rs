//! docs/ARCHITECTURE.md's dependency direction, checked against `cargo metadata`: each
//! workspace crate may depend (normal or build dependencies) only on the crates below it
//! that the document names. A new arrow fails here until the document and this table say it.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Package → the workspace packages it may depend on (docs/ARCHITECTURE.md, "Dependency
/// direction"). `xtask` and `python` (the bindings) sit on top and may use the libraries;
/// the workspace test crate may use anything.
fn allowed() -> BTreeMap<&'static str, &'static [&'static str]> {
    BTreeMap::from([
        ("transsc-cloud", &[][..]),
        ("transsc-nn", &[][..]),
        ("transsc-metrics", &["transsc-cloud"][..]),
        ("transsc-dataset", &["transsc-cloud"][..]),
        (
            "transsc-completion",
            &[
                "transsc-cloud",
                "transsc-nn",
                "transsc-metrics",
                "transsc-dataset",
            ][..],
        ),
        ("transsc-grasp-proposal", &["transsc-cloud"][..]),
        (
            "transsc-grasp-quality",
            &["transsc-cloud", "transsc-nn", "transsc-grasp-proposal"][..],
        ),
        (
            "transsc-grasp-sim",
            &["transsc-cloud", "transsc-grasp-proposal"][..],
        ),
        (
            "transsc-eval",
            &[
                "transsc-cloud",
                "transsc-nn",
                "transsc-metrics",
                "transsc-dataset",
                "transsc-completion",
                "transsc-grasp-proposal",
                "transsc-grasp-quality",
                "transsc-grasp-sim",
            ][..],
        ),
        (
            "transsc-python",
            &[
                "transsc-cloud",
                "transsc-metrics",
                "transsc-completion",
                "transsc-grasp-proposal",
                "transsc-grasp-quality",
                "transsc-grasp-sim",
            ][..],
        ),
        (
            "xtask",
            &[
                "transsc-cloud",
                "transsc-nn",
                "transsc-metrics",
                "transsc-dataset",
                "transsc-completion",
                "transsc-grasp-proposal",
                "transsc-grasp-quality",
                "transsc-grasp-sim",
                "transsc-eval",
            ][..],
        ),
    ])
}

#[test]
fn crates_depend_only_in_the_documented_direction() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--no-deps",
            "--offline",
            "--format-version",
            "1",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let ours: BTreeSet<&str> = packages.iter().filter_map(|p| p["name"].as_str()).collect();
    let allowed = allowed();
    let mut seen = BTreeSet::new();
    let mut wrong = Vec::new();
    for p in packages {
        let name = p["name"].as_str().unwrap();
        if name == "transsc-tests" {
            continue;
        }
        seen.insert(name);
        let Some(may) = allowed.get(name) else {
            wrong.push(format!("{name}: not in docs/ARCHITECTURE.md's table"));
            continue;
        };
        for d in p["dependencies"].as_array().unwrap() {
            let dep = d["name"].as_str().unwrap();
            let normal = d["kind"].is_null() || d["kind"] == "build";
            if normal && ours.contains(dep) && !may.contains(&dep) {
                wrong.push(format!("{name} → {dep}"));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "dependencies against the documented direction: {wrong:?}"
    );
    let missing: Vec<&&str> = allowed.keys().filter(|k| !seen.contains(*k)).collect();
    assert!(
        missing.is_empty(),
        "documented crates not in the workspace: {missing:?}"
    );
}

/// The section of docs/ARCHITECTURE.md about `crates/<dir>`: from its `### ` heading to the
/// next one.
fn crate_section<'a>(doc: &'a str, dir: &str) -> Option<&'a str> {
    let start = doc.find(&format!("### `crates/{dir}`"))?;
    let rest = &doc[start + 4..];
    let end = rest.find("\n### ").map_or(rest.len(), |e| e);
    Some(&rest[..end])
}

/// Every public module of every library crate is named (in backticks) in its crate's section
/// of docs/ARCHITECTURE.md, and every crate has a section: a new module or crate fails here
/// until the map says where it is. `error` is exempt: every crate has one, and the document
/// says so once.
#[test]
fn the_code_map_names_every_crate_and_module() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let doc = std::fs::read_to_string(root.join("docs/ARCHITECTURE.md")).unwrap();
    let mut unlisted = Vec::new();
    let mut dirs: Vec<_> = std::fs::read_dir(root.join("crates"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    dirs.sort();
    assert!(dirs.len() >= 9, "{dirs:?}");
    for dir in dirs {
        let lib =
            std::fs::read_to_string(root.join("crates").join(&dir).join("src/lib.rs")).unwrap();
        let Some(section) = crate_section(&doc, &dir) else {
            unlisted.push(format!("crates/{dir} (no section)"));
            continue;
        };
        for line in lib.lines() {
            let Some(name) = line
                .strip_prefix("pub mod ")
                .and_then(|rest| rest.strip_suffix(';'))
            else {
                continue;
            };
            let named =
                section.contains(&format!("`{name}`")) || section.contains(&format!("`{name}::"));
            if name != "error" && !named {
                unlisted.push(format!("{dir}::{name}"));
            }
        }
    }
    assert!(
        unlisted.is_empty(),
        "modules docs/ARCHITECTURE.md's code map does not name: {unlisted:?}"
    );
}

/// xtask's command files only wire libraries together: none reaches into another (what two
/// commands share belongs in a library, or in xtask's `input`, `output` or `progress`).
#[test]
fn no_command_file_imports_another() {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../xtask/src");
    let mut reaching = Vec::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.starts_with("cmd_") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (k, line) in text.lines().enumerate() {
            if line.contains("crate::cmd_") || line.contains("super::cmd_") {
                reaching.push(format!("{name}:{}: {}", k + 1, line.trim()));
            }
        }
    }
    assert!(
        reaching.is_empty(),
        "cmd_* files importing another: {reaching:#?}"
    );
}
