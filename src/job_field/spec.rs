//! How a batch manifest's TOML values read as `render`'s flags, for the
//! serde side of `RenderJob`: a list is an array or a comma-separated
//! string, a text flag takes numbers too (`frames = 3`, `tile = 64`) and
//! arrays joined by commas (`region = [0, 0, 64, 64]`), as on the
//! command line.

use serde::de::{Deserializer, Error as _, SeqAccess, Visitor};
use std::fmt;

use super::{DEFAULT_TILE, DEFAULT_TIMEOUT};

pub fn default_tile() -> String {
    DEFAULT_TILE.to_owned()
}

pub fn default_timeout() -> f64 {
    DEFAULT_TIMEOUT
}

/// One scalar or an array of scalars, each as the command line writes it.
struct Words {
    /// What an array's items become: one word each, or joined by commas.
    join: bool,
}

impl<'de> Visitor<'de> for Words {
    type Value = Vec<String>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a string, a number or an array of them")
    }

    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Self::Value, E> {
        Ok(vec![v.to_owned()])
    }

    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
        Ok(vec![v.to_string()])
    }

    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
        Ok(vec![v.to_string()])
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Self::Value, E> {
        Ok(vec![v.to_string()])
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element::<Scalar>()? {
            items.push(item.0);
        }
        Ok(if self.join {
            vec![items.join(",")]
        } else {
            items
        })
    }
}

/// A string or a number, as text.
struct Scalar(String);

impl<'de> serde::Deserialize<'de> for Scalar {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct ScalarVisitor;
        impl<'de> Visitor<'de> for ScalarVisitor {
            type Value = Scalar;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a string or a number")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Scalar, E> {
                Ok(Scalar(v.to_owned()))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Scalar, E> {
                Ok(Scalar(v.to_string()))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Scalar, E> {
                Ok(Scalar(v.to_string()))
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Scalar, E> {
                Ok(Scalar(v.to_string()))
            }
        }
        deserializer.deserialize_any(ScalarVisitor)
    }
}

/// A text flag: a string, a number, or an array joined by commas.
pub fn text<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<String>, D::Error> {
    required_text(deserializer).map(Some)
}

/// As `text`, for a flag with a default.
pub fn required_text<'de, D: Deserializer<'de>>(deserializer: D) -> Result<String, D::Error> {
    let words = deserializer.deserialize_any(Words { join: true })?;
    words
        .into_iter()
        .next()
        .ok_or_else(|| D::Error::custom("expected a value"))
}

/// A repeatable flag (`--set`): one string, or an array with one item for
/// each time the flag is given; commas stay part of a value.
pub fn list<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<String>, D::Error> {
    deserializer.deserialize_any(Words { join: false })
}

/// A comma-separated flag (`--png-aov`, `--half`): an array, or a string
/// split at its commas as the command line splits it.
pub fn comma_list<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<String>, D::Error> {
    let words = deserializer.deserialize_any(Words { join: false })?;
    Ok(words
        .iter()
        .flat_map(|word| word.split(','))
        .map(str::to_owned)
        .collect())
}
