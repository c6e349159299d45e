//! Instance (with the optional validation layer and its messenger), physical
//! device choice, and the logical device with its compute queue.

use std::ffi::{c_char, c_void, CStr};
use std::fmt;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;

use ash::vk;

use super::{Call, VkError, VkResult};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// How to create an [`Instance`].
#[derive(Debug, Clone, Default)]
pub struct InstanceOptions {
    /// Enable the Khronos validation layer and report its messages.
    pub validate: bool,
}

/// Counts what the validation layer reported. It is shared, so a caller can
/// still read it after the instance is gone: leaks are reported while the
/// device and the instance are destroyed.
#[derive(Debug, Default)]
pub struct ValidationLog {
    errors: AtomicUsize,
    warnings: AtomicUsize,
    benign_warnings: AtomicUsize,
}

impl ValidationLog {
    /// Error-level messages reported so far.
    pub fn errors(&self) -> usize {
        self.errors.load(Ordering::Relaxed)
    }

    /// Warning-level messages reported so far, less the known-benign ones.
    pub fn warnings(&self) -> usize {
        self.warnings.load(Ordering::Relaxed)
    }

    /// Warnings on the known-benign list, which are not printed.
    pub fn benign_warnings(&self) -> usize {
        self.benign_warnings.load(Ordering::Relaxed)
    }
}

/// The Vulkan loader and instance, with the validation layer's messenger
/// when [`InstanceOptions::validate`] asks for it. Devices hold an `Arc` of
/// it, so it outlives them; `Drop` destroys the messenger, then the instance.
pub struct Instance {
    entry: ash::Entry,
    raw: ash::Instance,
    debug_utils: Option<ash::ext::debug_utils::Instance>,
    messenger: vk::DebugUtilsMessengerEXT,
    // Shared so the messenger's user-data pointer stays valid until it is
    // destroyed, and the counts readable after that.
    log: Arc<ValidationLog>,
    api_version: u32,
}

impl fmt::Debug for Instance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Instance")
            .field("validation", &self.validating())
            .finish_non_exhaustive()
    }
}

/// Best-practices warnings that are true of vkmarch by design, with the reason
/// each is benign; they are counted but not printed (RELIABILITY.md lists them).
const BENIGN_WARNINGS: [(&str, &str); 3] = [
    (
        "UNASSIGNED-BestPractices-vkCreateInstance-specialuse-extension-debugging",
        "debug_utils and validation_features are enabled only when validating",
    ),
    (
        "UNASSIGNED-BestPractices-vkAllocateMemory-small-allocation",
        "a renderer holds a handful of long-lived buffers, each with its own allocation",
    ),
    (
        "UNASSIGNED-BestPractices-vkBindMemory-small-dedicated-allocation",
        "as above: there is nothing to sub-allocate from",
    ),
];

/// The `log` target of the validation layer's messages. They are counted in
/// the instance's [`ValidationLog`] whether or not a logger prints them.
pub const LOG_TARGET: &str = "vulkan";

/// # Safety
/// Called by the validation layer with valid callback data, and with the
/// `ValidationLog` pointer registered at creation as user data.
unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes either null or valid callback data.
    let data = unsafe { data.as_ref() };
    // SAFETY: the strings of valid callback data are null or valid C strings.
    let text = |name: Option<&CStr>| name.map(|m| m.to_string_lossy().into_owned());
    // SAFETY: as above.
    let message = text(data.and_then(|d| unsafe { d.message_as_c_str() })).unwrap_or_default();
    // SAFETY: as above.
    let id = text(data.and_then(|d| unsafe { d.message_id_name_as_c_str() })).unwrap_or_default();
    // SAFETY: the layer's object list holds `object_count` entries.
    let objects: &[vk::DebugUtilsObjectNameInfoEXT<'_>] = match data {
        Some(d) if !d.p_objects.is_null() && d.object_count > 0 => unsafe {
            std::slice::from_raw_parts(d.p_objects, d.object_count as usize)
        },
        _ => &[],
    };
    // SAFETY: as above, the names are null or valid C strings.
    let names: Vec<String> = objects
        .iter()
        .filter_map(|o| text(unsafe { o.object_name_as_c_str() }))
        .collect();
    let named = if names.is_empty() {
        String::new()
    } else {
        format!(" [objects: {}]", names.join(", "))
    };
    // SAFETY: user_data is the instance's ValidationLog, alive as long as the messenger.
    let Some(log) = (unsafe { (user_data as *const ValidationLog).as_ref() }) else {
        return vk::FALSE;
    };
    let level = if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        log.errors.fetch_add(1, Ordering::Relaxed);
        log::Level::Error
    } else if BENIGN_WARNINGS.iter().any(|(benign, _)| *benign == id) {
        log.benign_warnings.fetch_add(1, Ordering::Relaxed);
        log::Level::Debug
    } else {
        log.warnings.fetch_add(1, Ordering::Relaxed);
        log::Level::Warn
    };
    log::log!(target: LOG_TARGET, level, "({kind:?}): {message}{named}");
    vk::FALSE
}

