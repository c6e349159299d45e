//! The deep march file (`--deep`): for every pixel, one point sample per
//! evaluation of each beauty sample's march (Z = ZBack = its ray parameter
//! t, RGBA 0, the field's value and the step's index in `field.Y` and
//! `step.Y`, the beauty sample in `ray.Y`), and for each beauty sample that
//! hit a surface, or drew the background, a sample with its colour. Each
//! pixel's samples are sorted by Z (`deepImageState` sorted). Compositing
//! front to back (what `oiiotool --flatten`, Nuke's DeepToImage and
//! OpenEXR's flattening do) gives back the flat file's beauty: a colour
//! sample holds its beauty sample's premultiplied colour times its share of
//! the pixel's filter weight, divided by the transmittance the samples in
//! front of it leave (one minus the coverage they add), so that the
//! composite is the filtered sum. Surface samples carry the object's id
//! (Deep IDs' `id` channel, the Cryptomatte hash of its name); the
//! manifest maps names to ids.

use std::io::{Seek, Write};
use std::ops::Deref;

use super::deep_exr::{
    Attribute, DeepChannel, DeepCompression, DeepHeader, DeepImageState, DeepLine, DeepWriter,
    SampleType,
};
use super::{ExrCompression, ExrLayout, ExrMetadata, HeaderValue, OutputError, REC709};
use crate::film::Termination;
use crate::march::MarchBand;

/// The channels of a deep march file, sorted by name as OpenEXR stores them.
pub(crate) const CHANNELS: [(&str, SampleType); 10] = [
    ("A", SampleType::Float),
    ("B", SampleType::Float),
    ("G", SampleType::Float),
    ("R", SampleType::Float),
    ("Z", SampleType::Float),
    ("ZBack", SampleType::Float),
    ("field.Y", SampleType::Float),
    ("id", SampleType::Uint),
    ("ray.Y", SampleType::Float),
    ("step.Y", SampleType::Float),
];

/// The `step.Y` of a colour sample: not an evaluation.
pub(crate) const COLOUR_STEP: f32 = -1.0;

/// The header attribute holding the manifest of object ids, as JSON
/// `{"name": "id in hex"}`.
pub(crate) const ID_MANIFEST: &str = "vkmarch/idManifest";

/// The codec of a deep file for `--exr-compression`: the OpenEXR library
/// reads deep data compressed with none, RLE and ZIPS only; `None` for
/// the others.
pub(crate) fn deep_compression(compression: ExrCompression) -> Option<DeepCompression> {
    match compression {
        ExrCompression::None => Some(DeepCompression::None),
        ExrCompression::Rle => Some(DeepCompression::Rle),
        ExrCompression::Zips => Some(DeepCompression::Zips),
        ExrCompression::Zip | ExrCompression::Piz => None,
    }
}

/// What the samples of a deep march file need beyond the march.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MarchSamples {
    /// The id of each object, by its index in the tree.
    pub ids: Vec<u32>,
    /// Where a ray that drew the background puts its colour, if its march
    /// ended nearer: `render.max_distance`.
    pub max_distance: f32,
}

/// One sample of a pixel, before it is laid out by channel.
#[derive(Debug, Clone, Copy)]
struct Sample {
    z: f32,
    rgba: [f32; 4],
    field: f32,
    step: f32,
    ray: f32,
    id: u32,
}

/// Scanline `row` of `band` as deep samples.
pub(crate) fn march_line(band: &MarchBand, row: u32, settings: &MarchSamples) -> DeepLine {
    let mut counts = Vec::with_capacity(band.width as usize);
    let mut all: Vec<Sample> = Vec::new();
    let mut pixel: Vec<Sample> = Vec::new();
    for x in 0..band.width {
        pixel.clear();
        let samples = band.pixel(x, row);
        let weights: f32 = samples.iter().map(|s| s.weight).sum();
        for (k, sample) in samples.iter().enumerate() {
            let evaluations = band.evaluations(sample);
            let ray = k as f32;
            pixel.extend(evaluations.iter().enumerate().map(|(i, e)| Sample {
                z: e.t,
                rgba: [0.0; 4],
                field: e.field,
                step: i as f32,
                ray,
                id: 0,
            }));
            let hit = sample.termination == Termination::Hit;
            if !hit && sample.color == [0.0; 4] {
                continue;
            }
            let last = evaluations.last().copied().unwrap_or_default();
            let share = if weights > 0.0 {
                sample.weight / weights
            } else {
                0.0
            };
            pixel.push(Sample {
                z: if hit {
                    last.t
                } else {
                    last.t.max(settings.max_distance)
                },
                rgba: sample.color.map(|c| c * share),
                field: last.field,
                step: COLOUR_STEP,
                ray,
                id: match sample.object {
                    Some(object) if hit => settings.ids.get(object as usize).copied().unwrap_or(0),
                    _ => 0,
                },
            });
        }
        // Stable: at one depth, each ray's steps stay in order, its colour last.
        pixel.sort_by(|a, b| a.z.total_cmp(&b.z));
        let mut transmittance = 1.0f32;
        for sample in pixel.iter_mut().filter(|s| s.step == COLOUR_STEP) {
            let coverage = sample.rgba[3];
            let left = transmittance.max(coverage);
            if left > 0.0 {
                sample.rgba = sample.rgba.map(|c| c / left);
            }
            transmittance = (transmittance - coverage).max(0.0);
        }
        counts.push(pixel.len() as u32);
        all.extend_from_slice(&pixel);
    }
    let floats = |value: fn(&Sample) -> f32| -> Vec<u8> {
        all.iter().flat_map(|s| value(s).to_le_bytes()).collect()
    };
    let channels = vec![
        floats(|s| s.rgba[3]),
        floats(|s| s.rgba[2]),
        floats(|s| s.rgba[1]),
        floats(|s| s.rgba[0]),
        floats(|s| s.z),
        floats(|s| s.z),
        floats(|s| s.field),
        all.iter().flat_map(|s| s.id.to_le_bytes()).collect(),
        floats(|s| s.ray),
        floats(|s| s.step),
    ];
    DeepLine { counts, channels }
}

