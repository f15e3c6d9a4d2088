//! The line reader every text format here shares: whitespace-separated columns, `#`
//! comment lines, blank lines, CRLF or LF endings, tabs and trailing spaces.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use crate::DatasetError;
use crate::limits::{Limits, LineReader};

/// The name used in errors for a reader or writer that has no file name.
pub(crate) const STREAM_NAME: &str = "<stream>";

/// One data line split into its columns, with what an error about it must name.
pub(crate) struct Fields<'a> {
    file: &'a Path,
    line: usize,
    tokens: &'a [&'a str],
    columns: &'a [&'a str],
}

impl Fields<'_> {
    /// A [`DatasetError::Malformed`] about this line.
    pub(crate) fn malformed(&self, reason: impl Into<String>) -> DatasetError {
        DatasetError::Malformed {
            file: self.file.to_path_buf(),
            line: self.line,
            reason: reason.into(),
        }
    }

    /// The 1-based line number.
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    fn token(&self, col: usize) -> (&str, &str) {
        // The driver checked the column count, so `col` is in range for every caller
        // that passes a column of its own table; `get` keeps it panic-free regardless.
        (
            self.tokens.get(col).copied().unwrap_or(""),
            self.columns.get(col).copied().unwrap_or("?"),
        )
    }

    /// Column `col` (0-based) as it is written (a file name).
    pub(crate) fn text(&self, col: usize) -> &str {
        self.token(col).0
    }

    /// Column `col` (0-based) as a finite `f64`.
    pub(crate) fn f64(&self, col: usize) -> Result<f64, DatasetError> {
        let (tok, name) = self.token(col);
        let value: f64 = tok.parse().map_err(|_| {
            self.malformed(format!(
                "column {} ({name}): '{tok}' is not a number",
                col + 1
            ))
        })?;
        if !value.is_finite() {
            return Err(self.malformed(format!(
                "column {} ({name}): '{tok}' is not finite",
                col + 1
            )));
        }
        Ok(value)
    }

    /// Column `col` (0-based) as a finite, non-negative `f64`.
    pub(crate) fn non_negative(&self, col: usize) -> Result<f64, DatasetError> {
        let value = self.f64(col)?;
        if value < 0.0 {
            let (tok, name) = self.token(col);
            return Err(self.malformed(format!("column {} ({name}): '{tok}' is negative", col + 1)));
        }
        Ok(value)
    }

    /// Column `col` (0-based) as a non-negative integer.
    pub(crate) fn u32(&self, col: usize) -> Result<u32, DatasetError> {
        let (tok, name) = self.token(col);
        tok.parse().map_err(|_| {
            self.malformed(format!(
                "column {} ({name}): '{tok}' is not a non-negative integer",
                col + 1
            ))
        })
    }
}

