//! Test data for vslam's tests (dev-only, never published): the committed fixtures under
//! the workspace's `testdata/`, and the full data sets under `../shared/data`.
//!
//! The fixtures are in the repository, so [`fixture`] panics when one is missing: that is
//! a bug. The full data sets are not: [`shared_data`] gives `None` when they are absent,
//! after writing one `skipped (data not found): …` line to the real standard error (not
//! captured by libtest, so visible in `cargo test` output), and the test returns early.
//!
//! Environment:
//! - `VSLAM_SHARED_DATA`: the directory holding the full data sets (e.g. the one with
//!   `mrclam/MRCLAM_Dataset6/`). When set and non-empty it is the only place looked in;
//!   otherwise `<workspace root>/../shared/data` is.
//! - `VSLAM_REQUIRE_DATA`: set to anything but `""` or `"0"`, a missing data set is a
//!   panic instead of a skip (CI sets it, so that every data test really runs).

use std::ffi::OsStr;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The variable naming the directory of the full data sets.
pub const SHARED_DATA_VAR: &str = "VSLAM_SHARED_DATA";
/// The variable that turns a missing data set into a failure.
pub const REQUIRE_DATA_VAR: &str = "VSLAM_REQUIRE_DATA";

/// The workspace root (the directory holding `testdata/`), from this crate's location
/// `crates/vslam-testdata`.
pub fn workspace_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("{} is not under <root>/crates", here.display()))
        .to_path_buf()
}

/// The path of the committed file or directory `rel` under the workspace's `testdata/`
/// (e.g. `"ptz_golden.json"`).
///
/// # Panics
/// When it does not exist: fixtures are committed, so a missing one is a bug.
pub fn fixture(rel: &str) -> PathBuf {
    fixture_under(&workspace_root(), rel).unwrap_or_else(|p| {
        panic!(
            "committed test fixture missing: {} (testdata/ is part of the repository; \
             see testdata/README.md)",
            p.display()
        )
    })
}

/// `root/testdata/rel` if it exists, else `Err` with that path.
fn fixture_under(root: &Path, rel: &str) -> Result<PathBuf, PathBuf> {
    let p = root.join("testdata").join(rel);
    if p.exists() { Ok(p) } else { Err(p) }
}

/// The path of the file or directory `rel` of the full data sets (e.g.
/// `"mrclam/MRCLAM_Dataset6"`): under `$VSLAM_SHARED_DATA` when that is set, else under
/// `<workspace root>/../shared/data`. `what` names the test that needs it, for the
/// messages.
///
/// When it is not there: with `VSLAM_REQUIRE_DATA` set (to anything but `""` or `"0"`)
/// this panics, naming the path and the variables; otherwise it writes one line
/// `skipped (data not found): <what> needs <path>; …` to the standard error and returns
/// `None`, and the caller should return early.
///
/// # Panics
/// When the data is missing and `VSLAM_REQUIRE_DATA` asks for it.
pub fn shared_data(rel: &str, what: &str) -> Option<PathBuf> {
    let shared = std::env::var_os(SHARED_DATA_VAR);
    let require = std::env::var_os(REQUIRE_DATA_VAR);
    match lookup(
        rel,
        what,
        shared.as_deref(),
        require.as_deref(),
        &workspace_root(),
        Path::exists,
    ) {
        Lookup::Found(p) => Some(p),
        Lookup::Skip(line) => {
            // Straight to the process's stderr: libtest captures `eprintln!` of passing
            // tests, and a skip must be seen.
            let _ = writeln!(std::io::stderr().lock(), "{line}");
            None
        }
        Lookup::Fail(message) => panic!("{message}"),
    }
}

/// What [`shared_data`] does, decided by [`lookup`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Lookup {
    /// The data is there, at this path.
    Found(PathBuf),
    /// Missing, and not required: skip, with this one-line message.
    Skip(String),
    /// Missing and required: fail, with this message.
    Fail(String),
}

/// The directory of the full data sets: `shared` when set and non-empty (exclusively),
/// else `root/../shared/data`.
pub fn data_dir(shared: Option<&OsStr>, root: &Path) -> PathBuf {
    match shared {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => root.join("..").join("shared").join("data"),
    }
}

/// Whether the value of `VSLAM_REQUIRE_DATA` asks for the data (set, and neither `""`
/// nor `"0"`).
pub fn data_required(require: Option<&OsStr>) -> bool {
    require.is_some_and(|v| !v.is_empty() && v != "0")
}

