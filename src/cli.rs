//! The command line: clap definitions, planning a render (raw arguments to
//! validated `RenderRequest`s: one per frame of this shard that still needs
//! rendering) and executing a plan in a `Session`, which `render` and
//! `batch` share. Errors name the flag at fault.

mod batch;
mod bench;
mod progress;
pub mod signals;
mod spec;

pub use progress::install_logger;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use clap::{Parser, Subcommand};

use bench::BenchOptions;
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::{RenderRequest, Session};
use vkmarch::output::{ExrCompression, ExrFormat};
use vkmarch::render::{RenderOptions, Tile, TileSize};
use vkmarch::scene::{Filter, Scene, Specialize, ToneMap, Tracer};
use vkmarch::sequence::{self, FrameRange, FrameRequest};
use vkmarch::shard::{Shard, ShardSpec};
use vkmarch::vk::{DeviceSelector, Instance, InstanceOptions};

use progress::Progress;

/// `writeln!` into a `String`, which cannot fail.
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

// After the macro, which they use.
mod devices;
mod watch;

/// Writes `text` to stdout. A reader that has gone away (`vkmarch check
/// scene.toml | head -1`) ends the output quietly, as it would a C program
/// killed by SIGPIPE, instead of making `println!` panic.
pub fn print_out(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(err) if err.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.context("writing to stdout"),
    }
}

#[derive(Debug, Parser)]
#[command(
    name = "vkmarch",
    version,
    about = "Sphere-trace SDF scenes in a Vulkan compute shader"
)]
pub struct Cli {
    /// Enable the Khronos validation layer; any validation error fails the run.
    #[arg(long, global = true, env = "VKMARCH_VALIDATE")]
    pub validate: bool,
    /// Device to use: an index or a name substring from `vkmarch devices`.
    #[arg(long, global = true, value_name = "INDEX|NAME")]
    pub device: Option<String>,
    /// No progress and no summary lines; errors are still printed.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a scene to EXR (and optionally PNG).
    Render(Box<RenderArgs>),
    /// Render the jobs of a TOML manifest in one process, sharing one device
    /// and its compiled pipelines; each job's keys are `render`'s flags.
    Batch(BatchArgs),
    /// List Vulkan devices with their type, driver and API version; with
    /// --verbose or --json, their compute limits, memory and extensions.
    Devices(devices::DevicesArgs),
    /// Render a scene, then render it again whenever the scene or its WGSL
    /// files change, until Ctrl-C; the output is replaced only by a good render.
    Watch(Box<watch::WatchArgs>),
    /// Run the benchmark suite: fixed cases on the GPU, end to end, and against the CPU reference and the GL peer.
    Bench(BenchArgs),
    /// Parse a scene and compile its kernel, without a GPU.
    Check(CheckArgs),
    /// Describe an EXR: parts, channels and value ranges; for a vkmarch
    /// file, its settings and the diagnostics summary.
    Inspect(InspectArgs),
    /// Check that two EXRs of one scene (say, from two devices) agree within
    /// the cross-device tolerance; exits 1 where they do not.
    Compare(CompareArgs),
}

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// The first EXR, with the steps, termination and beauty AOVs.
    pub first: PathBuf,
    /// The second EXR, of the same scene and size.
    pub second: PathBuf,
    /// The largest share of pixels whose step count or termination may differ.
    #[arg(long, default_value_t = 0.005, value_name = "SHARE")]
    pub steps_share: f64,
    /// The largest beauty difference where the rays agree.
    #[arg(long, default_value_t = 1e-3, value_name = "DIFFERENCE")]
    pub beauty: f32,
}

#[derive(Debug, clap::Args)]
pub struct BatchArgs {
    /// The manifest: `[[job]]` tables of `render` flags, and `[defaults]`.
    pub manifest: PathBuf,
    /// Write a JSON report of every job here (`-` for stdout).
    #[arg(long, value_name = "REPORT.json")]
    pub report: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// The EXR file.
    pub file: PathBuf,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scene file (TOML, or JSON for .json).
    pub scene: PathBuf,
    /// Print the whole generated kernel (WGSL) to stdout.
    #[arg(long)]
    pub emit_wgsl: bool,
    /// Write the kernel's SPIR-V to this file, with debug info: OpName for
    /// the WGSL's names, OpLine for the lines `--emit-wgsl` prints (the
    /// driver gets the same code without them unless `render --debug-info`).
    #[arg(long, value_name = "KERNEL.spv")]
    pub emit_spirv: Option<PathBuf>,
    /// Build the kernel on the device and print what its driver made of it
    /// (VK_KHR_pipeline_executable_properties): each executable's
    /// statistics and internal representations (lavapipe: NIR, LLVM IR).
    /// Needs Vulkan.
    #[arg(long, conflicts_with = "emit_wgsl")]
    pub executables: bool,
}

