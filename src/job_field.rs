//! The fields of a render job, each with its command-line flag and its
//! batch-manifest key, and [`PlanError`], the error that names one. Below
//! the job and the planner, since both check requests against them: the
//! planner (`plan`) builds requests that `job` runs, and `job` and
//! `sequence` refuse a request with the field at fault.

use std::fmt;

use crate::scene::SceneError;

/// Declares `Field` from one row per field of a render job: its variant,
/// its manifest key and its command-line flag.
macro_rules! fields {
    ($($(#[$doc:meta])* $variant:ident => $key:literal, $flag:literal;)*) => {
        /// A field of a [`RenderJob`](crate::plan::RenderJob): what a
        /// [`PlanError`] names.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Field {
            $(
                $(#[$doc])*
                #[doc = concat!("`", $flag, "` on the command line, `", $key, "` in a manifest.")]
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
                    $(Field::$variant => $key,)*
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
    /// The scene file.
    Scene => "scene", "SCENE";
    Output => "output", "--output";
    /// The deep march file, or the scene's `output.deep`.
    Deep => "deep", "--deep";
    Png => "png", "--png";
    PngAov => "png_aov", "--png-aov";
    PngLegend => "png_legend", "--png-legend";
    HeatmapRange => "heatmap_range", "--heatmap-range";
    Width => "width", "--width";
    Height => "height", "--height";
    Aov => "aov", "--aov";
    Stats => "stats", "--stats";
    Frames => "frames", "--frames";
    Fps => "fps", "--fps";
    Time => "time", "--time";
    Shard => "shard", "--shard";
    ShardCount => "shard_count", "--shard-count";
    SkipExisting => "skip_existing", "--skip-existing";
    Tile => "tile", "--tile";
    Timeout => "timeout", "--timeout";
    MaxDeviceMemory => "max_device_memory", "--max-device-memory";
    DebugInfo => "debug_info", "--debug-info";
    Kernel => "kernel", "--kernel";
    Spirv => "spirv", "--spirv";
    Spp => "spp", "--spp";
    Filter => "filter", "--filter";
    Tracer => "tracer", "--tracer";
    OverRelaxation => "over_relaxation", "--over-relaxation";
    PixelCone => "pixel_cone", "--pixel-cone";
    Specialize => "specialize", "--specialize";
    TransparentBackground => "transparent_background", "--transparent-background";
    Set => "set", "--set";
    MissDepth => "miss_depth", "--miss-depth";
    Exposure => "exposure", "--exposure";
    ExrCompression => "exr_compression", "--exr-compression";
    Half => "half", "--half";
    SplitAovs => "split_aovs", "--split-aovs";
    ContactSheet => "contact_sheet", "--contact-sheet";
    Region => "region", "--region";
    ToneMap => "tone_map", "--tone-map";
    Movie => "movie", "--movie";
    Confine => "confine", "--confine";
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
