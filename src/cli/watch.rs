//! `vkmarch watch SCENE -o OUT.png|OUT.exr`: live reload for the
//! experimenter's edit-and-look loop (glslViewer's and Shadertoy's). It
//! renders, then renders again whenever one of the render's input files
//! changes, on one Vulkan device and renderer kept for the whole session
//! (its pipeline cache too), printing each render's GPU time and step
//! summary or its error (the scene's file:line:col, or a WGSL file's).
//! Outputs are staged and renamed into place only when a render succeeds,
//! so a failed render leaves the last good image where it was.
//!
//! The files are watched through `notify` on their parent folders, not on
//! the files: editors save by writing a new file and renaming it over the
//! old one, which a watch on the old file's inode would miss. Events are
//! debounced here, on notify's channel (a burst of writes on save is one
//! change): notify-debouncer-mini would do it but drops the events' kinds,
//! and the render's own reads of the scene (inotify's open and close
//! events) must be told from writes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use notify::{Event, EventKind, RecommendedWatcher, RecursiveMode, Watcher as _};

use vkmarch::diagnostics::{Diagnostics, DiagnosticsTally, MarchSettings};
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::{RenderRequest, Session, WHOLE_FRAME_PIXELS};
use vkmarch::job_field::PlanError;
use vkmarch::output::{self, StagedFile};
use vkmarch::plan::{RenderJob, DEFAULT_TILE, DEFAULT_TIMEOUT};
use vkmarch::render::RenderOptions;
use vkmarch::scene::SceneError;
use vkmarch::vk::Instance;

use super::{millis, progress, signals, Cli};

/// How long the files must be quiet after a change before the render
/// starts: one editor save (write, fsync, rename) is one render.
const QUIET_PERIOD: Duration = Duration::from_millis(150);

/// How often the wait for a change looks for SIGINT or SIGTERM.
const STOP_POLL: Duration = Duration::from_millis(100);

#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// Scene file (TOML, or JSON for a .json file).
    pub scene: PathBuf,
    /// Output: a PNG of the beauty, or an EXR of the AOVs (as `render`
    /// writes them); replaced after each successful render.
    #[arg(short, long, value_name = "OUT.png|OUT.exr")]
    pub output: PathBuf,
    #[arg(long, value_name = "VIEW,...", value_delimiter = ',', help = vkmarch::output::views::png_aov_help())]
    pub png_aov: Vec<String>,
    /// Range of the step-count heatmaps: auto or A..B steps, as for `render`.
    #[arg(long, value_name = "auto|A..B", allow_hyphen_values = true)]
    pub heatmap_range: Option<String>,
    /// Override the scene's width in pixels.
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the scene's height in pixels.
    #[arg(long)]
    pub height: Option<u32>,
    /// AOVs of the EXR output, comma-separated, as for `render`.
    #[arg(long, value_name = "AOV,...")]
    pub aov: Option<String>,
    /// Beauty samples per pixel (overrides render.spp).
    #[arg(long, value_name = "N")]
    pub spp: Option<u32>,
    /// How primary rays march: exact or enhanced (overrides render.tracer).
    #[arg(long, value_name = "TRACER")]
    pub tracer: Option<String>,
    /// Render the scene this many seconds into its animation.
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    pub time: Option<f32>,
    /// Set a scene value by its dotted path (repeatable), as for `render`.
    #[arg(long = "set", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub set: Vec<String>,
    /// PNG exposure in stops (overrides output.exposure).
    #[arg(long, value_name = "STOPS", allow_hyphen_values = true)]
    pub exposure: Option<f32>,
    /// The PNG's tone curve: none, reinhard or aces (overrides output.tone_map).
    #[arg(long, value_name = "CURVE")]
    pub tone_map: Option<String>,
    /// Largest tile, WxH or N for NxN pixels, or auto, as for `render`.
    #[arg(long, default_value = DEFAULT_TILE, value_name = "WxH")]
    pub tile: String,
    /// Seconds one tile may run on the GPU before that render fails.
    #[arg(long, default_value_t = DEFAULT_TIMEOUT, value_name = "SECONDS")]
    pub timeout: f64,
    /// Bake the scene's values into the kernel: never (the default here:
    /// values stay in the parameter block, so an edit that changes only
    /// values compiles nothing), auto or always, as `render --specialize`.
    #[arg(long, value_name = "WHEN", default_value = "never")]
    pub specialize: String,
    /// Trace with this WGSL kernel, as `render --kernel`; it is watched too.
    #[arg(long, value_name = "KERNEL.wgsl")]
    pub kernel: Option<PathBuf>,
    /// Trace with this SPIR-V module, as `render --spirv`; it is watched too.
    #[arg(long, value_name = "KERNEL.spv", conflicts_with = "kernel")]
    pub spirv: Option<PathBuf>,
    /// Let the scene read only files inside its own folder, after symbolic
    /// links, as `render --confine`.
    #[arg(long)]
    pub confine: bool,
}

