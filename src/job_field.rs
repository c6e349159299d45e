//! The fields of a render job, one row each: the job's field and its
//! type, its command-line flag, its batch-manifest key and, for a field
//! that overrides a scene setting, the setting's key in the scene. From
//! the rows come [`RenderJob`], [`Field`] (what a [`PlanError`] names) and
//! the scene values a job sets, which the planner applies as `--set`
//! applies its overrides. Below the job and the planner, since both check
//! requests against them: the planner (`plan`) builds requests that `job`
//! runs, and `job` and `sequence` refuse a request with the field at fault.

use std::fmt;
use std::path::PathBuf;

use crate::output::{ExrCompression, ToneMap};
use crate::scene::{Filter, SceneError, Specialize, Tracer};

#[cfg(feature = "cli")]
mod spec;

/// `tile`'s default: the renderer picks by device.
pub const DEFAULT_TILE: &str = "auto";
/// `timeout`'s default, in seconds.
pub const DEFAULT_TIMEOUT: f64 = 60.0;

/// A value named by one of a few words on the command line and in a
/// manifest (`--filter gaussian`): the names are its serde names.
pub trait Choice: Copy + serde::Serialize + 'static {
    /// Every value, in the order messages list them.
    const ALL: &'static [Self];

    /// Its name, as a scene file writes it.
    fn name(self) -> String {
        match toml::Value::try_from(self) {
            Ok(toml::Value::String(name)) => name,
            _ => unreachable!("a choice serialises to its name"),
        }
    }
}

/// Lists each choice's values; the match makes a value added to the enum
/// and left out of the list a compile error.
macro_rules! choices {
    ($($ty:ident { $($value:ident),+ })*) => {$(
        impl Choice for $ty {
            const ALL: &'static [Self] = &[$($ty::$value),+];
        }
        const _: fn($ty) = |value| match value {
            $($ty::$value)|+ => {}
        };
    )*};
}

choices! {
    Filter { Box, Gaussian }
    Tracer { Exact, Enhanced }
    Specialize { Auto, Always, Never }
    ExrCompression { None, Rle, Zips, Zip, Piz }
    ToneMap { None, Reinhard, Aces }
}

/// `field`'s text as one of `T`'s values, with an error on one line that
/// lists them.
pub fn choose<T: Choice>(field: Field, text: Option<&str>) -> Result<Option<T>, PlanError> {
    let Some(text) = text else {
        return Ok(None);
    };
    T::ALL
        .iter()
        .find(|value| value.name() == text)
        .map(|value| Some(*value))
        .ok_or_else(|| {
            let names: Vec<String> = T::ALL.iter().map(|value| value.name()).collect();
            PlanError::invalid(
                field,
                format!(
                    "unknown value {text:?}; expected one of {}",
                    names.join(", ")
                ),
            )
        })
}

/// A field's value as the scene setting it overrides: `None` where the
/// field is not given (and the scene keeps its own).
trait SceneValue {
    fn scene_value(&self) -> Result<Option<toml::Value>, String>;
}

impl<T: serde::Serialize> SceneValue for Option<T> {
    fn scene_value(&self) -> Result<Option<toml::Value>, String> {
        self.as_ref()
            .map(toml::Value::try_from)
            .transpose()
            .map_err(|err| err.to_string())
    }
}

/// A switch sets its setting to `true`; left off, it leaves the scene's.
impl SceneValue for bool {
    fn scene_value(&self) -> Result<Option<toml::Value>, String> {
        Ok(self.then_some(toml::Value::Boolean(true)))
    }
}

/// A field's value in [`RenderJob::new`]: the row's, or the type's default.
macro_rules! default_of {
    () => {
        Default::default()
    };
    ($default:expr) => {
        $default
    };
}