/// Checks that the validation layer and the extensions it needs are
/// installed, and adds them to the layers and extensions to enable.
fn enable_validation(
    entry: &ash::Entry,
    has_debug_utils: bool,
    layers: &mut Vec<*const c_char>,
    extensions: &mut Vec<*const c_char>,
) -> VkResult<()> {
    // SAFETY: entry is a loaded loader.
    let offered_layers = unsafe { entry.enumerate_instance_layer_properties() }
        .call("vkEnumerateInstanceLayerProperties")?;
    if !offered_layers
        .iter()
        .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER))
    {
        return Err(VkError::NoValidationLayer);
    }
    if !has_debug_utils {
        return Err(VkError::NoDebugUtils);
    }
    layers.push(VALIDATION_LAYER.as_ptr());
    // SAFETY: entry is a loaded loader and the layer name is a valid C string.
    let layer_extensions =
        unsafe { entry.enumerate_instance_extension_properties(Some(VALIDATION_LAYER)) }
            .call("vkEnumerateInstanceExtensionProperties")?;
    if !layer_extensions.iter().any(|e| {
        e.extension_name_as_c_str()
            .is_ok_and(|n| n == ash::ext::validation_features::NAME)
    }) {
        return Err(VkError::NoValidationFeatures);
    }
    extensions.push(ash::ext::validation_features::NAME.as_ptr());
    Ok(())
}

