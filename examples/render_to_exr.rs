//! The smallest in-process render: load a scene, trace it on the best
//! Vulkan device into a `Frame`, read a few of its AOVs, and write the frame
//! as an EXR.
//!
//! ```text
//! cargo run --release --example render_to_exr -- examples/lit.toml lit.exr 320 180
//! ```
//!
//! `VKMARCH_VALIDATE=1` turns on the Khronos validation layer, as for the
//! binary.
//!
//! It uses no `ash` type; a program that does must depend on the `ash`
//! version vkmarch's Cargo.toml names (0.38; see `custom_kernel`).

use anyhow::Context as _;
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::Session;
use vkmarch::output::{encode_exr, ExrFormat, ExrMetadata};
use vkmarch::render::RenderOptions;
use vkmarch::scene::Scene;
use vkmarch::vk::{DeviceSelector, InstanceOptions};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene_path, exr_path, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: render_to_exr SCENE.toml OUT.exr [WIDTH HEIGHT]");
    };
    let size: Vec<u32> = rest.iter().map(|n| n.parse()).collect::<Result<_, _>>()?;

    // A scene is parsed, validated and compiled to WGSL here, on the host.
    let mut scene = Scene::load(scene_path.as_ref())?;
    if let [width, height] = size[..] {
        scene = scene.with_values(&[
            ("render.width", width.into()),
            ("render.height", height.into()),
        ])?;
    }

    // An instance, the best device and a renderer: what `vkmarch render` opens.
    let validate = std::env::var("VKMARCH_VALIDATE").is_ok_and(|v| v == "1");
    let mut session = Session::new(
        &InstanceOptions { validate },
        &DeviceSelector::Best,
        RenderOptions::default(),
    )
    .context("cannot start Vulkan")?;

    // One call traces every tile; the frame holds each AOV's channels.
    let aovs = AovSet::new([Aov::Beauty, Aov::Steps, Aov::Depth]);
    let rendered = session.renderer.render(&scene, &aovs)?;
    let frame = &rendered.frame;
    let (width, height) = (scene.width() as usize, scene.height() as usize);
    let centre = height / 2 * width + width / 2;
    let steps = frame.channel("steps.Y").context("the steps AOV")?;
    let depth = frame.channel("Z").context("the depth AOV")?;
    println!(
        "{width}x{height} on {}: centre pixel took {} steps to depth {:.4}; mean {:.2} steps, {:.1}% hits, GPU {:?}",
        session.renderer.device().info().name,
        steps[centre],
        depth[centre],
        rendered.summary.mean_steps(),
        100.0 * rendered.summary.hit_fraction(),
        rendered.timings.gpu,
    );

    // The frame as an EXR, every channel float32, no vkmarch header (the
    // CLI's EXR, header and all: the render_like_the_cli example).
    let bytes = encode_exr(frame, &ExrMetadata::default(), &ExrFormat::default())?;
    std::fs::write(exr_path, bytes).with_context(|| format!("writing {exr_path}"))?;
    println!("wrote {exr_path}");
    drop(session.renderer);
    anyhow::ensure!(
        session.instance.validation_errors() == 0,
        "the validation layer reported errors"
    );
    Ok(())
}