/// The scene value of one row's field, if it names a scene setting (`[]`
/// where it does not), its name checked first for a choice.
macro_rules! scene_value {
    ($job:ident, $values:ident, $variant:ident, $field:ident, [], [$($choice:ty)?]) => {};
    ($job:ident, $values:ident, $variant:ident, $field:ident, [$scene:literal], []) => {
        if let Some(value) = $job
            .$field
            .scene_value()
            .map_err(|err| PlanError::invalid(Field::$variant, err))?
        {
            $values.push((Field::$variant, $scene, value));
        }
    };
    ($job:ident, $values:ident, $variant:ident, $field:ident, [$scene:literal], [$choice:ty]) => {
        if let Some(value) = choose::<$choice>(Field::$variant, $job.$field.as_deref())? {
            $values.push((Field::$variant, $scene, toml::Value::from(value.name())));
        }
    };
}

/// One row's text checked as the choice it names, if it names one.
macro_rules! check_choice {
    ($job:ident, $variant:ident, $field:ident, []) => {};
    ($job:ident, $variant:ident, $field:ident, [$choice:ty]) => {
        choose::<$choice>(Field::$variant, $job.$field.as_deref())?;
    };
}

/// Declares [`RenderJob`] and [`Field`] from one row per field of a render
/// job: its help (the doc comment) and its clap and serde attributes, for
/// the binary's `cli` feature, its
/// variant, its field and type (with `as` the choice its text names; `=`
/// its default where it is not the type's), its command-line flag and, for
/// a field over a scene setting, the setting's key in the scene. Its
/// manifest key is the field's name.
macro_rules! fields {
    ($(
        $(#[$attr:meta])*
        $variant:ident => $field:ident: $ty:ty $(as $choice:ty)? $(= $default:expr)?,
            $flag:literal $(, $scene:literal)?;
    )*) => {
        /// One render job: `render`'s flags, and a `[[job]]` of a batch
        /// manifest, which deserialises into the same type (keys are the
        /// flags' long names, defaults are the flags' defaults). Text
        /// fields are parsed and every value checked by
        /// [`plan`](crate::plan::plan), whose errors name the field; a
        /// field left `None` (or empty, or false) leaves the scene's own
        /// setting.
        ///
        /// A field's doc comment is its help, which the binary's clap
        /// shows: a build without the `cli` feature leaves both out.
        #[derive(Debug, Clone, PartialEq)]
        #[cfg_attr(feature = "cli", derive(clap::Args, serde::Deserialize))]
        #[cfg_attr(feature = "cli", serde(deny_unknown_fields))]
        #[cfg_attr(not(feature = "cli"), allow(missing_docs))]
        pub struct RenderJob {
            $(
                $(#[cfg_attr(feature = "cli", $attr)])*
                pub $field: $ty,
            )*
        }

        impl RenderJob {
            /// `scene` into the EXR `output`, every other field at its default.
            pub fn new(scene: impl Into<PathBuf>, output: impl Into<PathBuf>) -> Self {
                let mut job = Self {
                    $($field: default_of!($($default)?),)*
                };
                job.scene = scene.into();
                job.output = output.into();
                job
            }

            /// Whether every text field that names a choice names one of
            /// its values: checked first, as clap would check them.
            pub(crate) fn check_choices(&self) -> Result<(), PlanError> {
                $(check_choice!(self, $variant, $field, [$($choice)?]);)*
                Ok(())
            }

            /// The scene settings the job's fields override, in row order:
            /// each field given, its setting's dotted key and its value.
            pub(crate) fn scene_values(
                &self,
            ) -> Result<Vec<(Field, &'static str, toml::Value)>, PlanError> {
                let mut values = Vec::new();
                $(scene_value!(self, values, $variant, $field, [$($scene)?], [$($choice)?]);)*
                Ok(values)
            }
        }

        /// A field of a [`RenderJob`]: what a [`PlanError`] names.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Field {
            $(
                #[doc = concat!(
                    "`", $flag, "` on the command line, `", stringify!($field),
                    "` in a manifest", $(", over `", $scene, "` in the scene",)? "."
                )]
                $variant,
            )*
        }

        impl Field {
            /// Every field, in the order of `render --help`.
            pub const ALL: &[Field] = &[$(Field::$variant,)*];

            /// Its key in a batch manifest, with `_` (a manifest may also
            /// write `-`): `frames`, `png_aov`.
            pub fn key(self) -> &'static str {
                match self {
                    $(Field::$variant => stringify!($field),)*
                }
            }

            /// Its name on `render`'s command line: the long flag
            /// (`--frames`), or `SCENE` for the scene file, which is
            /// positional.
            pub fn flag(self) -> &'static str {
                match self {
                    $(Field::$variant => $flag,)*
                }
            }
        }
    };
}