impl Instance {
    /// Loads the system's Vulkan loader and creates an instance of Vulkan 1.1
    /// to 1.3 (as much as the loader offers). Fails with [`VkError::Loader`]
    /// without a loader, [`VkError::Unsupported`] when it offers only 1.0, and
    /// [`VkError::NoValidationLayer`], [`VkError::NoDebugUtils`] or
    /// [`VkError::NoValidationFeatures`] when validation is asked for and the
    /// layer or its extensions are missing.
    pub fn new(options: &InstanceOptions) -> VkResult<Arc<Self>> {
        // SAFETY: loading the system's Vulkan loader; no other Vulkan state exists yet.
        let entry =
            unsafe { ash::Entry::load() }.map_err(|err| VkError::Loader(err.to_string()))?;
        // SAFETY: entry is a loaded loader.
        let loader_version = unsafe { entry.try_enumerate_instance_version() }
            .call("vkEnumerateInstanceVersion")?
            .unwrap_or(vk::API_VERSION_1_0);
        if loader_version < vk::API_VERSION_1_1 {
            return Err(VkError::Unsupported(
                "the Vulkan loader supports only Vulkan 1.0; vkmarch needs 1.1 (install a newer libvulkan1)"
                    .into(),
            ));
        }
        let api_version = loader_version.min(vk::API_VERSION_1_3);

        // SAFETY: entry is a loaded loader.
        let extensions = unsafe { entry.enumerate_instance_extension_properties(None) }
            .call("vkEnumerateInstanceExtensionProperties")?;
        let has_extension = |name: &CStr| {
            extensions
                .iter()
                .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == name))
        };
        let mut enabled_extensions = Vec::new();
        let mut flags = vk::InstanceCreateFlags::empty();
        if has_extension(ash::khr::portability_enumeration::NAME) {
            enabled_extensions.push(ash::khr::portability_enumeration::NAME.as_ptr());
            flags |= vk::InstanceCreateFlags::ENUMERATE_PORTABILITY_KHR;
        }
        // Object names and command labels, for validation messages and for
        // capture tools (RenderDoc offers the extension itself).
        let debug_utils = has_extension(ash::ext::debug_utils::NAME);
        if debug_utils {
            enabled_extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        let mut enabled_layers = Vec::new();
        if options.validate {
            enable_validation(
                &entry,
                debug_utils,
                &mut enabled_layers,
                &mut enabled_extensions,
            )?;
        }

        let log = Arc::<ValidationLog>::default();
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                    | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(debug_callback))
            .user_data(Arc::as_ptr(&log) as *mut c_void);
        // Core checks are on by default; synchronization hazards and
        // best-practice warnings are what a render farm's driver would not forgive.
        let validation_checks = [
            vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION,
            vk::ValidationFeatureEnableEXT::BEST_PRACTICES,
        ];
        let mut validation_features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&validation_checks);
        let app_info = vk::ApplicationInfo::default()
            .application_name(c"vkmarch")
            .application_version(0)
            .engine_name(c"vkmarch")
            .api_version(api_version);
        let mut create_info = vk::InstanceCreateInfo::default()
            .application_info(&app_info)
            .enabled_layer_names(&enabled_layers)
            .enabled_extension_names(&enabled_extensions)
            .flags(flags);
        if options.validate {
            // Also reports problems inside vkCreateInstance/vkDestroyInstance.
            create_info = create_info
                .push_next(&mut messenger_info)
                .push_next(&mut validation_features);
        }
        // SAFETY: every pointer in create_info refers to locals that outlive the call.
        let raw = unsafe { entry.create_instance(&create_info, None) }.call("vkCreateInstance")?;
        let mut instance = Self {
            entry,
            raw,
            debug_utils: None,
            messenger: vk::DebugUtilsMessengerEXT::null(),
            log,
            api_version,
        };
        if debug_utils {
            instance.debug_utils = Some(ash::ext::debug_utils::Instance::new(
                &instance.entry,
                &instance.raw,
            ));
        }
        if let (true, Some(debug_utils)) = (options.validate, &instance.debug_utils) {
            // SAFETY: the extension is enabled; the user data (the shared log) lives in
            // `instance` and is dropped only after the messenger is destroyed.
            instance.messenger =
                unsafe { debug_utils.create_debug_utils_messenger(&messenger_info, None) }
                    .call("vkCreateDebugUtilsMessengerEXT")?;
        }
        Ok(Arc::new(instance))
    }

    /// Whether the validation layer is active.
    pub fn validating(&self) -> bool {
        self.messenger != vk::DebugUtilsMessengerEXT::null()
    }

    /// Error-level messages the validation layer has reported so far.
    pub fn validation_errors(&self) -> usize {
        self.log.errors()
    }

    /// Warning-level messages the validation layer has reported so far.
    pub fn validation_warnings(&self) -> usize {
        self.log.warnings()
    }

    /// The validation counts, readable after the instance is destroyed.
    pub fn validation_log(&self) -> Arc<ValidationLog> {
        Arc::clone(&self.log)
    }

    /// Every physical device, in the driver's order (the order `--device N` uses).
    pub fn devices(&self) -> VkResult<Vec<DeviceInfo>> {
        // SAFETY: the instance is alive.
        let handles =
            unsafe { self.raw.enumerate_physical_devices() }.call("vkEnumeratePhysicalDevices")?;
        Ok(handles
            .into_iter()
            .enumerate()
            .map(|(index, handle)| self.describe(index, handle))
            .collect())
    }

    fn describe(&self, index: usize, handle: vk::PhysicalDevice) -> DeviceInfo {
        // SAFETY: handle was enumerated from this instance.
        let properties = unsafe { self.raw.get_physical_device_properties(handle) };
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let driver_name = if properties.api_version >= vk::API_VERSION_1_2
            && self.api_version >= vk::API_VERSION_1_2
        {
            let mut properties2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver);
            // SAFETY: both instance and device support Vulkan 1.2, which has this query.
            unsafe {
                self.raw
                    .get_physical_device_properties2(handle, &mut properties2)
            };
            let name = driver.driver_name_as_c_str().map(|c| c.to_string_lossy());
            let info = driver.driver_info_as_c_str().map(|c| c.to_string_lossy());
            match (name, info) {
                (Ok(name), Ok(info)) if !info.is_empty() => format!("{name} {info}"),
                (Ok(name), _) => name.into_owned(),
                _ => String::from("unknown"),
            }
        } else {
            format!("driver version {:#x}", properties.driver_version)
        };
        // SAFETY: handle was enumerated from this instance.
        let families = unsafe { self.raw.get_physical_device_queue_family_properties(handle) };
        let compute_family = families
            .iter()
            .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE));
        let timestamp_valid_bits = compute_family.map_or(0, |i| families[i].timestamp_valid_bits);
        let limits = properties.limits;
        DeviceInfo {
            index,
            name: properties
                .device_name_as_c_str()
                .map(|c| c.to_string_lossy().into_owned())
                .unwrap_or_default(),
            kind: DeviceKind::from(properties.device_type),
            driver: driver_name,
            api_version: (
                vk::api_version_major(properties.api_version),
                vk::api_version_minor(properties.api_version),
                vk::api_version_patch(properties.api_version),
            ),
            compute_queue_family: compute_family.map(|i| i as u32),
            timestamp_period_ns: f64::from(limits.timestamp_period),
            timestamp_valid_bits,
            max_image_dimension_2d: limits.max_image_dimension2_d,
            max_storage_buffer_range: limits.max_storage_buffer_range,
            max_uniform_buffer_range: limits.max_uniform_buffer_range,
            max_push_constants_size: limits.max_push_constants_size,
            max_compute_workgroup_count: limits.max_compute_work_group_count,
            handle,
        }
    }
}

