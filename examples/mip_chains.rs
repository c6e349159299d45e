//! Which is faster on this device: a material map's mip chain made on the
//! host and uploaded with level 0, or level 0 alone uploaded and the chain
//! blitted on the device (`RenderOptions::mip_chain`). Each round times
//! both, alternated, from the decoded level 0 to the image ready to sample
//! (`render::upload_texture`, as a renderer uploads a map: the chain's
//! making, its half-float bytes, the staging copy, the upload and the
//! blits, waited for); it prints medians and their ratio.
//!
//! ```text
//! cargo run --release --example mip_chains -- [SIDE] [ROUNDS]
//! ```
//!
//! BENCHMARKS.md "Mip chains" records what it printed here.

use std::time::{Duration, Instant};

use anyhow::Context as _;
use vkmarch::job::Session;
use vkmarch::render::{upload_texture, RenderOptions};
use vkmarch::texture::Texture;
use vkmarch::vk::{DeviceSelector, InstanceOptions, MipChain};

fn median(mut values: Vec<Duration>) -> Duration {
    values.sort();
    values[values.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<u32> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()
        .context("usage: mip_chains [SIDE] [ROUNDS]")?;
    let side = args.first().copied().unwrap_or(2048);
    let rounds = args.get(1).copied().unwrap_or(9);
    let session = Session::new(
        &InstanceOptions { validate: false },
        &DeviceSelector::Best,
        RenderOptions::default(),
    )?;
    let device = session.renderer.device();
    // Texels that differ from their neighbours, in [0, 1].
    let texels: Vec<[f32; 4]> = (0..side * side)
        .map(|i| {
            let h = i.wrapping_mul(2654435761);
            [h & 255, (h >> 8) & 255, (h >> 16) & 255, 255].map(|v| v as f32 / 255.0)
        })
        .collect();
    let base = Texture::from_linear(side, side, &texels)?;
    let chains = [MipChain::Uploaded, MipChain::Blitted];
    let mut times: [Vec<Duration>; 2] = Default::default();
    // Round 0 warms both paths (the driver's blit code, the allocator).
    for round in 0..=rounds {
        for k in 0..2 {
            let which = (k + round as usize) % 2;
            let texture = base.clone();
            let start = Instant::now();
            let image = upload_texture(device, &texture, chains[which], Duration::from_secs(120))?;
            let elapsed = start.elapsed();
            drop(image);
            if round > 0 {
                times[which].push(elapsed);
            }
        }
    }
    let [host, blitted] = times.map(median);
    println!(
        "{side}x{side}, {} levels, {rounds} rounds alternated on {}:",
        base.level_count(),
        device.info().name
    );
    println!(
        "  host chain, uploaded: {:8.2} ms",
        host.as_secs_f64() * 1e3
    );
    println!(
        "  blitted on device:    {:8.2} ms",
        blitted.as_secs_f64() * 1e3
    );
    println!(
        "  blitted / host:       {:8.2}x",
        blitted.as_secs_f64() / host.as_secs_f64()
    );
    Ok(())
}
