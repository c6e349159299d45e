//! Finds the key a deserialization error is about. serde reports a wrong type
//! inside an internally tagged enum (every object node, the camera) without
//! the field, and the parsers then point at the enclosing table or at the end
//! of the object, so "invalid type: string, expected f32" would leave the
//! user searching the whole tree. Here the document, parsed again as a plain
//! tree, is cut down while the error stays the same: a key that can go
//! without changing the error is not the culprit, and the one key that
//! cannot is followed down until a value is reached.

use std::ops::Range;

use serde::de::DeserializeOwned;

/// Deserializations tried at most: the error path must not cost more than a
/// moment even for an enormous document (each try parses all of it).
const MAX_TRIES: usize = 400;

/// Values deserialized at most over all tries (a try of a document of `n`
/// values costs `n`): large documents get fewer tries, so that finding the
/// culprit costs a bounded multiple of one parse, however many keys the
/// document has. 400 tries of a 5,000-value scene; 9 of one of 200,000.
const MAX_WORK: usize = 2_000_000;

/// A parsed document as a plain tree of maps, arrays and values.
pub(super) trait Tree: Clone {
    /// The error of deserializing the whole document as `T`, if any.
    fn error<T: DeserializeOwned>(&self) -> Option<String>;
    fn keys(&self) -> Option<Vec<String>>;
    fn take(&mut self, key: &str) -> Option<Self>;
    fn put(&mut self, key: String, value: Self);
    fn child_mut(&mut self, key: &str) -> Option<&mut Self>;
    fn child(&self, key: &str) -> Option<&Self>;
    /// An array's length, when every item is a map (a list of nodes, lights…).
    fn tables_len(&self) -> Option<usize>;
    fn element(&self, index: usize) -> Option<&Self>;
    fn element_mut(&mut self, index: usize) -> Option<&mut Self>;
    fn keep(&mut self, range: Range<usize>);
}

/// How many values (tables, arrays and scalars) `document` holds.
fn size<V: Tree>(document: &V) -> usize {
    let mut count = 0;
    let mut pending = vec![document];
    while let Some(value) = pending.pop() {
        count += 1;
        if let Some(keys) = value.keys() {
            pending.extend(keys.iter().filter_map(|key| value.child(key)));
        } else {
            pending.extend((0..).map_while(|i| value.element(i)));
        }
    }
    count
}

/// The path of the one key called `name` in `document`, or `None` when
/// there is none or more than one. One walk over the document: an unknown
/// key that occurs once needs no tries at all.
fn only_key_named<V: Tree>(document: &V, name: &str) -> Option<Vec<String>> {
    let mut found = None;
    let mut pending: Vec<(&V, Vec<String>)> = vec![(document, Vec::new())];
    while let Some((value, path)) = pending.pop() {
        if let Some(keys) = value.keys() {
            for key in keys {
                let Some(child) = value.child(&key) else {
                    continue;
                };
                let mut at = path.clone();
                at.push(key.clone());
                if key == name {
                    if found.is_some() {
                        return None;
                    }
                    found = Some(at.clone());
                }
                if child.keys().is_some() || child.element(0).is_some() {
                    pending.push((child, at));
                }
            }
        } else {
            for (i, item) in (0..)
                .map_while(|i| value.element(i).map(|v| (i, v)))
                .collect::<Vec<_>>()
            {
                if item.keys().is_some() || item.element(0).is_some() {
                    let mut at = path.clone();
                    at.push(i.to_string());
                    pending.push((item, at));
                }
            }
        }
    }
    found
}

/// The key path a deserialization `message` about `document` is about: for
/// an unknown field whose name occurs once in the document, that key (found
/// in one walk); otherwise what `culprit` finds.
pub(super) fn blame<T: DeserializeOwned, V: Tree>(
    document: V,
    message: &str,
    unknown_variant: bool,
) -> Option<Vec<String>> {
    let unknown = message
        .strip_prefix("unknown field `")
        .and_then(|rest| rest.split_once('`'))
        .map(|(name, _)| name);
    if let Some(path) = unknown.and_then(|name| only_key_named(&document, name)) {
        return Some(path);
    }
    culprit::<T, V>(document, unknown_variant)
}

#[derive(Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn at<'a, V: Tree>(root: &'a V, path: &[Step]) -> &'a V {
    path.iter().fold(root, |value, step| match step {
        Step::Key(key) => value.child(key).expect("the path was walked"),
        Step::Index(i) => value.element(*i).expect("the path was walked"),
    })
}

fn at_mut<'a, V: Tree>(root: &'a mut V, path: &[Step]) -> &'a mut V {
    path.iter().fold(root, |value, step| match step {
        Step::Key(key) => value.child_mut(key).expect("the path was walked"),
        Step::Index(i) => value.element_mut(*i).expect("the path was walked"),
    })
}

