//! `vkmarch devices --json` and `--verbose` on this machine's devices
//! (lavapipe here): the JSON parses, its limits are those a compute kernel
//! can be dispatched under, and the text names the same fields.

mod common;

use std::process::Command;

fn devices(args: &[&str]) -> String {
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .arg("devices")
        .args(args)
        .env_remove("VKMARCH_VALIDATE")
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "devices {args:?}: {stderr}");
    String::from_utf8(output.stdout).unwrap()
}

#[test]
fn devices_json_has_the_compute_limits_memory_and_extensions() {
    if !common::vulkan_available() {
        return;
    }
    let json: serde_json::Value = serde_json::from_str(&devices(&["--json"])).unwrap();
    let instance_extensions = json["instanceExtensions"].as_array().unwrap();
    let debug_utils = instance_extensions
        .iter()
        .find(|e| e["name"] == "VK_EXT_debug_utils")
        .expect("VK_EXT_debug_utils is listed");
    assert!(debug_utils["present"].is_boolean());
    let list = json["devices"].as_array().unwrap();
    assert!(!list.is_empty());
    for device in list {
        let number =
            |value: &serde_json::Value| value.as_u64().unwrap_or_else(|| panic!("{value}"));
        let limits = &device["limits"];
        // vkmarch's kernel runs 8x8 workgroups: every usable device has room.
        assert!(
            number(&limits["maxComputeWorkGroupInvocations"]) >= 64,
            "{limits}"
        );
        let size = limits["maxComputeWorkGroupSize"].as_array().unwrap();
        assert_eq!(size.len(), 3);
        assert!(size.iter().all(|s| number(s) >= 1), "{limits}");
        assert!(
            number(&limits["maxStorageBufferRange"]) >= 1 << 27,
            "the spec's minimum"
        );
        assert!(
            number(&limits["maxUniformBufferRange"]) >= 16384,
            "the spec's minimum"
        );
        assert!(
            number(&limits["maxPushConstantsSize"]) >= 128,
            "the spec's minimum"
        );
        assert!(
            number(&limits["maxComputeSharedMemorySize"]) >= 16384,
            "the spec's minimum"
        );
        assert!(limits["timestampPeriod"].as_f64().unwrap() > 0.0);
        let subgroup = &device["subgroup"];
        let subgroup_size = number(&subgroup["subgroupSize"]);
        assert!(
            subgroup_size >= 1 && subgroup_size.is_power_of_two(),
            "{subgroup}"
        );
        let operations = subgroup["supportedOperations"].as_array().unwrap();
        // Vulkan 1.1 requires basic operations in compute shaders.
        assert!(operations.iter().any(|o| o == "basic"), "{subgroup}");
        assert!(subgroup["supportedStages"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s == "compute"));
        let queue = &device["computeQueue"];
        assert!(queue["queueFlags"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "compute"));
        assert!(number(&queue["timestampValidBits"]) <= 64);
        let heaps = device["memoryHeaps"].as_array().unwrap();
        assert!(!heaps.is_empty());
        assert!(heaps.iter().all(|h| number(&h["size"]) > 0));
        let types = device["memoryTypes"].as_array().unwrap();
        assert!(!types.is_empty());
        for memory_type in types {
            assert!(
                number(&memory_type["heapIndex"]) < heaps.len() as u64,
                "{memory_type}"
            );
        }
        // vkmarch reads tiles back through host-visible memory.
        assert!(types.iter().any(|t| t["flags"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "hostVisible")));
        let extensions = device["extensions"].as_array().unwrap();
        assert!(extensions
            .iter()
            .any(|e| e["name"] == "VK_KHR_pipeline_executable_properties"
                && e["present"].is_boolean()));
        assert!(device["driver"].as_str().is_some_and(|d| !d.is_empty()));
        assert!(device["apiVersion"].as_str().unwrap().starts_with("1."));
    }
}

#[test]
fn devices_verbose_names_the_limits_in_vulkans_words() {
    if !common::vulkan_available() {
        return;
    }
    let text = devices(&["--verbose"]);
    for field in [
        "maxComputeWorkGroupSize: ",
        "maxComputeWorkGroupInvocations: ",
        "maxComputeWorkGroupCount: ",
        "maxComputeSharedMemorySize: ",
        "maxStorageBufferRange: ",
        "maxUniformBufferRange: ",
        "maxPushConstantsSize: ",
        "timestampPeriod: ",
        "timestampValidBits: ",
        "subgroupSize: ",
        "supportedOperations: ",
        "supportedStages: ",
        "heap 0: ",
        "type 0: heap ",
        "VK_EXT_debug_utils",
        "VK_KHR_pipeline_executable_properties",
        "VK_EXT_memory_budget",
    ] {
        assert!(text.contains(field), "--verbose lacks {field:?}:\n{text}");
    }
    // The plain listing stays one line per device.
    let plain = devices(&[]);
    let json: serde_json::Value = serde_json::from_str(&devices(&["--json"])).unwrap();
    assert_eq!(
        plain.lines().count(),
        json["devices"].as_array().unwrap().len()
    );
}