/// One render job: `render`'s flags, and a `[[job]]` of a batch manifest,
/// which deserialises into the same type (keys are the flags' long names,
/// defaults are the flags' defaults).
#[derive(Debug, clap::Args, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderArgs {
    /// Scene file (TOML, or JSON for a .json file).
    pub scene: PathBuf,
    /// Output EXR file.
    #[arg(short, long, value_name = "OUT.exr")]
    pub output: PathBuf,
    /// Also write the beauty as an 8-bit PNG.
    #[arg(long, value_name = "OUT.png")]
    pub png: Option<PathBuf>,
    #[arg(long, value_name = "VIEW,...", value_delimiter = ',', help = vkmarch::output::views::png_aov_help())]
    #[serde(default, deserialize_with = "spec::comma_list")]
    pub png_aov: Vec<String>,
    /// Also write each view's legend (colour bar or key, and its range in
    /// words) as <base>.<aov>.legend.png, as wide as the view.
    #[arg(long)]
    #[serde(default)]
    pub png_legend: bool,
    /// Range of the step-count heatmaps (steps, steps_mean, steps_max), in
    /// the views and the contact sheet: auto (the frame's 1st to 99th
    /// percentile over every pixel, the default) or A..B steps (e.g. 0..256,
    /// the same colours in every frame).
    #[arg(long, value_name = "auto|A..B", allow_hyphen_values = true)]
    #[serde(default, deserialize_with = "spec::text")]
    pub heatmap_range: Option<String>,
    /// Override the scene's width in pixels.
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the scene's height in pixels.
    #[arg(long)]
    pub height: Option<u32>,
    /// AOVs to write, comma-separated; `default` is the usual set, `all` every AOV.
    #[arg(long, value_name = "AOV,...")]
    #[serde(default, deserialize_with = "spec::text")]
    pub aov: Option<String>,
    /// Write render statistics as JSON.
    #[arg(long, value_name = "STATS.json")]
    pub stats: Option<PathBuf>,
    /// Render the frames A..B (B excluded), A..=B or N of the animation,
    /// frame f at f/fps seconds; each run of # in an output file name
    /// becomes the zero-padded frame number (out_####.exr -> out_0007.exr).
    #[arg(long, value_name = "A..B")]
    #[serde(default, deserialize_with = "spec::text")]
    pub frames: Option<String>,
    /// Frames per second of --frames [default: 24].
    #[arg(long, value_name = "FPS", allow_negative_numbers = true)]
    pub fps: Option<f32>,
    /// Render a still this many seconds into the animation.
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub time: Option<f32>,
    /// Render part I of N (0-based) of --frames: the frame at position k of
    /// the range goes to shard k mod N. `auto` takes the part from a Slurm
    /// job array or a Kubernetes Indexed Job (with --shard-count). A still
    /// counts as a range of one frame, which shard 0 renders.
    #[arg(long, value_name = "I/N|auto")]
    #[serde(default, deserialize_with = "spec::text")]
    pub shard: Option<String>,
    /// The number of shards of `--shard auto` in a Kubernetes Indexed Job:
    /// the Job's completions.
    #[arg(long, value_name = "N")]
    pub shard_count: Option<u32>,
    /// Skip frames (or the still) whose every output file already exists,
    /// so that a rerun resumes where an earlier one stopped.
    #[arg(long)]
    #[serde(default)]
    pub skip_existing: bool,
    /// Largest tile, WxH or N for NxN pixels, each tile one GPU dispatch;
    /// auto: 256 on a CPU driver (lavapipe), 512 on a GPU.
    #[arg(long, default_value = spec::DEFAULT_TILE, value_name = "WxH")]
    #[serde(
        default = "spec::default_tile",
        deserialize_with = "spec::required_text"
    )]
    pub tile: String,
    /// Seconds one tile may run on the GPU before the render fails.
    #[arg(long, default_value_t = spec::DEFAULT_TIMEOUT, value_name = "SECONDS")]
    #[serde(default = "spec::default_timeout")]
    pub timeout: f64,
    /// The most device memory to allocate, in MiB; past it the render fails
    /// as if the GPU were that small (for shared GPUs).
    #[arg(long, value_name = "MIB")]
    pub max_device_memory: Option<f64>,
    /// Compile kernels with SPIR-V debug info (OpName, OpLine into the WGSL
    /// `check --emit-wgsl` prints), for RenderDoc captures and validation
    /// messages.
    #[arg(long)]
    #[serde(default)]
    pub debug_info: bool,
    /// Trace with this WGSL kernel: a whole module as `check --emit-wgsl`
    /// prints it (edited or not), or a tracer compiled in place of
    /// shaders/trace.wgsl with the library and the scene's code. Its
    /// interface must be the renderer's; only the AOVs it writes are
    /// written (see README.md, "Command line").
    #[arg(long, value_name = "KERNEL.wgsl")]
    pub kernel: Option<PathBuf>,
    /// Trace with this SPIR-V module as it is (from `check --emit-spirv`,
    /// edited or built by another compiler): naga validates it and its
    /// interface is checked as --kernel's; it writes every AOV group.
    #[arg(long, value_name = "KERNEL.spv")]
    pub spirv: Option<PathBuf>,
    /// Beauty samples per pixel (overrides render.spp).
    #[arg(long, value_name = "N")]
    pub spp: Option<u32>,
    /// How samples are weighted: box or gaussian (overrides render.filter).
    #[arg(long, value_name = "FILTER")]
    #[serde(default, deserialize_with = "spec::text")]
    pub filter: Option<String>,
    /// How primary rays march: exact (the tutorial's loop) or enhanced
    /// (overrides render.tracer).
    #[arg(long, value_name = "TRACER")]
    #[serde(default, deserialize_with = "spec::text")]
    pub tracer: Option<String>,
    /// The enhanced tracer's step factor, in [1, 2) (overrides render.over_relaxation).
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    pub over_relaxation: Option<f32>,
    /// The enhanced tracer's hit threshold in pixel cones, 0 for none
    /// (overrides render.pixel_cone).
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    pub pixel_cone: Option<f32>,
    /// Bake the scene's values into the kernel as constants: auto (every
    /// value the animation leaves alone, so a sequence compiles once),
    /// always (animated values too: a compile per frame) or never
    /// (overrides render.specialize).
    #[arg(long, value_name = "WHEN")]
    #[serde(default, deserialize_with = "spec::text")]
    pub specialize: Option<String>,
    /// Misses are RGB 0, A 0 whatever the background (sets
    /// render.transparent_background): a plate to composite over.
    #[arg(long)]
    #[serde(default)]
    pub transparent_background: bool,
    /// Set a scene value by its dotted path, typed and checked as the
    /// file's own value (repeatable): --set render.max_steps=128 --set
    /// object.children.0.radius=0.5; VALUE is TOML, or else a string.
    #[arg(long = "set", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    #[serde(default, deserialize_with = "spec::list")]
    pub set: Vec<String>,
    /// The depth (Z) of misses, or inf (overrides render.miss_depth; 1e10
    /// by default, finite so that filtered depth stays a number).
    #[arg(long, value_name = "DEPTH", allow_negative_numbers = true)]
    pub miss_depth: Option<f32>,
    /// PNG exposure in stops (overrides output.exposure); the EXR stays scene-linear.
    #[arg(long, value_name = "STOPS", allow_hyphen_values = true)]
    pub exposure: Option<f32>,
    /// EXR compression: none, rle, zips (the default), zip or piz.
    #[arg(long, value_name = "CODEC")]
    #[serde(default, deserialize_with = "spec::text")]
    pub exr_compression: Option<String>,
    /// Store these AOVs as 16-bit half floats (beauty, normal); data stays float32.
    #[arg(long, value_name = "AOV,...", value_delimiter = ',')]
    #[serde(default, deserialize_with = "spec::comma_list")]
    pub half: Vec<String>,
    /// One EXR per AOV, <base>.<aov>.exr, instead of one holding them all.
    #[arg(long)]
    #[serde(default)]
    pub split_aovs: bool,
    /// Every AOV side by side in one labelled PNG.
    #[arg(long, value_name = "SHEET.png")]
    pub contact_sheet: Option<PathBuf>,
    /// Render only the pixels from (X0, Y0) up to, not including, (X1, Y1):
    /// an EXR whose data window is that region of the whole image.
    #[arg(long, value_name = "X0,Y0,X1,Y1")]
    #[serde(default, deserialize_with = "spec::text")]
    pub region: Option<String>,
    /// The PNG's tone curve: none, reinhard or aces (overrides output.tone_map).
    #[arg(long, value_name = "CURVE")]
    #[serde(default, deserialize_with = "spec::text")]
    pub tone_map: Option<String>,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Only these cases, comma-separated: null, displaced-1080p, displaced-4k,
    /// fifty-blend, lit-spp1, lit-spp4, stress, tiled-16k.
    #[arg(long, value_name = "CASE,...", value_delimiter = ',')]
    pub case: Vec<String>,
    /// Timed runs (after the warm-up).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub runs: u32,
    /// CPU reference runs; 0 skips the CPU baseline.
    #[arg(long, default_value_t = 1)]
    pub cpu_runs: usize,
    /// Skip the GL fragment-shader peer (benches/gl_peer.py, which needs
    /// Python's moderngl: benches/setup.sh installs it).
    #[arg(long)]
    pub no_gl_peer: bool,
    /// A tiny, seconds-long run that only checks the bench works.
    #[arg(long)]
    pub quick: bool,
    /// Also write the report as JSON.
    #[arg(long, value_name = "REPORT.json")]
    pub json: Option<PathBuf>,
    /// Also write the Markdown tables to this file.
    #[arg(long, value_name = "REPORT.md")]
    pub markdown: Option<PathBuf>,
    /// Largest tile, WxH or N for NxN pixels, or auto, as for `render`.
    #[arg(long, default_value = "auto", value_name = "WxH")]
    pub tile: String,
    /// Every case's kernel: auto (each scene's own choice), always or never,
    /// as `render --specialize`; to compare the generic kernel.
    #[arg(long, value_name = "WHEN")]
    pub specialize: Option<String>,
}

