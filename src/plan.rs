//! Planning a render job: the one description of a render that `render`'s
//! flags and a batch manifest's `[[job]]` tables both become
//! ([`RenderJob`]), checked whole and turned into the requests this process
//! renders ([`RenderPlan`]) before any device is touched. Planning reads
//! files (the scene, a kernel, the outputs `skip_existing` compares) and
//! writes none. An error names the field at fault as data ([`Field`]), so
//! that the command line can name its flag and a manifest the line of its
//! key, without reading the message.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::film::{Aov, AovSet};
use crate::job::{RenderRequest, Stale};
use crate::job_field::{choose, Field, PlanError};
pub use crate::job_field::{RenderJob, DEFAULT_TILE, DEFAULT_TIMEOUT};
use crate::output::{ExrCompression, ExrFormat, HeatmapRange};
use crate::render::{RenderOptions, Tile, TileSize, UserKernel};
use crate::scene::Scene;
use crate::sequence::{self, FrameRange, FrameRequest};
use crate::shard::{Shard, ShardSpec};

/// `err` and its causes on one line, `a: b: c`, as the binary prints an
/// error chain.
fn with_causes(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut cause = err.source();
    while let Some(next) = cause {
        text.push_str(": ");
        text.push_str(&next.to_string());
        cause = next.source();
    }
    text
}

/// A render with every input checked and every request built, before any
/// GPU work: the frames (or the still) this process renders.
#[derive(Debug)]
pub struct RenderPlan {
    /// The scene file, for messages.
    pub scene: PathBuf,
    /// What the renderer is made with: tiles, timeout, memory, kernel.
    pub options: RenderOptions,
    /// The whole `frames` range, for a sequence.
    pub range: Option<FrameRange>,
    /// Frames per second of the sequence (frame f at f / fps seconds).
    pub fps: f32,
    /// The part of the frames this process renders.
    pub shard: Option<Shard>,
    /// What to render, in order; a still is one request whose frame number
    /// means nothing.
    pub frames: Vec<FrameRequest>,
    /// Frames (or the still) of this shard left out by `skip_existing`.
    pub skipped: usize,
    /// With `skip_existing`, why each frame to render is rendered: its
    /// number and what is missing, unreadable or different.
    pub stale: Vec<(u32, Stale)>,
    /// What the progress output should say before rendering (AOVs a
    /// `kernel` does not write).
    pub notes: Vec<String>,
    /// The preview movie to make once the frames are written.
    pub movie: Option<Movie>,
    /// Every output of this shard's frames, skipped ones included.
    outputs: Vec<PathBuf>,
}

/// A preview movie of a sequence: its beauty PNGs in order, played at a
/// rate that keeps the animation's time (`fps` over the frame step).
#[derive(Debug, Clone, PartialEq)]
pub struct Movie {
    /// The movie file, `.mp4` or `.gif`.
    pub path: PathBuf,
    /// Every frame's beauty PNG, skipped frames' included, in order.
    pub frames: Vec<PathBuf>,
    /// Frames per second of the movie.
    pub fps: f32,
}

impl Movie {
    /// Whether it is a GIF (else an MP4).
    pub fn is_gif(&self) -> bool {
        self.path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("gif"))
    }
}

/// The job's movie: `.mp4` or `.gif`, of a sequence's beauty PNGs, made by
/// the process that renders every frame (not a shard).
fn movie(
    job: &RenderJob,
    range: Option<FrameRange>,
    fps: f32,
    frames: &[FrameRequest],
) -> Result<Option<Movie>, PlanError> {
    let Some(path) = &job.movie else {
        return Ok(None);
    };
    let kind = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(kind.as_deref(), Some("mp4" | "gif")) {
        return Err(PlanError::invalid(
            Field::Movie,
            format!("{} must end in .mp4 or .gif", path.display()),
        ));
    }
    let Some(range) = range else {
        return Err(PlanError::conflict(
            Field::Movie,
            Field::Frames,
            "makes a movie of a sequence's frames; add --frames A..B",
        ));
    };
    if job.shard.is_some() {
        return Err(PlanError::conflict(
            Field::Movie,
            Field::Shard,
            "needs every frame, and a shard renders some: make the movie in a run without --shard once the shards are done (with --skip-existing it renders nothing again)",
        ));
    }
    let frames: Vec<PathBuf> = frames
        .iter()
        .filter_map(|frame| frame.request.png.clone())
        .collect();
    if frames.is_empty() {
        return Err(PlanError::conflict(
            Field::Movie,
            Field::Png,
            "is made of the sequence's beauty PNGs; add --png OUT_####.png",
        ));
    }
    crate::output::check_output_path(path)
        .map_err(|err| PlanError::invalid(Field::Movie, with_causes(&err)))?;
    Ok(Some(Movie {
        path: path.clone(),
        frames,
        fps: fps / range.step as f32,
    }))
}

