//! 8-bit PNG views of a frame: the beauty, step-count and cost heatmaps with
//! their legends, normals, depth and termination. PNGs are for looking at;
//! the EXR holds the data.

use std::io::Write;

use super::canvas::{Canvas, LEGEND};
use super::{colormap, OutputError};
use crate::film::{Aov, AovLayer, Frame};
use crate::scene::{OutputSection, PngTransfer, ToneMap};

/// The sRGB transfer curve (IEC 61966-2-1) for a linear value.
pub fn srgb_encode(linear: f32) -> f32 {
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

/// Writes an 8-bit RGB PNG to `out` from `bands` of whole rows, top first,
/// each compressed as it comes (fdeflate's fast mode: PNGs here are for
/// looking at, and the deflate would otherwise cost more than the trace).
fn write_rgb8_rows<W: Write>(
    out: W,
    width: u32,
    height: u32,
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
pub fn write_beauty_png<W, B>(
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

// The colour of every pixel of each view, shared by the PNG views and the
// contact sheet.

/// The beauty's RGB (alpha dropped, as the tutorial shows it): scaled by the
/// exposure, tone-mapped, then linear or sRGB-encoded.
pub(super) fn beauty_colours(layer: &AovLayer, output: &OutputSection) -> Vec<[u8; 3]> {
    let encode = beauty_encoder(output);
    let [r, g, b] = [0, 1, 2].map(|c| &layer.channels[c]);
    (0..r.len())
        .map(|i| [encode(r[i]), encode(g[i]), encode(b[i])])
        .collect()
}

/// Normals as colours, `n * 0.5 + 0.5` (misses, whose normal is 0, grey).
pub(super) fn normal_colours(layer: &AovLayer) -> Vec<[u8; 3]> {
    let [x, y, z] = [0, 1, 2].map(|c| &layer.channels[c]);
    let encode = |v: f32| quantize(v * 0.5 + 0.5);
    (0..x.len())
        .map(|i| [encode(x[i]), encode(y[i]), encode(z[i])])
        .collect()
}

/// How each ray ended, as `TERMINATION_COLOURS`.
pub(super) fn termination_colours(codes: &[f32]) -> Vec<[u8; 3]> {
    codes
        .iter()
        .map(|c| TERMINATION_COLOURS[(*c as usize).min(2)])
        .collect()
}

/// `turbo((v - lo) / (hi - lo))`, black where `v` is not finite.
pub(super) fn heatmap_colours(values: &[f32], lo: f32, hi: f32) -> Vec<[u8; 3]> {
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    values
        .iter()
        .map(|v| {
            if v.is_finite() {
                colormap::turbo_rgb8((v - lo) / span)
            } else {
                [0, 0, 0]
            }
        })
        .collect()
}

/// The smallest and largest finite value; (inf, -inf) when there is none.
pub(super) fn finite_range(values: &[f32]) -> (f32, f32) {
    values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        })
}

fn encode_colours(frame: &Frame, colours: &[[u8; 3]]) -> Result<Vec<u8>, OutputError> {
    encode_rgb8(frame.width, frame.height, colours.as_flattened())
}

pub fn encode_beauty_png(frame: &Frame, output: &OutputSection) -> Result<Vec<u8>, OutputError> {
    let mut bytes = Vec::new();
    write_beauty_png(&mut bytes, frame.width, frame.height, output, [frame])?;
    Ok(bytes)
}

pub fn encode_normals_png(frame: &Frame) -> Result<Vec<u8>, OutputError> {
    let layer = frame
        .layer(Aov::Normal)
        .ok_or(OutputError::MissingAov(Aov::Normal))?;
    encode_colours(frame, &normal_colours(layer))
}

/// Depth as grey, white at the nearest hit and black at the farthest;
/// misses (depth `miss_depth` or beyond, or not finite) black.
pub fn encode_depth_png(frame: &Frame, miss_depth: f32) -> Result<Vec<u8>, OutputError> {
    let depth = frame
        .channel("Z")
        .ok_or(OutputError::MissingAov(Aov::Depth))?;
    let hits = hit_depths(depth, miss_depth);
    let (near, far) = finite_range(&hits);
    let span = (far - near).max(f32::MIN_POSITIVE);
    let colours: Vec<[u8; 3]> = hits
        .iter()
        .map(|d| {
            let grey = if d.is_finite() {
                quantize(1.0 - (d - near) / span)
            } else {
                0
            };
            [grey; 3]
        })
        .collect();
    encode_colours(frame, &colours)
}

/// Depths with misses (at `miss_depth` or beyond) as NaN, so the views
/// leave them out of their range and draw them black.
pub(super) fn hit_depths(depth: &[f32], miss_depth: f32) -> Vec<f32> {
    depth
        .iter()
        .map(|d| if *d < miss_depth { *d } else { f32::NAN })
        .collect()
}

/// The termination view, with its key under it.
pub fn encode_termination_png(frame: &Frame) -> Result<Vec<u8>, OutputError> {
    let codes = frame
        .channel("termination.Y")
        .ok_or(OutputError::MissingAov(Aov::Termination))?;
    let mut canvas = Canvas::with_colours(frame.width, &termination_colours(codes), LEGEND);
    canvas.key(0, frame.height, frame.width, &TERMINATION_KEY);
    encode_rgb8(canvas.width, canvas.height, &canvas.rgb)
}

/// The termination view's key: each colour and what it means.
pub const TERMINATION_KEY: [([u8; 3], &str); 3] = [
    (TERMINATION_COLOURS[0], "miss"),
    (TERMINATION_COLOURS[1], "hit"),
    (TERMINATION_COLOURS[2], "out of steps"),
];

/// Miss (past the maximum distance): dark blue; hit: light grey; out of
/// steps: red, the pixels that need attention.
pub const TERMINATION_COLOURS: [[u8; 3]; 3] = [[20, 30, 80], [200, 200, 200], [230, 30, 30]];

/// Step counts as Turbo colours: `turbo(steps / max_steps)`, so 0 is dark blue
/// and a ray that used its whole budget is dark red; a legend under the image.
pub fn encode_steps_heatmap_png(frame: &Frame, max_steps: u32) -> Result<Vec<u8>, OutputError> {
    let steps = frame
        .channel("steps.Y")
        .ok_or(OutputError::MissingAov(Aov::Steps))?;
    encode_heatmap(
        frame,
        steps,
        max_steps as f32,
        &format!("steps 0 .. {max_steps}"),
    )
}

/// SDF evaluations per pixel as Turbo colours from 0 to the frame's largest.
pub fn encode_cost_heatmap_png(frame: &Frame) -> Result<Vec<u8>, OutputError> {
    let cost = frame
        .channel("cost.Y")
        .ok_or(OutputError::MissingAov(Aov::Cost))?;
    let most = cost.iter().copied().fold(0.0f32, f32::max);
    encode_heatmap(frame, cost, most, &format!("cost 0 .. {most}"))
}

/// `values` as `turbo(value / top)` over `LEGEND` more rows with its legend.
fn encode_heatmap(
    frame: &Frame,
    values: &[f32],
    top: f32,
    legend: &str,
) -> Result<Vec<u8>, OutputError> {
    let colours = heatmap_colours(values, 0.0, top.max(1.0));
    let mut canvas = Canvas::with_colours(frame.width, &colours, LEGEND);
    canvas.legend(0, frame.height, frame.width, legend);
    encode_rgb8(canvas.width, canvas.height, &canvas.rgb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::AovSet;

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

    #[test]
    fn normal_depth_and_termination_views() {
        let mut frame = Frame::zeroed(
            3,
            1,
            &AovSet::new([Aov::Normal, Aov::Depth, Aov::Termination]),
        );
        frame.layer_mut(Aov::Normal).unwrap().channels[0] = vec![1.0, -1.0, 0.0];
        frame.layer_mut(Aov::Depth).unwrap().channels[0] = vec![2.0, 4.0, 1e10];
        frame.layer_mut(Aov::Termination).unwrap().channels[0] = vec![0.0, 1.0, 2.0];
        let decode = |png: Vec<u8>| image::load_from_memory(&png).unwrap().to_rgb8();
        let normals = decode(encode_normals_png(&frame).unwrap());
        assert_eq!(normals.get_pixel(0, 0).0, [255, 128, 128]);
        assert_eq!(normals.get_pixel(1, 0).0, [0, 128, 128]);
        let depth = decode(encode_depth_png(&frame, 1e10).unwrap());
        assert_eq!([0, 1, 2].map(|x| depth.get_pixel(x, 0).0[0]), [255, 0, 0]);
        frame.layer_mut(Aov::Depth).unwrap().channels[0][2] = f32::INFINITY;
        let depth = decode(encode_depth_png(&frame, f32::INFINITY).unwrap());
        assert_eq!([0, 1, 2].map(|x| depth.get_pixel(x, 0).0[0]), [255, 0, 0]);
        let termination = decode(encode_termination_png(&frame).unwrap());
        for x in 0..3 {
            assert_eq!(
                termination.get_pixel(x, 0).0,
                TERMINATION_COLOURS[x as usize]
            );
        }
    }

    #[test]
    fn heatmap_pixels_are_the_colour_map() {
        let mut frame = Frame::zeroed(3, 1, &AovSet::new([Aov::Steps]));
        frame.layer_mut(Aov::Steps).unwrap().channels[0] = vec![0.0, 16.0, 32.0];
        let png = encode_steps_heatmap_png(&frame, 32).unwrap();
        let decoded = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(decoded.get_pixel(0, 0).0, colormap::turbo_rgb8(0.0));
        assert_eq!(decoded.get_pixel(1, 0).0, colormap::turbo_rgb8(0.5));
        assert_eq!(decoded.get_pixel(2, 0).0, colormap::turbo_rgb8(1.0));
        // The legend: the bar from dark blue to dark red under the image.
        assert_eq!(decoded.height(), 1 + LEGEND);
        assert_eq!(decoded.get_pixel(0, 1 + 3).0, colormap::turbo_rgb8(0.0));
        assert_eq!(decoded.get_pixel(2, 1 + 3).0, colormap::turbo_rgb8(1.0));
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
