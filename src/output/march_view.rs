//! Looking at a deep march file (`render --deep`): `inspect --pixel X,Y`
//! prints one pixel's march as a table (each beauty sample's steps: t, the
//! field's value, the running count of overshoots, a note where it fell
//! back, overshot or hit), and writes with `--png` its march profile, the
//! field's value against t; `inspect --row Y --png` draws a row's profile,
//! t against x with every evaluation coloured by the field's value; and
//! `inspect` of a deep file summarises its channels and samples.

use std::fmt::Write as _;
use std::path::Path;

use super::canvas::{font_scale, Canvas};
use super::colormap::turbo_rgb8;
use super::deep_exr::{Attribute, DeepHeader, DeepLine, DeepReader, SampleType};
use super::deep_march::{COLOUR_STEP, ID_MANIFEST};
use super::png_file::encode_rgb8;
use super::OutputError;

/// One evaluation of a ray's march, as the table prints it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarchStep {
    /// Its index in the ray's march, from 0.
    pub step: u32,
    /// The ray parameter of the point evaluated.
    pub t: f32,
    /// The field's value there.
    pub field: f32,
    /// Overshoots so far, this step's included: steps from outside a
    /// surface to inside it, as the `overshoot` AOV counts them.
    pub overshoots: u32,
    /// The enhanced tracer went back from here: its over-relaxed step's
    /// spheres did not overlap.
    pub fallback: bool,
}

/// The colour a ray left: its hit, or the background it drew.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarchColour {
    /// Where it lies (the hit's t).
    pub t: f32,
    /// Its RGBA as stored (weighted for flattening).
    pub rgba: [f32; 4],
    /// The object hit (Deep IDs' `id`); 0 for the background.
    pub id: u32,
}

/// One beauty sample's march.
#[derive(Debug, Clone, PartialEq)]
pub struct RayMarch {
    /// Which of the pixel's beauty samples.
    pub ray: u32,
    /// Its evaluations in march order.
    pub steps: Vec<MarchStep>,
    /// Its colour sample, if it hit or drew the background.
    pub colour: Option<MarchColour>,
}

/// A pixel's marches as a deep march file holds them.
#[derive(Debug, Clone, PartialEq)]
pub struct PixelMarch {
    /// The pixel, in the image's coordinates.
    pub x: u32,
    /// Its row, from the top.
    pub y: u32,
    /// Each beauty sample's march.
    pub rays: Vec<RayMarch>,
    /// The objects' names by id, from the file's manifest.
    names: Vec<(u32, String)>,
    tracer: String,
}

impl PixelMarch {
    /// The name of the object `id` stands for.
    pub fn object_name(&self, id: u32) -> Option<&str> {
        self.names
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, name)| name.as_str())
    }
}

/// The channels a deep march file has, as indices into its header.
struct MarchChannels {
    z: usize,
    field: usize,
    step: usize,
    ray: usize,
    id: usize,
    rgba: [usize; 4],
}

impl MarchChannels {
    fn of(header: &DeepHeader, name: &str) -> Result<Self, OutputError> {
        let find = |channel: &str| {
            header.channel(channel).ok_or_else(|| OutputError::Path {
                path: name.into(),
                message: format!(
                    "has no {channel} channel: not a deep march file (vkmarch render --deep writes them)"
                ),
            })
        };
        Ok(Self {
            z: find("Z")?,
            field: find("field.Y")?,
            step: find("step.Y")?,
            ray: find("ray.Y")?,
            id: find("id")?,
            rgba: [find("R")?, find("G")?, find("B")?, find("A")?],
        })
    }
}