impl Instance {
    /// The instance extensions the loader offers, with those of the
    /// validation layer where it is installed.
    pub(crate) fn offered_instance_extensions(&self) -> VkResult<Vec<vk::ExtensionProperties>> {
        // SAFETY: entry is a loaded loader.
        let mut offered = unsafe { self.entry.enumerate_instance_extension_properties(None) }
            .call("vkEnumerateInstanceExtensionProperties")?;
        // VK_EXT_validation_features comes with the layer: without the layer
        // installed (ERROR_LAYER_NOT_PRESENT) it is not there either.
        // SAFETY: entry is a loaded loader and the layer name is a valid C string.
        if let Ok(layer) = unsafe {
            self.entry
                .enumerate_instance_extension_properties(Some(VALIDATION_LAYER))
        } {
            offered.extend(layer);
        }
        Ok(offered)
    }

    /// What Vulkan reports of `device` for `vkmarch devices --verbose`, as
    /// it reports it; [`crate::devices`] names and arranges it.
    pub(crate) fn device_report(&self, device: &DeviceInfo) -> VkResult<DeviceReport> {
        let handle = device.handle;
        // SAFETY: handle was enumerated from this instance (DeviceInfo is only
        // made by `describe`), and the instance is alive.
        let properties = unsafe { self.raw.get_physical_device_properties(handle) };
        let both_at_least =
            |version: u32| properties.api_version >= version && self.api_version >= version;
        let mut subgroup_properties = vk::PhysicalDeviceSubgroupProperties::default();
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let subgroup = if both_at_least(vk::API_VERSION_1_1) {
            let mut properties2 =
                vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup_properties);
            if both_at_least(vk::API_VERSION_1_2) {
                properties2 = properties2.push_next(&mut driver);
            }
            // SAFETY: instance and device support Vulkan 1.1, which has this
            // query and the subgroup structure; the driver structure is
            // chained only where both support 1.2, which defines it.
            unsafe {
                self.raw
                    .get_physical_device_properties2(handle, &mut properties2)
            };
            Some(
                vk::PhysicalDeviceSubgroupProperties::default()
                    .subgroup_size(subgroup_properties.subgroup_size)
                    .supported_stages(subgroup_properties.supported_stages)
                    .supported_operations(subgroup_properties.supported_operations)
                    .quad_operations_in_all_stages(
                        subgroup_properties.quad_operations_in_all_stages == vk::TRUE,
                    ),
            )
        } else {
            None
        };
        let conformance_version =
            both_at_least(vk::API_VERSION_1_2).then_some(driver.conformance_version);
        // SAFETY: as above.
        let memory = unsafe { self.raw.get_physical_device_memory_properties(handle) };
        // SAFETY: as above.
        let features = unsafe { self.raw.get_physical_device_features(handle) };
        // SAFETY: as above.
        let queue_families =
            unsafe { self.raw.get_physical_device_queue_family_properties(handle) };
        // SAFETY: as above; no layer is named.
        let extensions = unsafe { self.raw.enumerate_device_extension_properties(handle) }
            .call("vkEnumerateDeviceExtensionProperties")?;
        Ok(DeviceReport {
            properties,
            subgroup,
            conformance_version,
            memory,
            features,
            queue_families,
            extensions,
        })
    }
}

/// What Vulkan reports of a physical device, as it reports it (the unsafe
/// queries behind `vkmarch devices --verbose`).
pub(crate) struct DeviceReport {
    pub(crate) properties: vk::PhysicalDeviceProperties,
    /// Where instance and device have Vulkan 1.1.
    pub(crate) subgroup: Option<vk::PhysicalDeviceSubgroupProperties<'static>>,
    /// Where both have Vulkan 1.2.
    pub(crate) conformance_version: Option<vk::ConformanceVersion>,
    pub(crate) memory: vk::PhysicalDeviceMemoryProperties,
    pub(crate) features: vk::PhysicalDeviceFeatures,
    pub(crate) queue_families: Vec<vk::QueueFamilyProperties>,
    pub(crate) extensions: Vec<vk::ExtensionProperties>,
}

impl Drop for Instance {
    fn drop(&mut self) {
        if let Some(debug_utils) = &self.debug_utils {
            // SAFETY: the messenger was created from this instance and nothing uses it now.
            unsafe { debug_utils.destroy_debug_utils_messenger(self.messenger, None) };
        }
        // SAFETY: every device made from this instance holds an Arc to it and is gone.
        unsafe { self.raw.destroy_instance(None) };
    }
}

/// `VkPhysicalDeviceType`: what kind of device a physical device is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceKind {
    /// A GPU of its own (`DISCRETE_GPU`).
    Discrete,
    /// A GPU sharing the host's memory (`INTEGRATED_GPU`).
    Integrated,
    /// A GPU of a virtual machine (`VIRTUAL_GPU`).
    Virtual,
    /// A software rasteriser on the host, such as lavapipe (`CPU`).
    Cpu,
    /// Any other type the driver reports.
    Other,
}

impl DeviceKind {
    /// Lower is preferred when no device is named.
    fn preference(self) -> u8 {
        match self {
            DeviceKind::Discrete => 0,
            DeviceKind::Integrated => 1,
            DeviceKind::Virtual => 2,
            DeviceKind::Cpu => 3,
            DeviceKind::Other => 4,
        }
    }
}

