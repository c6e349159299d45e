//! "Did you mean …?" for misspelt keys and type names: serde reports the
//! unknown name and the expected ones; this picks the closest. Batch
//! manifests and the AOV and view lists use it too.

/// Appends a suggestion to serde's "unknown field/variant `x`, expected one
/// of `a`, `b`" messages when one expected name is close to `x`.
pub fn with_suggestion(message: &str) -> String {
    let Some(unknown) = between(message, "unknown field `", "`")
        .or_else(|| between(message, "unknown variant `", "`"))
        .or_else(|| between(message, "unknown material `", "`"))
    else {
        return message.to_owned();
    };
    let Some((_, expected)) = message.split_once("expected ") else {
        return message.to_owned();
    };
    let candidates = expected.split('`').skip(1).step_by(2);
    match nearest(unknown, candidates) {
        Some(name) => format!("{message}; did you mean `{name}`?"),
        None => message.to_owned(),
    }
}

/// The candidate `unknown` is closest to: the shortest that it begins
/// (`out` for `output`, at least 3 characters typed), or else the nearest
/// within a third of its length in edits (at least 2); `None` when none is
/// close.
pub fn nearest<'a>(
    unknown: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let candidates: Vec<&str> = candidates.into_iter().collect();
    let begun = candidates
        .iter()
        .filter(|c| unknown.chars().count() >= 3 && c.starts_with(unknown))
        .min_by_key(|c| c.len());
    if let Some(name) = begun {
        return Some(name);
    }
    candidates
        .iter()
        .map(|c| (edit_distance(unknown, c), *c))
        .min_by_key(|(d, _)| *d)
        .filter(|(distance, _)| *distance <= (unknown.len() / 3).max(2))
        .map(|(_, name)| name)
}

fn between<'a>(text: &'a str, start: &str, end: &str) -> Option<&'a str> {
    let from = text.find(start)? + start.len();
    let to = text[from..].find(end)? + from;
    Some(&text[from..to])
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut current = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let substitution = previous[j] + usize::from(ca != *cb);
            current.push(substitution.min(previous[j + 1] + 1).min(current[j] + 1));
        }
        previous = current;
    }
    previous[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggests_the_nearest_name() {
        let message = "unknown variant `spehre`, expected one of `sphere`, `box`, `torus`";
        assert!(with_suggestion(message).ends_with("did you mean `sphere`?"));
        let message = "unknown field `radis`, expected `radius` or `center`";
        assert!(with_suggestion(message).ends_with("did you mean `radius`?"));
    }

    #[test]
    fn a_name_cut_short_gets_the_name_it_begins() {
        let message = "unknown field `out`, expected one of `scene`, `output`, `png`";
        assert!(with_suggestion(message).ends_with("did you mean `output`?"));
        assert_eq!(nearest("ou", ["output"]), None);
        assert_eq!(nearest("norm", ["normal", "normals_x"]), Some("normal"));
    }

    #[test]
    fn no_suggestion_when_nothing_is_close() {
        let message = "unknown field `colour_space`, expected one of `width`, `height`";
        assert_eq!(with_suggestion(message), message);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }
}
