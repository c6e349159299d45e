//! `render --kernel` and `--spirv`: the module `check --emit-wgsl` prints
//! (or the SPIR-V `check --emit-spirv` writes), fed back unedited, renders
//! the very file a plain render writes; edited, it renders what the edit
//! says; a kernel whose interface differs from the renderer's fails on one
//! line naming the file and the first mismatch.

mod common;

use common::vkmarch;

use std::path::Path;
use std::process::Output;

const SCENE: &str = "examples/seed/flat.toml";
const SIZE: &[&str] = &["--width", "64", "--height", "64"];

fn render(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["--validate", "render", SCENE, "-o", out.to_str().unwrap()];
    args.extend(SIZE);
    args.extend(extra);
    vkmarch(&args)
}

fn emitted(dir: &Path) -> String {
    let output = vkmarch(&["check", SCENE, "--emit-wgsl"]);
    assert!(output.status.success());
    let text = String::from_utf8(output.stdout).unwrap();
    std::fs::write(dir.join("emitted.wgsl"), &text).unwrap();
    text
}

/// The files at `plain` and `kernel` hold the same channels bit for bit and
/// the same header, but for the user kernel's hash, which only `kernel`
/// records.
fn same_but_for_the_kernel_hash(plain: &Path, kernel: &Path) {
    use exr::prelude::{AttributeValue, Text};
    let (plain, kernel) = (common::read_exr(plain), common::read_exr(kernel));
    assert_eq!(
        common::exr_channel_bits(&plain),
        common::exr_channel_bits(&kernel)
    );
    assert_eq!(plain.attributes, kernel.attributes);
    let mut attributes = kernel.layer_data[0].attributes.other.clone();
    let hash = attributes.remove(&Text::from("vkmarch/userKernelHash"));
    assert!(
        matches!(&hash, Some(AttributeValue::Text(t)) if t.to_string().starts_with("murmur3:")),
        "{hash:?}"
    );
    assert_eq!(plain.layer_data[0].attributes.other, attributes);
}

fn channel<'a>(channels: &'a [(String, Vec<u32>)], name: &str) -> &'a [u32] {
    &channels.iter().find(|(n, _)| n == name).unwrap().1
}

#[test]
fn an_emitted_kernel_renders_as_is_and_as_edited() {
    if !common::vulkan_available() {
        assert!(!common::in_ci(), "CI=true but no Vulkan");
        return;
    }
    let dir = common::scratch_dir("user_kernel_round_trip");
    let text = emitted(&dir);
    let plain = dir.join("plain.exr");
    // The kernel a plain render of this scene compiles is the generic one.
    let output = render(&plain, &["--specialize", "never"]);
    assert!(output.status.success(), "{output:?}");

    let same = dir.join("same.exr");
    let kernel = dir.join("emitted.wgsl");
    let output = render(&same, &["--kernel", kernel.to_str().unwrap()]);
    assert!(output.status.success(), "{output:?}");
    same_but_for_the_kernel_hash(&plain, &same);

    // The edit: misses draw blue instead of the scene's background.
    let trace = text.find("// ---- shaders/trace.wgsl ----").unwrap();
    let (head, tail) = text.split_at(trace);
    let original = "    return shading.background;\n";
    assert_eq!(tail.matches(original).count(), 1);
    let edited = format!(
        "{head}{}",
        tail.replace(original, "    return vec3<f32>(0.0, 0.0, 1.0);\n")
    );
    let kernel = dir.join("blue.wgsl");
    std::fs::write(&kernel, edited).unwrap();
    let blue = dir.join("blue.exr");
    let output = render(&blue, &["--kernel", kernel.to_str().unwrap()]);
    assert!(output.status.success(), "{output:?}");

    let plain = common::exr_channel_bits(&common::read_exr(&plain));
    let blue = common::exr_channel_bits(&common::read_exr(&blue));
    let termination = channel(&plain, "termination.Y");
    assert_eq!(termination, channel(&blue, "termination.Y"));
    let (one, zero) = (1.0f32.to_bits(), 0.0f32.to_bits());
    // Misses and rays out of steps draw the background; hits are as they were.
    let hits = termination.iter().filter(|t| **t == one).count();
    assert!(hits > 50 && hits < termination.len() / 2, "{hits} hits");
    for (pixel, t) in termination.iter().enumerate() {
        if *t == one {
            for name in ["R", "G", "B", "A"] {
                assert_eq!(channel(&plain, name)[pixel], channel(&blue, name)[pixel]);
            }
        } else {
            assert_eq!(channel(&plain, "B")[pixel], zero);
            assert_eq!(channel(&blue, "B")[pixel], one, "pixel {pixel}");
            assert_eq!(channel(&blue, "R")[pixel], zero);
        }
    }
}

