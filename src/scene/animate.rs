//! Keyframed parameters: `[[animate]]` entries that make numbers of the
//! camera, lights, object tree, materials or shading functions of time. They
//! act on the scene document itself (serialized, edited at the dotted path,
//! read back), so any number a scene file can hold can be animated without
//! code per field, and an animated scene is validated and compiled exactly as
//! a still one.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::InvalidValue;
use crate::suggest;

/// The top-level sections whose values may be animated. The others (render
/// settings, version, output, the animations) fix what a sequence is.
pub(crate) const ANIMATABLE: [&str; 5] = ["camera", "lights", "object", "materials", "shading"];

/// One animated value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Animation {
    /// Dotted path of the value, e.g. `camera.position` or `lights.0.position.1`.
    pub path: String,
    /// `[time_seconds, value]` pairs, strictly increasing in time.
    pub keys: Vec<Key>,
    /// How values between keys are found; linear unless the file says.
    #[serde(default)]
    pub interpolation: Interpolation,
}

/// A value at a time: `[time_seconds, value]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(expecting = "a [time_seconds, value] pair")]
pub struct Key(pub f32, pub KeyValue);

/// A number, or an array of numbers for a vector such as a position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "a number or an array of numbers")]
pub enum KeyValue {
    /// A number, for a path that names one (`camera.fov`).
    Number(f32),
    /// As many numbers as the array the path names (`camera.position`).
    Array(Vec<f32>),
}

impl KeyValue {
    fn numbers(&self) -> &[f32] {
        match self {
            KeyValue::Number(x) => std::slice::from_ref(x),
            KeyValue::Array(xs) => xs,
        }
    }

    fn shape(&self) -> Shape {
        match self {
            KeyValue::Number(_) => Shape::Number,
            KeyValue::Array(xs) => Shape::Array(xs.len()),
        }
    }

    fn to_json(&self) -> Value {
        match self {
            KeyValue::Number(x) => Value::from(*x),
            KeyValue::Array(xs) => Value::Array(xs.iter().map(|x| Value::from(*x)).collect()),
        }
    }
}

/// How values between two keys are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Straight lines between keys.
    #[default]
    Linear,
    /// Smoothstep-eased between keys: each segment starts and ends at rest.
    Smooth,
}

