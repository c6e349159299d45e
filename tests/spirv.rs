//! The SPIR-V the driver receives is valid for Vulkan: every example
//! scene's kernel, and the benchmark's stress kernel, pass the Khronos
//! validator `spirv-val` (from spirv-tools), which checks rules that
//! neither naga nor every driver enforce.

mod common;

use std::process::Command;

const TARGET_ENV: &str = "vulkan1.1";

/// Whether spirv-val runs here; under `CI=true` it must.
fn spirv_val_available() -> bool {
    match Command::new("spirv-val").arg("--version").output() {
        Ok(output) if output.status.success() => true,
        result if common::in_ci() => panic!("CI=true but spirv-val cannot run: {result:?}"),
        _ => {
            eprintln!("SKIPPED: spirv-val (spirv-tools) is not installed");
            false
        }
    }
}

#[test]
fn every_example_kernel_passes_spirv_val() {
    if !spirv_val_available() {
        return;
    }
    let dir = common::scratch_dir("spirv");
    let mut scenes: Vec<String> = ["examples", "examples/seed"]
        .iter()
        .flat_map(|folder| {
            common::files_in(&common::repo_path(folder))
                .into_iter()
                .filter(|name| name.ends_with(".toml"))
                .map(move |name| format!("{folder}/{name}"))
        })
        .collect();
    scenes.push("benches/stress.toml".into());
    assert!(scenes.len() > 15, "{scenes:?}");
    for scene in &scenes {
        let kernel = vkmarch::assembly::compile(&common::load_scene(scene)).unwrap();
        let path = dir.join("kernel.spv");
        let bytes: Vec<u8> = kernel
            .words()
            .iter()
            .flat_map(|w| w.to_le_bytes())
            .collect();
        std::fs::write(&path, bytes).unwrap();
        let output = Command::new("spirv-val")
            .args(["--target-env", TARGET_ENV])
            .arg(&path)
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{scene}: spirv-val --target-env {TARGET_ENV} failed:\n{}{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn spirv_dis(path: &std::path::Path) -> String {
    let output = Command::new("spirv-dis").arg(path).output().unwrap();
    assert!(output.status.success(), "spirv-dis {}", path.display());
    String::from_utf8(output.stdout).unwrap()
}

/// `check --emit-spirv` writes debug info: the WGSL's names, and lines of
/// the very text `check --emit-wgsl` prints, under the name that text is
/// meant to be saved as; the kernel the renderer builds by default has none.
#[test]
fn emitted_spirv_names_the_wgsl_and_cites_the_emitted_lines() {
    if !spirv_val_available() {
        return;
    }
    let dir = common::scratch_dir("spirv-debug");
    let spv = dir.join("lit.spv");
    let vkmarch = |args: &[&str]| {
        let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
            .args(args)
            .current_dir(common::repo_path("."))
            .output()
            .unwrap();
        assert!(output.status.success(), "{args:?}: {output:?}");
        String::from_utf8(output.stdout).unwrap()
    };
    vkmarch(&[
        "check",
        "examples/lit.toml",
        "--emit-spirv",
        spv.to_str().unwrap(),
    ]);
    let wgsl = vkmarch(&["check", "examples/lit.toml", "--emit-wgsl"]);
    let text = spirv_dis(&spv);
    assert!(text.contains("OpString \"lit.kernel.wgsl\""), "no OpString");
    for name in ["march", "camera_ray", "central_differences"] {
        assert!(
            text.contains(&format!("OpName %{name} \"{name}\""))
                || text.contains(&format!("\"{name}\"")),
            "no OpName for {name}"
        );
    }
    // Every cited line is a line of the emitted WGSL that holds code, and the
    // citations reach into the tracer, the last segment.
    let lines: Vec<&str> = wgsl.lines().collect();
    // naga cites line 1, column 1 for what it wrote itself (no WGSL span).
    let cited: std::collections::BTreeSet<usize> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("OpLine "))
        .filter(|rest| !rest.ends_with(" 1 1"))
        .map(|rest| rest.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(cited.len() > 100, "only {} lines cited", cited.len());
    let trace_start = lines
        .iter()
        .position(|l| *l == "// ---- shaders/trace.wgsl ----")
        .expect("the emitted WGSL marks the tracer's segment");
    assert!(cited.iter().any(|&line| line > trace_start + 1));
    for &line in &cited {
        let source = lines
            .get(line - 1)
            .unwrap_or_else(|| panic!("OpLine {line} is past the {} emitted lines", lines.len()));
        let code = source.trim();
        assert!(
            !code.is_empty() && !code.starts_with("//"),
            "OpLine {line} cites {source:?}"
        );
    }
    let output = Command::new("spirv-val")
        .args(["--target-env", TARGET_ENV])
        .arg(&spv)
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");

    let plain = dir.join("plain.spv");
    let kernel = vkmarch::assembly::compile(&common::load_scene("examples/lit.toml")).unwrap();
    let bytes: Vec<u8> = kernel
        .words()
        .iter()
        .flat_map(|w| w.to_le_bytes())
        .collect();
    std::fs::write(&plain, bytes).unwrap();
    let text = spirv_dis(&plain);
    assert!(!text.contains("OpLine") && !text.contains("OpString"));
    let _ = std::fs::remove_dir_all(&dir);
}
