//! `vkmarch bench`: the benchmark suite. Fixed cases (the tutorial's
//! displaced stage at 1080p and 4K, 50 smooth-blended primitives, the lit
//! headline scene at 1 and 4 samples, a stress case whose every ray runs all
//! its steps, and a 16384x16384 render streamed in tiles), each timed on the
//! GPU alone (timestamps, median of several runs after a warm-up), end to end
//! as `vkmarch render` runs it (every AOV streamed into an EXR, and the
//! beauty PNG), and against baselines measured in the same run: the CPU
//! reference tracer on every core and, where the machine has Python's
//! moderngl, the tutorial stage as a GLSL fragment shader on the same driver.
//! Cases that can choose a tracer are also traced with the exact loop and the
//! enhanced one, each compared with the exact loop at ten times the steps.
//! Floor kernels ([`floors`]) measure what the driver can do: vkmarch's
//! fixed cost (the `null` case, whose rays all miss) and its tutorial stage
//! are timed alternately with the floor that does the same work.

mod floors;
pub mod grid;

pub use floors::{FloorKernel, Floors};

use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use vkmarch::film::{Aov, AovSet};
use vkmarch::job::{RenderRequest, Session};
use vkmarch::scene::{Format, Scene, SceneError, Specialize, Tracer};
use vkmarch::Error;

/// The GL fragment-shader peer, run with `python3` (or `$VKMARCH_PYTHON`).
const GL_PEER_SCRIPT: &str = include_str!("../../../benches/gl_peer.py");

/// One case of the suite.
#[derive(Debug, Clone)]
pub struct BenchCase {
    pub name: &'static str,
    /// The scene file the case renders, for the report.
    pub source: &'static str,
    text: &'static str,
    pub width: u32,
    pub height: u32,
    spp: Option<u32>,
    /// Too large to hold in memory: rendered only as `vkmarch render` does,
    /// band by band into its files, so its GPU time is the timestamps of
    /// that render (the encoders share the CPU with a CPU driver).
    pub streamed: bool,
    /// The tutorial stage the GL peer renders too.
    pub gl_peer: bool,
    /// Also traced with the exact and the enhanced tracer.
    pub compare_tracers: bool,
    /// Timed, beauty only, alternately with this floor kernel.
    pub floor: Option<FloorKernel>,
}

const DISPLACED: (&str, &str) = (
    "examples/seed/displaced.toml",
    include_str!("../../../examples/seed/displaced.toml"),
);
const FIFTY_BLEND: (&str, &str) = (
    "examples/fifty-blend.toml",
    include_str!("../../../examples/fifty-blend.toml"),
);
const LIT: (&str, &str) = (
    "examples/lit.toml",
    include_str!("../../../examples/lit.toml"),
);
const NULL: (&str, &str) = (
    "benches/null.toml",
    include_str!("../../../benches/null.toml"),
);
const STRESS: (&str, &str) = (
    "benches/stress.toml",
    include_str!("../../../benches/stress.toml"),
);

/// The suite; `quick` shrinks every case to a few thousand pixels (the
/// streamed one to a few tiles).
pub fn cases(quick: bool) -> Vec<BenchCase> {
    let case = |name, (source, text): (&'static str, &'static str), full: (u32, u32)| {
        let (width, height) = if quick {
            (full.0 / 30, full.1 / 30)
        } else {
            full
        };
        BenchCase {
            name,
            source,
            text,
            width,
            height,
            spp: None,
            streamed: false,
            gl_peer: false,
            compare_tracers: false,
            floor: None,
        }
    };
    let tiled = case("tiled-16k", DISPLACED, (16_384, 16_384));
    vec![
        BenchCase {
            floor: Some(FloorKernel::Store),
            ..case("null", NULL, (1920, 1080))
        },
        BenchCase {
            gl_peer: true,
            compare_tracers: true,
            floor: Some(FloorKernel::TutorialLiteral),
            ..case("displaced-1080p", DISPLACED, (1920, 1080))
        },
        BenchCase {
            gl_peer: true,
            ..case("displaced-4k", DISPLACED, (3840, 2160))
        },
        BenchCase {
            compare_tracers: true,
            ..case("fifty-blend", FIFTY_BLEND, (960, 540))
        },
        BenchCase {
            spp: Some(1),
            compare_tracers: true,
            ..case("lit-spp1", LIT, (960, 540))
        },
        BenchCase {
            spp: Some(4),
            ..case("lit-spp4", LIT, (960, 540))
        },
        case("stress", STRESS, (1920, 1080)),
        BenchCase {
            streamed: true,
            width: if quick { 600 } else { tiled.width },
            height: if quick { 600 } else { tiled.height },
            ..tiled
        },
    ]
}

#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub quick: bool,
    pub warmup: usize,
    pub runs: usize,
    /// CPU reference runs (0 skips the CPU baseline).
    pub cpu_runs: usize,
    /// Run the GL peer where a case has one.
    pub gl_peer: bool,
    /// Only the cases with these names; empty, every case.
    pub only: Vec<String>,
    /// Overrides every case's `render.specialize`.
    pub specialize: Option<Specialize>,
    /// The `vkmarch` binary that renders each case's one-shot still in a
    /// process of its own; `None` skips them (the bench's unit tests run
    /// inside the test harness, which is no such binary).
    pub render_exe: Option<std::path::PathBuf>,
}