fields! {
    /// Scene file (TOML, or JSON for a .json file).
    Scene => scene: PathBuf, "SCENE";
    /// Output EXR file.
    #[arg(short, long, value_name = "OUT.exr")]
    Output => output: PathBuf, "--output";
    /// Also write a deep EXR of every beauty sample's march: a point sample
    /// per step (Z = t, the field value, the step), the colour at the hit;
    /// it flattens to the beauty (overrides output.deep).
    #[arg(long, value_name = "OUT.deep.exr")]
    Deep => deep: Option<PathBuf>, "--deep", "output.deep";
    /// Also write the beauty as an 8-bit PNG.
    #[arg(long, value_name = "OUT.png")]
    Png => png: Option<PathBuf>, "--png";
    // Its help lists the views, which the table of views gives.
    #[allow(missing_docs)]
    #[arg(long, value_name = "VIEW,...", value_delimiter = ',', help = crate::output::views::png_aov_help())]
    #[serde(default, deserialize_with = "spec::comma_list")]
    PngAov => png_aov: Vec<String>, "--png-aov";
    /// Also write each view's legend (colour bar or key, and its range in
    /// words) as <base>.<aov>.legend.png, as wide as the view.
    #[arg(long)]
    #[serde(default)]
    PngLegend => png_legend: bool, "--png-legend";
    /// Range of the step-count heatmaps (steps, steps_mean, steps_max), in
    /// the views and the contact sheet: auto (the frame's 1st to 99th
    /// percentile over every pixel, the default) or A..B steps (e.g. 0..256,
    /// the same colours in every frame).
    #[arg(long, value_name = "auto|A..B", allow_hyphen_values = true)]
    #[serde(default, deserialize_with = "spec::text")]
    HeatmapRange => heatmap_range: Option<String>, "--heatmap-range";
    /// Override the scene's width in pixels.
    #[arg(long)]
    Width => width: Option<u32>, "--width", "render.width";
    /// Override the scene's height in pixels.
    #[arg(long)]
    Height => height: Option<u32>, "--height", "render.height";
    /// AOVs to write, comma-separated; `default` is the set written without
    /// --aov (beauty, steps, depth, normal, object, termination,
    /// cryptomatte), `all` every AOV.
    #[arg(long, value_name = "AOV,...")]
    #[serde(default, deserialize_with = "spec::text")]
    Aov => aov: Option<String>, "--aov";
    /// Write render statistics as JSON.
    #[arg(long, value_name = "STATS.json")]
    Stats => stats: Option<PathBuf>, "--stats";
    /// Render the frames A..B of the animation: B is excluded (0..24 is
    /// frames 0 to 23; Blender's ranges include their end), A..=B includes
    /// it, N is one frame, and :S renders every S-th (0..=24:2 is 0, 2 ..
    /// 24). Frame f is at f/fps seconds, so at 24 fps 0..24 ends at
    /// 0.958 s, short of a key at 1 s: 0..=24 reaches it. Each run of # in
    /// an output file name becomes the zero-padded frame number
    /// (out_####.exr -> out_0007.exr).
    #[arg(long, value_name = "A..B[:S]")]
    #[serde(default, deserialize_with = "spec::text")]
    Frames => frames: Option<String>, "--frames";
    /// Frames per second of --frames [default: 24].
    #[arg(long, value_name = "FPS", allow_negative_numbers = true)]
    Fps => fps: Option<f32>, "--fps";
    /// Render a still this many seconds into the animation.
    #[arg(long, value_name = "SECONDS", allow_negative_numbers = true)]
    Time => time: Option<f32>, "--time";
    /// Render part I of N (0-based) of --frames: the frame at position k of
    /// the range goes to shard k mod N. `auto` takes the part from a Slurm
    /// job array or a Kubernetes Indexed Job (with --shard-count). A still
    /// counts as a range of one frame, which shard 0 renders.
    #[arg(long, value_name = "I/N|auto")]
    #[serde(default, deserialize_with = "spec::text")]
    Shard => shard: Option<String>, "--shard";
    /// The number of shards of `--shard auto` in a Kubernetes Indexed Job:
    /// the Job's completions.
    #[arg(long, value_name = "N")]
    ShardCount => shard_count: Option<u32>, "--shard-count";
    /// Skip frames (or the still) whose every output file already exists
    /// and was made from this scene with these settings, so that a rerun
    /// resumes where an earlier one stopped. The EXR's header is compared:
    /// the scene as parsed (a hash of its values, comments and layout
    /// aside, of the WGSL files it names and of --set), vkmarch's
    /// version, size and region, channels, compression, frame rate and
    /// every vkmarch/* setting but the device; the EXR must be whole, and
    /// the PNGs and stats beside it too. Anything else is rendered again.
    #[arg(long)]
    #[serde(default)]
    SkipExisting => skip_existing: bool, "--skip-existing";
    /// Largest tile, WxH or N for NxN pixels, each tile one GPU dispatch;
    /// auto: on a CPU driver (lavapipe) a band as wide as the image (up to
    /// 8192) of about 65,536 pixels (1920x32 at 1080p), 512 on a GPU.
    #[arg(long, default_value = DEFAULT_TILE, value_name = "WxH")]
    #[serde(
        default = "spec::default_tile",
        deserialize_with = "spec::required_text"
    )]
    Tile => tile: String = DEFAULT_TILE.to_owned(), "--tile";
    /// Seconds one tile may run on the GPU before the render fails.
    #[arg(long, default_value_t = DEFAULT_TIMEOUT, value_name = "SECONDS")]
    #[serde(default = "spec::default_timeout")]
    Timeout => timeout: f64 = DEFAULT_TIMEOUT, "--timeout";
    /// The most device memory to allocate, in MiB; past it the render fails
    /// as if the GPU were that small (for shared GPUs).
    #[arg(long, value_name = "MIB")]
    MaxDeviceMemory => max_device_memory: Option<f64>, "--max-device-memory";
    /// Compile kernels with SPIR-V debug info (OpName, OpLine into the WGSL
    /// `check --emit-wgsl` prints), for RenderDoc captures and validation
    /// messages.
    #[arg(long)]
    #[serde(default)]
    DebugInfo => debug_info: bool, "--debug-info";
    /// Trace with this WGSL kernel: a whole module as `check --emit-wgsl`
    /// prints it (edited or not), or a tracer compiled in place of
    /// shaders/trace.wgsl with the library and the scene's code. Its
    /// interface must be the renderer's; only the AOVs it writes are
    /// written (see docs/command-line.md).
    #[arg(long, value_name = "KERNEL.wgsl")]
    Kernel => kernel: Option<PathBuf>, "--kernel";
    /// Trace with this SPIR-V module as it is (from `check --emit-spirv`,
    /// edited or built by another compiler): naga validates it and its
    /// interface is checked as --kernel's; it writes every AOV group.
    #[arg(long, value_name = "KERNEL.spv")]
    Spirv => spirv: Option<PathBuf>, "--spirv";
    /// Beauty samples per pixel (overrides render.spp).
    #[arg(long, value_name = "N")]
    Spp => spp: Option<u32>, "--spp", "render.spp";
    /// How samples are weighted: box or gaussian (overrides render.filter).
    #[arg(long, value_name = "FILTER")]
    #[serde(default, deserialize_with = "spec::text")]
    Filter => filter: Option<String> as Filter, "--filter", "render.filter";
    /// How primary rays march: exact (the tutorial's loop) or enhanced
    /// (overrides render.tracer).
    #[arg(long, value_name = "TRACER")]
    #[serde(default, deserialize_with = "spec::text")]
    Tracer => tracer: Option<String> as Tracer, "--tracer", "render.tracer";
    /// The enhanced tracer's step factor, in [1, 2) (overrides render.over_relaxation).
    #[arg(long, value_name = "W", allow_negative_numbers = true)]
    OverRelaxation => over_relaxation: Option<f32>, "--over-relaxation", "render.over_relaxation";
    /// The enhanced tracer's hit threshold in pixel cones, 0 for none
    /// (overrides render.pixel_cone).
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    PixelCone => pixel_cone: Option<f32>, "--pixel-cone", "render.pixel_cone";
    /// Bake the scene's values into the kernel as constants: auto (every
    /// value the animation leaves alone, so a sequence compiles once),
    /// always (animated values too: a compile per frame) or never
    /// (overrides render.specialize).
    #[arg(long, value_name = "WHEN")]
    #[serde(default, deserialize_with = "spec::text")]
    Specialize => specialize: Option<String> as Specialize, "--specialize", "render.specialize";
    /// Misses are RGB 0, A 0 whatever the background (sets
    /// render.transparent_background): a plate to composite over.
    #[arg(long)]
    #[serde(default)]
    TransparentBackground => transparent_background: bool, "--transparent-background", "render.transparent_background";
    /// Set a scene value by its dotted path, typed and checked as the
    /// file's own value (repeatable): --set render.max_steps=128 --set
    /// object.children.0.radius=0.5; VALUE is TOML, or else a string.
    #[arg(long = "set", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    #[serde(default, deserialize_with = "spec::list")]
    Set => set: Vec<String>, "--set";
    /// The depth (Z) of misses, or inf (overrides render.miss_depth; 1e10
    /// by default, finite so that filtered depth stays a number).
    #[arg(long, value_name = "DEPTH", allow_negative_numbers = true)]
    MissDepth => miss_depth: Option<f32>, "--miss-depth", "render.miss_depth";
    /// PNG exposure in stops (overrides output.exposure); the EXR stays scene-linear.
    #[arg(long, value_name = "STOPS", allow_hyphen_values = true)]
    Exposure => exposure: Option<f32>, "--exposure", "output.exposure";
    /// EXR compression: none, rle, zips (the default), zip or piz.
    #[arg(long, value_name = "CODEC")]
    #[serde(default, deserialize_with = "spec::text")]
    ExrCompression => exr_compression: Option<String> as ExrCompression, "--exr-compression";
    /// Store these AOVs as 16-bit half floats (beauty, normal); data stays float32.
    #[arg(long, value_name = "AOV,...", value_delimiter = ',')]
    #[serde(default, deserialize_with = "spec::comma_list")]
    Half => half: Vec<String>, "--half";
    /// One EXR per AOV, <base>.<aov>.exr, instead of one holding them all.
    #[arg(long)]
    #[serde(default)]
    SplitAovs => split_aovs: bool, "--split-aovs";
    /// Every AOV side by side in one labelled PNG.
    #[arg(long, value_name = "SHEET.png")]
    ContactSheet => contact_sheet: Option<PathBuf>, "--contact-sheet";
    /// Render only the pixels from (X0, Y0) up to, not including, (X1, Y1):
    /// an EXR whose data window is that region of the whole image.
    #[arg(long, value_name = "X0,Y0,X1,Y1")]
    #[serde(default, deserialize_with = "spec::text")]
    Region => region: Option<String>, "--region";
    /// The PNG's tone curve: none, reinhard or aces (overrides output.tone_map).
    #[arg(long, value_name = "CURVE")]
    #[serde(default, deserialize_with = "spec::text")]
    ToneMap => tone_map: Option<String> as ToneMap, "--tone-map", "output.tone_map";
    /// Once every frame is written, a preview movie of the sequence's
    /// beauty PNGs (--png OUT_####.png), MP4 (H.264) or GIF, at --fps over
    /// the frame step; made by ffmpeg (Debian's package `ffmpeg`).
    #[arg(long, value_name = "OUT.mp4|OUT.gif")]
    Movie => movie: Option<PathBuf>, "--movie";
    /// Let the scene read only files inside its own folder, after symbolic
    /// links: every WGSL file and image it names must resolve there, or the
    /// scene is refused (for scenes from others, as on a render farm).
    #[arg(long)]
    #[serde(default)]
    Confine => confine: bool, "--confine";
}

