//! Image comparison: how far one render's beauty is from another's, as PSNR,
//! for tests and benchmarks that trade tracer accuracy for steps; and whether
//! two renders of one scene agree within the tolerance vkmarch promises
//! across devices (`vkmarch compare`, RELIABILITY.md).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::film::{Aov, Frame};

/// Why two frames cannot be compared.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CompareError {
    /// A frame without a beauty: the "first" or the "second".
    #[error("the {0} frame has no beauty AOV")]
    NoBeauty(&'static str),
    /// The first frame's width and height, then the second's.
    #[error("the frames differ in size: {0}x{1} against {2}x{3}")]
    SizeDiffers(u32, u32, u32, u32),
    /// A frame lacks a channel the comparison reads.
    #[error("the {which} frame has no channel {channel}")]
    NoChannel {
        /// "first" or "second".
        which: &'static str,
        /// The EXR channel name.
        channel: &'static str,
    },
    /// A file that is not an EXR the exr crate can read.
    #[error("{path}: not a readable EXR file: {message}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// The exr crate's error.
        message: String,
    },
    /// A file without a channel the comparison reads.
    #[error(
        "{path}: no channel {channel}; compare needs the steps, termination and beauty AOVs \
         in one file (render without --split-aovs, with --aov including steps,termination,beauty)"
    )]
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The EXR channel name.
        channel: &'static str,
    },
}

/// How far two renders of one scene on different devices may differ: step
/// counts on at most `steps_share` of the pixels, and, where the step count
/// and termination agree, every beauty channel by at most `beauty`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// The share of pixels, 0..1, whose step count or termination may differ.
    pub steps_share: f64,
    /// The largest difference of a beauty channel (linear) where the rays agree.
    pub beauty: f32,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            steps_share: 0.005,
            beauty: 1e-3,
        }
    }
}

/// How two renders differ, by the measures of `Tolerance`.
#[derive(Debug, Clone, PartialEq)]
pub struct Agreement {
    /// Pixels compared.
    pub pixels: usize,
    /// Pixels whose step count or termination differ.
    pub steps_differ: usize,
    /// The largest beauty difference over pixels whose rays agree.
    pub beauty_max: f32,
    /// Pixels whose rays agree but whose beauty differs by more than the tolerance.
    pub beauty_over: usize,
}

impl Agreement {
    /// The share of pixels, 0..1, whose step count or termination differ.
    pub fn steps_share(&self) -> f64 {
        self.steps_differ as f64 / self.pixels.max(1) as f64
    }

    /// Whether the two renders agree within `tolerance`.
    pub fn within(&self, tolerance: &Tolerance) -> bool {
        self.steps_share() <= tolerance.steps_share && self.beauty_over == 0
    }
}

/// The channels `agreement` compares, as vkmarch names them.
const COMPARED: [&str; 6] = ["steps.Y", "termination.Y", "R", "G", "B", "A"];

/// Compares the channels of two renders the same size, looked up by name.
fn agreement_of<'a>(
    pixels: usize,
    a: impl Fn(&'static str) -> &'a [f32],
    b: impl Fn(&'static str) -> &'a [f32],
    tolerance: &Tolerance,
) -> Agreement {
    let [(steps_a, steps_b), (end_a, end_b), beauty @ ..] = COMPARED.map(|name| (a(name), b(name)));
    let mut result = Agreement {
        pixels,
        steps_differ: 0,
        beauty_max: 0.0,
        beauty_over: 0,
    };
    for i in 0..pixels {
        if steps_a[i].to_bits() != steps_b[i].to_bits() || end_a[i].to_bits() != end_b[i].to_bits()
        {
            result.steps_differ += 1;
            continue;
        }
        let worst = beauty
            .iter()
            .map(|(x, y)| (x[i] - y[i]).abs())
            .fold(
                0.0f32,
                |m, d| if d.is_nan() { f32::INFINITY } else { m.max(d) },
            );
        result.beauty_max = result.beauty_max.max(worst);
        if worst > tolerance.beauty {
            result.beauty_over += 1;
        }
    }
    result
}

/// How two frames of one scene agree (see `Tolerance`).
pub fn frame_agreement(
    a: &Frame,
    b: &Frame,
    tolerance: &Tolerance,
) -> Result<Agreement, CompareError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(CompareError::SizeDiffers(
            a.width, a.height, b.width, b.height,
        ));
    }
    for (frame, which) in [(a, "first"), (b, "second")] {
        if let Some(channel) = COMPARED.into_iter().find(|c| frame.channel(c).is_none()) {
            return Err(CompareError::NoChannel { which, channel });
        }
    }
    Ok(agreement_of(
        a.pixel_count(),
        |name| a.channel(name).unwrap_or_default(),
        |name| b.channel(name).unwrap_or_default(),
        tolerance,
    ))
}