impl BenchOptions {
    pub fn full() -> Self {
        Self {
            quick: false,
            warmup: 1,
            runs: 5,
            cpu_runs: 1,
            gl_peer: true,
            only: Vec::new(),
            specialize: None,
            render_exe: None,
        }
    }

    /// A few seconds, so the bench code is exercised by the test suite; it
    /// says nothing about speed.
    pub fn quick() -> Self {
        Self {
            quick: true,
            warmup: 0,
            runs: 1,
            cpu_runs: 1,
            gl_peer: false,
            only: Vec::new(),
            specialize: None,
            render_exe: None,
        }
    }
}

/// One floor kernel's median GPU time at the floors' size.
#[derive(Debug, Clone, Serialize)]
pub struct FloorBench {
    pub kernel: &'static str,
    pub width: u32,
    pub height: u32,
    pub gpu_ms: Option<f64>,
    pub ns_per_pixel: Option<f64>,
}

/// A case's beauty-only GPU time against a floor kernel's, measured
/// alternately (floor, case, floor, case, ...) so drift cancels. Each timed
/// dispatch or render follows an untimed one of the same work, so floor and
/// case are both measured warm, as the standalone floors are.
#[derive(Debug, Clone, Serialize)]
pub struct FloorRatio {
    pub kernel: &'static str,
    pub floor_ms: Option<f64>,
    /// The same floor in the standalone table of the same run.
    pub standalone_floor_ms: Option<f64>,
    /// The alternated floor over the standalone one: near 1 when the
    /// alternation measures the floor as it runs alone.
    pub floor_agreement: Option<f64>,
    pub case_ms: Option<f64>,
    /// Case over floor.
    pub ratio: Option<f64>,
    pub case_ns_per_pixel: Option<f64>,
    /// What the scene's default AOV set adds to the beauty-only time, timed
    /// in the same alternation, against the floor that writes 4 planes.
    pub aovs_added_ms: Option<f64>,
    pub planes_floor_ms: Option<f64>,
    /// AOVs added over the planes floor.
    pub aovs_over_planes: Option<f64>,
}

/// The GL peer's figure, or why there is none.
#[derive(Debug, Clone, Serialize)]
pub struct GlPeer {
    pub ms: Option<f64>,
    pub renderer: Option<String>,
    pub unavailable: Option<String>,
}

/// One tracer's figures on a case, beauty only.
#[derive(Debug, Clone, Serialize)]
pub struct TracerBench {
    /// `exact`, `enhanced`, or `reference` (exact at ten times the steps).
    pub tracer: &'static str,
    pub max_steps: u32,
    pub mean_steps: f64,
    pub gpu_ms: Option<f64>,
    /// Of the beauty against the reference; null for the reference itself.
    pub psnr_db: Option<f64>,
    /// Of the beauty against the exact loop at the scene's own steps.
    pub psnr_vs_exact_db: Option<f64>,
}

/// One case's figures.
#[derive(Debug, Clone, Serialize)]
pub struct CaseBench {
    pub case: &'static str,
    pub scene: &'static str,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub tracer: &'static str,
    pub mean_steps: f64,
    /// Over every ray of every pixel: march, normals, shadows, occlusion.
    pub sdf_evaluations: Option<u64>,
    /// naga: WGSL of the scene's generic kernel to SPIR-V (`render
    /// --stats` reports it for the kernel each render uses).
    pub naga_ms: f64,
    /// Shader module and compute pipeline creation by the driver for the
    /// kernel the case renders; 0 when an earlier case left it in the cache.
    pub pipeline_ms: f64,
    /// The driver's deferred compile: a one-workgroup dispatch before the
    /// kernel's first tile (lavapipe JITs there), apart from every GPU
    /// time below; null when an earlier case had dispatched the kernel.
    pub jit_ms: Option<f64>,
    /// Median GPU time from timestamps, every AOV; null without timestamps.
    pub gpu_ms: Option<f64>,
    pub gpu_mpix_per_s: Option<f64>,
    pub gpu_sdf_evaluations_per_s: Option<f64>,
    /// The same with only the beauty and the step count, as the GL peer
    /// writes only a colour; measured where the case has a GL peer.
    pub gpu_beauty_ms: Option<f64>,
    /// Median wall time of `vkmarch render`'s path in a warm session (a
    /// frame of a sequence): every AOV in one EXR and the beauty PNG,
    /// written to a temporary folder.
    pub end_to_end_ms: f64,
    pub end_to_end_over_gpu: Option<f64>,
    /// Median `total_ms` of one `vkmarch render` process per run (a
    /// still, as a user runs it: startup, compile, trace and files), with
    /// the default AOVs, uncompressed, and the beauty PNG; null for the
    /// streamed case.
    pub one_shot_ms: Option<f64>,
    pub one_shot_gpu_ms: Option<f64>,
    pub one_shot_over_gpu: Option<f64>,
    /// The process's peak resident memory during the case.
    pub peak_resident_mb: Option<f64>,
    pub cpu_ms: Option<f64>,
    /// CPU reference time over GPU time.
    pub gpu_speedup_over_cpu: Option<f64>,
    /// The tutorial's GLSL verbatim: normal and shading inside the loop.
    pub gl_peer: Option<GlPeer>,
    /// GL peer time over the beauty-only GPU time.
    pub gpu_speedup_over_gl: Option<f64>,
    /// The same GLSL with the shading after the loop, as an expert writes it.
    pub gl_peer_after_loop: Option<GlPeer>,
    pub gpu_speedup_over_gl_after_loop: Option<f64>,
    pub floor: Option<FloorRatio>,
    pub tracers: Vec<TracerBench>,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub device: String,
    pub driver: String,
    pub runs: usize,
    pub cpu_threads: usize,
    pub floors: Vec<FloorBench>,
    pub cases: Vec<CaseBench>,
    /// The `grid` case's curve, when it ran.
    pub grid: Option<grid::GridBench>,
}

