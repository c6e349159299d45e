//! `--set KEY=VALUE`: a value set from the command line renders what the
//! same value written in the file renders, byte for byte; a bad one gets the
//! file's own checks with the override named, and no output; overrides are
//! recorded in the EXR header (and change its scene hash) and in `--stats`,
//! and batch manifests take them too.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn vkmarch(dir: &Path, args: &[&str]) -> Output {
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args(args)
        .current_dir(dir)
        .env_remove("VKMARCH_VALIDATE")
        .output()
        .expect("the binary runs");
    common::assert_no_validation_messages(args, &output);
    output
}

const SCENE: &str = "version = 1\n\
    [render]\nwidth = 40\nheight = 30\nmax_steps = 64\n\
    [camera]\ntype = \"look-at\"\nposition = [0.0, 1.0, -4.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 50.0\n\
    [object]\ntype = \"union\"\n\
    [[object.children]]\ntype = \"sphere\"\nradius = 1.0\n\
    [[object.children]]\ntype = \"box\"\nsize = [3.0, 0.2, 3.0]\ncenter = [0.0, -1.2, 0.0]\n";

#[test]
fn an_override_renders_what_the_edited_file_renders() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("overrides");
    std::fs::write(dir.join("scene.toml"), SCENE).unwrap();
    let edited = SCENE
        .replace("radius = 1.0", "radius = 0.6")
        .replace("fov = 50.0", "fov = 35.0")
        .replace("max_steps = 64", "max_steps = 100");
    std::fs::write(dir.join("edited.toml"), &edited).unwrap();
    let run = |args: &[&str]| {
        let output = vkmarch(&dir, args);
        assert!(
            output.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    };
    run(&[
        "render",
        "scene.toml",
        "-o",
        "set.exr",
        "--stats",
        "set.json",
        "--set",
        "object.children.0.radius=0.6",
        "--set",
        "camera.fov=35",
        "--set",
        "render.max_steps=100",
    ]);
    run(&["render", "edited.toml", "-o", "edited.exr"]);
    run(&["render", "scene.toml", "-o", "plain.exr"]);
    let set = common::exr_channel_bits(&common::read_exr(&dir.join("set.exr")));
    let edited = common::exr_channel_bits(&common::read_exr(&dir.join("edited.exr")));
    let plain = common::exr_channel_bits(&common::read_exr(&dir.join("plain.exr")));
    assert_eq!(set, edited, "the overrides render the edited file's pixels");
    assert_ne!(set, plain, "the overrides change the image");

    let recorded = "object.children.0.radius=0.6; camera.fov=35; render.max_steps=100";
    assert_eq!(
        common::header_text(&dir.join("set.exr"), "vkmarch/overrides").as_deref(),
        Some(recorded)
    );
    assert_eq!(
        common::header_text(&dir.join("plain.exr"), "vkmarch/overrides"),
        None
    );
    assert_ne!(
        common::header_text(&dir.join("set.exr"), "vkmarch/sceneHash"),
        common::header_text(&dir.join("plain.exr"), "vkmarch/sceneHash"),
        "the scene hash covers the overrides"
    );
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("set.json")).unwrap()).unwrap();
    assert_eq!(
        stats["overrides"],
        serde_json::json!([
            "object.children.0.radius=0.6",
            "camera.fov=35",
            "render.max_steps=100"
        ])
    );
    assert_eq!(stats["max_steps"], 100);
}

#[test]
fn a_bad_override_is_named_and_leaves_no_file() {
    let dir = common::scratch_dir("overrides-bad");
    std::fs::write(dir.join("scene.toml"), SCENE).unwrap();
    let cases: [(&str, &str); 7] = [
        (
            "render.max_steps=abc",
            "--set render.max_steps=abc: render.max_steps: invalid type: string \"abc\", expected u32",
        ),
        (
            "render.max_step=12",
            "unknown field `max_step`, expected one of",
        ),
        (
            "render.max_steps=0",
            "--set render.max_steps=0: render.max_steps: must be between 1 and 100000, got 0",
        ),
        (
            "object.children.5.radius=1",
            "`object.children` has 2 entries, indexed from 0: no `5`",
        ),
        (
            "camera.fov=-3",
            "--set camera.fov=-3: camera.fov: must be between 0 and 180 degrees",
        ),
        ("objekt.radius=1", "did you mean `object`?"),
        ("render.max_steps", "--set render.max_steps: expected KEY=VALUE"),
    ];
    for (set, expected) in cases {
        let output = vkmarch(
            &dir,
            &["render", "scene.toml", "-o", "out.exr", "--set", set],
        );
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{set}: {stderr}");
        assert!(
            stderr.contains(expected),
            "{set}: {stderr:?} lacks {expected:?}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!dir.join("out.exr").exists(), "{set} left a file");
    }
}

#[test]
fn a_batch_manifest_sweeps_a_value() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("overrides-batch");
    std::fs::write(dir.join("scene.toml"), SCENE).unwrap();
    let mut manifest = String::new();
    for (i, radius) in [0.5, 0.8].iter().enumerate() {
        manifest.push_str(&format!(
            "[[job]]\nname = \"r{i}\"\nscene = \"scene.toml\"\noutput = \"r{i}.exr\"\n\
             set = [\"object.children.0.radius={radius}\", \"camera.position=[0.0, 1.5, -4.5]\"]\n"
        ));
    }
    std::fs::write(dir.join("jobs.toml"), manifest).unwrap();
    let output = vkmarch(&dir, &["batch", "jobs.toml"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for (i, radius) in ["0.5", "0.8"].iter().enumerate() {
        assert_eq!(
            common::header_text(&dir.join(format!("r{i}.exr")), "vkmarch/overrides"),
            Some(format!(
                "object.children.0.radius={radius}; camera.position=[0.0, 1.5, -4.5]"
            ))
        );
    }
    let a = common::exr_channel_bits(&common::read_exr(&dir.join("r0.exr")));
    let b = common::exr_channel_bits(&common::read_exr(&dir.join("r1.exr")));
    assert_ne!(a, b);
}