/// Turns `job` into a plan: every field checked, the scene loaded and
/// changed as asked, this shard's frames chosen and, with `skip_existing`,
/// those whose files are up to date left out. `env` reads the environment
/// for `shard = "auto"`. Reads files, writes none.
pub fn plan(
    job: &RenderJob,
    env: impl Fn(&str) -> Option<String>,
) -> Result<RenderPlan, PlanError> {
    job.check_choices()?;
    check_combinations(job)?;
    let range = job
        .frames
        .as_deref()
        .map(|text| {
            text.parse::<FrameRange>()
                .map_err(|err| PlanError::invalid(Field::Frames, err))
        })
        .transpose()?;
    let shard = shard(job, env)?;
    let mut options = render_options(job)?;
    let (request, mut notes) = kernel_and_time(job, request(job)?, &mut options)?;
    check_march_log(&request, &options)?;
    let fps = job.fps.unwrap_or(sequence::DEFAULT_FPS);
    if let Some(range) = range.filter(|_| fps.is_finite() && fps > 0.0) {
        notes.push(sequence_note(range, fps));
    }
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
    let movie = movie(job, range, fps, &mine)?;
    // Before anything is skipped, so that the execution stage also clears
    // the temporaries killed runs left of frames that are whole by now.
    let outputs = mine
        .iter()
        .flat_map(|frame| frame.request.output_paths())
        .collect();
    let (frames, skipped, stale) = if job.skip_existing {
        skip_up_to_date(mine)
    } else {
        (mine, 0, Vec::new())
    };
    Ok(RenderPlan {
        scene: job.scene.clone(),
        options,
        range,
        fps,
        shard,
        frames,
        skipped,
        stale,
        outputs,
        notes,
        movie,
    })
}

/// What a sequence spans, said before it renders: its frames and the time
/// of the last, since a range excludes its end (a key at 1 s is past the
/// last frame of 0..24 at 24 fps).
fn sequence_note(range: FrameRange, fps: f32) -> String {
    let count = range.frames().len();
    let last = range.frames().next_back().unwrap_or(range.start);
    let seconds = |frame: u32| {
        format!(
            "{} s",
            crate::progress::significant(f64::from(sequence::frame_time(frame, fps)))
        )
    };
    let end = if range.step == 1 {
        format!(
            "; the range excludes its end: {}..={} would end at t = {}",
            range.start,
            range.end,
            seconds(range.end)
        )
    } else {
        String::new()
    };
    let frames = if count == 1 { "frame" } else { "frames" };
    format!(
        "frames {range} at {fps} fps: {count} {frames}, the last ({last}) at t = {}{end}",
        seconds(last)
    )
}

/// `request` with the job's kernel, which goes into `options`, and at its
/// time; and the notes the kernel leaves (AOVs it does not write).
fn kernel_and_time(
    job: &RenderJob,
    mut request: RenderRequest,
    options: &mut RenderOptions,
) -> Result<(RenderRequest, Vec<String>), PlanError> {
    let mut notes = Vec::new();
    if let Some((kernel, note)) =
        user_kernel(job.kernel.as_deref(), job.spirv.as_deref(), &mut request)?
    {
        notes.extend(note);
        options.kernel = Some(kernel);
    }
    if let Some(time) = job.time {
        if !time.is_finite() {
            return Err(PlanError::invalid(
                Field::Time,
                format!("must be a finite number of seconds, got {time}"),
            ));
        }
        request.scene = request
            .scene
            .at_time(time)
            .map_err(|error| PlanError::Scene {
                field: Field::Time,
                error,
            })?;
    }
    Ok((request, notes))
}

