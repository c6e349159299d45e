//! What `vkmarch devices` reports of the Vulkan installation: the instance
//! extensions vkmarch uses, and of each device the limits, subgroups,
//! memory, features and extensions a compute kernel meets, named as the
//! specification names them. The queries are the vk layer's (the only one
//! with `unsafe`); this module names their bits and arranges them.

use std::ffi::CStr;

use ash::vk;

use crate::vk::{DeviceInfo, Instance, VkResult};

/// The instance extensions vkmarch uses and whether the loader offers each.
pub fn instance_extensions(instance: &Instance) -> VkResult<Vec<ExtensionSupport>> {
    Ok(support(
        &instance.offered_instance_extensions()?,
        &INSTANCE_EXTENSIONS,
    ))
}

/// The limits, subgroup properties, memory heaps and types, features and
/// extensions of `device` that a compute kernel meets.
pub fn details(instance: &Instance, device: &DeviceInfo) -> VkResult<DeviceDetails> {
    let report = instance.device_report(device)?;
    let properties = &report.properties;
    let limits = properties.limits;
    let memory = &report.memory;
    let features = &report.features;
    let heap_count = memory.memory_heap_count as usize;
    let type_count = memory.memory_type_count as usize;
    Ok(DeviceDetails {
        vendor_id: properties.vendor_id,
        device_id: properties.device_id,
        driver_version: driver_version(properties.vendor_id, properties.driver_version),
        driver_version_raw: properties.driver_version,
        conformance_version: report
            .conformance_version
            .map(|c| format!("{}.{}.{}.{}", c.major, c.minor, c.subminor, c.patch)),
        limits: ComputeLimits {
            max_compute_work_group_size: limits.max_compute_work_group_size,
            max_compute_work_group_invocations: limits.max_compute_work_group_invocations,
            max_compute_work_group_count: limits.max_compute_work_group_count,
            max_compute_shared_memory_size: limits.max_compute_shared_memory_size,
            max_storage_buffer_range: limits.max_storage_buffer_range,
            max_uniform_buffer_range: limits.max_uniform_buffer_range,
            max_push_constants_size: limits.max_push_constants_size,
            max_bound_descriptor_sets: limits.max_bound_descriptor_sets,
            max_image_dimension_2d: limits.max_image_dimension2_d,
            timestamp_period: limits.timestamp_period,
            timestamp_compute_and_graphics: limits.timestamp_compute_and_graphics == vk::TRUE,
        },
        compute_queue: device.compute_queue_family.map(|family| {
            let properties = &report.queue_families[family as usize];
            QueueFamilyDetails {
                family,
                queue_count: properties.queue_count,
                queue_flags: flag_names(properties.queue_flags.as_raw(), &QUEUE_FLAGS),
                timestamp_valid_bits: properties.timestamp_valid_bits,
            }
        }),
        subgroup: report.subgroup.map(|subgroup| SubgroupDetails {
            subgroup_size: subgroup.subgroup_size,
            supported_stages: flag_names(subgroup.supported_stages.as_raw(), &SHADER_STAGES),
            supported_operations: flag_names(
                subgroup.supported_operations.as_raw(),
                &SUBGROUP_OPERATIONS,
            ),
            quad_operations_in_all_stages: subgroup.quad_operations_in_all_stages == vk::TRUE,
        }),
        memory_heaps: memory.memory_heaps[..heap_count]
            .iter()
            .enumerate()
            .map(|(index, heap)| MemoryHeapDetails {
                index,
                size: heap.size,
                flags: flag_names(heap.flags.as_raw(), &HEAP_FLAGS),
            })
            .collect(),
        memory_types: memory.memory_types[..type_count]
            .iter()
            .enumerate()
            .map(|(index, memory_type)| MemoryTypeDetails {
                index,
                heap_index: memory_type.heap_index,
                flags: flag_names(memory_type.property_flags.as_raw(), &MEMORY_FLAGS),
            })
            .collect(),
        features: FeatureDetails {
            pipeline_statistics_query: features.pipeline_statistics_query == vk::TRUE,
            shader_float64: features.shader_float64 == vk::TRUE,
            shader_int64: features.shader_int64 == vk::TRUE,
            shader_int16: features.shader_int16 == vk::TRUE,
        },
        extensions: support(&report.extensions, &DEVICE_EXTENSIONS),
    })
}