#[test]
fn a_kernel_that_writes_fewer_aovs_writes_only_those() {
    if !common::vulkan_available() {
        assert!(!common::in_ci(), "CI=true but no Vulkan");
        return;
    }
    let dir = common::scratch_dir("user_kernel_fewer");
    let text = emitted(&dir);
    let trace = text.find("// ---- shaders/trace.wgsl ----").unwrap();
    let (head, tail) = text.split_at(trace);
    let kernel = dir.join("surface.wgsl");
    std::fs::write(
        &kernel,
        format!("{head}const KERNEL_AOV_GROUPS: u32 = AOV_GROUP_SURFACE;\n{tail}"),
    )
    .unwrap();
    let out = dir.join("surface.exr");
    let output = render(
        &out,
        &[
            "--aov",
            "beauty,steps,normal,position",
            "--kernel",
            kernel.to_str().unwrap(),
        ],
    );
    assert!(output.status.success(), "{output:?}");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("surface.wgsl does not write beauty, position: left out of the output"),
        "{stderr}"
    );
    let names: Vec<String> = common::exr_channel_bits(&common::read_exr(&out))
        .into_iter()
        .map(|(name, _)| name)
        .collect();
    assert_eq!(names, ["N.X", "N.Y", "N.Z", "steps.Y"]);
}

#[test]
fn a_mismatched_binding_fails_on_one_line_naming_it() {
    let dir = common::scratch_dir("user_kernel_mismatch");
    let text = emitted(&dir);
    let wrong = text.replace(
        "@group(0) @binding(1) var<storage, read_write> aovs",
        "@group(0) @binding(9) var<storage, read_write> aovs",
    );
    assert_ne!(wrong, text);
    let kernel = dir.join("wrong.wgsl");
    std::fs::write(&kernel, wrong).unwrap();
    let out = dir.join("wrong.exr");
    let output = render(&out, &["--kernel", kernel.to_str().unwrap()]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains(&format!(
            "{}: binding 9 of group 0 (aovs) is not one the renderer binds",
            kernel.display()
        )),
        "{stderr}"
    );
    assert!(!out.exists());
}

/// The SPIR-V `check --emit-spirv` writes for the scene, as words.
fn emitted_spirv(dir: &Path) -> Vec<u32> {
    let file = dir.join("emitted.spv");
    let output = vkmarch(&["check", SCENE, "--emit-spirv", file.to_str().unwrap()]);
    assert!(output.status.success(), "{output:?}");
    let bytes = std::fs::read(&file).unwrap();
    bytes
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes(w.try_into().unwrap()))
        .collect()
}

