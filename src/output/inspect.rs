//! `vkmarch inspect`: what an EXR holds, for a render farm's output without
//! a viewer — its parts, channels and their value ranges, and for a file
//! vkmarch wrote, the settings it was rendered with and the diagnostics
//! summary recomputed from its channels.

use std::fmt::Write as _;
use std::path::Path;

use exr::prelude::*;

use super::{text_string, OutputError};
use crate::diagnostics::{Diagnostics, MarchSettings};
use crate::film::{Aov, AovSet, Frame};

/// One channel's name, sample type and range.
#[derive(Debug, Clone, PartialEq)]
struct ChannelSummary {
    name: String,
    /// `half`, `float` or `uint`.
    sample_type: &'static str,
    /// Smallest and largest finite value; `None` when no value is finite.
    range: Option<(f32, f32)>,
    /// Counted apart, so an expected infinity (a miss depth of `inf`) does
    /// not hide a NaN.
    nan: usize,
    infinite: usize,
}

/// A file's description, ready to print.
#[derive(Debug, Clone, PartialEq)]
pub struct Inspection {
    /// The text `vkmarch inspect` prints: header attributes, then each
    /// channel's type, range and NaN and infinity counts.
    pub report: String,
    /// The lint of the file's `termination`, `residual`, `grad` and
    /// `overshoot` channels; `None` without a termination channel or the
    /// march settings vkmarch records in the header.
    pub diagnostics: Option<Diagnostics>,
}

fn summarise(name: String, samples: &FlatSamples) -> ChannelSummary {
    let sample_type = match samples {
        FlatSamples::F16(_) => "half",
        FlatSamples::F32(_) => "float",
        FlatSamples::U32(_) => "uint",
    };
    let mut range: Option<(f32, f32)> = None;
    let (mut nan, mut infinite) = (0, 0);
    for v in samples.values_as_f32() {
        if v.is_finite() {
            range = Some(range.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))));
        } else if v.is_nan() {
            nan += 1;
        } else {
            infinite += 1;
        }
    }
    ChannelSummary {
        name,
        sample_type,
        range,
        nan,
        infinite,
    }
}

/// A `vkmarch/*` setting as text: typed numbers, or text (files written
/// before the settings were typed hold text).
fn setting(value: &AttributeValue) -> Option<String> {
    match value {
        AttributeValue::Text(text) => Some(text_string(text)),
        AttributeValue::I32(value) => Some(value.to_string()),
        AttributeValue::F32(value) => Some(value.to_string()),
        AttributeValue::F64(value) => Some(value.to_string()),
        _ => None,
    }
}

/// Most samples `inspect` reads into memory (4 GiB of float32): every
/// channel of every part is held at once to find its range.
pub const MAX_INSPECT_SAMPLES: u64 = 1 << 30;

/// Most bytes of samples per byte of file: deflate (ZIP, ZIPS) expands at
/// most 1032 times, RLE 64 and PIZ some 450, so a file declaring more is
/// malformed.
const MAX_EXPANSION: u64 = 4096;

/// Reads and describes the EXR at `path`.
pub fn inspect(path: &Path) -> std::result::Result<Inspection, OutputError> {
    let file = std::fs::File::open(path).map_err(|err| OutputError::Path {
        path: path.to_owned(),
        message: format!("not a readable EXR file: {err}"),
    })?;
    inspect_reader(std::io::BufReader::new(file), &path.display().to_string())
}

/// Describes the EXR held in `bytes`; `name` stands for its path in the report.
pub fn inspect_bytes(bytes: &[u8], name: &str) -> std::result::Result<Inspection, OutputError> {
    inspect_reader(std::io::Cursor::new(bytes), name)
}