fn median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(values[n / 2]),
        _ => Some((values[n / 2 - 1] + values[n / 2]) / 2.0),
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn ratio(numerator: Option<f64>, denominator: Option<f64>) -> Option<f64> {
    Some(numerator? / denominator?)
}

pub fn run(session: &mut Session, options: &BenchOptions) -> Result<BenchReport, Error> {
    let all = cases(options.quick);
    if let Some(unknown) = options
        .only
        .iter()
        .find(|name| *name != GRID && !all.iter().any(|c| c.name == name.as_str()))
    {
        let mut names: Vec<_> = all.iter().map(|c| c.name).collect();
        names.push(GRID);
        return Err(Error::Settings(format!(
            "--case: no case named {unknown:?}; the cases are {}",
            names.join(", ")
        )));
    }
    let floors = bench_floors(session, options)?;
    let folder = std::env::temp_dir().join(format!("vkmarch-bench-{}", std::process::id()));
    std::fs::create_dir_all(&folder)
        .map_err(|source| vkmarch::output::OutputError::io(&folder, source))?;
    let mut results = Vec::new();
    for case in all
        .iter()
        .filter(|c| options.only.is_empty() || options.only.iter().any(|n| n == c.name))
    {
        let result = bench_case(session, options, case, &folder);
        if result.is_err() {
            let _ = std::fs::remove_dir_all(&folder);
        }
        results.push(result?);
    }
    let _ = std::fs::remove_dir_all(&folder);
    for case in &mut results {
        let Some(floor) = &mut case.floor else {
            continue;
        };
        floor.standalone_floor_ms = floors
            .iter()
            .find(|f| f.kernel == floor.kernel && (f.width, f.height) == (case.width, case.height))
            .and_then(|f| f.gpu_ms);
        floor.floor_agreement = ratio(floor.floor_ms, floor.standalone_floor_ms);
    }
    let grid = if options.only.is_empty() || options.only.iter().any(|n| n == GRID) {
        Some(grid::run(
            session,
            options.quick,
            options.warmup,
            options.runs,
            options.specialize,
        )?)
    } else {
        None
    };
    if session.instance.validation_errors() > 0 {
        return Err(Error::Validation(session.instance.validation_errors()));
    }
    let info = session.renderer.device().info();
    Ok(BenchReport {
        device: info.name.clone(),
        driver: info.driver.clone(),
        runs: options.runs.max(1),
        cpu_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        floors,
        cases: results,
        grid,
    })
}

/// The name of the object-count curve among `--case`'s names.
const GRID: &str = "grid";

/// The size the floors run at: the 1080p cases', or quick mode's.
fn floor_size(quick: bool) -> (u32, u32) {
    if quick {
        (1920 / 30, 1080 / 30)
    } else {
        (1920, 1080)
    }
}

/// Every floor kernel, one dispatch each in turn per run, after the warm-up.
fn bench_floors(session: &Session, options: &BenchOptions) -> Result<Vec<FloorBench>, Error> {
    let (width, height) = floor_size(options.quick);
    let mut floors = Floors::new(session.renderer.device(), width, height)?;
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); FloorKernel::ALL.len()];
    for run in 0..options.warmup + options.runs.max(1) {
        for (k, kernel) in FloorKernel::ALL.iter().enumerate() {
            // As in the alternation: each timed dispatch follows one of the same kernel.
            floors.time(*kernel)?;
            let time = floors.time(*kernel)?;
            if run >= options.warmup {
                times[k].extend(time.map(ms));
            }
        }
    }
    let pixels = f64::from(width) * f64::from(height);
    Ok(FloorKernel::ALL
        .iter()
        .zip(times)
        .map(|(kernel, times)| {
            let gpu_ms = median(times);
            FloorBench {
                kernel: kernel.name(),
                width,
                height,
                gpu_ms,
                ns_per_pixel: gpu_ms.map(|t| t * 1e6 / pixels),
            }
        })
        .collect())
}

