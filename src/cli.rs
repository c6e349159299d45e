//! The command line: clap definitions, the step from raw arguments to a
//! validated `RenderRequest` (or one per frame of a sequence), and the
//! progress report of a sequence. Errors name the flag at fault.

use std::io::IsTerminal as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use vkmarch::bench::{self, BenchOptions};
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::{RenderRequest, Session};
use vkmarch::output::{ExrCompression, ExrFormat};
use vkmarch::render::{RenderOptions, Tile, TileSize};
use vkmarch::scene::{Filter, Scene, ToneMap};
use vkmarch::sequence::{self, FrameRange, FrameRequest};
use vkmarch::vk::{DeviceSelector, Instance, InstanceOptions};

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
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a scene to EXR (and optionally PNG).
    Render(Box<RenderArgs>),
    /// List Vulkan devices with their type, driver and API version.
    Devices,
    /// Benchmark the tutorial's displaced stage against the CPU reference.
    Bench(BenchArgs),
    /// Parse a scene and compile its kernel, without a GPU.
    Check(CheckArgs),
    /// Describe an EXR: parts, channels and value ranges; for a vkmarch
    /// file, its settings and the diagnostics summary.
    Inspect(InspectArgs),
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
    /// Write the kernel's SPIR-V, as the driver receives it, to this file.
    #[arg(long, value_name = "KERNEL.spv")]
    pub emit_spirv: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Output EXR file.
    #[arg(short, long, value_name = "OUT.exr")]
    pub output: PathBuf,
    /// Also write the beauty as an 8-bit PNG.
    #[arg(long, value_name = "OUT.png")]
    pub png: Option<PathBuf>,
    /// PNG views of AOVs, written as <base>.<aov>.png: steps (a Turbo heatmap),
    /// normal, depth, termination.
    #[arg(long, value_name = "AOV,...", value_delimiter = ',')]
    pub png_aov: Vec<String>,
    /// Override the scene's width in pixels.
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the scene's height in pixels.
    #[arg(long)]
    pub height: Option<u32>,
    /// AOVs to write, comma-separated; `default` is the usual set, `all` every AOV.
    #[arg(long, value_name = "AOV,...")]
    pub aov: Option<String>,
    /// Write render statistics as JSON.
    #[arg(long, value_name = "STATS.json")]
    pub stats: Option<PathBuf>,
    /// Render the frames A..B (B excluded), A..=B or N of the animation,
    /// frame f at f/fps seconds; each run of # in an output file name
    /// becomes the zero-padded frame number (out_####.exr -> out_0007.exr).
    #[arg(long, value_name = "A..B")]
    pub frames: Option<String>,
    /// Frames per second of --frames [default: 24].
    #[arg(long, value_name = "FPS", allow_negative_numbers = true)]
    pub fps: Option<f32>,
    /// Render a still this many seconds into the animation.
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub time: Option<f32>,
    /// Largest tile, WxH or N for NxN pixels; each tile is one GPU dispatch.
    #[arg(long, default_value = "512", value_name = "WxH")]
    pub tile: String,
    /// Seconds one tile may run on the GPU before the render fails.
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    pub timeout: f64,
    /// Beauty samples per pixel (overrides render.spp).
    #[arg(long, value_name = "N")]
    pub spp: Option<u32>,
    /// How samples are weighted: box or gaussian (overrides render.filter).
    #[arg(long, value_name = "FILTER")]
    pub filter: Option<String>,
    /// PNG exposure in stops (overrides output.exposure); the EXR stays scene-linear.
    #[arg(long, value_name = "STOPS", allow_hyphen_values = true)]
    pub exposure: Option<f32>,
    /// EXR compression: none, rle, zips (the default), zip or piz.
    #[arg(long, value_name = "CODEC")]
    pub exr_compression: Option<String>,
    /// Store these AOVs as 16-bit half floats (beauty, normal); data stays float32.
    #[arg(long, value_name = "AOV,...", value_delimiter = ',')]
    pub half: Vec<String>,
    /// One EXR per AOV, <base>.<aov>.exr, instead of one holding them all.
    #[arg(long)]
    pub split_aovs: bool,
    /// Every AOV side by side in one labelled PNG.
    #[arg(long, value_name = "SHEET.png")]
    pub contact_sheet: Option<PathBuf>,
    /// Render only the pixels from (X0, Y0) up to, not including, (X1, Y1):
    /// an EXR whose data window is that region of the whole image.
    #[arg(long, value_name = "X0,Y0,X1,Y1")]
    pub region: Option<String>,
    /// The PNG's tone curve: none, reinhard or aces (overrides output.tone_map).
    #[arg(long, value_name = "CURVE")]
    pub tone_map: Option<String>,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[arg(long, default_value_t = 1920)]
    pub width: u32,
    #[arg(long, default_value_t = 1080)]
    pub height: u32,
    /// Timed runs (after the warm-up).
    #[arg(long, default_value_t = 7)]
    pub runs: usize,
    /// CPU reference runs; 0 skips the CPU baseline.
    #[arg(long, default_value_t = 3)]
    pub cpu_runs: usize,
    /// A tiny, seconds-long run that only checks the bench works.
    #[arg(long)]
    pub quick: bool,
    /// Also write the report as JSON.
    #[arg(long, value_name = "REPORT.json")]
    pub json: Option<PathBuf>,
    /// Largest tile, WxH or N for NxN pixels, as for `render`.
    #[arg(long, default_value = "512", value_name = "WxH")]
    pub tile: String,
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
            Command::Render(args) => self.render(args)?,
            Command::Devices => self.devices()?,
            Command::Bench(args) => self.bench(args)?,
            Command::Check(args) => return check(args),
            Command::Inspect(args) => {
                let inspection = vkmarch::output::inspect(&args.file)?;
                print!("{}", inspection.report);
                return Ok(());
            }
        };
        let errors = instance.validation_errors();
        if errors > 0 {
            bail!("the Vulkan validation layer reported {errors} error(s)");
        }
        Ok(())
    }

    fn render(&self, args: &RenderArgs) -> anyhow::Result<std::sync::Arc<Instance>> {
        if args.time.is_some() && args.frames.is_some() {
            bail!("--time: cannot be used with --frames, which sets each frame's time from --fps");
        }
        if args.fps.is_some() && args.frames.is_none() {
            bail!("--fps: only applies to a sequence; add --frames");
        }
        let range = args
            .frames
            .as_deref()
            .map(|text| {
                text.parse::<FrameRange>()
                    .map_err(|err| anyhow!("--frames: {err}"))
            })
            .transpose()?;
        let mut request = render_request(args)?;
        if let Some(time) = args.time {
            if !time.is_finite() {
                bail!("--time: must be a finite number of seconds, got {time}");
            }
            request.scene = request.scene.at_time(time)?;
        }
        let fps = args.fps.unwrap_or(sequence::DEFAULT_FPS);
        let frames = match range {
            Some(range) => Some(sequence::frame_requests(&request, range, fps)?),
            None => {
                request.check()?;
                None
            }
        };
        if !(args.timeout.is_finite() && args.timeout > 0.0) {
            bail!(
                "--timeout: must be a positive number of seconds, got {}",
                args.timeout
            );
        }
        let options = RenderOptions {
            tile: parse_tile(&args.tile)?,
            timeout: Duration::from_secs_f64(args.timeout),
        };
        let mut session = Session::new(&self.instance_options(), &self.selector(), options)
            .context("cannot start Vulkan")?;
        if let Some(frames) = frames {
            render_frames(&mut session, &frames, fps)
                .with_context(|| format!("rendering {}", args.scene.display()))?;
            return Ok(session.instance);
        }
        let stats = session
            .render_to_files(&request)
            .with_context(|| format!("rendering {}", args.scene.display()))?;
        let gpu = stats
            .gpu_ms
            .map_or_else(String::new, |ms| format!(", GPU {ms:.1} ms"));
        eprintln!(
            "vkmarch: rendered {}x{} on {} in {:.1} ms{gpu}: {}",
            stats.width,
            stats.height,
            stats.device,
            stats.total_ms,
            stats.outputs.join(", ")
        );
        for line in stats.diagnostics.lines() {
            eprintln!("vkmarch: {line}");
        }
        Ok(session.instance)
    }

    fn devices(&self) -> anyhow::Result<std::sync::Arc<Instance>> {
        let instance = Instance::new(&self.instance_options()).context("cannot start Vulkan")?;
        let devices = instance.devices().context("listing devices")?;
        if devices.is_empty() {
            bail!("no Vulkan device found; install a driver (apt-get install mesa-vulkan-drivers)");
        }
        for d in devices {
            let (major, minor, patch) = d.api_version;
            let compute = if d.compute_queue_family.is_some() {
                ""
            } else {
                " (no compute queue: unusable)"
            };
            println!(
                "{}: {} [{}] driver {} Vulkan {major}.{minor}.{patch}{compute}",
                d.index, d.name, d.kind, d.driver
            );
        }
        Ok(instance)
    }

    fn bench(&self, args: &BenchArgs) -> anyhow::Result<std::sync::Arc<Instance>> {
        let options = if args.quick {
            BenchOptions::quick()
        } else {
            BenchOptions {
                width: args.width,
                height: args.height,
                warmup: 2,
                runs: args.runs,
                cpu_runs: args.cpu_runs,
            }
        };
        if let Some(path) = &args.json {
            vkmarch::output::check_output_path(path).context("--json")?;
        }
        let render_options = RenderOptions {
            tile: parse_tile(&args.tile)?,
            ..RenderOptions::default()
        };
        let mut session = Session::new(&self.instance_options(), &self.selector(), render_options)
            .context("cannot start Vulkan")?;
        let report = bench::run(&mut session, &options).context("benchmark")?;
        print!("{}", report.markdown());
        if let Some(path) = &args.json {
            let json = serde_json::to_vec_pretty(&report)?;
            vkmarch::output::StagedFile::write(path, &json)?.commit()?;
        }
        Ok(session.instance)
    }
}