impl From<vk::PhysicalDeviceType> for DeviceKind {
    fn from(t: vk::PhysicalDeviceType) -> Self {
        match t {
            vk::PhysicalDeviceType::DISCRETE_GPU => DeviceKind::Discrete,
            vk::PhysicalDeviceType::INTEGRATED_GPU => DeviceKind::Integrated,
            vk::PhysicalDeviceType::VIRTUAL_GPU => DeviceKind::Virtual,
            vk::PhysicalDeviceType::CPU => DeviceKind::Cpu,
            _ => DeviceKind::Other,
        }
    }
}

impl fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DeviceKind::Discrete => "discrete GPU",
            DeviceKind::Integrated => "integrated GPU",
            DeviceKind::Virtual => "virtual GPU",
            DeviceKind::Cpu => "CPU",
            DeviceKind::Other => "other",
        })
    }
}

/// What `vkmarch devices` shows, and what device choice looks at.
#[derive(Debug, Clone)]
pub struct DeviceInfo {
    /// Position in the instance's device list: what `--device 3` selects.
    pub index: usize,
    /// `deviceName`, as the driver reports it.
    pub name: String,
    /// `deviceType`.
    pub kind: DeviceKind,
    /// Driver name and info (`VkPhysicalDeviceDriverProperties`, Vulkan 1.2),
    /// else `driver version 0x..` with the raw number.
    pub driver: String,
    /// Vulkan version the device supports: (major, minor, patch).
    pub api_version: (u32, u32, u32),
    /// First queue family with compute; `None`: the device cannot run vkmarch.
    pub compute_queue_family: Option<u32>,
    /// Nanoseconds per timestamp tick (`timestampPeriod`).
    pub timestamp_period_ns: f64,
    /// Meaningful bits of a timestamp on the compute queue; 0: no timestamps.
    pub timestamp_valid_bits: u32,
    /// Largest width or height of a 2D image, in pixels.
    pub max_image_dimension_2d: u32,
    /// Largest storage buffer a binding may read, in bytes.
    pub max_storage_buffer_range: u32,
    /// The largest uniform buffer a binding may read (the spec guarantees
    /// 16 KiB, most devices 64 KiB): a larger parameter block is read as
    /// storage.
    pub max_uniform_buffer_range: u32,
    /// Bytes of push constants a pipeline may use.
    pub max_push_constants_size: u32,
    /// Most workgroups one dispatch may launch along x, y and z.
    pub max_compute_workgroup_count: [u32; 3],
    handle: vk::PhysicalDevice,
}

/// How to pick a physical device.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum DeviceSelector {
    /// Discrete > integrated > virtual > CPU.
    #[default]
    Best,
    /// By index in `vkmarch devices`.
    Index(usize),
    /// First device whose name contains this (case-insensitive).
    Name(String),
}

impl DeviceSelector {
    /// `"3"` selects by index, anything else by name.
    pub fn parse(text: &str) -> Self {
        match text.parse() {
            Ok(index) => DeviceSelector::Index(index),
            Err(_) => DeviceSelector::Name(text.to_owned()),
        }
    }

    fn choose(&self, devices: Vec<DeviceInfo>) -> VkResult<DeviceInfo> {
        let mut usable: Vec<DeviceInfo> = devices
            .into_iter()
            .filter(|d| d.compute_queue_family.is_some())
            .collect();
        match self {
            DeviceSelector::Best => {
                usable.sort_by_key(|d| (d.kind.preference(), d.index));
                usable.into_iter().next().ok_or(VkError::NoDevice)
            }
            DeviceSelector::Index(index) => usable
                .into_iter()
                .find(|d| d.index == *index)
                .ok_or_else(|| VkError::UnknownDevice(index.to_string())),
            DeviceSelector::Name(name) => {
                let wanted = name.to_lowercase();
                usable
                    .into_iter()
                    .find(|d| d.name.to_lowercase().contains(&wanted))
                    .ok_or_else(|| VkError::UnknownDevice(name.clone()))
            }
        }
    }
}

/// The properties of memory the device computes in and the host reads at
/// full speed.
pub(super) const SHARED_MEMORY: vk::MemoryPropertyFlags = vk::MemoryPropertyFlags::from_raw(
    vk::MemoryPropertyFlags::DEVICE_LOCAL.as_raw()
        | vk::MemoryPropertyFlags::HOST_VISIBLE.as_raw()
        | vk::MemoryPropertyFlags::HOST_COHERENT.as_raw()
        | vk::MemoryPropertyFlags::HOST_CACHED.as_raw(),
);

/// Whether `info`'s device has a [`SHARED_MEMORY`] type.
fn shares_memory(instance: &Instance, info: &DeviceInfo) -> bool {
    // SAFETY: the physical device belongs to this instance.
    let memory = unsafe {
        instance
            .raw
            .get_physical_device_memory_properties(info.handle)
    };
    memory.memory_types[..memory.memory_type_count as usize]
        .iter()
        .any(|t| t.property_flags.contains(SHARED_MEMORY))
}

