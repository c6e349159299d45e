//! Encoders: a `Frame` becomes EXR or PNG bytes, and bytes become files that
//! appear complete or not at all. Nothing here touches Vulkan.

mod canvas;
pub mod colormap;
mod contact_sheet;
mod exr_file;
mod files;
mod inspect;
mod png_file;

pub use contact_sheet::encode_contact_sheet;
pub use exr_file::{
    encode_exr, patch_render_time, write_exr, ExrCompression, ExrFormat, ExrLayout, ExrMetadata,
    HALF_AOVS,
};
pub use files::{check_output_path, StagedFile};
pub use inspect::{
    inspect, inspect_bytes, inspect_reader, ChannelSummary, Inspection, MAX_INSPECT_SAMPLES,
};
pub use png_file::{
    encode_beauty_png, encode_cost_heatmap_png, encode_depth_png, encode_normals_png,
    encode_steps_heatmap_png, encode_termination_png, srgb_encode, tone_map, write_beauty_png,
    TERMINATION_COLOURS,
};

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {message}")]
    Path { path: PathBuf, message: String },
    // The source is not repeated here: error chains print it after this.
    #[error("cannot write {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Rows streamed into a file did not fit it: a bug in the caller.
    #[error("EXR streaming failed: {0}")]
    Band(String),
    #[error("EXR encoding failed: {0}")]
    Exr(#[from] exr::error::Error),
    #[error("PNG encoding failed: {0}")]
    Png(#[from] png::EncodingError),
    #[error("the frame has no {0} AOV to write a PNG of; request it with --aov")]
    MissingAov(crate::film::Aov),
}