/// That a deep output's march log fits the smallest tiles: in a buffer
/// every device binds, and two in flight within `--max-device-memory`.
fn check_march_log(request: &RenderRequest, options: &RenderOptions) -> Result<(), PlanError> {
    if !request.scene.logs_march() {
        return Ok(());
    }
    if options.kernel.is_some() {
        return Err(PlanError::sentence(
            Field::Deep,
            "--deep: a --kernel or --spirv kernel writes no march log; the deep file needs shaders/trace.wgsl"
                .into(),
        ));
    }
    crate::render::march_tile_area(
        &request.scene,
        crate::render::MIN_STORAGE_BUFFER_RANGE,
        options.device_memory_limit,
    )
    .map(|_| ())
    .map_err(|err| {
        let field = match err {
            crate::render::MarchLogTooLarge::Tile { .. } => Field::Deep,
            crate::render::MarchLogTooLarge::Budget { .. } => Field::MaxDeviceMemory,
        };
        PlanError::sentence(field, err.to_string())
    })
}

/// The fields that exclude, or need, one another.
fn check_combinations(job: &RenderJob) -> Result<(), PlanError> {
    if job.time.is_some() && job.frames.is_some() {
        return Err(PlanError::conflict(
            Field::Time,
            Field::Frames,
            "cannot be used with --frames, which sets each frame's time from --fps",
        ));
    }
    if job.fps.is_some() && job.frames.is_none() {
        return Err(PlanError::conflict(
            Field::Fps,
            Field::Frames,
            "only applies to a sequence; add --frames",
        ));
    }
    if job.kernel.is_some() && job.spirv.is_some() {
        return Err(PlanError::conflict(
            Field::Spirv,
            Field::Kernel,
            "cannot be used with --kernel; give one kernel",
        ));
    }
    Ok(())
}

/// The shard this process renders, if the job names one.
fn shard(
    job: &RenderJob,
    env: impl Fn(&str) -> Option<String>,
) -> Result<Option<Shard>, PlanError> {
    let spec = job
        .shard
        .as_deref()
        .map(|text| {
            text.parse::<ShardSpec>()
                .map_err(|err| PlanError::invalid(Field::Shard, err))
        })
        .transpose()?;
    if job.shard_count.is_some() && spec != Some(ShardSpec::Auto) {
        return Err(PlanError::conflict(
            Field::ShardCount,
            Field::Shard,
            "only applies to --shard auto; --shard I/N names its count",
        ));
    }
    spec.map(|spec| {
        spec.resolve(env, job.shard_count)
            .map_err(|err| PlanError::invalid(Field::Shard, err))
    })
    .transpose()
}

/// The renderer's options: tiles, the timeout, the memory limit.
fn render_options(job: &RenderJob) -> Result<RenderOptions, PlanError> {
    if !(job.timeout.is_finite() && job.timeout > 0.0) {
        return Err(PlanError::invalid(
            Field::Timeout,
            format!("must be a positive number of seconds, got {}", job.timeout),
        ));
    }
    // Past Duration's range (about 5.8e11 years) from_secs_f64 would panic.
    let timeout = Duration::try_from_secs_f64(job.timeout).map_err(|_| {
        PlanError::invalid(
            Field::Timeout,
            format!("{:?} seconds is more than any wait can be", job.timeout),
        )
    })?;
    let device_memory_limit = job
        .max_device_memory
        .map(|mib| {
            if mib.is_finite() && mib > 0.0 && mib <= (1u64 << 40) as f64 {
                Ok((mib * 1024.0 * 1024.0) as u64)
            } else {
                Err(PlanError::invalid(
                    Field::MaxDeviceMemory,
                    format!("must be a positive number of MiB, got {mib}"),
                ))
            }
        })
        .transpose()?;
    Ok(RenderOptions {
        tile: tile(&job.tile)?,
        timeout,
        device_memory_limit,
        debug_info: job.debug_info,
        ..RenderOptions::default()
    })
}

/// `auto` (the renderer picks by device) or a `TileSize`.
pub fn tile(text: &str) -> Result<Option<TileSize>, PlanError> {
    if text.trim() == "auto" {
        return Ok(None);
    }
    text.parse()
        .map(Some)
        .map_err(|err| PlanError::invalid(Field::Tile, err))
}

