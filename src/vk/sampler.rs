//! Samplers: how the kernel's `textureSampleLevel` filters and wraps the
//! images it samples. vkmarch's are all linear, between texels and between
//! mip levels, and differ only in what they do at the image's edges.

use std::sync::Arc;

use ash::vk;

use super::{Call, Device, VkResult};

/// What a sampler does with coordinates outside [0, 1] along one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AddressMode {
    /// The image repeats.
    Repeat,
    /// The edge texels extend.
    ClampToEdge,
}

impl AddressMode {
    fn raw(self) -> vk::SamplerAddressMode {
        match self {
            AddressMode::Repeat => vk::SamplerAddressMode::REPEAT,
            AddressMode::ClampToEdge => vk::SamplerAddressMode::CLAMP_TO_EDGE,
        }
    }
}

/// A sampler, destroyed with its owner.
pub struct Sampler {
    device: Arc<Device>,
    pub(super) raw: vk::Sampler,
}

impl Sampler {
    /// A sampler that filters linearly between texels and between mip
    /// levels, with address mode `u` across and `v` down, normalised
    /// coordinates, no anisotropy, and every level of the image reachable
    /// (the level of detail is clamped to the image's own chain).
    pub fn linear(device: &Arc<Device>, u: AddressMode, v: AddressMode) -> VkResult<Self> {
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(vk::Filter::LINEAR)
            .min_filter(vk::Filter::LINEAR)
            .mipmap_mode(vk::SamplerMipmapMode::LINEAR)
            .address_mode_u(u.raw())
            .address_mode_v(v.raw())
            .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .mip_lod_bias(0.0)
            .anisotropy_enable(false)
            .compare_enable(false)
            .min_lod(0.0)
            .max_lod(vk::LOD_CLAMP_NONE)
            .unnormalized_coordinates(false);
        // SAFETY: the device is alive and `info` is fully initialised.
        let raw = unsafe { device.raw.create_sampler(&info, None) }.call("vkCreateSampler")?;
        Ok(Self {
            device: Arc::clone(device),
            raw,
        })
    }

    /// Names the sampler for validation messages and capture tools.
    pub fn named(self, name: &str) -> Self {
        self.device.set_name(self.raw, name);
        self
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        // SAFETY: an owned handle of this device; every descriptor set
        // naming it holds an Arc of it, and submissions using those sets
        // are waited for.
        unsafe { self.device.raw.destroy_sampler(self.raw, None) };
    }
}
