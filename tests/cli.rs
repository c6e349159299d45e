//! The binary end to end: a successful render, and every kind of bad input,
//! each giving one clear error line, a non-zero exit and no output file.

mod common;

use common::vkmarch;

use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs a failing command and checks its one-line error and the empty folder.
fn assert_fails(dir: &Path, args: &[&str], expected: &[&str]) {
    let output = vkmarch(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{args:?} succeeded");
    assert!(
        output.status.code().is_some(),
        "{args:?} was killed by a signal: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: expected one error line, got:\n{stderr}"
    );
    assert!(lines[0].starts_with("vkmarch: error: "), "{stderr}");
    for part in expected {
        assert!(stderr.contains(part), "{args:?}: {stderr:?} lacks {part:?}");
    }
    assert_eq!(
        common::files_in(dir),
        Vec::<String>::new(),
        "{args:?} left files behind"
    );
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

#[test]
fn renders_an_example_with_validation() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-ok");
    let exr = dir.join("flat.exr");
    let png = dir.join("flat.png");
    let stats = dir.join("stats.json");
    let output = vkmarch(&[
        "--validate",
        "render",
        "examples/seed/flat.toml",
        "-o",
        exr.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
        "--png-aov",
        "steps",
        "--stats",
        stats.to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "64",
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(!stderr.contains("vulkan error"), "{stderr}");
    assert_eq!(
        common::files_in(&dir),
        ["flat.exr", "flat.png", "flat.steps.png", "stats.json"]
    );
    assert_eq!(image::open(&png).unwrap().to_rgb8().dimensions(), (96, 64));
}

#[test]
fn tracer_flags_override_the_scene_and_are_recorded() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-tracer");
    let attribute = |image: &exr::image::FlatImage, name: &str| match image.layer_data[0]
        .attributes
        .other
        .get(&exr::meta::attribute::Text::from(name))
    {
        Some(exr::meta::attribute::AttributeValue::Text(text)) => Some(text.to_string()),
        Some(exr::meta::attribute::AttributeValue::F32(value)) => Some(value.to_string()),
        _ => None,
    };
    for (name, flags, tracer, settings) in [
        ("preset", &[][..], "exact", None),
        (
            "flags",
            &[
                "--tracer",
                "enhanced",
                "--over-relaxation",
                "1.3",
                "--pixel-cone",
                "0.5",
            ][..],
            "enhanced",
            Some(("1.3", "0.5")),
        ),
    ] {
        let exr = dir.join(format!("{name}.exr"));
        let stats = dir.join(format!("{name}.json"));
        let mut args = vec![
            "render",
            "examples/seed/flat.toml",
            "-o",
            exr.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
            "--width",
            "32",
            "--height",
            "24",
        ];
        args.extend_from_slice(flags);
        let output = vkmarch(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let image = common::read_exr(&exr);
        assert_eq!(attribute(&image, "vkmarch/tracer").as_deref(), Some(tracer));
        assert_eq!(
            attribute(&image, "vkmarch/overRelaxation").zip(attribute(&image, "vkmarch/pixelCone")),
            settings.map(|(w, k)| (w.to_owned(), k.to_owned())),
        );
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        assert_eq!(json["tracer"], tracer);
        match settings {
            Some(_) => {
                assert_eq!(json["over_relaxation"], 1.3);
                assert_eq!(json["pixel_cone"], 0.5);
            }
            None => {
                assert!(json["over_relaxation"].is_null());
                assert!(json["pixel_cone"].is_null());
            }
        }
    }
}

#[test]
fn devices_lists_the_device() {
    if !common::vulkan_available() {
        return;
    }
    let output = vkmarch(&["devices"]);
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.starts_with("0: "), "{stdout}");
    assert!(stdout.contains("Vulkan 1."), "{stdout}");
}

#[test]
fn scene_file_errors() {
    let dir = common::scratch_dir("cli-scene");
    let inputs = common::scratch_dir("cli-scene-inputs");
    let out = dir.join("out.exr");
    let out = out.to_str().unwrap();
    let valid = std::fs::read_to_string(common::repo_path("examples/seed/flat.toml")).unwrap();

    let missing = inputs.join("missing.toml");
    assert_fails(
        &dir,
        &["render", missing.to_str().unwrap(), "-o", out],
        &["missing.toml", "cannot read the scene file"],
    );
    assert_fails(
        &dir,
        &["render", inputs.to_str().unwrap(), "-o", out],
        &["cannot read the scene file"],
    );
    let malformed = write(
        &inputs,
        "malformed.toml",
        b"version = 1\n[render\nwidth = 3\n",
    );
    assert_fails(
        &dir,
        &["render", malformed.to_str().unwrap(), "-o", out],
        &["malformed.toml:2:8:"],
    );
    let unknown = write(
        &inputs,
        "unknown.toml",
        valid.replace("max_steps = 32", "max_stpes = 32").as_bytes(),
    );
    assert_fails(
        &dir,
        &["render", unknown.to_str().unwrap(), "-o", out],
        &["unknown.toml:8:1:", "max_stpes", "expected one of"],
    );
    let negative = write(
        &inputs,
        "negative.toml",
        valid.replace("radius = 1.0", "radius = -1.0").as_bytes(),
    );
    assert_fails(
        &dir,
        &["render", negative.to_str().unwrap(), "-o", out],
        &["negative.toml:", "object.radius", "above 0"],
    );
    let binary = write(&inputs, "binary.toml", b"version = 1\n\xff\xfe\x00garbage");
    assert_fails(
        &dir,
        &["render", binary.to_str().unwrap(), "-o", out],
        &["binary.toml:2:1:", "UTF-8"],
    );
    let wrong_type = write(
        &inputs,
        "type.toml",
        valid.replace("width = 720", "width = \"wide\"").as_bytes(),
    );
    assert_fails(
        &dir,
        &["render", wrong_type.to_str().unwrap(), "-o", out],
        &["type.toml:6:"],
    );
}

#[test]
fn flag_errors() {
    let dir = common::scratch_dir("cli-flags");
    let out = dir.join("out.exr");
    let out = out.to_str().unwrap();
    let scene = "examples/seed/flat.toml";
    for (flag, value, expected) in [
        ("--width", "0", "--width: must be between 1 and 65536"),
        ("--width", "70000", "--width: must be between 1 and 65536"),
        ("--height", "0", "--height: must be between 1 and 65536"),
        ("--aov", "steps,bogus", "--aov: unknown AOV \"bogus\""),
        (
            "--aov",
            "beuaty",
            "(or default, all); did you mean `beauty`?",
        ),
        (
            "--png-aov",
            "nromal",
            "--png-aov: unknown view \"nromal\"; the views are: steps, depth, t, normal,",
        ),
        (
            "--png-aov",
            "nromal",
            "(the beauty is --png); did you mean `normal`?",
        ),
        (
            "--heatmap-range",
            "9..3",
            "--heatmap-range: \"9..3\" is not auto or A..B with numbers A < B",
        ),
        ("--tile", "0", "--tile: must be at least 1"),
        ("--tile", "64x0", "--tile: must be at least 1"),
        ("--tile", "wide", "--tile: expected WxH or N"),
        ("--timeout", "0", "--timeout: must be a positive number"),
        ("--spp", "0", "--spp: must be between 1 and 1024"),
        ("--spp", "5000", "--spp: must be between 1 and 1024"),
        ("--exposure", "nan", "--exposure: must be a number of stops"),
        (
            "--tone-map",
            "filmic",
            "--tone-map: unknown value \"filmic\"; expected one of none, reinhard, aces",
        ),
        (
            "--filter",
            "sinc",
            "--filter: unknown value \"sinc\"; expected one of box, gaussian",
        ),
        (
            "--tracer",
            "fast",
            "--tracer: unknown value \"fast\"; expected one of exact, enhanced",
        ),
        (
            "--over-relaxation",
            "2",
            "--over-relaxation: must be in [1, 2), got 2",
        ),
        (
            "--over-relaxation",
            "0.9",
            "--over-relaxation: must be in [1, 2)",
        ),
        (
            "--over-relaxation",
            "nan",
            "--over-relaxation: must be in [1, 2)",
        ),
        (
            "--pixel-cone",
            "-1",
            "--pixel-cone: must be a finite number of at least 0, got -1",
        ),
        (
            "--pixel-cone",
            "inf",
            "--pixel-cone: must be a finite number of at least 0",
        ),
    ] {
        assert_fails(
            &dir,
            &["render", scene, "-o", out, flag, value],
            &[expected],
        );
    }
    assert_fails(
        &dir,
        &[
            "render", scene, "-o", out, "--width", "65536", "--height", "65536",
        ],
        &["--width", "at most"],
    );
}

#[test]
fn output_path_errors() {
    let dir = common::scratch_dir("cli-outputs");
    let scene = "examples/seed/flat.toml";
    // Missing folders are made, but not through a file.
    let blocked = common::scratch_dir("cli-outputs-blocked");
    std::fs::write(blocked.join("file"), b"x").unwrap();
    let nested = blocked.join("file/such/folder/out.exr");
    assert_fails(
        &dir,
        &["render", scene, "-o", nested.to_str().unwrap()],
        &[&format!(
            "-o/--output: {}: cannot create this folder: {} is a file, not a folder",
            blocked.join("file/such/folder").display(),
            blocked.join("file").display()
        )],
    );
    assert_fails(
        &dir,
        &["render", scene, "-o", dir.to_str().unwrap()],
        &["is a folder"],
    );
    let out = dir.join("out.exr");
    let png_blocked = blocked.join("file/out.png");
    assert_fails(
        &dir,
        &[
            "render",
            scene,
            "-o",
            out.to_str().unwrap(),
            "--png",
            png_blocked.to_str().unwrap(),
        ],
        &["--png: ", "is a file, not a folder"],
    );
    assert_eq!(common::files_in(&blocked), ["file"]);
    // A folder that refuses new files even to root (sysfs), where there is one.
    let locked = Path::new("/sys/vkmarch-probe");
    if std::fs::File::create(locked).is_err() {
        assert_fails(
            &dir,
            &["render", scene, "-o", "/sys/out.exr"],
            &["/sys", "not writable"],
        );
    }
}

/// Every file under `dir`, relative to it, folders left out.
fn files_under(dir: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let mut pending = vec![dir.to_owned()];
    while let Some(folder) = pending.pop() {
        for entry in std::fs::read_dir(&folder).unwrap().flatten() {
            if entry.file_type().unwrap().is_dir() {
                pending.push(entry.path());
            } else {
                let path = entry.path();
                found.push(path.strip_prefix(dir).unwrap().display().to_string());
            }
        }
    }
    found.sort();
    found
}

#[test]
fn missing_output_folders_are_made_for_every_output() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-folders");
    let at = |p: &str| dir.join(p).display().to_string();
    let (exr, png, sheet, stats) = (
        at("renders/exr/x.exr"),
        at("renders/png/x.png"),
        at("sheets/deep/er/sheet.png"),
        at("stats/x.json"),
    );
    let output = vkmarch(&[
        "render",
        "examples/seed/flat.toml",
        "--width",
        "16",
        "--height",
        "16",
        "-o",
        &exr,
        "--png",
        &png,
        "--png-aov",
        "steps",
        "--contact-sheet",
        &sheet,
        "--stats",
        &stats,
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        files_under(&dir),
        [
            "renders/exr/x.exr",
            "renders/png/x.png",
            "renders/png/x.steps.png",
            "sheets/deep/er/sheet.png",
            "stats/x.json",
        ]
    );
    // A sequence with --split-aovs.
    let frames = at("seq/deep/f_#.exr");
    let output = vkmarch(&[
        "render",
        "examples/orbit.toml",
        "--width",
        "8",
        "--height",
        "8",
        "--frames",
        "0..2",
        "--aov",
        "beauty,steps",
        "--split-aovs",
        "-o",
        &frames,
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let seq: Vec<String> = files_under(&dir)
        .into_iter()
        .filter(|f| f.starts_with("seq/"))
        .collect();
    assert_eq!(
        seq,
        [
            "seq/deep/f_0.beauty.exr",
            "seq/deep/f_0.steps.exr",
            "seq/deep/f_1.beauty.exr",
            "seq/deep/f_1.steps.exr"
        ]
    );
    // A render that fails on the device leaves no folder it made behind.
    let failed = common::scratch_dir("cli-folders-failed");
    let output = vkmarch(&[
        "render",
        "examples/seed/flat.toml",
        "--width",
        "16",
        "--height",
        "16",
        "--max-device-memory",
        "0.001",
        "-o",
        &failed.join("new/folder/x.exr").display().to_string(),
    ]);
    assert!(!output.status.success());
    // The library's message names no flag; the binary adds those that help.
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("out of device memory")
            && stderr.contains(
                "(smaller tiles: --tile; fewer AOVs: --aov; the limit: --max-device-memory)"
            ),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read_dir(&failed).unwrap().count(),
        0,
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    // Batch outputs and the batch's report.
    let manifest = write(
        &failed,
        "jobs.toml",
        format!(
            "[[job]]\nscene = \"examples/seed/flat.toml\"\nwidth = 8\nheight = 8\noutput = \"{}\"\n",
            at("batch/a/x.exr")
        )
        .as_bytes(),
    );
    let report = at("batch/report/r.json");
    let output = vkmarch(&["batch", manifest.to_str().unwrap(), "--report", &report]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(dir.join("batch/a/x.exr").is_file() && dir.join("batch/report/r.json").is_file());
}

#[test]
fn unknown_device_is_named() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-device");
    let out = dir.join("out.exr");
    assert_fails(
        &dir,
        &[
            "--device",
            "no-such-gpu",
            "render",
            "examples/seed/flat.toml",
            "-o",
            out.to_str().unwrap(),
        ],
        &[
            "no Vulkan device matches \"no-such-gpu\"",
            "vkmarch devices",
        ],
    );
    assert_fails(
        &dir,
        &[
            "--device",
            "99",
            "render",
            "examples/seed/flat.toml",
            "-o",
            out.to_str().unwrap(),
        ],
        &["no Vulkan device matches \"99\""],
    );
}

#[test]
fn missing_driver_says_what_to_install() {
    let dir = common::scratch_dir("cli-driver");
    let out = dir.join("out.exr");
    let output = Command::new(env!("CARGO_BIN_EXE_vkmarch"))
        .args([
            "render",
            "examples/seed/flat.toml",
            "-o",
            out.to_str().unwrap(),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("apt-get install mesa-vulkan-drivers"),
        "{stderr}"
    );
    assert_eq!(common::files_in(&dir), Vec::<String>::new());
}

#[test]
fn a_tile_past_its_timeout_fails_clearly() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-timeout");
    let out = dir.join("out.exr");
    assert_fails(
        &dir,
        &[
            "render",
            "examples/seed/displaced.toml",
            "-o",
            out.to_str().unwrap(),
            "--timeout",
            "0.000001",
            "--tile",
            "512",
        ],
        &[
            "did not finish tile 512x512+0+0 of 720x720 within 1µs",
            "--tile",
        ],
    );
}

/// `--frames A..=B:S` renders every S-th frame from A, B included, each
/// at its own time.
#[test]
fn a_frame_step_renders_every_nth_frame() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-frame-step");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let output = vkmarch(&[
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..=8:4",
        "--width",
        "16",
        "--height",
        "12",
        "-o",
        &path("f_#.exr"),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert_eq!(common::files_in(&dir), ["f_0.exr", "f_4.exr", "f_8.exr"]);
    assert!(
        stderr.contains("frames 0..=8:4 at 24 fps: 3 frames, the last (8) at t = 0.333 s"),
        "{stderr}"
    );
    let image = common::read_exr(&dir.join("f_4.exr"));
    let time = image.layer_data[0]
        .attributes
        .other
        .get(&exr::prelude::Text::from("vkmarch/time"));
    assert!(
        matches!(time, Some(exr::prelude::AttributeValue::F32(t)) if *t == 4.0 / 24.0),
        "{time:?}"
    );
}

#[test]
fn renders_a_sequence_with_padded_names() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-sequence");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let output = vkmarch(&[
        "--validate",
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..3",
        "--fps",
        "30",
        "--width",
        "32",
        "--height",
        "24",
        "-o",
        &path("orbit_####.exr"),
        "--png",
        &path("orbit_####.png"),
        "--stats",
        &path("s_##.json"),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert_eq!(
        common::files_in(&dir),
        [
            "orbit_0000.exr",
            "orbit_0000.png",
            "orbit_0001.exr",
            "orbit_0001.png",
            "orbit_0002.exr",
            "orbit_0002.png",
            "s_00.json",
            "s_01.json",
            "s_02.json",
        ]
    );
    assert_eq!(
        image::open(dir.join("orbit_0002.png"))
            .unwrap()
            .to_rgb8()
            .dimensions(),
        (32, 24)
    );
    // The kernel is compiled for frame 0 and its deferred compile timed
    // there, apart from the GPU time; later frames reuse it.
    let jit: Vec<Option<f64>> = ["s_00.json", "s_01.json", "s_02.json"]
        .iter()
        .map(|name| {
            let json: serde_json::Value =
                serde_json::from_slice(&std::fs::read(dir.join(name)).unwrap()).unwrap();
            assert!(json["gpu_ms"].as_f64().is_some(), "{json}");
            json["jit_ms"].as_f64()
        })
        .collect();
    assert!(jit[0].is_some_and(|ms| ms > 0.0), "{jit:?}");
    assert_eq!(jit[1..], [None, None]);
    // Before rendering, what the range spans: its end is excluded.
    assert!(
        stderr.contains("vkmarch: frames 0..3 at 30 fps: 3 frames, the last (2) at t = 0.0667 s; the range excludes its end: 0..=3 would end at t = 0.1 s"),
        "{stderr}"
    );
    // Not a terminal: a plain line for the last frame, the totals, then the
    // diagnostics of the frame that needs the most changes.
    assert!(stderr.contains("vkmarch: frame 3/3 (100%)"), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    let totals = lines
        .iter()
        .position(|l| l.starts_with("vkmarch: rendered 3 frames (0..=2 at 30 fps) of 32x24"))
        .unwrap_or_else(|| panic!("{stderr}"));
    // "... in 113 ms (26.5 frames/s, GPU 11.4 ms in all): ..."
    let (_, timing) = lines[totals].split_once(" in ").unwrap();
    let (wall, timing) = timing.split_once(" (").unwrap();
    let (rate, timing) = timing.split_once(", GPU ").unwrap();
    let (gpu, _) = timing.split_once(" in all): ").unwrap();
    assert!(common::readable_time(wall), "{stderr}");
    let readable_rate = match rate.strip_suffix(" frames/s") {
        Some(number) => common::readable_number(number),
        None => rate
            .strip_suffix("/frame")
            .is_some_and(common::readable_time),
    };
    assert!(readable_rate, "{stderr}");
    assert!(common::readable_time(gpu), "{stderr}");
    assert!(
        lines[totals + 1].starts_with("vkmarch: frame 0 ("),
        "{stderr}"
    );
    assert!(
        lines[totals + 2].starts_with("vkmarch: diagnostics: "),
        "{stderr}"
    );
    // Progress lines come at most once a second, so how many there are
    // before the last depends on the machine's load; the rest is exact.
    let progress = |l: &str| l.starts_with("vkmarch: frame ") && l.contains("/3 (");
    assert!(
        lines.iter().filter(|l| progress(l)).count() <= 3,
        "{stderr}"
    );
    // The range's note, the totals, the frame and its diagnostics.
    assert_eq!(lines.iter().filter(|l| !progress(l)).count(), 4, "{stderr}");

    // A single frame needs no # and writes exactly that name.
    let single = common::scratch_dir("cli-sequence-single");
    let out = single.join("seven.exr");
    let output = vkmarch(&[
        "render",
        "examples/orbit.toml",
        "--frames",
        "7",
        "--width",
        "16",
        "--height",
        "12",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{output:?}");
    assert_eq!(common::files_in(&single), ["seven.exr"]);
}

#[test]
fn sequence_flag_errors() {
    let dir = common::scratch_dir("cli-sequence-flags");
    let inputs = common::scratch_dir("cli-sequence-inputs");
    let out = dir.join("out_####.exr");
    let out = out.to_str().unwrap();
    let plain = dir.join("out.exr");
    let plain = plain.to_str().unwrap();
    let scene = "examples/orbit.toml";
    let cases: [(&[&str], &str); 10] = [
        (
            &["--frames", "5..2", "-o", out],
            "--frames: 5..2 has no frames",
        ),
        (
            &["--frames", "x", "-o", out],
            "--frames: expected A..B, A..=B or N",
        ),
        (
            &["--frames", "0..3", "-o", plain],
            "-o/--output: 3 frames would all write",
        ),
        (
            &["--frames", "0..3", "-o", out, "--png", plain],
            "--png: 3 frames would all write",
        ),
        (
            &[
                "--frames",
                "0..3",
                "-o",
                out,
                "--png",
                &plain.replace(".exr", ".png"),
            ],
            "put a run of # in the file name for the frame number, e.g. out_####.png",
        ),
        (
            &["--frames", "0..3", "--fps", "0", "-o", out],
            "--fps: must be a positive number",
        ),
        (
            &["--frames", "0..3", "--fps", "-24", "-o", out],
            "--fps: must be a positive number",
        ),
        (
            &["--frames", "0..3", "--time", "1", "-o", out],
            "--time: cannot be used with --frames",
        ),
        (
            &["--fps", "30", "-o", plain],
            "--fps: only applies to a sequence",
        ),
        (
            &["--time", "nan", "-o", plain],
            "--time: must be a finite number",
        ),
    ];
    for (flags, expected) in cases {
        let mut args = vec!["render", scene];
        args.extend_from_slice(flags);
        assert_fails(&dir, &args, &[expected]);
    }
    // A frame whose output folder cannot be made fails before the first frame.
    let blocked = common::scratch_dir("cli-sequence-blocked");
    std::fs::write(blocked.join("file"), b"x").unwrap();
    let missing = blocked.join("file/such/f_#.exr");
    assert_fails(
        &dir,
        &[
            "render",
            scene,
            "--frames",
            "0..2",
            "-o",
            missing.to_str().unwrap(),
        ],
        &["cannot create this folder", "is a file, not a folder"],
    );
    assert_eq!(common::files_in(&blocked), ["file"]);
    // A value that goes bad late in the sequence fails before any frame.
    let valid = std::fs::read_to_string(common::repo_path("examples/orbit.toml")).unwrap();
    let shrinking = write(
        &inputs,
        "shrinking.toml",
        valid
            .replace("[4.0, 0.45]]", "[4.0, -0.45]]")
            .replace("[2.0, 0.8], ", "")
            .as_bytes(),
    );
    assert_fails(
        &dir,
        &[
            "render",
            shrinking.to_str().unwrap(),
            "--frames",
            "0..96",
            "--width",
            "8",
            "--height",
            "8",
            "-o",
            out,
        ],
        &[
            "shrinking.toml:",
            "animate.0.keys",
            "object.children.0.children.1.radius",
            "above 0",
            "at t = ",
        ],
    );
}

#[test]
fn inspect_describes_a_render_and_refuses_other_files() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-inspect");
    let exr = dir.join("d.exr");
    let exr = exr.to_str().unwrap();
    let sheet = dir.join("sheet.png");
    let render = vkmarch(&[
        "render",
        "examples/seed/displaced.toml",
        "-o",
        exr,
        "--width",
        "96",
        "--height",
        "96",
        "--contact-sheet",
        sheet.to_str().unwrap(),
    ]);
    assert!(render.status.success(), "{render:?}");
    // 7 default AOVs: 4 columns of 160-pixel cells (the label width), 2
    // rows, each legend a line taller for the steps' out-of-steps key.
    let sheet = image::open(&sheet).unwrap();
    assert_eq!(
        (sheet.width(), sheet.height()),
        (4 * 166 + 6, 2 * (12 + 96 + 18 + 12 + 6) + 6)
    );
    let stderr = String::from_utf8_lossy(&render.stderr);
    assert!(stderr.contains("vkmarch: advice: "), "{stderr}");
    let output = vkmarch(&["inspect", exr]);
    assert!(output.status.success(), "{output:?}");
    let report = String::from_utf8_lossy(&output.stdout);
    for expected in [
        "1 part(s), display window 96x96",
        "steps.Y",
        "termination.Y      float 0 .. 2",
        "maxSteps = 32",
        "sceneHash = murmur3:",
        "diagnostics: ",
    ] {
        assert!(report.contains(expected), "{report}\nlacks {expected:?}");
    }
    // The Lipschitz advice reads grad and overshoot, which the default set
    // leaves out: a file that holds them gets it.
    let full = dir.join("full.exr");
    let full = full.to_str().unwrap();
    let render = vkmarch(&[
        "render",
        "examples/seed/displaced.toml",
        "-o",
        full,
        "--width",
        "96",
        "--height",
        "96",
        "--aov",
        "default,grad,overshoot",
    ]);
    assert!(render.status.success(), "{render:?}");
    let output = vkmarch(&["inspect", full]);
    let report = String::from_utf8_lossy(&output.stdout);
    assert!(report.contains("set render.lipschitz = "), "{report}");
    let report = String::from_utf8_lossy(&vkmarch(&["inspect", exr]).stdout).into_owned();
    assert!(!report.contains("set render.lipschitz"), "{report}");
    let not_exr = write(&dir, "notes.exr", b"not an EXR");
    let output = vkmarch(&["inspect", not_exr.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("notes.exr: not a readable EXR file: invalid: file identifier missing"),
        "{stderr}"
    );
    let empty = common::scratch_dir("cli-inspect-errors");
    assert_fails(
        &empty,
        &["inspect", empty.join("missing.exr").to_str().unwrap()],
        &["missing.exr: not a readable EXR file"],
    );
}

#[test]
fn compare_accepts_equal_renders_and_refuses_different_ones() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-compare");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();
    let render = |name: &str, extra: &[&str]| {
        let mut args = vec!["--validate", "render", "--width", "64", "--height", "48"];
        args.extend_from_slice(extra);
        let out = path(name);
        args.extend_from_slice(&["-o", &out]);
        let output = vkmarch(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    };
    let lit = "examples/lit.toml";
    render("a.exr", &[lit, "--tile", "16"]);
    render("b.exr", &[lit, "--tile", "40x24"]);
    render("steps.exr", &[lit, "--tracer", "exact"]);
    let flat = std::fs::read_to_string("examples/seed/flat.toml").unwrap();
    let green = write(
        &dir,
        "green.toml",
        flat.replace("color = [1.0, 0.0, 0.0]", "color = [0.0, 1.0, 0.0]")
            .as_bytes(),
    );
    render("red.exr", &["examples/seed/flat.toml"]);
    render("green.exr", &[green.to_str().unwrap()]);
    let output = vkmarch(&["compare", &path("a.exr"), &path("b.exr")]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    assert!(
        stdout.contains("3072 pixels: step counts differ on 0 (0.000%"),
        "{stdout}"
    );
    assert!(
        !stdout.contains("e0"),
        "numbers as people read them: {stdout}"
    );
    assert!(stdout.contains("header attributes: the same"), "{stdout}");
    // The exact loop takes other step counts than the enhanced one.
    assert_fails_with(
        &path("a.exr"),
        &path("steps.exr"),
        "differ by more than the tolerance",
    );
    // compare explains: each AOV's differences, the beauty's PSNR, the
    // header attributes that differ, and a map of where.
    let diff = path("diff.png");
    let output = vkmarch(&[
        "compare",
        &path("a.exr"),
        &path("steps.exr"),
        "--diff",
        &diff,
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = |name: &str| {
        stdout
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no {name} line in {stdout}"))
            .to_owned()
    };
    assert!(line("beauty").contains(" dB"), "{stdout}");
    assert!(line("steps").contains("pixel(s) differ"), "{stdout}");
    assert!(
        line("termination").contains("max 0          mean 0          0 pixel(s) differ"),
        "{stdout}"
    );
    assert!(
        stdout.contains("  vkmarch/tracer: enhanced | exact"),
        "{stdout}"
    );
    let map = image::open(&diff).unwrap();
    // The map at the renders' size, its legend under it (as wide as a legend).
    assert_eq!(map.width(), vkmarch::output::MIN_LEGEND_WIDTH);
    assert!(map.height() > 48, "{}", map.height());
    assert_eq!(map.to_rgb8().get_pixel(0, 0).0, [0, 0, 0], "the sky agrees");
    // Every ray agrees, but the colour does not.
    let output = vkmarch(&["compare", &path("red.exr"), &path("green.exr")]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("step counts differ on 0 (0.000%"),
        "{stdout}"
    );
    assert_fails_with(
        &path("red.exr"),
        &path("green.exr"),
        "differ by more than the tolerance",
    );
}

fn assert_fails_with(first: &str, second: &str, expected: &str) {
    let output = vkmarch(&["compare", first, second]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(expected), "{stderr}");
}

/// `--stats` counts the invocations (each tile's pixels rounded up to whole
/// workgroups) and spreads the tiles' own GPU times.
#[test]
fn stats_count_invocations_and_spread_tile_times() {
    let dir = common::scratch_dir("cli-invocations");
    let stats = dir.join("s.json");
    let output = vkmarch(&[
        "--validate",
        "render",
        "examples/seed/flat.toml",
        "--width",
        "20",
        "--height",
        "12",
        "--tile",
        "16x16",
        "-o",
        dir.join("flat.exr").to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{output:?}");
    let stats: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(stats["tiles"], 2);
    let [wx, wy] = [8u64, 8];
    let padded = |w: u64, h: u64| w.div_ceil(wx) * wx * h.div_ceil(wy) * wy;
    assert_eq!(
        stats["compute_invocations"].as_u64(),
        Some(padded(16, 12) + padded(4, 12)),
        "{stats}"
    );
    let spread = &stats["tile_gpu_ms"];
    let [min, median, mean, max] =
        ["min", "median", "mean", "max"].map(|k| spread[k].as_f64().unwrap());
    assert!(0.0 < min && min <= median && median <= max && min <= mean && mean <= max);
    // Two tiles: the median is their mean, and the total is their sum.
    assert!((median - mean).abs() < 1e-9);
    let gpu = stats["gpu_ms"].as_f64().unwrap();
    assert!((gpu - 2.0 * mean).abs() < 1e-3 * gpu.max(1.0), "{stats}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `check --executables` prints the driver's view of the kernel where the
/// device has VK_KHR_pipeline_executable_properties, and otherwise says
/// which extension the device lacks. Neither Mesa 22.3's lavapipe nor
/// 25.0's exposes it, so on lavapipe this checks the refusal.
#[test]
fn check_executables_prints_the_drivers_view_or_names_the_missing_extension() {
    let args = [
        "--validate",
        "check",
        "examples/seed/flat.toml",
        "--executables",
    ];
    let output = vkmarch(&args);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if output.status.success() {
        assert!(stdout.contains("executable 0: "), "{stdout}");
        assert!(stdout.contains("  statistic "), "{stdout}");
        assert!(stdout.contains("  representation "), "{stdout}");
    } else {
        assert_eq!(output.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.starts_with("vkmarch: error: building the kernel for examples/seed/flat.toml: ")
                && stderr.contains("lacks VK_KHR_pipeline_executable_properties"),
            "{stderr}"
        );
        assert!(stdout.is_empty(), "{stdout}");
    }
}

/// `--debug-info` gives the driver SPIR-V with names and lines and changes
/// nothing else: the files are the same bytes, and validation stays quiet.
#[test]
fn debug_info_changes_no_output() {
    let dir = common::scratch_dir("cli-debug-info");
    let render = |name: &str, extra: &[&str]| {
        let exr = dir.join(name);
        let mut args = vec![
            "--validate",
            "render",
            "examples/lit.toml",
            "--width",
            "24",
            "--height",
            "16",
            "-o",
            exr.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let output = vkmarch(&args);
        assert!(output.status.success(), "{output:?}");
        std::fs::read(&exr).unwrap()
    };
    assert_eq!(
        render("plain.exr", &[]),
        render("debug.exr", &["--debug-info"])
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `check` lists the objects by id, as object.Y holds them and the object
/// view's key names them.
#[test]
fn check_lists_the_objects_with_their_ids() {
    let output = vkmarch(&["check", "examples/csg-classic.toml"]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{output:?}");
    let scene = common::load_scene("examples/csg-classic.toml");
    let listed: Vec<String> = scene
        .compiled()
        .objects
        .iter()
        .enumerate()
        .map(|(id, name)| format!("{id} {name}"))
        .collect();
    assert!(
        stdout.contains(&format!("  objects by id: {}\n", listed.join(", "))),
        "{stdout}"
    );
    assert!(stdout.contains("0 block, 1 ball"), "{stdout}");
}

/// The bench times a one-shot still as a user gets it, a `vkmarch render`
/// process of its own, apart from the warm frame of its session, and sets
/// each alternated floor beside the same floor measured alone.
#[test]
fn bench_reports_one_shot_stills_and_floor_agreement() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("cli-bench");
    let json = dir.join("bench.json");
    let output = vkmarch(&[
        "--validate",
        "bench",
        "--quick",
        "--case",
        "null",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    common::assert_no_validation_messages(&["bench"], &output);
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let case = &report["cases"][0];
    assert_eq!(case["case"], "null");
    let one_shot = case["one_shot_ms"].as_f64().unwrap();
    let one_shot_gpu = case["one_shot_gpu_ms"].as_f64().unwrap();
    assert!(one_shot_gpu > 0.0 && one_shot > one_shot_gpu, "{case}");
    assert!(
        (case["one_shot_over_gpu"].as_f64().unwrap() - one_shot / one_shot_gpu).abs() < 1e-9,
        "{case}"
    );
    let floor = &case["floor"];
    let (alternated, alone) = (
        floor["floor_ms"].as_f64().unwrap(),
        floor["standalone_floor_ms"].as_f64().unwrap(),
    );
    assert!(alternated > 0.0 && alone > 0.0, "{floor}");
    assert!(
        (floor["floor_agreement"].as_f64().unwrap() - alternated / alone).abs() < 1e-9,
        "{floor}"
    );
}
