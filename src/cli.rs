//! The command line: clap definitions, `render`'s flags parsed into the
//! library's `RenderJob` (which `vkmarch::plan` plans: one `RenderRequest`
//! per frame of this shard that still needs rendering) and executing a
//! plan in a `Session`, which `render` and `batch` share. Errors name the
//! flag at fault.

mod batch;
mod bench;
mod movie;
mod progress;
pub mod signals;

pub use progress::install_logger;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use clap::{Parser, Subcommand};

use bench::BenchOptions;
use vkmarch::film::AovSet;
use vkmarch::job::Session;
use vkmarch::job_field::{choose, Field, PlanError};
use vkmarch::plan::{self, RenderJob, RenderPlan};
use vkmarch::render::RenderOptions;
use vkmarch::scene::{Scene, Specialize, Tracer};
use vkmarch::sequence;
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
    Render(Box<RenderJob>),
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
    /// Also write a map of where they differ: the beauty's difference per
    /// pixel (or, without a beauty, the first layer's) as a heat map, its
    /// legend under it.
    #[arg(long, value_name = "OUT.png")]
    pub diff: Option<PathBuf>,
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
    /// The EXR file (flat or deep).
    pub file: PathBuf,
    /// Print this pixel's march from a deep march file (render --deep) as a
    /// table: each beauty sample's steps with t, the field's value and the
    /// running overshoot count; --png adds its march profile.
    #[arg(long, value_name = "X,Y", conflicts_with = "row")]
    pub pixel: Option<String>,
    /// Draw this row's march profile from a deep march file into --png: t
    /// (down) against x, each evaluation coloured by the field's value.
    #[arg(long, value_name = "Y", requires = "png")]
    pub row: Option<u32>,
    /// Where --pixel or --row writes its march profile.
    #[arg(long, value_name = "PROFILE.png")]
    pub png: Option<PathBuf>,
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
    /// Let the scene read only files inside its own folder, after symbolic
    /// links, as `render --confine`.
    #[arg(long)]
    pub confine: bool,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Only these cases, comma-separated: null, displaced-1080p, displaced-4k,
    /// fifty-blend, lit-spp1, lit-spp4, stress, tiled-16k, grid (1 to 4096
    /// objects, culled and in straight code).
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
    /// Also draw the grid case's GPU time against its object count, log-log.
    #[arg(long, value_name = "PLOT.png")]
    pub plot: Option<PathBuf>,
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
            Command::Inspect(args) => return inspect(args),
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
    fn render(&self, args: &RenderJob) -> anyhow::Result<Option<std::sync::Arc<Instance>>> {
        let plan = plan_render(args, |name| std::env::var(name).ok())?;
        plan.remove_stale_temporaries();
        let progress = Progress::new(self.quiet, plan.frame_count(), plan.range.is_some())?;
        for note in &plan.notes {
            progress.note(note);
        }
        if plan.movie.is_some() {
            movie::check_ffmpeg().context("--movie")?;
        }
        if plan.is_empty() {
            progress.note(&plan.nothing_to_do());
            if let Some(movie) = &plan.movie {
                movie::make(movie, self.quiet)?;
            }
            return Ok(None);
        }
        let mut session = self.new_session(plan.options.clone())?;
        execute(&mut session, &plan, progress).map_err(|failed| failed.error)?;
        if let Some(movie) = &plan.movie {
            movie::make(movie, self.quiet)?;
        }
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
        options.render_exe = std::env::current_exe().ok();
        options.specialize = choose::<Specialize>(Field::Specialize, args.specialize.as_deref())?;
        for (flag, path) in [
            ("--json", &args.json),
            ("--markdown", &args.markdown),
            ("--plot", &args.plot),
        ] {
            if let Some(path) = path {
                vkmarch::output::check_output_path(path).context(flag)?;
            }
        }
        let render_options = RenderOptions {
            tile: plan::tile(&args.tile)?,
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
        if let Some(path) = &args.plot {
            let grid = report
                .grid
                .as_ref()
                .context("--plot: the grid case did not run (add it to --case)")?;
            vkmarch::output::StagedFile::write(path, &grid.plot_png())?.commit()?;
        }
        Ok(session.instance)
    }
}

