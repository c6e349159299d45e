//! The picture of every AOV that `--png-aov` and the contact sheet draw:
//! one table of views (the source of `--help`, the parser's error and the
//! README's list), and one mapping per view from data to colours, with the
//! legend that states it.

use std::fmt;
use std::str::FromStr;

use super::colormap;
use super::png_file::quantize;
use crate::film::{Aov, Frame};

/// One `--png-aov` view: its AOV and, in a few words, its picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewSpec {
    /// The AOV drawn.
    pub aov: Aov,
    /// How it is drawn, for `--help` and the README.
    pub picture: &'static str,
}

/// Every AOV `--png-aov` draws, in `Aov::ALL` order: all but the beauty,
/// which is `--png`.
pub const PNG_VIEWS: [ViewSpec; 19] = [
    view(
        Aov::Steps,
        "Turbo heatmap over --heatmap-range, out of steps magenta",
    ),
    view(
        Aov::Depth,
        "grey by inverse depth, white near, misses dark blue",
    ),
    view(Aov::T, "Turbo heatmap over the hits' range"),
    view(Aov::Normal, "n * 0.5 + 0.5 as RGB"),
    view(Aov::Position, "X Y Z as R G B over the hits' range"),
    view(Aov::Object, "a distinct colour per object id, misses black"),
    view(Aov::Residual, "Turbo heatmap over the hits' range"),
    view(
        Aov::Termination,
        "miss dark blue, hit grey, out of steps red",
    ),
    view(Aov::Shadow, "grey, black 0 .. white 1"),
    view(Aov::Ao, "grey, black 0 .. white 1"),
    view(Aov::ShadowSteps, "Turbo heatmap over the frame's range"),
    view(
        Aov::StepsMean,
        "Turbo heatmap over --heatmap-range, out of steps magenta",
    ),
    view(
        Aov::StepsMax,
        "Turbo heatmap over --heatmap-range, out of steps magenta",
    ),
    view(Aov::Grad, "Turbo heatmap over the hits' range"),
    view(Aov::Overshoot, "Turbo heatmap over the frame's range"),
    view(Aov::Eps, "Turbo heatmap over the hits' range"),
    view(Aov::Cost, "Turbo heatmap over the frame's range"),
    view(Aov::Evals, "Turbo heatmap over the frame's range"),
    view(
        Aov::Cryptomatte,
        "rank 0's object in its object-view colour",
    ),
];

const fn view(aov: Aov, picture: &'static str) -> ViewSpec {
    ViewSpec { aov, picture }
}

/// The names of every view, comma-separated.
pub fn view_names() -> String {
    PNG_VIEWS.map(|v| v.aov.name()).join(", ")
}

/// `--png-aov`'s help text, from `PNG_VIEWS`.
pub fn png_aov_help() -> String {
    format!(
        "PNG views of AOVs, each as <base>.<aov>.png at the render's size (the beauty is --png): {}",
        view_names()
    )
}

/// Whether `--png-aov` draws `aov`.
pub fn has_view(aov: Aov) -> bool {
    PNG_VIEWS.iter().any(|v| v.aov == aov)
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown view {name:?}; the views are: {} (the beauty is --png){}",
    view_names(),
    crate::film::suggestion(name, PNG_VIEWS.map(|v| v.aov.name()))
)]
/// A `--png-aov` name that is no view; its message lists the views.
pub struct UnknownView {
    /// The name as given.
    pub name: String,
}

/// A view by its name.
pub fn parse_view(name: &str) -> Result<Aov, UnknownView> {
    PNG_VIEWS
        .iter()
        .map(|v| v.aov)
        .find(|aov| aov.name() == name)
        .ok_or_else(|| UnknownView {
            name: name.to_owned(),
        })
}

/// The step counts the `--heatmap-range` rule colours (one rule for all three).
pub const STEP_VIEWS: [Aov; 3] = [Aov::Steps, Aov::StepsMean, Aov::StepsMax];

/// The range of the step-count heatmaps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum HeatmapRange {
    /// The frame's own: its 1st to 99th percentile, over every pixel.
    #[default]
    Auto,
    /// From A to B steps, the same for every frame.
    Fixed(f32, f32),
}

impl fmt::Display for HeatmapRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Auto => f.write_str("auto"),
            Self::Fixed(a, b) => write!(f, "{a}..{b}"),
        }
    }
}