/// Describes the EXR `reader` yields; `name` stands for its path in the
/// report and in errors.
fn inspect_reader(
    mut reader: impl std::io::Read + std::io::Seek + Send,
    name: &str,
) -> std::result::Result<Inspection, OutputError> {
    let fail = |message: String| OutputError::Path {
        path: name.into(),
        message,
    };
    if is_deep(&mut reader) {
        return Ok(Inspection {
            report: super::march_view::describe_deep(reader, name)?,
            diagnostics: None,
        });
    }
    check_size(&mut reader, &fail)?;
    reader
        .seek(std::io::SeekFrom::Start(0))
        .map_err(|err| fail(format!("not a readable EXR file: {err}")))?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(reader)
        .map_err(|err| fail(format!("not a readable EXR file: {err}")))?;
    let mut report = String::new();
    let display = image.attributes.display_window;
    writeln!(
        report,
        "{}: {} part(s), display window {}x{} at ({}, {})",
        name,
        image.layer_data.len(),
        display.size.0,
        display.size.1,
        display.position.0,
        display.position.1
    )
    .unwrap();
    let mut diagnostics = None;
    for (index, layer) in image.layer_data.iter().enumerate() {
        let attributes = &layer.attributes;
        let name = attributes
            .layer_name
            .as_ref()
            .map_or_else(|| "(unnamed)".to_owned(), text_string);
        writeln!(
            report,
            "part {index} {name}: {}x{} at ({}, {}), {} compression, {} channel(s)",
            layer.size.0,
            layer.size.1,
            attributes.layer_position.0,
            attributes.layer_position.1,
            super::compression_name(layer.encoding.compression),
            layer.channel_data.list.len()
        )
        .unwrap();
        let mattes = cryptomattes(attributes);
        describe_channels(layer, &mattes, &mut report);
        for matte in &mattes {
            matte.describe(layer, &mut report);
        }
        if let Some(summary) = describe_settings(layer, &mut report) {
            diagnostics = Some(summary);
        }
    }
    Ok(Inspection {
        report,
        diagnostics,
    })
}

/// Refuses, from its header, a file whose pixels would take more than can
/// be held, or more than its own bytes could expand to (the decoder sizes
/// each block's buffer by what the header says, whatever the file holds),
/// before any of them is allocated.
fn check_size(
    reader: &mut (impl std::io::Read + std::io::Seek),
    fail: &impl Fn(String) -> OutputError,
) -> std::result::Result<(), OutputError> {
    let meta = exr::meta::MetaData::read_from_buffered(&mut *reader, false)
        .map_err(|err| fail(format!("not a readable EXR file: {err}")))?;
    let file_bytes = reader
        .seek(std::io::SeekFrom::End(0))
        .map_err(|err| fail(format!("not a readable EXR file: {err}")))?;
    let (mut samples, mut sample_bytes) = (0u64, 0u64);
    for header in &meta.headers {
        let (width, height) = (header.layer_size.0 as u64, header.layer_size.1 as u64);
        for channel in &header.channels.list {
            let (sx, sy) = (channel.sampling.0.max(1), channel.sampling.1.max(1));
            let count = width.div_ceil(sx as u64) * height.div_ceil(sy as u64);
            samples = samples.saturating_add(count);
            sample_bytes =
                sample_bytes.saturating_add(count * channel.sample_type.bytes_per_sample() as u64);
        }
    }
    if samples > MAX_INSPECT_SAMPLES {
        return Err(fail(format!(
            "holds {samples} samples; inspect reads at most {MAX_INSPECT_SAMPLES} into memory"
        )));
    }
    if sample_bytes > file_bytes.saturating_mul(MAX_EXPANSION) {
        return Err(fail(format!(
        "declares {sample_bytes} bytes of samples, more than {file_bytes} bytes can hold under any EXR compression (at most {MAX_EXPANSION} times their size)"
    )));
    }
    Ok(())
}

/// A line per channel of `layer`: its type and range, or for a
/// Cryptomatte id channel the count of distinct ids.
fn describe_channels(
    layer: &Layer<AnyChannels<FlatSamples>>,
    mattes: &[Cryptomatte],
    report: &mut String,
) {
    let channels: Vec<ChannelSummary> = layer
        .channel_data
        .list
        .iter()
        .map(|c| summarise(text_string(&c.name), &c.sample_data))
        .collect();
    for (c, data) in channels.iter().zip(&layer.channel_data.list) {
        let range = match mattes.iter().find(|m| m.is_id_channel(&c.name)) {
            // A Cryptomatte id is a hash's bits: its float value says nothing.
            Some(_) => {
                let mut ids: Vec<u32> =
                    data.sample_data.values_as_f32().map(f32::to_bits).collect();
                ids.sort_unstable();
                ids.dedup();
                ids.retain(|id| *id != 0);
                format!(
                    "{} distinct id(s), as hex in the cryptomatte section",
                    ids.len()
                )
            }
            None => c.range.map_or_else(
                || "no finite value".to_owned(),
                |(lo, hi)| format!("{} .. {}", number(lo), number(hi)),
            ),
        };
        let mut non_finite = String::new();
        if c.nan > 0 {
            write!(non_finite, ", {} NaN", c.nan).unwrap();
        }
        if c.infinite > 0 {
            write!(non_finite, ", {} infinite", c.infinite).unwrap();
        }
        writeln!(
            report,
            "  {:<18} {:<5} {range}{non_finite}",
            c.name, c.sample_type
        )
        .unwrap();
    }
}