/// Everything `vkmarch devices --verbose` shows of a device beyond its
/// `DeviceInfo`: what a compute kernel may use. Keys serialise as Vulkan
/// names them (`maxComputeWorkGroupInvocations`), so that `--json` reads
/// like the specification and `vulkaninfo`.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct DeviceDetails {
    /// PCI vendor id (`vendorID`).
    #[serde(rename = "vendorID")]
    pub vendor_id: u32,
    /// Vendor-specific device id (`deviceID`).
    #[serde(rename = "deviceID")]
    pub device_id: u32,
    /// In the vendor's encoding (see `driver_version_raw` for the number).
    pub driver_version: String,
    /// `driverVersion` as the driver reports it.
    pub driver_version_raw: u32,
    /// The Vulkan conformance test suite version the driver passed (Vulkan 1.2).
    pub conformance_version: Option<String>,
    /// The limits a compute dispatch meets.
    pub limits: ComputeLimits,
    /// The queue family vkmarch submits to; `None` without a compute queue.
    pub compute_queue: Option<QueueFamilyDetails>,
    /// `None` on a Vulkan 1.0 device, which has no subgroup query.
    pub subgroup: Option<SubgroupDetails>,
    /// The device's memory heaps, by index.
    pub memory_heaps: Vec<MemoryHeapDetails>,
    /// The device's memory types, by index.
    pub memory_types: Vec<MemoryTypeDetails>,
    /// Optional features a compute kernel may use.
    pub features: FeatureDetails,
    /// The device extensions vkmarch uses or can use.
    pub extensions: Vec<ExtensionSupport>,
}

/// `VkPhysicalDeviceLimits` as far as compute dispatches meet them.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ComputeLimits {
    /// Most invocations of a workgroup along x, y and z.
    pub max_compute_work_group_size: [u32; 3],
    /// Most invocations in one workgroup.
    pub max_compute_work_group_invocations: u32,
    /// Most workgroups of one dispatch along x, y and z.
    pub max_compute_work_group_count: [u32; 3],
    /// Bytes of workgroup (shared) memory.
    pub max_compute_shared_memory_size: u32,
    /// Bytes a storage buffer binding may read.
    pub max_storage_buffer_range: u32,
    /// Bytes a uniform buffer binding may read.
    pub max_uniform_buffer_range: u32,
    /// Bytes of push constants.
    pub max_push_constants_size: u32,
    /// Descriptor sets a pipeline may bind at once.
    pub max_bound_descriptor_sets: u32,
    /// Largest width or height of a 2D image, in pixels.
    #[serde(rename = "maxImageDimension2D")]
    pub max_image_dimension_2d: u32,
    /// Nanoseconds per timestamp tick.
    pub timestamp_period: f32,
    /// Whether every compute and graphics queue supports timestamps.
    pub timestamp_compute_and_graphics: bool,
}

/// One queue family (`VkQueueFamilyProperties`).
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct QueueFamilyDetails {
    /// Index of the family.
    pub family: u32,
    /// Queues the family has.
    pub queue_count: u32,
    /// Its `VkQueueFlags`, camel-cased as in `--json` (`compute`, `transfer`, ..).
    pub queue_flags: Vec<String>,
    /// Meaningful bits of a timestamp written on this queue; 0: none.
    pub timestamp_valid_bits: u32,
}

/// `VkPhysicalDeviceSubgroupProperties`.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct SubgroupDetails {
    /// Invocations per subgroup.
    pub subgroup_size: u32,
    /// Shader stages with subgroup operations (`VkShaderStageFlags`, camel-cased).
    pub supported_stages: Vec<String>,
    /// Subgroup operation classes (`VkSubgroupFeatureFlags`: `basic`, `vote`, ..).
    pub supported_operations: Vec<String>,
    /// Whether quad operations work in every stage, not only fragment and compute.
    pub quad_operations_in_all_stages: bool,
}