impl WatchArgs {
    /// `render`'s job for the same render, so that the scene is
    /// loaded, overridden and checked exactly as `render` would.
    fn render_job(&self) -> RenderJob {
        RenderJob {
            png_aov: self.png_aov.clone(),
            heatmap_range: self.heatmap_range.clone(),
            width: self.width,
            height: self.height,
            aov: self.aov.clone(),
            time: self.time,
            tile: self.tile.clone(),
            timeout: self.timeout,
            kernel: self.kernel.clone(),
            spirv: self.spirv.clone(),
            spp: self.spp,
            tracer: self.tracer.clone(),
            specialize: Some(self.specialize.clone()),
            set: self.set.clone(),
            exposure: self.exposure,
            tone_map: self.tone_map.clone(),
            confine: self.confine,
            ..RenderJob::new(&self.scene, &self.output)
        }
    }

    fn writes_png(&self) -> bool {
        has_extension(&self.output, "png")
    }

    /// The checks that hold whatever the files say: the output's kind and
    /// the device options.
    fn render_options(&self) -> anyhow::Result<RenderOptions> {
        if !self.writes_png() && !has_extension(&self.output, "exr") {
            bail!(
                "-o/--output: {} must end in .png (the beauty) or .exr (the AOVs)",
                self.output.display()
            );
        }
        if self.writes_png() && self.aov.is_some() {
            bail!("--aov: chooses the AOVs of an EXR output; a PNG output holds the beauty (see --png-aov for views)");
        }
        if !(self.timeout.is_finite() && self.timeout > 0.0) {
            bail!(
                "--timeout: must be a positive number of seconds, got {}",
                self.timeout
            );
        }
        let timeout = Duration::try_from_secs_f64(self.timeout).map_err(|_| {
            anyhow!(
                "--timeout: {:?} seconds is more than any wait can be",
                self.timeout
            )
        })?;
        output::check_output_path(&self.output).context("-o/--output")?;
        Ok(RenderOptions {
            tile: vkmarch::plan::tile(&self.tile)?,
            timeout,
            ..RenderOptions::default()
        })
    }
}

/// The scene's error `cause` is, or holds (planning names the field that
/// loaded the scene with it).
fn scene_error<'e>(cause: &'e (dyn std::error::Error + 'static)) -> Option<&'e SceneError> {
    match cause.downcast_ref::<PlanError>() {
        Some(PlanError::Scene { error, .. }) => Some(error),
        _ => cause.downcast_ref::<SceneError>(),
    }
}

fn has_extension(path: &Path, extension: &str) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(extension))
}

/// The files a render read, whose change means rendering again. Every
/// input a render can take is added here, and only here.
#[derive(Debug, Default, PartialEq)]
struct Inputs {
    files: BTreeSet<PathBuf>,
}

impl Inputs {
    /// The scene file, the WGSL and image files of the last scene that loaded, and
    /// the file the last error is in: a broken WGSL file that the scene
    /// has just started to name is watched from its first error on.
    fn of(args: &WatchArgs, last_good: &Inputs, render: &Result<Rendered, anyhow::Error>) -> Self {
        let mut files = BTreeSet::new();
        files.insert(absolute(&args.scene));
        files.extend(
            args.kernel
                .iter()
                .chain(&args.spirv)
                .map(|kernel| absolute(kernel)),
        );
        match render {
            Ok(rendered) => files.extend(rendered.read_files.iter().map(|f| absolute(f))),
            Err(err) => {
                files.extend(last_good.files.iter().cloned());
                if let Some(scene_error) = err.chain().find_map(scene_error) {
                    let named = Path::new(&scene_error.source_name);
                    if named.is_file() {
                        files.insert(absolute(named));
                    }
                }
            }
        }
        Self { files }
    }

    fn folders(&self) -> BTreeSet<PathBuf> {
        self.files
            .iter()
            .filter_map(|f| f.parent().map(Path::to_path_buf))
            .collect()
    }

    fn contains(&self, path: &Path) -> bool {
        self.files.contains(&absolute(path))
    }
}

