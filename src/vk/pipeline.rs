//! A pipeline layout (one descriptor set layout and push constants), compute
//! pipelines that share it, and descriptor sets that keep the resources they
//! point at alive.

use std::sync::Arc;

use ash::vk;

use super::{Buffer, Call, Device, SampledImage, Sampler, StorageImage, VkError, VkResult};

/// A resource bound at the binding its layout gives it (see
/// [`DescriptorSet::new`]).
pub enum Binding {
    /// A storage image (`texture_storage_2d<rgba32float, write>`).
    StorageImage(Arc<StorageImage>),
    /// A storage buffer (`var<storage>`).
    StorageBuffer(Arc<Buffer>),
    /// A uniform buffer (`var<uniform>`): its first
    /// [`max_uniform_buffer_range`](crate::vk::DeviceInfo::max_uniform_buffer_range)
    /// bytes, all a shader may declare.
    UniformBuffer(Arc<Buffer>),
    /// A sampled image (`texture_2d<f32>`), read with `textureLoad`.
    SampledImage(Arc<SampledImage>),
    /// An array of sampled images (`binding_array<texture_2d<f32>, N>`),
    /// element i the i-th image.
    SampledImages(Vec<Arc<SampledImage>>),
    /// A sampler (`sampler`).
    Sampler(Arc<Sampler>),
}

impl Binding {
    fn descriptor_type(&self) -> vk::DescriptorType {
        match self {
            Binding::StorageImage(_) => vk::DescriptorType::STORAGE_IMAGE,
            Binding::StorageBuffer(_) => vk::DescriptorType::STORAGE_BUFFER,
            Binding::UniformBuffer(_) => vk::DescriptorType::UNIFORM_BUFFER,
            Binding::SampledImage(_) | Binding::SampledImages(_) => {
                vk::DescriptorType::SAMPLED_IMAGE
            }
            Binding::Sampler(_) => vk::DescriptorType::SAMPLER,
        }
    }

    /// Descriptors it fills: an array's length, else 1.
    fn count(&self) -> u32 {
        match self {
            Binding::SampledImages(images) => images.len() as u32,
            _ => 1,
        }
    }
}

/// One binding of set 0 in a [`PipelineLayout`]: its number, its
/// descriptor type, and how many descriptors (above 1 for an array).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayoutBinding {
    /// The binding number, WGSL's `@binding(N)`.
    pub binding: u32,
    /// What it binds.
    pub ty: vk::DescriptorType,
    /// Descriptors in it: the array's length, 1 for a single resource.
    pub count: u32,
}

/// Bindings of set 0 with the given numbers, types and counts, plus push
/// constants.
pub struct PipelineLayout {
    device: Arc<Device>,
    set_layout: vk::DescriptorSetLayout,
    pub(super) raw: vk::PipelineLayout,
    bindings: Vec<LayoutBinding>,
    push_constant_size: u32,
}

impl PipelineLayout {
    /// Bindings 0.. of set 0 of types `bindings`, one descriptor each,
    /// visible to compute, and `push_constant_size` bytes of push
    /// constants. Fails with [`VkError::Unsupported`] when the device
    /// allows fewer push-constant bytes.
    pub fn new(
        device: &Arc<Device>,
        bindings: &[vk::DescriptorType],
        push_constant_size: u32,
    ) -> VkResult<Self> {
        let bindings: Vec<LayoutBinding> = bindings
            .iter()
            .enumerate()
            .map(|(i, ty)| LayoutBinding {
                binding: i as u32,
                ty: *ty,
                count: 1,
            })
            .collect();
        Self::with_bindings(device, &bindings, push_constant_size)
    }

