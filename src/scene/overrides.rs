//! `--set KEY=VALUE`: scene values replaced from the command line by their
//! dotted path, for parameter sweeps without editing files. An override
//! edits the scene document (as `[[animate]]` does) before it is typed and
//! validated, so a bad value meets exactly the checks the file's own value
//! would, and its error names the override instead of a line of the file.

use toml::Value;

use crate::suggest;

/// One `KEY=VALUE`, as given.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The dotted path, e.g. `object.children.0.radius`.
    pub(crate) key: String,
    pub(crate) value: Value,
    /// `KEY=VALUE` as the user wrote it, for messages and the file header.
    pub(crate) text: String,
}

impl std::str::FromStr for Override {
    type Err = String;

    /// `KEY=VALUE`, VALUE a TOML value (`128`, `0.5`, `[1, 2, 3]`, `true`,
    /// `"text"`); a VALUE that is no TOML value is taken as a string, so
    /// `shading.model=lit` needs no quotes.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let (key, value) = text
            .split_once('=')
            .ok_or_else(|| format!("expected KEY=VALUE, got {text:?}"))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|part| part.trim().is_empty()) {
            return Err(format!(
                "{key:?} is not a dotted key path such as render.max_steps"
            ));
        }
        let value = value.trim();
        let value = toml::from_str::<toml::Table>(&format!("value = {value}"))
            .ok()
            .and_then(|mut table| table.remove("value"))
            .unwrap_or_else(|| Value::String(value.to_owned()));
        Ok(Self {
            key: key.to_owned(),
            value,
            text: text.trim().to_owned(),
        })
    }
}

/// Sets `key` in `document` (the scene file as a TOML tree, which unlike
/// JSON holds an infinite miss depth) to `value`. A table may gain its last
/// key (the typed scene then says whether it exists); arrays are indexed
/// from 0 and do not grow.
pub(crate) fn apply(document: &mut Value, key: &str, value: Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut target = document;
    for (depth, part) in parts.iter().enumerate() {
        let parent = parts[..depth].join(".");
        let last = depth + 1 == parts.len();
        target = match target {
            Value::Table(map) => {
                if !map.contains_key(*part) && !last {
                    let known: Vec<String> = map.keys().map(|k| format!("`{k}`")).collect();
                    let place = if depth == 0 {
                        "the scene".to_owned()
                    } else {
                        format!("`{parent}`")
                    };
                    return Err(suggest::with_suggestion(&format!(
                        "unknown field `{part}` in {place}, expected one of {}",
                        known.join(", ")
                    )));
                }
                map.entry(part.to_string()).or_insert(Value::Boolean(false))
            }
            Value::Array(items) => {
                let count = items.len();
                part.parse::<usize>()
                    .ok()
                    .and_then(|i| items.get_mut(i))
                    .ok_or_else(|| {
                        format!("`{parent}` has {count} entries, indexed from 0: no `{part}`")
                    })?
            }
            _ => {
                return Err(format!(
                    "`{parent}` is a single value, not a table or array, so it has no `{part}`"
                ))
            }
        };
    }
    *target = value;
    Ok(())
}

/// Removes `key` from `document`, so that the typed scene gives it its
/// default; a key already absent (or under an absent table) is no error.
pub(crate) fn remove(document: &mut Value, key: &str) -> Result<(), String> {
    let Some((parent, last)) = key.rsplit_once('.') else {
        if let Value::Table(map) = document {
            map.remove(key);
        }
        return Ok(());
    };
    let mut target = document;
    for part in parent.split('.') {
        target = match target {
            Value::Table(map) => match map.get_mut(part) {
                Some(value) => value,
                None => return Ok(()),
            },
            _ => return Err(format!("`{parent}` is not a table, so it has no `{last}`")),
        };
    }
    match target {
        Value::Table(map) => {
            map.remove(last);
            Ok(())
        }
        _ => Err(format!("`{parent}` is not a table, so it has no `{last}`")),
    }
}

/// Whether an error about `error_key` may come from overriding `key`: one
/// holds the other.
pub(crate) fn concerns(key: &str, error_key: &str) -> bool {
    let within = |inner: &str, outer: &str| {
        inner == outer
            || inner
                .strip_prefix(outer)
                .is_some_and(|rest| rest.starts_with('.'))
    };
    within(error_key, key) || within(key, error_key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_toml_or_else_strings() {
        let parse = |text: &str| text.parse::<Override>().unwrap().value;
        assert_eq!(parse("render.max_steps=128"), Value::Integer(128));
        assert_eq!(parse("camera.fov = 30.5"), Value::Float(30.5));
        assert_eq!(parse("shading.model=lit"), Value::from("lit"));
        assert_eq!(parse("shading.model=\"lit\""), Value::from("lit"));
        assert_eq!(
            parse("camera.position=[0, 1.5, -4]"),
            Value::Array(vec![
                Value::Integer(0),
                Value::Float(1.5),
                Value::Integer(-4)
            ])
        );
        assert_eq!(parse("render.miss_depth=inf"), Value::Float(f64::INFINITY));
        assert!("render.max_steps".parse::<Override>().is_err());
        assert!("render..max_steps=1".parse::<Override>().is_err());
    }

    #[test]
    fn apply_walks_tables_and_arrays() {
        let mut document: Value =
            toml::from_str("[object]\nchildren = [{ radius = 1.0 }]\n").unwrap();
        apply(&mut document, "object.children.0.radius", Value::from(0.5)).unwrap();
        assert_eq!(
            document["object"]["children"][0]["radius"],
            Value::Float(0.5)
        );
        apply(&mut document, "object.children.0.center", Value::from(2)).unwrap();
        assert_eq!(
            document["object"]["children"][0]["center"],
            Value::Integer(2)
        );
        let err = apply(&mut document, "object.children.3.radius", Value::from(1)).unwrap_err();
        assert!(err.contains("has 1 entries"), "{err}");
        let err = apply(&mut document, "objekt.radius", Value::from(1)).unwrap_err();
        assert!(err.contains("did you mean `object`"), "{err}");
        let err = apply(&mut document, "object.children.0.radius.x", Value::from(1)).unwrap_err();
        assert!(err.contains("single value"), "{err}");
    }

    #[test]
    fn remove_takes_a_key_out_and_leaves_absent_ones() {
        let mut document: Value = toml::from_str("[output]\ndeep = \"d.exr\"\n").unwrap();
        remove(&mut document, "output.deep").unwrap();
        assert_eq!(document["output"].as_table().map(|t| t.len()), Some(0));
        remove(&mut document, "output.deep").unwrap();
        remove(&mut document, "render.width").unwrap();
        let mut document: Value = toml::from_str("output = 1\n").unwrap();
        let err = remove(&mut document, "output.deep").unwrap_err();
        assert!(err.contains("not a table"), "{err}");
    }
}