/// The running overshoot count and the fallbacks of one ray's
/// evaluations `(t, field)`, in march order, as the kernel counts them:
/// the exact tracer overshoots where the field turns from positive to
/// negative; the enhanced tracer where it is negative at a step that was
/// not over-relaxed: its relaxed step that lands inside always falls back,
/// and a step falls back exactly where the next one starts nearer (back at
/// the previous point plus its plain step).
fn overshoots(evaluations: &[(f32, f32)], enhanced: bool, relaxed: bool) -> Vec<(u32, bool)> {
    let mut count = 0;
    let mut plain = !relaxed;
    evaluations
        .iter()
        .enumerate()
        .map(|(i, &(t, field))| {
            if !enhanced {
                if i > 0 && evaluations[i - 1].1 > 0.0 && field < 0.0 {
                    count += 1;
                }
                return (count, false);
            }
            let next = evaluations.get(i + 1).map(|e| e.0);
            let fallback = !plain && i > 0 && next.map_or(field < 0.0, |next| next < t);
            if fallback {
                plain = true;
            } else if i > 0 && field < 0.0 {
                count += 1;
            }
            (count, fallback)
        })
        .collect()
}

fn text_attribute<'h>(header: &'h DeepHeader, name: &str) -> Option<&'h str> {
    match header.attribute(name)? {
        Attribute::Text(text) => Some(text),
        _ => None,
    }
}

fn float_attribute(header: &DeepHeader, name: &str) -> Option<f32> {
    match header.attribute(name)? {
        Attribute::Float(v) => Some(*v),
        Attribute::Int(v) => Some(*v as f32),
        _ => None,
    }
}

/// The objects' ids and names from the manifest, `{"name": "hex id"}`.
fn manifest_names(header: &DeepHeader) -> Vec<(u32, String)> {
    let Some(text) = text_attribute(header, ID_MANIFEST) else {
        return Vec::new();
    };
    let Ok(serde_json::Value::Object(map)) = serde_json::from_str(text) else {
        return Vec::new();
    };
    map.into_iter()
        .filter_map(|(name, id)| Some((u32::from_str_radix(id.as_str()?, 16).ok()?, name)))
        .collect()
}

/// An open deep march file.
struct MarchFile {
    reader: DeepReader<std::io::BufReader<std::fs::File>>,
    channels: MarchChannels,
    name: String,
}

impl MarchFile {
    fn open(path: &Path) -> Result<Self, OutputError> {
        let name = path.display().to_string();
        let fail = |message: String| OutputError::Path {
            path: path.to_owned(),
            message,
        };
        let file = std::fs::File::open(path)
            .map_err(|err| fail(format!("not a readable deep EXR file: {err}")))?;
        let reader = DeepReader::open(std::io::BufReader::new(file))
            .map_err(|err| fail(format!("not a readable deep EXR file: {err}")))?;
        let channels = MarchChannels::of(&reader.header, &name)?;
        Ok(Self {
            reader,
            channels,
            name,
        })
    }

    fn fail(&self, message: String) -> OutputError {
        OutputError::Path {
            path: self.name.clone().into(),
            message,
        }
    }

    /// Row `y` of the image (not of the data window), checked against it.
    fn row(&mut self, y: u32) -> Result<DeepLine, OutputError> {
        let header = &self.reader.header;
        let top = header.origin.1;
        let inside = i64::from(y) - i64::from(top);
        if inside < 0 || inside >= i64::from(header.height) {
            return Err(self.fail(format!(
                "row {y} is outside its pixels (rows {top} to {})",
                i64::from(top) + i64::from(header.height) - 1
            )));
        }
        self.reader
            .read_line(inside as u32)
            .map_err(|err| self.fail(format!("row {y} cannot be read: {err}")))
    }