impl Cli {
    fn instance_options(&self) -> InstanceOptions {
        InstanceOptions {
            validate: self.validate,
        }
    }

    fn selector(&self) -> DeviceSelector {
        self.device
            .as_deref()
            .map_or(DeviceSelector::Best, DeviceSelector::parse)
    }

    /// Runs the command; the returned `Instance` is checked for validation
    /// errors once every device object is gone.
    pub fn run(&self) -> anyhow::Result<()> {
        let instance = match &self.command {
            Command::Render(args) => {
                signals::install()?;
                self.render(args)?
            }
            Command::Batch(args) => {
                signals::install()?;
                // Checks the validation of each of its sessions itself.
                batch::run(self, args)?;
                None
            }
            Command::Devices(args) => Some(devices::run(self, args)?),
            Command::Watch(args) => Some(watch::run(self, args)?),
            Command::Bench(args) => Some(self.bench(args)?),
            Command::Check(args) if args.executables => Some(self.executables(args)?),
            Command::Check(args) => return check(args),
            Command::Inspect(args) => {
                let inspection = vkmarch::output::inspect(&args.file)?;
                return print_out(&inspection.report);
            }
            Command::Compare(args) => return compare(args),
        };
        // Read after the instance is gone: leaks are reported as it is destroyed.
        let log = instance.as_ref().map(|instance| instance.validation_log());
        drop(instance);
        let errors = log.map_or(0, |log| log.errors());
        if errors > 0 {
            bail!("the Vulkan validation layer reported {errors} error(s)");
        }
        Ok(())
    }

    fn new_session(&self, options: RenderOptions) -> anyhow::Result<Session> {
        Session::new(&self.instance_options(), &self.selector(), options)
            .context("cannot start Vulkan")
    }

    /// Plans, then renders in a new session unless the plan is empty.
    fn render(&self, args: &RenderArgs) -> anyhow::Result<Option<std::sync::Arc<Instance>>> {
        let plan = plan_render(args, |name| std::env::var(name).ok())?;
        plan.remove_stale_temporaries();
        let progress = Progress::new(self.quiet, plan.frame_count(), plan.range.is_some())?;
        for note in &plan.notes {
            progress.note(note);
        }
        if plan.is_empty() {
            progress.note(&plan.nothing_to_do());
            return Ok(None);
        }
        let mut session = self.new_session(plan.options.clone())?;
        execute(&mut session, &plan, progress).map_err(|failed| failed.error)?;
        Ok(Some(session.instance))
    }

