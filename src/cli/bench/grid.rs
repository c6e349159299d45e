//! The `grid` case: N spheres, boxes and tori in a square grid on a ground
//! plane, one union, for N = 1 to 4096 at 1280x720: what a frame costs as
//! the object count grows. Each N is rendered with the union culled
//! (`render.cull = "always"`; the default culls from 256 objects on) and,
//! up to 256 objects, in straight code (`render.cull = "never"`; past that
//! its kernel takes minutes to compile), the two alternated. Beside GPU time it reports the kernel's compile (naga and
//! the driver's pipeline) and the leaf primitives evaluated per step (the
//! `evals` AOV), and draws both curves on a log-log plot.

use std::time::Duration;

use serde::Serialize;

use vkmarch::film::{Aov, AovSet};
use vkmarch::job::Session;
use vkmarch::scene::{object_grid, Format, Scene, Specialize};
use vkmarch::Error;

/// Object counts of the curve.
pub const COUNTS: [usize; 7] = [1, 4, 16, 64, 256, 1024, 4096];
/// Straight code past this many objects compiles for minutes.
const STRAIGHT_UP_TO: usize = 256;

/// One way of rendering one N.
#[derive(Debug, Clone, Serialize)]
pub struct GridRun {
    /// Median GPU time of beauty, steps and evals, after a warm-up.
    pub gpu_ms: Option<f64>,
    /// naga, WGSL to SPIR-V.
    pub naga_ms: f64,
    /// The driver's shader module and pipeline creation.
    pub pipeline_ms: f64,
    pub mean_steps: f64,
    /// Leaf primitives evaluated per step of the primary march.
    pub evals_per_step: f64,
}

/// One object count.
#[derive(Debug, Clone, Serialize)]
pub struct GridRow {
    pub objects: usize,
    pub culled: GridRun,
    /// Straight code, up to [`STRAIGHT_UP_TO`] objects.
    pub straight: Option<GridRun>,
}

