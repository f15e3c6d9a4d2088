//! Project rules, checked by ordinary tests: every Rust file opens with a `//!` doc line,
//! the crates' dependencies point one way only (DESIGN.md §2), and two tidy rules: no Rust
//! file is over 700 lines, and `Slam::step` (the pipeline's outline) stays under 40 lines.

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

/// Every `.rs` file of the repository's sources (not build outputs), sorted.
fn repository_rust_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for d in [
        "src", "tests", "benches", "xtask", "crates", "examples", "fuzz",
    ] {
        rust_files(&root().join(d), &mut files);
    }
    files.sort();
    assert!(files.len() > 40, "found only {} files", files.len());
    files
}

/// A path relative to the repository root, for messages.
fn relative(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

#[test]
fn every_rust_file_has_a_module_doc_line() {
    let missing: Vec<_> = repository_rust_files()
        .into_iter()
        .filter(|f| {
            let text = std::fs::read_to_string(f).unwrap_or_default();
            !text
                .lines()
                .find(|l| !l.trim().is_empty())
                .is_some_and(|l| l.trim_start().starts_with("//!"))
        })
        .map(|f| relative(&f))
        .collect();
    assert!(
        missing.is_empty(),
        "files without a leading //! line: {missing:?}"
    );
}

/// Longest a Rust file may be, in lines.
const MAX_FILE_LINES: usize = 700;

#[test]
fn no_rust_file_is_over_700_lines() {
    let long: Vec<String> = repository_rust_files()
        .into_iter()
        .filter_map(|f| {
            let lines = std::fs::read_to_string(&f).ok()?.lines().count();
            (lines > MAX_FILE_LINES).then(|| format!("{} ({lines} lines)", relative(&f)))
        })
        .collect();
    assert!(
        long.is_empty(),
        "files over {MAX_FILE_LINES} lines (split them): {long:#?}"
    );
}

/// Longest `Slam::step` may be, in lines: it is the outline of the stages, and the stages'
/// work belongs in `src/stages/`.
const MAX_STEP_LINES: usize = 40;

#[test]
fn slam_step_is_under_40_lines() {
    let path = root().join("crates/vslam-map/src/slam.rs");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let starts: Vec<usize> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| l.trim_start().starts_with("pub fn step("))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(starts.len(), 1, "`pub fn step(` in {}", relative(&path));
    let start = starts[0];
    // rustfmt closes a function with a `}` at the indentation of its `pub fn`.
    let indent = &lines[start][..lines[start].len() - lines[start].trim_start().len()];
    let closing = format!("{indent}}}");
    let end = (start + 1..lines.len())
        .find(|&i| lines[i] == closing)
        .unwrap_or_else(|| panic!("no closing brace of Slam::step in {}", relative(&path)));
    let count = end - start + 1;
    assert!(
        count < MAX_STEP_LINES,
        "Slam::step is {count} lines (lines {}–{} of {}); it must stay under {MAX_STEP_LINES}",
        start + 1,
        end + 1,
        relative(&path)
    );
}

/// Whether a manifest section holds normal or build dependencies: `[dependencies]`,
/// `[build-dependencies]`, their `[target.'…'.…]` forms, and `[dependencies.NAME]` tables
/// (returned as the name). Dev-dependencies are not edges of the build graph.
fn dependency_section(header: &str) -> Option<Option<String>> {
    let h = header.trim_start_matches('[').trim_end_matches(']').trim();
    let h = match h.strip_prefix("target.") {
        // `target.'cfg(…)'.dependencies` or `target.<triple>.dependencies`: keep what
        // follows the platform.
        Some(rest) => rest
            .rsplit_once("'.")
            .or_else(|| rest.rsplit_once("\"."))
            .or_else(|| rest.split_once('.'))
            .map_or(rest, |r| r.1),
        None => h,
    };
    for table in ["dependencies", "build-dependencies"] {
        if h == table {
            return Some(None);
        }
        if let Some(name) = h.strip_prefix(table).and_then(|r| r.strip_prefix('.')) {
            return Some(Some(name.trim().to_owned()));
        }
    }
    None
}

/// The normal and build dependencies of a manifest, as crate names.
fn manifest_dependencies(manifest: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(manifest).unwrap();
    let mut in_deps = false;
    let mut deps = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            in_deps = false;
            match dependency_section(l) {
                Some(Some(name)) => deps.push(name),
                Some(None) => in_deps = true,
                None => {}
            }
            continue;
        }
        if in_deps
            && !l.starts_with('#')
            && let Some((name, _)) = l.split_once('=')
        {
            let name = name.trim().trim_end_matches(".workspace").trim().to_owned();
            if !name.is_empty() {
                deps.push(name);
            }
        }
    }
    deps
}

/// One of this repository's crates (the root package `vslam` or a `vslam-*` crate).
fn is_ours(name: &str) -> bool {
    name == "vslam" || name.starts_with("vslam-")
}

