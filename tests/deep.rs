//! `render --deep`: the deep march file as real readers see it. OpenImageIO
//! (`oiiotool --info`, `--flatten`) and OpenEXR's Python bindings (3.3 and
//! later read deep parts; `.ci/run` installs them from PyPI) read what
//! vkmarch writes, and the test compares counts, depths and the flattened
//! beauty with the flat file, with no reader of the project's own: each
//! pixel's A = 0 samples number its steps, Z never falls, the hit's sample
//! lies at its t.Y, and flattening gives the beauty within float rounding,
//! with one sample per pixel and with more, for both tracers. Then the
//! view (`inspect --pixel`, `--row`), the memory bound, sequences and bad
//! input.

mod common;

use std::path::Path;
use std::process::Command;

/// Whether Python's OpenEXR bindings are installed; under `CI=true` they
/// must be, elsewhere the test is skipped loudly.
fn python_openexr() -> bool {
    let found = Command::new("python3")
        .args(["-c", "import OpenEXR, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            !common::in_ci(),
            "CI=true but Python's OpenEXR bindings are not installed (pip install OpenEXR)"
        );
        eprintln!("SKIPPED: Python's OpenEXR bindings are not installed");
    }
    found
}

fn render(args: &[&str]) -> std::process::Output {
    let output = common::vkmarch(args);
    assert!(
        output.status.success(),
        "{args:?}:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// The flat file's R, G, B and A, as the exr crate reads them.
fn beauty(path: &Path) -> Vec<Vec<f32>> {
    let image = common::read_exr(path);
    ["R", "G", "B", "A"]
        .iter()
        .map(|name| {
            let channel = image.layer_data[0]
                .channel_data
                .list
                .iter()
                .find(|c| c.name.to_string() == *name)
                .unwrap_or_else(|| panic!("{}: no {name}", path.display()));
            channel.sample_data.values_as_f32().collect()
        })
        .collect()
}

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text.lines().last().unwrap_or_default())
        .unwrap_or_else(|err| panic!("{err}: {text}"))
}