/// A `--heatmap-range` that is neither `auto` nor `A..B`; the text as given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not auto or A..B with numbers A < B (e.g. 0..256)")]
pub struct BadHeatmapRange(pub String);

impl FromStr for HeatmapRange {
    type Err = BadHeatmapRange;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = || BadHeatmapRange(text.to_owned());
        let text = text.trim();
        if text == "auto" {
            return Ok(Self::Auto);
        }
        let (a, b) = text.split_once("..").ok_or_else(bad)?;
        let number = |s: &str| s.trim().parse::<f32>().ok().filter(|v| v.is_finite());
        match (number(a), number(b)) {
            (Some(a), Some(b)) if a < b => Ok(Self::Fixed(a, b)),
            _ => Err(bad()),
        }
    }
}

/// The step counts that the first and last colour of a step-count view
/// (`STEP_VIEWS`) stand for: `range`'s, or with `Auto` the 1st and 99th
/// percentile of the counts of the rays that ended by a hit or a miss
/// (misses too: their steps are spent as well), widened to whole steps, at
/// least one apart. Rays out of steps (termination 2, where `termination`
/// is given) are left out: they all sit at the budget, and a floor's
/// grazing rays would otherwise stretch the range over the whole budget.
pub fn step_limits(values: &[f32], termination: Option<&[f32]>, range: HeatmapRange) -> (f32, f32) {
    match range {
        HeatmapRange::Fixed(a, b) => (a, b),
        HeatmapRange::Auto => {
            let ended = match termination {
                Some(codes) => masked(values, &codes.iter().map(|c| *c != 2.0).collect::<Vec<_>>()),
                None => values.to_vec(),
            };
            whole_range(robust_range(ended).unwrap_or((0.0, 1.0)))
        }
    }
}

/// What the views need besides the frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSettings {
    /// The range of the step-count heatmaps.
    pub heatmap_range: HeatmapRange,
    /// Depth at or beyond which a pixel is a miss (`render.miss_depth`).
    pub miss_depth: f32,
    /// The scene's object names by id, for the object and Cryptomatte
    /// views' keys; empty, the keys give ids.
    pub objects: Vec<String>,
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self {
            heatmap_range: HeatmapRange::Auto,
            miss_depth: 1e10,
            objects: Vec::new(),
        }
    }
}

/// How a legend shows its mapping: a bar from the colour at 0 to that at 1,
/// a key of colours and words, or both.
#[derive(Debug, Clone)]
pub enum Scale {
    /// A colour ramp: value 0..1 to sRGB bytes.
    Bar(fn(f32) -> [u8; 3]),
    /// A ramp, then colours outside it, each with what it means.
    BarAndKey(fn(f32) -> [u8; 3], Vec<([u8; 3], String)>),
    /// Discrete colours, each with what it means.
    Key(Vec<([u8; 3], String)>),
}

impl Scale {
    /// Its key's entries (none for a bar alone).
    pub fn key(&self) -> &[([u8; 3], String)] {
        match self {
            Self::Bar(_) => &[],
            Self::BarAndKey(_, key) | Self::Key(key) => key,
        }
    }

    /// Its ramp, if it has one.
    pub fn bar(&self) -> Option<fn(f32) -> [u8; 3]> {
        match self {
            Self::Bar(bar) | Self::BarAndKey(bar, _) => Some(*bar),
            Self::Key(_) => None,
        }
    }
}

/// A view's pixels and its legend.
pub struct Picture {
    /// sRGB bytes per pixel, row 0 at the top.
    pub pixels: Vec<[u8; 3]>,
    /// The mapping in words, with the numbers of this frame.
    pub legend: String,
    /// The range alone, for a contact sheet's tile (empty without one).
    pub range: String,
    /// The legend's bar or key; `None` where the view has neither.
    pub scale: Option<Scale>,
}

/// Miss (past the maximum distance): dark blue; hit: light grey; out of
/// steps: red, the pixels that need attention.
pub const TERMINATION_COLOURS: [[u8; 3]; 3] = [[20, 30, 80], [200, 200, 200], [230, 30, 30]];

/// The termination view's key: each colour and what it means.
const TERMINATION_KEY: [([u8; 3], &str); 3] = [
    (TERMINATION_COLOURS[0], "miss"),
    (TERMINATION_COLOURS[1], "hit"),
    (TERMINATION_COLOURS[2], "out of steps"),
];