/// One memory heap (`VkMemoryHeap`).
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct MemoryHeapDetails {
    /// Index of the heap.
    pub index: usize,
    /// Bytes.
    pub size: u64,
    /// Its `VkMemoryHeapFlags`, camel-cased (`deviceLocal`, ..).
    pub flags: Vec<String>,
}

/// One memory type (`VkMemoryType`).
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct MemoryTypeDetails {
    /// Index of the type.
    pub index: usize,
    /// The heap its memory comes from.
    pub heap_index: u32,
    /// Its `VkMemoryPropertyFlags`, camel-cased (`deviceLocal`, `hostVisible`, ..).
    pub flags: Vec<String>,
}

/// The `VkPhysicalDeviceFeatures` a compute experimenter reaches for.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct FeatureDetails {
    /// Pipeline statistics queries (compute shader invocations).
    pub pipeline_statistics_query: bool,
    /// `f64` in shaders.
    pub shader_float64: bool,
    /// `i64`/`u64` in shaders.
    pub shader_int64: bool,
    /// `i16`/`u16` in shaders.
    pub shader_int16: bool,
}

/// An extension vkmarch uses or can use, and whether it is there.
#[derive(Debug, Clone, serde::Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ExtensionSupport {
    /// The extension's name (`VK_KHR_...`).
    pub name: String,
    /// Whether the device or instance offers it.
    pub present: bool,
    /// What vkmarch uses it for.
    pub used_for: &'static str,
}

/// The instance extensions vkmarch enables, and why.
const INSTANCE_EXTENSIONS: [(&CStr, &str); 3] = [
    (
        ash::ext::debug_utils::NAME,
        "validation messages (--validate), object names and labels",
    ),
    (
        ash::khr::portability_enumeration::NAME,
        "lists portability drivers (MoltenVK); enabled where present",
    ),
    (
        ash::ext::validation_features::NAME,
        "synchronization and best-practices checks (--validate; offered by the validation layer)",
    ),
];

/// The device extensions a compute experimenter asks about: those vkmarch
/// uses or is to use, and why.
const DEVICE_EXTENSIONS: [(&CStr, &str); 6] = [
    (
        ash::khr::pipeline_executable_properties::NAME,
        "the driver's statistics and internal representations of the kernel",
    ),
    (
        ash::ext::memory_budget::NAME,
        "each heap's budget and usage now, beside --max-device-memory",
    ),
    (
        ash::ext::subgroup_size_control::NAME,
        "a kernel's subgroup size pinned, or a range of sizes (core in Vulkan 1.3)",
    ),
    (
        ash::khr::shader_non_semantic_info::NAME,
        "non-semantic SPIR-V instructions (debugPrintf, shader debug info)",
    ),
    (
        ash::ext::calibrated_timestamps::NAME,
        "GPU timestamps correlated with the host clock",
    ),
    (
        ash::ext::external_memory_host::NAME,
        "the kernel writes into host memory vkmarch maps itself (on a device that computes in host memory)",
    ),
];

/// Whether each of `wanted` is among `offered`.
fn support(
    offered: &[vk::ExtensionProperties],
    wanted: &[(&CStr, &'static str)],
) -> Vec<ExtensionSupport> {
    wanted
        .iter()
        .map(|(name, used_for)| ExtensionSupport {
            name: name.to_string_lossy().into_owned(),
            present: offered
                .iter()
                .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == *name)),
            used_for,
        })
        .collect()
}

