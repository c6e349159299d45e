//! Device faults: a capped device memory fails like the driver's own
//! out-of-memory and leaves a session that still renders; a tile that never
//! finishes abandons the device without hanging; and destroying a session
//! leaves the validation layer (core, synchronization and best-practices
//! checks) nothing to report, leaks included.

mod common;

use std::sync::{Arc, Weak};
use std::time::Duration;

use vkmarch::film::{Aov, AovSet};
use vkmarch::render::{RenderError, RenderOptions, TileSize};
use vkmarch::vk::{Instance, VkError};

/// Every ray of this scene runs all 16384 of its steps: about 5 s for
/// 256x256 pixels on lavapipe with two cores.
const SLOW_SCENE: &str = r#"
version = 1

[render]
width = 256
height = 256
max_steps = 16384
step_scale = 0.0001
tracer = "exact"

[camera]
type = "tutorial"
position = [0.0, 0.0, -5.0]
image_plane = 1.0

[shading]
model = "flat"
color = [1.0, 1.0, 1.0]
background = [0.0, 0.0, 0.0]

[object]
type = "sphere"
center = [0.0, 0.0, 0.0]
radius = 1.0
"#;

fn small_scene(width: u32) -> vkmarch::scene::Scene {
    common::load_scene("examples/seed/displaced.toml")
        .with_values(&[
            ("render.width", width.into()),
            ("render.height", width.into()),
        ])
        .unwrap()
}

/// Drops the session and checks that the instance really went (so the
/// layer's leak checks at vkDestroyDevice and vkDestroyInstance ran) and
/// that the layer reported nothing but the documented benign warnings.
fn assert_destroyed_cleanly(session: vkmarch::job::Session) {
    let log = session.instance.validation_log();
    let instance: Weak<Instance> = Arc::downgrade(&session.instance);
    drop(session);
    assert!(
        instance.upgrade().is_none(),
        "the instance outlived its session: something still holds the device"
    );
    assert_eq!(
        (log.errors(), log.warnings()),
        (0, 0),
        "the validation layer reported errors or warnings (see stderr)"
    );
}

#[test]
fn a_session_leaves_nothing_behind() {
    let Some(mut session) = common::session_with(RenderOptions {
        tile: Some(TileSize {
            width: 24,
            height: 16,
        }),
        ..RenderOptions::default()
    }) else {
        return;
    };
    for width in [40, 64] {
        session
            .renderer
            .render(&small_scene(width), &AovSet::all())
            .unwrap();
    }
    assert!(session.renderer.device().memory_in_use() > 0);
    assert_destroyed_cleanly(session);
}

#[test]
fn a_memory_limit_fails_like_the_driver_and_the_session_recovers() {
    const LIMIT: u64 = 12 << 20;
    let Some(mut session) = common::session_with(RenderOptions {
        tile: Some(TileSize {
            width: 512,
            height: 512,
        }),
        device_memory_limit: Some(LIMIT),
        ..RenderOptions::default()
    }) else {
        return;
    };
    // Two 512x512 tile slots need far more than 12 MiB.
    let err = session
        .renderer
        .render(&small_scene(512), &AovSet::all())
        .expect_err("a render past the memory limit must fail");
    match &err {
        RenderError::Vulkan(VkError::OutOfMemory { limit, result, .. }) => {
            assert_eq!(*limit, Some(LIMIT));
            assert_eq!(*result, ash::vk::Result::ERROR_OUT_OF_DEVICE_MEMORY);
        }
        other => panic!("expected an out-of-memory error, got {other:?}"),
    }
    let message = err.to_string();
    for expected in [
        "out of device memory",
        "ERROR_OUT_OF_DEVICE_MEMORY",
        "the session's limit is 12.0 MiB",
        "smaller tiles",
    ] {
        assert!(message.contains(expected), "{message}");
    }
    // The half-built tile slots were freed.
    assert_eq!(session.renderer.device().memory_in_use(), 0);

    // A render that fits still works on the same session, and is right.
    let scene = small_scene(48);
    let gpu = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    let cpu = vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap();
    assert!(
        common::agreement(&gpu, &cpu, &["steps.Y", "termination.Y"], 0.0) > 0.995,
        "the render after an out-of-memory error disagrees with the CPU reference"
    );
    assert!(session.renderer.device().memory_in_use() <= LIMIT);
    assert_destroyed_cleanly(session);
}