/// The `vkmarch/` settings `layer` was rendered with, and the diagnostics
/// summary recomputed from its channels where the settings and channels
/// allow; `None` for a layer vkmarch did not write.
fn describe_settings(
    layer: &Layer<AnyChannels<FlatSamples>>,
    report: &mut String,
) -> Option<Diagnostics> {
    let attributes = &layer.attributes;
    let mut settings: Vec<(String, String)> = attributes
        .other
        .iter()
        .filter_map(|(key, value)| {
            let key = text_string(key);
            let name = key.strip_prefix("vkmarch/")?.to_owned();
            Some((name, setting(value)?))
        })
        .collect();
    if settings.is_empty() {
        return None;
    }
    settings.sort();
    let software = attributes
        .software_name
        .as_ref()
        .map_or_else(String::new, text_string);
    writeln!(report, "rendered by {software} with:").unwrap();
    for (key, value) in &settings {
        writeln!(report, "  {key} = {value}").unwrap();
    }
    let frame = frame_of(layer);
    let number = |key: &str| {
        settings
            .iter()
            .find(|(name, _)| name == key)?
            .1
            .parse()
            .ok()
    };
    if let (Some(frame), Some(max_steps), Some(hit_epsilon), Some(max_distance)) = (
        frame,
        number("maxSteps").map(|v: f32| v as u32),
        number("hitEpsilon"),
        number("maxDistance"),
    ) {
        let summary = Diagnostics::with_settings(
            &frame,
            &MarchSettings {
                max_steps,
                hit_epsilon,
                max_distance,
                step_scale: number("stepScale").unwrap_or(1.0),
                lipschitz: number("lipschitz").unwrap_or(1.0),
            },
        );
        for line in summary.lines() {
            writeln!(report, "{line}").unwrap();
        }
        return Some(summary);
    }
    None
}

/// A number as people read it: `0`, `1`, `0.5`, `1e10`, `1.2345679e-5`;
/// the shortest text that reads back as the same float.
fn number(v: f32) -> String {
    if v == v.trunc() && v.abs() < 1e7 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

/// One Cryptomatte layer a part's header declares (the spec's
/// `cryptomatte/<key>/name` and `manifest`).
struct Cryptomatte {
    key: String,
    /// The layer's name: its channels are `<name>00.R` .. `<name>NN.A`.
    name: String,
    hash: String,
    conversion: String,
    /// (object name, id) from the manifest, in its order.
    manifest: Vec<(String, u32)>,
}

/// The Cryptomatte layers of a part, from its header.
fn cryptomattes(attributes: &LayerAttributes) -> Vec<Cryptomatte> {
    let text = |key: &str| {
        attributes
            .other
            .get(&Text::from(key))
            .and_then(|value| match value {
                AttributeValue::Text(text) => Some(text_string(text)),
                _ => None,
            })
    };
    let mut mattes: Vec<Cryptomatte> = attributes
        .other
        .keys()
        .filter_map(|key| {
            let key = text_string(key);
            let id = key.strip_prefix("cryptomatte/")?.strip_suffix("/name")?;
            let name = text(&key)?;
            let manifest = text(&format!("cryptomatte/{id}/manifest")).unwrap_or_default();
            let manifest =
                serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(&manifest)
                    .map(|map| {
                        map.into_iter()
                            .filter_map(|(object, hex)| {
                                let id = u32::from_str_radix(hex.as_str()?, 16).ok()?;
                                Some((object, id))
                            })
                            .collect()
                    })
                    .unwrap_or_default();
            Some(Cryptomatte {
                key: id.to_owned(),
                hash: text(&format!("cryptomatte/{id}/hash")).unwrap_or_default(),
                conversion: text(&format!("cryptomatte/{id}/conversion")).unwrap_or_default(),
                name,
                manifest,
            })
        })
        .collect();
    mattes.sort_by(|a, b| a.key.cmp(&b.key));
    mattes
}

impl Cryptomatte {
    /// The rank channels of `layer`, as (id, coverage) pairs: `<name>00.R`
    /// and `.G`, `.B` and `.A`, then `<name>01.R` ...
    fn ranks<'a>(
        &self,
        layer: &'a Layer<AnyChannels<FlatSamples>>,
    ) -> Vec<(&'a FlatSamples, &'a FlatSamples)> {
        let channel = |name: String| {
            layer
                .channel_data
                .list
                .iter()
                .find(|c| text_string(&c.name) == name)
                .map(|c| &c.sample_data)
        };
        let mut ranks = Vec::new();
        for level in 0..100 {
            let prefix = format!("{}{level:02}", self.name);
            for (id, coverage) in [("R", "G"), ("B", "A")] {
                match (
                    channel(format!("{prefix}.{id}")),
                    channel(format!("{prefix}.{coverage}")),
                ) {
                    (Some(id), Some(coverage)) => ranks.push((id, coverage)),
                    _ => return ranks,
                }
            }
        }
        ranks
    }

    fn is_id_channel(&self, channel: &str) -> bool {
        channel
            .strip_prefix(&self.name)
            .and_then(|rest| rest.get(2..))
            .is_some_and(|suffix| suffix == ".R" || suffix == ".B")
            && channel
                .get(self.name.len()..self.name.len() + 2)
                .is_some_and(|d| d.bytes().all(|b| b.is_ascii_digit()))
    }

    /// The layer's section of the report: each id as hex with the
    /// manifest's name, the pixels where it is rank 0 and its coverage
    /// summed over every rank, in pixels.
    fn describe(&self, layer: &Layer<AnyChannels<FlatSamples>>, report: &mut String) {
        let ranks = self.ranks(layer);
        let mut rank0: std::collections::BTreeMap<u32, usize> = Default::default();
        let mut coverage: std::collections::BTreeMap<u32, f64> = Default::default();
        for (level, (ids, covers)) in ranks.iter().enumerate() {
            for (id, cover) in ids.values_as_f32().zip(covers.values_as_f32()) {
                if cover <= 0.0 {
                    continue;
                }
                let id = id.to_bits();
                if level == 0 {
                    *rank0.entry(id).or_default() += 1;
                }
                *coverage.entry(id).or_default() += f64::from(cover);
            }
        }
        writeln!(
            report,
            "cryptomatte {} (key {}, {}, {}): {} rank(s), {} object(s) in the manifest",
            self.name,
            self.key,
            self.hash,
            self.conversion,
            ranks.len(),
            self.manifest.len()
        )
        .unwrap();
        let mut listed: Vec<(String, u32)> = self.manifest.clone();
        for id in coverage.keys() {
            if !listed.iter().any(|(_, known)| known == id) {
                listed.push(("(not in the manifest)".into(), *id));
            }
        }
        for (object, id) in listed {
            writeln!(
                report,
                "  {id:08x} {object:<20} {} px as rank 0, coverage {} px",
                rank0.get(&id).copied().unwrap_or(0),
                number(coverage.get(&id).copied().unwrap_or(0.0) as f32)
            )
            .unwrap();
        }
    }
}

