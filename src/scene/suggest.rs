//! "Did you mean …?" for misspelt keys and type names: serde reports the
//! unknown name and the expected ones; this picks the closest.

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
    let best = candidates
        .map(|c| (edit_distance(unknown, c), c))
        .min_by_key(|(d, _)| *d);
    match best {
        Some((distance, name)) if distance <= (unknown.len() / 3).max(2) => {
            format!("{message}; did you mean `{name}`?")
        }
        _ => message.to_owned(),
    }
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
    fn no_suggestion_when_nothing_is_close() {
        let message = "unknown field `colour_space`, expected one of `width`, `height`";
        assert_eq!(with_suggestion(message), message);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }
}