impl Field {
    /// The field as messages name it: its flag, with the short one where
    /// it has one (`-o/--output`).
    pub fn flags(self) -> &'static str {
        match self {
            Field::Output => "-o/--output",
            Field::Deep => "--deep/output.deep",
            other => other.flag(),
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.flags())
    }
}

/// Why a render job cannot be planned. Each names its field; its message
/// is the whole sentence a user reads, naming the field by its flag.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The field's value does not parse, is out of range, or is not what
    /// the scene and the other fields allow.
    #[error("{message}")]
    Invalid {
        /// The field whose value is wrong.
        field: Field,
        /// The sentence, `--flag: what is wrong`.
        message: String,
    },
    /// The field is given with `other`, which it cannot go with, or
    /// without `other`, which it needs.
    #[error("{message}")]
    Conflict {
        /// The field that cannot be given so.
        field: Field,
        /// The field it clashes with or needs.
        other: Field,
        /// The sentence, `--flag: why`.
        message: String,
    },
    /// The scene cannot be loaded (`Scene`), or cannot be changed as the
    /// field asks (`Set`, `Time`, `Frames`).
    #[error("{error}")]
    Scene {
        /// The field that loads or changes the scene.
        field: Field,
        /// Where in which file, and what.
        error: SceneError,
    },
}

