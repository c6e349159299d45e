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
    let document = DeTable::parse(text).ok()?;
    let root = document.get_ref();
    let mut value: Option<&DeValue<'_>> = None;
    let mut found = None;
    for part in key {
        let next = match value {
            None => root.get_key_value(part.as_str()).map(|(_, v)| v),
            Some(DeValue::Table(table)) => table.get_key_value(part.as_str()).map(|(_, v)| v),
            Some(DeValue::Array(items)) => part.parse::<usize>().ok().and_then(|i| items.get(i)),
            Some(_) => None,
        };
        let Some(next) = next else { break };
        found = Some(next.span());
        value = Some(next.get_ref());
    }
    found.map(|span| line_column(text, span.start))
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
}
