//! The command line: clap definitions, and the step from raw arguments to a
//! validated `RenderRequest`. Errors name the flag at fault.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context as _};
use clap::{Parser, Subcommand};

use vkmarch::bench::{self, BenchOptions};
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::{RenderRequest, Session};
use vkmarch::render::RenderOptions;
use vkmarch::scene::{Filter, Scene, ToneMap};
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
    Render(RenderArgs),
    /// List Vulkan devices with their type, driver and API version.
    Devices,
    /// Benchmark the tutorial's displaced stage against the CPU reference.
    Bench(BenchArgs),
    /// Parse a scene and compile its kernel, without a GPU.
    Check(CheckArgs),
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scene file (TOML, or JSON for .json).
    pub scene: PathBuf,
    /// Print the whole generated kernel (WGSL) to stdout.
    #[arg(long)]
    pub emit_wgsl: bool,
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
    /// PNG views of AOVs (`steps`: a Turbo heatmap), written as <base>.<aov>.png.
    #[arg(long, value_name = "AOV,...", value_delimiter = ',')]
    pub png_aov: Vec<String>,
    /// Override the scene's width in pixels.
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the scene's height in pixels.
    #[arg(long)]
    pub height: Option<u32>,
    /// AOVs to write, comma-separated (default: all).
    #[arg(long, value_name = "AOV,...")]
    pub aov: Option<String>,
    /// Write render statistics as JSON.
    #[arg(long, value_name = "STATS.json")]
    pub stats: Option<PathBuf>,
    /// Largest tile side in pixels; each tile is one GPU dispatch.
    #[arg(long, default_value_t = 512, value_name = "PIXELS")]
    pub tile: u32,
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
    /// Largest tile side in pixels, as for `render`.
    #[arg(long, default_value_t = 512, value_name = "PIXELS")]
    pub tile: u32,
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
        };
        let errors = instance.validation_errors();
        if errors > 0 {
            bail!("the Vulkan validation layer reported {errors} error(s)");
        }
        Ok(())
    }

    fn render(&self, args: &RenderArgs) -> anyhow::Result<std::sync::Arc<Instance>> {
        let request = render_request(args)?;
        request.check()?;
        if !(args.timeout.is_finite() && args.timeout > 0.0) {
            bail!(
                "--timeout: must be a positive number of seconds, got {}",
                args.timeout
            );
        }
        let options = RenderOptions {
            tile_size: args.tile,
            timeout: Duration::from_secs_f64(args.timeout),
        };
        if options.tile_size == 0 {
            bail!("--tile: must be at least 1 pixel");
        }
        let mut session = Session::new(&self.instance_options(), &self.selector(), options)
            .context("cannot start Vulkan")?;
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
        if args.tile == 0 {
            bail!("--tile: must be at least 1 pixel");
        }
        let render_options = RenderOptions {
            tile_size: args.tile,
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
    scene
        .compile_kernel()
        .with_context(|| format!("compiling the kernel for {}", args.scene.display()))?;
    let compile_ms = started.elapsed().as_secs_f64() * 1e3;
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
    println!("  kernel compiled by naga in {compile_ms:.1} ms");
    Ok(())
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
        Some(list) => AovSet::parse_list(list).context("--aov")?,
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
    })
}
