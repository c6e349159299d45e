//! Reads a node of a table of rows from a scene file: its `type` picks the
//! row, and the row's keys say which keys the node's table may hold, how
//! many numbers each takes and what an absent one is. The errors are the
//! ones serde derives for an internally tagged enum of the same fields with
//! `deny_unknown_fields` (the same checks in the same order, through the
//! same `serde::de::Error` calls), so a scene file fails exactly as it did
//! when each primitive was a hand-written serde variant; and it is written
//! back as that variant was. `Node` and `Profile` are read and written here.

use std::fmt;
use std::sync::LazyLock;

use serde::de::value::{SeqAccessDeserializer, SeqDeserializer};
use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeStruct, Serializer};
use serde::{Deserialize, Serialize};

use super::node::{Node, Primitive, Profile, SERDE_KINDS};
use super::shapes::{Key, PROFILES, SHAPES};
use super::value::Value;

/// A key of a row-read node.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Field {
    /// An optional string (a name, a material): absent, none.
    Text(&'static str),
    /// `width` numbers (one is a scalar, more an array of that length);
    /// absent, each is `default`, or, without one, the key is required.
    Numbers {
        name: &'static str,
        width: usize,
        default: Option<f32>,
    },
}

impl Field {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Field::Text(name) | Field::Numbers { name, .. } => name,
        }
    }
}

/// A key's value as read.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Read {
    Text(Option<String>),
    Numbers(Vec<f32>),
}

/// Reads a tagged table's `type` among `kinds` (a name, or, as serde allows,
/// its index) and holds the rest of the table; `expecting` names the enum
/// in the error for a value that is neither a table nor an array.
pub(crate) fn read_tagged<'de, D: Deserializer<'de>>(
    deserializer: D,
    kinds: &'static [&'static str],
    expecting: &'static str,
) -> Result<(usize, Value), D::Error> {
    deserializer.deserialize_any(TaggedVisitor { kinds, expecting })
}

/// The tagged table again, `type` first, for a derived enum to read.
pub(crate) fn retagged(kind: &str, rest: Value) -> Value {
    let tag = Value::String(kind.to_owned());
    match rest {
        Value::Map(entries) => Value::Map(
            std::iter::once((Value::String(TAG.to_owned()), tag))
                .chain(entries)
                .collect(),
        ),
        Value::Seq(items) => Value::Seq(std::iter::once(tag).chain(items).collect()),
        other => other,
    }
}

const TAG: &str = "type";

struct TaggedVisitor {
    kinds: &'static [&'static str],
    expecting: &'static str,
}

impl<'de> Visitor<'de> for TaggedVisitor {
    type Value = (usize, Value);

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.expecting)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let Some(kind) = seq.next_element_seed(Kind(self.kinds))? else {
            return Err(de::Error::missing_field(TAG));
        };
        let rest = serde::Deserialize::deserialize(SeqAccessDeserializer::new(seq))?;
        Ok((kind, rest))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut kind = None;
        let mut rest = Vec::new();
        while let Some(key) = map.next_key::<Value>()? {
            let is_tag = match &key {
                Value::String(name) => name == TAG,
                Value::Bytes(name) => name == TAG.as_bytes(),
                _ => false,
            };
            if is_tag {
                if kind.is_some() {
                    return Err(de::Error::duplicate_field(TAG));
                }
                kind = Some(map.next_value_seed(Kind(self.kinds))?);
            } else {
                rest.push((key, map.next_value()?));
            }
        }
        match kind {
            None => Err(de::Error::missing_field(TAG)),
            Some(kind) => Ok((kind, Value::Map(rest))),
        }
    }
}

/// A `type`: the index of its kind.
struct Kind(&'static [&'static str]);

impl<'de> DeserializeSeed<'de> for Kind {
    type Value = usize;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<usize, D::Error> {
        deserializer.deserialize_identifier(self)
    }
}

impl<'de> Visitor<'de> for Kind {
    type Value = usize;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("variant identifier")
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<usize, E> {
        match usize::try_from(v) {
            Ok(index) if index < self.0.len() => Ok(index),
            _ => Err(de::Error::invalid_value(
                de::Unexpected::Unsigned(v),
                &format!("variant index 0 <= i < {}", self.0.len()).as_str(),
            )),
        }
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<usize, E> {
        self.0
            .iter()
            .position(|kind| *kind == v)
            .ok_or_else(|| de::Error::unknown_variant(v, self.0))
    }

    fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<usize, E> {
        self.visit_str(&String::from_utf8_lossy(v))
    }
}

/// Reads the rest of a tagged table by its row's `fields` (`names` are
/// their names, in the same order); `variant` names it as serde would
/// (`Node::Sphere`) in the error for too short an array.
pub(crate) fn read_fields<E: de::Error>(
    rest: Value,
    variant: &str,
    names: &'static [&'static str],
    fields: &[Field],
) -> Result<Vec<Read>, E> {
    match rest {
        Value::Map(entries) => read_map(entries, names, fields),
        Value::Seq(items) => read_seq(items, variant, fields),
        other => Err(de::Error::invalid_type(
            other.unexpected(),
            &format!("struct variant {variant}").as_str(),
        )),
    }
}

