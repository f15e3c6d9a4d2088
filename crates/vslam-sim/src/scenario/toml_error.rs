//! TOML errors as scenario errors: an unknown or missing key named by its dotted path
//! (`faults[1].duration`) and its line.

use crate::SimError;

/// Turns a TOML/serde error into [`SimError::UnknownKey`] or [`SimError::MissingKey`]
/// with the dotted key path when it is one, else [`SimError::Syntax`] (one line, naming
/// the key when the error is about a value).
pub(super) fn convert_toml_error(err: toml::de::Error, text: &str) -> SimError {
    let message = err.message().to_string();
    let quoted = |prefix: &str| -> Option<String> {
        let rest = &message[message.find(prefix)? + prefix.len()..];
        Some(rest[..rest.find('`')?].to_string())
    };
    if let Some(key) = quoted("unknown field `") {
        let expected = message
            .find("expected ")
            .map(|i| {
                message[i + "expected ".len()..]
                    .trim_start_matches("one of ")
                    .to_string()
            })
            .unwrap_or_else(|| "no other key".into());
        // The error's span points at the key, or at the inline table that holds it; find
        // its table from the headers above it and the inline tables around it.
        let offset = err
            .span()
            .and_then(|s| key_in(text, s.start, s.end, &key))
            .or_else(|| find_key_line(text, &key));
        return SimError::UnknownKey {
            key: offset
                .map(|o| {
                    let table = dotted(&table_at(text, o, true), &inline_tables(text, o));
                    dotted(table.trim_end_matches('.'), &key)
                })
                .unwrap_or(key),
            line: offset.map(|o| line_of(text, o)),
            expected,
        };
    }
    if let Some(key) = quoted("missing field `") {
        let offset = err.span().map(|s| s.start);
        let table = offset.map(|o| table_at(text, o, false)).unwrap_or_default();
        return SimError::MissingKey {
            key: dotted(&table, &key),
            line: offset.map(|o| line_of(text, o)),
        };
    }
    // Any other error (bad syntax, a wrong type or length): one line, with the key whose
    // value it is about (the name before `=` on the error's line) and the line.
    let offset = err.span().map(|s| s.start.min(text.len()));
    let key = offset.and_then(|o| {
        let line_start = text[..o].rfind('\n').map_or(0, |i| i + 1);
        let line = &text[line_start..];
        // A table read as a whole (the tagged `world` and `faults` tables) is named by its
        // header.
        let first = line.lines().next().unwrap_or_default().trim();
        if first.starts_with('[') {
            return Some(table_at(text, o, false));
        }
        let (name, _) = line.split_once('=')?;
        let name = name.trim();
        let plain = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_alphanumeric() || c == '_' || c == '-' || c == '.');
        plain.then(|| {
            let table = dotted(&table_at(text, o, false), &inline_tables(text, o));
            dotted(table.trim_end_matches('.'), name)
        })
    });
    SimError::Syntax {
        key,
        line: offset.map(|o| line_of(text, o)),
        message: message.trim().replace('\n', " "),
    }
}

/// The byte offset of `key = …` starting within `text[start..end]` (a key, not the end of
/// a longer name), if it is there.
fn key_in(text: &str, start: usize, end: usize, key: &str) -> Option<usize> {
    let region = text.get(start..)?;
    region
        .match_indices(key)
        .take_while(|(i, _)| start + i <= end)
        .find(|(i, _)| {
            let before = region[..*i].chars().next_back();
            let after = region[i + key.len()..].trim_start();
            !before.is_some_and(|c| c.is_alphanumeric() || c == '_') && after.starts_with('=')
        })
        .map(|(i, _)| start + i)
}

/// The dotted path of the inline tables (`name = { … }`) open at `offset` on its line,
/// e.g. `past_pose` for a key inside `past_pose = { kind = "seed", … }`.
fn inline_tables(text: &str, offset: usize) -> String {
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let mut open: Vec<String> = Vec::new();
    let mut name_start = 0;
    let line = &text[line_start..offset];
    for (i, c) in line.char_indices() {
        match c {
            '{' => {
                let name = line[name_start..i].trim().trim_end_matches('=').trim();
                open.push(name.to_string());
                name_start = i + 1;
            }
            '}' => {
                open.pop();
                name_start = i + 1;
            }
            ',' => name_start = i + 1,
            _ => {}
        }
    }
    open.join(".")
}

fn dotted(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Byte offset of the first line `key = …` (outside comments).
fn find_key_line(text: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return Some(offset + (line.len() - trimmed.len()));
        }
        offset += line.len();
    }
    None
}

/// The dotted table path in force at byte `offset`: the last `[table]` or `[[array]]`
/// header at or before it, an array's element index counted, e.g. `faults[1]`. When the
/// offset lies on a header line itself and `header_is_key` (an unknown table's name), the
/// result is that header's parent table.
fn table_at(text: &str, offset: usize, header_is_key: bool) -> String {
    let mut table = String::new();
    let mut counts: std::collections::HashMap<String, usize> = Default::default();
    let mut pos = 0;
    for line in text.split_inclusive('\n') {
        if pos > offset {
            break;
        }
        let on_this_line = offset < pos + line.len();
        pos += line.len();
        let l = line.trim();
        let header = if let Some(name) = l.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
            Some((name.trim().to_string(), true))
        } else {
            l.strip_prefix('[')
                .and_then(|r| r.split(']').next())
                .map(|name| (name.trim().to_string(), false))
        };
        let Some((name, is_array)) = header else {
            continue;
        };
        if on_this_line && header_is_key {
            return name
                .rsplit_once('.')
                .map(|(p, _)| p.to_string())
                .unwrap_or_default();
        }
        if is_array {
            let n = counts.entry(name.clone()).or_insert(0);
            table = format!("{name}[{n}]");
            *n += 1;
        } else {
            table = name;
        }
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_paths() {
        let text =
            "a = 1\n[camera]\nx = 1\n[[faults]]\nk = 1\n[[faults]]\nk = 2\n[camera.mount]\nz = 1\n";
        assert_eq!(table_at(text, 0, true), "");
        assert_eq!(table_at(text, text.find("x = 1").unwrap(), true), "camera");
        assert_eq!(
            table_at(text, text.find("k = 1").unwrap(), true),
            "faults[0]"
        );
        assert_eq!(
            table_at(text, text.find("k = 2").unwrap(), true),
            "faults[1]"
        );
        assert_eq!(
            table_at(text, text.find("z = 1").unwrap(), true),
            "camera.mount"
        );
        // On a header line: the header's parent (an unknown table) or the table itself.
        let mount = text.find("mount]").unwrap();
        assert_eq!(table_at(text, mount, true), "camera");
        assert_eq!(table_at(text, mount, false), "camera.mount");
        assert_eq!(line_of(text, text.find("z = 1").unwrap()), 9);
    }
}