/// The names of the bits set in `bits`, in the table's order; a bit the
/// table lacks is named by its value, so that nothing is hidden.
fn flag_names(bits: u32, table: &[(u32, &'static str)]) -> Vec<String> {
    let mut names: Vec<String> = table
        .iter()
        .filter(|(bit, _)| bits & bit != 0)
        .map(|(_, name)| (*name).to_owned())
        .collect();
    let known = table.iter().fold(0, |all, (bit, _)| all | bit);
    for bit in (0..32).map(|i| 1u32 << i) {
        if bits & bit != 0 && known & bit == 0 {
            names.push(format!("{bit:#x}"));
        }
    }
    names
}

const SHADER_STAGES: [(u32, &str); 6] = [
    (vk::ShaderStageFlags::VERTEX.as_raw(), "vertex"),
    (
        vk::ShaderStageFlags::TESSELLATION_CONTROL.as_raw(),
        "tessellationControl",
    ),
    (
        vk::ShaderStageFlags::TESSELLATION_EVALUATION.as_raw(),
        "tessellationEvaluation",
    ),
    (vk::ShaderStageFlags::GEOMETRY.as_raw(), "geometry"),
    (vk::ShaderStageFlags::FRAGMENT.as_raw(), "fragment"),
    (vk::ShaderStageFlags::COMPUTE.as_raw(), "compute"),
];

const SUBGROUP_OPERATIONS: [(u32, &str); 8] = [
    (vk::SubgroupFeatureFlags::BASIC.as_raw(), "basic"),
    (vk::SubgroupFeatureFlags::VOTE.as_raw(), "vote"),
    (vk::SubgroupFeatureFlags::ARITHMETIC.as_raw(), "arithmetic"),
    (vk::SubgroupFeatureFlags::BALLOT.as_raw(), "ballot"),
    (vk::SubgroupFeatureFlags::SHUFFLE.as_raw(), "shuffle"),
    (
        vk::SubgroupFeatureFlags::SHUFFLE_RELATIVE.as_raw(),
        "shuffleRelative",
    ),
    (vk::SubgroupFeatureFlags::CLUSTERED.as_raw(), "clustered"),
    (vk::SubgroupFeatureFlags::QUAD.as_raw(), "quad"),
];

const QUEUE_FLAGS: [(u32, &str); 5] = [
    (vk::QueueFlags::GRAPHICS.as_raw(), "graphics"),
    (vk::QueueFlags::COMPUTE.as_raw(), "compute"),
    (vk::QueueFlags::TRANSFER.as_raw(), "transfer"),
    (vk::QueueFlags::SPARSE_BINDING.as_raw(), "sparseBinding"),
    (vk::QueueFlags::PROTECTED.as_raw(), "protected"),
];

const HEAP_FLAGS: [(u32, &str); 2] = [
    (vk::MemoryHeapFlags::DEVICE_LOCAL.as_raw(), "deviceLocal"),
    (
        vk::MemoryHeapFlags::MULTI_INSTANCE.as_raw(),
        "multiInstance",
    ),
];

const MEMORY_FLAGS: [(u32, &str); 6] = [
    (
        vk::MemoryPropertyFlags::DEVICE_LOCAL.as_raw(),
        "deviceLocal",
    ),
    (
        vk::MemoryPropertyFlags::HOST_VISIBLE.as_raw(),
        "hostVisible",
    ),
    (
        vk::MemoryPropertyFlags::HOST_COHERENT.as_raw(),
        "hostCoherent",
    ),
    (vk::MemoryPropertyFlags::HOST_CACHED.as_raw(), "hostCached"),
    (
        vk::MemoryPropertyFlags::LAZILY_ALLOCATED.as_raw(),
        "lazilyAllocated",
    ),
    (vk::MemoryPropertyFlags::PROTECTED.as_raw(), "protected"),
];

/// The driver's version in its vendor's encoding: NVIDIA packs 10.8.8.6
/// bits, every other driver (Mesa, AMD, Intel on Linux) Vulkan's own
/// major.minor.patch.
fn driver_version(vendor_id: u32, version: u32) -> String {
    const NVIDIA: u32 = 0x10de;
    if vendor_id == NVIDIA {
        format!(
            "{}.{}.{}.{}",
            version >> 22,
            (version >> 14) & 0xff,
            (version >> 6) & 0xff,
            version & 0x3f
        )
    } else {
        format!(
            "{}.{}.{}",
            vk::api_version_major(version),
            vk::api_version_minor(version),
            vk::api_version_patch(version)
        )
    }
}