/// `scene`, beauty only, and `kernel` at its size, timed alternately.
fn against_floor(
    session: &mut Session,
    options: &BenchOptions,
    scene: &Scene,
    kernel: FloorKernel,
) -> Result<FloorRatio, Error> {
    let (width, height) = (scene.width(), scene.height());
    let mut floors = Floors::new(session.renderer.device(), width, height)?;
    let beauty = AovSet::new([Aov::Beauty]);
    let defaults = AovSet::defaults();
    let mut times: [Vec<f64>; 4] = Default::default();
    for run in 0..options.warmup + options.runs.max(1) {
        floors.time(kernel)?;
        let floor = floors.time(kernel)?;
        session.renderer.render(scene, &beauty)?;
        let case = session.renderer.render(scene, &beauty)?.timings.gpu;
        floors.time(FloorKernel::Planes)?;
        let planes = floors.time(FloorKernel::Planes)?;
        session.renderer.render(scene, &defaults)?;
        let with_aovs = session.renderer.render(scene, &defaults)?.timings.gpu;
        if run >= options.warmup {
            for (list, time) in times.iter_mut().zip([floor, case, planes, with_aovs]) {
                list.extend(time.map(ms));
            }
        }
    }
    let [floor_ms, case_ms, planes_floor_ms, defaults_ms] = times.map(median);
    let aovs_added_ms = defaults_ms.zip(case_ms).map(|(all, beauty)| all - beauty);
    Ok(FloorRatio {
        kernel: kernel.name(),
        floor_ms,
        standalone_floor_ms: None,
        floor_agreement: None,
        case_ms,
        ratio: ratio(case_ms, floor_ms),
        case_ns_per_pixel: case_ms.map(|t| t * 1e6 / (f64::from(width) * f64::from(height))),
        aovs_added_ms,
        planes_floor_ms,
        aovs_over_planes: ratio(aovs_added_ms, planes_floor_ms),
    })
}

fn scene_of(case: &BenchCase, specialize: Option<Specialize>) -> Result<Scene, Error> {
    let mut values = vec![
        ("render.width", case.width.into()),
        ("render.height", case.height.into()),
    ];
    values.extend(case.spp.map(|spp| ("render.spp", spp.into())));
    let scene = Scene::parse_in(case.text, case.source, Format::Toml, Path::new("examples"))?
        .with_values(&values)?;
    Ok(specialized(scene, specialize)?)
}

/// `scene` with `render.specialize` replaced, as `--specialize` does, or
/// as it is.
fn specialized(scene: Scene, specialize: Option<Specialize>) -> Result<Scene, SceneError> {
    match specialize {
        Some(when) => {
            let when = toml::Value::try_from(when).expect("an enum serialises");
            scene.with_values(&[("render.specialize", when)])
        }
        None => Ok(scene),
    }
}

/// Median GPU time and the last frame of `runs` renders after `warmup`.
fn gpu_runs(
    session: &mut Session,
    scene: &Scene,
    aovs: &AovSet,
    warmup: usize,
    runs: usize,
) -> Result<(Option<f64>, vkmarch::render::Rendered), Error> {
    let mut times = Vec::new();
    let mut last = None;
    for run in 0..warmup + runs.max(1) {
        let rendered = session.renderer.render(scene, aovs)?;
        if run >= warmup {
            times.extend(rendered.timings.gpu.map(ms));
        }
        last = Some(rendered);
    }
    Ok((median(times), last.expect("at least one run")))
}

