//! The library's error: one variant per stage a render goes through.

use crate::cpu::UserCodeScene;
use crate::output::OutputError;
use crate::plan::PlanError;
use crate::render::RenderError;
use crate::scene::SceneError;
use crate::vk::VkError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Vulkan(#[from] VkError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Cpu(#[from] UserCodeScene),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("the Vulkan validation layer reported {0} error(s); no output was written")]
    Validation(usize),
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
        frame: u32,
        time: f32,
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
