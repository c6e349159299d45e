//! The smallest complete compute program vkmarch's Vulkan layer allows: a
//! WGSL kernel of its own (no scene, no tracer) that squares a buffer of
//! numbers. Every handle has one owner that destroys it; the submission
//! holds its resources until the GPU is done; barriers come from how each
//! command uses each buffer. No `unsafe` here: it all lives in `vkmarch::vk`.
//!
//! ```text
//! cargo run --release --example custom_kernel -- 1000
//! ```
//!
//! `vkmarch::vk` takes and returns `ash` types (`BufferUsageFlags`,
//! `DescriptorType` below): a program of your own must depend on the `ash`
//! version vkmarch's Cargo.toml names, `ash = "0.38"` today, since types
//! of two `ash` versions are different types to the compiler.

use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use ash::vk::{BufferUsageFlags, DescriptorType};
use vkmarch::shader::{self, Segment};
use vkmarch::vk::{
    Binding, Buffer, Commands, ComputePipeline, DescriptorSet, Device, DeviceSelector, GpuCommand,
    Instance, InstanceOptions, MemoryLocation, PipelineLayout,
};

const KERNEL: &str = "
@group(0) @binding(0) var<storage, read_write> numbers: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < arrayLength(&numbers) {
        numbers[id.x] = numbers[id.x] * numbers[id.x];
    }
}
";

fn main() -> anyhow::Result<()> {
    let count: u32 = match std::env::args().nth(1) {
        Some(n) => n.parse().context("COUNT")?,
        None => 1000,
    };
    let validate = std::env::var("VKMARCH_VALIDATE").is_ok_and(|v| v == "1");
    let instance = Instance::new(&InstanceOptions { validate })?;
    let device = Device::new(Arc::clone(&instance), &DeviceSelector::Best, None)?;

    // naga validates the WGSL and writes SPIR-V; only that can make a pipeline.
    let kernel = shader::compile(&[Segment {
        name: "custom_kernel.wgsl".into(),
        text: KERNEL.into(),
    }])?;
    let layout = Arc::new(PipelineLayout::new(
        &device,
        &[DescriptorType::STORAGE_BUFFER],
        0,
    )?);
    let pipeline = Arc::new(ComputePipeline::new(&layout, &kernel)?.named("square"));

    // Host-visible memory the kernel works in place on, and a copy to read.
    let bytes = u64::from(count) * 4;
    let mut numbers = Buffer::new(
        &device,
        bytes,
        BufferUsageFlags::STORAGE_BUFFER | BufferUsageFlags::TRANSFER_SRC,
        MemoryLocation::Upload,
    )?
    .named("numbers");
    let input: Vec<u8> = (0..count).flat_map(|i| (i as f32).to_le_bytes()).collect();
    anyhow::ensure!(numbers.write(&input), "the upload buffer is not mapped");
    let numbers = Arc::new(numbers);
    let readback = Arc::new(
        Buffer::new(
            &device,
            bytes,
            BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::Readback,
        )?
        .named("readback"),
    );
    let descriptors = Arc::new(DescriptorSet::new(
        &layout,
        vec![Binding::StorageBuffer(Arc::clone(&numbers))],
    )?);

    // One submission: the dispatch, then a copy that waits for its writes.
    let mut commands = Commands::new(&device)?.named("square");
    commands.submit(
        vec![
            GpuCommand::Dispatch {
                pipeline,
                descriptors,
                push_constants: Vec::new(),
                workgroups: [count.div_ceil(64), 1, 1],
            },
            GpuCommand::CopyBuffer {
                src: numbers,
                dst: Arc::clone(&readback),
                size: bytes,
            },
        ],
        "square the numbers",
    )?;
    let finished = commands.wait(Duration::from_secs(10))?;

    // The submission has let go of the readback, so it is ours to map again.
    let mut readback =
        Arc::try_unwrap(readback).map_err(|_| anyhow::anyhow!("the readback is still shared"))?;
    let squares: Vec<f32> = readback
        .contents()
        .context("the readback buffer is not mapped")?
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let wrong = (0..count as usize)
        .filter(|&i| squares[i] != (i as f32) * (i as f32))
        .count();
    println!(
        "squared {count} numbers on {}: last {} ({wrong} wrong), GPU {:?}, {} invocations",
        device.info().name,
        squares.last().copied().unwrap_or_default(),
        finished.gpu,
        finished
            .invocations
            .map_or_else(|| "uncounted".to_owned(), |n| n.to_string()),
    );
    anyhow::ensure!(wrong == 0, "{wrong} numbers were not squared");
    drop((commands, readback, layout, device));
    anyhow::ensure!(
        instance.validation_errors() == 0,
        "the validation layer reported errors"
    );
    Ok(())
}