/// The first part of an EXR: its size, float channels by name and header
/// attributes as text.
struct ExrChannels {
    width: u32,
    height: u32,
    channels: HashMap<String, Vec<f32>>,
    attributes: std::collections::BTreeMap<String, String>,
}

/// A header attribute's value as `inspect` and `compare` show it.
fn attribute_text(value: &exr::meta::attribute::AttributeValue) -> String {
    use exr::meta::attribute::AttributeValue;
    match value {
        AttributeValue::Text(text) => crate::output::text_string(text),
        AttributeValue::I32(v) => v.to_string(),
        AttributeValue::F32(v) => v.to_string(),
        AttributeValue::F64(v) => v.to_string(),
        other => format!("{other:?}"),
    }
}

fn read_channels(path: &Path) -> Result<ExrChannels, CompareError> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|err| CompareError::Unreadable {
            path: path.to_owned(),
            message: err.to_string(),
        })?;
    let size = image.layer_data.size;
    let layer = &image.layer_data.attributes;
    let mut attributes: std::collections::BTreeMap<String, String> = layer
        .other
        .iter()
        .map(|(key, value)| (crate::output::text_string(key), attribute_text(value)))
        .collect();
    if let Some(software) = &layer.software_name {
        attributes.insert("software".into(), crate::output::text_string(software));
    }
    attributes.insert(
        "compression".into(),
        crate::output::compression_name(image.layer_data.encoding.compression),
    );
    let channels = image
        .layer_data
        .channel_data
        .list
        .into_iter()
        .map(|c| {
            let values = c.sample_data.values_as_f32().collect();
            (c.name.to_string(), values)
        })
        .collect();
    Ok(ExrChannels {
        width: size.width() as u32,
        height: size.height() as u32,
        channels,
        attributes,
    })
}

/// How one AOV (or another layer: channels named `layer.x`) differs between
/// two files, over the channels both have.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerDifference {
    /// The AOV's name (`beauty`, `steps`), or the layer's.
    pub name: String,
    /// Its channels, as the files name them.
    pub channels: Vec<String>,
    /// The largest difference of any channel at any pixel.
    pub max: f64,
    /// The mean difference over its channels and the pixels.
    pub mean: f64,
    /// Pixels where any of its channels differs (NaN against a number too).
    pub pixels: usize,
    /// For the beauty, the PSNR of the second's R G B against the first's
    /// (see [`beauty_psnr`]).
    pub psnr: Option<f64>,
}

/// What differs between two EXR files of one size: each layer's values,
/// the channels only one holds, the header attributes, and per pixel the
/// difference `--diff` draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Differences {
    /// The files' width and height.
    pub width: u32,
    /// The files' height.
    pub height: u32,
    /// Each layer both files have, in the AOV table's order then by name.
    pub layers: Vec<LayerDifference>,
    /// Channels only the first file has, and only the second.
    pub only: [Vec<String>; 2],
    /// Header attributes whose values differ, with the first's and the
    /// second's (`None` where one file has none).
    pub attributes: Vec<(String, Option<String>, Option<String>)>,
    /// What the picture shows: the beauty's (R G B), or else the first
    /// layer's; and per pixel its largest channel difference.
    pub picture: Option<(String, Vec<f32>)>,
}

/// The layer a channel belongs to: its AOV's name, or what comes before
/// its last `.`.
fn layer_of(channel: &str) -> String {
    Aov::ALL
        .into_iter()
        .find(|aov| aov.channels().contains(&channel))
        .map_or_else(
            || {
                channel
                    .rsplit_once('.')
                    .map_or(channel, |(layer, _)| layer)
                    .to_owned()
            },
            |aov| aov.name().to_owned(),
        )
}