/// The step views' colour for rays out of steps: magenta, which the Turbo
/// map never reaches, so they stand apart from the counts of every ray
/// that ended.
pub const OUT_OF_STEPS: [u8; 3] = [255, 0, 255];

fn key_of(entries: &[([u8; 3], &str)]) -> Vec<([u8; 3], String)> {
    entries.iter().map(|(c, w)| (*c, (*w).to_owned())).collect()
}

/// The words of a range `lo .. hi` of `values`, or `= v` for a constant one
/// (all of `values` one number), so that a flat AOV does not read as a
/// range invented to draw it.
fn range_words(lo: f32, hi: f32, constant: Option<f32>) -> String {
    match constant {
        Some(v) => format!("= {}", num(v)),
        None => format!("{} .. {}", num(lo), num(hi)),
    }
}

/// The one finite value of `values`, if they hold exactly one.
fn constant(values: &[f32]) -> Option<f32> {
    let mut finite = values.iter().filter(|v| v.is_finite());
    let first = *finite.next()?;
    finite.all(|v| *v == first).then_some(first)
}

/// Depth's miss colour: the termination view's.
pub(crate) const DEPTH_MISS: [u8; 3] = TERMINATION_COLOURS[0];
/// Depth's grey at the far limit (white at the near one), kept off black.
const DEPTH_FAR_GREY: f32 = 40.0 / 255.0;

/// The 1st and 99th percentile of `values` (nearest rank); `None` when
/// there are none.
fn robust_range(mut values: Vec<f32>) -> Option<(f32, f32)> {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return None;
    }
    values.sort_unstable_by(f32::total_cmp);
    let last = values.len() - 1;
    let at = |q: f64| values[((q * last as f64).round() as usize).min(last)];
    Some((at(0.01), at(0.99)))
}

/// Which pixels a surface view colours: those whose ray did not miss
/// (from `termination` where the frame has it; otherwise all).
fn drawn_mask(frame: &Frame) -> Vec<bool> {
    match frame.channel("termination.Y") {
        Some(codes) => codes.iter().map(|c| *c != 0.0).collect(),
        None => vec![true; frame.pixel_count()],
    }
}

/// Hit pixels only, from `termination` where the frame has it.
fn hit_mask(frame: &Frame) -> Vec<bool> {
    match frame.channel("termination.Y") {
        Some(codes) => codes.iter().map(|c| *c == 1.0).collect(),
        None => vec![true; frame.pixel_count()],
    }
}

fn turbo_bar(t: f32) -> [u8; 3] {
    colormap::turbo_rgb8(t)
}

fn grey_bar(t: f32) -> [u8; 3] {
    [quantize(t); 3]
}

fn depth_bar(t: f32) -> [u8; 3] {
    [quantize(1.0 - t * (1.0 - DEPTH_FAR_GREY)); 3]
}

/// A Turbo heatmap of `values` from `lo` to `hi`, black where `draw` is
/// false or the value is not finite.
fn heatmap(values: &[f32], draw: &[bool], lo: f32, hi: f32) -> Vec<[u8; 3]> {
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    values
        .iter()
        .zip(draw)
        .map(|(v, draw)| {
            if *draw && v.is_finite() {
                colormap::turbo_rgb8((v - lo) / span)
            } else {
                [0, 0, 0]
            }
        })
        .collect()
}

/// `v` for a legend: whole numbers as such, others to 4 significant digits.
pub(crate) fn num(v: f32) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    if v == v.round() && v.abs() < 1e7 {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor() as i32;
    if (-3..5).contains(&magnitude) {
        let text = format!("{:.*}", (3 - magnitude).max(0) as usize, v);
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        format!("{v:.3e}")
    }
}

/// A count's range: whole numbers around `range`, at least one wide.
fn whole_range((lo, hi): (f32, f32)) -> (f32, f32) {
    let (lo, hi) = (lo.floor(), hi.ceil());
    (lo, if hi > lo { hi } else { lo + 1.0 })
}

/// `(lo, hi)` at least a little wide, so a flat frame still maps.
fn some_width((lo, hi): (f32, f32)) -> (f32, f32) {
    if hi > lo {
        (lo, hi)
    } else {
        (lo, lo + lo.abs().max(1.0) * 1e-3)
    }
}

