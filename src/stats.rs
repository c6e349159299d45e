//! Per-render statistics: what `--stats` writes as JSON, and what benchmarks
//! and tests read.

use serde::Serialize;

use crate::diagnostics::Diagnostics;
pub use crate::diagnostics::TraceSummary;

/// The most memory this process has held, in MiB, from Linux's `VmHWM`;
/// `None` elsewhere.
pub fn peak_resident_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Starts `peak_resident_mb` again from what the process holds now (Linux's
/// `clear_refs`), so that one benchmark's peak is not an earlier one's;
/// false where the system does not allow it.
pub fn reset_peak_resident() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The `--stats` JSON document. Times are wall-clock milliseconds unless
/// they say otherwise; they vary between runs, so they live here and never
/// in the EXR header.
#[derive(Debug, Clone, Serialize)]
pub struct RenderStats {
    /// The crate version that rendered.
    pub vkmarch_version: &'static str,
    /// The scene's file name, as the EXR header's `vkmarch/scene` and
    /// `inspect` give it.
    pub scene: String,
    /// The scene's path as given on the command line.
    pub scene_path: String,
    /// The `--set KEY=VALUE` overrides applied to the scene, as given.
    pub overrides: Vec<String>,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The Vulkan device's name.
    pub device: String,
    /// Its driver, as [`DeviceInfo::driver`](crate::vk::DeviceInfo::driver).
    pub driver: String,
    /// Dispatches the image was split into.
    pub tiles: usize,
    /// The primary ray's step budget.
    pub max_steps: u32,
    /// The Lipschitz bound the steps were divided by.
    pub lipschitz: f32,
    /// The Lipschitz bound the scene compiler derived for the field.
    pub compiler_lipschitz: f32,
    /// The unions compiled to data (`render.cull`), in tree order; empty
    /// where the whole field is straight code.
    pub culled_unions: Vec<crate::sdf::cull::Summary>,
    /// "exact" or "enhanced".
    pub tracer: &'static str,
    /// The enhanced tracer's over-relaxation; null for the exact one.
    pub over_relaxation: Option<f32>,
    /// The enhanced tracer's pixel cone; null for the exact one.
    pub pixel_cone: Option<f32>,
    /// Device, pipeline and resource creation before the render.
    pub startup_ms: f64,
    /// "specialized" (the scene's values baked into the kernel) or "generic".
    pub kernel: &'static str,
    /// naga's WGSL-to-SPIR-V time for this render's kernel; null when it
    /// came from the cache.
    pub naga_ms: Option<f64>,
    /// The driver's pipeline creation for this render's kernel; null when
    /// it came from the cache.
    pub pipeline_ms: Option<f64>,
    /// The wall time of a one-workgroup warm-up dispatch before the first
    /// tile of a kernel never dispatched before: the driver's deferred
    /// compile (lavapipe JITs at a pipeline's first dispatch), kept out of
    /// `gpu_ms`; null when the kernel had been dispatched already.
    pub jit_ms: Option<f64>,
    /// GPU time of the tiles' dispatches from timestamps (the trace, the
    /// deferred compile apart in `jit_ms`); null where unsupported.
    pub gpu_ms: Option<f64>,
    /// How the tiles' dispatch times spread (from the same timestamps);
    /// null where unsupported.
    pub tile_gpu_ms: Option<Spread>,
    /// Compute shader invocations of every dispatch (a pipeline statistics
    /// query): the pixels padded to whole workgroups; null where the
    /// device cannot count them.
    pub compute_invocations: Option<u64>,
    /// Host time copying tiles out of mapped memory into the frame.
    pub readback_ms: f64,
    /// The most memory the process has held so far, in MiB (Linux only).
    pub peak_resident_mb: Option<f64>,
    /// The longest any output writer was busy (not waiting for bands),
    /// plus whole-frame views.
    pub encode_ms: f64,
    /// Render, readback, encoding and writing, end to end.
    pub total_ms: f64,
    /// [`TraceSummary::mean_steps`].
    pub mean_steps: f64,
    /// [`TraceSummary::max_steps_used`].
    pub max_steps_used: u32,
    /// [`TraceSummary::hit_fraction`].
    pub hit_fraction: f64,
    /// [`TraceSummary::out_of_steps_fraction`].
    pub out_of_steps_fraction: f64,
    /// The lint: where the field is not a distance and what to change.
    pub diagnostics: Diagnostics,
    /// The files written, as paths.
    pub outputs: Vec<String>,
    /// The deep march file (`--deep`); null without one.
    pub deep: Option<DeepStats>,
}

/// What a deep march file holds and what its march log took.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeepStats {
    /// The file, as a path.
    pub path: String,
    /// Deep samples written: one per evaluation of every beauty sample's
    /// march, and one per colour.
    pub samples: u64,
    /// Mean samples per pixel.
    pub samples_per_pixel: f64,
    /// The file's size in bytes.
    pub bytes: u64,
    /// Device memory the largest tile's march log took (in each of its
    /// device and readback buffers, for each of the two tiles in flight),
    /// in MiB.
    pub tile_log_mb: f64,
}

/// The least, median, mean and greatest of some timings, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// The least.
    pub min: f64,
    /// The middle one, or the mean of the middle two.
    pub median: f64,
    /// The mean.
    pub mean: f64,
    /// The greatest.
    pub max: f64,
}

impl Spread {
    /// `None` for no timings.
    pub(crate) fn of_millis(timings: &[std::time::Duration]) -> Option<Spread> {
        let mut ms: Vec<f64> = timings.iter().map(|t| t.as_secs_f64() * 1e3).collect();
        ms.sort_by(f64::total_cmp);
        let n = ms.len();
        let median = match n {
            0 => return None,
            _ if n % 2 == 1 => ms[n / 2],
            _ => (ms[n / 2 - 1] + ms[n / 2]) / 2.0,
        };
        Some(Spread {
            min: ms[0],
            median,
            mean: ms.iter().sum::<f64>() / n as f64,
            max: ms[n - 1],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spread_has_the_median_of_an_even_count_between_the_middle_two() {
        let ms = |v: u64| std::time::Duration::from_millis(v);
        assert_eq!(Spread::of_millis(&[]), None);
        assert_eq!(
            Spread::of_millis(&[ms(4), ms(1), ms(3), ms(8)]),
            Some(Spread {
                min: 1.0,
                median: 3.5,
                mean: 4.0,
                max: 8.0
            })
        );
    }
}