/// The curve.
#[derive(Debug, Clone, Serialize)]
pub struct GridBench {
    pub width: u32,
    pub height: u32,
    pub rows: Vec<GridRow>,
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Times every count, culled and straight alternated.
pub fn run(
    session: &mut Session,
    quick: bool,
    warmup: usize,
    runs: usize,
    specialize: Option<Specialize>,
) -> Result<GridBench, Error> {
    let (width, height) = if quick {
        (1280 / 30, 720 / 30)
    } else {
        (1280, 720)
    };
    let counts: &[usize] = if quick { &[1, 64, 256] } else { &COUNTS };
    let aovs = AovSet::new([Aov::Beauty, Aov::Steps, Aov::Evals]);
    let mut rows = Vec::new();
    for &objects in counts {
        let text = |cull: &str| object_grid(objects, width, height, &format!("cull = \"{cull}\""));
        let parse = |text: &str| {
            Scene::parse_in(text, "grid.toml", Format::Toml, std::path::Path::new("."))
                .and_then(|scene| super::specialized(scene, specialize))
        };
        let culled = parse(&text("always"))?;
        let straight = (objects <= STRAIGHT_UP_TO)
            .then(|| parse(&text("never")))
            .transpose()?;
        let mut ways: Vec<(&Scene, Vec<f64>, (f64, f64))> = Vec::new();
        for scene in std::iter::once(&culled).chain(straight.as_ref()) {
            let started = std::time::Instant::now();
            vkmarch::assembly::compile(scene).map_err(vkmarch::render::RenderError::Shader)?;
            let naga = ms(started.elapsed());
            let pipeline = session
                .renderer
                .prepare_render(scene, &aovs)?
                .compile
                .map_or(0.0, |(_, pipeline)| ms(pipeline));
            ways.push((scene, Vec::new(), (naga, pipeline)));
        }
        let mut frames = Vec::new();
        for run in 0..warmup + runs.max(1) {
            frames.clear();
            for (scene, times, _) in &mut ways {
                let rendered = session.renderer.render(scene, &aovs)?;
                if run >= warmup {
                    times.extend(rendered.timings.gpu.map(ms));
                }
                frames.push(rendered);
            }
        }
        let mut results =
            ways.into_iter()
                .zip(frames)
                .map(|((_, times, (naga, pipeline)), rendered)| {
                    let steps = rendered.frame.channel("steps.Y").map_or(0.0, sum);
                    let evals = rendered.frame.channel("evals.Y").map_or(0.0, sum);
                    GridRun {
                        gpu_ms: super::median(times),
                        naga_ms: naga,
                        pipeline_ms: pipeline,
                        mean_steps: rendered.summary.mean_steps(),
                        evals_per_step: if steps > 0.0 { evals / steps } else { 0.0 },
                    }
                });
        let culled = results.next().expect("the culled run");
        rows.push(GridRow {
            objects,
            culled,
            straight: results.next(),
        });
    }
    Ok(GridBench {
        width,
        height,
        rows,
    })
}

fn sum(values: &[f32]) -> f64 {
    values.iter().map(|&v| f64::from(v)).sum()
}

impl GridBench {
    /// The table, and the ratio to one object that the curve is about.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "\nA grid of N objects on a plane, one union, {}x{}, beauty, steps and evals; culled (`render.cull = \"always\"`; the default culls from 256 objects on) against straight code (`render.cull = \"never\"`), alternated:\n\n\
             | objects | culled GPU ms | / 1 object | compile ms (naga + pipeline) | evals per step | mean steps | straight GPU ms | / 1 object | compile ms | evals per step |\n\
             | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
            self.width, self.height
        );
        let first = |f: fn(&GridRow) -> Option<f64>| self.rows.first().and_then(f);
        let culled_one = first(|r| r.culled.gpu_ms);
        let straight_one = first(|r| r.straight.as_ref()?.gpu_ms);
        for row in &self.rows {
            let c = &row.culled;
            let (s_ms, s_ratio, s_compile, s_evals) = match &row.straight {
                Some(s) => (
                    super::cell(s.gpu_ms, 1),
                    super::times(super::ratio(s.gpu_ms, straight_one)),
                    format!("{:.0}", s.naga_ms + s.pipeline_ms),
                    format!("{:.1}", s.evals_per_step),
                ),
                None => ("—".into(), "—".into(), "—".into(), "—".into()),
            };
            out.push_str(&format!(
                "| {} | {} | {} | {:.0} | {:.1} | {:.2} | {s_ms} | {s_ratio} | {s_compile} | {s_evals} |\n",
                row.objects,
                super::cell(c.gpu_ms, 1),
                super::times(super::ratio(c.gpu_ms, culled_one)),
                c.naga_ms + c.pipeline_ms,
                c.evals_per_step,
                c.mean_steps,
            ));
        }
        out
    }

    /// A log-log plot of GPU time against the object count, culled and
    /// straight, as an 8-bit RGB PNG.
    pub fn plot_png(&self) -> Vec<u8> {
        let (width, height) = (720u32, 420u32);
        let mut plot = Plot::new(width, height);
        let points = |pick: fn(&GridRow) -> Option<f64>| -> Vec<(f64, f64)> {
            self.rows
                .iter()
                .filter_map(|r| Some((r.objects as f64, pick(r)?)))
                .collect()
        };
        let culled = points(|r| r.culled.gpu_ms);
        let straight = points(|r| r.straight.as_ref()?.gpu_ms);
        let all: Vec<f64> = culled.iter().chain(&straight).map(|p| p.1).collect();
        let low = all.iter().copied().fold(f64::INFINITY, f64::min).max(1e-3);
        let high = all.iter().copied().fold(0.0, f64::max).max(low * 10.0);
        let (y_low, y_high) = (
            10f64.powf(low.log10().floor()),
            10f64.powf(high.log10().ceil()),
        );
        let x_high = self.rows.last().map_or(1.0, |r| r.objects as f64).max(4.0);
        plot.axes(1.0, x_high, y_low, y_high);
        plot.line(&straight, [230, 120, 60]);
        plot.line(&culled, [80, 170, 240]);
        plot.text(70, 10, "GPU ms against objects (log-log)", [235, 235, 235]);
        plot.text(70, 26, "culled (render.cull = always)", [80, 170, 240]);
        plot.text(
            70,
            42,
            "straight code (render.cull = never)",
            [230, 120, 60],
        );
        plot.png()
    }
}