/// The colour of object id `id`: its hue by Fibonacci hashing (the id
/// times the golden ratio, mod 1), so neighbouring ids get far-apart hues,
/// and one of three brightnesses; a function of the id alone, so the same
/// in every frame. Misses (-1) are black.
fn object_colour(id: f32) -> [u8; 3] {
    if !id.is_finite() || id < 0.0 {
        return [0, 0, 0];
    }
    let id = id as u32;
    let hue = f64::from(id.wrapping_mul(0x9e37_79b9)) / 4_294_967_296.0;
    let value = [1.0, 0.78, 0.58][(id % 3) as usize];
    hsv(hue, 0.75, value)
}

/// The key of the object and Cryptomatte views: each object's colour and
/// name (its id where the names are unknown), for the ids in `ids`.
fn object_key(ids: impl IntoIterator<Item = f32>, objects: &[String]) -> Vec<([u8; 3], String)> {
    let mut seen: Vec<u32> = ids
        .into_iter()
        .filter(|id| id.is_finite() && *id >= 0.0)
        .map(|id| id as u32)
        .collect();
    seen.sort_unstable();
    seen.dedup();
    seen.into_iter()
        .map(|id| {
            let name = objects
                .get(id as usize)
                .map_or_else(|| format!("id {id}"), |name| format!("{id} {name}"));
            (object_colour(id as f32), name)
        })
        .collect()
}

/// HSV (each in [0, 1]) to 8-bit RGB.
fn hsv(hue: f64, saturation: f64, value: f64) -> [u8; 3] {
    let h = hue.fract() * 6.0;
    let f = h.fract();
    let (p, q, t) = (
        value * (1.0 - saturation),
        value * (1.0 - saturation * f),
        value * (1.0 - saturation * (1.0 - f)),
    );
    let rgb = match h as u32 {
        0 => [value, t, p],
        1 => [q, value, p],
        2 => [p, value, t],
        3 => [p, q, value],
        4 => [t, p, value],
        _ => [value, p, q],
    };
    rgb.map(|c| (c * 255.0).round() as u8)
}

/// The picture of `aov` in `frame`; `None` when the frame lacks it or
/// it has no view (the beauty).
pub fn picture(frame: &Frame, aov: Aov, settings: &ViewSettings) -> Option<Picture> {
    let layer = frame.layer(aov)?;
    let channels = &layer.channels;
    let name = aov.name();
    let n = frame.pixel_count();
    let every = vec![true; n];
    let picture = match aov {
        Aov::Beauty => return None,
        Aov::Normal => Picture {
            pixels: (0..n)
                .map(|i| [0, 1, 2].map(|c| quantize(channels[c][i] * 0.5 + 0.5)))
                .collect(),
            legend: "normal: R G B = N.X N.Y N.Z * 0.5 + 0.5 (misses grey)".into(),
            range: String::new(),
            scale: None,
        },
        Aov::Termination => Picture {
            pixels: channels[0]
                .iter()
                .map(|c| TERMINATION_COLOURS[(*c as usize).min(2)])
                .collect(),
            legend: "termination".into(),
            range: String::new(),
            scale: Some(Scale::Key(key_of(&TERMINATION_KEY))),
        },
        Aov::Steps | Aov::StepsMean | Aov::StepsMax => {
            steps_picture(frame, &channels[0], name, settings)
        }
        Aov::Cost | Aov::Evals | Aov::ShadowSteps | Aov::Overshoot => {
            let (lo, hi) = whole_range(robust_range(channels[0].clone()).unwrap_or((0.0, 1.0)));
            let words = range_words(lo, hi, constant(&channels[0]));
            Picture {
                pixels: heatmap(&channels[0], &every, lo, hi),
                legend: format!("{name} {words} (1st-99th pct)"),
                range: words,
                scale: Some(Scale::Bar(turbo_bar)),
            }
        }
        Aov::T | Aov::Residual | Aov::Grad | Aov::Eps => {
            let (draw, hits) = (drawn_mask(frame), hit_mask(frame));
            let of_hits = masked(&channels[0], &hits);
            let words = constant(&of_hits);
            let (lo, hi) = some_width(robust_range(of_hits).unwrap_or((0.0, 1.0)));
            let words = range_words(lo, hi, words);
            Picture {
                pixels: heatmap(&channels[0], &draw, lo, hi),
                legend: format!("{name} {words} (1st-99th pct of hits; misses black)"),
                range: words,
                scale: Some(Scale::Bar(turbo_bar)),
            }
        }
        Aov::Shadow | Aov::Ao => Picture {
            pixels: channels[0].iter().map(|v| [quantize(*v); 3]).collect(),
            legend: format!("{name} 0 .. 1 (misses 0)"),
            range: "0 .. 1".into(),
            scale: Some(Scale::Bar(grey_bar)),
        },
        Aov::Depth => depth_picture(&channels[0], settings.miss_depth),
        Aov::Position => position_picture(frame, channels),
        Aov::Object => Picture {
            pixels: channels[0].iter().map(|id| object_colour(*id)).collect(),
            legend: "object: a colour per id (a hash of it, the same in every frame); misses black"
                .into(),
            range: String::new(),
            scale: Some(Scale::Key(object_key(
                channels[0].iter().copied(),
                &settings.objects,
            ))),
        },
        Aov::Cryptomatte => cryptomatte_picture(channels, settings),
    };
    Some(picture)
}

