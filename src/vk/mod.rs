//! The only module with `unsafe`: a small, owned layer over raw `ash`.
//!
//! Every Vulkan handle has exactly one owner whose `Drop` destroys it. Owners
//! hold an `Arc` of what they were created from (a buffer holds its device, the
//! device holds its instance), so destruction always runs in reverse creation
//! order, and a half-built owner starts from null handles, which Vulkan's
//! destroy calls accept, so an error midway through construction leaks nothing.

#![allow(unsafe_code)]

mod command;
mod context;
mod host_memory;
mod memory;
mod pipeline;
mod sampler;
mod sync;

use ash::vk;

pub use command::{Commands, Finished, GpuCommand};
pub use context::{
    Device, DeviceInfo, DeviceKind, DeviceSelector, Instance, InstanceOptions, ValidationLog,
    LOG_TARGET,
};
pub use memory::{
    Buffer, ImageLevel, MemoryLocation, MipChain, SampledImage, StorageImage, UploadRegion,
};
pub use pipeline::{
    Binding, ComputePipeline, DescriptorSet, Executable, ExecutableStatistic, LayoutBinding,
    PipelineLayout, Representation,
};
pub use sampler::{AddressMode, Sampler};

/// Errors from the Vulkan layer, each naming what failed and what to try.
#[derive(Debug, thiserror::Error)]
pub enum VkError {
    #[error(
        "cannot load the Vulkan loader (libvulkan.so.1): {0}; install a Vulkan loader and driver, \
         e.g. `apt-get install libvulkan1 mesa-vulkan-drivers` on Debian"
    )]
    /// The system's Vulkan loader could not be loaded; the loader's message.
    Loader(String),
    /// A Vulkan call returned an error code.
    #[error("{call} failed: {result}{}", hint(*result))]
    Call {
        /// The Vulkan function, e.g. `vkQueueSubmit`.
        call: &'static str,
        /// What it returned.
        result: vk::Result,
    },
    #[error(
        "no Vulkan device with a compute queue was found; install a driver \
         (`apt-get install mesa-vulkan-drivers` gives the lavapipe CPU device)"
    )]
    /// No physical device has a compute queue.
    NoDevice,
    /// [`DeviceSelector`] named an index or name no device has; the selector as given.
    #[error("no Vulkan device matches {0:?}; `vkmarch devices` lists them")]
    UnknownDevice(String),
    #[error(
        "validation was requested but the layer VK_LAYER_KHRONOS_validation is not installed; \
         install it (`apt-get install vulkan-validationlayers`) or render without validation"
    )]
    /// Validation was asked for and `VK_LAYER_KHRONOS_validation` is not installed.
    NoValidationLayer,
    /// Validation was asked for and the loader lacks `VK_EXT_debug_utils`.
    #[error("validation needs VK_EXT_debug_utils, which this Vulkan loader does not offer")]
    NoDebugUtils,
    #[error(
        "the validation layer offers no VK_EXT_validation_features, needed for synchronization \
         and best-practices checks; install vulkan-validationlayers 1.2.135 or newer"
    )]
    /// Validation was asked for and the layer lacks `VK_EXT_validation_features`.
    NoValidationFeatures,
    /// No memory type of the device has the properties a buffer needs.
    #[error("no memory type of the device is {wanted}; the driver cannot hold this buffer")]
    NoMemoryType {
        /// The memory properties asked for, e.g. "host-visible".
        wanted: &'static str,
    },
    #[error(
        "the GPU did not finish {what} within {timeout:?}{}; render smaller tiles, \
         use fewer steps, or allow a longer timeout",
        abandoned.map(|grace| format!(
            " and was still running {grace:?} later, so the device was abandoned \
             with its memory (rendering again needs a new device: a new process, or \
             batch's next job)"
        )).unwrap_or_default()
    )]
    /// A fence wait passed its timeout; with `abandoned`, the device is unusable.
    Timeout {
        /// The submission that was waited for.
        what: String,
        /// How long it was waited for.
        timeout: std::time::Duration,
        /// How much longer the submission was given before it was abandoned.
        abandoned: Option<std::time::Duration>,
    },
    #[error(
        "the device was abandoned after a submission that never finished; \
         start a new session (a new vkmarch process) to render again"
    )]
    /// An earlier submission never finished, so the device takes no more work.
    Abandoned,
    #[error(
        "out of device memory: vkAllocateMemory of {} returned {result:?} with {} in use{}; \
         render smaller tiles, fewer AOVs or a smaller image",
        mib(*bytes), mib(*in_use),
        limit.map(|l| format!(" (the session's limit is {})", mib(l))).unwrap_or_default()
    )]
    /// An allocation failed: the driver is out of memory, or the device's
    /// [`memory_limit`](Device::memory_limit) would be passed.
    OutOfMemory {
        /// Bytes asked for.
        bytes: u64,
        /// Bytes of device memory allocated by this device then.
        in_use: u64,
        /// The device's cap on memory, if any.
        limit: Option<u64>,
        /// The driver's result (`ERROR_OUT_OF_DEVICE_MEMORY` also when the cap refused).
        result: vk::Result,
    },
    /// A kernel that cannot become a shader module (no SPIR-V magic number, a NUL in
    /// its entry point name).
    #[error("invalid SPIR-V: {0}")]
    Spirv(String),
    /// The loader or device lacks something vkmarch needs; the message says what.
    #[error("{0}")]
    Unsupported(String),
}

impl VkError {
    /// Whether the device can take no more work: lost, or abandoned with a
    /// submission still running.
    pub fn loses_device(&self) -> bool {
        matches!(
            self,
            VkError::Abandoned
                | VkError::Timeout {
                    abandoned: Some(_),
                    ..
                }
                | VkError::Call {
                    result: vk::Result::ERROR_DEVICE_LOST,
                    ..
                }
        )
    }
}

fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1024.0 * 1024.0))
}

fn hint(result: vk::Result) -> &'static str {
    match result {
        vk::Result::ERROR_OUT_OF_DEVICE_MEMORY | vk::Result::ERROR_OUT_OF_HOST_MEMORY => {
            "; the device ran out of memory: render smaller tiles or a smaller image"
        }
        vk::Result::ERROR_DEVICE_LOST => {
            "; the driver lost the device, often because one dispatch ran too long: \
             render smaller tiles or use fewer steps"
        }
        vk::Result::ERROR_INCOMPATIBLE_DRIVER => {
            "; no Vulkan driver was found, or none supports Vulkan 1.1: install one \
             (`apt-get install mesa-vulkan-drivers` gives the lavapipe CPU driver)"
        }
        vk::Result::ERROR_INITIALIZATION_FAILED => {
            "; the Vulkan driver could not start: check that it is installed for this machine"
        }
        vk::Result::ERROR_LAYER_NOT_PRESENT => {
            "; a requested layer is missing: install vulkan-validationlayers"
        }
        vk::Result::ERROR_EXTENSION_NOT_PRESENT => "; a requested extension is missing",
        _ => "",
    }
}

/// A result whose error is [`VkError`].
pub type VkResult<T> = Result<T, VkError>;

/// Attaches the name of the Vulkan call to its error code.
trait Call<T> {
    fn call(self, name: &'static str) -> VkResult<T>;
}

impl<T> Call<T> for Result<T, vk::Result> {
    fn call(self, name: &'static str) -> VkResult<T> {
        self.map_err(|result| VkError::Call { call: name, result })
    }
}