fn read_map<E: de::Error>(
    entries: Vec<(Value, Value)>,
    names: &'static [&'static str],
    fields: &[Field],
) -> Result<Vec<Read>, E> {
    let mut read: Vec<Option<Read>> = vec![None; fields.len()];
    for (key, value) in entries {
        let index = field_index(key, names)?;
        if read[index].is_some() {
            return Err(de::Error::duplicate_field(names[index]));
        }
        read[index] = Some(read_value(fields[index], value)?);
    }
    fields
        .iter()
        .zip(read)
        .map(|(field, value)| match value {
            Some(value) => Ok(value),
            None => absent(*field).ok_or_else(|| de::Error::missing_field(field.name())),
        })
        .collect()
}

fn read_seq<E: de::Error>(
    items: Vec<Value>,
    variant: &str,
    fields: &[Field],
) -> Result<Vec<Read>, E> {
    let mut seq = SeqDeserializer::<_, E>::new(items.into_iter());
    let mut read = Vec::with_capacity(fields.len());
    for (index, field) in fields.iter().enumerate() {
        let value = match seq.next_element::<Value>()? {
            Some(value) => read_value(*field, value)?,
            None => absent(*field).ok_or_else(|| {
                de::Error::invalid_length(
                    index,
                    &format!("struct variant {variant} with {} elements", fields.len()).as_str(),
                )
            })?,
        };
        read.push(value);
    }
    seq.end()?;
    Ok(read)
}

/// Which field a key names, as serde's derived field identifier finds it.
fn field_index<E: de::Error>(key: Value, names: &'static [&'static str]) -> Result<usize, E> {
    let name = match key {
        Value::String(name) => name,
        Value::Bytes(bytes) => String::from_utf8_lossy(&bytes).into_owned(),
        Value::U64(index) => {
            return usize::try_from(index)
                .ok()
                .filter(|i| *i < names.len())
                .ok_or_else(|| {
                    de::Error::invalid_value(
                        de::Unexpected::Unsigned(index),
                        &format!("field index 0 <= i < {}", names.len()).as_str(),
                    )
                });
        }
        other => {
            return Err(de::Error::invalid_type(
                other.unexpected(),
                &"field identifier",
            ))
        }
    };
    names
        .iter()
        .position(|n| *n == name)
        .ok_or_else(|| de::Error::unknown_field(&name, names))
}

fn read_value<E: de::Error>(field: Field, value: Value) -> Result<Read, E> {
    Ok(match field {
        Field::Text(_) => Read::Text(value.read()?),
        Field::Numbers { width: 1, .. } => Read::Numbers(vec![value.read::<f32, E>()?]),
        Field::Numbers { width: 2, .. } => Read::Numbers(value.read::<[f32; 2], E>()?.to_vec()),
        Field::Numbers { width: 3, .. } => Read::Numbers(value.read::<[f32; 3], E>()?.to_vec()),
        Field::Numbers { width, name, .. } => {
            unreachable!("{name}: no row takes {width} numbers for one key")
        }
    })
}

/// An absent field's value, if it may be absent.
fn absent(field: Field) -> Option<Read> {
    match field {
        Field::Text(_) => Some(Read::Text(None)),
        Field::Numbers { width, default, .. } => default.map(|d| Read::Numbers(vec![d; width])),
    }
}

/// Every node `type`: the table's primitives, then the other nodes.
static NODE_KINDS: LazyLock<Vec<&'static str>> = LazyLock::new(|| {
    SHAPES
        .iter()
        .map(|row| row.kind)
        .chain(SERDE_KINDS)
        .collect()
});

static PROFILE_KINDS: LazyLock<Vec<&'static str>> =
    LazyLock::new(|| PROFILES.iter().map(|row| row.kind).collect());

/// A row's keys as the scene file's table holds them, and their names.
struct RowFields {
    fields: Vec<Field>,
    names: Vec<&'static str>,
}