    /// The marches of pixel `x` of `line`, its samples from `first` on.
    fn pixel(&self, line: &DeepLine, first: usize, count: usize) -> Vec<RayMarch> {
        let header = &self.reader.header;
        let c = &self.channels;
        let floats = |index: usize| {
            let all = line.floats(header, index).unwrap_or_default();
            all.get(first..first + count)
                .map(<[f32]>::to_vec)
                .unwrap_or_default()
        };
        let (z, field, step, ray) = (floats(c.z), floats(c.field), floats(c.step), floats(c.ray));
        let rgba = c.rgba.map(floats);
        let ids: Vec<u32> = line.channels[c.id]
            .chunks_exact(4)
            .skip(first)
            .take(count)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        let enhanced = text_attribute(header, "vkmarch/tracer") == Some("enhanced");
        let relaxed = float_attribute(header, "vkmarch/overRelaxation").is_some_and(|w| w > 1.0);
        // A ray that evaluated nothing and drew nothing left no sample.
        let spp =
            float_attribute(header, "vkmarch/samplesPerPixel").map_or(1, |n| n.max(1.0) as u32);
        let mut rays: Vec<RayMarch> = (0..spp)
            .map(|ray| RayMarch {
                ray,
                steps: Vec::new(),
                colour: None,
            })
            .collect();
        for s in 0..z.len().min(ray.len()) {
            let index = ray[s].max(0.0) as u32;
            let at = match rays.iter().position(|r| r.ray == index) {
                Some(at) => at,
                None => {
                    rays.push(RayMarch {
                        ray: index,
                        steps: Vec::new(),
                        colour: None,
                    });
                    rays.len() - 1
                }
            };
            if step[s] == COLOUR_STEP {
                rays[at].colour = Some(MarchColour {
                    t: z[s],
                    rgba: [0, 1, 2, 3].map(|i| rgba[i].get(s).copied().unwrap_or(0.0)),
                    id: ids.get(s).copied().unwrap_or(0),
                });
            } else {
                rays[at].steps.push(MarchStep {
                    step: step[s].max(0.0) as u32,
                    t: z[s],
                    field: field[s],
                    overshoots: 0,
                    fallback: false,
                });
            }
        }
        rays.sort_by_key(|r| r.ray);
        for r in &mut rays {
            r.steps.sort_by_key(|s| s.step);
            let evaluations: Vec<(f32, f32)> = r.steps.iter().map(|s| (s.t, s.field)).collect();
            for (s, (count, fallback)) in
                r.steps
                    .iter_mut()
                    .zip(overshoots(&evaluations, enhanced, relaxed))
            {
                s.overshoots = count;
                s.fallback = fallback;
            }
        }
        rays
    }

    /// Every pixel of image row `y`: its column and its marches.
    fn row_marches(&mut self, y: u32) -> Result<Vec<(u32, Vec<RayMarch>)>, OutputError> {
        let line = self.row(y)?;
        let left = self.reader.header.origin.0;
        let mut first = 0;
        let mut pixels = Vec::with_capacity(line.counts.len());
        for (i, &count) in line.counts.iter().enumerate() {
            let x = (i64::from(left) + i as i64).max(0) as u32;
            pixels.push((x, self.pixel(&line, first, count as usize)));
            first += count as usize;
        }
        Ok(pixels)
    }
}

/// The march of pixel (`x`, `y`) of the deep march file at `path`, in the
/// image's coordinates.
pub fn pixel_march(path: &Path, x: u32, y: u32) -> Result<PixelMarch, OutputError> {
    let mut file = MarchFile::open(path)?;
    let header = &file.reader.header;
    let left = header.origin.0;
    let inside = i64::from(x) - i64::from(left);
    if inside < 0 || inside >= i64::from(header.width) {
        return Err(file.fail(format!(
            "column {x} is outside its pixels (columns {left} to {})",
            i64::from(left) + i64::from(header.width) - 1
        )));
    }
    let names = manifest_names(header);
    let tracer = text_attribute(header, "vkmarch/tracer")
        .unwrap_or("unknown")
        .to_owned();
    let line = file.row(y)?;
    let first: usize = line.counts[..inside as usize]
        .iter()
        .map(|&c| c as usize)
        .sum();
    let count = line.counts[inside as usize] as usize;
    let rays = file.pixel(&line, first, count);
    Ok(PixelMarch {
        x,
        y,
        rays,
        names,
        tracer,
    })
}