/// A step count's heat map, rays out of steps in magenta where the frame
/// says which they are.
fn steps_picture(frame: &Frame, steps: &[f32], name: &str, settings: &ViewSettings) -> Picture {
    let n = frame.pixel_count();
    let every = vec![true; n];
    let termination = frame.channel("termination.Y");
    let (lo, hi) = step_limits(steps, termination, settings.heatmap_range);
    let how = match (settings.heatmap_range, termination) {
        (HeatmapRange::Fixed(..), _) => "--heatmap-range",
        (HeatmapRange::Auto, Some(_)) => "auto: 1st-99th pct of rays that hit or missed",
        (HeatmapRange::Auto, None) => "auto: 1st-99th pct",
    };
    let mut pixels = heatmap(steps, &every, lo, hi);
    let out_of_steps = termination.map_or(0, |codes| {
        let mut count = 0;
        for (pixel, code) in pixels.iter_mut().zip(codes) {
            if *code == 2.0 {
                *pixel = OUT_OF_STEPS;
                count += 1;
            }
        }
        count
    });
    let ended = match termination {
        Some(codes) => masked(steps, &codes.iter().map(|c| *c != 2.0).collect::<Vec<_>>()),
        None => steps.to_vec(),
    };
    let words = match settings.heatmap_range {
        HeatmapRange::Auto => range_words(lo, hi, constant(&ended)),
        HeatmapRange::Fixed(..) => range_words(lo, hi, None),
    };
    let (legend, scale) = if termination.is_some() {
        (
            format!("{name} {words} ({how}); out of steps ({out_of_steps} px) magenta"),
            Scale::BarAndKey(turbo_bar, vec![(OUT_OF_STEPS, "out of steps".into())]),
        )
    } else {
        (format!("{name} {words} ({how})"), Scale::Bar(turbo_bar))
    };
    Picture {
        pixels,
        legend,
        range: words,
        scale: Some(scale),
    }
}

/// Hit positions, each axis over its robust range of the hits.
fn position_picture(frame: &Frame, channels: &[Vec<f32>]) -> Picture {
    let n = frame.pixel_count();
    let hits = hit_mask(frame);
    let ranges: Vec<(f32, f32)> = (0..3)
        .map(|c| some_width(robust_range(masked(&channels[c], &hits)).unwrap_or((0.0, 1.0))))
        .collect();
    let draw = drawn_mask(frame);
    Picture {
        pixels: (0..n)
            .map(|i| {
                if !draw[i] {
                    return [0, 0, 0];
                }
                [0, 1, 2].map(|c| {
                    let (lo, hi) = ranges[c];
                    quantize((channels[c][i] - lo) / (hi - lo))
                })
            })
            .collect(),
        legend: format!(
            "position: R = X {} .. {}, G = Y {} .. {}, B = Z {} .. {} (misses black)",
            num(ranges[0].0),
            num(ranges[0].1),
            num(ranges[1].0),
            num(ranges[1].1),
            num(ranges[2].0),
            num(ranges[2].1)
        ),
        range: String::new(),
        scale: None,
    }
}