fn bench_case(
    session: &mut Session,
    options: &BenchOptions,
    case: &BenchCase,
    folder: &Path,
) -> Result<CaseBench, Error> {
    let scene = scene_of(case, options.specialize)?;
    vkmarch::stats::reset_peak_resident();
    let started = Instant::now();
    vkmarch::assembly::compile(&scene).map_err(vkmarch::render::RenderError::Shader)?;
    let naga = started.elapsed();

    // Every AOV, but for the streamed case the default set, as a farm's
    // frames are written.
    let aovs = if case.streamed {
        AovSet::defaults()
    } else {
        AovSet::all()
    };
    let pipeline = session
        .renderer
        .prepare_render(&scene, &aovs)?
        .compile
        .map_or(Duration::ZERO, |(_, pipeline)| pipeline);
    let mut request = RenderRequest::new(scene.clone(), aovs.clone(), folder.join("bench.exr"));
    request.png = Some(folder.join("bench.png"));
    let (warmup, runs) = if case.streamed {
        (0, 1)
    } else {
        (options.warmup, options.runs.max(1))
    };
    let (end_to_end, streamed_stats, jit_ms) = warm_frames(session, &request, warmup, runs)?;
    let one_shot = match (&options.render_exe, case.streamed) {
        (Some(exe), false) => Some(one_shot_stills(exe, options, case, folder)?),
        _ => None,
    };

    let (gpu_ms, mean_steps, sdf_evaluations, frame) = if case.streamed {
        (
            streamed_stats.gpu_ms,
            streamed_stats.mean_steps,
            streamed_stats.diagnostics.sdf_evaluations,
            None,
        )
    } else {
        let (gpu_ms, rendered) = gpu_runs(session, &scene, &aovs, options.warmup, options.runs)?;
        let evaluations = rendered
            .frame
            .channel("cost.Y")
            .map(|cost| cost.iter().map(|c| *c as u64).sum());
        (
            gpu_ms,
            rendered.summary.mean_steps(),
            evaluations,
            Some(rendered.frame),
        )
    };
    let peak_resident_mb = vkmarch::stats::peak_resident_mb();
    drop(frame);

    let beauty_only = AovSet::new([Aov::Beauty, Aov::Steps]);
    let gpu_beauty_ms = if case.gl_peer {
        gpu_runs(session, &scene, &beauty_only, options.warmup, options.runs)?.0
    } else {
        None
    };

    let cpu_runs = if case.streamed { 0 } else { options.cpu_runs };
    let cpu_ms = median(cpu_renders(&scene, &aovs, cpu_runs)?);
    let gl_peer_after_loop = gl_peer_of(case, options, folder, "after-loop");
    let gl_peer = gl_peer_of(case, options, folder, "verbatim");
    let floor = case
        .floor
        .map(|kernel| against_floor(session, options, &scene, kernel))
        .transpose()?;
    let tracers = if case.compare_tracers {
        compare_tracers(session, options, &scene, &beauty_only)?
    } else {
        Vec::new()
    };

    let megapixels = f64::from(case.width) * f64::from(case.height) / 1e6;
    let end_to_end_ms = median(end_to_end).expect("at least one run");
    Ok(CaseBench {
        case: case.name,
        scene: case.source,
        width: case.width,
        height: case.height,
        spp: scene.file().render.spp,
        tracer: scene.file().render.tracer.name(),
        mean_steps,
        sdf_evaluations,
        naga_ms: ms(naga),
        pipeline_ms: ms(pipeline),
        jit_ms,
        gpu_ms,
        gpu_mpix_per_s: gpu_ms.map(|t| megapixels / (t / 1e3)),
        gpu_sdf_evaluations_per_s: ratio(sdf_evaluations.map(|n| n as f64), gpu_ms)
            .map(|per_ms| per_ms * 1e3),
        gpu_beauty_ms,
        end_to_end_ms,
        end_to_end_over_gpu: gpu_ms.map(|g| end_to_end_ms / g),
        one_shot_ms: one_shot.map(|(total, _)| total),
        one_shot_gpu_ms: one_shot.and_then(|(_, gpu)| gpu),
        one_shot_over_gpu: one_shot.and_then(|(total, gpu)| Some(total / gpu?)),
        peak_resident_mb,
        cpu_ms,
        gpu_speedup_over_cpu: ratio(cpu_ms, gpu_ms),
        gpu_speedup_over_gl: ratio(gl_peer.as_ref().and_then(|g| g.ms), gpu_beauty_ms),
        gl_peer,
        gpu_speedup_over_gl_after_loop: ratio(
            gl_peer_after_loop.as_ref().and_then(|g| g.ms),
            gpu_beauty_ms,
        ),
        gl_peer_after_loop,
        floor,
        tracers,
    })
}

/// The times (ms) of `runs` renders of `scene` by the CPU reference.
fn cpu_renders(scene: &Scene, aovs: &AovSet, runs: usize) -> Result<Vec<f64>, Error> {
    (0..runs)
        .map(|_| {
            let started = Instant::now();
            std::hint::black_box(vkmarch::cpu::render(scene, aovs, 0)?);
            Ok(ms(started.elapsed()))
        })
        .collect()
}

/// `warmup + runs` renders of `request` to its files, as a sequence's
/// frames are: the times of the last `runs` (ms), the last one's stats and
/// the first kernel compile the driver reported.
fn warm_frames(
    session: &mut Session,
    request: &RenderRequest,
    warmup: usize,
    runs: usize,
) -> Result<(Vec<f64>, vkmarch::stats::RenderStats, Option<f64>), Error> {
    let mut end_to_end = Vec::new();
    let mut last = None;
    let mut jit_ms = None;
    for run in 0..warmup + runs {
        let started = Instant::now();
        let stats = session.render_to_files(request)?;
        jit_ms = jit_ms.or(stats.jit_ms);
        if run >= warmup {
            end_to_end.push(ms(started.elapsed()));
        }
        last = Some(stats);
    }
    Ok((end_to_end, last.expect("at least one run"), jit_ms))
}

/// The GL peer's `variant` of a case that has one, run or, where the
/// options leave it out, saying why: a case with a peer always says why it
/// has no figure.
fn gl_peer_of(
    case: &BenchCase,
    options: &BenchOptions,
    folder: &Path,
    variant: &str,
) -> Option<GlPeer> {
    case.gl_peer.then(|| {
        if options.gl_peer {
            run_gl_peer(case, folder, variant)
        } else {
            GlPeer {
                ms: None,
                renderer: None,
                unavailable: Some(if options.quick {
                    "not run: bench --quick runs no GL peer".into()
                } else {
                    "not run: --no-gl-peer".into()
                }),
            }
        }
    })
}