fn write_spirv(path: &Path, words: &[u32]) {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn emitted_spirv_renders_as_is() {
    if !common::vulkan_available() {
        assert!(!common::in_ci(), "CI=true but no Vulkan");
        return;
    }
    let dir = common::scratch_dir("user_kernel_spirv");
    emitted_spirv(&dir);
    let plain = dir.join("plain.exr");
    let output = render(&plain, &["--specialize", "never"]);
    assert!(output.status.success(), "{output:?}");
    let same = dir.join("same.exr");
    let module = dir.join("emitted.spv");
    let output = render(&same, &["--spirv", module.to_str().unwrap()]);
    assert!(output.status.success(), "{output:?}");
    same_but_for_the_kernel_hash(&plain, &same);
}

#[test]
fn spirv_with_a_mismatched_binding_or_none_at_all_fails_on_one_line() {
    let dir = common::scratch_dir("user_kernel_spirv_mismatch");
    let mut words = emitted_spirv(&dir);
    // OpDecorate (opcode 71, 4 words) TARGET Binding (33) 1 -> 9: the aovs buffer.
    let at = (5..words.len() - 3)
        .find(|&i| words[i] == (4 << 16 | 71) && words[i + 2] == 33 && words[i + 3] == 1)
        .expect("a resource at binding 1");
    words[at + 3] = 9;
    let module = dir.join("wrong.spv");
    write_spirv(&module, &words);
    let not_spirv = dir.join("kernel.spv");
    std::fs::write(
        &not_spirv,
        "@compute @workgroup_size(8, 8, 1)\nfn main() { }\n",
    )
    .unwrap();
    for (file, message) in [
        (
            &module,
            format!(
                "{}: binding 9 of group 0 (aovs) is not one the renderer binds",
                module.display()
            ),
        ),
        (
            &not_spirv,
            format!(
                "--spirv: {}: not SPIR-V: the first word is 0x6d6f6340, not the magic number 0x07230203",
                not_spirv.display()
            ),
        ),
    ] {
        let out = dir.join("wrong.exr");
        let output = render(&out, &["--spirv", file.to_str().unwrap()]);
        assert!(!output.status.success());
        let stderr = String::from_utf8_lossy(&output.stderr);
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{stderr}");
        assert!(lines[0].contains(&message), "{stderr}");
        assert!(!out.exists());
    }
}

#[test]
fn skip_existing_tells_an_edited_kernel_apart() {
    if !common::vulkan_available() {
        assert!(!common::in_ci(), "CI=true but no Vulkan");
        return;
    }
    let dir = common::scratch_dir("user_kernel_skip_existing");
    emitted(&dir);
    let kernel = dir.join("emitted.wgsl");
    let kernel_flag = ["--kernel", kernel.to_str().unwrap(), "--skip-existing"];
    let out = dir.join("out.exr");
    let stderr = |output: &Output| String::from_utf8_lossy(&output.stderr).into_owned();
    let output = render(&out, &kernel_flag);
    assert!(output.status.success(), "{output:?}");
    let output = render(&out, &kernel_flag);
    assert!(output.status.success(), "{output:?}");
    assert!(
        stderr(&output).contains("nothing to render"),
        "{}",
        stderr(&output)
    );

    let edited = std::fs::read_to_string(&kernel).unwrap() + "// an edit\n";
    std::fs::write(&kernel, edited).unwrap();
    let output = render(&out, &kernel_flag);
    assert!(output.status.success(), "{output:?}");
    let said = stderr(&output);
    assert!(
        said.contains("re-rendering 1")
            && said.contains("the kernel changed: userKernelHash murmur3:"),
        "{said}"
    );
    // The shipped tracer does not pass for the user's kernel either.
    let output = render(&out, &["--skip-existing", "--specialize", "never"]);
    assert!(output.status.success(), "{output:?}");
    let said = stderr(&output);
    assert!(said.contains(", now none (shaders/trace.wgsl)"), "{said}");
}

/// A kernel records what it was emitted for, and a render of another
/// scene refuses it before any device is touched, naming both records,
/// where it once rendered black with status 0; a render of the scene it
/// was emitted for, with other values, takes it.
#[test]
fn a_kernel_emitted_for_another_scene_is_refused_naming_both() {
    let dir = common::scratch_dir("user_kernel_record");
    let text = emitted(&dir);
    assert!(
        text.lines().nth(1).is_some_and(
            |l| l.starts_with("// vkmarch kernel record: scene flat.toml; structure murmur3:")
        ),
        "{}",
        text.lines().take(3).collect::<Vec<_>>().join("\n")
    );
    emitted_spirv(&dir);
    let lit = vkmarch(&["check", "examples/lit.toml", "--emit-wgsl"]);
    let lit = String::from_utf8(lit.stdout).unwrap();
    let lit_record = lit.lines().nth(1).unwrap().trim_start_matches("// ");
    let lit_record = vkmarch::assembly::KernelRecord::parse(lit_record).unwrap();
    for (flag, file) in [("--kernel", "emitted.wgsl"), ("--spirv", "emitted.spv")] {
        let file = dir.join(file);
        let out = dir.join("lit.exr");
        let mut args = vec!["render", "examples/lit.toml", "-o", out.to_str().unwrap()];
        args.extend([flag, file.to_str().unwrap()]);
        let output = vkmarch(&args);
        assert!(!output.status.success(), "{flag}: {output:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        for needle in [
            format!(
                "{}: emitted for another scene: it records scene flat.toml",
                file.display()
            ),
            format!(
                "examples/lit.toml has structure {}, layout {}",
                lit_record.structure, lit_record.layout
            ),
            "vkmarch check examples/lit.toml --emit-".to_owned(),
        ] {
            assert!(stderr.contains(&needle), "{flag}: {needle:?} in {stderr}");
        }
        assert!(!out.exists());
    }
    if !common::vulkan_available() {
        assert!(!common::in_ci(), "CI=true but no Vulkan");
        return;
    }
    for (flag, file) in [("--kernel", "emitted.wgsl"), ("--spirv", "emitted.spv")] {
        let file = dir.join(file);
        let out = dir.join("flat.exr");
        let output = render(
            &out,
            &[flag, file.to_str().unwrap(), "--set", "object.radius=0.5"],
        );
        assert!(output.status.success(), "{flag}: {output:?}");
    }
}