/// A plot area with logarithmic axes on an RGB canvas.
struct Plot {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    /// Plot area: left, top, right, bottom in pixels.
    area: (f64, f64, f64, f64),
    /// log10 of the axes' ranges.
    range: (f64, f64, f64, f64),
}

impl Plot {
    fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            rgb: vec![24; (width * height * 3) as usize],
            area: (
                60.0,
                60.0,
                f64::from(width) - 20.0,
                f64::from(height) - 40.0,
            ),
            range: (0.0, 1.0, 0.0, 1.0),
        }
    }

    fn put(&mut self, x: i64, y: i64, colour: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let at = ((y as u32 * self.width + x as u32) * 3) as usize;
            self.rgb[at..at + 3].copy_from_slice(&colour);
        }
    }

    fn text(&mut self, x: u32, y: u32, text: &str, colour: [u8; 3]) {
        for (i, c) in text.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY
                .get(c as usize)
                .copied()
                .unwrap_or([0; 8]);
            for (row, bits) in glyph.iter().enumerate() {
                for column in 0..8 {
                    if bits & (1 << column) != 0 {
                        let px = i64::from(x) + 8 * i as i64 + column;
                        self.put(px, i64::from(y) + row as i64, colour);
                    }
                }
            }
        }
    }

    /// Where (x, y) in data units lands, in pixels.
    fn at(&self, x: f64, y: f64) -> (f64, f64) {
        let (left, top, right, bottom) = self.area;
        let (x0, x1, y0, y1) = self.range;
        (
            left + (x.log10() - x0) / (x1 - x0) * (right - left),
            bottom - (y.log10() - y0) / (y1 - y0) * (bottom - top),
        )
    }

    fn segment(&mut self, (ax, ay): (f64, f64), (bx, by): (f64, f64), colour: [u8; 3]) {
        let steps = (bx - ax).abs().max((by - ay).abs()).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let (x, y) = (ax + (bx - ax) * t, ay + (by - ay) * t);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                self.put(x as i64 + dx, y as i64 + dy, colour);
            }
        }
    }

    /// Axes over [x0, x1] x [y0, y1] (powers of ten on y), with a tick and
    /// a label per power of four on x and per power of ten on y.
    fn axes(&mut self, x0: f64, x1: f64, y0: f64, y1: f64) {
        self.range = (x0.log10(), x1.log10(), y0.log10(), y1.log10());
        let grey = [110, 110, 110];
        let (left, top, right, bottom) = self.area;
        self.segment((left, bottom), (right, bottom), grey);
        self.segment((left, bottom), (left, top), grey);
        let mut x = x0;
        while x <= x1 * 1.0001 {
            let (px, _) = self.at(x, y0);
            self.segment((px, bottom), (px, bottom + 5.0), grey);
            let label = format!("{x:.0}");
            let offset = 4.0 * label.len() as f64;
            self.text(
                (px - offset).max(0.0) as u32,
                (bottom + 10.0) as u32,
                &label,
                grey,
            );
            x *= 4.0;
        }
        let mut y = y0;
        while y <= y1 * 1.0001 {
            let (_, py) = self.at(x0, y);
            self.segment((left - 5.0, py), (right, py), [40, 40, 40]);
            let label = if y >= 1.0 {
                format!("{y:.0}")
            } else {
                format!("{y}")
            };
            self.text(4, (py - 4.0).max(0.0) as u32, &label, grey);
            y *= 10.0;
        }
    }

    fn line(&mut self, points: &[(f64, f64)], colour: [u8; 3]) {
        let pixels: Vec<(f64, f64)> = points.iter().map(|&(x, y)| self.at(x, y)).collect();
        for pair in pixels.windows(2) {
            self.segment(pair[0], pair[1], colour);
        }
        for &(x, y) in &pixels {
            for dy in -3..=3 {
                for dx in -3..=3 {
                    self.put(x as i64 + dx, y as i64 + dy, colour);
                }
            }
        }
    }

    fn png(&self) -> Vec<u8> {
        let mut bytes = Vec::new();
        let mut encoder = png::Encoder::new(&mut bytes, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().expect("a PNG header into memory");
        writer
            .write_image_data(&self.rgb)
            .expect("PNG data into memory");
        writer.finish().expect("a PNG into memory");
        bytes
    }
}
