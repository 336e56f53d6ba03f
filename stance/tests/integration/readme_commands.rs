//! The README's `cargo run … -p <package> -- …` commands run what they say: a package with more
//! than one binary (`stance` has the tunnel's too) needs its `default-run`, or cargo stops with
//! "could not determine which binary to run" (the quick start's first command did, from
//! 2026-12-15 to 2026-12-18).

use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

/// The package each `cargo run` command of `text` names with `-p`, and the line; `None` for the
/// package where the command names none (the workspace's default member).
fn cargo_runs(text: &str) -> Vec<(Option<String>, String)> {
    text.lines()
        .filter_map(|l| {
            let at = l.find("cargo run")?;
            let cmd = &l[at..];
            let words: Vec<&str> = cmd.split_whitespace().collect();
            let pkg = words
                .windows(2)
                .find(|w| w[0] == "-p" || w[0] == "--package")
                .map(|w| w[1].to_string());
            // A prose mention ("`cargo run`") is no command.
            (words.len() > 2).then(|| (pkg, cmd.to_string()))
        })
        .collect()
}

#[test]
fn every_readme_cargo_run_names_one_binary() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let runs = cargo_runs(&readme);
    assert!(
        runs.len() >= 10,
        "{} cargo run commands found in README.md",
        runs.len()
    );
    // The workspace members' manifests, with their package names.
    let workspace: toml::Table = std::fs::read_to_string(root().join("Cargo.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let manifests: Vec<(std::path::PathBuf, toml::Table)> = workspace["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let manifest = root().join(m.as_str().unwrap()).join("Cargo.toml");
            let doc = std::fs::read_to_string(&manifest).unwrap().parse().unwrap();
            (manifest, doc)
        })
        .collect();
    for (pkg, cmd) in &runs {
        if cmd.contains("--bin") || cmd.contains("--example") {
            continue;
        }
        let pkg = pkg
            .as_deref()
            .unwrap_or_else(|| panic!("README.md: `{cmd}` names no package (-p)"));
        let (manifest, doc) = manifests
            .iter()
            .find(|(_, doc)| doc["package"]["name"].as_str() == Some(pkg))
            .unwrap_or_else(|| panic!("README.md: `{cmd}`: no workspace member is `{pkg}`"));
        let bins = doc
            .get("bin")
            .and_then(|b| b.as_array())
            .map_or(1, |b| b.len());
        let default_run = doc["package"].get("default-run").and_then(|v| v.as_str());
        assert!(
            bins <= 1 || default_run.is_some(),
            "README.md: `{cmd}`: {} has {bins} binaries and no package.default-run",
            manifest.display()
        );
        if pkg == "stance" {
            // `cargo run -p stance` runs the stance command: its one binary, or the default.
            let only = doc
                .get("bin")
                .and_then(|b| b.as_array())
                .filter(|b| b.len() == 1)
                .and_then(|b| b[0]["name"].as_str());
            assert!(
                only == Some("stance") || default_run == Some("stance"),
                "{}: `cargo run -p stance` must run the stance binary",
                manifest.display()
            );
        }
    }
}

#[test]
fn the_command_finder_sees_packages_and_skips_prose() {
    let text = "x\n  cargo run --release -p stance -- run a.toml\n`cargo run`\ncargo run -p stance-bench --example y\n";
    let runs = cargo_runs(text);
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0].0.as_deref(), Some("stance"));
    assert_eq!(runs[1].0.as_deref(), Some("stance-bench"));
}
