//! The EXR `vkmarch render SCENE -o OUT.exr` writes, written from a
//! program: the default AOVs (Cryptomatte among them), the header the CLI
//! writes (the settings as `vkmarch/*`, the scene's hash, the device, the
//! camera as `worldToCamera` and `worldToNDC`, the Cryptomatte manifest),
//! ZIPS compression, written under a temporary name and renamed into place.
//! A `RenderRequest` is what the CLI's plan makes of its flags; its fields
//! ask for the other outputs (`png`, `png_views`, `stats`, ...).
//!
//! ```text
//! cargo run --release --example render_like_the_cli -- examples/lit.toml lit.exr 320 180
//! ```
//!
//! gives the same bytes as
//! `vkmarch render examples/lit.toml --width 320 --height 180 -o lit.exr`
//! (tests/examples.rs compares them). This example uses no `ash` type; a
//! program that does (as `custom_kernel` does) must depend on the `ash`
//! version vkmarch's Cargo.toml names, 0.38, or its types will not match
//! vkmarch's.

use anyhow::Context as _;
use vkmarch::film::AovSet;
use vkmarch::job::{RenderRequest, Session};
use vkmarch::render::RenderOptions;
use vkmarch::scene::Scene;
use vkmarch::vk::{DeviceSelector, InstanceOptions};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene_path, exr_path, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: render_like_the_cli SCENE.toml OUT.exr [WIDTH HEIGHT]");
    };
    let size: Vec<u32> = rest.iter().map(|n| n.parse()).collect::<Result<_, _>>()?;
    let mut scene = Scene::load(scene_path.as_ref())?;
    if let [width, height] = size[..] {
        scene = scene.with_values(&[
            ("render.width", width.into()),
            ("render.height", height.into()),
        ])?;
    }

    let validate = std::env::var("VKMARCH_VALIDATE").is_ok_and(|v| v == "1");
    let mut session = Session::new(
        &InstanceOptions { validate },
        &DeviceSelector::Best,
        RenderOptions::default(),
    )
    .context("cannot start Vulkan")?;

    // What `render` writes with no --aov: the default set for this scene.
    let aovs = AovSet::defaults();
    let request = RenderRequest::new(scene, aovs, exr_path.into());
    let stats = session.render_to_files(&request)?;
    println!(
        "{}x{} on {}: {:.1}% hits, {:.2} mean steps; wrote {}",
        stats.width,
        stats.height,
        stats.device,
        100.0 * stats.hit_fraction,
        stats.mean_steps,
        stats.outputs.join(", ")
    );
    drop(session.renderer);
    anyhow::ensure!(
        session.instance.validation_errors() == 0,
        "the validation layer reported errors"
    );
    Ok(())
}