/// `X0,Y0,X1,Y1` as a tile; the request checks it against the image.
fn region(text: &str) -> Result<Tile, PlanError> {
    let numbers: Vec<u32> = text
        .split(',')
        .map(|n| n.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            PlanError::invalid(
                Field::Region,
                format!("expected X0,Y0,X1,Y1 in whole pixels, got {text:?}"),
            )
        })?;
    let [x0, y0, x1, y1] = numbers[..] else {
        return Err(PlanError::invalid(
            Field::Region,
            format!("expected four numbers X0,Y0,X1,Y1, got {text:?}"),
        ));
    };
    if x1 <= x0 || y1 <= y0 {
        return Err(PlanError::invalid(
            Field::Region,
            format!("X1 and Y1 must be greater than X0 and Y0, got {text:?}"),
        ));
    }
    Ok(Tile {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    })
}

/// The job's scene, loaded and changed by its fields (overrides,
/// resolution, sampling, PNG settings, misses, tracer), and its outputs:
/// the request of a still, or the template of a sequence's. Unlike
/// [`plan`], it neither applies `time` nor checks the outputs.
pub fn request(job: &RenderJob) -> Result<RenderRequest, PlanError> {
    job.check_choices()?;
    let scene = scene(job)?;
    let aovs = match &job.aov {
        Some(list) => AovSet::parse_list(list, &AovSet::defaults())
            .map_err(|err| PlanError::invalid(Field::Aov, with_causes(&err)))?,
        None => AovSet::defaults(),
    };
    let png_views = job
        .png_aov
        .iter()
        .filter(|name| !name.trim().is_empty())
        .map(|name| crate::output::views::parse_view(name.trim()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|err| PlanError::invalid(Field::PngAov, with_causes(&err)))?;
    let heatmap_range = match &job.heatmap_range {
        Some(text) => text
            .parse()
            .map_err(|err| PlanError::invalid(Field::HeatmapRange, with_causes(&err)))?,
        None => HeatmapRange::Auto,
    };
    let half = job
        .half
        .iter()
        .filter(|name| !name.trim().is_empty())
        .map(|name| name.trim().parse::<Aov>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|err| PlanError::invalid(Field::Half, with_causes(&err)))?;
    Ok(RenderRequest {
        scene,
        aovs,
        exr: job.output.clone(),
        png: job.png.clone(),
        png_views,
        png_legend: job.png_legend,
        heatmap_range,
        stats: job.stats.clone(),
        exr_format: ExrFormat {
            compression: choose::<ExrCompression>(
                Field::ExrCompression,
                job.exr_compression.as_deref(),
            )?
            .unwrap_or_default(),
            half,
        },
        split_aovs: job.split_aovs,
        contact_sheet: job.contact_sheet.clone(),
        region: job.region.as_deref().map(region).transpose()?,
        frame: None,
        user_kernel_hash: None,
    })
}

/// The scene file loaded, its values overridden by `set` and then by the
/// fields that override the scene's settings.
fn scene(job: &RenderJob) -> Result<Scene, PlanError> {
    let overrides = job
        .set
        .iter()
        .map(|text| {
            text.parse::<crate::scene::overrides::Override>()
                .map_err(|err| PlanError::sentence(Field::Set, format!("--set {text}: {err}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let files = if job.confine {
        crate::scene::SceneFiles::Confined
    } else {
        crate::scene::SceneFiles::Anywhere
    };
    let scene = Scene::load_reading(&job.scene, files).map_err(|error| PlanError::Scene {
        field: Field::Scene,
        error,
    })?;
    let scene = scene
        .with_overrides(&overrides)
        .map_err(|error| PlanError::Scene {
            field: Field::Set,
            error,
        })?;
    let values = job.scene_values()?;
    let edits: Vec<(&str, toml::Value)> = values
        .iter()
        .map(|(_, key, value)| (*key, value.clone()))
        .collect();
    scene.with_values(&edits).map_err(|err| {
        // The field of the setting at fault, or else the first given: a
        // value checked against another (the pixel count is `width`'s).
        let field = err
            .key
            .as_deref()
            .and_then(|key| {
                values
                    .iter()
                    .rev()
                    .find(|(_, setting, _)| crate::scene::overrides::concerns(setting, key))
            })
            .or(values.first())
            .map_or(Field::Set, |(field, _, _)| *field);
        PlanError::invalid(field, err.message)
    })
}

/// Reads the kernel file of `wgsl` (`--kernel`) or `spirv` (`--spirv`), if
/// either is given, compiles it for `request`'s scene and checks its
/// interface before any device is touched, and narrows the request to the
/// AOVs it writes; returns the kernel and, if it left AOVs out, a note
/// saying which.
pub fn user_kernel(
    wgsl: Option<&Path>,
    spirv: Option<&Path>,
    request: &mut RenderRequest,
) -> Result<Option<(UserKernel, Option<String>)>, PlanError> {
    let (field, path, read): (_, _, fn(&Path) -> std::io::Result<UserKernel>) = match (wgsl, spirv)
    {
        (Some(path), _) => (Field::Kernel, path, UserKernel::read),
        (None, Some(path)) => (Field::Spirv, path, UserKernel::read_spirv),
        (None, None) => return Ok(None),
    };
    let kernel = read(path).map_err(|err| {
        PlanError::invalid(
            field,
            format!("cannot read {}: {}", path.display(), with_causes(&err)),
        )
    })?;
    let compiled = kernel
        .compile(&request.scene, &crate::shader::CompileOptions::default())
        .map_err(|err| PlanError::invalid(field, err))?;
    crate::render::check_interface(&compiled, &kernel.path)
        .and_then(|()| kernel.check_record(&request.scene))
        .map_err(|message| PlanError::sentence(field, message))?;
    let written = crate::render::written_aovs(&compiled, &request.aovs);
    let dropped: Vec<&str> = request
        .aovs
        .iter()
        .filter(|aov| !written.contains(*aov))
        .map(|aov| aov.name())
        .collect();
    if written.is_empty() {
        return Err(PlanError::sentence(
            field,
            format!(
                "{}: writes none of the AOVs asked for ({})",
                kernel.path,
                dropped.join(", ")
            ),
        ));
    }
    let note = (!dropped.is_empty()).then(|| {
        format!(
            "{} does not write {}: left out of the output",
            kernel.path,
            dropped.join(", ")
        )
    });
    request.aovs = written;
    request.user_kernel_hash = Some(kernel.content_hash());
    // A user kernel is never specialised; the files' metadata says so.
    request.scene = request
        .scene
        .clone()
        .with_values(&[("render.specialize", "never".into())])
        .map_err(|err| PlanError::invalid(field, err))?;
    Ok(Some((kernel, note)))
}

/// `frames` less those whose files record this scene and these settings
/// (see `RenderRequest::up_to_date`), how many those were, and why each
/// left in is rendered: any other frame is rendered again, whole.
fn skip_up_to_date(frames: Vec<FrameRequest>) -> (Vec<FrameRequest>, usize, Vec<(u32, Stale)>) {
    let (mut render, mut skipped, mut stale) = (Vec::new(), 0, Vec::new());
    for frame in frames {
        match frame.request.up_to_date() {
            Ok(()) => skipped += 1,
            // Nothing of it there yet: a new frame, not one rendered again.
            Err(Stale::Missing(_)) if !frame.request.output_paths().iter().any(|p| p.exists()) => {
                render.push(frame);
            }
            Err(why) => {
                stale.push((frame.frame, why));
                render.push(frame);
            }
        }
    }
    (render, skipped, stale)
}

impl RenderPlan {
    /// Removes the temporaries that killed runs left beside this plan's
    /// outputs, skipped frames' included, so a rerun leaves a clean folder:
    /// the first thing executing a plan does, empty or not; planning itself
    /// touches no file.
    pub fn remove_stale_temporaries(&self) {
        crate::output::remove_stale_temporaries(self.outputs.iter().map(PathBuf::as_path));
    }

    /// How many frames (or stills) are to be rendered.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Whether nothing is left to render ([`RenderPlan::nothing_to_do`] says why).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// What `skip_existing` found, for the progress output: how many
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
                        Stale::Missing(_) => "missing",
                        Stale::Unreadable(_) => "unreadable",
                        Stale::Differs(_) => "differs",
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
            .filter(|(_, s)| !matches!(s, Stale::Missing(_)))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn job() -> RenderJob {
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/seed/flat.toml");
        let dir = std::env::temp_dir().join(format!("vkmarch-plan-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        RenderJob::new(scene, dir.join("out.exr"))
    }

    fn error(job: &RenderJob) -> PlanError {
        plan(job, |_| None).unwrap_err()
    }

    #[test]
    fn fields_name_their_flag_and_their_manifest_key() {
        assert_eq!(
            (Field::Frames.flag(), Field::Frames.key()),
            ("--frames", "frames")
        );
        assert_eq!(
            (Field::PngAov.flag(), Field::PngAov.key()),
            ("--png-aov", "png_aov")
        );
        assert_eq!(Field::Output.to_string(), "-o/--output");
        assert_eq!(Field::Scene.flag(), "SCENE");
        for field in &Field::ALL[1..] {
            assert_eq!(field.flag(), format!("--{}", field.key().replace('_', "-")));
        }
    }

    #[test]
    fn a_bad_value_is_invalid_and_names_its_field() {
        let mut bad = job();
        bad.frames = Some("5..2".into());
        assert_eq!(
            error(&bad),
            PlanError::Invalid {
                field: Field::Frames,
                message:
                    "--frames: 5..2 has no frames: the end must be past the start (A..B excludes B)"
                        .into()
            }
        );
        let mut bad = job();
        bad.timeout = 0.0;
        assert_eq!(error(&bad).field(), Field::Timeout);
        let mut bad = job();
        bad.region = Some("0,0,8".into());
        assert_eq!(
            error(&bad).to_string(),
            "--region: expected four numbers X0,Y0,X1,Y1, got \"0,0,8\""
        );
        // Found by the request's own check: a PNG of a beauty not rendered.
        let mut bad = job();
        bad.aov = Some("steps".into());
        bad.png = Some(bad.output.with_extension("png"));
        let err = error(&bad);
        assert_eq!(err.field(), Field::Png);
        assert!(
            err.to_string().starts_with("--png writes the beauty"),
            "{err}"
        );
        // Found by the sequence: every frame into one file.
        let mut bad = job();
        bad.frames = Some("0..3".into());
        let err = error(&bad);
        assert_eq!(err.field(), Field::Output);
        assert!(
            err.to_string()
                .starts_with("-o/--output: 3 frames would all write"),
            "{err}"
        );
    }

    #[test]
    fn fields_that_exclude_or_need_one_another_conflict() {
        let mut bad = job();
        bad.time = Some(1.0);
        bad.frames = Some("0..2".into());
        assert_eq!(
            error(&bad),
            PlanError::Conflict {
                field: Field::Time,
                other: Field::Frames,
                message:
                    "--time: cannot be used with --frames, which sets each frame's time from --fps"
                        .into()
            }
        );
        let mut bad = job();
        bad.shard = Some("0/2".into());
        bad.shard_count = Some(2);
        assert!(matches!(
            error(&bad),
            PlanError::Conflict {
                field: Field::ShardCount,
                other: Field::Shard,
                ..
            }
        ));
    }

    #[test]
    fn scene_errors_name_the_field_that_loads_or_changes_the_scene() {
        let mut bad = job();
        bad.scene = bad.output.with_file_name("no-such-scene.toml");
        let err = error(&bad);
        assert!(
            matches!(&err, PlanError::Scene { field: Field::Scene, error } if error.message.starts_with("cannot read the scene file")),
            "{err:?}"
        );
        let mut bad = job();
        bad.set = vec!["render.width=0".into()];
        let err = error(&bad);
        assert!(
            matches!(
                &err,
                PlanError::Scene {
                    field: Field::Set,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            err.to_string().starts_with("--set render.width=0: "),
            "{err}"
        );
        // An override that does not parse is the field's value.
        let mut bad = job();
        bad.set = vec!["no-equals-sign".into()];
        let err = error(&bad);
        assert!(
            matches!(&err, PlanError::Invalid { field: Field::Set, message } if message.starts_with("--set no-equals-sign: ")),
            "{err:?}"
        );
    }

    #[test]
    fn a_sequence_plans_its_shards_frames() {
        let mut sequence = job();
        sequence.output = sequence.output.with_file_name("frame_##.exr");
        sequence.frames = Some("0..5".into());
        sequence.fps = Some(10.0);
        sequence.shard = Some("1/2".into());
        let plan = plan(&sequence, |_| None).unwrap();
        let frames: Vec<u32> = plan.frames.iter().map(|f| f.frame).collect();
        assert_eq!(frames, [1, 3]);
        assert_eq!(plan.frames[1].request.scene.time, 0.3);
        assert_eq!(
            plan.frames[1].request.exr,
            sequence.output.with_file_name("frame_03.exr")
        );
        assert_eq!((plan.fps, plan.skipped, plan.frame_count()), (10.0, 0, 2));
        assert_eq!(plan.outputs.len(), 2);
    }
}