/// Rank 0's id, in the colour of the object it names.
fn cryptomatte_picture(channels: &[Vec<f32>], settings: &ViewSettings) -> Picture {
    // Rank 0's id names an object: drawn in that object's colour
    // of the object view; an id no object has, by its own bits.
    let by_hash: std::collections::HashMap<u32, usize> = settings
        .objects
        .iter()
        .enumerate()
        .map(|(index, name)| (crate::cryptomatte::name_hash(name), index))
        .collect();
    let index = |id: &f32| by_hash.get(&id.to_bits()).copied();
    Picture {
        pixels: channels[0]
            .iter()
            .zip(&channels[1])
            .map(|(id, coverage)| match index(id) {
                _ if *coverage == 0.0 => [0, 0, 0],
                Some(object) => object_colour(object as f32),
                None => {
                    let bits = id.to_bits();
                    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
                }
            })
            .collect(),
        legend: "cryptomatte rank 0: each object in its object-view colour; no coverage black"
            .into(),
        range: String::new(),
        scale: Some(Scale::Key(object_key(
            channels[0]
                .iter()
                .zip(&channels[1])
                .filter(|(_, coverage)| **coverage > 0.0)
                .filter_map(|(id, _)| index(id).map(|i| i as f32)),
            &settings.objects,
        ))),
    }
}

/// `values` where `keep`, the rest left out.
fn masked(values: &[f32], keep: &[bool]) -> Vec<f32> {
    values
        .iter()
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(v, _)| *v)
        .collect()
}