/// VK_EXT_external_memory_host's entry point and the alignment an imported
/// pointer and size need.
pub(super) struct HostImport {
    pub(super) loader: ash::ext::external_memory_host::Device,
    pub(super) alignment: u64,
}

/// The logical device and its compute queue.
pub struct Device {
    pub(super) raw: ash::Device,
    /// Vulkan requires submissions to one queue to be externally
    /// synchronised; `Device` is shared across threads, so the queue is only
    /// reached through this lock (`submit`, `wait_queue_idle`).
    queue: std::sync::Mutex<vk::Queue>,
    pub(super) queue_family: u32,
    pub(super) memory_properties: vk::PhysicalDeviceMemoryProperties,
    memory_limit: Option<u64>,
    memory_in_use: AtomicU64,
    info: DeviceInfo,
    /// Names objects and labels command buffers where the instance has
    /// VK_EXT_debug_utils.
    debug_utils: Option<ash::ext::debug_utils::Device>,
    /// Pipeline statistics queries (compute invocations) are enabled.
    pub(super) pipeline_statistics: bool,
    /// VK_KHR_pipeline_executable_properties, where the device has it.
    pub(super) executables: Option<ash::khr::pipeline_executable_properties::Device>,
    /// VK_EXT_external_memory_host, where the device has it and computes in
    /// host memory (see [`Device::shares_memory`]).
    pub(super) host_import: Option<HostImport>,
    instance: Arc<Instance>,
}

impl fmt::Debug for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Device")
            .field("name", &self.info.name)
            .finish_non_exhaustive()
    }
}

