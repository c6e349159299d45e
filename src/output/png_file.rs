//! 8-bit PNGs of a frame: the beauty, and the views of `views` at the
//! render's size with their legends apart. PNGs are for looking at; the
//! EXR holds the data.

use std::io::Write;

use super::canvas::{font_scale, Canvas};
use super::views::{self, Picture, Scale, ViewSettings};
use super::OutputError;
use super::{OutputSection, PngTransfer, ToneMap};
use crate::film::{Aov, AovLayer, Frame};

/// The sRGB transfer curve (IEC 61966-2-1) for a linear value.
fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.003_130_8 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

pub(super) fn quantize(value: f32) -> u8 {
    if value.is_nan() {
        0
    } else {
        (value.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

pub(super) fn encode_rgb8(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, OutputError> {
    let mut bytes = Vec::new();
    write_rgb8_rows(&mut bytes, width, height, [rgb.to_vec()])?;
    Ok(bytes)
}

fn write_rgb8_rows<W: Write>(
    out: W,
    width: u32,
    height: u32,
    bands: impl IntoIterator<Item = Vec<u8>>,
) -> Result<(), OutputError> {
    write_rgb8_rows_with(out, width, height, None, bands)
}

/// Writes an 8-bit RGB PNG to `out` from `bands` of whole rows, top first,
/// each compressed as it comes (fdeflate's fast mode: PNGs here are for
/// looking at, and the deflate would otherwise cost more than the trace),
/// with `description` as its `Description` text.
fn write_rgb8_rows_with<W: Write>(
    out: W,
    width: u32,
    height: u32,
    description: Option<&str>,
    bands: impl IntoIterator<Item = Vec<u8>>,
) -> Result<(), OutputError> {
    let mut failure = None;
    let written = (|| {
        let out = Failures {
            inner: out,
            first: &mut failure,
        };
        let mut encoder = png::Encoder::new(out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        if let Some(text) = description {
            encoder.add_text_chunk("Description".into(), text.into())?;
        }
        let mut writer = encoder.write_header()?;
        let mut rows = writer.stream_writer()?;
        for band in bands {
            rows.write_all(&band).map_err(png::EncodingError::from)?;
        }
        rows.finish()
    })();
    match (written, failure) {
        (Err(_), Some(err)) => Err(OutputError::Png(png::EncodingError::IoError(err))),
        (written, _) => Ok(written?),
    }
}

/// A writer that keeps what its first failure was: the png crate's stream
/// writer hands I/O errors on as text, which loses their kind (a full
/// disk among them).
struct Failures<'a, W> {
    inner: W,
    first: &'a mut Option<std::io::Error>,
}

impl<W> Failures<'_, W> {
    fn keep<T>(&mut self, result: std::io::Result<T>) -> std::io::Result<T> {
        result.inspect_err(|err| {
            if self.first.is_none() {
                *self.first = Some(match err.raw_os_error() {
                    Some(code) => std::io::Error::from_raw_os_error(code),
                    None => std::io::Error::new(err.kind(), err.to_string()),
                });
            }
        })
    }
}

impl<W: Write> Write for Failures<'_, W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let result = self.inner.write(buf);
        self.keep(result)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        let result = self.inner.flush();
        self.keep(result)
    }
}

/// Writes the beauty of `bands` (frames as wide as the image, top first,
/// together `height` rows) as a PNG to `out`.
pub(crate) fn write_beauty_png<W, B>(
    out: W,
    width: u32,
    height: u32,
    output: &OutputSection,
    bands: impl IntoIterator<Item = B>,
) -> Result<(), OutputError>
where
    W: Write,
    B: std::ops::Deref<Target = Frame>,
{
    let mut missing = false;
    let rows = bands
        .into_iter()
        .map_while(|band| match band.layer(Aov::Beauty) {
            Some(layer) => Some(beauty_colours(layer, output).as_flattened().to_vec()),
            None => {
                missing = true;
                None
            }
        });
    let written = write_rgb8_rows(out, width, height, rows);
    if missing {
        return Err(OutputError::MissingAov(Aov::Beauty));
    }
    written
}

/// A scene-linear value after the tone curve, in [0, 1] for every curve but `None`.
pub fn tone_map(value: f32, curve: ToneMap) -> f32 {
    match curve {
        ToneMap::None => value,
        ToneMap::Reinhard => value / (1.0 + value),
        // Narkowicz 2015, "ACES Filmic Tone Mapping Curve".
        ToneMap::Aces => (value * (2.51 * value + 0.03)) / (value * (2.43 * value + 0.59) + 0.14),
    }
}

/// A linear beauty value to 8 bits: exposure, tone curve, transfer.
fn beauty_encoder(output: &OutputSection) -> impl Fn(f32) -> u8 + '_ {
    let gain = output.exposure.exp2();
    move |v: f32| {
        let v = tone_map((v * gain).max(0.0), output.tone_map);
        match output.png_transfer {
            PngTransfer::Linear => quantize(v),
            PngTransfer::Srgb => quantize(srgb_encode(v)),
        }
    }
}

