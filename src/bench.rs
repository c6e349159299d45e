//! `vkmarch bench`: fixed scenes at a fixed size — the tutorial's displaced
//! stage and 50 smooth-blended primitives — each timed on the GPU alone
//! (timestamps, median of several runs after a warm-up, nothing else
//! running), end to end as `vkmarch render` runs (the scene's default AOVs
//! streamed into an EXR and the beauty PNG in a temporary folder, encoding
//! overlapping the trace), for its kernel's compile time (naga, then
//! pipeline creation), and on the CPU reference tracer over every core, all
//! in one run so ratios are fair.

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::film::AovSet;
use crate::job::{RenderRequest, Session};
use crate::scene::{Format, Scene};
use crate::Error;

/// The scenes the benchmark renders: (path, contents).
pub const SCENES: [(&str, &str); 2] = [
    (
        "examples/seed/displaced.toml",
        include_str!("../examples/seed/displaced.toml"),
    ),
    (
        "examples/fifty-blend.toml",
        include_str!("../examples/fifty-blend.toml"),
    ),
];

#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub width: u32,
    pub height: u32,
    pub warmup: usize,
    pub runs: usize,
    /// CPU reference runs (0 skips the CPU baseline).
    pub cpu_runs: usize,
}

impl BenchOptions {
    pub fn full() -> Self {
        Self {
            width: 1920,
            height: 1080,
            warmup: 2,
            runs: 7,
            cpu_runs: 3,
        }
    }

    /// A few seconds, so the bench code is exercised by the test suite.
    pub fn quick() -> Self {
        Self {
            width: 160,
            height: 90,
            warmup: 1,
            runs: 2,
            cpu_runs: 1,
        }
    }
}