impl PlanError {
    /// `field`'s value is wrong: `--flag: {detail}`.
    pub fn invalid(field: Field, detail: impl fmt::Display) -> Self {
        PlanError::Invalid {
            field,
            message: format!("{}: {detail}", field.flags()),
        }
    }

    /// `field`'s value is wrong, in a sentence of its own.
    pub(crate) fn sentence(field: Field, message: String) -> Self {
        PlanError::Invalid { field, message }
    }

    pub(crate) fn conflict(field: Field, other: Field, detail: &str) -> Self {
        PlanError::Conflict {
            field,
            other,
            message: format!("{}: {detail}", field.flags()),
        }
    }

    /// The field at fault.
    pub fn field(&self) -> Field {
        match self {
            PlanError::Invalid { field, .. }
            | PlanError::Conflict { field, .. }
            | PlanError::Scene { field, .. } => *field,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_choice_is_one_of_its_names_as_a_scene_writes_them() {
        let names = |all: &[ExrCompression]| all.iter().map(|c| c.name()).collect::<Vec<_>>();
        assert_eq!(
            names(ExrCompression::ALL),
            ["none", "rle", "zips", "zip", "piz"]
        );
        assert_eq!(
            choose::<Filter>(Field::Filter, Some("gaussian")),
            Ok(Some(Filter::Gaussian))
        );
        assert_eq!(choose::<Filter>(Field::Filter, None), Ok(None));
        assert_eq!(
            choose::<Tracer>(Field::Tracer, Some("fast"))
                .unwrap_err()
                .to_string(),
            "--tracer: unknown value \"fast\"; expected one of exact, enhanced"
        );
    }

    #[test]
    fn the_fields_over_scene_settings_give_their_keys_and_values() {
        let mut job = RenderJob::new("scene.toml", "out.exr");
        assert_eq!(job.scene_values(), Ok(Vec::new()));
        job.width = Some(64);
        job.miss_depth = Some(f32::INFINITY);
        job.transparent_background = true;
        job.tone_map = Some("aces".into());
        job.frames = Some("0..4".into());
        let values = job.scene_values().unwrap();
        assert_eq!(
            values,
            [
                (Field::Width, "render.width", toml::Value::Integer(64)),
                (
                    Field::TransparentBackground,
                    "render.transparent_background",
                    toml::Value::Boolean(true)
                ),
                (
                    Field::MissDepth,
                    "render.miss_depth",
                    toml::Value::Float(f64::INFINITY)
                ),
                (Field::ToneMap, "output.tone_map", toml::Value::from("aces")),
            ]
        );
        job.tone_map = Some("filmic".into());
        assert_eq!(job.scene_values().unwrap_err().field(), Field::ToneMap);
        assert_eq!(job.check_choices().unwrap_err().field(), Field::ToneMap);
    }
}