/// The beauty's RGB (alpha dropped, as the tutorial shows it): scaled by the
/// exposure, tone-mapped, then linear or sRGB-encoded.
pub(super) fn beauty_colours(layer: &AovLayer, output: &OutputSection) -> Vec<[u8; 3]> {
    let encode = beauty_encoder(output);
    let [r, g, b] = [0, 1, 2].map(|c| &layer.channels[c]);
    (0..r.len())
        .map(|i| [encode(r[i]), encode(g[i]), encode(b[i])])
        .collect()
}

/// The beauty as an 8-bit RGB PNG, as [`OutputSection`]'s exposure, tone
/// curve and transfer say; fails with [`OutputError::MissingAov`] without a
/// beauty.
pub fn encode_beauty_png(frame: &Frame, output: &OutputSection) -> Result<Vec<u8>, OutputError> {
    let mut bytes = Vec::new();
    write_beauty_png(&mut bytes, frame.width, frame.height, output, [frame])?;
    Ok(bytes)
}

/// The PNG view of `aov`, exactly the frame's size so it overlays the
/// render, its legend's words in the PNG's `Description` text; and, with
/// `legend`, the legend as a PNG of its own (see `encode_legend`).
pub fn encode_view_png(
    frame: &Frame,
    aov: Aov,
    settings: &ViewSettings,
    legend: bool,
) -> Result<(Vec<u8>, Option<Vec<u8>>), OutputError> {
    let picture = views::picture(frame, aov, settings).ok_or(OutputError::MissingAov(aov))?;
    let mut view = Vec::new();
    write_rgb8_rows_with(
        &mut view,
        frame.width,
        frame.height,
        Some(&picture.legend),
        [picture.pixels.as_flattened().to_vec()],
    )?;
    let legend = legend
        .then(|| {
            let canvas = legend_canvas(&picture, frame.width);
            encode_rgb8(canvas.width, canvas.height, &canvas.rgb)
        })
        .transpose()?;
    Ok((view, legend))
}

/// A view's legend, as wide as the view (at least `MIN_LEGEND_WIDTH`): its
/// colour bar or key, then its words, wrapped, in a font that grows with
/// the width.
pub(super) fn legend_canvas(picture: &Picture, view_width: u32) -> Canvas {
    let width = view_width.max(MIN_LEGEND_WIDTH);
    let s = font_scale(width);
    let per_line = (width.saturating_sub(4 * s) / (8 * s)).max(1) as usize;
    let lines = wrap(&picture.legend, per_line);
    let bar = picture.scale.as_ref().and_then(Scale::bar);
    let key = picture.scale.as_ref().map_or(&[][..], Scale::key);
    let key_width = width - 4 * s;
    let key_rows = 12 * s * super::canvas::key_lines(key_width, key, s).len() as u32;
    let bar_rows = if bar.is_some() { 7 * s } else { 0 };
    let height = 2 * s + bar_rows + key_rows + 10 * s * lines.len() as u32 + s;
    let mut canvas = Canvas::new(width, height);
    let (x, mut y) = (2 * s, 2 * s);
    if let Some(colour) = bar {
        for dx in 0..width - 4 * s {
            let c = colour(dx as f32 / (width - 4 * s - 1).max(1) as f32);
            for dy in 0..5 * s {
                canvas.put(x + dx, y + dy, c);
            }
        }
        y += bar_rows;
    }
    canvas.wrapped_key(x, y - 2 * s, key_width, key, s);
    y += key_rows;
    for line in lines {
        canvas.text_scaled(x, y, &line, s);
        y += 10 * s;
    }
    canvas
}

