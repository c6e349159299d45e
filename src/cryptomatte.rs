//! Cryptomatte (Psyop's spec, v1.1) for object ids: each object's name
//! hashed with MurmurHash3 to a float id, ranked (id, coverage) pairs in
//! `CryptoObject00`..`02`, and the header attributes that let compositors
//! (Nuke, Blender, Fusion) turn a click into a matte.

use std::collections::HashSet;
use std::fmt::Write as _;

use crate::film::Frame;
pub use crate::hash::murmur3_32;

/// The layer's type name, whose hash keys its header attributes; its
/// channels' names start with it.
pub(crate) const LAYER: &str = "CryptoObject";

/// A header attribute of the layer, written only with the layer's channels.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Attribute {
    /// `cryptomatte/<key>/<field>`.
    pub(crate) name: String,
    /// Its text.
    pub(crate) value: String,
}

/// The hash of `name` with its exponent kept off 0 and 255, so that the
/// float it becomes is neither denormal, infinite nor NaN.
pub fn name_hash(name: &str) -> u32 {
    let hash = murmur3_32(name.as_bytes(), 0);
    let exponent = (hash >> 23) & 0xff;
    if exponent == 0 || exponent == 255 {
        hash ^ (1 << 23)
    } else {
        hash
    }
}

/// The id a compositor reads for `name`.
pub fn name_id(name: &str) -> f32 {
    f32::from_bits(name_hash(name))
}

/// The `cryptomatte/<key>/...` header attributes for `objects`; the
/// manifest names each distinct name once.
pub(crate) fn header(objects: &[String]) -> Vec<Attribute> {
    let key = format!("{:08x}", murmur3_32(LAYER.as_bytes(), 0));
    let key = &key[..7];
    let manifest = manifest(objects);
    [
        ("name", LAYER.to_owned()),
        ("hash", "MurmurHash3_32".to_owned()),
        ("conversion", "uint32_to_float32".to_owned()),
        ("manifest", manifest),
    ]
    .into_iter()
    .map(|(field, value)| Attribute {
        name: format!("cryptomatte/{key}/{field}"),
        value,
    })
    .collect()
}

/// The manifest of `objects`' ids, as JSON `{"name": "id in hex"}`, each
/// distinct name once: Cryptomatte's, and the deep file's.
pub(crate) fn manifest(objects: &[String]) -> String {
    let mut manifest = String::from("{");
    let mut seen = HashSet::new();
    for name in objects.iter().filter(|name| seen.insert(name.as_str())) {
        if manifest.len() > 1 {
            manifest.push(',');
        }
        let quoted = serde_json::to_string(name).expect("a string serialises");
        write!(manifest, "{quoted}:\"{:08x}\"", name_hash(name)).unwrap();
    }
    manifest.push('}');
    manifest
}

/// Replaces the object indices the kernel ranks by the ids of their names
/// (0 for an empty rank), as the files carry them. Objects that share a
/// name are one matte, as the spec has it: their coverage is summed into
/// one rank and the ranks are put in order again.
pub(crate) fn index_to_ids(frame: &mut Frame, objects: &[String]) {
    let Some(layer) = frame.layer_mut(crate::film::Aov::Cryptomatte) else {
        return;
    };
    let ids: Vec<f32> = objects.iter().map(|name| name_id(name)).collect();
    let id_of = |index: f32| {
        if index >= 0.0 {
            ids.get(index as usize).copied().unwrap_or(0.0)
        } else {
            0.0
        }
    };
    // Channels alternate id, coverage: R G B A of each of the three layers.
    let pixels = layer.channels[0].len();
    let ranks = layer.channels.len() / 2;
    let shared_ids = {
        let mut seen = HashSet::new();
        !ids.iter().all(|id| seen.insert(id.to_bits()))
    };
    if !shared_ids {
        // The kernel ranks each object once, so where no two objects share
        // an id no ranks merge and none move: each id channel maps alone.
        for rank in 0..ranks {
            for value in &mut layer.channels[2 * rank] {
                *value = id_of(*value);
            }
        }
        return;
    }
    let shared_names = {
        let mut seen = HashSet::new();
        !objects.iter().all(|name| seen.insert(name))
    };
    let mut mattes: Vec<(f32, f32)> = Vec::with_capacity(ranks);
    for pixel in 0..pixels {
        mattes.clear();
        for rank in 0..ranks {
            let id = id_of(layer.channels[2 * rank][pixel]);
            let coverage = layer.channels[2 * rank + 1][pixel];
            match mattes.iter_mut().find(|(seen, _)| *seen == id && id != 0.0) {
                Some((_, sum)) => *sum += coverage,
                None => mattes.push((id, coverage)),
            }
        }
        if shared_names {
            // Stable: ties keep the order the kernel ranked them in.
            mattes.sort_by(|a, b| b.1.total_cmp(&a.1));
        }
        for rank in 0..ranks {
            let (id, coverage) = mattes.get(rank).copied().unwrap_or((0.0, 0.0));
            layer.channels[2 * rank][pixel] = id;
            layer.channels[2 * rank + 1][pixel] = coverage;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_ordinary_floats() {
        for name in ["sphere0", "floor", "", "a much longer object name"] {
            let id = name_id(name);
            assert!(id.is_normal() || id == 0.0, "{name}: {id}");
        }
        // An exponent of all ones or zeros gets its lowest bit flipped.
        let header = header(&["floor".to_owned()]);
        assert_eq!(header[0].name.len(), "cryptomatte/0000000/name".len());
        assert!(
            header[3].value.starts_with("{\"floor\":\""),
            "{}",
            header[3].value
        );
    }
}