/// One scene's figures.
#[derive(Debug, Clone, Serialize)]
pub struct SceneBench {
    pub scene: &'static str,
    pub mean_steps: f64,
    /// naga: WGSL of the whole kernel to SPIR-V.
    pub naga_ms: f64,
    /// Shader module and compute pipeline creation by the driver.
    pub pipeline_ms: f64,
    /// Median GPU time from timestamps; null without timestamp support.
    pub gpu_ms: Option<f64>,
    pub gpu_mpix_per_s: Option<f64>,
    /// Median wall time of `Renderer::render` (submit, wait, readback).
    pub render_ms: f64,
    /// Median of render plus EXR (all AOVs) and PNG encoding, in memory.
    pub end_to_end_ms: f64,
    pub end_to_end_mpix_per_s: f64,
    /// End to end over GPU alone: what the files cost beyond the trace.
    pub end_to_end_over_gpu: Option<f64>,
    pub cpu_ms: Option<f64>,
    pub cpu_mpix_per_s: Option<f64>,
    /// CPU reference time over GPU time (or render wall time without timestamps).
    pub gpu_speedup_over_cpu: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub device: String,
    pub driver: String,
    pub width: u32,
    pub height: u32,
    pub runs: usize,
    pub cpu_threads: usize,
    pub scenes: Vec<SceneBench>,
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

pub fn run(session: &mut Session, options: &BenchOptions) -> Result<BenchReport, Error> {
    let mut scenes = Vec::new();
    for (name, text) in SCENES {
        let scene = Scene::parse_in(text, name, Format::Toml, Path::new("examples"))?
            .with_resolution(Some(options.width), Some(options.height))
            .map_err(|err| Error::Settings(err.to_string()))?;
        scenes.push(bench_scene(session, options, name, &scene)?);
    }
    if session.instance.validation_errors() > 0 {
        return Err(Error::Validation(session.instance.validation_errors()));
    }
    let info = session.renderer.device().info();
    Ok(BenchReport {
        device: info.name.clone(),
        driver: info.driver.clone(),
        width: options.width,
        height: options.height,
        runs: options.runs.max(1),
        cpu_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        scenes,
    })
}

fn bench_scene(
    session: &mut Session,
    options: &BenchOptions,
    name: &'static str,
    scene: &Scene,
) -> Result<SceneBench, Error> {
    let started = Instant::now();
    scene
        .compile_kernel()
        .map_err(crate::render::RenderError::Shader)?;
    let naga = started.elapsed();
    let started = Instant::now();
    session.renderer.prepare(scene)?;
    // prepare() compiles again with naga before creating the pipeline.
    let pipeline = started.elapsed().saturating_sub(naga);

    // What `vkmarch render` writes by default: every AOV meaningful for the scene.
    let aovs = AovSet::defaults_for(scene);
    let folder = std::env::temp_dir().join(format!("vkmarch-bench-{}", std::process::id()));
    std::fs::create_dir_all(&folder).map_err(|source| crate::output::OutputError::Io {
        path: folder.clone(),
        source,
    })?;
    let mut request = RenderRequest::new(scene.clone(), aovs.clone(), folder.join("bench.exr"));
    request.png = Some(folder.join("bench.png"));
    let mut gpu = Vec::new();
    let mut render = Vec::new();
    let mut end_to_end = Vec::new();
    let mut mean_steps = 0.0;
    for run in 0..options.warmup + options.runs.max(1) {
        let rendered = session.renderer.render(scene, &aovs)?;
        let started = Instant::now();
        let written = session.render_to_files(&request);
        let elapsed = started.elapsed();
        written?;
        if run >= options.warmup {
            gpu.extend(rendered.timings.gpu.map(ms));
            render.push(ms(rendered.timings.total));
            end_to_end.push(ms(elapsed));
            mean_steps = rendered.summary.mean_steps();
        }
    }
    let _ = std::fs::remove_dir_all(&folder);
    let mut cpu = Vec::new();
    for _ in 0..options.cpu_runs {
        let started = Instant::now();
        std::hint::black_box(crate::cpu::render(scene, &aovs, 0)?);
        cpu.push(ms(started.elapsed()));
    }

    let megapixels = f64::from(options.width) * f64::from(options.height) / 1e6;
    let gpu_ms = (!gpu.is_empty()).then(|| median(gpu));
    let render_ms = median(render);
    let end_to_end_ms = median(end_to_end);
    let cpu_ms = (!cpu.is_empty()).then(|| median(cpu));
    Ok(SceneBench {
        scene: name,
        mean_steps,
        naga_ms: ms(naga),
        pipeline_ms: ms(pipeline),
        gpu_ms,
        gpu_mpix_per_s: gpu_ms.map(|t| megapixels / (t / 1e3)),
        render_ms,
        end_to_end_ms,
        end_to_end_mpix_per_s: megapixels / (end_to_end_ms / 1e3),
        end_to_end_over_gpu: gpu_ms.map(|g| end_to_end_ms / g),
        cpu_ms,
        cpu_mpix_per_s: cpu_ms.map(|t| megapixels / (t / 1e3)),
        gpu_speedup_over_cpu: cpu_ms.map(|c| c / gpu_ms.unwrap_or(render_ms)),
    })
}

impl BenchReport {
    /// The report as a Markdown table.
    pub fn markdown(&self) -> String {
        let opt = |v: Option<f64>, digits: usize| {
            v.map_or_else(|| "n/a".to_owned(), |v| format!("{v:.digits$}"))
        };
        let mut out = format!(
            "{w}x{h} on {device} ({driver}), median of {runs} runs, CPU reference on {threads} threads\n\n\
             | scene | mean steps | naga ms | pipeline ms | GPU ms | GPU Mpix/s | render ms | end to end ms | end to end / GPU | CPU ms | GPU / CPU |\n\
             | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
            w = self.width,
            h = self.height,
            device = self.device,
            driver = self.driver,
            runs = self.runs,
            threads = self.cpu_threads,
        );
        for s in &self.scenes {
            out.push_str(&format!(
                "| {} | {:.2} | {:.1} | {:.1} | {} | {} | {:.1} | {:.1} | {} | {} | {} |\n",
                s.scene,
                s.mean_steps,
                s.naga_ms,
                s.pipeline_ms,
                opt(s.gpu_ms, 1),
                opt(s.gpu_mpix_per_s, 1),
                s.render_ms,
                s.end_to_end_ms,
                opt(s.end_to_end_over_gpu, 2),
                opt(s.cpu_ms, 1),
                s.gpu_speedup_over_cpu
                    .map_or_else(|| "n/a".to_owned(), |v| format!("{v:.1}x")),
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