#[test]
fn a_tile_that_never_finishes_abandons_the_device_without_hanging() {
    let Some(mut session) = common::session_with(RenderOptions {
        timeout: Duration::from_millis(10),
        ..RenderOptions::default()
    }) else {
        return;
    };
    let slow = common::scene_from(SLOW_SCENE);
    let err = session
        .renderer
        .render(&slow, &AovSet::new([Aov::Steps]))
        .expect_err("a 5 s tile must not finish within 10 ms");
    let message = err.to_string();
    assert!(
        matches!(
            err,
            RenderError::Vulkan(VkError::Timeout {
                abandoned: Some(_),
                ..
            })
        ),
        "{message}"
    );
    for expected in [
        "did not finish tile 256x256+0+0 of 256x256 within 10ms",
        "the device was abandoned",
        "smaller tiles",
        "fewer steps",
    ] {
        assert!(message.contains(expected), "{message}");
    }
    // Further work is refused at once rather than queued behind the hung tile.
    let again = session
        .renderer
        .render(&small_scene(16), &AovSet::all())
        .expect_err("an abandoned device must refuse work");
    assert!(
        matches!(again, RenderError::Vulkan(VkError::Abandoned)),
        "{again}"
    );
    assert_eq!(session.instance.validation_errors(), 0);
    // Dropping leaks what the GPU may still use instead of waiting for it.
    drop(session);
}

#[test]
fn batch_gives_the_job_after_a_hung_one_a_new_device() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("faults-batch");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    std::fs::write(dir.join("slow.toml"), SLOW_SCENE).unwrap();
    // Both jobs have the same settings, so without the device check the
    // second would share the abandoned session.
    let manifest = format!(
        "[defaults]\ntimeout = 0.3\n\n\
         [[job]]\nname = \"hung\"\nscene = \"{}\"\noutput = \"{}\"\naov = \"steps\"\n\n\
         [[job]]\nname = \"after\"\nscene = \"{}\"\noutput = \"{}\"\nwidth = 32\nheight = 24\n",
        path("slow.toml"),
        path("hung.exr"),
        common::repo_path("examples/seed/flat.toml").display(),
        path("after.exr"),
    );
    std::fs::write(dir.join("jobs.toml"), manifest).unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["--validate", "batch", &path("jobs.toml")])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("job 1 (hung)") && stderr.contains("the device was abandoned"),
        "{stderr}"
    );
    assert!(stderr.contains("1 job(s) ok, 1 failed"), "{stderr}");
    assert_eq!(
        common::files_in(&dir),
        ["after.exr", "jobs.toml", "slow.toml"]
    );
}

/// A batch that makes three sessions (the second job needs another
/// timeout, the third a new device after the second hangs) reports each
/// session's validation counts, read once its instance is gone, and not
/// only the last one's.
#[test]
fn batch_reports_the_validation_of_every_session() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("faults-batch-sessions");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    std::fs::write(dir.join("slow.toml"), SLOW_SCENE).unwrap();
    let flat = common::repo_path("examples/seed/flat.toml");
    let manifest = format!(
        "[[job]]\nname = \"first\"\nscene = \"{flat}\"\noutput = \"{}\"\nwidth = 16\nheight = 16\n\n\
         [[job]]\nname = \"hung\"\nscene = \"{}\"\noutput = \"{}\"\naov = \"steps\"\ntimeout = 0.3\n\n\
         [[job]]\nname = \"after\"\nscene = \"{flat}\"\noutput = \"{}\"\nwidth = 16\nheight = 16\ntimeout = 0.3\n",
        path("first.exr"),
        path("slow.toml"),
        path("hung.exr"),
        path("after.exr"),
        flat = flat.display(),
    );
    std::fs::write(dir.join("jobs.toml"), manifest).unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["--validate", "batch", &path("jobs.toml"), "--report", "-"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("2 job(s) ok, 1 failed"), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(
        report["sessions"],
        serde_json::json!([
            {"jobs": ["first"], "validation_errors": 0, "validation_warnings": 0, "leak_checked": true},
            {"jobs": ["hung"], "validation_errors": 0, "validation_warnings": 0, "leak_checked": false},
            {"jobs": ["after"], "validation_errors": 0, "validation_warnings": 0, "leak_checked": true},
        ]),
        "{stderr}"
    );
}

