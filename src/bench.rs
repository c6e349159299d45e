//! `vkmarch bench`: the tutorial's displaced stage at a fixed size, timed on
//! the GPU (timestamps, median of several runs after a warm-up), end to end
//! (render, readback, EXR with every AOV and PNG, encoded in memory), and on the
//! CPU reference tracer over every core, all in one run so ratios are fair.

use std::time::{Duration, Instant};

use serde::Serialize;

use crate::film::AovSet;
use crate::job::Session;
use crate::output::{self, ExrMetadata};
use crate::scene::Scene;
use crate::Error;

/// The scene the benchmark renders.
pub const DISPLACED_PRESET: &str = include_str!("../examples/seed/displaced.toml");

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

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub scene: &'static str,
    pub device: String,
    pub driver: String,
    pub width: u32,
    pub height: u32,
    pub runs: usize,
    pub mean_steps: f64,
    /// Median GPU time from timestamps; null without timestamp support.
    pub gpu_ms: Option<f64>,
    pub gpu_mpix_per_s: Option<f64>,
    /// Median wall time of `Renderer::render` (submit, wait, readback).
    pub render_ms: f64,
    /// Median of render plus EXR (all AOVs) and PNG encoding, in memory.
    pub end_to_end_ms: f64,
    pub end_to_end_mpix_per_s: f64,
    pub cpu_threads: usize,
    pub cpu_ms: Option<f64>,
    pub cpu_mpix_per_s: Option<f64>,
    /// CPU reference time over GPU time (or render wall time without timestamps).
    pub gpu_speedup_over_cpu: Option<f64>,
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
    let scene = Scene::parse(DISPLACED_PRESET, "examples/seed/displaced.toml")?
        .with_resolution(Some(options.width), Some(options.height))
        .map_err(|err| Error::Settings(err.to_string()))?;
    let aovs = AovSet::all();
    let mut gpu = Vec::new();
    let mut render = Vec::new();
    let mut end_to_end = Vec::new();
    let mut mean_steps = 0.0;
    for run in 0..options.warmup + options.runs.max(1) {
        let started = Instant::now();
        let rendered = session.renderer.render(&scene, &aovs)?;
        let exr = output::encode_exr(&rendered.frame, &ExrMetadata::default())?;
        let png = output::encode_beauty_png(&rendered.frame, scene.file.output.png_transfer)?;
        let elapsed = started.elapsed();
        std::hint::black_box((exr.len(), png.len()));
        if run >= options.warmup {
            gpu.extend(rendered.timings.gpu.map(ms));
            render.push(ms(rendered.timings.total));
            end_to_end.push(ms(elapsed));
            mean_steps = rendered.summary.mean_steps();
        }
    }
    if session.instance.validation_errors() > 0 {
        return Err(Error::Validation(session.instance.validation_errors()));
    }
    let cpu_threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut cpu = Vec::new();
    for _ in 0..options.cpu_runs {
        let started = Instant::now();
        std::hint::black_box(crate::cpu::render(&scene, &aovs, 0)?);
        cpu.push(ms(started.elapsed()));
    }

    let megapixels = f64::from(options.width) * f64::from(options.height) / 1e6;
    let gpu_ms = (!gpu.is_empty()).then(|| median(gpu));
    let render_ms = median(render);
    let end_to_end_ms = median(end_to_end);
    let cpu_ms = (!cpu.is_empty()).then(|| median(cpu));
    let info = session.renderer.device().info();
    Ok(BenchReport {
        scene: "examples/seed/displaced.toml",
        device: info.name.clone(),
        driver: info.driver.clone(),
        width: options.width,
        height: options.height,
        runs: options.runs.max(1),
        mean_steps,
        gpu_ms,
        gpu_mpix_per_s: gpu_ms.map(|t| megapixels / (t / 1e3)),
        render_ms,
        end_to_end_ms,
        end_to_end_mpix_per_s: megapixels / (end_to_end_ms / 1e3),
        cpu_threads,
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
        format!(
            "{scene} at {w}x{h} on {device} ({driver}), median of {runs} runs, mean steps {steps:.2}\n\n\
             | measure | ms | Mpix/s |\n\
             | --- | ---: | ---: |\n\
             | GPU (timestamps) | {gpu} | {gpu_rate} |\n\
             | render wall time (submit, wait, readback) | {render:.2} | |\n\
             | end to end (render + EXR all AOVs + PNG) | {e2e:.2} | {e2e_rate:.1} |\n\
             | CPU reference, {threads} threads | {cpu} | {cpu_rate} |\n\
             \n\
             GPU speed-up over the CPU reference: {speedup}x\n",
            scene = self.scene,
            w = self.width,
            h = self.height,
            device = self.device,
            driver = self.driver,
            runs = self.runs,
            steps = self.mean_steps,
            gpu = opt(self.gpu_ms, 2),
            gpu_rate = opt(self.gpu_mpix_per_s, 1),
            render = self.render_ms,
            e2e = self.end_to_end_ms,
            e2e_rate = self.end_to_end_mpix_per_s,
            threads = self.cpu_threads,
            cpu = opt(self.cpu_ms, 1),
            cpu_rate = opt(self.cpu_mpix_per_s, 2),
            speedup = opt(self.gpu_speedup_over_cpu, 1),
        )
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