fn check(args: &CheckArgs) -> anyhow::Result<()> {
    let scene = Scene::load(&args.scene)?;
    let started = std::time::Instant::now();
    let kernel = scene
        .compile_kernel()
        .with_context(|| format!("compiling the kernel for {}", args.scene.display()))?;
    let compile_ms = started.elapsed().as_secs_f64() * 1e3;
    if let Some(path) = &args.emit_spirv {
        let bytes: Vec<u8> = kernel.words.iter().flat_map(|w| w.to_le_bytes()).collect();
        vkmarch::output::check_output_path(path).context("--emit-spirv")?;
        vkmarch::output::StagedFile::write(path, &bytes)?.commit()?;
    }
    if args.emit_wgsl {
        for segment in scene.kernel_segments() {
            println!("// ---- {} ----", segment.name);
            println!("{}", segment.text.trim_end());
        }
        return Ok(());
    }
    let compiled = &scene.compiled;
    println!("{}: ok", args.scene.display());
    println!("  nodes: {}", scene.file.object.count());
    println!("  objects: {}", compiled.objects.join(", "));
    println!(
        "  parameter slots: {} of {}",
        compiled.params.len(),
        vkmarch::sdf::compile::MAX_PARAM_SLOTS
    );
    println!(
        "  lipschitz bound: {} (compiler: {})",
        scene.lipschitz(),
        compiled.lipschitz
    );
    println!("  step multiplier: {}", scene.step_multiplier());
    println!(
        "  kernel compiled by naga in {compile_ms:.1} ms: {} SPIR-V words",
        kernel.words.len()
    );
    Ok(())
}

