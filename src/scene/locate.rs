//! Maps byte offsets and key paths of a TOML document back to line and column,
//! so errors found after parsing still point into the user's file.

use toml::de::{DeTable, DeValue};

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// Line and column of the value at `key` (a path of table keys and array
/// indices), or of the deepest part of the path that exists.
pub fn key_position(text: &str, key: &[String]) -> Option<(usize, usize)> {
    spans(text, key).map(|(_, value)| line_column(text, value))
}

/// As `key_position`, but of the key itself where the path ends in one (an
/// unknown key is at fault for its name, not its value).
pub fn key_name_position(text: &str, key: &[String]) -> Option<(usize, usize)> {
    spans(text, key).map(|(name, value)| line_column(text, name.unwrap_or(value)))
}

/// Where the deepest part of `key` that exists starts: its name (for a
/// table key) and its value.
fn spans(text: &str, key: &[String]) -> Option<(Option<usize>, usize)> {
    let document = DeTable::parse(text).ok()?;
    let root = document.get_ref();
    let mut value: Option<&DeValue<'_>> = None;
    let mut found = None;
    for part in key {
        let next = match value {
            None => root
                .get_key_value(part.as_str())
                .map(|(k, v)| (Some(k.span().start), v)),
            Some(DeValue::Table(table)) => table
                .get_key_value(part.as_str())
                .map(|(k, v)| (Some(k.span().start), v)),
            Some(DeValue::Array(items)) => part
                .parse::<usize>()
                .ok()
                .and_then(|i| items.get(i))
                .map(|v| (None, v)),
            Some(_) => None,
        };
        let Some((name, next)) = next else { break };
        found = Some((name, next.span().start));
        value = Some(next.get_ref());
    }
    found
}

/// The key path of the innermost key or value at byte `offset`, for errors
/// whose position is all a parser gives; `None` outside every key.
pub fn key_at(text: &str, offset: usize) -> Option<Vec<String>> {
    let document = DeTable::parse(text).ok()?;
    let mut path = Vec::new();
    find(&entries_of(document.get_ref()), offset, &mut path).then_some(path)
}

type Entry<'a, 'i> = (
    String,
    std::ops::Range<usize>,
    &'a toml::Spanned<DeValue<'i>>,
);

fn entries_of<'a, 'i>(table: &'a DeTable<'i>) -> Vec<Entry<'a, 'i>> {
    table
        .iter()
        .map(|(k, v)| (k.get_ref().to_string(), k.span(), v))
        .collect()
}

/// Depth first, since a table under a `[header]` spans only its header.
fn find(entries: &[Entry<'_, '_>], offset: usize, path: &mut Vec<String>) -> bool {
    for (key, key_span, value) in entries {
        path.push(key.clone());
        let inner: Vec<Entry<'_, '_>> = match value.get_ref() {
            DeValue::Table(table) => entries_of(table),
            DeValue::Array(items) => items
                .iter()
                .enumerate()
                .map(|(i, v)| (i.to_string(), v.span(), v))
                .collect(),
            _ => Vec::new(),
        };
        if find(&inner, offset, path)
            || key_span.contains(&offset)
            || value.span().contains(&offset)
        {
            return true;
        }
        path.pop();
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_become_line_and_column() {
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
        assert_eq!(line_column("ab", 0), (1, 1));
    }

    #[test]
    fn keys_are_found_in_nested_tables() {
        let text = "a = 1\n[b]\nc = 2\n[b.d]\ne = 3\n";
        let path = |p: &[&str]| p.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(key_position(text, &path(&["b", "c"])), Some((3, 5)));
        assert_eq!(key_position(text, &path(&["b", "d", "e"])), Some((5, 5)));
        assert_eq!(key_position(text, &path(&["a"])), Some((1, 5)));
        let text = "[o]\n[[o.children]]\nr = 1\n[[o.children]]\nr = 2\n";
        assert_eq!(
            key_position(text, &path(&["o", "children", "1", "r"])),
            Some((5, 5))
        );
    }

    #[test]
    fn offsets_become_key_paths() {
        let text = "a = 1\n[b]\nc = { d = [1, 2, \"x\"] }\n";
        let offset = text.find("\"x\"").unwrap();
        assert_eq!(
            key_at(text, offset),
            Some(vec!["b".into(), "c".into(), "d".into(), "2".into()])
        );
        assert_eq!(key_at(text, 4), Some(vec!["a".into()]));
    }
}
