//! The heightfield primitive against numbers: hits seen from above lie at
//! the bilinear height of the image's texel centres, the GPU agrees with
//! the CPU reference through CSG, domain operations and materials, and bad
//! images are clear errors that leave no output.

mod common;

use std::path::{Path, PathBuf};

use vkmarch::film::AovSet;
use vkmarch::scene::Scene;

/// A 16-bit grey image, `width` to a row, smooth with one sharp step.
fn heights(width: u32, height: u32) -> Vec<u16> {
    (0..height)
        .flat_map(|r| {
            (0..width).map(move |c| {
                let (x, z) = (c as f32 / width as f32, r as f32 / height as f32);
                let v =
                    0.5 + 0.3 * (5.0 * x).sin() * (3.0 * z).cos() + if c == 3 { 0.15 } else { 0.0 };
                (v.clamp(0.0, 1.0) * 65535.0).round() as u16
            })
        })
        .collect()
}

fn write_png(path: &Path, width: u32, height: u32, values: &[u16]) {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width, height, values.to_vec())
        .unwrap()
        .save(path)
        .unwrap();
}

/// The height the issue specifies at (x, z): bilinear between texel
/// centres, clamped at the edges, in f64.
fn bilinear(values: &[u16], width: u32, height: u32, size: [f64; 3], x: f64, z: f64) -> f64 {
    let v = |c: i64, r: i64| {
        let c = c.clamp(0, i64::from(width) - 1) as u32;
        let r = r.clamp(0, i64::from(height) - 1) as u32;
        f64::from(values[(r * width + c) as usize]) / 65535.0
    };
    let s = ((x / size[0] + 0.5) * f64::from(width) - 0.5).clamp(0.0, f64::from(width) - 1.0);
    let t = ((z / size[2] + 0.5) * f64::from(height) - 0.5).clamp(0.0, f64::from(height) - 1.0);
    let (c, r) = (s.floor() as i64, t.floor() as i64);
    let (fs, ft) = (s - s.floor(), t - t.floor());
    let top = v(c, r) * (1.0 - fs) + v(c + 1, r) * fs;
    let bottom = v(c, r + 1) * (1.0 - fs) + v(c + 1, r + 1) * fs;
    size[1] * (top * (1.0 - ft) + bottom * ft)
}

const W: u32 = 9;
const H: u32 = 7;
const SIZE: [f64; 3] = [3.0, 0.8, 2.0];

/// A folder with the height image and `scene` (its object's image is
/// "h.png").
fn scene_dir(name: &str, scene: &str) -> PathBuf {
    let dir = common::scratch_dir(name);
    write_png(&dir.join("h.png"), W, H, &heights(W, H));
    std::fs::write(dir.join("scene.toml"), scene).unwrap();
    dir
}