/// Renders `scene` with `extra` flags and the deep file beside it, and
/// checks the deep file against the flat one with OpenImageIO and Python.
fn check_deep_file(name: &str, scene: &str, spp: u32, extra: &[&str]) -> serde_json::Value {
    let dir = common::scratch_dir(&format!("deep-{name}"));
    let (flat, deep) = (dir.join("flat.exr"), dir.join("march.deep.exr"));
    let stats = dir.join("stats.json");
    let spp_text = spp.to_string();
    let mut args = vec![
        "render",
        scene,
        "-o",
        flat.to_str().unwrap(),
        "--deep",
        deep.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
        "--spp",
        &spp_text,
        "--aov",
        "default,t,overshoot,steps_mean",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    render(&args);

    let info = common::run_tool(Command::new("oiiotool").args(["--info", "-v"]).arg(&deep));
    assert!(info.contains("deep"), "{info}");
    for channel in [
        "Z (float)",
        "ZBack (float)",
        "id (uint)",
        "field.Y",
        "step.Y",
        "ray.Y",
    ] {
        assert!(info.contains(channel), "{channel}:\n{info}");
    }
    let header = common::run_tool(Command::new("exrheader").arg(&deep));
    assert!(
        header.contains("deepImageState (type deepImageState)"),
        "{header}"
    );
    assert!(
        header.contains("type (type string): \"deepscanline\""),
        "{header}"
    );

    let flattened = dir.join("flattened.exr");
    common::run_tool(
        Command::new("oiiotool")
            .arg(&deep)
            .args(["--flatten", "--ch", "R,G,B,A", "-o"])
            .arg(&flattened),
    );
    let (want, got) = (beauty(&flat), beauty(&flattened));
    let mut worst = 0.0f32;
    for (w, g) in want.iter().zip(&got) {
        assert_eq!(w.len(), g.len());
        for (a, b) in w.iter().zip(g) {
            worst = worst.max((a - b).abs());
        }
    }
    assert!(worst <= 2e-6, "{name}: flattened beauty off by {worst}");

    let copy = dir.join("python-copy.exr");
    let report = json(&common::run_tool(
        Command::new("python3")
            .arg(common::repo_path("tests/deep/check_deep.py"))
            .arg(&deep)
            .arg(&flat)
            .arg(&spp_text)
            .arg(&copy),
    ));
    for zero in ["count_mismatch", "z_falls", "zback_differs", "hit_not_at_t"] {
        assert_eq!(report[zero], 0, "{name}: {zero}: {report}");
    }
    assert_eq!(report["state"], 1, "deepImageState sorted: {report}");
    assert_eq!(report["type"], "Storage.deepscanline", "{report}");
    assert_eq!(report["id_dtype"], "uint32", "{report}");
    assert_eq!(report["max_samples"], report["most_samples"], "{report}");

    let stats: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    assert_eq!(stats["deep"]["samples"], report["samples"], "{stats}");
    assert_eq!(
        stats["deep"]["bytes"],
        std::fs::metadata(&deep).unwrap().len(),
        "{stats}"
    );
    report
}

#[test]
fn one_sample_a_pixel_counts_every_step_and_flattens_to_the_beauty() {
    if !(common::tool_installed("oiiotool")
        && common::tool_installed("exrheader")
        && python_openexr())
    {
        return;
    }
    if !common::vulkan_available() {
        return;
    }
    // The tutorial's displaced stage: exact tracer, overshoots, grazing rays.
    let report = check_deep_file(
        "displaced",
        "examples/seed/displaced.toml",
        1,
        &["--width", "72", "--height", "54"],
    );
    assert!(report["hits"].as_u64().unwrap() > 50, "{report}");
    let sphere = vkmarch::cryptomatte::name_hash("sphere0");
    assert_eq!(report["ids"], serde_json::json!([sphere]), "{report}");
    // Enhanced tracing over fifty objects: bound misses (no steps),
    // fallbacks, every object's id.
    let report = check_deep_file(
        "fifty",
        "examples/fifty-blend.toml",
        1,
        &[
            "--width",
            "64",
            "--height",
            "40",
            "--exr-compression",
            "rle",
        ],
    );
    assert!(report["ids"].as_array().unwrap().len() > 1, "{report}");
}

#[test]
fn several_samples_a_pixel_flatten_to_the_filtered_beauty() {
    if !(common::tool_installed("oiiotool")
        && common::tool_installed("exrheader")
        && python_openexr())
    {
        return;
    }
    if !common::vulkan_available() {
        return;
    }
    // A drawn sky, fog, a Gaussian filter and a region of the image.
    let report = check_deep_file(
        "lit",
        "examples/lit.toml",
        4,
        &[
            "--width",
            "64",
            "--height",
            "40",
            "--filter",
            "gaussian",
            "--region",
            "8,4,56,36",
            "--exr-compression",
            "none",
        ],
    );
    assert!(
        report["samples"].as_u64().unwrap() > 48 * 32 * 4,
        "{report}"
    );
    check_deep_file(
        "displaced-spp3",
        "examples/seed/displaced.toml",
        3,
        &["--width", "48", "--height", "36"],
    );
}

/// Renders the displaced stage with its deep file into `dir`; returns both.
fn displaced(dir: &Path, extra: &[&str]) -> (std::path::PathBuf, std::path::PathBuf) {
    let (flat, deep) = (dir.join("flat.exr"), dir.join("march.deep.exr"));
    let mut args = vec![
        "render",
        "examples/seed/displaced.toml",
        "--width",
        "64",
        "--height",
        "48",
        "-o",
        flat.to_str().unwrap(),
        "--deep",
        deep.to_str().unwrap(),
        // The march's own AOVs beside the default set, to check the log by.
        "--aov",
        "default,t,overshoot",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    render(&args);
    (flat, deep)
}

fn channel(path: &Path, name: &str) -> Vec<f32> {
    let image = common::read_exr(path);
    let channel = image.layer_data[0]
        .channel_data
        .list
        .iter()
        .find(|c| c.name.to_string() == name)
        .unwrap_or_else(|| panic!("no {name}"));
    channel.sample_data.values_as_f32().collect()
}

#[test]
fn a_pixels_march_reads_as_the_kernel_counted_it() {
    if !common::vulkan_available() {
        return;
    }
    let enhanced = [
        "--tracer",
        "enhanced",
        "--over-relaxation",
        "1.6",
        "--set",
        "render.max_steps=48",
    ];
    for (name, flags) in [("exact", &enhanced[..0]), ("enhanced", &enhanced[..])] {
        let dir = common::scratch_dir(&format!("deep-table-{name}"));
        let (flat, deep) = displaced(&dir, flags);
        let steps = channel(&flat, "steps.Y");
        let overshoot = channel(&flat, "overshoot.Y");
        let t = channel(&flat, "t.Y");
        let (mut fallbacks, mut overshoots) = (0, 0);
        for y in 0..48 {
            for x in 0..64 {
                let at = (y * 64 + x) as usize;
                let march = vkmarch::output::pixel_march(&deep, x, y).unwrap();
                assert_eq!(march.rays.len(), 1);
                let ray = &march.rays[0];
                assert_eq!(ray.steps.len() as f32, steps[at], "{name} ({x}, {y})");
                let last = ray.steps.last();
                assert_eq!(
                    last.map_or(0, |s| s.overshoots) as f32,
                    overshoot[at],
                    "{name} ({x}, {y}): {}",
                    march.table("deep")
                );
                if let Some(last) = last {
                    assert_eq!(last.t, t[at], "{name} ({x}, {y})");
                }
                fallbacks += ray.steps.iter().filter(|s| s.fallback).count();
                overshoots += last.map_or(0, |s| s.overshoots);
            }
        }
        assert!(overshoots > 0, "{name}: the displaced stage overshoots");
        if name == "enhanced" {
            assert!(fallbacks > 0, "over-relaxed steps fall back");
        }
    }
}

#[test]
fn inspect_prints_the_table_and_draws_the_profiles() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("deep-inspect");
    let (flat, deep) = displaced(&dir, &[]);
    let steps = channel(&flat, "steps.Y");
    // The ray with the most steps among the hits: the sphere's rim.
    let termination = channel(&flat, "termination.Y");
    let at = (0..steps.len())
        .filter(|&i| termination[i] == 1.0)
        .max_by(|&a, &b| steps[a].total_cmp(&steps[b]))
        .unwrap();
    let (x, y) = (at % 64, at / 64);
    let pixel = format!("{x},{y}");
    let png = dir.join("pixel.png");
    let output = render(&[
        "inspect",
        deep.to_str().unwrap(),
        "--pixel",
        &pixel,
        "--png",
        png.to_str().unwrap(),
    ]);
    let table = String::from_utf8_lossy(&output.stdout);
    assert!(
        table.contains(&format!(
            "pixel ({x}, {y}): 1 beauty sample(s), exact tracer"
        )),
        "{table}"
    );
    assert!(
        table.contains(&format!("ray 0: {} step(s), hit sphere0", steps[at])),
        "{table}"
    );
    assert!(
        table.contains("  step              t          field  overshoot  note"),
        "{table}"
    );
    let rows = table
        .lines()
        .filter(|l| l.trim_start().starts_with(char::is_numeric))
        .count();
    assert_eq!(rows as f32, steps[at], "{table}");
    assert!(table.lines().last().unwrap().ends_with("hit"), "{table}");
    let profile = image::open(&png).unwrap().to_rgb8();
    assert_eq!(profile.dimensions(), (1072, 644));
    let row_png = dir.join("row.png");
    render(&[
        "inspect",
        deep.to_str().unwrap(),
        "--row",
        &y.to_string(),
        "--png",
        row_png.to_str().unwrap(),
    ]);
    let row = image::open(&row_png).unwrap().to_rgb8();
    // One column per pixel, zoomed by whole steps: 64 pixels, 15 each.
    assert_eq!(row.dimensions(), (64 * 15 + 112, 644));
    // Hits are white dots on the black plot.
    assert!(row.pixels().any(|p| p.0 == [255, 255, 255]));

    let summary =
        String::from_utf8_lossy(&render(&["inspect", deep.to_str().unwrap()]).stdout).into_owned();
    assert!(
        summary.contains("deep scanline, display window 64x48"),
        "{summary}"
    );
    assert!(summary.contains("  id                 uint "), "{summary}");
    assert!(summary.contains("  tracer = exact"), "{summary}");

    for (args, expected) in [
        (
            vec!["--pixel", "64,0"],
            "column 64 is outside its pixels (columns 0 to 63)",
        ),
        (
            vec!["--pixel", "3"],
            "--pixel: expected X,Y in whole pixels",
        ),
        (
            vec!["--png", "x.png"],
            "--png: draws the march profile of --pixel X,Y or --row Y",
        ),
        (vec!["--row", "2"], "--png"),
    ] {
        let mut full = vec!["inspect", deep.to_str().unwrap()];
        full.extend(args);
        let output = common::vkmarch(&full);
        assert!(!output.status.success(), "{full:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(expected), "{full:?}: {stderr}");
    }
    let output = common::vkmarch(&["inspect", flat.to_str().unwrap(), "--pixel", "1,1"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("not a deep OpenEXR file"), "{stderr}");
}

#[test]
fn the_march_log_streams_within_the_memory_budget() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("deep-memory");
    let stats = dir.join("stats.json");
    let (_, deep) = displaced(&dir, &["--stats", stats.to_str().unwrap()]);
    let whole: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    // 4 MiB is too little for the whole 64x48 log in one tile (lavapipe
    // reads the planes and the log in place, with no readback copy, so 8
    // MiB now holds it): more tiles, and the same file byte for byte.
    let small = dir.join("small");
    std::fs::create_dir_all(&small).unwrap();
    let stats_small = small.join("stats.json");
    let (_, deep_small) = displaced(
        &small,
        &[
            "--max-device-memory",
            "4",
            "--stats",
            stats_small.to_str().unwrap(),
        ],
    );
    let bounded: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&stats_small).unwrap()).unwrap();
    assert!(
        bounded["tiles"].as_u64() > whole["tiles"].as_u64(),
        "{bounded} against {whole}"
    );
    assert!(
        bounded["deep"]["tile_log_mb"].as_f64().unwrap() < 2.0,
        "{bounded}"
    );
    assert_eq!(
        std::fs::read(&deep).unwrap(),
        std::fs::read(&deep_small).unwrap()
    );

    // A budget that cannot hold the smallest tiles of lit's log (4 samples
    // of 256 steps) fails before any GPU work, naming the flag.
    let out = dir.join("lit.exr");
    let output = common::vkmarch(&[
        "render",
        "examples/lit.toml",
        "--spp",
        "4",
        "-o",
        out.to_str().unwrap(),
        "--deep",
        dir.join("lit.deep.exr").to_str().unwrap(),
        "--max-device-memory",
        "1",
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--max-device-memory: 1.0 MiB cannot hold a band of the deep output's march log: its smallest tiles (8x8 pixels, two in flight) need 2.1 MiB"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn sequences_number_their_deep_files_and_bad_input_is_named() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("deep-sequence");
    let (flat, deep) = (dir.join("f_#.exr"), dir.join("d_#.deep.exr"));
    render(&[
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..2",
        "--width",
        "24",
        "--height",
        "16",
        "-o",
        flat.to_str().unwrap(),
        "--deep",
        deep.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(
        common::files_in(&dir),
        ["d_0.deep.exr", "d_1.deep.exr", "f_0.exr", "f_1.exr"]
    );
    // --skip-existing reads the deep files' headers too.
    let again = render(&[
        "render",
        "examples/orbit.toml",
        "--frames",
        "0..2",
        "--width",
        "24",
        "--height",
        "16",
        "-o",
        flat.to_str().unwrap(),
        "--deep",
        deep.to_str().unwrap(),
        "--skip-existing",
    ]);
    assert!(String::from_utf8_lossy(&again.stderr).contains("skipped 2"));

    let scene_dir = common::scratch_dir("deep-bad");
    let bad_scene = scene_dir.join("bad.toml");
    std::fs::write(
        &bad_scene,
        "version = 1\n[output]\ndeep = \"march.png\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
    )
    .unwrap();
    let out = scene_dir.join("out.exr");
    let out = out.to_str().unwrap();
    let cases: [(Vec<&str>, String); 5] = [
        (
            vec![
                "render",
                "examples/orbit.toml",
                "--frames",
                "0..2",
                "-o",
                "f_#.exr",
                "--deep",
                "d.exr",
            ],
            "--deep/output.deep: 2 frames would all write d.exr".into(),
        ),
        (
            vec![
                "render",
                "examples/seed/flat.toml",
                "-o",
                out,
                "--deep",
                "d.png",
            ],
            "--deep/output.deep: d.png must end in .exr".into(),
        ),
        (
            vec![
                "render",
                "examples/seed/flat.toml",
                "-o",
                out,
                "--deep",
                "d.exr",
                "--exr-compression",
                "zip",
            ],
            "--exr-compression: the deep file shares the flat one's codec".into(),
        ),
        (
            vec![
                "render",
                "examples/seed/flat.toml",
                "-o",
                out,
                "--deep",
                "d.exr",
                "--kernel",
                "shaders/trace.wgsl",
            ],
            "--deep: a --kernel or --spirv kernel writes no march log".into(),
        ),
        (
            vec!["render", bad_scene.to_str().unwrap(), "-o", out],
            format!(
                "{}:3:8: output.deep: march.png must end in .exr",
                bad_scene.display()
            ),
        ),
    ];
    for (args, expected) in cases {
        let output = common::vkmarch(&args);
        assert!(!output.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(&expected), "{args:?}: {stderr}");
    }
    assert!(common::files_in(&scene_dir) == ["bad.toml"]);
}