impl RowFields {
    fn new(texts: &[&'static str], keys: &[&'static Key], widths: &[usize]) -> Self {
        let numbers = keys.iter().zip(widths).map(|(key, width)| Field::Numbers {
            name: key.name,
            width: *width,
            default: key.default,
        });
        let fields: Vec<Field> = texts
            .iter()
            .map(|t| Field::Text(t))
            .chain(numbers)
            .collect();
        let names = fields.iter().map(|f| f.name()).collect();
        Self { fields, names }
    }
}

/// Each primitive's keys: its name and material, then its row's.
static SHAPE_FIELDS: LazyLock<Vec<RowFields>> = LazyLock::new(|| {
    SHAPES
        .iter()
        .map(|row| {
            RowFields::new(
                &["name", "material"],
                &row.scene_keys(),
                &row.scene_widths(),
            )
        })
        .collect()
});

static PROFILE_FIELDS: LazyLock<Vec<RowFields>> = LazyLock::new(|| {
    PROFILES
        .iter()
        .map(|row| RowFields::new(&[], &row.scene_keys(), &row.scene_widths()))
        .collect()
});

/// serde's name for a variant of `kind` of enum `of`: `Node::RoundBox`.
fn variant_name(of: &str, kind: &str) -> String {
    let camel: String = kind
        .split('-')
        .map(|word| {
            let mut chars = word.chars();
            chars
                .next()
                .map(|first| first.to_ascii_uppercase().to_string() + chars.as_str())
                .unwrap_or_default()
        })
        .collect();
    format!("{of}::{camel}")
}

/// A row's table as read: its texts, then its numbers, each in its keys'
/// order.
#[derive(Default)]
struct RowValues {
    texts: Vec<Option<String>>,
    numbers: Vec<Vec<f32>>,
}

/// Reads a row's table.
fn read_row<E: de::Error>(
    rest: Value,
    variant: String,
    fields: &'static RowFields,
) -> Result<RowValues, E> {
    let mut values = RowValues::default();
    for read in read_fields(rest, &variant, &fields.names, &fields.fields)? {
        match read {
            Read::Text(text) => values.texts.push(text),
            Read::Numbers(value) => values.numbers.push(value),
        }
    }
    Ok(values)
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let kinds: &'static [&'static str] = &NODE_KINDS;
        let (index, rest) = read_tagged(deserializer, kinds, "internally tagged enum Node")?;
        let Some(row) = SHAPES.get(index) else {
            return retagged(kinds[index], rest).read().map(Node::Serde);
        };
        let variant = variant_name("Node", row.kind);
        let read = read_row(rest, variant, &SHAPE_FIELDS[index])?;
        let [name, material] = <[Option<String>; 2]>::try_from(read.texts).expect("two texts");
        Ok(Node::Primitive(Primitive {
            row,
            name,
            material,
            values: read.numbers,
        }))
    }
}

impl<'de> Deserialize<'de> for Profile {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let kinds: &'static [&'static str] = &PROFILE_KINDS;
        let (index, rest) = read_tagged(deserializer, kinds, "internally tagged enum Profile")?;
        let row = &PROFILES[index];
        let variant = variant_name("Profile", row.kind);
        let values = read_row(rest, variant, &PROFILE_FIELDS[index])?.numbers;
        Ok(Profile { row, values })
    }
}

impl Serialize for Node {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Node::Primitive(primitive) => primitive.serialize(serializer),
            Node::Serde(node) => node.serialize(serializer),
        }
    }
}

impl Serialize for Primitive {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let keys = self.row.scene_keys();
        let mut out = serializer.serialize_struct("Node", 3 + keys.len())?;
        out.serialize_field("type", self.row.kind)?;
        out.serialize_field("name", &self.name)?;
        out.serialize_field("material", &self.material)?;
        serialize_values(&mut out, &keys, &self.values)?;
        out.end()
    }
}

impl Serialize for Profile {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let keys = self.row.scene_keys();
        let mut out = serializer.serialize_struct("Profile", 1 + keys.len())?;
        out.serialize_field("type", self.row.kind)?;
        serialize_values(&mut out, &keys, &self.values)?;
        out.end()
    }
}

/// Each key's value as its derived field was written: a number, or an
/// array of two or three.
fn serialize_values<S: SerializeStruct>(
    out: &mut S,
    keys: &[&'static Key],
    values: &[Vec<f32>],
) -> Result<(), S::Error> {
    for (key, value) in keys.iter().zip(values) {
        match *value.as_slice() {
            [x] => out.serialize_field(key.name, &x)?,
            [x, y] => out.serialize_field(key.name, &[x, y])?,
            [x, y, z] => out.serialize_field(key.name, &[x, y, z])?,
            _ => unreachable!("{}: a key holds one to three numbers", key.name),
        }
    }
    Ok(())
}
