//! Encoders: a `Frame` becomes EXR or PNG bytes, and bytes become files that
//! appear complete or not at all. Nothing here touches Vulkan.

mod canvas;
pub mod colormap;
mod contact_sheet;
mod deep_exr;
mod deep_march;
mod exr_codec;
mod exr_file;
mod files;
mod inspect;
mod march_view;
mod png_file;
mod settings;
pub mod views;

pub(crate) use contact_sheet::encode_contact_sheet;
pub(crate) use deep_exr::DeepCompression;
pub(crate) use deep_march::{deep_compression, deep_header, write_deep_march, MarchSamples};
pub(crate) use exr_file::{
    compression_name, text_string, write_exr, ExrLayout, RecordedHeader, HALF_AOVS,
};
pub use exr_file::{
    encode_exr, ExrCompression, ExrFormat, ExrMetadata, HeaderValue, NamedText, SequenceFrame,
    REC709,
};
pub use files::{
    check_output_path, remove_stale_temporaries, OutputFolders, StagedFile, SyncingAhead,
};
pub use inspect::inspect_bytes;
pub use inspect::{inspect, Inspection, MAX_INSPECT_SAMPLES};
pub use march_view::{
    pixel_march, pixel_profile_png, row_profile_png, MarchColour, MarchStep, PixelMarch, RayMarch,
};
pub(crate) use png_file::write_beauty_png;
pub use png_file::{
    encode_beauty_png, encode_difference_png, encode_view_png, tone_map, MIN_LEGEND_WIDTH,
};
pub use settings::{OutputSection, PngTransfer, ToneMap};
pub use views::{HeatmapRange, ViewSettings, PNG_VIEWS, TERMINATION_COLOURS};

use std::io::ErrorKind;
use std::path::{Path, PathBuf};

/// Why a file could not be encoded, written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A path that cannot be used: its folder is a file, it is not a
    /// readable EXR, ...
    #[error("{path}: {message}")]
    Path {
        /// The path.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An I/O error writing a file.
    // Shown rather than chained as a source, which would print it twice.
    #[error("cannot write {path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS's error.
        error: std::io::Error,
    },
    /// The disk (or the user's quota on it) is full: said in words, with
    /// what to do, since the OS's own message names neither file nor remedy.
    #[error("cannot write {path}: {reason}; free some space there, or write the outputs to another disk")]
    NoSpace {
        /// The file.
        path: PathBuf,
        /// "no space left on the device" or "the disk quota is exceeded".
        reason: &'static str,
    },
    /// Rows streamed into a file did not fit it: a bug in the caller.
    #[error("EXR streaming failed: {0}")]
    Band(String),
    // The encoders' errors are shown, not chained as sources: theirs repeat
    // their own message as their source, which printed it three times.
    /// The exr crate failed to encode or decode.
    #[error("EXR encoding failed: {0}")]
    Exr(exr::error::Error),
    /// The png crate failed to encode.
    #[error("PNG encoding failed: {0}")]
    Png(png::EncodingError),
    /// A deep EXR's stream failed; [`OutputError::writing`] names the file.
    #[error("cannot write the deep EXR: {0}")]
    DeepIo(std::io::Error),
    /// A deep EXR does not fit what was streamed into it, or one read is
    /// not a deep scanline file vkmarch can read: what is wrong.
    #[error("deep EXR: {0}")]
    Deep(String),
    /// A PNG of an AOV the frame does not hold.
    #[error("the frame has no {0} AOV to write a PNG of; request it with --aov")]
    MissingAov(crate::film::Aov),
}

impl From<exr::error::Error> for OutputError {
    fn from(err: exr::error::Error) -> Self {
        Self::Exr(err)
    }
}

impl From<deep_exr::DeepError> for OutputError {
    fn from(err: deep_exr::DeepError) -> Self {
        match err {
            deep_exr::DeepError::Io(source) => Self::DeepIo(source),
            deep_exr::DeepError::Format(message) => Self::Deep(message),
        }
    }
}

impl From<png::EncodingError> for OutputError {
    fn from(err: png::EncodingError) -> Self {
        Self::Png(err)
    }
}

impl OutputError {
    /// A failure to write `path`; a full disk or quota gets its own message.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        let reason = match source.kind() {
            ErrorKind::StorageFull => "no space left on the device",
            ErrorKind::QuotaExceeded => "the disk quota is exceeded",
            _ => {
                return Self::Io {
                    path: path.to_owned(),
                    error: source,
                }
            }
        };
        Self::NoSpace {
            path: path.to_owned(),
            reason,
        }
    }

    /// Names `path` in an I/O failure that an encoder, which writes to a
    /// stream and knows no path, reported.
    pub fn writing(self, path: &Path) -> Self {
        match self {
            Self::Exr(exr::error::Error::Io(source))
            | Self::Png(png::EncodingError::IoError(source))
            | Self::DeepIo(source) => Self::io(path, source),
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn a_full_disk_is_said_in_words_naming_the_file() {
        let full = std::io::Error::from(ErrorKind::StorageFull);
        let err = OutputError::Exr(exr::error::Error::Io(full)).writing(Path::new("out/a.exr"));
        assert_eq!(
            err.to_string(),
            "cannot write out/a.exr: no space left on the device; free some space there, or write the outputs to another disk"
        );
        let quota = std::io::Error::from(ErrorKind::QuotaExceeded);
        let err = OutputError::Png(png::EncodingError::IoError(quota)).writing(Path::new("b.png"));
        assert!(err
            .to_string()
            .starts_with("cannot write b.png: the disk quota is exceeded;"));
        let denied = std::io::Error::from(ErrorKind::PermissionDenied);
        let err = OutputError::io(Path::new("c.json"), denied);
        assert!(matches!(err, OutputError::Io { .. }), "{err}");
        assert!(
            err.to_string().starts_with("cannot write c.json: "),
            "{err}"
        );
    }

    #[test]
    fn io_failures_are_told_once_not_again_as_sources() {
        let errors = [
            OutputError::io(Path::new("a"), ErrorKind::StorageFull.into()),
            OutputError::io(Path::new("a"), ErrorKind::PermissionDenied.into()),
            OutputError::Exr(exr::error::Error::Io(ErrorKind::Other.into())),
            OutputError::Png(png::EncodingError::IoError(ErrorKind::Other.into())),
        ];
        for err in errors {
            assert!(err.source().is_none(), "{err}");
        }
    }
}