/// `v` in at most 7 significant digits, as a table column reads it.
fn number(v: f32) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor() as i32;
    if (-4..6).contains(&magnitude) {
        let decimals = (6 - magnitude).max(0) as usize;
        let text = format!("{v:.decimals$}");
        let text = text.trim_end_matches('0').trim_end_matches('.');
        text.to_owned()
    } else {
        format!("{v:.5e}")
    }
}

impl PixelMarch {
    /// The table `inspect --pixel` prints: a line per ray, then a row per
    /// step (step, t, field, the running overshoot count, a note).
    pub fn table(&self, file: &str) -> String {
        let mut out = String::new();
        writeln!(
            out,
            "{file} pixel ({}, {}): {} beauty sample(s), {} tracer",
            self.x,
            self.y,
            self.rays.len(),
            self.tracer
        )
        .unwrap();
        for ray in &self.rays {
            let ending = match ray.colour {
                Some(c) if c.id != 0 => {
                    let name = self
                        .object_name(c.id)
                        .unwrap_or("an object not in the manifest");
                    format!("hit {name} (id {:08x}) at t = {}", c.id, number(c.t))
                }
                Some(c) => format!("no hit; the background's colour at t = {}", number(c.t)),
                None => "no hit".to_owned(),
            };
            writeln!(
                out,
                "ray {}: {} step(s), {ending}",
                ray.ray,
                ray.steps.len()
            )
            .unwrap();
            writeln!(
                out,
                "{:>6} {:>14} {:>14} {:>10}  note",
                "step", "t", "field", "overshoot"
            )
            .unwrap();
            let hit_step = ray
                .colour
                .filter(|c| c.id != 0)
                .and(ray.steps.last().map(|s| s.step));
            let mut before = 0;
            for s in &ray.steps {
                let note = if s.fallback {
                    "fallback: the relaxed step's spheres do not overlap"
                } else if s.overshoots > before {
                    "overshoot: stepped inside a surface"
                } else if Some(s.step) == hit_step {
                    "hit"
                } else {
                    ""
                };
                before = s.overshoots;
                let row = format!(
                    "{:>6} {:>14} {:>14} {:>10}  {note}",
                    s.step,
                    number(s.t),
                    number(s.field),
                    s.overshoots
                );
                writeln!(out, "{}", row.trim_end()).unwrap();
            }
        }
        out
    }
}

/// Pixels of a profile's plot, and its margins for text: two above it,
/// two below.
const PLOT_WIDTH: u32 = 960;
const PLOT_HEIGHT: u32 = 420;
const MARGIN: u32 = 56;

/// A line from (x0, y0) to (x1, y1), in canvas pixels.
fn draw_line(canvas: &mut Canvas, (x0, y0): (f32, f32), (x1, y1): (f32, f32), colour: [u8; 3]) {
    let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as u32;
    for i in 0..=steps {
        let f = i as f32 / steps as f32;
        let (x, y) = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
        if x >= 0.0 && y >= 0.0 {
            canvas.put(x.round() as u32, y.round() as u32, colour);
        }
    }
}

fn draw_dot(canvas: &mut Canvas, (x, y): (f32, f32), radius: i32, colour: [u8; 3]) {
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let (px, py) = (x.round() as i32 + dx, y.round() as i32 + dy);
            if px >= 0 && py >= 0 {
                canvas.put(px as u32, py as u32, colour);
            }
        }
    }
}

const AXIS: [u8; 3] = [110, 110, 110];
const OVERSHOOT: [u8; 3] = [240, 40, 40];
const FALLBACK: [u8; 3] = [250, 160, 30];
const HIT: [u8; 3] = [60, 230, 90];
const INSIDE: [u8; 3] = [230, 60, 230];