/// A difference map of two renders (`vkmarch compare --diff`): per pixel,
/// `difference` (of the layer `what`) on the Turbo map from 0 to the
/// largest, black where they are identical, white where one is not a
/// number; its legend under it, in the same PNG, and in its Description.
pub fn encode_difference_png(
    width: u32,
    height: u32,
    what: &str,
    difference: &[f32],
) -> Result<Vec<u8>, OutputError> {
    const IDENTICAL: [u8; 3] = [0, 0, 0];
    const NOT_FINITE: [u8; 3] = [255, 255, 255];
    let largest = difference
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0f32, f32::max);
    let pixels: Vec<[u8; 3]> = difference
        .iter()
        .map(|d| match *d {
            0.0 => IDENTICAL,
            d if !d.is_finite() => NOT_FINITE,
            d => super::colormap::turbo_rgb8(d / largest.max(f32::MIN_POSITIVE)),
        })
        .collect();
    let differing = difference.iter().filter(|d| **d != 0.0).count();
    let picture = Picture {
        legend: format!(
            "{what}: |first - second|, the largest over its channels, 0 .. {}; black where identical, white where not a finite number ({differing} of {} pixels differ)",
            views::num(largest),
            difference.len()
        ),
        range: String::new(),
        scale: Some(Scale::BarAndKey(
            super::colormap::turbo_rgb8,
            vec![
                (IDENTICAL, "identical".into()),
                (NOT_FINITE, "NaN or infinite".into()),
            ],
        )),
        pixels,
    };
    let legend = legend_canvas(&picture, width);
    let mut rgb = picture.pixels.as_flattened().to_vec();
    // The legend, as wide as the map or wider: the map padded to it.
    let total_width = width.max(legend.width);
    if total_width > width {
        rgb = rgb
            .chunks(width as usize * 3)
            .flat_map(|row| {
                let mut row = row.to_vec();
                row.resize(total_width as usize * 3, 24);
                row
            })
            .collect();
    }
    for row in legend.rgb.chunks(legend.width as usize * 3) {
        let mut row = row.to_vec();
        row.resize(total_width as usize * 3, 24);
        rgb.extend(row);
    }
    let mut bytes = Vec::new();
    write_rgb8_rows_with(
        &mut bytes,
        total_width,
        height + legend.height,
        Some(&picture.legend),
        [rgb],
    )?;
    Ok(bytes)
}

/// The narrowest legend, so a small view's legend still says something.
pub const MIN_LEGEND_WIDTH: u32 = 320;

