//! `vkmarch devices`: one line per Vulkan device by default; with
//! `--verbose` the limits, subgroup properties, memory heaps and types,
//! features and extensions a compute experimenter needs, as text; with
//! `--json` the same as one JSON document whose keys are Vulkan's names.
//! The queries are `vkmarch::vk`'s; this module only formats them.

use std::sync::Arc;

use anyhow::{bail, Context as _};
use serde::Serialize;

use vkmarch::devices::{ComputeLimits, DeviceDetails, ExtensionSupport};
use vkmarch::vk::{DeviceInfo, Instance};

use super::{print_out, Cli};

#[derive(Debug, clap::Args)]
pub struct DevicesArgs {
    /// Also list each device's compute limits, subgroup properties, memory
    /// heaps and types, features and the extensions vkmarch uses or can use.
    #[arg(short, long)]
    pub verbose: bool,
    /// Print everything `--verbose` lists as JSON, keys named as in Vulkan.
    #[arg(long)]
    pub json: bool,
}

/// The `--json` document.
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Report {
    instance_extensions: Vec<ExtensionSupport>,
    devices: Vec<DeviceReport>,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct DeviceReport {
    index: usize,
    device_name: String,
    device_type: String,
    api_version: String,
    /// The driver's name and its own description of itself.
    driver: String,
    #[serde(flatten)]
    details: DeviceDetails,
}

pub fn run(cli: &Cli, args: &DevicesArgs) -> anyhow::Result<Arc<Instance>> {
    let instance = Instance::new(&cli.instance_options()).context("cannot start Vulkan")?;
    let devices = instance.devices().context("listing devices")?;
    if devices.is_empty() {
        bail!("no Vulkan device found; install a driver (apt-get install mesa-vulkan-drivers)");
    }
    if !(args.verbose || args.json) {
        let mut out = String::new();
        for d in &devices {
            outln!(out, "{}", headline(d));
        }
        print_out(&out)?;
        return Ok(instance);
    }
    let details = devices
        .iter()
        .map(|d| {
            vkmarch::devices::details(&instance, d)
                .with_context(|| format!("querying device {} ({})", d.index, d.name))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let instance_extensions =
        vkmarch::devices::instance_extensions(&instance).context("listing instance extensions")?;
    if args.json {
        let report = Report {
            instance_extensions,
            devices: devices
                .iter()
                .zip(details)
                .map(|(d, details)| DeviceReport {
                    index: d.index,
                    device_name: d.name.clone(),
                    device_type: d.kind.to_string(),
                    api_version: api_version(d),
                    driver: d.driver.clone(),
                    details,
                })
                .collect(),
        };
        let mut json = serde_json::to_string_pretty(&report).context("writing JSON")?;
        json.push('\n');
        print_out(&json)?;
    } else {
        let mut out = String::new();
        outln!(out, "instance extensions:");
        extensions(&mut out, &instance_extensions);
        for (d, details) in devices.iter().zip(&details) {
            outln!(out, "");
            verbose(&mut out, d, details);
        }
        print_out(&out)?;
    }
    Ok(instance)
}

fn api_version(d: &DeviceInfo) -> String {
    let (major, minor, patch) = d.api_version;
    format!("{major}.{minor}.{patch}")
}

/// A device on one line, as plain `devices` prints it.
fn headline(d: &DeviceInfo) -> String {
    let compute = if d.compute_queue_family.is_some() {
        ""
    } else {
        " (no compute queue: unusable)"
    };
    format!(
        "{}: {} [{}] driver {} Vulkan {}{compute}",
        d.index,
        d.name,
        d.kind,
        d.driver,
        api_version(d)
    )
}

fn extensions(out: &mut String, list: &[ExtensionSupport]) {
    for e in list {
        let mark = if e.present { "yes" } else { "no " };
        outln!(out, "  {mark} {}: {}", e.name, e.used_for);
    }
}

/// Bytes in the largest binary unit that keeps them whole or one decimal.
fn bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    let mut value = n as f64;
    let mut unit = "bytes";
    for next in UNITS {
        if value < 1024.0 {
            break;
        }
        value /= 1024.0;
        unit = next;
    }
    if unit == "bytes" {
        format!("{n} bytes")
    } else {
        format!("{value:.1} {unit} ({n} bytes)")
    }
}

fn flags(names: &[String]) -> String {
    if names.is_empty() {
        "none".into()
    } else {
        names.join(" ")
    }
}

/// Everything about one device, in Vulkan's names, one fact a line.
fn verbose(out: &mut String, d: &DeviceInfo, details: &DeviceDetails) {
    outln!(out, "{}", headline(d));
    outln!(
        out,
        "  vendorID {:#06x}, deviceID {:#06x}, driverVersion {} ({:#x}){}",
        details.vendor_id,
        details.device_id,
        details.driver_version,
        details.driver_version_raw,
        details
            .conformance_version
            .as_ref()
            .map_or_else(String::new, |c| format!(", conformance {c}"))
    );
    compute_limits(out, &details.limits);
    match &details.compute_queue {
        Some(queue) => outln!(
            out,
            "  compute queue: family {}, {} queue(s), {}, timestampValidBits: {}",
            queue.family,
            queue.queue_count,
            flags(&queue.queue_flags),
            queue.timestamp_valid_bits
        ),
        None => outln!(out, "  compute queue: none"),
    }
    match &details.subgroup {
        Some(subgroup) => {
            outln!(out, "  subgroups:");
            outln!(out, "    subgroupSize: {}", subgroup.subgroup_size);
            outln!(
                out,
                "    supportedStages: {}",
                flags(&subgroup.supported_stages)
            );
            outln!(
                out,
                "    supportedOperations: {}",
                flags(&subgroup.supported_operations)
            );
            outln!(
                out,
                "    quadOperationsInAllStages: {}",
                subgroup.quad_operations_in_all_stages
            );
        }
        None => outln!(out, "  subgroups: not reported (a Vulkan 1.0 device)"),
    }
    outln!(out, "  memory heaps:");
    for heap in &details.memory_heaps {
        outln!(
            out,
            "    heap {}: {}, {}",
            heap.index,
            bytes(heap.size),
            flags(&heap.flags)
        );
    }
    outln!(out, "  memory types:");
    for memory_type in &details.memory_types {
        outln!(
            out,
            "    type {}: heap {}, {}",
            memory_type.index,
            memory_type.heap_index,
            flags(&memory_type.flags)
        );
    }
    let features = &details.features;
    outln!(out, "  features:");
    outln!(
        out,
        "    pipelineStatisticsQuery: {}",
        features.pipeline_statistics_query
    );
    outln!(out, "    shaderFloat64: {}", features.shader_float64);
    outln!(out, "    shaderInt64: {}", features.shader_int64);
    outln!(out, "    shaderInt16: {}", features.shader_int16);
    outln!(out, "  device extensions:");
    extensions(out, &details.extensions);
}

/// The limits a compute dispatch meets, one a line.
fn compute_limits(out: &mut String, limits: &ComputeLimits) {
    let triple = |v: [u32; 3]| format!("{} x {} x {}", v[0], v[1], v[2]);
    outln!(out, "  compute limits:");
    outln!(
        out,
        "    maxComputeWorkGroupSize: {}",
        triple(limits.max_compute_work_group_size)
    );
    outln!(
        out,
        "    maxComputeWorkGroupInvocations: {}",
        limits.max_compute_work_group_invocations
    );
    outln!(
        out,
        "    maxComputeWorkGroupCount: {}",
        triple(limits.max_compute_work_group_count)
    );
    outln!(
        out,
        "    maxComputeSharedMemorySize: {}",
        bytes(limits.max_compute_shared_memory_size.into())
    );
    outln!(
        out,
        "    maxStorageBufferRange: {}",
        bytes(limits.max_storage_buffer_range.into())
    );
    outln!(
        out,
        "    maxUniformBufferRange: {}",
        bytes(limits.max_uniform_buffer_range.into())
    );
    outln!(
        out,
        "    maxPushConstantsSize: {}",
        bytes(limits.max_push_constants_size.into())
    );
    outln!(
        out,
        "    maxBoundDescriptorSets: {}",
        limits.max_bound_descriptor_sets
    );
    outln!(
        out,
        "    maxImageDimension2D: {}",
        limits.max_image_dimension_2d
    );
    outln!(
        out,
        "    timestampPeriod: {} ns, timestampComputeAndGraphics: {}",
        limits.timestamp_period,
        limits.timestamp_compute_and_graphics
    );
}