/// `path` from the filesystem's root, as `notify` reports paths in a
/// folder watched by its absolute name (no symlink resolved: a scene
/// reached through a link is watched where the link is).
fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

/// The parent folders of the inputs, watched through one `notify` watcher.
struct FolderWatch {
    watcher: RecommendedWatcher,
    events: mpsc::Receiver<notify::Result<Event>>,
    folders: BTreeSet<PathBuf>,
}

impl FolderWatch {
    fn new() -> anyhow::Result<Self> {
        let (sender, events) = mpsc::channel();
        let watcher = notify::recommended_watcher(sender).context("starting the file watcher")?;
        Ok(Self {
            watcher,
            events,
            folders: BTreeSet::new(),
        })
    }

    /// Watches exactly `folders`: starts on the new ones, stops on the rest.
    fn watch(&mut self, folders: BTreeSet<PathBuf>) -> anyhow::Result<()> {
        for gone in self.folders.difference(&folders) {
            // A folder deleted meanwhile is no longer watched anyway.
            let _ = self.watcher.unwatch(gone);
        }
        for new in folders.difference(&self.folders) {
            self.watcher
                .watch(new, RecursiveMode::NonRecursive)
                .with_context(|| format!("watching {}", new.display()))?;
        }
        self.folders = folders;
        Ok(())
    }