/// `text` broken at spaces into lines of at most `width` characters.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split(' ') {
        let line = lines.last_mut().expect("one line at least");
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            lines.push(word.to_owned());
        } else {
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::AovSet;
    use crate::output::colormap;

    /// A disk with `0` bytes free.
    struct Full(usize);

    impl Write for Full {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if buf.len() > self.0 {
                return Err(std::io::ErrorKind::StorageFull.into());
            }
            self.0 -= buf.len();
            Ok(buf.len())
        }

        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_full_disk_under_the_stream_writer_is_still_a_full_disk() {
        let rgb: Vec<u8> = (0..64 * 64 * 3).map(|i| (i * 31 % 251) as u8).collect();
        let err = write_rgb8_rows(Full(100), 64, 64, [rgb]).unwrap_err();
        let err = err.writing(std::path::Path::new("x.png"));
        assert!(matches!(err, OutputError::NoSpace { .. }), "{err}");
    }

    #[test]
    fn srgb_curve_known_values() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_encode(0.18) - 0.4614).abs() < 1e-3);
    }

    fn decode(png: &[u8]) -> (image::RgbImage, Option<String>) {
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let reader = decoder.read_info().unwrap();
        let text = reader
            .info()
            .uncompressed_latin1_text
            .iter()
            .find(|t| t.keyword == "Description")
            .map(|t| t.text.clone());
        (image::load_from_memory(png).unwrap().to_rgb8(), text)
    }

    #[test]
    fn views_keep_the_render_size_and_put_the_legend_apart() {
        let mut frame = Frame::zeroed(
            3,
            1,
            &AovSet::new([Aov::Steps, Aov::Normal, Aov::Depth, Aov::Termination]),
        );
        frame.layer_mut(Aov::Steps).unwrap().channels[0] = vec![0.0, 16.0, 32.0];
        frame.layer_mut(Aov::Normal).unwrap().channels[0] = vec![1.0, -1.0, 0.0];
        frame.layer_mut(Aov::Depth).unwrap().channels[0] = vec![2.0, 4.0, 1e10];
        frame.layer_mut(Aov::Termination).unwrap().channels[0] = vec![0.0, 1.0, 2.0];
        let settings = ViewSettings::default();
        for aov in [Aov::Steps, Aov::Normal, Aov::Depth, Aov::Termination] {
            let (view, legend) = encode_view_png(&frame, aov, &settings, true).unwrap();
            let (view, text) = decode(&view);
            assert_eq!(view.dimensions(), (3, 1), "{aov}");
            assert!(text.unwrap().starts_with(aov.name()), "{aov}");
            let (legend, _) = decode(&legend.unwrap());
            assert_eq!(legend.width(), MIN_LEGEND_WIDTH, "{aov}");
            assert!(legend.height() >= 10, "{aov}");
            let (_, none) = encode_view_png(&frame, aov, &settings, false).unwrap();
            assert!(none.is_none());
        }
        let view = |aov| decode(&encode_view_png(&frame, aov, &settings, false).unwrap().0).0;
        let normals = view(Aov::Normal);
        assert_eq!(normals.get_pixel(0, 0).0, [255, 128, 128]);
        assert_eq!(normals.get_pixel(1, 0).0, [0, 128, 128]);
        let depth = view(Aov::Depth);
        assert_eq!(depth.get_pixel(0, 0).0, [255; 3]);
        assert_eq!(depth.get_pixel(1, 0).0, [40; 3]);
        assert_eq!(depth.get_pixel(2, 0).0, views::DEPTH_MISS);
        let termination = view(Aov::Termination);
        for x in 0..3 {
            assert_eq!(
                termination.get_pixel(x, 0).0,
                views::TERMINATION_COLOURS[x as usize]
            );
        }
        // The range is the rays' that ended (0 .. 16); the ray out of
        // steps has its own colour.
        let steps = view(Aov::Steps);
        assert_eq!(steps.get_pixel(0, 0).0, colormap::turbo_rgb8(0.0));
        assert_eq!(steps.get_pixel(1, 0).0, colormap::turbo_rgb8(1.0));
        assert_eq!(steps.get_pixel(2, 0).0, views::OUT_OF_STEPS);
    }

    #[test]
    fn a_wide_views_legend_is_wide_with_a_bigger_font() {
        let frame = Frame::zeroed(960, 1, &AovSet::new([Aov::Steps]));
        let (_, legend) =
            encode_view_png(&frame, Aov::Steps, &ViewSettings::default(), true).unwrap();
        let (legend, _) = decode(&legend.unwrap());
        assert_eq!(legend.width(), 960);
        // The bar (5 rows per scale step) then a line of 16-pixel text.
        assert_eq!(legend.height(), 2 * 2 + 7 * 2 + 10 * 2 + 2);
    }

    fn first_pixel(red: f32, output: &OutputSection) -> [u8; 3] {
        let mut frame = Frame::zeroed(1, 1, &AovSet::new([Aov::Beauty]));
        frame.layer_mut(Aov::Beauty).unwrap().channels[0][0] = red;
        let png = encode_beauty_png(&frame, output).unwrap();
        image::load_from_memory(&png)
            .unwrap()
            .to_rgb8()
            .get_pixel(0, 0)
            .0
    }

    #[test]
    fn linear_beauty_is_not_gamma_encoded() {
        let linear = OutputSection {
            png_transfer: PngTransfer::Linear,
            ..OutputSection::default()
        };
        assert_eq!(first_pixel(0.5, &linear), [128, 0, 0]);
        assert_eq!(first_pixel(0.5, &OutputSection::default()), [188, 0, 0]);
    }

    #[test]
    fn exposure_and_tone_curves() {
        let output = |exposure: f32, tone_map: ToneMap| OutputSection {
            png_transfer: PngTransfer::Linear,
            exposure,
            tone_map,
            deep: None,
        };
        // One stop doubles: 0.25 -> 0.5.
        assert_eq!(first_pixel(0.25, &output(1.0, ToneMap::None)), [128, 0, 0]);
        // Reinhard maps 1 to 1/2 and never reaches 1.
        assert_eq!(
            first_pixel(1.0, &output(0.0, ToneMap::Reinhard)),
            [128, 0, 0]
        );
        assert!(tone_map(1e6, ToneMap::Reinhard) < 1.0);
        // The ACES fit: 0 -> 0, 0.18 -> ~0.27, large values saturate near 1.
        assert_eq!(tone_map(0.0, ToneMap::Aces), 0.0);
        assert!((tone_map(0.18, ToneMap::Aces) - 0.2666).abs() < 1e-3);
        assert!((tone_map(100.0, ToneMap::Aces) - 1.0305).abs() < 1e-3);
        // Values the curve leaves above 1 clip, as do negatives at 0.
        assert_eq!(first_pixel(-1.0, &output(0.0, ToneMap::Aces)), [0, 0, 0]);
    }
}