impl Device {
    /// Opens the chosen device. With `memory_limit`, allocations past that
    /// many bytes in all fail as the driver's own out-of-memory would, so a
    /// shared GPU can be capped and the failure path tested on any device.
    pub fn new(
        instance: Arc<Instance>,
        selector: &DeviceSelector,
        memory_limit: Option<u64>,
    ) -> VkResult<Arc<Self>> {
        let info = selector.choose(instance.devices()?)?;
        let queue_family = info.compute_queue_family.ok_or(VkError::NoDevice)?;
        let priorities = [1.0f32];
        let queue_infos = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        // Counting invocations and reading the driver's view of a pipeline
        // are for experimenters; both are enabled wherever the device has them.
        // SAFETY: the physical device belongs to this instance.
        let features = unsafe { instance.raw.get_physical_device_features(info.handle) };
        // SAFETY: as above.
        let extensions = unsafe {
            instance
                .raw
                .enumerate_device_extension_properties(info.handle)
        }
        .call("vkEnumerateDeviceExtensionProperties")?;
        let mut executable_features =
            vk::PhysicalDevicePipelineExecutablePropertiesFeaturesKHR::default();
        if extensions.iter().any(|e| {
            e.extension_name_as_c_str()
                .is_ok_and(|n| n == ash::khr::pipeline_executable_properties::NAME)
        }) {
            let mut features2 =
                vk::PhysicalDeviceFeatures2::default().push_next(&mut executable_features);
            // SAFETY: Vulkan 1.1 (required above) has this query.
            unsafe {
                instance
                    .raw
                    .get_physical_device_features2(info.handle, &mut features2)
            };
        }
        let executables = executable_features.pipeline_executable_info == vk::TRUE;
        let enabled_features = vk::PhysicalDeviceFeatures::default()
            .pipeline_statistics_query(features.pipeline_statistics_query == vk::TRUE);
        let mut enabled_extensions = Vec::new();
        if executables {
            enabled_extensions.push(ash::khr::pipeline_executable_properties::NAME.as_ptr());
        }
        // Host memory is imported only where the device computes in it: a
        // discrete GPU could import it too, but would read it over the bus.
        let host_import_alignment = (shares_memory(&instance, &info)
            && extensions.iter().any(|e| {
                e.extension_name_as_c_str()
                    .is_ok_and(|n| n == ash::ext::external_memory_host::NAME)
            }))
        .then(|| {
            let mut host = vk::PhysicalDeviceExternalMemoryHostPropertiesEXT::default();
            let mut properties = vk::PhysicalDeviceProperties2::default().push_next(&mut host);
            // SAFETY: Vulkan 1.1 (required above) has this query; the device has the extension.
            unsafe {
                instance
                    .raw
                    .get_physical_device_properties2(info.handle, &mut properties)
            };
            host.min_imported_host_pointer_alignment
        });
        if host_import_alignment.is_some() {
            enabled_extensions.push(ash::ext::external_memory_host::NAME.as_ptr());
        }
        let mut create_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_infos)
            .enabled_features(&enabled_features)
            .enabled_extension_names(&enabled_extensions);
        if executables {
            create_info = create_info.push_next(&mut executable_features);
        }
        // SAFETY: the physical device belongs to this instance; create_info's
        // pointers refer to locals that outlive the call.
        let raw = unsafe { instance.raw.create_device(info.handle, &create_info, None) }
            .call("vkCreateDevice")?;
        // SAFETY: queue 0 of this family was requested above.
        let queue = unsafe { raw.get_device_queue(queue_family, 0) };
        // SAFETY: the physical device belongs to this instance.
        let memory_properties = unsafe {
            instance
                .raw
                .get_physical_device_memory_properties(info.handle)
        };
        let debug_utils = instance
            .debug_utils
            .as_ref()
            .map(|_| ash::ext::debug_utils::Device::new(&instance.raw, &raw));
        let executables = executables
            .then(|| ash::khr::pipeline_executable_properties::Device::new(&instance.raw, &raw));
        let host_import = host_import_alignment.map(|alignment| HostImport {
            loader: ash::ext::external_memory_host::Device::new(&instance.raw, &raw),
            alignment,
        });
        let device = Self {
            pipeline_statistics: enabled_features.pipeline_statistics_query == vk::TRUE,
            executables,
            host_import,
            raw,
            queue: std::sync::Mutex::new(queue),
            queue_family,
            memory_properties,
            memory_limit,
            memory_in_use: AtomicU64::new(0),
            info,
            debug_utils,
            instance,
        };
        device.set_name(device.raw.handle(), "vkmarch device");
        device.set_name(queue, "vkmarch compute queue");
        Ok(Arc::new(device))
    }

    /// Gives `handle`, an object of this device, a name that validation
    /// messages and capture tools show; nothing without VK_EXT_debug_utils.
    pub(super) fn set_name(&self, handle: impl vk::Handle, name: &str) {
        let Some(debug_utils) = &self.debug_utils else {
            return;
        };
        let name = std::ffi::CString::new(name.replace('\0', " ")).unwrap_or_default();
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // SAFETY: the handle is a live object of this device and the name a
        // valid C string; a failure only loses the name.
        let _ = unsafe { debug_utils.set_debug_utils_object_name(&info) };
    }

    /// Opens a labelled region of `buffer`, for capture tools.
    ///
    /// # Safety
    /// `buffer` must be a command buffer of this device that is recording.
    pub(super) unsafe fn begin_label(&self, buffer: vk::CommandBuffer, label: &str) {
        if let Some(debug_utils) = &self.debug_utils {
            let label = std::ffi::CString::new(label.replace('\0', " ")).unwrap_or_default();
            let info = vk::DebugUtilsLabelEXT::default().label_name(&label);
            // SAFETY: the caller's contract.
            unsafe { debug_utils.cmd_begin_debug_utils_label(buffer, &info) };
        }
    }

    /// Closes the region `begin_label` opened last.
    ///
    /// # Safety
    /// `buffer` must be recording, with a region open.
    pub(super) unsafe fn end_label(&self, buffer: vk::CommandBuffer) {
        if let Some(debug_utils) = &self.debug_utils {
            // SAFETY: the caller's contract.
            unsafe { debug_utils.cmd_end_debug_utils_label(buffer) };
        }
    }

    /// Bytes of device memory allocated now.
    pub fn memory_in_use(&self) -> u64 {
        self.memory_in_use.load(Ordering::Relaxed)
    }

    /// The cap on device memory given to [`Device::new`], in bytes; `None`: only
    /// the driver's.
    pub fn memory_limit(&self) -> Option<u64> {
        self.memory_limit
    }

    /// Counts `bytes` as allocated, unless that would pass the limit.
    pub(super) fn reserve_memory(&self, bytes: u64) -> bool {
        self.memory_in_use
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |in_use| {
                let total = in_use.checked_add(bytes)?;
                self.memory_limit
                    .is_none_or(|limit| total <= limit)
                    .then_some(total)
            })
            .is_ok()
    }

    pub(super) fn release_memory(&self, bytes: u64) {
        self.memory_in_use.fetch_sub(bytes, Ordering::Relaxed);
    }

    /// Whether submissions count the compute invocations they ran.
    pub fn counts_invocations(&self) -> bool {
        self.pipeline_statistics
    }

    /// Whether the driver describes its pipelines' executables
    /// (VK_KHR_pipeline_executable_properties).
    pub fn describes_executables(&self) -> bool {
        self.executables.is_some()
    }

    /// The physical device this device was opened on.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// The instance the device was created from.
    pub fn instance(&self) -> &Arc<Instance> {
        &self.instance
    }

    /// Finds a memory type allowed by `type_bits` with all of `required`,
    /// preferring one that also has `preferred`.
    /// Whether the device computes in memory the host reads at full speed:
    /// a memory type both device-local and host-visible, coherent and cached
    /// (a CPU device, an integrated GPU). There the kernel's output is read
    /// where it was written ([`super::MemoryLocation::Shared`]); a discrete
    /// GPU copies it to host memory first.
    pub fn shares_memory(&self) -> bool {
        self.memory_type(u32::MAX, SHARED_MEMORY, SHARED_MEMORY)
            .is_some()
    }

    /// What the device can do with optimally tiled images of `format`.
    pub fn optimal_features(&self, format: vk::Format) -> vk::FormatFeatureFlags {
        // SAFETY: the physical device belongs to the live instance.
        unsafe {
            self.instance
                .raw
                .get_physical_device_format_properties(self.info.handle, format)
        }
        .optimal_tiling_features
    }

    /// Whether shared buffers are host memory the crate maps itself
    /// (VK_EXT_external_memory_host), faulted in and on huge pages.
    pub fn imports_host_memory(&self) -> bool {
        self.host_import.is_some()
    }

    pub(super) fn memory_type(
        &self,
        type_bits: u32,
        required: vk::MemoryPropertyFlags,
        preferred: vk::MemoryPropertyFlags,
    ) -> Option<u32> {
        let props = &self.memory_properties;
        let candidates = (0..props.memory_type_count).filter(|&i| {
            type_bits & (1 << i) != 0
                && props.memory_types[i as usize]
                    .property_flags
                    .contains(required)
        });
        let mut fallback = None;
        for i in candidates {
            if props.memory_types[i as usize]
                .property_flags
                .contains(preferred)
            {
                return Some(i);
            }
            fallback.get_or_insert(i);
        }
        fallback
    }
}