/// The key path (array items by their index in the file) of the value that
/// makes `document` fail to deserialize as `T`, or `None` when it does not
/// fail as a tree or no key could be singled out. `unknown_variant` says the
/// error is about a tag's value (`type = "teapot"`), so the tag itself may
/// be the culprit; otherwise a tag is only needed to reach the fields.
pub(super) fn culprit<T: DeserializeOwned, V: Tree>(
    mut document: V,
    unknown_variant: bool,
) -> Option<Vec<String>> {
    let max_tries = MAX_TRIES.min((MAX_WORK / size(&document)).max(2));
    let target = document.error::<T>()?;
    let missing = target.starts_with("missing field");
    let mut tries = 1;
    let mut still_fails = |document: &V| {
        tries += 1;
        (tries <= max_tries).then(|| document.error::<T>().as_deref() == Some(target.as_str()))
    };
    let mut path: Vec<Step> = Vec::new();
    let mut shown: Vec<String> = Vec::new();
    loop {
        let here = at(&document, &path);
        if let Some(keys) = here.keys() {
            // Take keys out one by one, keeping out those the error survives.
            let mut needed = Vec::new();
            for key in keys {
                let Some(value) = at_mut(&mut document, &path).take(&key) else {
                    continue;
                };
                if !still_fails(&document)? {
                    at_mut(&mut document, &path).put(key.clone(), value);
                    needed.push(key);
                }
            }
            // A missing field is the fault of the table that lacks it, so
            // only a table can hold the culprit: a scalar whose removal
            // changes the error is just another required field.
            let holds_tables = |key: &String| {
                let value = at(&document, &path).child(key);
                value.is_some_and(|v| v.keys().is_some() || v.tables_len().is_some())
            };
            let culprit = needed
                .iter()
                .filter(|k| !missing || holds_tables(k))
                .find(|k| k.as_str() != "type")
                .or_else(|| needed.first().filter(|_| unknown_variant));
            let Some(key) = culprit.cloned() else {
                return Some(shown);
            };
            path.push(Step::Key(key.clone()));
            shown.push(key);
        } else if let Some(len) = here.tables_len() {
            // Halve the list, keeping the half that still fails.
            let mut first = 0;
            let mut len = len;
            while len > 1 {
                let half = len / 2;
                let saved = at(&document, &path).clone();
                at_mut(&mut document, &path).keep(0..half);
                if still_fails(&document)? {
                    len = half;
                    continue;
                }
                *at_mut(&mut document, &path) = saved;
                at_mut(&mut document, &path).keep(half..len);
                if !still_fails(&document)? {
                    // Only the items together fail: the list is the culprit.
                    return Some(shown);
                }
                first += half;
                len -= half;
            }
            if len == 0 {
                return Some(shown);
            }
            path.push(Step::Index(0));
            shown.push(first.to_string());
        } else {
            return Some(shown);
        }
    }
}

impl Tree for toml::Value {
    fn error<T: DeserializeOwned>(&self) -> Option<String> {
        T::deserialize(self.clone())
            .err()
            .map(|err| err.message().to_owned())
    }

    fn keys(&self) -> Option<Vec<String>> {
        self.as_table().map(|t| t.keys().cloned().collect())
    }

    fn take(&mut self, key: &str) -> Option<Self> {
        self.as_table_mut()?.remove(key)
    }

    fn put(&mut self, key: String, value: Self) {
        if let Some(table) = self.as_table_mut() {
            table.insert(key, value);
        }
    }

    fn child_mut(&mut self, key: &str) -> Option<&mut Self> {
        self.as_table_mut()?.get_mut(key)
    }

    fn child(&self, key: &str) -> Option<&Self> {
        self.as_table()?.get(key)
    }

    fn tables_len(&self) -> Option<usize> {
        let items = self.as_array()?;
        items
            .iter()
            .all(toml::Value::is_table)
            .then_some(items.len())
    }

    fn element(&self, index: usize) -> Option<&Self> {
        self.as_array()?.get(index)
    }

    fn element_mut(&mut self, index: usize) -> Option<&mut Self> {
        self.as_array_mut()?.get_mut(index)
    }

    fn keep(&mut self, range: Range<usize>) {
        if let Some(items) = self.as_array_mut() {
            *items = items.drain(range).collect();
        }
    }
}

impl Tree for serde_json::Value {
    fn error<T: DeserializeOwned>(&self) -> Option<String> {
        T::deserialize(self).err().map(|err| err.to_string())
    }

    fn keys(&self) -> Option<Vec<String>> {
        self.as_object().map(|m| m.keys().cloned().collect())
    }

    fn take(&mut self, key: &str) -> Option<Self> {
        self.as_object_mut()?.remove(key)
    }

    fn put(&mut self, key: String, value: Self) {
        if let Some(map) = self.as_object_mut() {
            map.insert(key, value);
        }
    }

    fn child_mut(&mut self, key: &str) -> Option<&mut Self> {
        self.as_object_mut()?.get_mut(key)
    }

    fn child(&self, key: &str) -> Option<&Self> {
        self.as_object()?.get(key)
    }

    fn tables_len(&self) -> Option<usize> {
        let items = self.as_array()?;
        items
            .iter()
            .all(serde_json::Value::is_object)
            .then_some(items.len())
    }

    fn element(&self, index: usize) -> Option<&Self> {
        self.as_array()?.get(index)
    }

