//! Specialised kernels (the scene's values baked in as WGSL constants)
//! render what the generic kernel renders: the same step counts, ray ends
//! and objects on every pixel, and floats within rounding (the driver folds
//! constants and fuses operations the generic kernel leaves apart, so low
//! bits differ); by default an animated scene bakes in what its animation
//! leaves alone, so its frames share one kernel; `--stats` and the EXR
//! header say which kernel rendered.

mod common;

use std::process::Command;

use vkmarch::film::AovSet;
use vkmarch::scene::Scene;

fn example(path: &str) -> Scene {
    common::load_scene(path)
        .with_values(&[("render.width", 48.into()), ("render.height", 32.into())])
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
    scenes.push(("a keyframed radius and light".into(), keyframed(48, 32)));
    scenes.push((
        "lit, transparent, inf depth".into(),
        example("examples/lit.toml")
            .with_values(&[
                ("render.transparent_background", true.into()),
                ("render.miss_depth", (f32::INFINITY).into()),
            ])
            .unwrap(),
    ));
    let mut failures = Vec::new();
    let variants = scenes.into_iter().flat_map(|(name, scene)| {
        // An animated scene's default bakes in part of its values only.
        let partly = scene.is_animated().then(|| {
            (
                format!("{name} (auto)"),
                scene
                    .clone()
                    .with_values(&[("render.specialize", "auto".into())])
                    .unwrap(),
            )
        });
        let special = scene
            .with_values(&[("render.specialize", "always".into())])
            .unwrap();
        std::iter::once((name, special)).chain(partly)
    });
    for (name, special) in variants {
        let generic = special
            .clone()
            .with_values(&[("render.specialize", "never".into())])
            .unwrap();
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

/// A sphere whose radius and a light whose position are keyframed, at t = 0.4.
fn keyframed(width: u32, height: u32) -> Scene {
    common::scene_from(&format!(
        "version = 1\n[render]\nwidth = {width}\nheight = {height}\nmax_steps = 96\n\
         [camera]\ntype = \"look-at\"\nposition = [0.0, 1.0, -4.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 50.0\n\
         [shading]\nmodel = \"lit\"\n[[lights]]\nposition = [2.0, 2.0, -2.0]\nintensity = 6.0\n\
         [object]\ntype = \"union\"\n\
         [[object.children]]\ntype = \"sphere\"\nradius = 0.8\n\
         [[object.children]]\ntype = \"box\"\nsize = [3.0, 0.2, 3.0]\ncenter = [0.0, -1.0, 0.0]\n\
         [[animate]]\npath = \"object.children.0.radius\"\nkeys = [[0.0, 0.8], [1.0, 1.1]]\n\
         [[animate]]\npath = \"lights.0.position\"\nkeys = [[0.0, [2.0, 2.0, -2.0]], [1.0, [-2.0, 2.0, -2.0]]]\n"
    ))
    .at_time(0.4)
    .unwrap()
}

/// Under `auto` the slots an animation changes, and only those, stay
/// buffer reads, so a sequence compiles one kernel for all its frames; the
/// choice depends on the file alone, so a frame rendered on its own (a
/// farm's shard) is the sequence's frame byte for byte. `always` bakes in
/// each frame's values and compiles per frame.
#[test]
fn an_animation_bakes_what_it_leaves_alone_into_one_kernel() {
    let scene = keyframed(32, 24);
    let varying = scene.varying_slots();
    let changed: Vec<usize> = (0..scene.compiled().params.len())
        .filter(|slot| {
            let later = scene.at_time(0.9).unwrap();
            scene.compiled().params[*slot] != later.compiled().params[*slot]
        })
        .collect();
    let marked: Vec<usize> = (0..varying.len()).filter(|slot| varying[*slot]).collect();
    // The sphere's slot and the light's position; nothing else.
    assert_eq!(marked.len(), 2, "{marked:?}");
    assert_eq!(marked, changed);
    // The orbit's camera moves; its blob's other spheres, the slab and
    // the sun do not.
    let orbit = example("examples/orbit.toml").at_time(1.0).unwrap();
    let varying = orbit.varying_slots();
    let camera = orbit.compiled().camera_slot;
    assert!((camera..camera + 4).all(|slot| varying[slot]));
    let unbaked = varying.iter().filter(|v| **v).count();
    assert!(
        unbaked < orbit.compiled().params.len() / 2,
        "{unbaked} of {}",
        varying.len()
    );
    assert!(example("examples/lit.toml")
        .varying_slots()
        .iter()
        .all(|v| !v));

    let Some(mut session) = common::session() else {
        return;
    };
    let aovs = AovSet::all();
    let times = [0.0, 0.25, 0.5, 1.5];
    let frames: Vec<_> = times
        .iter()
        .map(|t| {
            let frame = scene.at_time(*t).unwrap();
            session.renderer.render(&frame, &aovs).unwrap()
        })
        .collect();
    assert!(frames.iter().all(|f| f.kernel.specialized));
    assert!(frames[0].kernel.compile.is_some());
    assert!(
        frames[1..].iter().all(|f| f.kernel.compile.is_none()),
        "one kernel for the sequence"
    );
    // The same frame in a renderer of its own, from the file again.
    let Some(mut alone) = common::session() else {
        return;
    };
    let again = alone
        .renderer
        .render(&keyframed(32, 24).at_time(0.5).unwrap(), &aovs)
        .unwrap();
    for ((name, x), (_, y)) in frames[2]
        .frame
        .named_channels()
        .zip(again.frame.named_channels())
    {
        let same = x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "{name} differs from the sequence's frame");
    }
    // The radius moves the sphere's silhouette: the frames differ.
    assert_ne!(
        frames[0].frame.named_channels().next(),
        frames[3].frame.named_channels().next()
    );

    let compiled = session.renderer.compiled_pipelines();
    for t in times {
        let frame = scene
            .at_time(t)
            .unwrap()
            .with_values(&[("render.specialize", "always".into())])
            .unwrap();
        session.renderer.render(&frame, &aovs).unwrap();
    }
    // 0.0, 0.25, 0.5 and 1.5 (past the last key, as 1.0) are four sets of values.
    assert_eq!(session.renderer.compiled_pipelines(), compiled + 4);
    common::assert_validation_clean(&session);
    common::assert_validation_clean(&alone);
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
fn the_kernel_choice_is_in_the_stats_and_the_header() {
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
        let header = common::header_text(&exr, "vkmarch/kernel").expect("vkmarch/kernel is set");
        assert_eq!(json["kernel"], header.as_str());
        assert!(
            json["naga_ms"].as_f64().is_some_and(|ms| ms > 0.0),
            "{json}"
        );
        assert!(
            json["pipeline_ms"].as_f64().is_some_and(|ms| ms > 0.0),
            "{json}"
        );
        // A new process's kernel was never dispatched: the warm-up times
        // the driver's deferred compile apart from the tiles.
        assert!(json["jit_ms"].as_f64().is_some_and(|ms| ms > 0.0), "{json}");
        header
    };
    assert_eq!(render("examples/seed/flat.toml", &[]), "specialized");
    assert_eq!(
        render("examples/seed/flat.toml", &["--specialize", "never"]),
        "generic"
    );
    assert_eq!(
        render("examples/orbit.toml", &["--time", "1"]),
        "specialized"
    );
    assert_eq!(
        render(
            "examples/orbit.toml",
            &["--time", "1", "--specialize", "never"]
        ),
        "generic"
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
    // More slots of straight code before the lights than one WGSL array
    // constructor holds.
    let spheres: Vec<String> = (0..2100)
        .map(|i| {
            format!(
                "{{ type = \"sphere\", radius = 0.1, center = [{}.0, 0.0, 0.0] }}",
                i
            )
        })
        .collect();
    let union = |cull: &str| {
        common::scene_from(&format!(
            "version = 1\n[render]\nspecialize = \"always\"\ncull = \"{cull}\"\n[object]\ntype = \"union\"\nchildren = [{}]\n",
            spheres.join(", ")
        ))
    };
    let large = union("never");
    assert!(large.compiled().params.len() > vkmarch::sdf::compile::MAX_BAKED_SLOTS);
    assert!(!large.specializes());
    // Culled, the children are data: only the union's header is baked.
    assert!(union("auto").specializes());
    let tiny = common::scene_from(
        "version = 1\n[render]\nspecialize = \"always\"\n[object]\ntype = \"sphere\"\nradius = 1e-40\n",
    );
    assert!(!tiny.specializes());
    let plain = common::scene_from(
        "version = 1\n[render]\nspecialize = \"always\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
    );
    assert!(plain.specializes());
}