impl Device {
    /// Submits `submits` to the compute queue, signalling `fence`.
    ///
    /// # Safety
    /// Each command buffer is fully recorded and not pending, and `fence`
    /// (if not null) is unsignalled and not in use; all are of this device.
    pub(super) unsafe fn submit(
        &self,
        submits: &[vk::SubmitInfo],
        fence: vk::Fence,
    ) -> VkResult<()> {
        let queue = self
            .queue
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        // SAFETY: the queue is this device's and held under the lock; the
        // rest is the caller's contract.
        unsafe { self.raw.queue_submit(*queue, submits, fence) }.call("vkQueueSubmit")
    }

    /// Waits until the compute queue has no work left.
    pub(super) fn wait_queue_idle(&self) -> VkResult<()> {
        let queue = self
            .queue
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        // SAFETY: the queue is this device's and held under the lock.
        unsafe { self.raw.queue_wait_idle(*queue) }.call("vkQueueWaitIdle")
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: every object made from this device holds an Arc to it, so all
        // are destroyed; waiting first ensures no submitted work still runs.
        unsafe {
            let _ = self.raw.device_wait_idle();
            self.raw.destroy_device(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use ash::vk::Handle as _;

    use super::*;

    /// Keeps the records of the `vulkan` target.
    struct Capture(Mutex<Vec<(log::Level, String)>>);

    impl log::Log for Capture {
        fn enabled(&self, metadata: &log::Metadata<'_>) -> bool {
            metadata.target() == LOG_TARGET
        }

        fn log(&self, record: &log::Record<'_>) {
            if self.enabled(record.metadata()) {
                let mut records = self.0.lock().unwrap();
                records.push((record.level(), record.args().to_string()));
            }
        }

        fn flush(&self) {}
    }

    static CAPTURE: Capture = Capture(Mutex::new(Vec::new()));

    fn message(id: &CStr, text: &CStr, objects: &[vk::DebugUtilsObjectNameInfoEXT<'_>]) {
        let data = vk::DebugUtilsMessengerCallbackDataEXT::default()
            .message_id_name(id)
            .message(text)
            .objects(objects);
        let log = ValidationLog::default();
        // SAFETY: the data and the log outlive the call, as the layer's would.
        unsafe {
            debug_callback(
                vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
                vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION,
                &data,
                &log as *const ValidationLog as *mut c_void,
            )
        };
        assert_eq!(log.errors(), 1);
    }

    #[test]
    fn a_validation_message_goes_to_the_log_facade_with_its_objects_names() {
        let _ = log::set_logger(&CAPTURE);
        log::set_max_level(log::LevelFilter::Debug);
        let objects = [
            vk::DebugUtilsObjectNameInfoEXT::default()
                .object_handle(vk::Buffer::from_raw(1))
                .object_name(c"tile slot 0 AOV planes (64x64)"),
            vk::DebugUtilsObjectNameInfoEXT::default().object_handle(vk::Device::from_raw(2)),
        ];
        message(c"VUID-test", c"something is wrong", &objects);
        let records = CAPTURE.0.lock().unwrap();
        assert_eq!(
            records.as_slice(),
            [(
                log::Level::Error,
                "(VALIDATION): something is wrong [objects: tile slot 0 AOV planes (64x64)]"
                    .to_owned()
            )]
        );
    }
}