/// Depth as grey by inverse depth between the hits' 1st (near, white) and
/// 99th (far, dark grey) percentile, so an object in front of a floor that
/// runs to the horizon keeps most of the grey levels; misses (depth
/// `miss_depth` or beyond, or not finite) dark blue.
fn depth_picture(depth: &[f32], miss_depth: f32) -> Picture {
    let hit = |d: f32| d.is_finite() && d < miss_depth;
    let hits: Vec<f32> = depth.iter().copied().filter(|d| hit(*d)).collect();
    let (near, far) = robust_range(hits).unwrap_or((1.0, 1.0));
    // Depth is positive in front of the camera; keep 1/z finite.
    let inverse = |d: f32| 1.0 / d.max(1e-6);
    let (inear, ifar) = (inverse(near), inverse(far));
    let span = inear - ifar;
    let pixels = depth
        .iter()
        .map(|d| {
            if !hit(*d) {
                return DEPTH_MISS;
            }
            let t = if span > 0.0 {
                ((inear - inverse(*d)) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
            depth_bar(t)
        })
        .collect();
    Picture {
        pixels,
        legend: format!(
            "depth by 1/Z: white Z = {} (1st pct of hits) .. grey Z = {} (99th); misses blue",
            num(near),
            num(far)
        ),
        range: format!("1/Z: {} .. {}", num(near), num(far)),
        scale: Some(Scale::Bar(depth_bar)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::AovSet;

    #[test]
    fn every_aov_but_the_beauty_has_a_view() {
        let all: Vec<Aov> = Aov::ALL.into_iter().filter(|a| *a != Aov::Beauty).collect();
        assert_eq!(PNG_VIEWS.map(|v| v.aov).to_vec(), all);
        let frame = Frame::zeroed(2, 2, &AovSet::all());
        for spec in PNG_VIEWS {
            let picture = picture(&frame, spec.aov, &ViewSettings::default()).unwrap();
            assert_eq!(picture.pixels.len(), 4, "{}", spec.aov);
        }
    }

    #[test]
    fn a_typo_lists_only_the_views() {
        let err = parse_view("nromal").unwrap_err().to_string();
        assert!(err.contains("normal, position"), "{err}");
        assert!(!err.contains("beauty,"), "{err}");
        assert_eq!(parse_view("cost"), Ok(Aov::Cost));
        assert!(parse_view("beauty").is_err());
    }

    #[test]
    fn legend_numbers_are_short() {
        assert_eq!(num(112.0), "112");
        assert_eq!(num(4.494_831), "4.495");
        assert_eq!(num(49.629_72), "49.63");
        assert_eq!(num(0.999_389_3), "0.9994");
        assert_eq!(num(0.000_163_264_57), "1.633e-4");
        assert_eq!(num(0.5), "0.5");
    }

    #[test]
    fn heatmap_ranges_parse() {
        assert_eq!("auto".parse(), Ok(HeatmapRange::Auto));
        assert_eq!("0..256".parse(), Ok(HeatmapRange::Fixed(0.0, 256.0)));
        assert_eq!(" 5 .. 7.5".parse(), Ok(HeatmapRange::Fixed(5.0, 7.5)));
        for bad in ["", "5", "7..5", "3..3", "a..b", "0..inf", "nan..1"] {
            assert!(bad.parse::<HeatmapRange>().is_err(), "{bad}");
        }
    }

    #[test]
    fn robust_range_leaves_out_the_outliers() {
        let mut values: Vec<f32> = (0..1000).map(|i| (i % 100) as f32).collect();
        values[0] = 1e9;
        values[1] = f32::NAN;
        assert_eq!(robust_range(values), Some((1.0, 99.0)));
        assert_eq!(robust_range(vec![f32::NAN]), None);
    }

    #[test]
    fn object_colours_are_stable_distinct_and_misses_black() {
        assert_eq!(object_colour(-1.0), [0, 0, 0]);
        let colours: Vec<[u8; 3]> = (0..256).map(|i| object_colour(i as f32)).collect();
        let distance = |a: [u8; 3], b: [u8; 3]| -> i32 {
            a.iter()
                .zip(b)
                .map(|(x, y)| (*x as i32 - y as i32).abs())
                .sum()
        };
        for (i, a) in colours.iter().enumerate() {
            assert!(a.iter().any(|c| *c >= 140), "id {i} is too dark: {a:?}");
            for (j, b) in colours[..i].iter().enumerate() {
                assert_ne!(a, b, "ids {i} and {j}");
                // Ids near each other in the tree are far apart in colour.
                if i - j <= 8 {
                    assert!(distance(*a, *b) > 60, "ids {i}, {j}: {a:?} {b:?}");
                }
            }
        }
        // A function of the id alone, pinned so every frame and release agrees.
        assert_eq!(object_colour(0.0), [255, 64, 64]);
    }

    #[test]
    fn depth_shows_an_object_in_front_of_a_floor() {
        // An object at depth 2..3 over a floor from 3 to 500 and a miss.
        let mut depth: Vec<f32> = (0..100).map(|i| 2.0 + i as f32 / 100.0).collect();
        depth.extend((0..900).map(|i| 3.0 + i as f32 * 497.0 / 900.0));
        depth.push(1e10);
        let picture = depth_picture(&depth, 1e10);
        let grey = |i: usize| picture.pixels[i][0] as i32;
        // The object's front and back differ by many grey levels, where
        // linear depth gave them the same one.
        assert!(grey(2) - grey(98) > 40, "{} {}", grey(2), grey(98));
        assert!(grey(98) > grey(500));
        assert_eq!(picture.pixels[1000], DEPTH_MISS);
        assert!(picture.legend.contains("1/Z"), "{}", picture.legend);
    }

    #[test]
    fn step_views_share_one_rule() {
        let mut frame = Frame::zeroed(
            100,
            1,
            &AovSet::new([Aov::Steps, Aov::StepsMean, Aov::StepsMax]),
        );
        for aov in STEP_VIEWS {
            frame.layer_mut(aov).unwrap().channels[0] = (0..100).map(|i| i as f32).collect();
        }
        let fixed = ViewSettings {
            heatmap_range: HeatmapRange::Fixed(0.0, 198.0),
            ..ViewSettings::default()
        };
        for settings in [ViewSettings::default(), fixed.clone()] {
            let pictures: Vec<Picture> = STEP_VIEWS
                .iter()
                .map(|aov| picture(&frame, *aov, &settings).unwrap())
                .collect();
            for p in &pictures[1..] {
                assert_eq!(p.pixels, pictures[0].pixels);
            }
        }
        let auto = picture(&frame, Aov::Steps, &ViewSettings::default()).unwrap();
        assert_eq!(auto.pixels[1], colormap::turbo_rgb8(0.0));
        assert_eq!(auto.pixels[98], colormap::turbo_rgb8(1.0));
        assert!(
            auto.legend.starts_with("steps 1 .. 98 (auto"),
            "{}",
            auto.legend
        );
        let fixed = picture(&frame, Aov::Steps, &fixed).unwrap();
        assert_eq!(fixed.pixels[99], colormap::turbo_rgb8(0.5));
    }
}