/// Reads every data line of `reader`, checks it has exactly `columns.len()` columns, and
/// maps it with `row`. With `timed`, column 0 is a time stamp that must not decrease.
///
/// Comment lines (first non-blank character `#`) and blank lines are skipped; line
/// numbers count them.
pub(crate) fn parse_rows<R: BufRead, T>(
    reader: R,
    file: &Path,
    columns: &[&str],
    timed: bool,
    mut row: impl FnMut(&Fields<'_>) -> Result<T, DatasetError>,
) -> Result<Vec<T>, DatasetError> {
    let mut out = Vec::new();
    let mut bytes = Vec::new();
    let mut lines = LineReader::new(reader, file, Limits::default());
    let mut previous: Option<f64> = None;
    while let Some(line) = lines.next_line(&mut bytes)? {
        let text = std::str::from_utf8(&bytes).map_err(|e| DatasetError::Malformed {
            file: file.to_path_buf(),
            line,
            reason: format!("not valid UTF-8 ({e})"),
        })?;
        let trimmed = text.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let tokens: Vec<&str> = trimmed.split_whitespace().collect();
        let fields = Fields {
            file,
            line,
            tokens: &tokens,
            columns,
        };
        if tokens.len() != columns.len() {
            return Err(fields.malformed(format!(
                "expected {} columns ({}), found {}",
                columns.len(),
                columns.join(" "),
                tokens.len()
            )));
        }
        if timed {
            let t = fields.f64(0)?;
            if let Some(previous) = previous
                && t < previous
            {
                return Err(DatasetError::NonMonotonicTime {
                    file: file.to_path_buf(),
                    line,
                    t,
                    previous,
                });
            }
            previous = Some(t);
        }
        out.push(row(&fields)?);
    }
    Ok(out)
}

/// Opens `path` for buffered reading as a text file within the limits
/// ([`open_text`](crate::limits::open_text)): a missing file, a directory and a file over
/// [`MAX_TEXT_FILE_BYTES`](crate::MAX_TEXT_FILE_BYTES) are errors naming it.
pub(crate) fn open(path: &Path) -> Result<std::io::BufReader<std::fs::File>, DatasetError> {
    crate::limits::open_text(path)
}

/// The path used in errors about a nameless stream.
pub(crate) fn stream_path() -> PathBuf {
    PathBuf::from(STREAM_NAME)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pairs(text: &str) -> Result<Vec<(usize, f64, f64)>, DatasetError> {
        parse_rows(
            text.as_bytes(),
            Path::new("t.dat"),
            &["time", "a"],
            true,
            |f| Ok((f.line(), f.f64(0)?, f.f64(1)?)),
        )
    }

    #[test]
    fn skips_comments_blank_lines_and_copes_with_crlf_tabs_trailing_spaces() {
        let text =
            "# header\r\n  # indented comment\r\n\r\n \t \r\n1.5 \t 2 \r\n2.5\t-3e-1   \n\n3 4";
        let rows = pairs(text).unwrap();
        assert_eq!(rows, vec![(5, 1.5, 2.0), (6, 2.5, -0.3), (8, 3.0, 4.0)]);
    }

    #[test]
    fn column_count_is_checked_and_named() {
        let e = pairs("# h\n1 2\n1 2 3\n").unwrap_err();
        match e {
            DatasetError::Malformed { line, reason, .. } => {
                assert_eq!(line, 3);
                assert!(reason.contains("expected 2 columns"), "{reason}");
                assert!(reason.contains("found 3"), "{reason}");
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn non_finite_values_are_rejected_with_the_line() {
        for bad in ["nan", "NaN", "inf", "-inf", "infinity"] {
            let e = pairs(&format!("1 2\n2 {bad}\n")).unwrap_err();
            match e {
                DatasetError::Malformed { line, reason, .. } => {
                    assert_eq!(line, 2);
                    assert!(reason.contains("not finite"), "{reason}");
                    assert!(reason.contains(bad), "{reason}");
                }
                other => panic!("unexpected {other:?}"),
            }
        }
    }

    #[test]
    fn decreasing_time_is_an_error_equal_time_is_not() {
        assert!(pairs("1 0\n1 0\n2 0\n").is_ok());
        match pairs("1 0\n2 0\n1.5 0\n").unwrap_err() {
            DatasetError::NonMonotonicTime {
                line, t, previous, ..
            } => {
                assert_eq!((line, t, previous), (3, 1.5, 2.0));
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn invalid_utf8_is_malformed_not_a_panic() {
        let bytes: &[u8] = b"1 2\n\xff\xfe 3\n";
        let e =
            parse_rows(bytes, Path::new("t.dat"), &["a", "b"], false, |f| f.f64(0)).unwrap_err();
        assert!(
            matches!(e, DatasetError::Malformed { line: 2, .. }),
            "{e:?}"
        );
    }

    #[test]
    fn the_message_names_file_line_and_token() {
        let e = pairs("1 2\n2 x7\n").unwrap_err();
        assert_eq!(e.to_string(), "t.dat:2: column 2 (a): 'x7' is not a number");
    }
}