/// Reads two EXRs and says how they differ (see [`Differences`]).
pub fn file_differences(a: &Path, b: &Path) -> Result<Differences, CompareError> {
    let (first, second) = (read_channels(a)?, read_channels(b)?);
    if (first.width, first.height) != (second.width, second.height) {
        return Err(CompareError::SizeDiffers(
            first.width,
            first.height,
            second.width,
            second.height,
        ));
    }
    let pixels = first.width as usize * first.height as usize;
    let sorted = |names: Vec<&String>| {
        let mut names: Vec<String> = names.into_iter().cloned().collect();
        names.sort();
        names
    };
    let only = [
        sorted(
            first
                .channels
                .keys()
                .filter(|c| !second.channels.contains_key(*c))
                .collect(),
        ),
        sorted(
            second
                .channels
                .keys()
                .filter(|c| !first.channels.contains_key(*c))
                .collect(),
        ),
    ];
    let mut grouped: std::collections::BTreeMap<(usize, String), Vec<String>> = Default::default();
    for name in first
        .channels
        .keys()
        .filter(|c| second.channels.contains_key(*c))
    {
        let layer = layer_of(name);
        let order = Aov::ALL
            .iter()
            .position(|aov| aov.name() == layer)
            .unwrap_or(Aov::ALL.len());
        grouped
            .entry((order, layer))
            .or_default()
            .push(name.clone());
    }
    let mut layers = Vec::new();
    let mut picture = None;
    for ((_, name), channels) in grouped {
        let (layer, per_pixel) = layer_difference(&first, &second, name, channels, pixels);
        if picture.is_none() || layer.name == "beauty" {
            let rgb = if layer.name == "beauty" {
                beauty_difference(&first, &second, &layer.channels, pixels)
            } else {
                per_pixel
            };
            picture = Some((layer.name.clone(), rgb));
        }
        layers.push(layer);
    }
    let keys: std::collections::BTreeSet<&String> = first
        .attributes
        .keys()
        .chain(second.attributes.keys())
        .collect();
    let attributes = keys
        .into_iter()
        .filter_map(|key| {
            let (x, y) = (first.attributes.get(key), second.attributes.get(key));
            (x != y).then(|| (key.clone(), x.cloned(), y.cloned()))
        })
        .collect();
    Ok(Differences {
        width: first.width,
        height: first.height,
        layers,
        only,
        attributes,
        picture,
    })
}

/// How one layer's channels differ between the files, and per pixel the
/// largest difference of any of them.
fn layer_difference(
    first: &ExrChannels,
    second: &ExrChannels,
    name: String,
    mut channels: Vec<String>,
    pixels: usize,
) -> (LayerDifference, Vec<f32>) {
    channels.sort_by_key(|c| {
        // R G B A in that order, as the beauty is read.
        ["R", "G", "B", "A"]
            .iter()
            .position(|k| k == c)
            .map_or_else(|| c.clone(), |i| i.to_string())
    });
    let mut per_pixel = vec![0.0f32; pixels];
    let (mut max, mut sum) = (0.0f64, 0.0f64);
    for channel in &channels {
        let (x, y) = (&first.channels[channel], &second.channels[channel]);
        for (i, (p, q)) in x.iter().zip(y).enumerate() {
            let d = if p.to_bits() == q.to_bits() {
                0.0
            } else if p.is_nan() || q.is_nan() || p.is_infinite() || q.is_infinite() {
                f64::INFINITY
            } else {
                (f64::from(*p) - f64::from(*q)).abs()
            };
            max = max.max(d);
            if d.is_finite() {
                sum += d;
            }
            per_pixel[i] = per_pixel[i].max(d as f32);
        }
    }
    let differing = per_pixel.iter().filter(|d| **d != 0.0).count();
    let psnr = (name == "beauty").then(|| {
        let squared: f64 = ["R", "G", "B"]
            .iter()
            .filter(|c| channels.iter().any(|n| n == *c))
            .flat_map(|c| {
                first.channels[*c]
                    .iter()
                    .zip(&second.channels[*c])
                    .map(|(p, q)| (f64::from(*p) - f64::from(*q)).powi(2))
            })
            .sum();
        10.0 * (1.0 / (squared / (3 * pixels).max(1) as f64)).log10()
    });
    let layer = LayerDifference {
        mean: sum / (pixels * channels.len()).max(1) as f64,
        name,
        channels,
        max,
        pixels: differing,
        psnr,
    };
    (layer, per_pixel)
}