/// The deep file's header: the flat file's layout and metadata (its
/// `vkmarch/*` settings, camera, frame), the sorted state and the id
/// manifest.
pub(crate) fn deep_header(
    layout: &ExrLayout,
    metadata: &ExrMetadata,
    compression: DeepCompression,
    manifest: String,
) -> DeepHeader {
    let mut attributes = vec![
        (
            "software".to_owned(),
            Attribute::Text(format!("vkmarch {}", env!("CARGO_PKG_VERSION"))),
        ),
        (
            "chromaticities".to_owned(),
            Attribute::Chromaticities([
                REC709.red.0,
                REC709.red.1,
                REC709.green.0,
                REC709.green.1,
                REC709.blue.0,
                REC709.blue.1,
                REC709.white.0,
                REC709.white.1,
            ]),
        ),
        (ID_MANIFEST.to_owned(), Attribute::Text(manifest)),
    ];
    for (name, value) in &metadata.attributes {
        let value = match value {
            HeaderValue::Text(text) => Attribute::Text(text.clone()),
            HeaderValue::Int(v) => Attribute::Int(*v),
            HeaderValue::Float(v) => Attribute::Float(*v),
        };
        attributes.push((format!("vkmarch/{name}"), value));
    }
    if let Some(m) = metadata.world_to_camera {
        attributes.push(("worldToCamera".into(), Attribute::M44f(m)));
    }
    if let Some(m) = metadata.world_to_ndc {
        attributes.push(("worldToNDC".into(), Attribute::M44f(m)));
    }
    if let Some(width) = metadata.screen_window_width {
        attributes.push(("screenWindowWidth".into(), Attribute::Float(width)));
    }
    if let Some(aspect) = metadata.pixel_aspect {
        attributes.push(("pixelAspectRatio".into(), Attribute::Float(aspect)));
    }
    if let Some(frame) = metadata.frame {
        let (n, d) = frame.rate();
        attributes.push(("framesPerSecond".into(), Attribute::Rational(n, d)));
        if let Some(code) = frame.time_code() {
            let mut bytes = Vec::new();
            if code.write(&mut bytes).is_ok() {
                attributes.push((
                    "timeCode".into(),
                    Attribute::Other("timecode".into(), bytes),
                ));
            }
        }
    }
    DeepHeader {
        channels: CHANNELS
            .iter()
            .map(|(name, sample_type)| DeepChannel {
                name: (*name).to_owned(),
                sample_type: *sample_type,
            })
            .collect(),
        origin: (layout.origin.0 as i32, layout.origin.1 as i32),
        width: layout.width,
        height: layout.height,
        display: layout.display,
        compression,
        state: DeepImageState::Sorted,
        attributes,
    }
}