fn parse_tile(text: &str) -> anyhow::Result<TileSize> {
    text.parse().map_err(|err| anyhow!("--tile: {err}"))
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
    let scene = Scene::load(&args.scene)?;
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
        .map_err(|err| anyhow::anyhow!("--exposure: {}", err.message))?;
    let aovs = match &args.aov {
        Some(list) => AovSet::parse_list(list, &AovSet::defaults_for(&scene)).context("--aov")?,
        None => AovSet::defaults_for(&scene),
    };
    let png_views = args
        .png_aov
        .iter()
        .filter(|name| !name.trim().is_empty())
        .map(|name| name.trim().parse::<Aov>())
        .collect::<Result<Vec<_>, _>>()
        .context("--png-aov")?;
    Ok(RenderRequest {
        scene,
        aovs,
        exr: args.output.clone(),
        png: args.png.clone(),
        png_views,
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
    })
}

/// Renders a sequence, reporting progress on stderr: a bar on a terminal,
/// otherwise a line at most about once a second and after the last frame.
fn render_frames(session: &mut Session, frames: &[FrameRequest], fps: f32) -> anyhow::Result<()> {
    let total = frames.len();
    let started = Instant::now();
    let bar = if std::io::stderr().is_terminal() {
        let style = ProgressStyle::with_template("vkmarch: [{bar:30}] {pos}/{len} frames, {msg}")
            .context("progress bar template")?
            .progress_chars("=> ");
        Some(ProgressBar::new(total as u64).with_style(style))
    } else {
        None
    };
    let mut last_line = started;
    let mut gpu_ms = 0.0;
    let mut device = String::new();
    // The frame whose diagnostics ask for the most changes, to print at the end.
    let mut worst: Option<(u32, vkmarch::diagnostics::Diagnostics)> = None;
    sequence::render(session, frames, &mut |_, _| {}, |done, frame, stats| {
        if worst
            .as_ref()
            .is_none_or(|(_, d)| stats.diagnostics.advice.len() > d.advice.len())
        {
            worst = Some((frame.frame, stats.diagnostics.clone()));
        }
        gpu_ms += stats.gpu_ms.unwrap_or(0.0);
        device.clone_from(&stats.device);
        let elapsed = started.elapsed().as_secs_f64();
        let rate = done as f64 / elapsed.max(1e-9);
        let eta = (total - done) as f64 / rate;
        let progress = format!("{rate:.1} frames/s, ETA {eta:.0} s");
        match &bar {
            Some(bar) => {
                bar.set_message(progress);
                bar.set_position(done as u64);
            }
            None if done == total || last_line.elapsed() >= Duration::from_secs(1) => {
                last_line = Instant::now();
                eprintln!(
                    "vkmarch: frame {done}/{total} ({:.0}%) {progress}",
                    100.0 * done as f64 / total as f64
                );
            }
            None => {}
        }
    })?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
        return Ok(());
    };
    let seconds = started.elapsed().as_secs_f64();
    let outputs = if total == 1 {
        first.request.output_paths()[0].display().to_string()
    } else {
        format!(
            "{} .. {}",
            first.request.output_paths()[0].display(),
            last.request.output_paths()[0].display()
        )
    };
    eprintln!(
        "vkmarch: rendered {total} frame{} ({}..={} at {fps} fps) of {}x{} on {device} in {seconds:.1} s ({:.1} frames/s, GPU {gpu_ms:.1} ms in all): {outputs}",
        if total == 1 { "" } else { "s" },
        first.frame,
        last.frame,
        first.request.scene.width(),
        first.request.scene.height(),
        total as f64 / seconds.max(1e-9),
    );
    if let Some((frame, diagnostics)) = worst {
        let which = if diagnostics.advice.is_empty() {
            "first frame; no frame needs changes"
        } else {
            "the frame with the most advice"
        };
        eprintln!("vkmarch: frame {frame} ({which}):");
        for line in diagnostics.lines() {
            eprintln!("vkmarch: {line}");
        }
    }
    Ok(())
}