/// Per pixel, the beauty's largest difference in R, G or B (alpha aside).
fn beauty_difference(
    first: &ExrChannels,
    second: &ExrChannels,
    channels: &[String],
    pixels: usize,
) -> Vec<f32> {
    let mut rgb = vec![0.0f32; pixels];
    for c in ["R", "G", "B"]
        .iter()
        .filter(|c| channels.iter().any(|n| n == *c))
    {
        for (i, (p, q)) in first.channels[*c]
            .iter()
            .zip(&second.channels[*c])
            .enumerate()
        {
            let d = (p - q).abs();
            rgb[i] = rgb[i].max(if d.is_nan() { f32::INFINITY } else { d });
        }
    }
    rgb
}

/// How the renders in two EXR files agree (see `Tolerance`).
pub fn file_agreement(
    a: &Path,
    b: &Path,
    tolerance: &Tolerance,
) -> Result<Agreement, CompareError> {
    let (first, second) = (read_channels(a)?, read_channels(b)?);
    if (first.width, first.height) != (second.width, second.height) {
        return Err(CompareError::SizeDiffers(
            first.width,
            first.height,
            second.width,
            second.height,
        ));
    }
    for (file, path) in [(&first, a), (&second, b)] {
        if let Some(channel) = COMPARED
            .into_iter()
            .find(|c| !file.channels.contains_key(*c))
        {
            return Err(CompareError::MissingChannel {
                path: path.to_owned(),
                channel,
            });
        }
    }
    Ok(agreement_of(
        first.width as usize * first.height as usize,
        |name| first.channels[name].as_slice(),
        |name| second.channels[name].as_slice(),
        tolerance,
    ))
}

/// The peak signal-to-noise ratio of `b`'s beauty against `a`'s, in dB:
/// `10 log10(1 / MSE)`, the mean squared error taken over R, G and B of
/// every pixel, with a peak of 1.0 (linear values, unclamped; alpha left
/// out). Identical beauties give infinity.
pub fn beauty_psnr(a: &Frame, b: &Frame) -> Result<f64, CompareError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(CompareError::SizeDiffers(
            a.width, a.height, b.width, b.height,
        ));
    }
    let (a, b) = (rgb(a, "first")?, rgb(b, "second")?);
    let mut squared = 0.0f64;
    let mut count = 0usize;
    for (x, y) in a.iter().zip(b) {
        squared += x
            .iter()
            .zip(y)
            .map(|(p, q)| (f64::from(*p) - f64::from(*q)).powi(2))
            .sum::<f64>();
        count += x.len();
    }
    let mse = squared / count.max(1) as f64;
    Ok(10.0 * (1.0 / mse).log10())
}

fn rgb<'a>(frame: &'a Frame, which: &'static str) -> Result<&'a [Vec<f32>], CompareError> {
    frame
        .layer(Aov::Beauty)
        .map(|layer| &layer.channels[..3])
        .ok_or(CompareError::NoBeauty(which))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::AovSet;

    fn grey(width: u32, height: u32, value: f32) -> Frame {
        let mut frame = Frame::zeroed(width, height, &AovSet::new([Aov::Beauty]));
        for channel in &mut frame.layer_mut(Aov::Beauty).unwrap().channels[..3] {
            channel.fill(value);
        }
        frame
    }

    #[test]
    fn psnr_of_a_known_error() {
        let a = grey(4, 2, 0.5);
        assert_eq!(beauty_psnr(&a, &a), Ok(f64::INFINITY));
        // Every sample 0.1 off: MSE 0.01, 20 dB.
        let psnr = beauty_psnr(&a, &grey(4, 2, 0.6)).unwrap();
        assert!((psnr - 20.0).abs() < 1e-5, "{psnr}");
        // One sample of 24 off by 1: MSE 1/24.
        let mut b = a.clone();
        b.layer_mut(Aov::Beauty).unwrap().channels[1][5] = 1.5;
        // Alpha does not count.
        b.layer_mut(Aov::Beauty).unwrap().channels[3][0] = 1.0;
        let psnr = beauty_psnr(&a, &b).unwrap();
        assert!((psnr - 10.0 * 24f64.log10()).abs() < 1e-9, "{psnr}");
    }

    #[test]
    fn frames_that_cannot_be_compared() {
        assert_eq!(
            beauty_psnr(&grey(4, 2, 0.5), &grey(2, 4, 0.5)),
            Err(CompareError::SizeDiffers(4, 2, 2, 4))
        );
        let steps = Frame::zeroed(4, 2, &AovSet::new([Aov::Steps]));
        assert_eq!(
            beauty_psnr(&grey(4, 2, 0.5), &steps),
            Err(CompareError::NoBeauty("second"))
        );
    }
}