/// The decision of [`shared_data`], from the values of `VSLAM_SHARED_DATA` (`shared`) and
/// `VSLAM_REQUIRE_DATA` (`require`), the workspace root and an existence check: pure, so
/// that it can be tested without touching the process environment.
pub fn lookup(
    rel: &str,
    what: &str,
    shared: Option<&OsStr>,
    require: Option<&OsStr>,
    root: &Path,
    exists: impl Fn(&Path) -> bool,
) -> Lookup {
    let path = data_dir(shared, root).join(rel);
    if exists(&path) {
        return Lookup::Found(path);
    }
    if data_required(require) {
        let value = require.map_or_else(String::new, |v| v.to_string_lossy().into_owned());
        Lookup::Fail(format!(
            "{what}: required data not found at {} ({REQUIRE_DATA_VAR}={value}); set \
             {SHARED_DATA_VAR} to the directory of the data sets or provide ../shared/data \
             next to the workspace root, or unset {REQUIRE_DATA_VAR} to skip",
            path.display()
        ))
    } else {
        Lookup::Skip(format!(
            "skipped (data not found): {what} needs {}; set {SHARED_DATA_VAR} or provide \
             ../shared/data",
            path.display()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn os(s: &str) -> Option<&OsStr> {
        Some(OsStr::new(s))
    }

    const ROOT: &str = "/repo/vslam";

    #[test]
    fn the_variable_is_used_exclusively_when_set() {
        let root = Path::new(ROOT);
        assert_eq!(data_dir(os("/data"), root), PathBuf::from("/data"));
        assert_eq!(
            data_dir(None, root),
            PathBuf::from("/repo/vslam/../shared/data")
        );
        // Empty counts as unset (it would otherwise mean the current directory).
        assert_eq!(data_dir(os(""), root), data_dir(None, root));
        // Set: the default place is not looked in, even where the data is.
        let everywhere_but = |p: &Path| !p.starts_with("/data");
        assert!(matches!(
            lookup("mrclam/X", "t", os("/data"), None, root, everywhere_but),
            Lookup::Skip(_)
        ));
        assert_eq!(
            lookup("mrclam/X", "t", None, None, root, everywhere_but),
            Lookup::Found(PathBuf::from("/repo/vslam/../shared/data/mrclam/X"))
        );
    }

    #[test]
    fn found_data_is_returned_whatever_the_requirement() {
        for require in [None, os(""), os("0"), os("1")] {
            assert_eq!(
                lookup("a/b.dat", "t", os("/d"), require, Path::new(ROOT), |_| true),
                Lookup::Found(PathBuf::from("/d/a/b.dat"))
            );
        }
    }

    #[test]
    fn missing_data_skips_with_one_line_naming_the_test_and_the_path() {
        for require in [None, os(""), os("0")] {
            let Lookup::Skip(line) = lookup(
                "mrclam/MRCLAM_Dataset6",
                "mrclam_results::nearest",
                os("/nonexistent"),
                require,
                Path::new(ROOT),
                |_| false,
            ) else {
                panic!("{require:?}: expected a skip");
            };
            assert_eq!(
                line,
                "skipped (data not found): mrclam_results::nearest needs \
                 /nonexistent/mrclam/MRCLAM_Dataset6; set VSLAM_SHARED_DATA or provide \
                 ../shared/data"
            );
            assert_eq!(line.lines().count(), 1);
        }
    }

    #[test]
    fn missing_required_data_fails_naming_the_path_and_the_variables() {
        for require in ["1", "yes", "true", "00"] {
            let Lookup::Fail(message) = lookup(
                "mrclam/MRCLAM_Dataset6",
                "geometry",
                None,
                os(require),
                Path::new(ROOT),
                |_| false,
            ) else {
                panic!("{require}: expected a failure");
            };
            assert!(message.starts_with("geometry: "), "{message}");
            assert!(
                message.contains("/repo/vslam/../shared/data/mrclam/MRCLAM_Dataset6"),
                "{message}"
            );
            assert!(message.contains(SHARED_DATA_VAR), "{message}");
            assert!(
                message.contains(&format!("{REQUIRE_DATA_VAR}={require}")),
                "{message}"
            );
        }
        assert!(!data_required(None));
        assert!(!data_required(os("")));
        assert!(!data_required(os("0")));
        assert!(data_required(os("1")));
    }

    #[test]
    fn shared_data_finds_an_existing_path_under_the_variable_or_skips() {
        // The real environment is read, so only what holds for any value is checked:
        // the result, when there is one, exists and ends with the requested path.
        if let Some(p) = shared_data("mrclam", "vslam-testdata self-test") {
            assert!(p.exists() && p.ends_with("mrclam"), "{}", p.display());
        }
    }

    #[test]
    fn fixtures_are_found_and_missing_ones_are_named() {
        let root = workspace_root();
        assert!(root.join("Cargo.toml").is_file(), "{}", root.display());
        let golden = fixture("ptz_golden.json");
        assert!(golden.is_file());
        assert_eq!(golden, root.join("testdata").join("ptz_golden.json"));
        let slice = fixture("mrclam/MRCLAM_Dataset6_robot1_120s");
        assert!(slice.join("Barcodes.dat").is_file());
        assert_eq!(
            fixture_under(&root, "no/such.file"),
            Err(root.join("testdata/no/such.file"))
        );
        let panic = std::panic::catch_unwind(|| fixture("no/such.file")).unwrap_err();
        let message = panic.downcast_ref::<String>().unwrap();
        assert!(
            message.contains("committed test fixture missing") && message.contains("no/such.file"),
            "{message}"
        );
    }
}
