//! The Vulkan layer on its own, with a kernel of the test's making: the
//! barriers a submission records follow each resource's last use, so
//! commands that depend on each other are ordered whatever their order, and
//! the validation layer stays clean. (Debian 12's layer, 1.3.239, did not
//! report a compute-to-compute barrier left out on purpose, so the barrier
//! rules themselves are held by `vk::sync`'s unit tests.)

mod common;

use std::sync::Arc;
use std::time::Duration;

use ash::vk::{BufferUsageFlags, DescriptorType};
use vkmarch::shader::{self, Segment};
use vkmarch::vk::{
    Binding, Buffer, Commands, ComputePipeline, DescriptorSet, GpuCommand, MemoryLocation,
    PipelineLayout, StorageImage,
};

const VALUES: u32 = 256;

/// Doubles and adds one to each value, and stores the same into the image's
/// red channel, so that two dispatches read what the first one wrote.
const KERNEL: &str = "
@group(0) @binding(0) var<storage, read_write> values: array<u32>;
@group(0) @binding(1) var image: texture_storage_2d<rgba32float, write>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let next = values[id.x] * 2u + 1u;
    values[id.x] = next;
    textureStore(image, vec2<u32>(id.x % 16u, id.x / 16u), vec4<f32>(f32(next), 0.0, 0.0, 1.0));
}
";

#[test]
fn dependent_commands_in_one_submission_are_ordered_without_hazards() {
    let Some(session) = common::session() else {
        return;
    };
    let device = session.renderer.device();
    let layout = Arc::new(
        PipelineLayout::new(
            device,
            &[
                DescriptorType::STORAGE_BUFFER,
                DescriptorType::STORAGE_IMAGE,
            ],
            0,
        )
        .unwrap(),
    );
    let compiled = shader::compile(&[Segment {
        name: "tests/vk_layer.rs".into(),
        text: KERNEL.into(),
    }])
    .unwrap();
    let pipeline = Arc::new(ComputePipeline::new(&layout, &compiled).unwrap());
    let bytes = u64::from(VALUES) * 4;
    let mut values = Buffer::new(
        device,
        bytes,
        BufferUsageFlags::STORAGE_BUFFER | BufferUsageFlags::TRANSFER_SRC,
        MemoryLocation::Upload,
    )
    .unwrap();
    assert!(values.write(&vec![0; bytes as usize]));
    let values = Arc::new(values);
    let image = Arc::new(StorageImage::new(device, 16, VALUES / 16).unwrap());
    let readback = |size| {
        Arc::new(
            Buffer::new(
                device,
                size,
                BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::Readback,
            )
            .unwrap(),
        )
    };
    let (values_back, image_back) = (
        readback(bytes),
        readback(u64::from(VALUES) * StorageImage::BYTES_PER_PIXEL),
    );
    let descriptors = Arc::new(
        DescriptorSet::new(
            &layout,
            vec![
                Binding::StorageBuffer(Arc::clone(&values)),
                Binding::StorageImage(Arc::clone(&image)),
            ],
        )
        .unwrap(),
    );
    let dispatch = || GpuCommand::Dispatch {
        pipeline: Arc::clone(&pipeline),
        descriptors: Arc::clone(&descriptors),
        push_constants: Vec::new(),
        workgroups: [VALUES / 64, 1, 1],
    };
    let mut commands = Commands::new(device).unwrap();
    commands
        .submit(
            vec![
                dispatch(),
                // Read-after-write and write-after-write on both resources.
                dispatch(),
                GpuCommand::CopyBuffer {
                    src: Arc::clone(&values),
                    dst: Arc::clone(&values_back),
                    size: bytes,
                },
                GpuCommand::CopyImageToBuffer {
                    image: Arc::clone(&image),
                    buffer: Arc::clone(&image_back),
                    width: 16,
                    height: VALUES / 16,
                },
                // A write after the copies' reads, then a read of its result.
                dispatch(),
            ],
            "two dispatches, copies, a third dispatch",
        )
        .unwrap();
    commands.wait(Duration::from_secs(60)).unwrap();
    drop(commands);

    let mut values_back = Arc::try_unwrap(values_back).unwrap_or_else(|_| unreachable!());
    let words: Vec<u32> = values_back
        .contents()
        .unwrap()
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes(w.try_into().unwrap()))
        .collect();
    // 0 -> 1 -> 3 when copied; the third dispatch comes after the copy.
    assert!(words.iter().all(|&w| w == 3), "{:?}", &words[..8]);
    let mut image_back = Arc::try_unwrap(image_back).unwrap_or_else(|_| unreachable!());
    let reds: Vec<f32> = image_back
        .contents()
        .unwrap()
        .chunks_exact(16)
        .map(|texel| f32::from_le_bytes(texel[..4].try_into().unwrap()))
        .collect();
    assert!(reds.iter().all(|&r| r == 3.0), "{:?}", &reds[..8]);
    common::assert_validation_clean(&session);
}

#[test]
fn a_copy_from_an_image_nothing_wrote_is_refused_before_recording() {
    let Some(session) = common::session() else {
        return;
    };
    let device = session.renderer.device();
    let image = Arc::new(StorageImage::new(device, 4, 4).unwrap());
    let buffer = Arc::new(
        Buffer::new(
            device,
            16 * StorageImage::BYTES_PER_PIXEL,
            BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::Readback,
        )
        .unwrap(),
    );
    let mut commands = Commands::new(device).unwrap();
    let err = commands
        .submit(
            vec![GpuCommand::CopyImageToBuffer {
                image,
                buffer,
                width: 4,
                height: 4,
            }],
            "a lone copy",
        )
        .unwrap_err();
    assert!(
        err.to_string()
            .contains("a lone copy: a command reads a storage image that no earlier command"),
        "{err}"
    );
    // Nothing was submitted, so the next submission goes ahead.
    assert_eq!(
        commands.wait(Duration::from_secs(1)).unwrap(),
        vkmarch::vk::Finished::default()
    );
    common::assert_validation_clean(&session);
}