/// Median `total_ms` and `gpu_ms` of `runs` `vkmarch render` processes of
/// `case`, each a still as a user renders one: a fresh process that starts
/// the device, compiles the kernel, traces and writes the default AOVs
/// uncompressed with the beauty PNG, as its `--stats` report them.
fn one_shot_stills(
    exe: &Path,
    options: &BenchOptions,
    case: &BenchCase,
    folder: &Path,
) -> Result<(f64, Option<f64>), Error> {
    let scene = folder.join(format!("{}.toml", case.name));
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| Error::from(vkmarch::output::OutputError::io(&path, source))
    };
    std::fs::write(&scene, case.text).map_err(io(&scene))?;
    let stats = folder.join("one-shot.json");
    let (mut totals, mut gpus) = (Vec::new(), Vec::new());
    for _ in 0..options.runs.max(1) {
        let mut command = std::process::Command::new(exe);
        command
            .arg("render")
            .arg(&scene)
            .args(["--width", &case.width.to_string()])
            .args(["--height", &case.height.to_string()])
            .args(["--exr-compression", "none", "--quiet"])
            .arg("--output")
            .arg(folder.join("one-shot.exr"))
            .arg("--png")
            .arg(folder.join("one-shot.png"))
            .arg("--stats")
            .arg(&stats);
        if let Some(spp) = case.spp {
            command.args(["--spp", &spp.to_string()]);
        }
        if let Some(specialize) = options.specialize {
            let name = match specialize {
                Specialize::Auto => "auto",
                Specialize::Always => "always",
                Specialize::Never => "never",
            };
            command.args(["--specialize", name]);
        }
        let output = command.output().map_err(io(exe))?;
        if !output.status.success() {
            return Err(Error::Settings(format!(
                "the one-shot still of {} failed ({}): {}",
                case.name,
                output.status,
                String::from_utf8_lossy(&output.stderr).trim()
            )));
        }
        let text = std::fs::read(&stats).map_err(io(&stats))?;
        let report: serde_json::Value = serde_json::from_slice(&text)
            .map_err(|err| Error::Settings(format!("{}: {err}", stats.display())))?;
        totals.extend(report["total_ms"].as_f64());
        gpus.extend(report["gpu_ms"].as_f64());
    }
    let total = median(totals)
        .ok_or_else(|| Error::Settings(format!("{}: no total_ms in the stats", stats.display())))?;
    Ok((total, median(gpus)))
}

/// The exact loop, the enhanced tracer with its defaults, and the exact loop
/// at ten times the steps that both are compared with.
fn compare_tracers(
    session: &mut Session,
    options: &BenchOptions,
    scene: &Scene,
    aovs: &AovSet,
) -> Result<Vec<TracerBench>, Error> {
    let with = |tracer: Tracer| {
        scene
            .clone()
            .with_values(&[("render.tracer", tracer.name().into())])
    };
    let reference_steps = (scene.file().render.max_steps * 10).min(100_000);
    let reference =
        with(Tracer::Exact)?.with_values(&[("render.max_steps", reference_steps.into())])?;
    session.renderer.prepare_render(&reference, aovs)?;
    let (reference_ms, reference_render) = gpu_runs(session, &reference, aovs, 0, 1)?;
    let psnr = |a: &vkmarch::film::Frame, b: &vkmarch::film::Frame| {
        vkmarch::compare::beauty_psnr(a, b).map_err(|err| Error::Settings(err.to_string()))
    };
    let mut rows = Vec::new();
    let mut exact_frame = None;
    for (name, tracer) in [("exact", Tracer::Exact), ("enhanced", Tracer::Enhanced)] {
        let variant = with(tracer)?;
        session.renderer.prepare_render(&variant, aovs)?;
        let (gpu_ms, rendered) = gpu_runs(session, &variant, aovs, options.warmup, options.runs)?;
        let psnr_vs_exact_db = match &exact_frame {
            Some(exact) => Some(psnr(exact, &rendered.frame)?),
            None => None,
        };
        rows.push(TracerBench {
            tracer: name,
            max_steps: variant.file().render.max_steps,
            mean_steps: rendered.summary.mean_steps(),
            gpu_ms,
            psnr_db: Some(psnr(&reference_render.frame, &rendered.frame)?),
            psnr_vs_exact_db,
        });
        exact_frame.get_or_insert(rendered.frame);
    }
    rows.push(TracerBench {
        tracer: "reference",
        max_steps: reference.file().render.max_steps,
        mean_steps: reference_render.summary.mean_steps(),
        gpu_ms: reference_ms,
        psnr_db: None,
        psnr_vs_exact_db: None,
    });
    Ok(rows)
}

/// Runs benches/gl_peer.py at the case's size, the tutorial's GLSL
/// `verbatim` or with its shading `after-loop`; a missing Python or
/// moderngl is reported, not an error.
fn run_gl_peer(case: &BenchCase, folder: &Path, variant: &str) -> GlPeer {
    let unavailable = |why: String| GlPeer {
        ms: None,
        renderer: None,
        unavailable: Some(why),
    };
    let script = folder.join("gl_peer.py");
    if let Err(err) = std::fs::write(&script, GL_PEER_SCRIPT) {
        return unavailable(format!("cannot write {}: {err}", script.display()));
    }
    let python = std::env::var("VKMARCH_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let output = match std::process::Command::new(&python)
        .arg(&script)
        .arg(case.width.to_string())
        .arg(case.height.to_string())
        .arg(variant)
        .output()
    {
        Ok(output) => output,
        Err(err) => return unavailable(format!("cannot run {python}: {err}")),
    };
    let stdout = String::from_utf8_lossy(&output.stdout);
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last = stderr.lines().last().unwrap_or("no message").trim();
        return unavailable(format!(
            "{python} benches/gl_peer.py failed ({last}); run benches/setup.sh to install moderngl"
        ));
    }
    let renderer = stdout.lines().next().map(str::to_owned);
    let ms = stdout
        .split("median ")
        .nth(1)
        .and_then(|rest| rest.split(" ms").next())
        .and_then(|n| n.parse().ok());
    match ms {
        Some(ms) => GlPeer {
            ms: Some(ms),
            renderer,
            unavailable: None,
        },
        None => unavailable(format!("unexpected output from gl_peer.py: {stdout:?}")),
    }
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{v:.digits$}"))
}