impl Animation {
    /// The value at `time`: interpolated between the keys around it, the
    /// first key's value before the first key and the last's after the last.
    /// `None` only when there are no keys (which a loaded scene never has).
    pub fn value_at(&self, time: f32) -> Option<KeyValue> {
        let first = self.keys.first()?;
        let after = self.keys.partition_point(|key| key.0 <= time);
        if after == 0 {
            return Some(first.1.clone());
        }
        let Some(next) = self.keys.get(after) else {
            return self.keys.last().map(|key| key.1.clone());
        };
        let previous = &self.keys[after - 1];
        let mut u =
            (f64::from(time) - f64::from(previous.0)) / (f64::from(next.0) - f64::from(previous.0));
        if self.interpolation == Interpolation::Smooth {
            u = u * u * (3.0 - 2.0 * u);
        }
        // Weights rather than `a + (b - a) * u`: exact at both keys, and no
        // overflow between huge values of opposite sign.
        let mix = |a: f32, b: f32| (f64::from(a) * (1.0 - u) + f64::from(b) * u) as f32;
        let (a, b) = (previous.1.numbers(), next.1.numbers());
        Some(match &previous.1 {
            KeyValue::Number(_) => KeyValue::Number(mix(a[0], b[0])),
            KeyValue::Array(_) => {
                KeyValue::Array(a.iter().zip(b).map(|(a, b)| mix(*a, *b)).collect())
            }
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Shape {
    Number,
    Array(usize),
}

impl Shape {
    fn describe(self) -> String {
        match self {
            Shape::Number => "a number".into(),
            Shape::Array(1) => "an array of 1 number".into(),
            Shape::Array(n) => format!("an array of {n} numbers"),
        }
    }
}

fn parts(path: &str) -> Vec<&str> {
    path.split('.').collect()
}

/// Checks every animation against `document` (the scene file serialized):
/// the path names a number or an array of numbers there, and the keys are
/// finite, of that shape and in strictly increasing time.
pub(crate) fn check(animations: &[Animation], document: &Value) -> Result<(), InvalidValue> {
    for (i, animation) in animations.iter().enumerate() {
        let index = i.to_string();
        let at = |key: &[&str], message: String| {
            let mut full = vec!["animate", index.as_str()];
            full.extend_from_slice(key);
            InvalidValue::at(&full, message)
        };
        let path = animation.path.as_str();
        let shape = target_shape(document, path).map_err(|message| at(&["path"], message))?;
        if let Some(earlier) = animations[..i].iter().position(|a| a.path == path) {
            return Err(at(
                &["path"],
                format!("`{path}` is animated by animate.{earlier} already"),
            ));
        }
        if animation.keys.is_empty() {
            return Err(at(
                &["keys"],
                "needs at least one [time_seconds, value] key".into(),
            ));
        }
        for (j, Key(time, value)) in animation.keys.iter().enumerate() {
            let key = j.to_string();
            let at_key = |message: String| at(&["keys", &key], message);
            if !time.is_finite() {
                return Err(at_key(format!("the time must be finite, got {time}")));
            }
            if value.shape() != shape {
                return Err(at_key(format!(
                    "the value is {}, but `{path}` holds {}",
                    value.shape().describe(),
                    shape.describe()
                )));
            }
            if let Some(bad) = value.numbers().iter().find(|x| !x.is_finite()) {
                return Err(at_key(format!("values must be finite, got {bad}")));
            }
            if j > 0 && *time <= animation.keys[j - 1].0 {
                return Err(at_key(format!(
                    "key times must increase strictly: {time} follows {}",
                    animation.keys[j - 1].0
                )));
            }
        }
    }
    Ok(())
}

/// What `path` names in `document`, or why it cannot be animated.
fn target_shape(document: &Value, path: &str) -> Result<Shape, String> {
    let parts = parts(path);
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!(
            "`{path}` is not a dotted key path such as `camera.position`"
        ));
    }
    if !ANIMATABLE.contains(&parts[0]) {
        return Err(format!(
            "`{path}` cannot be animated: only values under {} can",
            ANIMATABLE.map(|s| format!("`{s}`")).join(", ")
        ));
    }
    let mut value = document;
    for (depth, part) in parts.iter().enumerate() {
        let parent = parts[..depth].join(".");
        value = match value {
            Value::Object(map) => map.get(*part).ok_or_else(|| {
                let known: Vec<String> = map.keys().map(|k| format!("`{k}`")).collect();
                let listing = if depth == 0 {
                    format!("the scene has no `{part}`")
                } else {
                    suggest::with_suggestion(&format!(
                        "unknown field `{part}` in `{parent}`, expected one of {}",
                        known.join(", ")
                    ))
                };
                format!("no value at `{path}`: {listing}")
            })?,
            Value::Array(items) => part
                .parse::<usize>()
                .ok()
                .and_then(|i| items.get(i))
                .ok_or_else(|| {
                    format!(
                        "no value at `{path}`: `{parent}` has {} entries, indexed from 0",
                        items.len()
                    )
                })?,
            _ => {
                return Err(format!(
                    "no value at `{path}`: `{parent}` is a single value, not a table or array"
                ))
            }
        };
    }
    let is_real = |v: &Value| matches!(v, Value::Number(n) if n.is_f64());
    match value {
        v if is_real(v) => Ok(Shape::Number),
        Value::Array(items) if !items.is_empty() && items.iter().all(is_real) => {
            Ok(Shape::Array(items.len()))
        }
        Value::Number(_) => Err(format!(
            "`{path}` is a whole number; only real-valued parameters can be animated"
        )),
        Value::Null => Err(format!(
            "`{path}` is not set in the scene; give it a value to animate it"
        )),
        Value::Object(_) => Err(format!(
            "`{path}` is a table; name one of its numbers, e.g. `{path}.{}`",
            value
                .as_object()
                .and_then(|m| m.keys().find(|k| k.as_str() != "type"))
                .map_or("…", String::as_str)
        )),
        _ => Err(format!(
            "`{path}` is not a number or an array of numbers, so it cannot be animated"
        )),
    }
}

/// Sets every animated value of `document` to its value at `time`; the
/// animations must have passed `check` against it.
pub(crate) fn apply(animations: &[Animation], document: &mut Value, time: f32) {
    for animation in animations {
        let (Some(value), Some(target)) = (
            animation.value_at(time),
            target_mut(document, &animation.path),
        ) else {
            continue;
        };
        *target = value.to_json();
    }
}

fn target_mut<'a>(document: &'a mut Value, path: &str) -> Option<&'a mut Value> {
    parts(path)
        .into_iter()
        .try_fold(document, |value, part| match value {
            Value::Object(map) => map.get_mut(part),
            Value::Array(items) => items.get_mut(part.parse::<usize>().ok()?),
            _ => None,
        })
}

/// The animations that could have made the value at `key` what it is:
/// those animating it, a part of it, or a table holding it.
pub(crate) fn responsible(animations: &[Animation], key: &str) -> Vec<usize> {
    let within = |inner: &str, outer: &str| {
        inner == outer
            || inner
                .strip_prefix(outer)
                .is_some_and(|rest| rest.starts_with('.'))
    };
    animations
        .iter()
        .enumerate()
        .filter(|(_, a)| within(&a.path, key) || within(key, &a.path))
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn animation(keys: &[(f32, f32)], interpolation: Interpolation) -> Animation {
        Animation {
            path: "object.radius".into(),
            keys: keys
                .iter()
                .map(|(t, v)| Key(*t, KeyValue::Number(*v)))
                .collect(),
            interpolation,
        }
    }

    #[test]
    fn no_keys_no_value() {
        assert_eq!(animation(&[], Interpolation::Linear).value_at(1.0), None);
    }

    #[test]
    fn responsible_matches_parts_and_wholes() {
        let a = |path: &str| Animation {
            path: path.into(),
            ..animation(&[(0.0, 1.0)], Interpolation::Linear)
        };
        let all = [
            a("camera.position"),
            a("camera.position.1"),
            a("object.radius"),
        ];
        assert_eq!(responsible(&all, "camera.position"), vec![0, 1]);
        assert_eq!(responsible(&all, "camera"), vec![0, 1]);
        assert_eq!(responsible(&all, "camera.positions"), Vec::<usize>::new());
        assert_eq!(responsible(&all, "object.radius"), vec![2]);
    }

    #[test]
    fn apply_sets_nested_array_components() {
        let mut document = serde_json::json!({"lights": [{"position": [1.0, 2.0, 3.0]}]});
        let mut moving = animation(&[(0.0, 0.0), (2.0, 4.0)], Interpolation::Linear);
        moving.path = "lights.0.position.1".into();
        check(std::slice::from_ref(&moving), &document).unwrap();
        let mut expected = document.clone();
        expected["lights"][0]["position"][1] = Value::from(2.0f32);
        apply(&[moving], &mut document, 1.0);
        assert_eq!(document, expected);
    }
}