const FROM_ABOVE: &str = r#"version = 1
[render]
width = 96
height = 64
tracer = "exact"
max_steps = 512
hit_epsilon = 0.0001
[camera]
type = "orthographic"
position = [0.0, 5.0, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
height = 2.6
[shading]
model = "flat"
[object]
type = "heightfield"
image = "h.png"
size = [3.0, 0.8, 2.0]
"#;

#[test]
fn hits_from_above_lie_at_the_bilinear_height() {
    let dir = scene_dir("heightfield-above", FROM_ABOVE);
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    let values = heights(W, H);
    let check = |frame: &vkmarch::film::Frame, tracer: &str| {
        let (px, py, pz) = (
            frame.channel("P.X").unwrap(),
            frame.channel("P.Y").unwrap(),
            frame.channel("P.Z").unwrap(),
        );
        let object = frame.channel("object.Y").unwrap();
        let mut hits = 0;
        let mut worst = 0.0f64;
        for i in 0..px.len() {
            if object[i] < 0.0 {
                continue;
            }
            hits += 1;
            let (x, z) = (f64::from(px[i]), f64::from(pz[i]));
            let expected = bilinear(&values, W, H, SIZE, x, z);
            worst = worst.max((f64::from(py[i]) - expected).abs());
        }
        eprintln!("{tracer}: {hits} hits, worst |P.y - h(P.x, P.z)| = {worst:e}");
        // The footprint is 3 x 2 of the view's 3.9 x 2.6: most pixels hit.
        assert!(hits > 96 * 64 / 2, "{tracer}: {hits} hits");
        // The exact tracer stops within hit_epsilon above the surface.
        assert!(worst < 2e-4, "{tracer}: worst {worst}");
    };
    let cpu = vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap();
    check(&cpu, "cpu");
    let Some(mut session) = common::session() else {
        return;
    };
    let gpu = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    check(&gpu, "gpu");
    common::assert_validation_clean(&session);
}

#[test]
fn gpu_matches_cpu_reference_through_csg_domain_operations_and_materials() {
    let scene_text = r#"version = 1
[render]
width = 128
height = 96
[camera]
type = "look-at"
position = [2.5, 2.2, -3.5]
target = [0.0, 0.3, 0.0]
[shading]
model = "lit"
shadows = { mode = "soft", sharpness = 8.0, max_steps = 64 }
[materials.ground]
color = [0.5, 0.4, 0.3]
[[lights]]
type = "directional"
direction = [-0.5, -0.7, 0.4]
[object]
type = "subtraction"
children = [
  { type = "rotate", axis = [0.0, 1.0, 0.0], angle = 20.0, child = { type = "heightfield", image = "h.png", size = [3.0, 0.8, 2.0], center = [0.0, -0.2, 0.0], material = "ground" } },
  { type = "sphere", radius = 0.5, center = [0.6, 0.5, -0.3] },
]
"#;
    let dir = scene_dir("heightfield-parity", scene_text);
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    let Some(mut session) = common::session() else {
        return;
    };
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let hits = gpu
        .channel("object.Y")
        .unwrap()
        .iter()
        .filter(|o| **o >= 0.0)
        .count();
    assert!(hits > 128 * 96 / 8, "{hits} hits");
    let steps = common::agreement(&gpu, &cpu, &["steps.Y", "termination.Y"], 0.0);
    let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B", "A"], 1e-3);
    let position = common::agreement(&gpu, &cpu, &["P.X", "P.Y", "P.Z"], 1e-3);
    eprintln!("steps {steps:.6}, beauty {beauty:.6}, position {position:.6}");
    assert!(steps >= 0.99, "step counts agree on {steps}");
    assert!(beauty >= 0.99, "beauty agrees on {beauty}");
    assert!(position >= 0.99, "positions agree on {position}");
    common::assert_validation_clean(&session);
}

#[test]
fn bad_images_are_clear_errors_that_write_nothing() {
    let dir = scene_dir("heightfield-bad", FROM_ABOVE);
    std::fs::write(dir.join("text.png"), "not an image at all").unwrap();
    write_png(&dir.join("wide.png"), 4097, 1, &vec![0; 4097]);
    let cases = [
        ("missing.png", "No such file"),
        ("text.png", "not an image vkmarch can decode"),
        (
            "wide.png",
            "it is 4097x1; a height image is at most 4096x4096",
        ),
    ];
    for (image, why) in cases {
        let scene = dir.join(format!("{image}.toml"));
        std::fs::write(&scene, FROM_ABOVE.replace("h.png", image)).unwrap();
        let err = Scene::load(&scene).unwrap_err();
        let shown = err.to_string();
        assert_eq!(err.key.as_deref(), Some("object.image"), "{shown}");
        assert_eq!(err.line, Some(18), "{shown}");
        assert!(
            shown.contains(&dir.join(image).display().to_string()),
            "{shown}"
        );
        assert!(shown.contains(why), "{shown:?} lacks {why:?}");
        let out = dir.join(format!("{image}.exr"));
        let output = common::vkmarch(&[
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{image}: {stderr}");
        assert!(
            stderr.contains(&format!("{}:18", scene.display())),
            "{stderr}"
        );
        assert!(stderr.contains(why), "{stderr}");
        assert!(!out.exists(), "{image}: no output");
    }
}

#[test]
fn check_prints_the_lipschitz_factor_of_the_largest_slope() {
    let dir = scene_dir("heightfield-check", FROM_ABOVE);
    let output = common::vkmarch(&["check", dir.join("scene.toml").to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}");
    // The steepest steps of the image, along a row and down a column, over
    // the texel spacings 3 / 9 and 2 / 7, times size.y.
    let values = heights(W, H);
    let v = |c: u32, r: u32| f64::from(values[(r * W + c) as usize]) / 65535.0;
    let (mut sx, mut sz) = (0.0f64, 0.0f64);
    for r in 0..H {
        for c in 0..W {
            if c + 1 < W {
                sx = sx.max((v(c + 1, r) - v(c, r)).abs());
            }
            if r + 1 < H {
                sz = sz.max((v(c, r + 1) - v(c, r)).abs());
            }
        }
    }
    let gx = SIZE[1] * sx * f64::from(W) / SIZE[0];
    let gz = SIZE[1] * sz * f64::from(H) / SIZE[2];
    let expected = (1.0 + gx * gx + gz * gz).sqrt();
    let line = stdout
        .lines()
        .find(|l| l.contains("heightfield:"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(line.contains("(9x7)"), "{line}");
    let factor: f64 = line
        .split("lipschitz factor ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (factor - expected).abs() < 1e-5 && factor >= expected - 1e-6,
        "{factor} vs {expected}"
    );
    assert!(
        stdout.contains(&format!("lipschitz bound: {factor}")),
        "{stdout}"
    );
}

#[test]
fn an_edited_image_changes_the_scene_hash() {
    let dir = scene_dir("heightfield-hash", FROM_ABOVE);
    let scene = dir.join("scene.toml");
    let out = dir.join("frame.exr");
    let render = || {
        common::vkmarch(&[
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--width",
            "16",
            "--height",
            "8",
            "--skip-existing",
        ])
    };
    if !common::vulkan_available() {
        return;
    }
    assert!(render().status.success());
    let again = render();
    let said = String::from_utf8_lossy(&again.stderr).into_owned();
    assert!(again.status.success() && said.contains("skip"), "{said}");
    let mut values = heights(W, H);
    values[0] ^= 1;
    write_png(&dir.join("h.png"), W, H, &values);
    let edited = render();
    let said = String::from_utf8_lossy(&edited.stderr).into_owned();
    assert!(edited.status.success(), "{said}");
    assert!(said.contains("sceneHash"), "the edit is seen: {said}");
}
