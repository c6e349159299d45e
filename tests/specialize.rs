//! Specialised kernels (the scene's values baked in as WGSL constants)
//! render what the generic kernel renders: the same step counts, ray ends
//! and objects on every pixel, and floats within rounding (the driver folds
//! constants and fuses operations the generic kernel leaves apart, so low
//! bits differ); a still gets one by default and an animated scene the
//! generic one, and `--stats` and the EXR header say which.

mod common;

use std::process::Command;

use vkmarch::film::AovSet;
use vkmarch::scene::{Scene, Specialize};

fn example(path: &str) -> Scene {
    common::load_scene(path)
        .with_resolution(Some(48), Some(32))
        .unwrap()
}

#[test]
fn specialised_kernels_render_the_generic_kernels_pixels() {
    let Some(mut session) = common::session() else {
        return;
    };
    let mut scenes: Vec<(String, Scene)> = [
        "examples/seed/displaced.toml",
        "examples/lit.toml",
        "examples/fifty-blend.toml",
        "examples/primitives.toml",
        "examples/gyroid.toml",
        "examples/orbit.toml",
        "benches/null.toml",
    ]
    .iter()
    .map(|path| (path.to_string(), example(path)))
    .collect();
    scenes.push((
        "lit, transparent, inf depth".into(),
        example("examples/lit.toml")
            .with_misses(Some(true), Some(f32::INFINITY))
            .unwrap(),
    ));
    let mut failures = Vec::new();
    for (name, scene) in scenes {
        let generic = scene.clone().with_specialize(Some(Specialize::Never));
        let special = scene.with_specialize(Some(Specialize::Always));
        let a = session.renderer.render(&generic, &AovSet::all()).unwrap();
        let b = session.renderer.render(&special, &AovSet::all()).unwrap();
        assert!(!a.kernel.specialized && b.kernel.specialized, "{name}");
        for ((channel, x), (_, y)) in a.frame.named_channels().zip(b.frame.named_channels()) {
            let exact = ["steps.Y", "termination.Y", "object.Y"].contains(&channel);
            let differing = x
                .iter()
                .zip(y)
                .filter(|(x, y)| {
                    if exact {
                        x.to_bits() != y.to_bits()
                    } else {
                        x != y && (*x - *y).abs() > 1e-3 * x.abs().max(1.0)
                    }
                })
                .count();
            // Rounding can tip a shadow ray's or a pixel's cost by a step.
            let allowed = if exact { 0 } else { x.len() / 200 };
            if differing > allowed {
                failures.push(format!("{name}: {channel} differs on {differing} pixels"));
            }
        }
    }
    common::assert_validation_clean(&session);
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn a_specialised_kernel_is_cached_by_its_values() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = |radius: f32| {
        common::scene_from(&format!(
            "version = 1\n[render]\nwidth = 16\nheight = 16\n[object]\ntype = \"sphere\"\nradius = {radius}\n"
        ))
    };
    let aovs = AovSet::all();
    let first = session.renderer.render(&scene(0.5), &aovs).unwrap();
    assert!(first.kernel.specialized && first.kernel.compile.is_some());
    let again = session.renderer.render(&scene(0.5), &aovs).unwrap();
    assert_eq!(
        again.kernel.compile, None,
        "the same values reuse the kernel"
    );
    let other = session.renderer.render(&scene(1.5), &aovs).unwrap();
    assert!(other.kernel.compile.is_some(), "new values compile anew");
    assert_eq!(session.renderer.cached_pipelines(), 2);
    // Another AOV set bakes other groups in: another kernel.
    session
        .renderer
        .render(&scene(1.5), &AovSet::new([vkmarch::film::Aov::Beauty]))
        .unwrap();
    assert_eq!(session.renderer.cached_pipelines(), 3);
    common::assert_validation_clean(&session);
}

#[test]
fn stills_are_specialised_and_animations_generic_and_the_files_say_so() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("specialize");
    let binary = env!("CARGO_BIN_EXE_vkmarch");
    let render = |scene: &str, extra: &[&str]| {
        let stats = dir.join("stats.json");
        let exr = dir.join("out.exr");
        let output = Command::new(binary)
            .args(["render", scene, "--width", "24", "--height", "16", "-o"])
            .arg(&exr)
            .arg("--stats")
            .arg(&stats)
            .args(extra)
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        let image = common::read_exr(&exr);
        let header = match image.layer_data[0]
            .attributes
            .other
            .get(&exr::meta::attribute::Text::from("vkmarch/kernel"))
        {
            Some(exr::meta::attribute::AttributeValue::Text(t)) => t.to_string(),
            other => panic!("vkmarch/kernel: {other:?}"),
        };
        assert_eq!(json["kernel"], header.as_str());
        assert!(
            json["naga_ms"].as_f64().is_some_and(|ms| ms > 0.0),
            "{json}"
        );
        assert!(
            json["pipeline_ms"].as_f64().is_some_and(|ms| ms > 0.0),
            "{json}"
        );
        header
    };
    assert_eq!(render("examples/seed/flat.toml", &[]), "specialized");
    assert_eq!(
        render("examples/seed/flat.toml", &["--specialize", "never"]),
        "generic"
    );
    assert_eq!(render("examples/orbit.toml", &["--time", "1"]), "generic");
    assert_eq!(
        render(
            "examples/orbit.toml",
            &["--time", "1", "--specialize", "always"]
        ),
        "specialized"
    );
    let output = Command::new(binary)
        .args(["render", "examples/seed/flat.toml", "-o"])
        .arg(dir.join("bad.exr"))
        .args(["--specialize", "sometimes"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains(
            "--specialize: unknown value \"sometimes\"; expected one of auto, always, never"
        ),
        "{stderr}"
    );
}

/// A block over naga's 2047-element array constructor, or a subnormal
/// parameter, cannot be baked in: such scenes keep the generic kernel.
#[test]
fn scenes_that_cannot_be_baked_keep_the_generic_kernel() {
    let spheres: Vec<String> = (0..700)
        .map(|i| {
            format!(
                "{{ type = \"sphere\", radius = 0.1, center = [{}.0, 0.0, 0.0] }}",
                i
            )
        })
        .collect();
    let large = common::scene_from(&format!(
        "version = 1\n[render]\nspecialize = \"always\"\n[object]\ntype = \"union\"\nchildren = [{}]\n",
        spheres.join(", ")
    ));
    assert!(large.compiled.params.len() > vkmarch::sdf::compile::MAX_BAKED_SLOTS);
    assert!(!large.specializes());
    let tiny = common::scene_from(
        "version = 1\n[render]\nspecialize = \"always\"\n[object]\ntype = \"sphere\"\nradius = 1e-40\n",
    );
    assert!(!tiny.specializes());
    let plain = common::scene_from(
        "version = 1\n[render]\nspecialize = \"always\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
    );
    assert!(plain.specializes());
}