impl Cli {
    fn executables(&self, args: &CheckArgs) -> anyhow::Result<std::sync::Arc<Instance>> {
        let scene = Scene::load_reading(&args.scene, scene_files(args.confine))?;
        let options = RenderOptions {
            capture_executables: true,
            ..RenderOptions::default()
        };
        let mut session = Session::new(&self.instance_options(), &self.selector(), options)
            .context("cannot start Vulkan")?;
        let executables = session
            .renderer
            .executables(&scene, &AovSet::defaults())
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

/// The files a scene may read, by `--confine`.
fn scene_files(confine: bool) -> vkmarch::scene::SceneFiles {
    if confine {
        vkmarch::scene::SceneFiles::Confined
    } else {
        vkmarch::scene::SceneFiles::Anywhere
    }
}

fn check(args: &CheckArgs) -> anyhow::Result<()> {
    let scene = Scene::load_reading(&args.scene, scene_files(args.confine))?;
    let started = std::time::Instant::now();
    // SPIR-V written out is for reading: it names things and cites the lines
    // of the WGSL that `--emit-wgsl` prints.
    let options = vkmarch::shader::CompileOptions {
        debug_info: args
            .emit_spirv
            .as_ref()
            .map(|_| vkmarch::shader::debug_file_name(scene.source_name())),
    };
    let emitted = vkmarch::assembly::emitted_segments(&scene);
    let kernel = vkmarch::shader::compile_with(&emitted, &options)
        .with_context(|| format!("compiling the kernel for {}", args.scene.display()))?;
    let compile_ms = started.elapsed().as_secs_f64() * 1e3;
    if let Some(path) = &args.emit_spirv {
        let record = vkmarch::assembly::KernelRecord::of(&scene).line();
        let bytes: Vec<u8> = vkmarch::shader::with_source_extension(kernel.words(), &record)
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
        return print_out(&vkmarch::shader::source(&emitted));
    }
    let compiled = scene.compiled();
    outln!(out, "{}: ok", args.scene.display());
    outln!(out, "  nodes: {}", scene.file().object.count());
    let objects: Vec<String> = compiled
        .objects
        .iter()
        .enumerate()
        .map(|(id, name)| format!("{id} {name}"))
        .collect();
    outln!(out, "  objects by id: {}", objects.join(", "));
    outln!(
        out,
        "  parameter slots: {} (the field's code reads {} of at most {})",
        compiled.params.len(),
        compiled.field_code_slots(),
        vkmarch::sdf::compile::MAX_PARAM_SLOTS
    );
    if compiled.culled.is_empty() {
        outln!(
            out,
            "  field: straight code, every node at every evaluation"
        );
    }
    for union in &compiled.culled {
        outln!(out, "  field: {}", union);
    }
    for field in &compiled.heightfields {
        outln!(
            out,
            "  heightfield: {} ({}x{}), lipschitz factor {} from its largest slope",
            field.image,
            field.width,
            field.height,
            field.lipschitz
        );
    }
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

/// Turns `render`'s arguments into a plan; `env` reads the environment for
/// `--shard auto`.
pub fn plan_render(
    job: &RenderJob,
    env: impl Fn(&str) -> Option<String>,
) -> Result<RenderPlan, PlanError> {
    plan::plan(job, env)
}

/// `inspect`: a file's description, or a pixel's or a row's march from a
/// deep march file, with its profile PNG.
fn inspect(args: &InspectArgs) -> anyhow::Result<()> {
    use vkmarch::output::{self, StagedFile};
    let file = args.file.display().to_string();
    let profile = match (&args.pixel, args.row) {
        (None, None) => {
            if args.png.is_some() {
                bail!("--png: draws the march profile of --pixel X,Y or --row Y; give one");
            }
            let inspection = output::inspect(&args.file)?;
            return print_out(&inspection.report);
        }
        (Some(text), _) => {
            let (x, y) = text
                .split_once(',')
                .and_then(|(x, y)| Some((x.trim().parse().ok()?, y.trim().parse().ok()?)))
                .with_context(|| format!("--pixel: expected X,Y in whole pixels, got {text:?}"))?;
            let march = output::pixel_march(&args.file, x, y)?;
            print_out(&march.table(&file))?;
            match &args.png {
                Some(_) => output::pixel_profile_png(&march, &file)?,
                None => return Ok(()),
            }
        }
        (None, Some(y)) => output::row_profile_png(&args.file, y)?,
    };
    let path = args.png.as_deref().expect("a profile is drawn for --png");
    let is_png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_png {
        bail!(
            "--png: {} must end in .png: the profile is a PNG",
            path.display()
        );
    }
    output::check_output_path(path).context("--png")?;
    StagedFile::write(path, &profile)?.commit()?;
    Ok(())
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
    if let Some(path) = &args.diff {
        if !path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            bail!("--diff: {} must end in .png", path.display());
        }
        vkmarch::output::check_output_path(path).context("--diff")?;
    }
    let tolerance = vkmarch::compare::Tolerance {
        steps_share: args.steps_share,
        beauty: args.beauty,
    };
    let differences = vkmarch::compare::file_differences(&args.first, &args.second)?;
    print_out(&explain(&differences, &args.first, &args.second))?;
    if let (Some(path), Some((what, per_pixel))) = (&args.diff, &differences.picture) {
        let png = vkmarch::output::encode_difference_png(
            differences.width,
            differences.height,
            what,
            per_pixel,
        )?;
        let folders = vkmarch::output::OutputFolders::create([path.as_path()]).context("--diff")?;
        vkmarch::output::StagedFile::write(path, &png)?.commit()?;
        folders.keep();
    }
    let agreement = vkmarch::compare::file_agreement(&args.first, &args.second, &tolerance)?;
    println!(
        "{} pixels: step counts differ on {} ({:.3}%, at most {:.3}% allowed); where rays agree, \
         the beauty differs by at most {} ({} pixel(s) over {})",
        agreement.pixels,
        agreement.steps_differ,
        100.0 * agreement.steps_share(),
        100.0 * tolerance.steps_share,
        readable(f64::from(agreement.beauty_max)),
        agreement.beauty_over,
        readable(f64::from(tolerance.beauty)),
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

/// A difference as people read it: `0`, `0.0123`, `12`, `3.5e-7`.
fn readable(value: f64) -> String {
    match value {
        0.0 => "0".into(),
        v if !v.is_finite() => v.to_string(),
        v if v.abs() >= 1e-3 => vkmarch::progress::significant(v),
        v => {
            let text = format!("{v:.2e}");
            text.replace(".00e", "e").replace("0e", "e")
        }
    }
}

/// `compare`'s explanation: each layer's largest and mean difference and
/// the pixels that differ (the beauty's PSNR), the channels one file lacks,
/// the header attributes that differ.
fn explain(
    d: &vkmarch::compare::Differences,
    first: &std::path::Path,
    second: &std::path::Path,
) -> String {
    let mut out = String::new();
    outln!(
        out,
        "{} against {}: {}x{}",
        first.display(),
        second.display(),
        d.width,
        d.height
    );
    for layer in &d.layers {
        let psnr = layer.psnr.map_or_else(String::new, |db| {
            if db.is_infinite() {
                ", PSNR inf (identical)".to_owned()
            } else {
                format!(", PSNR {db:.1} dB")
            }
        });
        outln!(
            out,
            "  {:<14} max {:<10} mean {:<10} {} pixel(s) differ{psnr}",
            layer.name,
            readable(layer.max),
            readable(layer.mean),
            layer.pixels
        );
    }
    for (file, only) in [first, second].iter().zip(&d.only) {
        if !only.is_empty() {
            outln!(out, "  only in {}: {}", file.display(), only.join(", "));
        }
    }
    if d.attributes.is_empty() {
        outln!(out, "header attributes: the same");
    } else {
        outln!(out, "header attributes that differ:");
        let none = "(none)".to_owned();
        for (key, a, b) in &d.attributes {
            outln!(
                out,
                "  {key}: {} | {}",
                a.as_ref().unwrap_or(&none),
                b.as_ref().unwrap_or(&none)
            );
        }
    }
    out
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory as _;

    /// The library's fields and `render`'s arguments are one list: each
    /// field is an argument by its key (its serde name) and its flag, and
    /// each argument is a field.
    #[test]
    fn every_field_is_a_render_flag_and_every_render_flag_a_field() {
        let command = Cli::command();
        let render = command.find_subcommand("render").unwrap();
        let arguments: Vec<(String, Option<String>)> = render
            .get_arguments()
            .filter(|arg| !arg.is_global_set() && arg.get_id() != "help")
            .map(|arg| {
                let long = arg.get_long().map(|long| format!("--{long}"));
                (arg.get_id().to_string(), long)
            })
            .collect();
        let fields: Vec<(String, Option<String>)> = Field::ALL
            .iter()
            .map(|field| {
                let long = (*field != Field::Scene).then(|| field.flag().to_owned());
                (field.key().to_owned(), long)
            })
            .collect();
        assert_eq!(fields, arguments);
    }
}