    /// As [`new`](Self::new), with each binding's number and count given:
    /// numbers may leave gaps, and arrays hold several descriptors.
    pub fn with_bindings(
        device: &Arc<Device>,
        bindings: &[LayoutBinding],
        push_constant_size: u32,
    ) -> VkResult<Self> {
        let limit = device.info().max_push_constants_size;
        if push_constant_size > limit {
            return Err(VkError::Unsupported(format!(
                "the kernel needs {push_constant_size} bytes of push constants; this device allows {limit}"
            )));
        }
        let mut pipeline = Self {
            device: Arc::clone(device),
            set_layout: vk::DescriptorSetLayout::null(),
            raw: vk::PipelineLayout::null(),
            bindings: bindings.to_vec(),
            push_constant_size,
        };
        let layout_bindings: Vec<_> = bindings
            .iter()
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b.binding)
                    .descriptor_type(b.ty)
                    .descriptor_count(b.count)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let set_layout_info =
            vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings);
        // SAFETY: the device is alive; the info points at locals.
        pipeline.set_layout = unsafe {
            device
                .raw
                .create_descriptor_set_layout(&set_layout_info, None)
        }
        .call("vkCreateDescriptorSetLayout")?;
        let ranges = [vk::PushConstantRange {
            stage_flags: vk::ShaderStageFlags::COMPUTE,
            offset: 0,
            size: push_constant_size,
        }];
        let set_layouts = [pipeline.set_layout];
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&set_layouts)
            .push_constant_ranges(if push_constant_size > 0 {
                &ranges[..]
            } else {
                &[]
            });
        // SAFETY: the set layout is live; the info points at locals.
        pipeline.raw = unsafe { device.raw.create_pipeline_layout(&layout_info, None) }
            .call("vkCreatePipelineLayout")?;
        Ok(pipeline)
    }

    /// Names the layout and its set layout for validation messages and capture tools.
    pub fn named(self, name: &str) -> Self {
        self.device.set_name(self.raw, name);
        self.device
            .set_name(self.set_layout, &format!("{name} (descriptor set layout)"));
        self
    }

    /// Bytes of push constants the layout declares.
    pub fn push_constant_size(&self) -> u32 {
        self.push_constant_size
    }
}