    fn element_mut(&mut self, index: usize) -> Option<&mut Self> {
        self.as_array_mut()?.get_mut(index)
    }

    fn keep(&mut self, range: Range<usize>) {
        if let Some(items) = self.as_array_mut() {
            *items = items.drain(range).collect();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::scene::SceneFile;

    thread_local! {
        static DESERIALIZED: Cell<usize> = const { Cell::new(0) };
    }

    /// A scene file that counts its deserializations, on this thread: the
    /// cost of blaming a key, in the unit that makes it (each try parses
    /// the whole document), whatever else the machine is doing.
    struct Counted;

    impl<'de> serde::Deserialize<'de> for Counted {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            DESERIALIZED.with(|n| n.set(n.get() + 1));
            SceneFile::deserialize(d).map(|_| Counted)
        }
    }

    fn counted(blame: impl FnOnce() -> Option<Vec<String>>) -> (Option<String>, usize) {
        DESERIALIZED.with(|n| n.set(0));
        let path = blame().map(|p| p.join("."));
        (path, DESERIALIZED.with(Cell::get))
    }

    #[test]
    fn an_unknown_key_that_occurs_once_costs_no_try() {
        let text = format!(
            "version = 1\n{}[object]\ntype = \"sphere\"\nradius = 1.0\n",
            (0..200_000)
                .map(|i| format!("key_{i:06} = 1\n"))
                .collect::<String>()
        );
        let document: toml::Value = toml::from_str(&text).unwrap();
        let message = "unknown field `key_000000`, expected one of `version`";
        let (path, tries) = counted(|| blame::<Counted, _>(document, message, false));
        assert_eq!(path.as_deref(), Some("key_000000"));
        assert_eq!(tries, 0);
    }

    #[test]
    fn tries_cost_at_most_the_work_bound() {
        // A wrong type in one of many children: found by halving the list
        // while the budget lasts, and given up on (no key, the error
        // still said) once a try would pass MAX_WORK values in all.
        for (children, bad, found) in [
            (100, 61, true),
            (10_000, 6543, true),
            (200_000, 176_543, false),
        ] {
            let mut items = vec!["{\"type\":\"sphere\",\"radius\":1.0}"; children];
            items[bad] = "{\"type\":\"sphere\",\"radius\":[1.0]}";
            let text = format!(
                "{{\"version\":1,\"object\":{{\"type\":\"union\",\"children\":[{}]}}}}",
                items.join(",")
            );
            let document: serde_json::Value = serde_json::from_str(&text).unwrap();
            let budget = MAX_TRIES.min((MAX_WORK / size(&document)).max(2));
            let (path, tries) = counted(|| culprit::<Counted, _>(document, false));
            assert!(
                tries <= budget,
                "{children} children: {tries} deserializations, budget {budget}"
            );
            let expected = format!("object.children.{bad}.radius");
            assert_eq!(
                path.as_deref() == Some(expected.as_str()),
                found,
                "{children} children: {path:?} in {tries} of {budget}"
            );
        }
    }

    fn toml_culprit(text: &str) -> Option<String> {
        let value: toml::Value = toml::from_str(text).unwrap();
        culprit::<SceneFile, _>(value, false).map(|p| p.join("."))
    }

    #[test]
    fn finds_a_wrong_type_deep_in_the_tree() {
        let text = "version = 1\n[object]\ntype = \"union\"\n[[object.children]]\ntype = \"sphere\"\nradius = 1.0\n[[object.children]]\ntype = \"sphere\"\nradius = \"big\"\n";
        assert_eq!(
            toml_culprit(text).as_deref(),
            Some("object.children.1.radius")
        );
        let text =
            "version = 1\n[render]\nwidth = \"wide\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n";
        assert_eq!(toml_culprit(text).as_deref(), Some("render.width"));
    }

    #[test]
    fn a_missing_field_blames_its_table() {
        let text = "version = 1\n[render]\nwidth = 8\n";
        assert_eq!(toml_culprit(text).as_deref(), Some(""));
        let text = "version = 1\n[object]\ntype = \"translate\"\noffset = [1.0, 0.0, 0.0]\nchild = { type = \"sphere\" }\n";
        assert_eq!(toml_culprit(text).as_deref(), Some("object.child"));
    }

    #[test]
    fn finds_the_bad_item_of_a_long_list_in_few_tries() {
        let mut children = vec!["{\"type\":\"sphere\",\"radius\":1.0}"; 10_000];
        children[6543] = "{\"type\":\"sphere\",\"radius\":[1.0]}";
        let text = format!(
            "{{\"version\":1,\"object\":{{\"type\":\"union\",\"children\":[{}]}}}}",
            children.join(",")
        );
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        let path = culprit::<SceneFile, _>(value, false).unwrap();
        assert_eq!(path.join("."), "object.children.6543.radius");
    }

    #[test]
    fn a_document_that_deserializes_blames_nothing() {
        let text = "version = 1\n[object]\ntype = \"sphere\"\nradius = 1.0\n";
        assert_eq!(toml_culprit(text), None);
    }
}