/// The march profile of one pixel: each ray's field value against t, its
/// evaluations as dots joined in march order, overshoots red, fallbacks
/// orange, hits green, the zero line grey; as a PNG.
pub fn pixel_profile_png(march: &PixelMarch, file: &str) -> Result<Vec<u8>, OutputError> {
    let (width, height) = (PLOT_WIDTH + 2 * MARGIN, PLOT_HEIGHT + 4 * MARGIN);
    let mut canvas = Canvas::new(width, height);
    let scale = font_scale(width).min(2);
    let steps = march.rays.iter().flat_map(|r| r.steps.iter());
    let finite = |v: &f32| v.is_finite();
    let ts: Vec<f32> = steps.clone().map(|s| s.t).filter(finite).collect();
    let fields: Vec<f32> = steps.map(|s| s.field).filter(finite).collect();
    let (t0, t1) = span(&ts, 0.0);
    let (f0, f1) = span(&fields, 0.0);
    let (f0, f1) = (f0.min(0.0), f1.max(0.0));
    let pad = |lo: f32, hi: f32| {
        let d = (hi - lo).max(1e-6) * 0.04;
        (lo - d, hi + d)
    };
    let ((t0, t1), (f0, f1)) = (pad(t0, t1), pad(f0, f1));
    let at = |t: f32, f: f32| {
        (
            MARGIN as f32 + (t - t0) / (t1 - t0) * PLOT_WIDTH as f32,
            (2 * MARGIN) as f32 + (f1 - f) / (f1 - f0) * PLOT_HEIGHT as f32,
        )
    };
    let (left, right) = (MARGIN as f32, (MARGIN + PLOT_WIDTH) as f32);
    let (top, bottom) = ((2 * MARGIN) as f32, (2 * MARGIN + PLOT_HEIGHT) as f32);
    draw_line(&mut canvas, (left, top), (left, bottom), AXIS);
    draw_line(&mut canvas, (left, bottom), (right, bottom), AXIS);
    let zero = at(t0, 0.0).1;
    for x in (MARGIN..MARGIN + PLOT_WIDTH).step_by(6) {
        draw_line(&mut canvas, (x as f32, zero), (x as f32 + 3.0, zero), AXIS);
    }
    let rays = march.rays.len().max(1);
    for (k, ray) in march.rays.iter().enumerate() {
        let colour = if rays == 1 {
            [210, 210, 210]
        } else {
            turbo_rgb8(0.15 + 0.8 * k as f32 / (rays - 1).max(1) as f32)
        };
        let points: Vec<(f32, f32)> = ray
            .steps
            .iter()
            .filter(|s| s.t.is_finite() && s.field.is_finite())
            .map(|s| at(s.t, s.field))
            .collect();
        for pair in points.windows(2) {
            draw_line(&mut canvas, pair[0], pair[1], colour);
        }
        let mut before = 0;
        for (s, point) in ray.steps.iter().zip(&points) {
            let dot = if s.fallback {
                FALLBACK
            } else if s.overshoots > before {
                OVERSHOOT
            } else {
                colour
            };
            before = s.overshoots;
            draw_dot(&mut canvas, *point, 3, dot);
        }
        let hit = ray.colour.is_some_and(|c| c.id != 0);
        if let (true, Some(&(x, y))) = (hit, points.last()) {
            for r in [5.0f32, 6.0] {
                for i in 0..64 {
                    let a = i as f32 / 64.0 * std::f32::consts::TAU;
                    draw_dot(&mut canvas, (x + r * a.cos(), y + r * a.sin()), 0, HIT);
                }
            }
        }
    }
    let line = 12 * scale;
    let text_width = width - 2 * MARGIN;
    canvas.line(
        MARGIN,
        MARGIN / 2,
        text_width,
        &format!(
            "{file} pixel ({}, {}): the field against t",
            march.x, march.y
        ),
        scale,
    );
    canvas.line(
        MARGIN,
        MARGIN / 2 + line,
        text_width,
        &format!("field {}", number(f1)),
        scale,
    );
    canvas.line(
        MARGIN,
        bottom as u32 + 6,
        text_width,
        &format!("t {} .. {}", number(t0), number(t1)),
        scale,
    );
    canvas.line(
        MARGIN,
        bottom as u32 + 6 + line,
        text_width,
        &format!(
            "field {} at the bottom; dashed: 0 (the surface)",
            number(f0)
        ),
        scale,
    );
    canvas.key(
        MARGIN,
        bottom as u32 + 6 + 2 * line,
        text_width,
        &[
            ([210, 210, 210], "evaluation"),
            (OVERSHOOT, "overshoot"),
            (FALLBACK, "fallback"),
            (HIT, "hit"),
        ],
        scale,
    );
    encode_rgb8(width, height, &canvas.rgb)
}