    /// Waits until a file of `inputs` changes and then stays unchanged for
    /// `QUIET_PERIOD` (true), or a stop is asked for (false). Events that
    /// arrived during the render count: a save then is not lost.
    fn changed(&self, inputs: &Inputs) -> anyhow::Result<bool> {
        let mut last_change: Option<Instant> = None;
        loop {
            if vkmarch::interrupt::requested() {
                return Ok(false);
            }
            let wait = match last_change {
                Some(at) => match QUIET_PERIOD.checked_sub(at.elapsed()) {
                    Some(left) if !left.is_zero() => left.min(STOP_POLL),
                    _ => return Ok(true),
                },
                None => STOP_POLL,
            };
            match self.events.recv_timeout(wait) {
                Ok(Ok(event)) => {
                    if changes(&event, inputs) {
                        last_change = Some(Instant::now());
                    }
                }
                // The watcher lost events (an overflowed queue): render
                // again rather than miss a change.
                Ok(Err(err)) => {
                    progress::notice(&format!("vkmarch: watch: {err}; rendering again"));
                    last_change = Some(Instant::now());
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => bail!("the file watcher stopped"),
            }
        }
    }
}

/// Whether `event` changed a file of `inputs`. Reads are events too
/// (inotify's open and close): the render's own reads of the scene must
/// not start the next render.
fn changes(event: &Event, inputs: &Inputs) -> bool {
    !matches!(event.kind, EventKind::Access(_)) && event.paths.iter().any(|p| inputs.contains(p))
}

/// What one successful render did, for its summary line.
struct Rendered {
    width: u32,
    height: u32,
    gpu_ms: Option<f64>,
    /// naga's and the driver's time, when the kernel was compiled anew.
    compile_ms: Option<(f64, f64)>,
    /// The driver's deferred compile at the kernel's first dispatch.
    jit_ms: Option<f64>,
    mean_steps: f64,
    max_steps_used: u32,
    max_steps: u32,
    hit_fraction: f64,
    out_of_steps_fraction: f64,
    diagnostics: Diagnostics,
    outputs: Vec<PathBuf>,
    read_files: Vec<PathBuf>,
}

/// Runs `watch` until SIGINT or SIGTERM; returns the instance for its
/// validation count.
pub fn run(cli: &Cli, args: &WatchArgs) -> anyhow::Result<Arc<Instance>> {
    signals::install()?;
    let options = args.render_options()?;
    let mut session = cli.new_session(options)?;
    let mut watch = FolderWatch::new()?;
    let mut inputs = Inputs::default();
    let mut last_good: Option<usize> = None;
    for number in 1.. {
        let started = Instant::now();
        let result = render_once(&mut session, args);
        if vkmarch::interrupt::requested() {
            break;
        }
        match &result {
            Ok(rendered) => {
                last_good = Some(number);
                if !cli.quiet {
                    for line in summary(number, rendered, started.elapsed()) {
                        progress::notice(&line);
                    }
                }
            }
            Err(err) => {
                progress::notice(&format!("render {number}: error: {err:#}"));
                let kept = match last_good {
                    Some(good) => format!("keeping {} from render {good}", args.output.display()),
                    None => format!("{} not written", args.output.display()),
                };
                progress::notice(&format!("render {number}: {kept}; waiting for a change"));
                if err
                    .chain()
                    .filter_map(|c| c.downcast_ref::<vkmarch::vk::VkError>())
                    .any(vkmarch::vk::VkError::loses_device)
                {
                    progress::notice("vkmarch: watch: the device was lost; opening it again");
                    session = cli.new_session(args.render_options()?)?;
                }
            }
        }
        inputs = Inputs::of(args, &inputs, &result);
        watch.watch(inputs.folders())?;
        if !watch.changed(&inputs)? {
            break;
        }
    }
    if !cli.quiet {
        let signal = signals::received().unwrap_or("a stop request");
        progress::notice(&format!("vkmarch: watch: stopped by {signal}"));
    }
    Ok(session.instance)
}

/// Loads the scene as it is now and renders it into the output.
fn render_once(session: &mut Session, args: &WatchArgs) -> anyhow::Result<Rendered> {
    let mut request = vkmarch::plan::request(&args.render_job())?;
    // A watched scene's output.deep is not written: watch is for looking.
    request.scene = request.scene.without_values(&["output.deep"])?;
    if let Some(time) = args.time {
        if !time.is_finite() {
            bail!("--time: must be a finite number of seconds, got {time}");
        }
        request.scene = request.scene.at_time(time)?;
    }
    // Read again each time: its code keys the pipeline, so an edit compiles anew.
    let kernel =
        vkmarch::plan::user_kernel(args.kernel.as_deref(), args.spirv.as_deref(), &mut request)?
            .map(|(kernel, note)| {
                if let Some(note) = note {
                    progress::notice(&note);
                }
                kernel
            });
    session.renderer.set_kernel(kernel);
    let read_files = request
        .scene
        .compiled()
        .user_sources
        .iter()
        .map(|source| PathBuf::from(&source.name))
        .chain(
            request
                .scene
                .compiled()
                .heightfields
                .iter()
                .map(|field| PathBuf::from(&field.image)),
        )
        .chain(
            request
                .scene
                .environment()
                .map(|(_, name)| PathBuf::from(name)),
        )
        .chain(
            request
                .scene
                .material_maps()
                .map(|map| PathBuf::from(&map.name)),
        )
        .collect();
    let rendered = if args.writes_png() {
        render_png(session, request, &args.output)
    } else {
        render_exr(session, &request)
    };
    rendered
        .map(|rendered| Rendered {
            read_files,
            ..rendered
        })
        .with_context(|| format!("rendering {}", args.scene.display()))
}

/// `-o OUT.exr`: the request as `render` writes it.
fn render_exr(session: &mut Session, request: &RenderRequest) -> anyhow::Result<Rendered> {
    let stats = session.render_to_files(request)?;
    Ok(Rendered {
        width: stats.width,
        height: stats.height,
        gpu_ms: stats.gpu_ms,
        compile_ms: stats.naga_ms.zip(stats.pipeline_ms),
        jit_ms: stats.jit_ms,
        mean_steps: stats.mean_steps,
        max_steps_used: stats.max_steps_used,
        max_steps: stats.max_steps,
        hit_fraction: stats.hit_fraction,
        out_of_steps_fraction: stats.out_of_steps_fraction,
        diagnostics: stats.diagnostics,
        outputs: request.output_paths(),
        read_files: Vec::new(),
    })
}

/// `-o OUT.png`: the beauty and the `--png-aov` views beside it
/// (`OUT.<view>.png`), encoded from the frame in memory and renamed into
/// place together.
/// `request` is `render`'s for the same flags; only its scene, views and
/// their settings are used, its EXR is not written.
fn render_png(
    session: &mut Session,
    mut request: RenderRequest,
    path: &Path,
) -> anyhow::Result<Rendered> {
    request.aovs = AovSet::new(std::iter::once(Aov::Beauty).chain(request.png_views.clone()));
    // The base of the views' names (`OUT.<view>.png`).
    request.png = Some(path.to_path_buf());
    let (width, height) = (request.scene.width(), request.scene.height());
    let pixels = u64::from(width) * u64::from(height);
    if pixels > WHOLE_FRAME_PIXELS {
        bail!(
            "-o/--output: a PNG output is encoded from the whole frame in memory, and {width}x{height} is more than the {WHOLE_FRAME_PIXELS} pixels allowed; write an EXR (which streams) or a smaller image"
        );
    }
    for aov in &request.png_views {
        if !output::views::has_view(*aov) {
            bail!(
                "--png-aov: there is no PNG view of {aov}; the views are: {}",
                output::views::view_names()
            );
        }
    }
    let errors_before = session.instance.validation_errors();
    let traced = request.traced_aovs(session.renderer.has_user_kernel());
    let rendered = session.renderer.render(&request.scene, &traced)?;
    let errors = session.instance.validation_errors() - errors_before;
    if errors > 0 {
        return Err(vkmarch::Error::Validation(errors).into());
    }
    let frame = &rendered.frame;
    let mut files = vec![(
        path.to_path_buf(),
        output::encode_beauty_png(frame, &request.scene.file().output)?,
    )];
    let views = request.view_settings();
    for aov in &request.png_views {
        let (view, _) = output::encode_view_png(frame, *aov, &views, false)?;
        files.push((request.view_path(*aov), view));
    }
    let folders = output::OutputFolders::create(files.iter().map(|(p, _)| p.as_path()))?;
    let staged = files
        .iter()
        .map(|(path, bytes)| StagedFile::write(path, bytes))
        .collect::<Result<Vec<_>, _>>()?;
    for file in staged {
        file.commit()?;
    }
    folders.keep();
    let summary = &rendered.summary;
    let seconds = |d: Duration| d.as_secs_f64() * 1e3;
    Ok(Rendered {
        width: frame.width,
        height: frame.height,
        gpu_ms: rendered.timings.gpu.map(seconds),
        compile_ms: rendered
            .kernel
            .compile
            .map(|(naga, pipeline)| (seconds(naga), seconds(pipeline))),
        jit_ms: rendered.kernel.first_dispatch.map(seconds),
        mean_steps: summary.mean_steps(),
        max_steps_used: summary.max_steps_used,
        max_steps: request.scene.file().render.max_steps,
        hit_fraction: summary.hit_fraction(),
        out_of_steps_fraction: summary.out_of_steps_fraction(),
        diagnostics: {
            let mut tally = DiagnosticsTally::new(MarchSettings::from(&request.scene));
            tally.add(frame);
            tally.with_summary(summary).finish()
        },
        outputs: files.into_iter().map(|(p, _)| p).collect(),
        read_files: Vec::new(),
    })
}

/// A render's lines: what it wrote and its times, its steps, and the
/// diagnostics' advice if any.
fn summary(number: usize, rendered: &Rendered, wall: Duration) -> Vec<String> {
    let gpu = rendered
        .gpu_ms
        .map_or_else(String::new, |ms| format!(", GPU {}", millis(ms)));
    let compile = rendered
        .compile_ms
        .map_or_else(String::new, |(naga, driver)| {
            let jit = rendered
                .jit_ms
                .map_or_else(String::new, |ms| format!(", first dispatch {}", millis(ms)));
            format!(
                ", kernel compiled (naga {}, driver {}{jit})",
                millis(naga),
                millis(driver)
            )
        });
    let outputs: Vec<String> = rendered
        .outputs
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let percent = |share: f64| format!("{:.2}%", share * 100.0);
    let mut lines = vec![
        format!(
            "render {number}: {}x{} in {}{gpu}{compile}: {}",
            rendered.width,
            rendered.height,
            vkmarch::progress::duration(wall),
            outputs.join(", ")
        ),
        format!(
            "render {number}: steps mean {:.2}, max {} of {}; {} hits, {} out of steps",
            rendered.mean_steps,
            rendered.max_steps_used,
            rendered.max_steps,
            percent(rendered.hit_fraction),
            percent(rendered.out_of_steps_fraction)
        ),
    ];
    lines.extend(
        rendered
            .diagnostics
            .advice
            .iter()
            .map(|advice| format!("render {number}: advice: {advice}")),
    );
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The file a broken scene's error is in is watched, whether the scene
    /// failed in planning or anywhere else.
    #[test]
    fn the_scene_error_is_found_in_a_planning_error_too() {
        let error = SceneError {
            source_name: "wgsl/field.wgsl".into(),
            line: Some(3),
            column: None,
            key: None,
            message: "expected an expression".into(),
        };
        let planned = anyhow::Error::new(PlanError::Scene {
            field: vkmarch::job_field::Field::Scene,
            error: error.clone(),
        })
        .context("rendering scene.toml");
        assert_eq!(planned.chain().find_map(scene_error), Some(&error));
        let loaded = anyhow::Error::new(error.clone()).context("rendering scene.toml");
        assert_eq!(loaded.chain().find_map(scene_error), Some(&error));
        let other = anyhow::anyhow!("--tile: expected WxH or N");
        assert_eq!(other.chain().find_map(scene_error), None);
    }
}
