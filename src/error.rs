//! The library's error: one variant per stage a render goes through.

use crate::cpu::UserCodeScene;
use crate::job_field::PlanError;
use crate::output::OutputError;
use crate::render::RenderError;
use crate::scene::SceneError;
use crate::vk::VkError;

/// Why a render, from scene file to output files, failed; each variant
/// shows its stage's own message.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scene file could not be read, parsed or compiled.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The Vulkan layer failed: no device, out of memory, a timeout, ...
    #[error(transparent)]
    Vulkan(#[from] VkError),
    /// The renderer refused the scene or settings, or its dispatches failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The CPU reference was asked to render a scene with user WGSL, which
    /// it cannot run.
    #[error(transparent)]
    Cpu(#[from] UserCodeScene),
    /// Encoding or writing an output file failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The validation layer reported errors (their count) during the render.
    #[error("the Vulkan validation layer reported {0} error(s); no output was written")]
    Validation(usize),
    /// Render settings that contradict each other or the scene; the message
    /// says which.
    #[error("{0}")]
    Settings(String),
    /// A request that cannot be rendered as asked; it names the field.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// An output writer stopped early; its own error is reported instead.
    #[error("an output writer stopped")]
    WriterStopped,
    /// A frame of a sequence failed; the frames before it were written.
    #[error("frame {frame} (t = {time} s)")]
    Frame {
        /// The frame number.
        frame: u32,
        /// The scene time of that frame, in seconds.
        time: f32,
        /// Why it failed.
        #[source]
        source: Box<Error>,
    },
}

impl Error {
    /// Whether the device is gone (lost, or abandoned with work still
    /// running), so that rendering again needs a new session.
    pub fn loses_device(&self) -> bool {
        match self {
            Error::Vulkan(err) | Error::Render(RenderError::Vulkan(err)) => err.loses_device(),
            Error::Frame { source, .. } => source.loses_device(),
            _ => false,
        }
    }
}