fn times(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{v:.2}x"))
}

impl BenchReport {
    /// The report as Markdown tables.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "{device} ({driver}); medians of {runs} runs after a warm-up; CPU reference on {threads} threads\n\n\
             | case | size | mean steps | GPU ms | first dispatch ms | Mpix/s | G SDF evals/s | warm frame ms | warm frame / GPU | one-shot still ms | one-shot / its GPU | peak MB | CPU ms | GPU vs CPU | beauty-only GPU ms | GL peer ms | GPU vs GL |\n\
             | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
            device = self.device,
            driver = self.driver,
            runs = self.runs,
            threads = self.cpu_threads,
        );
        for c in &self.cases {
            out.push_str(&format!(
                "| {} | {}x{} | {:.2} | {} | {} | {} | {} | {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.case,
                c.width,
                c.height,
                c.mean_steps,
                cell(c.gpu_ms, 1),
                cell(c.jit_ms, 1),
                cell(c.gpu_mpix_per_s, 1),
                cell(c.gpu_sdf_evaluations_per_s.map(|r| r / 1e9), 3),
                c.end_to_end_ms,
                times(c.end_to_end_over_gpu),
                cell(c.one_shot_ms, 0),
                times(c.one_shot_over_gpu),
                cell(c.peak_resident_mb, 0),
                cell(c.cpu_ms, 0),
                times(c.gpu_speedup_over_cpu),
                cell(c.gpu_beauty_ms, 1),
                cell(c.gl_peer.as_ref().and_then(|g| g.ms), 1),
                times(c.gpu_speedup_over_gl),
            ));
        }
        let unavailable: Vec<_> = self
            .cases
            .iter()
            .filter_map(|c| c.gl_peer.as_ref()?.unavailable.as_deref())
            .collect();
        if let Some(why) = unavailable.first() {
            out.push_str(&format!("\nGL peer: {why}\n"));
        }
        if let Some(first) = self.floors.first() {
            out.push_str(&format!(
                "\nFloor kernels ({}x{}, shaders/floors/), one dispatch of one invocation per pixel:\n\n\
                 | floor | GPU ms | ns per pixel |\n| --- | ---: | ---: |\n",
                first.width, first.height
            ));
            for f in &self.floors {
                out.push_str(&format!(
                    "| {} | {} | {} |\n",
                    f.kernel,
                    cell(f.gpu_ms, 2),
                    cell(f.ns_per_pixel, 1)
                ));
            }
        }
        out.push_str(&self.floor_comparisons());
        out.push_str(&self.tracer_comparisons());
        if let Some(grid) = &self.grid {
            out.push_str(&grid.markdown());
        }
        out
    }

    /// The table of each case against its floor, alternated, and the GL peers; empty without floors.
    fn floor_comparisons(&self) -> String {
        let mut out = String::new();
        let against: Vec<_> = self
            .cases
            .iter()
            .filter_map(|c| Some((c, c.floor.as_ref()?)))
            .collect();
        if !against.is_empty() {
            out.push_str(
                "\nBeauty only, timed alternately with the floor that does the same work, and against the GL peers (the tutorial's GLSL verbatim, and with its shading after the loop):\n\n\
                 | case | floor | floor ms | standalone floor ms | alternated / standalone | vkmarch ms | vkmarch / floor | ns per pixel | GL verbatim ms | GL after-loop ms | vs GL after-loop | default AOVs add ms | 4-plane floor ms | added / 4 planes |\n\
                 | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
            );
            for (c, f) in against {
                let after = c.gl_peer_after_loop.as_ref().and_then(|g| g.ms);
                out.push_str(&format!(
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                    c.case,
                    f.kernel,
                    cell(f.floor_ms, 2),
                    cell(f.standalone_floor_ms, 2),
                    times(f.floor_agreement),
                    cell(f.case_ms, 1),
                    times(f.ratio),
                    cell(f.case_ns_per_pixel, 1),
                    cell(c.gl_peer.as_ref().and_then(|g| g.ms), 1),
                    cell(after, 1),
                    times(ratio(after, f.case_ms)),
                    cell(f.aovs_added_ms, 1),
                    cell(f.planes_floor_ms, 1),
                    times(f.aovs_over_planes),
                ));
            }
        }
        out
    }

    /// The table of the tracers' PSNR and times; empty where no case compares them.
    fn tracer_comparisons(&self) -> String {
        let mut out = String::new();
        let compared: Vec<_> = self
            .cases
            .iter()
            .filter(|c| !c.tracers.is_empty())
            .collect();
        if !compared.is_empty() {
            out.push_str(
                "\nTracers, beauty only: PSNR against the exact loop at ten times the steps, and against the exact loop:\n\n\
                 | case | tracer | max steps | mean steps | GPU ms | PSNR dB | PSNR vs exact dB | GL peer ms / GPU ms |\n\
                 | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
            );
            for c in compared {
                let gl = c.gl_peer.as_ref().and_then(|g| g.ms);
                for t in &c.tracers {
                    out.push_str(&format!(
                        "| {} | {} | {} | {:.2} | {} | {} | {} | {} |\n",
                        c.case,
                        t.tracer,
                        t.max_steps,
                        t.mean_steps,
                        cell(t.gpu_ms, 1),
                        t.psnr_db
                            .map_or_else(|| "reference".to_owned(), |p| format!("{p:.1}")),
                        cell(t.psnr_vs_exact_db, 1),
                        times(ratio(gl, t.gpu_ms)),
                    ));
                }
            }
        }
        out
    }
}