/// Writes the deep march file of `header` to `out` from `bands`, as wide as
/// it and top first; returns the samples written.
pub(crate) fn write_deep_march<W, B>(
    out: W,
    header: DeepHeader,
    settings: &MarchSamples,
    bands: impl IntoIterator<Item = B>,
) -> Result<u64, OutputError>
where
    W: Write + Seek,
    B: Deref<Target = MarchBand>,
{
    use rayon::prelude::*;
    let mut writer = DeepWriter::new(out, header)?;
    for band in bands {
        let band: &MarchBand = &band;
        let lines: Vec<DeepLine> = (0..band.height)
            .into_par_iter()
            .map(|row| march_line(band, row, settings))
            .collect();
        writer.write_lines(lines)?;
    }
    let samples = writer.samples();
    writer.finish()?;
    Ok(samples)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::march::{Evaluation, SampleMarch};

    fn floats(line: &DeepLine, channel: &str) -> Vec<f32> {
        let index = CHANNELS.iter().position(|(n, _)| *n == channel).unwrap();
        line.channels[index]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect()
    }

    /// Front-to-back "over", as OpenEXR defines flattening.
    fn flatten(line: &DeepLine) -> Vec<[f32; 4]> {
        let (r, g, b, a) = (
            floats(line, "R"),
            floats(line, "G"),
            floats(line, "B"),
            floats(line, "A"),
        );
        let mut at = 0;
        line.counts
            .iter()
            .map(|&n| {
                let mut out = [0.0f32; 4];
                for s in at..at + n as usize {
                    let left = 1.0 - out[3];
                    for (o, v) in out.iter_mut().zip([r[s], g[s], b[s], a[s]]) {
                        *o += left * v;
                    }
                }
                at += n as usize;
                out
            })
            .collect()
    }

    fn sample(color: [f32; 4], weight: f32, termination: Termination) -> SampleMarch {
        let object = (termination == Termination::Hit).then_some(1);
        SampleMarch::new(color, weight, termination, object)
    }

    fn march(ts: &[f32]) -> Vec<Evaluation> {
        ts.iter()
            .map(|&t| Evaluation { t, field: 10.0 - t })
            .collect()
    }

    #[test]
    fn flattening_gives_the_filtered_beauty_and_counts_every_step() {
        let settings = MarchSamples {
            ids: vec![11, 22],
            max_distance: 100.0,
        };
        let mut band = MarchBand::new(2, 1, (0, 0), 3);
        // Pixel 0: two hits at different depths (the far one first) and a
        // miss on a drawn background.
        let red = [0.8, 0.1, 0.1, 1.0];
        let blue = [0.1, 0.2, 0.9, 1.0];
        let sky = [0.3, 0.4, 0.5, 1.0];
        band.record(
            (0, 0, 0),
            sample(red, 0.5, Termination::Hit),
            march(&[0.0, 4.0, 6.0]),
        );
        band.record(
            (0, 0, 1),
            sample(blue, 0.25, Termination::Hit),
            march(&[0.0, 2.0]),
        );
        band.record(
            (0, 0, 2),
            sample(sky, 1.0, Termination::Miss),
            march(&[0.0, 50.0, 120.0]),
        );
        // Pixel 1: one hit and two misses on a transparent background.
        band.record(
            (1, 0, 0),
            sample(red, 0.3, Termination::Hit),
            march(&[1.0, 3.0]),
        );
        band.record(
            (1, 0, 1),
            sample([0.0; 4], 0.6, Termination::Miss),
            march(&[1.0, 200.0]),
        );
        band.record(
            (1, 0, 2),
            sample([0.0; 4], 0.1, Termination::OutOfSteps),
            march(&[1.0]),
        );
        let line = march_line(&band, 0, &settings);
        assert_eq!(line.counts, [3 + 2 + 3 + 3, 2 + 2 + 1 + 1]);
        let expected = [
            [0.0, 1.0, 2.0, 3.0].map(|c| {
                (0.5 * red[c as usize] + 0.25 * blue[c as usize] + sky[c as usize]) / 1.75
            }),
            [0.0, 1.0, 2.0, 3.0].map(|c| 0.3 * red[c as usize] / 1.0),
        ];
        for (got, want) in flatten(&line).iter().zip(expected) {
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-6, "{got:?} against {want:?}");
            }
        }
        let z = floats(&line, "Z");
        assert_eq!(z, floats(&line, "ZBack"));
        let mut at = 0;
        for &n in &line.counts {
            let pixel = &z[at..at + n as usize];
            assert!(pixel.windows(2).all(|w| w[0] <= w[1]), "{pixel:?}");
            at += n as usize;
        }
        let (alpha, step, id) = (
            floats(&line, "A"),
            floats(&line, "step.Y"),
            &line.channels[7],
        );
        let points = alpha.iter().filter(|&&a| a == 0.0).count();
        assert_eq!(points, 8 + 5, "one point sample per evaluation");
        assert_eq!(step.iter().filter(|&&s| s == COLOUR_STEP).count(), 4);
        // The hits' ids; the background's is 0; the red hit at its last t.
        let ids: Vec<u32> = id
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(ids.iter().filter(|&&i| i == 22).count(), 3);
        let red_at = (0..11).find(|&s| ids[s] == 22 && z[s] == 6.0);
        assert!(red_at.is_some(), "{z:?} {ids:?}");
        // The sky's colour lies at max_distance or beyond its march's end.
        let sky_at = (0..11)
            .find(|&s| step[s] == COLOUR_STEP && ids[s] == 0)
            .unwrap();
        assert_eq!(z[sky_at], 120.0);
    }

    #[test]
    fn one_sample_keeps_its_colour_exactly() {
        let settings = MarchSamples {
            ids: vec![7, 9],
            max_distance: 1000.0,
        };
        let mut band = MarchBand::new(1, 1, (0, 0), 1);
        let colour = [0.123_456_7, 0.5, 0.987_654_3, 1.0];
        band.record(
            (0, 0, 0),
            sample(colour, 1.0, Termination::Hit),
            march(&[0.0, 3.5]),
        );
        let line = march_line(&band, 0, &settings);
        assert_eq!(flatten(&line)[0], colour);
        assert_eq!(floats(&line, "R")[2], colour[0]);
    }
}