    fn bench(&self, args: &BenchArgs) -> anyhow::Result<std::sync::Arc<Instance>> {
        let mut options = if args.quick {
            BenchOptions::quick()
        } else {
            BenchOptions {
                runs: args.runs as usize,
                cpu_runs: args.cpu_runs,
                gl_peer: !args.no_gl_peer,
                ..BenchOptions::full()
            }
        };
        options.only.clone_from(&args.case);
        options.specialize = choice::<Specialize>("--specialize", args.specialize.as_deref())?;
        for (flag, path) in [("--json", &args.json), ("--markdown", &args.markdown)] {
            if let Some(path) = path {
                vkmarch::output::check_output_path(path).context(flag)?;
            }
        }
        let render_options = RenderOptions {
            tile: parse_tile(&args.tile)?,
            ..RenderOptions::default()
        };
        let mut session = Session::new(&self.instance_options(), &self.selector(), render_options)
            .context("cannot start Vulkan")?;
        let report = bench::run(&mut session, &options).context("benchmark")?;
        let markdown = report.markdown();
        print_out(&markdown)?;
        if let Some(path) = &args.json {
            let json = serde_json::to_vec_pretty(&report)?;
            vkmarch::output::StagedFile::write(path, &json)?.commit()?;
        }
        if let Some(path) = &args.markdown {
            vkmarch::output::StagedFile::write(path, markdown.as_bytes())?.commit()?;
        }
        Ok(session.instance)
    }
}

impl Cli {
    fn executables(&self, args: &CheckArgs) -> anyhow::Result<std::sync::Arc<Instance>> {
        let scene = Scene::load(&args.scene)?;
        let options = RenderOptions {
            capture_executables: true,
            ..RenderOptions::default()
        };
        let mut session = Session::new(&self.instance_options(), &self.selector(), options)
            .context("cannot start Vulkan")?;
        let executables = session
            .renderer
            .executables(&scene, &AovSet::defaults_for(&scene))
            .with_context(|| format!("building the kernel for {}", args.scene.display()))?;
        let mut out = String::new();
        outln!(
            out,
            "{}: {} executable(s) on {}",
            args.scene.display(),
            executables.len(),
            session.renderer.device().info().name
        );
        for (index, executable) in executables.iter().enumerate() {
            outln!(
                out,
                "executable {index}: {} ({}), subgroup size {}",
                executable.name,
                executable.description,
                executable.subgroup_size
            );
            for statistic in &executable.statistics {
                outln!(
                    out,
                    "  statistic {}: {} ({})",
                    statistic.name,
                    statistic.value,
                    statistic.description
                );
            }
            for representation in &executable.representations {
                outln!(
                    out,
                    "  representation {} ({}), {} lines:",
                    representation.name,
                    representation.description,
                    representation.text.lines().count()
                );
                for line in representation.text.lines() {
                    outln!(out, "    {line}");
                }
            }
        }
        print_out(&out)?;
        drop(session.renderer);
        Ok(session.instance)
    }
}

fn check(args: &CheckArgs) -> anyhow::Result<()> {
    let scene = Scene::load(&args.scene)?;
    let started = std::time::Instant::now();
    // SPIR-V written out is for reading: it names things and cites the lines
    // of the WGSL that `--emit-wgsl` prints.
    let options = vkmarch::shader::CompileOptions {
        debug_info: args
            .emit_spirv
            .as_ref()
            .map(|_| vkmarch::shader::debug_file_name(scene.source_name())),
    };
    let kernel = vkmarch::shader::compile_with(&vkmarch::assembly::segments(&scene), &options)
        .with_context(|| format!("compiling the kernel for {}", args.scene.display()))?;
    let compile_ms = started.elapsed().as_secs_f64() * 1e3;
    if let Some(path) = &args.emit_spirv {
        let bytes: Vec<u8> = kernel
            .words()
            .iter()
            .flat_map(|w| w.to_le_bytes())
            .collect();
        vkmarch::output::check_output_path(path).context("--emit-spirv")?;
        let folders =
            vkmarch::output::OutputFolders::create([path.as_path()]).context("--emit-spirv")?;
        vkmarch::output::StagedFile::write(path, &bytes)?.commit()?;
        folders.keep();
    }
    let mut out = String::new();
    if args.emit_wgsl {
        return print_out(&vkmarch::shader::source(&vkmarch::assembly::segments(
            &scene,
        )));
    }
    let compiled = scene.compiled();
    outln!(out, "{}: ok", args.scene.display());
    outln!(out, "  nodes: {}", scene.file().object.count());
    outln!(out, "  objects: {}", compiled.objects.join(", "));
    outln!(
        out,
        "  parameter slots: {} of {}",
        compiled.params.len(),
        vkmarch::sdf::compile::MAX_PARAM_SLOTS
    );
    outln!(
        out,
        "  lipschitz bound: {} (compiler: {})",
        scene.lipschitz(),
        compiled.lipschitz
    );
    outln!(out, "  step multiplier: {}", scene.step_multiplier());
    let render = &scene.file().render;
    match render.tracer {
        Tracer::Exact => outln!(out, "  tracer: exact"),
        Tracer::Enhanced => outln!(
            out,
            "  tracer: enhanced, over-relaxation {}, hit threshold max({}, {} * t)",
            render.over_relaxation,
            render.hit_epsilon,
            scene.hit_cone()
        ),
    }
    if render.tracer == Tracer::Enhanced {
        match scene.march_bound() {
            Some((centre, radius)) => outln!(
                out,
                "  bounding sphere: centre ({}, {}, {}), radius {radius}",
                centre.x,
                centre.y,
                centre.z
            ),
            None => outln!(out, "  bounding sphere: none (the field is not bounded)"),
        }
    }
    outln!(
        out,
        "  kernel compiled by naga in {compile_ms:.1} ms: {} SPIR-V words",
        kernel.words().len()
    );
    print_out(&out)
}

/// `auto` (the renderer picks by device) or a `TileSize`.
fn parse_tile(text: &str) -> anyhow::Result<Option<TileSize>> {
    if text.trim() == "auto" {
        return Ok(None);
    }
    text.parse()
        .map(Some)
        .map_err(|err| anyhow!("--tile: {err}"))
}

