//! The rule of the house (docs/architecture.md), checked on the tree: the plant, estimator and
//! controller libraries stand on `common` only, and no room of the `stance` command imports
//! from a room above it.
#![allow(missing_docs)]

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The workspace crates named in a manifest's `[dependencies]` (not dev-dependencies).
fn workspace_dependencies(manifest: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(manifest).unwrap();
    let mut in_deps = false;
    let mut out = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            in_deps = l == "[dependencies]";
            continue;
        }
        if in_deps && l.starts_with("stance-") {
            out.push(l.split(['.', ' ', '=']).next().unwrap().to_string());
        }
    }
    out
}

#[test]
fn plant_estimator_and_controller_depend_on_common_only() {
    for lib in ["plant", "estimator", "controller"] {
        let deps = workspace_dependencies(&root().join(lib).join("Cargo.toml"));
        assert_eq!(deps, vec!["stance-common"], "{lib}/Cargo.toml");
    }
    // And common on none of them.
    assert!(workspace_dependencies(&root().join("common/Cargo.toml")).is_empty());
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The rooms of `stance/src`, bottom first; a room may import from the rooms before it.
const ROOMS: [&str; 5] = ["core", "procs", "launcher", "lab", "cli"];

#[test]
fn no_room_of_the_stance_command_imports_upwards() {
    let src = root().join("stance/src");
    let mut checked = 0;
    for (level, room) in ROOMS.iter().enumerate() {
        let mut files = Vec::new();
        rust_files(&src.join(room), &mut files);
        assert!(!files.is_empty(), "stance/src/{room} has no files");
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            for (i, line) in text.lines().enumerate() {
                for (upper, above) in ROOMS.iter().enumerate().skip(level + 1) {
                    let bad = [
                        format!("crate::{above}::"),
                        format!("crate::{above};"),
                        format!("crate::{{{above}"),
                    ];
                    assert!(
                        !bad.iter().any(|b| line.contains(b.as_str())),
                        "{}:{}: `{room}` (level {level}) imports from `{above}` (level {upper}): {line}",
                        f.display(),
                        i + 1
                    );
                }
                // Siblings of one level do not import each other (procs and launcher).
                if *room == "procs" && line.contains("crate::launcher") {
                    panic!("{}:{}: procs imports launcher: {line}", f.display(), i + 1);
                }
                if line.contains("crate::") {
                    checked += 1;
                }
            }
        }
    }
    assert!(
        checked > 20,
        "only {checked} crate imports found: the rooms moved?"
    );
}
