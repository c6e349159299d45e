//! The output settings a scene's `[output]` section holds: how the beauty
//! PNG is made from the linear beauty, and where a deep march file goes.
//! They are the encoders' settings, so they live with the encoders; the
//! scene document embeds them.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// How the beauty PNG encodes linear values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PngTransfer {
    /// Values written as they are (what the tutorial displays).
    Linear,
    /// The sRGB transfer curve.
    #[default]
    Srgb,
}

/// How the beauty PNG compresses scene-linear values into [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ToneMap {
    /// Clipped at 1.
    #[default]
    None,
    /// `x / (1 + x)` per channel.
    Reinhard,
    /// Narkowicz's fit of the ACES filmic curve.
    Aces,
}

/// `[output]`: how the beauty PNG is made from the linear beauty (the EXR
/// stays scene-linear), and where a deep march file goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// The beauty PNG's transfer curve; sRGB by default.
    pub png_transfer: PngTransfer,
    /// Stops: the PNG's values are multiplied by 2^exposure before the tone map.
    pub exposure: f32,
    /// The beauty PNG's tone curve; none (clipped at 1) by default.
    pub tone_map: ToneMap,
    /// A deep EXR of every beauty sample's march, beside the flat one
    /// (`--deep` overrides it); relative to the working directory, as
    /// `-o` is, with `#` runs for a sequence's frame number.
    pub deep: Option<PathBuf>,
}