/// For each crate under `crates/`: the crates of ours it may depend on, and the other
/// crates it must not. The root package may depend on every crate.
const RULES: &[(&str, &[&str], &[&str])] = &[
    ("vslam-geometry", &[], &["faer"]),
    ("vslam-sensors", &["vslam-geometry"], &["faer"]),
    ("vslam-ekf", &[], &[]),
    (
        "vslam-map",
        &["vslam-geometry", "vslam-sensors", "vslam-ekf"],
        &[],
    ),
    (
        "vslam-eval",
        &["vslam-geometry", "vslam-sensors", "vslam-ekf", "vslam-map"],
        &[],
    ),
    // Images to pixel measurements: no estimator, no model of ours, no linear algebra
    // beyond nalgebra's small types.
    ("vslam-vision", &[], &["faer"]),
    (
        "vslam-sim",
        &[
            "vslam-geometry",
            "vslam-sensors",
            "vslam-map",
            "vslam-vision",
        ],
        &[],
    ),
    (
        "vslam-datasets",
        &[
            "vslam-geometry",
            "vslam-sensors",
            "vslam-map",
            "vslam-vision",
        ],
        &[],
    ),
    // Dev-only test data: no crate of ours at all, and a dev-dependency of the others.
    ("vslam-testdata", &[], &[]),
];

#[test]
fn dependencies_point_one_way() {
    // Every crate has a rule: a new crate must say where it sits.
    let mut crates: Vec<String> = std::fs::read_dir(root().join("crates"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().join("Cargo.toml").is_file())
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    crates.sort();
    let mut ruled: Vec<String> = RULES.iter().map(|r| r.0.to_owned()).collect();
    ruled.sort();
    assert_eq!(crates, ruled, "crates/ and the dependency rules disagree");
    let mut broken = Vec::new();
    for (krate, allowed, banned) in RULES {
        let manifest = root().join("crates").join(krate).join("Cargo.toml");
        let deps = manifest_dependencies(&manifest);
        let text = std::fs::read_to_string(&manifest).unwrap();
        assert!(
            !deps.is_empty() || !text.contains("[dependencies"),
            "{krate}: no dependencies parsed"
        );
        for d in &deps {
            if (is_ours(d) && !allowed.contains(&d.as_str())) || banned.contains(&d.as_str()) {
                broken.push(format!(
                    "{krate} must not depend on {d} (crates of ours allowed: {allowed:?})"
                ));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "dependency rules broken:\n{}",
        broken.join("\n")
    );
}

#[test]
fn the_manifest_parser_reads_every_dependency_form() {
    let dir = std::env::temp_dir().join(format!("vslam-rules-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let manifest = dir.join("Cargo.toml");
    std::fs::write(
        &manifest,
        "[package]\nname = \"x\"\n\n[dependencies]\n# vslam-sim = commented out\n\
         vslam-map.workspace = true\nvslam-geometry = { workspace = true, features = [\"serde\"] }\n\n\
         [dev-dependencies]\nvslam-testdata.workspace = true\n\n\
         [target.'cfg(unix)'.dependencies]\nvslam-ekf = { path = \"../vslam-ekf\" }\n\n\
         [build-dependencies]\nvslam-sensors = \"0.1\"\n\n\
         [target.x86_64-unknown-linux-gnu.dependencies]\nfaer.workspace = true\n\n\
         [dependencies.vslam-sim]\npath = \"../vslam-sim\"\n",
    )
    .unwrap();
    let deps = manifest_dependencies(&manifest);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        deps,
        [
            "vslam-map",
            "vslam-geometry",
            "vslam-ekf",
            "vslam-sensors",
            "faer",
            "vslam-sim"
        ]
    );
}

/// An error's Display never repeats its cause: the binary prints the chain (`{e:#}`), so a
/// `#[from]`/`#[source]` (or `source` field) whose text is also in the variant's message
/// printed it twice (`No such file or directory (os error 2): No such file or directory
/// (os error 2)`). `#[error(transparent)]` forwards both, which is fine.
#[test]
fn error_messages_print_each_cause_once() {
    let mut offending = Vec::new();
    for file in repository_rust_files() {
        let text = std::fs::read_to_string(&file).unwrap();
        if !text.contains("thiserror::Error") {
            continue;
        }
        // Each variant: its `#[error(…)]` attribute and the lines up to the next one.
        let chunks: Vec<&str> = text.split("#[error(").skip(1).collect();
        for chunk in chunks {
            let (format, rest) = chunk.split_once(")]").unwrap_or((chunk, ""));
            let body = rest.split("#[error(").next().unwrap_or_default();
            let variant = body.split("\n    /// ").next().unwrap_or(body);
            let has_source = variant.contains("#[from]")
                || variant.contains("#[source]")
                || variant.contains("source:");
            let repeats = format.contains("{source}") || format.contains("{0}");
            if has_source && repeats && !format.starts_with("transparent") {
                offending.push(format!("{}: #[error({format})]", relative(&file)));
            }
        }
    }
    assert!(
        offending.is_empty(),
        "causes printed twice:\n{}",
        offending.join("\n")
    );
}

/// `cargo xtask consistency` runs every scenario family the library defines (the xtask
/// cannot depend on the library, so it keeps its own list).
#[test]
fn the_consistency_task_lists_every_scenario_family() {
    let text = std::fs::read_to_string(root().join("xtask/src/consistency.rs")).unwrap();
    for f in vslam::sim::scenario::FAMILIES {
        assert!(
            text.contains(&format!("\"{}\"", f.name)),
            "xtask/src/consistency.rs does not list the family `{}`",
            f.name
        );
    }
}
