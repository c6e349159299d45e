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