/// Whether `reader` holds an OpenEXR file with deep data: its version
/// field's non-image bit; the reader is left at the start.
fn is_deep(reader: &mut (impl std::io::Read + std::io::Seek)) -> bool {
    let mut start = [0u8; 8];
    let deep = reader.read_exact(&mut start).is_ok()
        && start[..4] == [0x76, 0x2f, 0x31, 0x01]
        && start[5] & 0x08 != 0;
    let _ = reader.seek(std::io::SeekFrom::Start(0));
    deep
}

/// The AOVs of `layer` that the diagnostics read, as a frame; `None` without
/// a termination channel.
fn frame_of(layer: &Layer<AnyChannels<FlatSamples>>) -> Option<Frame> {
    let find = |name: &str| {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.as_slice() == name.as_bytes())
            .map(|c| c.sample_data.values_as_f32().collect::<Vec<f32>>())
    };
    let wanted = [Aov::Termination, Aov::Residual, Aov::Grad, Aov::Overshoot];
    let present: Vec<Aov> = wanted
        .into_iter()
        .filter(|aov| find(aov.channels()[0]).is_some())
        .collect();
    if !present.contains(&Aov::Termination) {
        return None;
    }
    let mut frame = Frame::zeroed(
        layer.size.0 as u32,
        layer.size.1 as u32,
        &AovSet::new(present.iter().copied()),
    );
    for aov in present {
        let samples = find(aov.channels()[0]).expect("present");
        frame.layer_mut(aov).expect("in the set").channels[0] = samples;
    }
    Some(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::{encode_exr, ExrFormat, ExrMetadata};

    #[test]
    fn nan_and_infinity_are_counted_apart() {
        let mut frame = Frame::zeroed(4, 1, &AovSet::new([Aov::Depth]));
        frame.layer_mut(Aov::Depth).unwrap().channels[0] =
            vec![1.0, f32::NAN, f32::INFINITY, f32::INFINITY];
        let bytes = encode_exr(&frame, &ExrMetadata::default(), &ExrFormat::default()).unwrap();
        let report = inspect_bytes(&bytes, "z.exr").unwrap().report;
        assert!(
            report.contains("Z                  float 1 .. 1, 1 NaN, 2 infinite"),
            "{report}"
        );
    }
}