#[test]
fn a_user_function_that_never_returns_times_out_and_the_process_exits() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("faults-spin");
    let scene = dir.join("spin.toml");
    std::fs::write(
        &scene,
        format!(
            "version = 1\n\n[object]\ntype = \"wgsl\"\nfile = \"{}\"\nfunction = \"spin_sdf\"\n",
            common::repo_path("tests/data/spin.wgsl").display()
        ),
    )
    .unwrap();
    let out = dir.join("spin.exr");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(["--validate", "render"])
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .args(["--width", "128", "--height", "128", "--timeout", "0.2"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for expected in [
        "did not finish tile 128x128+0+0 of 128x128 within 200ms",
        "--tile",
    ] {
        assert!(stderr.contains(expected), "{stderr}");
    }
    assert_eq!(common::files_in(&dir), ["spin.toml"]);
}

/// lavapipe ends an invocation's loops after 65535 iterations in all and
/// reports the cut ray as a miss; a scene that could reach that is refused
/// there, and traced whole elsewhere.
#[test]
fn rays_the_driver_would_cut_short_are_refused_on_lavapipe() {
    let Some(mut session) = common::session() else {
        return;
    };
    let steps = |max_steps: u32| {
        common::scene_from(
            &SLOW_SCENE
                .replace("max_steps = 16384", &format!("max_steps = {max_steps}"))
                .replace("width = 256", "width = 1")
                .replace("height = 256", "height = 1"),
        )
    };
    // The one ray goes straight at the sphere and needs about 83000 steps.
    assert_eq!(
        vkmarch::render::loop_iterations_bound(&steps(70_000)),
        70_073
    );
    let within = session
        .renderer
        .render(&steps(60_000), &AovSet::all())
        .unwrap();
    assert_eq!(within.frame.channel("steps.Y").unwrap(), [60_000.0]);
    assert_eq!(within.frame.channel("termination.Y").unwrap(), [2.0]);
    let beyond = session.renderer.render(&steps(70_000), &AovSet::all());
    if session.renderer.device().info().name.contains("llvmpipe") {
        let message = beyond.expect_err("lavapipe must refuse").to_string();
        for expected in [
            "up to 70073 loop iterations",
            "after 65535",
            "render.max_steps",
        ] {
            assert!(message.contains(expected), "{message}");
        }
    } else {
        let frame = beyond.unwrap().frame;
        assert_eq!(frame.channel("steps.Y").unwrap(), [70_000.0]);
    }
    common::assert_validation_clean(&session);
}

/// One device, two renderers on two threads submitting at once render the
/// one image, validation clean. (The queue lock that Vulkan's external
/// synchronisation rule asks for is not what this proves: without it the
/// race was not caught here in three runs.)
#[test]
fn two_threads_share_one_device() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 64.into()), ("render.height", 48.into())])
        .unwrap();
    let options = RenderOptions {
        tile: Some(TileSize::square(8)),
        ..RenderOptions::default()
    };
    let device = Arc::clone(session.renderer.device());
    let frames: Vec<_> = std::thread::scope(|threads| {
        let workers: Vec<_> = (0..2)
            .map(|_| {
                let (device, scene, options) =
                    (Arc::clone(&device), scene.clone(), options.clone());
                threads.spawn(move || {
                    let mut renderer = vkmarch::render::Renderer::new(device, options).unwrap();
                    (0..3)
                        .map(|_| {
                            renderer
                                .render(&scene, &AovSet::new([Aov::Beauty]))
                                .unwrap()
                                .frame
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap())
            .collect()
    });
    // Every render of the one scene is the same image.
    let first = frames[0].channel("R").unwrap().to_vec();
    assert!(frames
        .iter()
        .all(|f| f.channel("R").unwrap() == first.as_slice()));
    let alone = session
        .renderer
        .render(&scene, &AovSet::new([Aov::Beauty]))
        .unwrap();
    assert_eq!(alone.frame.channel("R").unwrap(), first.as_slice());
    common::assert_validation_clean(&session);
}

/// A buffer of 0 bytes is refused before Vulkan sees it.
#[test]
fn a_zero_sized_buffer_is_an_error() {
    let Some(session) = common::session() else {
        return;
    };
    let result = vkmarch::vk::Buffer::new(
        session.renderer.device(),
        0,
        ash::vk::BufferUsageFlags::STORAGE_BUFFER,
        vkmarch::vk::MemoryLocation::Device,
    );
    assert!(
        matches!(&result, Err(VkError::Unsupported(m)) if m.contains("0 bytes")),
        "{:?}",
        result.err()
    );
    common::assert_validation_clean(&session);
}