impl Drop for PipelineLayout {
    fn drop(&mut self) {
        // SAFETY: owned handles of this device; every pipeline and descriptor
        // set made with this layout holds an Arc to it and is gone.
        unsafe {
            self.device.raw.destroy_pipeline_layout(self.raw, None);
            self.device
                .raw
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// A compute pipeline made with a [`PipelineLayout`], which it keeps alive.
pub struct ComputePipeline {
    pub(super) layout: Arc<PipelineLayout>,
    pub(super) raw: vk::Pipeline,
}

impl ComputePipeline {
    /// Builds a pipeline from a kernel naga compiled and validated (the only
    /// SPIR-V a safe caller can hand the driver), whose entry point uses
    /// `layout`'s bindings and push constants.
    pub fn new(layout: &Arc<PipelineLayout>, kernel: &crate::shader::Compiled) -> VkResult<Self> {
        Self::create(layout, kernel, vk::PipelineCreateFlags::empty())
    }

    /// [`new`](Self::new), asking the driver to keep its statistics and
    /// internal representations of the pipeline for [`executables`](Self::executables).
    pub fn capturing_executables(
        layout: &Arc<PipelineLayout>,
        kernel: &crate::shader::Compiled,
    ) -> VkResult<Self> {
        if !layout.device.describes_executables() {
            return Err(VkError::Unsupported(format!(
                "{} lacks VK_KHR_pipeline_executable_properties, so its driver cannot describe its pipelines",
                layout.device.info().name
            )));
        }
        Self::create(
            layout,
            kernel,
            vk::PipelineCreateFlags::CAPTURE_STATISTICS_KHR
                | vk::PipelineCreateFlags::CAPTURE_INTERNAL_REPRESENTATIONS_KHR,
        )
    }

    fn create(
        layout: &Arc<PipelineLayout>,
        kernel: &crate::shader::Compiled,
        flags: vk::PipelineCreateFlags,
    ) -> VkResult<Self> {
        let device = &layout.device;
        let words = kernel.words();
        let entry = std::ffi::CString::new(kernel.entry_point.as_str())
            .map_err(|_| VkError::Spirv("entry point name contains NUL".into()))?;
        if words.first() != Some(&0x0723_0203) {
            return Err(VkError::Spirv("missing the SPIR-V magic number".into()));
        }
        let mut pipeline = Self {
            layout: Arc::clone(layout),
            raw: vk::Pipeline::null(),
        };
        let module_info = vk::ShaderModuleCreateInfo::default().code(words);
        // SAFETY: `words` is SPIR-V written by naga from a validated module.
        let module = unsafe { device.raw.create_shader_module(&module_info, None) }
            .call("vkCreateShaderModule")?;
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(&entry);
        let infos = [vk::ComputePipelineCreateInfo::default()
            .flags(flags)
            .stage(stage)
            .layout(layout.raw)];
        // SAFETY: module and layout are live; the info points at locals.
        let created = unsafe {
            device
                .raw
                .create_compute_pipelines(vk::PipelineCache::null(), &infos, None)
        };
        // SAFETY: the module is only needed while the pipeline is created.
        unsafe { device.raw.destroy_shader_module(module, None) };
        pipeline.raw = created
            .map_err(|(_, result)| result)
            .call("vkCreateComputePipelines")?[0];
        Ok(pipeline)
    }
}

/// One executable of a pipeline as the driver describes it
/// (VK_KHR_pipeline_executable_properties): its statistics, and its
/// internal representations (for lavapipe, NIR and LLVM IR).
#[derive(Debug, Clone, PartialEq)]
pub struct Executable {
    /// The driver's name for the executable.
    pub name: String,
    /// The driver's description of it.
    pub description: String,
    /// Invocations per subgroup the executable runs with.
    pub subgroup_size: u32,
    /// What the driver counted (registers, instructions, ..).
    pub statistics: Vec<ExecutableStatistic>,
    /// Internal representations the driver kept (IR, assembly).
    pub representations: Vec<Representation>,
}

/// One statistic of an [`Executable`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExecutableStatistic {
    /// The driver's name for it.
    pub name: String,
    /// What it counts.
    pub description: String,
    /// The value as the driver typed it, printed.
    pub value: String,
}

/// One internal representation of an [`Executable`].
#[derive(Debug, Clone, PartialEq)]
pub struct Representation {
    /// The driver's name for it (`NIR`, `LLVM IR`, ..).
    pub name: String,
    /// What it is.
    pub description: String,
    /// Text, or a note of how many bytes of binary data the driver gave.
    pub text: String,
}

fn c_text(bytes: &[std::ffi::c_char]) -> String {
    // The driver's fixed-size arrays are NUL-terminated.
    let bytes: Vec<u8> = bytes
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as u8)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

impl ComputePipeline {
    /// What the driver made of the pipeline, which must have been created
    /// with [`capturing_executables`](Self::capturing_executables).
    pub fn executables(&self) -> VkResult<Vec<Executable>> {
        let device = &self.layout.device;
        let Some(loader) = &device.executables else {
            return Err(VkError::Unsupported(
                "the device lacks VK_KHR_pipeline_executable_properties".into(),
            ));
        };
        let pipeline_info = vk::PipelineInfoKHR::default().pipeline(self.raw);
        // SAFETY: the pipeline is live and the extension enabled.
        let properties = unsafe { loader.get_pipeline_executable_properties(&pipeline_info) }
            .call("vkGetPipelineExecutablePropertiesKHR")?;
        let mut executables = Vec::new();
        for (index, property) in properties.iter().enumerate() {
            let info = vk::PipelineExecutableInfoKHR::default()
                .pipeline(self.raw)
                .executable_index(index as u32);
            // SAFETY: as above; `index` is one of the pipeline's executables.
            let statistics = unsafe { loader.get_pipeline_executable_statistics(&info) }
                .call("vkGetPipelineExecutableStatisticsKHR")?
                .iter()
                .map(|statistic| ExecutableStatistic {
                    name: c_text(&statistic.name),
                    description: c_text(&statistic.description),
                    // SAFETY: the union member read is the one `format` names.
                    value: unsafe {
                        match statistic.format {
                            vk::PipelineExecutableStatisticFormatKHR::BOOL32 => {
                                (statistic.value.b32 == vk::TRUE).to_string()
                            }
                            vk::PipelineExecutableStatisticFormatKHR::INT64 => {
                                statistic.value.i64.to_string()
                            }
                            vk::PipelineExecutableStatisticFormatKHR::UINT64 => {
                                statistic.value.u64.to_string()
                            }
                            _ => statistic.value.f64.to_string(),
                        }
                    },
                })
                .collect();
            executables.push(Executable {
                name: c_text(&property.name),
                description: c_text(&property.description),
                subgroup_size: property.subgroup_size,
                statistics,
                representations: self.representations(loader, &info)?,
            });
        }
        Ok(executables)
    }

    /// The driver's internal representations of one executable: a first
    /// call for their sizes, a second into buffers of those sizes.
    fn representations(
        &self,
        loader: &ash::khr::pipeline_executable_properties::Device,
        info: &vk::PipelineExecutableInfoKHR<'_>,
    ) -> VkResult<Vec<Representation>> {
        // SAFETY: as in `executables`; the data pointers are null, so the
        // driver writes only the sizes.
        let mut sized = unsafe { loader.get_pipeline_executable_internal_representations(info) }
            .call("vkGetPipelineExecutableInternalRepresentationsKHR")?;
        let mut buffers: Vec<Vec<u8>> = sized.iter().map(|r| vec![0; r.data_size]).collect();
        for (representation, buffer) in sized.iter_mut().zip(&mut buffers) {
            representation.p_data = buffer.as_mut_ptr().cast();
        }
        let mut count = sized.len() as u32;
        // SAFETY: `sized` holds `count` structures, each pointing at a live
        // buffer of the size the driver gave for it.
        unsafe {
            (loader
                .fp()
                .get_pipeline_executable_internal_representations_khr)(
                loader.device(),
                info,
                &mut count,
                sized.as_mut_ptr(),
            )
        }
        .result()
        .call("vkGetPipelineExecutableInternalRepresentationsKHR")?;
        Ok(sized
            .iter()
            .zip(&buffers)
            .take(count as usize)
            .map(|(representation, buffer)| {
                let data = &buffer[..representation.data_size.min(buffer.len())];
                let text = if representation.is_text == vk::TRUE {
                    let end = data.iter().position(|&b| b == 0).unwrap_or(data.len());
                    String::from_utf8_lossy(&data[..end]).into_owned()
                } else {
                    format!("({} bytes of binary data)", data.len())
                };
                Representation {
                    name: c_text(&representation.name),
                    description: c_text(&representation.description),
                    text,
                }
            })
            .collect())
    }

    /// Names the pipeline for validation messages and capture tools.
    pub fn named(self, name: &str) -> Self {
        self.layout.device.set_name(self.raw, name);
        self
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        // SAFETY: an owned handle of this device, not in use (submissions are
        // waited for); a null handle from a failed construction is ignored.
        unsafe { self.layout.device.raw.destroy_pipeline(self.raw, None) };
    }
}

/// A descriptor set (with its own pool) bound to resources it keeps alive.
pub struct DescriptorSet {
    layout: Arc<PipelineLayout>,
    pool: vk::DescriptorPool,
    pub(super) raw: vk::DescriptorSet,
    pub(super) bindings: Vec<Binding>,
}

impl DescriptorSet {
    /// Names the set and its pool for validation messages and capture tools.
    pub fn named(self, name: &str) -> Self {
        let device = &self.layout.device;
        device.set_name(self.raw, name);
        device.set_name(self.pool, &format!("{name} (pool)"));
        self
    }

    /// A set from its own pool, binding `bindings[i]` at the layout's i-th
    /// binding. Fails with [`VkError::Unsupported`] when their types or
    /// counts differ from the layout's.
    pub fn new(layout: &Arc<PipelineLayout>, bindings: Vec<Binding>) -> VkResult<Self> {
        let device = &layout.device;
        let given: Vec<_> = bindings
            .iter()
            .map(|b| (b.descriptor_type(), b.count()))
            .collect();
        let expected: Vec<_> = layout.bindings.iter().map(|b| (b.ty, b.count)).collect();
        if given != expected {
            return Err(VkError::Unsupported(format!(
                "descriptor types and counts {given:?} do not match the pipeline layout's {expected:?}"
            )));
        }
        let sizes: Vec<_> = given
            .iter()
            .filter(|(_, count)| *count > 0)
            .map(|(ty, count)| vk::DescriptorPoolSize {
                ty: *ty,
                descriptor_count: *count,
            })
            .collect();
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes);
        // SAFETY: the device is alive; the info points at locals.
        let pool = unsafe { device.raw.create_descriptor_pool(&pool_info, None) }
            .call("vkCreateDescriptorPool")?;
        let mut set = Self {
            layout: Arc::clone(layout),
            pool,
            raw: vk::DescriptorSet::null(),
            bindings: Vec::new(),
        };
        let layouts = [layout.set_layout];
        let alloc_info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        // SAFETY: pool and layout are live; the pool has room for exactly this set.
        set.raw = unsafe { device.raw.allocate_descriptor_sets(&alloc_info) }
            .call("vkAllocateDescriptorSets")?[0];

        let image_infos: Vec<Vec<vk::DescriptorImageInfo>> = bindings
            .iter()
            .map(|b| match b {
                Binding::StorageImage(image) => vec![vk::DescriptorImageInfo::default()
                    .image_view(image.view)
                    .image_layout(vk::ImageLayout::GENERAL)],
                Binding::SampledImage(image) => vec![vk::DescriptorImageInfo::default()
                    .image_view(image.view)
                    .image_layout(vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL)],
                Binding::SampledImages(images) => images
                    .iter()
                    .map(|image| {
                        vk::DescriptorImageInfo::default()
                            .image_view(image.view)
                            .image_layout(vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL)
                    })
                    .collect(),
                Binding::Sampler(sampler) => {
                    vec![vk::DescriptorImageInfo::default().sampler(sampler.raw)]
                }
                Binding::StorageBuffer(_) | Binding::UniformBuffer(_) => Vec::new(),
            })
            .collect();
        let buffer_infos: Vec<_> = bindings
            .iter()
            .map(|b| match b {
                Binding::StorageBuffer(buffer) => vk::DescriptorBufferInfo::default()
                    .buffer(buffer.raw)
                    .offset(0)
                    .range(vk::WHOLE_SIZE),
                Binding::UniformBuffer(buffer) => vk::DescriptorBufferInfo::default()
                    .buffer(buffer.raw)
                    .offset(0)
                    .range(
                        buffer
                            .size()
                            .min(u64::from(device.info().max_uniform_buffer_range)),
                    ),
                Binding::StorageImage(_)
                | Binding::SampledImage(_)
                | Binding::SampledImages(_)
                | Binding::Sampler(_) => vk::DescriptorBufferInfo::default(),
            })
            .collect();
        let writes: Vec<_> = bindings
            .iter()
            .zip(&layout.bindings)
            .enumerate()
            .filter(|(_, (b, _))| b.count() > 0)
            .map(|(i, (b, at))| {
                let write = vk::WriteDescriptorSet::default()
                    .dst_set(set.raw)
                    .dst_binding(at.binding)
                    .descriptor_type(b.descriptor_type());
                match b {
                    Binding::StorageImage(_)
                    | Binding::SampledImage(_)
                    | Binding::SampledImages(_)
                    | Binding::Sampler(_) => write.image_info(&image_infos[i]),
                    Binding::StorageBuffer(_) | Binding::UniformBuffer(_) => {
                        write.buffer_info(std::slice::from_ref(&buffer_infos[i]))
                    }
                }
            })
            .collect();
        // SAFETY: the set is freshly allocated and unused; every resource is live
        // and kept alive by `set` from here on.
        unsafe { device.raw.update_descriptor_sets(&writes, &[]) };
        set.bindings = bindings;
        Ok(set)
    }
}

impl Drop for DescriptorSet {
    fn drop(&mut self) {
        // SAFETY: destroying the pool frees its set; no submitted work uses it.
        unsafe {
            self.layout
                .device
                .raw
                .destroy_descriptor_pool(self.pool, None)
        };
    }
}