/// The least and greatest of `values`, or `(fallback, fallback + 1)`.
fn span(values: &[f32], fallback: f32) -> (f32, f32) {
    let lo = values.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if lo.is_finite() && hi.is_finite() {
        (lo, hi.max(lo + 1e-6))
    } else {
        (fallback, fallback + 1.0)
    }
}

/// The `q` quantile of `values` (sorted in place).
fn quantile(values: &mut [f32], q: f32) -> Option<f32> {
    values.sort_by(f32::total_cmp);
    let last = values.len().checked_sub(1)?;
    Some(values[((last as f32) * q).round() as usize])
}

/// The march profile of image row `y` of the deep march file at `path`:
/// x across, t down from the camera (0 at the top; at the bottom 1.5 times
/// the farthest hit, or without hits the 99th percentile of the row's
/// evaluations), every evaluation a dot coloured by the field's value
/// (Turbo from 0 to its 99th percentile in view; magenta inside a
/// surface), every hit white; as a PNG.
pub fn row_profile_png(path: &Path, y: u32) -> Result<Vec<u8>, OutputError> {
    let mut file = MarchFile::open(path)?;
    let pixels = file.row_marches(y)?;
    let columns = pixels.len().max(1) as u32;
    let zoom = (PLOT_WIDTH / columns).max(1);
    let plot_width = columns * zoom;
    let width = plot_width.max(480) + 2 * MARGIN;
    let height = PLOT_HEIGHT + 4 * MARGIN;
    let mut canvas = Canvas::new(width, height);
    let scale = font_scale(width).min(2);
    let steps = || {
        pixels
            .iter()
            .flat_map(|(_, rays)| rays.iter().flat_map(|r| r.steps.iter()))
    };
    let hits = pixels
        .iter()
        .flat_map(|(_, rays)| rays.iter().filter_map(|r| r.colour.filter(|c| c.id != 0)));
    let far_hit = hits
        .map(|c| c.t)
        .filter(|t| t.is_finite())
        .fold(0.0f32, f32::max);
    let t_max = if far_hit > 0.0 {
        far_hit * 1.5
    } else {
        let mut ts: Vec<f32> = steps().map(|s| s.t).filter(|t| t.is_finite()).collect();
        quantile(&mut ts, 0.99).unwrap_or(1.0)
    }
    .max(1e-6);
    let mut fields: Vec<f32> = steps()
        .filter(|s| s.t <= t_max && s.field.is_finite() && s.field >= 0.0)
        .map(|s| s.field)
        .collect();
    let f_max = quantile(&mut fields, 0.99).unwrap_or(1.0).max(1e-6);
    let top = 2 * MARGIN;
    let row_of = |t: f32| top as f32 + t / t_max * PLOT_HEIGHT as f32;
    for y in top..top + PLOT_HEIGHT {
        for x in MARGIN..MARGIN + plot_width {
            canvas.put(x, y, [0, 0, 0]);
        }
    }
    for (column, (_, rays)) in pixels.iter().enumerate() {
        let x0 = MARGIN + column as u32 * zoom;
        for ray in rays {
            for s in &ray.steps {
                if !(s.t.is_finite() && s.t <= t_max) {
                    continue;
                }
                let colour = if s.field < 0.0 {
                    INSIDE
                } else {
                    turbo_rgb8(s.field / f_max)
                };
                let y = row_of(s.t).round() as u32;
                for x in x0..x0 + zoom {
                    canvas.put(x, y.min(top + PLOT_HEIGHT - 1), colour);
                }
            }
            if let Some(c) = ray.colour.filter(|c| c.id != 0 && c.t <= t_max) {
                let y = (row_of(c.t).round() as u32).min(top + PLOT_HEIGHT - 1);
                for x in x0..x0 + zoom {
                    canvas.put(x, y, [255, 255, 255]);
                }
            }
        }
    }
    let line = 12 * scale;
    let text_width = width - 2 * MARGIN;
    let (first, last) = (
        pixels.first().map_or(0, |p| p.0),
        pixels.last().map_or(0, |p| p.0),
    );
    canvas.line(
        MARGIN,
        MARGIN / 2,
        text_width,
        &format!(
            "{} row {y}: t (down) against x = {first} .. {last}",
            file.name
        ),
        scale,
    );
    canvas.line(
        MARGIN,
        MARGIN / 2 + line,
        text_width,
        "t = 0 at the top",
        scale,
    );
    let bottom = top + PLOT_HEIGHT;
    canvas.line(
        MARGIN,
        bottom + 4,
        text_width,
        &format!("t = {} at the bottom", number(t_max)),
        scale,
    );
    canvas.legend_bar(
        MARGIN,
        bottom + 4 + line,
        (plot_width.min(text_width), text_width),
        &format!("field 0 .. {}; magenta: inside; white: hit", number(f_max)),
        turbo_rgb8,
        scale,
    );
    encode_rgb8(width, height, &canvas.rgb)
}

