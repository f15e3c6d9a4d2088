//! Project rules, checked by an ordinary test: every Rust file opens with a `//!` doc
//! line, and the crates' dependencies point one way only (DESIGN.md §2).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if p.is_dir() {
            if !matches!(name, "target" | "snapshots" | "fixtures")
                && !name.starts_with('.')
                && !name.starts_with("target-")
            {
                rust_files(&p, out);
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
}

#[test]
fn every_rust_file_has_a_module_doc_line() {
    let mut files = Vec::new();
    for d in ["src", "tests", "benches", "xtask", "crates"] {
        rust_files(&root().join(d), &mut files);
    }
    assert!(files.len() > 40, "found only {} files", files.len());
    let missing: Vec<_> = files
        .iter()
        .filter(|f| {
            let text = std::fs::read_to_string(f).unwrap_or_default();
            !text
                .lines()
                .find(|l| !l.trim().is_empty())
                .is_some_and(|l| l.trim_start().starts_with("//!"))
        })
        .collect();
    assert!(
        missing.is_empty(),
        "files without a leading //! line: {missing:?}"
    );
}

/// The `[dependencies]` table of a crate's manifest, as crate names.
fn dependencies(krate: &str) -> Vec<String> {
    let text =
        std::fs::read_to_string(root().join("crates").join(krate).join("Cargo.toml")).unwrap();
    let mut in_deps = false;
    let mut deps = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            in_deps = l == "[dependencies]";
            continue;
        }
        if in_deps && let Some((name, _)) = l.split_once('=') {
            let name = name.trim().trim_end_matches(".workspace").to_owned();
            if !name.is_empty() && !name.starts_with('#') {
                deps.push(name);
            }
        }
    }
    deps
}

#[test]
fn dependencies_point_one_way() {
    let forbidden: &[(&str, &[&str])] = &[
        (
            "vslam-geometry",
            &[
                "vslam-sensors",
                "vslam-ekf",
                "vslam-map",
                "vslam-sim",
                "vslam-datasets",
                "faer",
            ],
        ),
        (
            "vslam-sensors",
            &[
                "vslam-ekf",
                "vslam-map",
                "vslam-sim",
                "vslam-datasets",
                "faer",
            ],
        ),
        (
            "vslam-ekf",
            &[
                "vslam-geometry",
                "vslam-sensors",
                "vslam-map",
                "vslam-sim",
                "vslam-datasets",
            ],
        ),
        ("vslam-map", &["vslam-sim", "vslam-datasets"]),
        (
            "vslam-datasets",
            &["vslam-sensors", "vslam-ekf", "vslam-map", "vslam-sim"],
        ),
        ("vslam-sim", &["vslam-datasets"]),
    ];
    for (krate, banned) in forbidden {
        let deps = dependencies(krate);
        assert!(
            !deps.is_empty() || *krate == "vslam-ekf",
            "{krate}: no dependencies parsed"
        );
        for b in *banned {
            assert!(
                !deps.iter().any(|d| d == b),
                "{krate} must not depend on {b}"
            );
        }
    }
}
