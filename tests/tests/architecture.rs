//! The rule of the house (docs/architecture.md), checked on the tree. Cargo enforces what the
//! manifests say (an import of a crate a manifest does not name does not compile); this test
//! checks that the manifests say the rule: which workspace crate may stand on which, that the
//! `stance` binary builds no Zenoh crate, and, inside `stance-loop`, that no room imports a
//! room above it. It knows every crate and every room: a new one fails here until it is placed.
#![allow(missing_docs)]

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// What `cargo ARGS` prints (offline: the lock file says everything).
fn cargo(args: &[&str]) -> String {
    let out = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .current_dir(root())
        .args(args)
        .arg("--offline")
        .output()
        .expect("cargo");
    assert!(
        out.status.success(),
        "cargo {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A workspace member: its manifest and the workspace crates among its normal dependencies.
struct Member {
    manifest: PathBuf,
    deps: BTreeSet<String>,
}

/// Every workspace member, by name.
fn members() -> BTreeMap<String, Member> {
    let meta: Value =
        serde_json::from_str(&cargo(&["metadata", "--format-version", "1", "--no-deps"])).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let names: BTreeSet<&str> = packages
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    packages
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null()) // normal, not dev or build
                .map(|d| d["name"].as_str().unwrap())
                .filter(|d| names.contains(d))
                .map(str::to_string)
                .collect();
            let manifest = PathBuf::from(p["manifest_path"].as_str().unwrap());
            (
                p["name"].as_str().unwrap().to_string(),
                Member { manifest, deps },
            )
        })
        .collect()
}

/// The crates `package` builds (its normal dependency tree), one `name version` a line.
fn tree(package: &str) -> String {
    cargo(&["tree", "-p", package, "-e", "normal", "--prefix", "none"])
}

fn set(v: &[&str]) -> BTreeSet<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// The rule: each crate's workspace dependencies, exactly.
const RULE: [(&str, &[&str]); 12] = [
    ("stance-common", &[]),
    ("stance-plant", &["stance-common"]),
    ("stance-estimator", &["stance-common"]),
    ("stance-controller", &["stance-common"]),
    (
        "stance-loop",
        &[
            "stance-common",
            "stance-plant",
            "stance-estimator",
            "stance-controller",
        ],
    ),
    (
        "stance-lab",
        &[
            "stance-common",
            "stance-plant",
            "stance-estimator",
            "stance-controller",
            "stance-loop",
        ],
    ),
    (
        "stance-monitor",
        &[
            "stance-common",
            "stance-estimator",
            "stance-controller",
            "stance-loop",
        ],
    ),
    (
        "stance",
        &[
            "stance-common",
            "stance-loop",
            "stance-lab",
            "stance-monitor",
        ],
    ),
    ("stance-tunnel", &["stance-common"]),
    // The C library of the protocol: the wire of stance-common, and nothing of the loop.
    ("stance-peer", &["stance-common"]),
    (
        "stance-tests",
        &[
            "stance-common",
            "stance-plant",
            "stance-estimator",
            "stance-controller",
        ],
    ),
    ("stance-bench", &["stance-common", "stance-controller"]),
];

#[test]
fn every_crate_stands_on_what_the_rule_allows_and_nothing_else() {
    let members = members();
    let rule: BTreeMap<String, BTreeSet<String>> =
        RULE.iter().map(|(k, v)| (k.to_string(), set(v))).collect();
    assert_eq!(
        members.keys().collect::<Vec<_>>(),
        rule.keys().collect::<Vec<_>>(),
        "the workspace's crates and the rule's differ: place the new crate in RULE and in docs/architecture.md"
    );
    for (name, m) in &members {
        assert_eq!(m.deps, rule[name], "{name}'s workspace dependencies");
    }
    // The lab and the monitor stand side by side: neither may reach the other.
    assert!(!members["stance-lab"].deps.contains("stance-monitor"));
    assert!(!members["stance-monitor"].deps.contains("stance-lab"));
}

/// Every third-party crate's version is the root manifest's: members say `workspace = true`.
#[test]
fn every_version_is_pinned_once_in_the_root_manifest() {
    for m in members().values() {
        let text = std::fs::read_to_string(&m.manifest).unwrap();
        let mut in_deps = false;
        for (i, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.starts_with('[') {
                in_deps = l.ends_with("dependencies]");
                continue;
            }
            if in_deps && !l.is_empty() && !l.starts_with('#') {
                assert!(
                    l.contains("workspace = true"),
                    "{}:{}: `{l}`: name the crate in the root [workspace.dependencies] and say `workspace = true`",
                    m.manifest.display(),
                    i + 1
                );
            }
        }
    }
}

#[test]
fn the_stance_binary_builds_no_zenoh_crate() {
    for pkg in [
        "stance",
        "stance-loop",
        "stance-lab",
        "stance-monitor",
        "stance-peer",
    ] {
        let tree = tree(pkg);
        assert!(tree.lines().count() > 20, "{pkg}: {tree}");
        let zenoh: Vec<&str> = tree.lines().filter(|l| l.starts_with("zenoh")).collect();
        assert!(zenoh.is_empty(), "{pkg} builds {zenoh:?}");
        // Nor, by default, the FMU importer (its bindings need libclang): `--features fmu`.
        let fmi: Vec<&str> = tree.lines().filter(|l| l.starts_with("fmi")).collect();
        assert!(fmi.is_empty(), "{pkg} builds {fmi:?} by default");
    }
    // ... and the tunnel does (the test would pass vacuously if the name moved).
    assert!(
        tree("stance-tunnel")
            .lines()
            .any(|l| l.starts_with("zenoh "))
    );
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

/// The rooms of `stance-loop`, bottom first; a room may import from the rooms before it.
const LOOP_ROOMS: [&str; 3] = ["core", "procs", "launcher"];

#[test]
fn no_room_of_the_loop_imports_upwards() {
    let src = root().join("stance/loop/src");
    let rooms: BTreeSet<String> = std::fs::read_dir(&src)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        rooms,
        set(&LOOP_ROOMS),
        "stance/loop/src's rooms: place a new one in LOOP_ROOMS"
    );
    let mut checked = 0;
    for (level, room) in LOOP_ROOMS.iter().enumerate() {
        let mut files = Vec::new();
        rust_files(&src.join(room), &mut files);
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            for (i, line) in text.lines().enumerate() {
                for above in LOOP_ROOMS.iter().skip(level + 1) {
                    let bad = [
                        format!("crate::{above}::"),
                        format!("crate::{above};"),
                        format!("crate::{{{above}"),
                    ];
                    assert!(
                        !bad.iter().any(|b| line.contains(b.as_str())),
                        "{}:{}: `{room}` imports from `{above}`: {line}",
                        f.display(),
                        i + 1
                    );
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