/// `inspect`'s description of a deep file: its window, codec, samples and
/// each channel's type and finite range, and its `vkmarch/*` settings.
pub(crate) fn describe_deep<R: std::io::Read + std::io::Seek>(
    input: R,
    name: &str,
) -> Result<String, OutputError> {
    let fail = |message: String| OutputError::Path {
        path: name.into(),
        message,
    };
    let mut reader = DeepReader::open(input)
        .map_err(|err| fail(format!("not a readable deep EXR file: {err}")))?;
    let header = reader.header.clone();
    let channels = header.channels.len();
    let mut ranges: Vec<Option<(f32, f32)>> = vec![None; channels];
    let mut uint_ranges: Vec<Option<(u32, u32)>> = vec![None; channels];
    let mut non_finite = vec![0u64; channels];
    let (mut samples, mut most) = (0u64, 0u32);
    for y in 0..header.height {
        let line = reader
            .read_line(y)
            .map_err(|err| fail(format!("scanline {y} cannot be read: {err}")))?;
        samples += line.samples() as u64;
        most = most.max(line.counts.iter().copied().max().unwrap_or(0));
        for (c, range) in ranges.iter_mut().enumerate() {
            if header.channels[c].sample_type == SampleType::Uint {
                for word in line.channels[c].chunks_exact(4) {
                    let v = u32::from_le_bytes(word.try_into().expect("4 bytes"));
                    uint_ranges[c] =
                        Some(uint_ranges[c].map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))));
                }
                continue;
            }
            for v in line.floats(&header, c).unwrap_or_default() {
                if v.is_finite() {
                    *range = Some(range.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))));
                } else {
                    non_finite[c] += 1;
                }
            }
        }
    }
    if reader.max_samples_per_pixel >= 0 && reader.max_samples_per_pixel as u32 != most {
        return Err(fail(format!(
            "states maxSamplesPerPixel {}, but its pixels hold up to {most} samples",
            reader.max_samples_per_pixel
        )));
    }
    let mut out = String::new();
    let pixels = u64::from(header.width) * u64::from(header.height);
    writeln!(
        out,
        "{name}: deep scanline, display window {}x{}, data window {}x{} at ({}, {}), {}, {} sample(s) ({:.2} per pixel, at most {most}), {}",
        header.display.0,
        header.display.1,
        header.width,
        header.height,
        header.origin.0,
        header.origin.1,
        header.compression.name(),
        samples,
        samples as f64 / pixels.max(1) as f64,
        match header.state {
            super::deep_exr::DeepImageState::Sorted => "sorted by Z",
            super::deep_exr::DeepImageState::Messy => "in no stated order",
        }
    )
    .unwrap();
    for (c, channel) in header.channels.iter().enumerate() {
        let range = match (ranges[c], uint_ranges[c]) {
            (Some((lo, hi)), _) => format!("{lo} .. {hi}"),
            (_, Some((lo, hi))) => format!("{lo} .. {hi}"),
            _ => "no finite value".to_owned(),
        };
        let extra = match non_finite[c] {
            0 => String::new(),
            n => format!(", {n} not finite"),
        };
        writeln!(
            out,
            "  {:<18} {:<5} {range}{extra}",
            channel.name,
            channel.sample_type.name()
        )
        .unwrap();
    }
    let mut settings: Vec<(String, String)> = header
        .attributes
        .iter()
        .filter_map(|(key, value)| {
            let name = key.strip_prefix("vkmarch/")?.to_owned();
            let value = match value {
                Attribute::Text(text) => text.clone(),
                Attribute::Int(v) => v.to_string(),
                Attribute::Float(v) => v.to_string(),
                _ => return None,
            };
            Some((name, value))
        })
        .collect();
    if !settings.is_empty() {
        settings.sort();
        let software = text_attribute(&header, "software").unwrap_or_default();
        writeln!(out, "rendered by {software} with:").unwrap();
        for (key, value) in &settings {
            writeln!(out, "  {key} = {value}").unwrap();
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overshoots_count_as_the_kernel_does() {
        // Exact: positive to negative counts; negative to negative does not.
        let exact = [
            (0.0, 2.0),
            (2.0, -0.5),
            (1.5, -0.2),
            (1.3, 0.3),
            (1.6, -0.1),
        ];
        let counts: Vec<u32> = overshoots(&exact, false, false)
            .iter()
            .map(|c| c.0)
            .collect();
        assert_eq!(counts, [0, 1, 1, 1, 2]);
        // Enhanced, relaxed: a relaxed step that lands inside falls back
        // (the next evaluation starts nearer), plain steps then count.
        let enhanced = [(0.0, 1.0), (1.4, -0.3), (1.0, 0.2), (1.2, -0.1)];
        let got = overshoots(&enhanced, true, true);
        assert_eq!(got, [(0, false), (0, true), (0, false), (1, false)]);
        // A fallback on a positive value, seen only by the next start.
        let gap = [(0.0, 1.0), (1.4, 0.1), (1.0, 0.5), (1.5, -0.2)];
        assert_eq!(
            overshoots(&gap, true, true),
            [(0, false), (0, true), (0, false), (1, false)]
        );
        // Without relaxation the enhanced tracer never falls back.
        assert_eq!(
            overshoots(&[(0.0, 1.0), (1.0, -0.5)], true, false),
            [(0, false), (1, false)]
        );
        // A relaxed last step inside is a fallback, not an overshoot.
        assert_eq!(
            overshoots(&[(0.0, 1.0), (1.4, -0.5)], true, true),
            [(0, false), (0, true)]
        );
    }

    #[test]
    fn numbers_keep_seven_digits() {
        assert_eq!(number(0.0), "0");
        assert_eq!(number(4.133_456), "4.133456");
        assert_eq!(number(1000.5), "1000.5");
        assert_eq!(number(-0.000_123_4), "-0.0001234");
        assert_eq!(number(1.5e-7), "1.50000e-7");
        assert_eq!(number(3.0), "3");
    }
}