/// A session with the validation layer on, for the bench's own tests: as
/// the integration tests' (tests/common), it fails under CI=true when there
/// is no Vulkan, else the test is skipped.
#[cfg(test)]
pub(crate) fn validating_session() -> Option<Session> {
    crate::cli::install_logger();
    match Session::new(
        &vkmarch::vk::InstanceOptions { validate: true },
        &vkmarch::vk::DeviceSelector::Best,
        vkmarch::render::RenderOptions::default(),
    ) {
        Ok(session) => Some(session),
        Err(err) if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") => {
            panic!("CI=true but Vulkan with validation is unavailable: {err}")
        }
        Err(err) => {
            eprintln!("SKIPPED: Vulkan with validation is unavailable here: {err}");
            None
        }
    }
}

/// Fails the test if the validation layer reported anything.
#[cfg(test)]
pub(crate) fn assert_validation_clean(session: &Session) {
    assert!(session.instance.validating(), "validation layer not active");
    assert_eq!(
        (
            session.instance.validation_errors(),
            session.instance.validation_warnings()
        ),
        (0, 0),
        "the validation layer reported errors or warnings (see stderr)"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(Vec::new()), None);
    }

    #[test]
    fn every_case_scene_parses_at_full_and_quick_size() {
        for quick in [false, true] {
            for case in cases(quick) {
                let scene = scene_of(&case, None).unwrap();
                assert_eq!((scene.width(), scene.height()), (case.width, case.height));
            }
        }
    }

    #[test]
    fn bench_quick_mode_runs_every_case() {
        let Some(mut session) = validating_session() else {
            return;
        };
        let report = run(&mut session, &BenchOptions::quick()).unwrap();
        let names: Vec<_> = report.cases.iter().map(|c| c.case).collect();
        assert_eq!(
            names,
            cases(true).iter().map(|c| c.name).collect::<Vec<_>>()
        );
        assert_eq!(report.floors.len(), FloorKernel::ALL.len());
        // The cases with a GL peer say why it has no figure.
        assert!(
            report
                .markdown()
                .contains("GL peer: not run: bench --quick runs no GL peer"),
            "{}",
            report.markdown()
        );
        assert!(report
            .floors
            .iter()
            .all(|f| f.gpu_ms.is_some_and(|ms| ms > 0.0)));
        for case in &report.cases {
            assert!(case.end_to_end_ms > 0.0 && case.naga_ms > 0.0, "{case:?}");
            if case.case == "null" {
                // Every ray misses the bound: nothing is evaluated.
                assert_eq!((case.mean_steps, case.sdf_evaluations), (0.0, Some(0)));
                let floor = case.floor.as_ref().expect("timed against a floor");
                assert!(floor.ratio.is_some_and(|r| r > 0.0), "{floor:?}");
                continue;
            }
            assert!(case.mean_steps >= 1.0, "{case:?}");
            assert!(
                case.sdf_evaluations.unwrap() as f64 >= case.mean_steps,
                "{case:?}"
            );
            assert_eq!(case.cpu_ms.is_some(), case.case != "tiled-16k", "{case:?}");
            assert_eq!(
                !case.tracers.is_empty(),
                matches!(case.case, "displaced-1080p" | "fifty-blend" | "lit-spp1"),
                "{case:?}"
            );
            for tracer in &case.tracers {
                assert_eq!(
                    tracer.psnr_db.is_none(),
                    tracer.tracer == "reference",
                    "{tracer:?}"
                );
            }
        }
        // The stress case's every ray runs all of its steps, and evaluates the
        // field once per step: it hits nothing, so no normals.
        let stress = report.cases.iter().find(|c| c.case == "stress").unwrap();
        assert_eq!(stress.mean_steps, 256.0);
        assert_eq!(
            stress.sdf_evaluations,
            Some(256 * u64::from(stress.width * stress.height))
        );
        // The tutorial stage keeps its exact loop; enhanced tracing takes fewer
        // steps on the blend of fifty primitives.
        let displaced = report
            .cases
            .iter()
            .find(|c| c.case == "displaced-1080p")
            .unwrap();
        assert_eq!(displaced.tracer, "exact");
        let fifty = report
            .cases
            .iter()
            .find(|c| c.case == "fifty-blend")
            .unwrap();
        assert!(
            fifty.tracers[1].mean_steps < fifty.tracers[0].mean_steps,
            "{fifty:?}"
        );
        let markdown = report.markdown();
        assert!(markdown.contains("| tiled-16k | 600x600 |"), "{markdown}");
        assert!(
            markdown.contains("| fifty-blend | enhanced |"),
            "{markdown}"
        );
        assert_validation_clean(&session);
    }
}
