//! A sweep of one scene parameter, one frame per value, through a single
//! compiled kernel: the value changes the scene's parameter buffer, not its
//! code, so after the first frame the renderer's pipeline cache serves every
//! frame and nothing is compiled again.
//!
//! ```text
//! cargo run --release --example parameter_sweep -- examples/seed/displaced.toml 6
//! ```
//!
//! The generic kernel reads every value from the buffer; a specialised one
//! (the default for a still) bakes the values in and would compile per frame.
//!
//! It uses no `ash` type; a program that does must depend on the `ash`
//! version vkmarch's Cargo.toml names (0.38; see `custom_kernel`).

use anyhow::Context as _;
use vkmarch::film::{Aov, AovSet};
use vkmarch::job::Session;
use vkmarch::render::RenderOptions;
use vkmarch::scene::overrides::Override;
use vkmarch::scene::Scene;
use vkmarch::vk::{DeviceSelector, InstanceOptions};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene_path, frames] = args.as_slice() else {
        anyhow::bail!("usage: parameter_sweep SCENE.toml FRAMES (a scene with object.amplitude)");
    };
    let frames: u32 = frames.parse().context("FRAMES")?;
    let scene = Scene::load(scene_path.as_ref())?
        .with_values(&[("render.width", 96.into()), ("render.height", 96.into())])?
        .with_values(&[("render.specialize", "never".into())])?;

    let validate = std::env::var("VKMARCH_VALIDATE").is_ok_and(|v| v == "1");
    let mut session = Session::new(
        &InstanceOptions { validate },
        &DeviceSelector::Best,
        RenderOptions::default(),
    )
    .context("cannot start Vulkan")?;

    let aovs = AovSet::new([Aov::Beauty, Aov::Steps]);
    for frame in 0..frames {
        // Exactly what `--set object.amplitude=...` does.
        let amplitude = 0.25 * frame as f32 / frames.saturating_sub(1).max(1) as f32;
        let sweep: Override = format!("object.amplitude={amplitude}")
            .parse()
            .map_err(anyhow::Error::msg)?;
        let scene = scene.clone().with_overrides(&[sweep])?;
        let rendered = session.renderer.render(&scene, &aovs)?;
        let compiled = match rendered.kernel.compile {
            Some((naga, pipeline)) => format!("compiled (naga {naga:?}, driver {pipeline:?})"),
            None => "from the cache".to_owned(),
        };
        println!(
            "frame {frame}: amplitude {amplitude:.3}, mean {:.2} steps, kernel {compiled}",
            rendered.summary.mean_steps()
        );
    }
    println!(
        "{frames} frames, {} kernel(s) compiled",
        session.renderer.compiled_pipelines()
    );
    drop(session.renderer);
    anyhow::ensure!(
        session.instance.validation_errors() == 0,
        "the validation layer reported errors"
    );
    Ok(())
}