/// `X0,Y0,X1,Y1` as a tile; the request checks it against the image.
fn parse_region(text: &str) -> anyhow::Result<Tile> {
    let numbers: Vec<u32> = text
        .split(',')
        .map(|n| n.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            anyhow::anyhow!("--region: expected X0,Y0,X1,Y1 in whole pixels, got {text:?}")
        })?;
    let [x0, y0, x1, y1] = numbers[..] else {
        bail!("--region: expected four numbers X0,Y0,X1,Y1, got {text:?}");
    };
    if x1 <= x0 || y1 <= y0 {
        bail!("--region: X1 and Y1 must be greater than X0 and Y0, got {text:?}");
    }
    Ok(Tile {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    })
}

/// One of a `ValueEnum`'s names, with an error on one line that lists them.
fn choice<T: clap::ValueEnum>(flag: &str, value: Option<&str>) -> anyhow::Result<Option<T>> {
    let Some(value) = value else {
        return Ok(None);
    };
    T::from_str(value, false).map(Some).map_err(|_| {
        let names: Vec<String> = T::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value().map(|p| p.get_name().to_owned()))
            .collect();
        anyhow::anyhow!(
            "{flag}: unknown value {value:?}; expected one of {}",
            names.join(", ")
        )
    })
}

fn render_request(args: &RenderArgs) -> anyhow::Result<RenderRequest> {
    let overrides = args
        .set
        .iter()
        .map(|text| {
            text.parse::<vkmarch::scene::overrides::Override>()
                .map_err(|err| anyhow::anyhow!("--set {text}: {err}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let scene = Scene::load(&args.scene)?.with_overrides(&overrides)?;
    let scene = scene
        .with_resolution(args.width, args.height)
        .map_err(|err| {
            let flag = if err.key.last().is_some_and(|k| k == "height") {
                "--height"
            } else {
                "--width"
            };
            anyhow::anyhow!("{flag}: {}", err.message)
        })?;
    let filter = choice::<Filter>("--filter", args.filter.as_deref())?;
    let tone_map = choice::<ToneMap>("--tone-map", args.tone_map.as_deref())?;
    let scene = scene
        .with_sampling(args.spp, filter)
        .map_err(|err| anyhow::anyhow!("--spp: {}", err.message))?
        .with_png_settings(args.exposure, tone_map)
        .map_err(|err| anyhow::anyhow!("--exposure: {}", err.message))?
        .with_misses(args.transparent_background.then_some(true), args.miss_depth)
        .map_err(|err| anyhow::anyhow!("--miss-depth: {}", err.message))?
        .with_specialize(choice::<Specialize>(
            "--specialize",
            args.specialize.as_deref(),
        )?);
    let tracer = choice::<Tracer>("--tracer", args.tracer.as_deref())?;
    let scene = scene
        .with_tracer(tracer, args.over_relaxation, args.pixel_cone)
        .map_err(|err| {
            let flag = if err.key.last().is_some_and(|k| k == "pixel_cone") {
                "--pixel-cone"
            } else {
                "--over-relaxation"
            };
            anyhow::anyhow!("{flag}: {}", err.message)
        })?;
    let aovs = match &args.aov {
        Some(list) => AovSet::parse_list(list, &AovSet::defaults_for(&scene)).context("--aov")?,
        None => AovSet::defaults_for(&scene),
    };
    let png_views = args
        .png_aov
        .iter()
        .filter(|name| !name.trim().is_empty())
        .map(|name| vkmarch::output::views::parse_view(name.trim()))
        .collect::<Result<Vec<_>, _>>()
        .context("--png-aov")?;
    let heatmap_range = match &args.heatmap_range {
        Some(text) => text.parse().context("--heatmap-range")?,
        None => vkmarch::output::HeatmapRange::Auto,
    };
    Ok(RenderRequest {
        scene,
        aovs,
        exr: args.output.clone(),
        png: args.png.clone(),
        png_views,
        png_legend: args.png_legend,
        heatmap_range,
        stats: args.stats.clone(),
        exr_format: ExrFormat {
            compression: choice::<ExrCompression>(
                "--exr-compression",
                args.exr_compression.as_deref(),
            )?
            .unwrap_or_default(),
            half: args
                .half
                .iter()
                .filter(|name| !name.trim().is_empty())
                .map(|name| name.trim().parse::<Aov>())
                .collect::<Result<Vec<_>, _>>()
                .context("--half")?,
        },
        split_aovs: args.split_aovs,
        contact_sheet: args.contact_sheet.clone(),
        region: args.region.as_deref().map(parse_region).transpose()?,
        frame: None,
    })
}

/// A render with every input checked and every request built, before any
/// GPU work: the frames (or the still) this process renders.
pub struct RenderPlan {
    pub scene: PathBuf,
    pub options: RenderOptions,
    /// The whole `--frames` range, for a sequence.
    pub range: Option<FrameRange>,
    pub fps: f32,
    pub shard: Option<Shard>,
    /// What to render, in order; a still is one request whose frame number
    /// means nothing.
    pub frames: Vec<FrameRequest>,
    /// Frames (or the still) of this shard left out by `--skip-existing`.
    pub skipped: usize,
    /// With `--skip-existing`, why each frame to render is rendered: its
    /// number and what is missing, unreadable or different.
    pub stale: Vec<(u32, vkmarch::job::Stale)>,
    /// What the progress output should say before rendering (AOVs a
    /// `--kernel` does not write).
    pub notes: Vec<String>,
    /// Every output of this shard's frames, skipped ones included.
    outputs: Vec<PathBuf>,
}

impl RenderPlan {
    /// Removes the temporaries that killed runs left beside this plan's
    /// outputs, skipped frames' included, so a rerun leaves a clean folder:
    /// the first thing executing a plan does, empty or not; planning itself
    /// touches no file.
    pub fn remove_stale_temporaries(&self) {
        vkmarch::output::remove_stale_temporaries(self.outputs.iter().map(PathBuf::as_path));
    }

    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// What `--skip-existing` found, for the progress output: how many
    /// frames are skipped and how many rendered again and why, the first
    /// of each reason named.
    pub fn skip_summary(&self) -> Option<String> {
        if self.stale.is_empty() {
            return None;
        }
        let frame = |f: u32| match self.range {
            Some(_) => format!("frame {f}: "),
            None => String::new(),
        };
        let mut parts = Vec::new();
        for (kind, what) in [
            ("missing", "with an output missing"),
            (
                "unreadable",
                "with an output that cannot be trusted (torn or foreign)",
            ),
            (
                "differs",
                "rendered from another scene or with other settings",
            ),
        ] {
            let of_kind: Vec<_> = self
                .stale
                .iter()
                .filter(|(_, stale)| {
                    kind == match stale {
                        vkmarch::job::Stale::Missing(_) => "missing",
                        vkmarch::job::Stale::Unreadable(_) => "unreadable",
                        vkmarch::job::Stale::Differs(_) => "differs",
                    }
                })
                .collect();
            if let Some((f, first)) = of_kind.first() {
                let first_of = if of_kind.len() > 1 { "first " } else { "" };
                parts.push(format!(
                    "{} {what} ({first_of}{}{first})",
                    of_kind.len(),
                    frame(*f)
                ));
            }
        }
        Some(format!(
            "--skip-existing: skipped {} up to date, re-rendering {}: {}",
            self.skipped,
            self.stale.len(),
            parts.join("; ")
        ))
    }

    /// Frames rendered again although every output existed: torn, foreign
    /// or rendered with other settings.
    pub fn rendered_again(&self) -> usize {
        self.stale
            .iter()
            .filter(|(_, s)| !matches!(s, vkmarch::job::Stale::Missing(_)))
            .count()
    }

    /// Why an empty plan renders nothing.
    pub fn nothing_to_do(&self) -> String {
        let what = match self.range {
            Some(range) => format!("frames {range}"),
            None => "the still".to_owned(),
        };
        if self.skipped > 0 {
            return format!(
                "nothing to render: every output of {} ({what}) exists and records this scene and these settings; skipped {}",
                self.scene.display(),
                self.skipped
            );
        }
        let shard = self
            .shard
            .map_or_else(String::new, |s| format!("shard {s} "));
        format!("nothing to render: {shard}has none of {what}")
    }
}

/// Turns `render`'s arguments into a plan; `env` reads the environment for
/// `--shard auto`.
pub fn plan_render(
    args: &RenderArgs,
    env: impl Fn(&str) -> Option<String>,
) -> anyhow::Result<RenderPlan> {
    if args.time.is_some() && args.frames.is_some() {
        bail!("--time: cannot be used with --frames, which sets each frame's time from --fps");
    }
    if args.fps.is_some() && args.frames.is_none() {
        bail!("--fps: only applies to a sequence; add --frames");
    }
    for (flag, given) in [
        ("--kernel", args.kernel.is_some()),
        ("--spirv", args.spirv.is_some()),
    ] {
        if args.skip_existing && given {
            // The files record the scene and settings, not the kernel's
            // code, so a frame of an edited kernel would pass for up to date.
            bail!("--skip-existing: cannot be used with {flag}, whose edits the existing files do not record");
        }
    }
    let range = args
        .frames
        .as_deref()
        .map(|text| {
            text.parse::<FrameRange>()
                .map_err(|err| anyhow!("--frames: {err}"))
        })
        .transpose()?;
    let spec = args
        .shard
        .as_deref()
        .map(|text| {
            text.parse::<ShardSpec>()
                .map_err(|err| anyhow!("--shard: {err}"))
        })
        .transpose()?;
    if args.shard_count.is_some() && spec != Some(ShardSpec::Auto) {
        bail!("--shard-count: only applies to --shard auto; --shard I/N names its count");
    }
    let shard = spec
        .map(|spec| {
            spec.resolve(env, args.shard_count)
                .map_err(|err| anyhow!("--shard: {err}"))
        })
        .transpose()?;
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!(
            "--timeout: must be a positive number of seconds, got {}",
            args.timeout
        );
    }
    // Past Duration's range (about 5.8e11 years) from_secs_f64 would panic.
    let timeout = Duration::try_from_secs_f64(args.timeout).map_err(|_| {
        anyhow!(
            "--timeout: {:?} seconds is more than any wait can be",
            args.timeout
        )
    })?;
    let device_memory_limit = args
        .max_device_memory
        .map(|mib| {
            if mib.is_finite() && mib > 0.0 && mib <= (1u64 << 40) as f64 {
                Ok((mib * 1024.0 * 1024.0) as u64)
            } else {
                Err(anyhow!(
                    "--max-device-memory: must be a positive number of MiB, got {mib}"
                ))
            }
        })
        .transpose()?;
    let mut options = RenderOptions {
        tile: parse_tile(&args.tile)?,
        timeout,
        device_memory_limit,
        debug_info: args.debug_info,
        ..RenderOptions::default()
    };
    let mut request = render_request(args)?;
    let mut notes = Vec::new();
    if let Some((kernel, note)) =
        user_kernel(args.kernel.as_deref(), args.spirv.as_deref(), &mut request)?
    {
        notes.extend(note);
        options.kernel = Some(kernel);
    }
    if let Some(time) = args.time {
        if !time.is_finite() {
            bail!("--time: must be a finite number of seconds, got {time}");
        }
        request.scene = request.scene.at_time(time)?;
    }
    let fps = args.fps.unwrap_or(sequence::DEFAULT_FPS);
    let all = match range {
        Some(range) => sequence::frame_requests(&request, range, fps)?,
        None => {
            request.check()?;
            vec![FrameRequest { frame: 0, request }]
        }
    };
    let mine = match shard {
        Some(shard) => shard.select(all),
        None => all,
    };
    // Before anything is skipped, so that the execution stage also clears
    // the temporaries killed runs left of frames that are whole by now.
    let outputs: Vec<PathBuf> = mine
        .iter()
        .flat_map(|frame| frame.request.output_paths())
        .collect();
    // A frame is skipped only when its files record this scene and these
    // settings (see `RenderRequest::up_to_date`); any other is rendered
    // again, whole, and the reason kept for the progress output.
    let (mut frames, mut skipped, mut stale) = (Vec::new(), 0, Vec::new());
    for frame in mine {
        if !args.skip_existing {
            frames.push(frame);
            continue;
        }
        match frame.request.up_to_date() {
            Ok(()) => skipped += 1,
            // Nothing of it there yet: a new frame, not one rendered again.
            Err(vkmarch::job::Stale::Missing(_))
                if !frame.request.output_paths().iter().any(|p| p.exists()) =>
            {
                frames.push(frame);
            }
            Err(why) => {
                stale.push((frame.frame, why));
                frames.push(frame);
            }
        }
    }
    Ok(RenderPlan {
        scene: args.scene.clone(),
        options,
        range,
        fps,
        shard,
        frames,
        skipped,
        stale,
        outputs,
        notes,
    })
}

/// Reads `--kernel`'s (WGSL) or `--spirv`'s file, if either is given,
/// compiles it for `request`'s scene and checks its interface before any
/// device is touched, and narrows the request to the AOVs it writes;
/// returns the kernel and, if it left AOVs out, a note saying which.
pub(crate) fn user_kernel(
    wgsl: Option<&std::path::Path>,
    spirv: Option<&std::path::Path>,
    request: &mut RenderRequest,
) -> anyhow::Result<Option<(vkmarch::render::UserKernel, Option<String>)>> {
    use vkmarch::render::UserKernel;
    let (flag, kernel) = match (wgsl, spirv) {
        (None, None) => return Ok(None),
        (Some(path), None) => (
            "--kernel",
            UserKernel::read(path)
                .with_context(|| format!("--kernel: cannot read {}", path.display()))?,
        ),
        (None, Some(path)) => (
            "--spirv",
            UserKernel::read_spirv(path)
                .with_context(|| format!("--spirv: cannot read {}", path.display()))?,
        ),
        (Some(_), Some(_)) => bail!("--spirv: cannot be used with --kernel; give one kernel"),
    };
    let compiled = kernel
        .compile(&request.scene, &vkmarch::shader::CompileOptions::default())
        .map_err(|err| anyhow!("{flag}: {err}"))?;
    vkmarch::render::check_interface(&compiled, &kernel.path).map_err(|err| anyhow!("{err}"))?;
    let written = vkmarch::render::written_aovs(&compiled, &request.aovs);
    let dropped: Vec<&str> = request
        .aovs
        .iter()
        .filter(|aov| !written.contains(*aov))
        .map(|aov| aov.name())
        .collect();
    if written.is_empty() {
        bail!(
            "{}: writes none of the AOVs asked for ({})",
            kernel.path,
            dropped.join(", ")
        );
    }
    let note = (!dropped.is_empty()).then(|| {
        format!(
            "{} does not write {}: left out of the output",
            kernel.path,
            dropped.join(", ")
        )
    });
    request.aovs = written;
    // A user kernel is never specialised; the files' metadata says so.
    request.scene = request
        .scene
        .clone()
        .with_specialize(Some(Specialize::Never));
    Ok(Some((kernel, note)))
}

fn compare(args: &CompareArgs) -> anyhow::Result<()> {
    if !(0.0..=1.0).contains(&args.steps_share) {
        bail!(
            "--steps-share: must be between 0 and 1, got {}",
            args.steps_share
        );
    }
    if !(args.beauty.is_finite() && args.beauty >= 0.0) {
        bail!(
            "--beauty: must be a finite difference of at least 0, got {}",
            args.beauty
        );
    }
    let tolerance = vkmarch::compare::Tolerance {
        steps_share: args.steps_share,
        beauty: args.beauty,
    };
    let agreement = vkmarch::compare::file_agreement(&args.first, &args.second, &tolerance)?;
    println!(
        "{} pixels: step counts differ on {} ({:.3}%, at most {:.3}% allowed); where rays agree, \
         the beauty differs by at most {:.3e} ({} pixel(s) over {:.0e})",
        agreement.pixels,
        agreement.steps_differ,
        100.0 * agreement.steps_share(),
        100.0 * tolerance.steps_share,
        agreement.beauty_max,
        agreement.beauty_over,
        tolerance.beauty,
    );
    if !agreement.within(&tolerance) {
        bail!(
            "{} and {} differ by more than the tolerance",
            args.first.display(),
            args.second.display()
        );
    }
    Ok(())
}

/// What executing a plan did, as far as it got.
#[derive(Debug, Default)]
pub struct Outcome {
    pub rendered: usize,
    pub gpu_ms: f64,
    pub wall: Duration,
    /// Every file written.
    pub outputs: Vec<PathBuf>,
}

/// A plan that failed part way, with what it had finished.
pub struct Failed {
    pub outcome: Outcome,
    pub error: anyhow::Error,
}

/// Renders `plan` in `session`, reporting through `progress`: the tiles and
/// frames, then a line of totals and the diagnostics of the frame with the
/// most advice. An interrupted render's error says how many frames were
/// finished; they stay written.
pub fn execute(
    session: &mut Session,
    plan: &RenderPlan,
    mut progress: Progress,
) -> Result<Outcome, Failed> {
    let started = Instant::now();
    if let Some(summary) = plan.skip_summary() {
        progress.note(&summary);
    }
    let mut outcome = Outcome::default();
    let mut device = String::new();
    // The frame whose diagnostics ask for the most changes, to print at the end.
    let mut worst: Option<(u32, vkmarch::diagnostics::Diagnostics)> = None;
    let result = if plan.range.is_some() {
        sequence::render(
            session,
            &plan.frames,
            &mut |done, total| progress.tile(done, total),
            |done, frame, stats| {
                if worst
                    .as_ref()
                    .is_none_or(|(_, d)| stats.diagnostics.advice.len() > d.advice.len())
                {
                    worst = Some((frame.frame, stats.diagnostics.clone()));
                }
                outcome.rendered = done;
                outcome.gpu_ms += stats.gpu_ms.unwrap_or(0.0);
                outcome.outputs.extend(frame.request.output_paths());
                device.clone_from(&stats.device);
                progress.frame(done);
            },
        )
    } else {
        let request = &plan.frames[0].request;
        session
            .render_to_files_with(request, &mut |done, total| progress.tile(done, total))
            .map(|stats| {
                outcome.rendered = 1;
                outcome.gpu_ms = stats.gpu_ms.unwrap_or(0.0);
                outcome.outputs = request.output_paths();
                let gpu = stats
                    .gpu_ms
                    .map_or_else(String::new, |ms| format!(", GPU {}", millis(ms)));
                progress.finish();
                progress.note(&format!(
                    "rendered {}x{} on {} in {}{gpu}: {}",
                    stats.width,
                    stats.height,
                    stats.device,
                    millis(stats.total_ms),
                    stats.outputs.join(", ")
                ));
                for line in stats.diagnostics.lines() {
                    progress.note(&line);
                }
            })
    };
    progress.finish();
    outcome.wall = started.elapsed();
    if let Err(err) = result {
        let interrupted = vkmarch::interrupt::requested();
        let mut error =
            anyhow::Error::new(err).context(format!("rendering {}", plan.scene.display()));
        if interrupted {
            let signal = signals::received().unwrap_or("a stop request");
            error = error.context(format!(
                "interrupted by {signal}: {} of {} frame(s) finished and written, the frame in flight discarded",
                outcome.rendered,
                plan.frames.len()
            ));
        }
        return Err(Failed { outcome, error });
    }
    if plan.range.is_some() {
        progress.note(&sequence_totals(plan, &outcome, &device));
        if let Some((frame, diagnostics)) = worst {
            let which = if diagnostics.advice.is_empty() {
                "first frame; no frame needs changes"
            } else {
                "the frame with the most advice"
            };
            progress.note(&format!("frame {frame} ({which}):"));
            for line in diagnostics.lines() {
                progress.note(&line);
            }
        }
    }
    Ok(outcome)
}

/// The line of totals after a sequence.
fn sequence_totals(plan: &RenderPlan, outcome: &Outcome, device: &str) -> String {
    let (Some(first), Some(last)) = (plan.frames.first(), plan.frames.last()) else {
        return plan.nothing_to_do();
    };
    let total = outcome.rendered;
    let outputs = if total == 1 {
        first.request.output_paths()[0].display().to_string()
    } else {
        format!(
            "{} .. {}",
            first.request.output_paths()[0].display(),
            last.request.output_paths()[0].display()
        )
    };
    let shard = plan
        .shard
        .map_or_else(String::new, |s| format!(", shard {s}"));
    let skipped = match (plan.skipped, plan.rendered_again()) {
        (0, 0) => String::new(),
        (skipped, 0) => format!(", skipped {skipped} existing"),
        (skipped, again) => format!(", skipped {skipped} existing, {again} rendered again"),
    };
    format!(
        "rendered {total} frame{} ({}..={} at {} fps{shard}{skipped}) of {}x{} on {device} in {} ({}GPU {} in all): {outputs}",
        if total == 1 { "" } else { "s" },
        first.frame,
        last.frame,
        plan.fps,
        first.request.scene.width(),
        first.request.scene.height(),
        vkmarch::progress::duration(outcome.wall),
        vkmarch::progress::rate(total as f64, outcome.wall, "frame")
            .map_or_else(String::new, |rate| format!("{rate}, ")),
        millis(outcome.gpu_ms),
    )
}

/// Milliseconds as a summary line reads them: "850 ms", "36.4 s".
pub(crate) fn millis(ms: f64) -> String {
    let ms = if ms.is_finite() { ms.max(0.0) } else { 0.0 };
    vkmarch::progress::duration(Duration::from_secs_f64(ms / 1e3))
}

/// The flags that change what a device error is about, which the library's
/// messages describe in its own terms (tiles, timeout, the memory limit).
pub fn flag_hint(err: &anyhow::Error) -> Option<&'static str> {
    use vkmarch::render::RenderError;
    use vkmarch::vk::VkError;
    // Transparent wrappers hide the device error from `chain`: unwrap them.
    fn device_error(error: &vkmarch::Error) -> Option<&VkError> {
        match error {
            vkmarch::Error::Vulkan(vk) | vkmarch::Error::Render(RenderError::Vulkan(vk)) => {
                Some(vk)
            }
            vkmarch::Error::Frame { source, .. } => device_error(source),
            _ => None,
        }
    }
    err.chain().find_map(|cause| {
        let vk = cause
            .downcast_ref::<VkError>()
            .or_else(|| match cause.downcast_ref::<RenderError>() {
                Some(RenderError::Vulkan(vk)) => Some(vk),
                _ => None,
            })
            .or_else(|| {
                cause
                    .downcast_ref::<vkmarch::Error>()
                    .and_then(device_error)
            })?;
        Some(match vk {
            VkError::NoValidationLayer => "validation is on through --validate or VKMARCH_VALIDATE",
            VkError::Timeout { .. } => "smaller tiles: --tile; a longer timeout: --timeout",
            VkError::OutOfMemory { limit: Some(_), .. } => {
                "smaller tiles: --tile; fewer AOVs: --aov; the limit: --max-device-memory"
            }
            VkError::OutOfMemory { limit: None, .. } => "smaller tiles: --tile; fewer AOVs: --aov",
            VkError::Unsupported(message) if message.contains("smaller tiles") => "--tile",
            _ => return None,
        })
    })
}
