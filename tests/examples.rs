//! The library examples a Vulkan learner starts from build (cargo test
//! builds every example) and run, small, with validation on, and print what
//! they should.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

/// The example binary `cargo test` built beside this test's own.
fn example(name: &str) -> PathBuf {
    let deps = std::env::current_exe().unwrap();
    let path = deps
        .parent()
        .and_then(|deps| deps.parent())
        .unwrap()
        .join("examples")
        .join(name);
    assert!(
        path.exists(),
        "{} is missing: run the whole suite (cargo test builds the examples) or cargo build --profile test --examples",
        path.display()
    );
    path
}

fn run(name: &str, args: &[&str]) -> Option<String> {
    // The examples pick the device as the binary does, and need one.
    common::session()?;
    let output: Output = Command::new(example(name))
        .args(args)
        .current_dir(common::repo_path("."))
        .env("VKMARCH_VALIDATE", "1")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(output.status.success(), "{name} {args:?}: {output:?}");
    common::assert_no_validation_messages(args, &output);
    Some(stdout)
}

#[test]
fn render_to_exr_writes_the_frame_it_describes() {
    let dir = common::scratch_dir("example-render");
    let exr = dir.join("lit.exr");
    let Some(stdout) = run(
        "render_to_exr",
        &["examples/lit.toml", exr.to_str().unwrap(), "48", "32"],
    ) else {
        return;
    };
    let image = common::read_exr(&exr);
    let layer = &image.layer_data[0];
    assert_eq!(layer.size.width(), 48);
    assert_eq!(layer.size.height(), 32);
    let channel = |name: &str| {
        let found = layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .unwrap_or_else(|| panic!("no {name}"));
        found.sample_data.values_as_f32().collect::<Vec<f32>>()
    };
    let centre = 16 * 48 + 24;
    let steps = channel("steps.Y")[centre];
    let depth = channel("Z")[centre];
    assert!(
        stdout.contains(&format!(
            "centre pixel took {steps} steps to depth {depth:.4}"
        )),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn parameter_sweep_compiles_one_kernel_for_every_frame() {
    let Some(stdout) = run("parameter_sweep", &["examples/seed/displaced.toml", "4"]) else {
        return;
    };
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 5, "{stdout}");
    assert!(lines[0].contains("kernel compiled"), "{stdout}");
    assert!(
        lines[1..4]
            .iter()
            .all(|l| l.ends_with("kernel from the cache")),
        "{stdout}"
    );
    assert_eq!(lines[4], "4 frames, 1 kernel(s) compiled");
    // The amplitude reaches the field: the frames differ.
    let means: Vec<&str> = lines[..4]
        .iter()
        .map(|l| l.split("mean ").nth(1).unwrap())
        .collect();
    assert_ne!(means[0], means[3], "{stdout}");
}

#[test]
fn custom_kernel_squares_every_number() {
    let Some(stdout) = run("custom_kernel", &["1000"]) else {
        return;
    };
    assert!(
        stdout.contains("squared 1000 numbers on ") && stdout.contains("last 998001 (0 wrong)"),
        "{stdout}"
    );
    // 16 workgroups of 64, where the device counts invocations.
    assert!(
        stdout.ends_with("1024 invocations\n") || stdout.ends_with("uncounted invocations\n"),
        "{stdout}"
    );
}

#[test]
fn render_like_the_cli_writes_the_clis_bytes() {
    let dir = common::scratch_dir("example-like-cli");
    let (example_exr, cli_exr) = (dir.join("example.exr"), dir.join("cli.exr"));
    let Some(stdout) = run(
        "render_like_the_cli",
        &[
            "examples/lit.toml",
            example_exr.to_str().unwrap(),
            "48",
            "32",
        ],
    ) else {
        return;
    };
    assert!(stdout.starts_with("48x32 on "), "{stdout}");
    let output = common::vkmarch(&[
        "--quiet",
        "render",
        "examples/lit.toml",
        "--width",
        "48",
        "--height",
        "32",
        "-o",
        cli_exr.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{output:?}");
    let (example, cli) = (
        std::fs::read(&example_exr).unwrap(),
        std::fs::read(&cli_exr).unwrap(),
    );
    // Cryptomatte's channels and manifest, as the CLI writes by default.
    let image = common::read_exr(&example_exr);
    let manifest = common::cryptomatte_attribute(&image.layer_data[0], "manifest");
    assert!(manifest.starts_with('{'), "{manifest}");
    assert!(image.layer_data[0]
        .channel_data
        .list
        .iter()
        .any(|c| c.name.to_string() == "CryptoObject00.R"));
    assert!(example == cli, "the example's EXR differs from the CLI's");
    let _ = std::fs::remove_dir_all(&dir);
}
