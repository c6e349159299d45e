//! The environment against numbers: misses equal the equirectangular
//! lookup along each pixel-centre ray, a uniform environment lights a lit
//! surface by its radiance times the albedo, the GPU agrees with the CPU
//! reference, and bad environments are clear errors.

mod common;

use std::path::{Path, PathBuf};

use vkmarch::film::AovSet;
use vkmarch::scene::Scene;

const W: u32 = 24;
const H: u32 = 12;

/// Distinct, smooth-ish texel values.
fn texels() -> Vec<image::Rgb<f32>> {
    (0..W * H)
        .map(|i| {
            let (c, r) = ((i % W) as f32, (i / W) as f32);
            image::Rgb([
                0.1 + c / W as f32,
                0.2 + 0.6 * r / H as f32,
                0.3 + 0.5 * ((c * 7.0 + r * 3.0) % 5.0) / 5.0,
            ])
        })
        .collect()
}

fn write_hdr(path: &Path, width: u32, height: u32, pixels: &[image::Rgb<f32>]) {
    let file = std::fs::File::create(path).unwrap();
    image::codecs::hdr::HdrEncoder::new(std::io::BufWriter::new(file))
        .encode(pixels, width as usize, height as usize)
        .unwrap();
}

/// The issue's mapping in f64 over the texels as `image` decodes them:
/// u = 0.5 + atan2(d.x, -d.z) / 2 pi, v = acos(d.y) / pi, bilinear between
/// texel centres, wrapping in u, clamped in v, the environment turned by
/// `degrees` about +y.
fn lookup(decoded: &image::Rgb32FImage, d: [f64; 3], degrees: f64) -> [f64; 3] {
    let (w, h) = (decoded.width() as i64, decoded.height() as i64);
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let (x, y, z) = (d[0] / len, d[1] / len, d[2] / len);
    let (sin, cos) = degrees.to_radians().sin_cos();
    let (x, z) = (cos * x - sin * z, sin * x + cos * z);
    let u = 0.5 + x.atan2(-z) / (2.0 * std::f64::consts::PI);
    let v = y.acos() / std::f64::consts::PI;
    let s = u * w as f64 - 0.5;
    let t = (v * h as f64 - 0.5).clamp(0.0, (h - 1) as f64);
    let (s0, t0) = (s.floor(), t.floor());
    let (fs, ft) = (s - s0, t - t0);
    let at = |c: i64, r: i64| {
        let p = decoded.get_pixel(c.rem_euclid(w) as u32, r.clamp(0, h - 1) as u32);
        p.0.map(f64::from)
    };
    let (c, r) = (s0 as i64, t0 as i64);
    std::array::from_fn(|k| {
        let top = at(c, r)[k] * (1.0 - fs) + at(c + 1, r)[k] * fs;
        let bottom = at(c, r + 1)[k] * (1.0 - fs) + at(c + 1, r + 1)[k] * fs;
        top * (1.0 - ft) + bottom * ft
    })
}

fn scene_dir(name: &str, scene: &str) -> PathBuf {
    let dir = common::scratch_dir(name);
    write_hdr(&dir.join("sky.hdr"), W, H, &texels());
    std::fs::write(dir.join("scene.toml"), scene).unwrap();
    dir
}

const MISSES: &str = r#"version = 1
[render]
width = 64
height = 48
[camera]
type = "look-at"
position = [0.0, 0.0, 0.0]
target = [0.3, 0.4, -1.0]
fov = 120.0
[shading]
model = "flat"
environment = "sky.hdr"
environment_rotation = 30.0
[object]
type = "sphere"
radius = 0.2
center = [0.0, 0.0, 5.0]
"#;

#[test]
fn misses_equal_the_equirectangular_lookup_along_each_pixel_centre_ray() {
    let dir = scene_dir("environment-misses", MISSES);
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    let decoded = image::open(dir.join("sky.hdr")).unwrap().to_rgb32f();
    let check = |frame: &vkmarch::film::Frame, tracer: &str| {
        let channels = ["R", "G", "B", "A"].map(|c| frame.channel(c).unwrap());
        let mut worst = 0.0f64;
        for y in 0..48 {
            for x in 0..64 {
                let i = (y * 64 + x) as usize;
                let (_, d) = vkmarch::cpu::primary_ray(&scene, x, y);
                let expected = lookup(&decoded, d.as_dvec3().to_array(), 30.0);
                for k in 0..3 {
                    worst = worst.max((f64::from(channels[k][i]) - expected[k]).abs());
                }
                assert_eq!(channels[3][i], 1.0, "{tracer}: an environment is opaque");
            }
        }
        eprintln!("{tracer}: worst |miss - lookup| = {worst:e}");
        // The GPU's atan2 and acos are approximations (Vulkan allows 4096 ulp).
        let bound = if tracer == "gpu" { 1e-3 } else { 1e-5 };
        assert!(worst < bound, "{tracer}: {worst}");
    };
    check(
        &vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap(),
        "cpu",
    );
    let Some(mut session) = common::session() else {
        return;
    };
    check(
        &session
            .renderer
            .render(&scene, &AovSet::all())
            .unwrap()
            .frame,
        "gpu",
    );
    let transparent = Scene::load(&dir.join("scene.toml"))
        .unwrap()
        .with_values(&[("render.transparent_background", true.into())])
        .unwrap();
    let frame = session
        .renderer
        .render(&transparent, &AovSet::all())
        .unwrap()
        .frame;
    for c in ["R", "G", "B", "A"] {
        assert!(frame.channel(c).unwrap().iter().all(|v| *v == 0.0), "{c}");
    }
    common::assert_validation_clean(&session);
}

#[test]
fn a_uniform_environment_lights_a_lit_surface_by_its_radiance() {
    let dir = common::scratch_dir("environment-uniform");
    let radiance = [0.5f32, 1.0, 2.0];
    write_hdr(
        &dir.join("sky.hdr"),
        32,
        16,
        &vec![image::Rgb(radiance); 32 * 16],
    );
    // RGBE stores these three exactly (powers of two times small integers).
    // No lights: without [[lights]] a scene has the tutorial's point light.
    let scene_text = r#"version = 1
lights = []
[render]
width = 48
height = 48
[camera]
type = "look-at"
position = [0.0, 0.0, -3.0]
target = [0.0, 0.0, 0.0]
[shading]
model = "lit"
environment = "sky.hdr"
[materials.grey]
color = [0.5, 0.25, 0.4]
[object]
type = "sphere"
radius = 1.0
material = "grey"
"#;
    std::fs::write(dir.join("scene.toml"), scene_text).unwrap();
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    let expected = [0.25f32, 0.25, 0.8];
    let check = |frame: &vkmarch::film::Frame, tracer: &str| {
        let object = frame.channel("object.Y").unwrap();
        let hits = object.iter().filter(|o| **o >= 0.0).count();
        assert!(hits > 48 * 48 / 4, "{tracer}: {hits} hits");
        for (k, c) in ["R", "G", "B"].iter().enumerate() {
            let channel = frame.channel(c).unwrap();
            let worst = (0..channel.len())
                .filter(|i| object[*i] >= 0.0)
                .map(|i| (channel[i] - expected[k]).abs())
                .fold(0.0f32, f32::max);
            eprintln!("{tracer} {c}: worst {worst:e}");
            // The projection's quadrature on a 32x16 grid.
            assert!(worst < 5e-3, "{tracer} {c}: {worst}");
        }
    };
    check(
        &vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap(),
        "cpu",
    );
    let Some(mut session) = common::session() else {
        return;
    };
    check(
        &session
            .renderer
            .render(&scene, &AovSet::all())
            .unwrap()
            .frame,
        "gpu",
    );
    common::assert_validation_clean(&session);
}

#[test]
fn gpu_matches_cpu_reference_under_an_environment() {
    let scene_text = r#"version = 1
[render]
width = 96
height = 64
[camera]
type = "look-at"
position = [2.0, 1.5, -3.0]
target = [0.0, 0.3, 0.0]
[shading]
model = "lit"
environment = "sky.hdr"
environment_rotation = -75.0
ao = { taps = 4, radius = 0.4, strength = 0.8 }
shadows = { mode = "soft", sharpness = 8.0, max_steps = 64 }
[materials.clay]
color = [0.7, 0.4, 0.3]
specular = 0.3
[[lights]]
type = "directional"
direction = [-0.4, -0.8, 0.3]
intensity = 0.8
[object]
type = "union"
children = [
  { type = "box", size = [3.0, 0.2, 3.0], center = [0.0, -0.1, 0.0] },
  { type = "sphere", radius = 0.6, center = [0.0, 0.6, 0.0], material = "clay" },
]
"#;
    let dir = scene_dir("environment-parity", scene_text);
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    let Some(mut session) = common::session() else {
        return;
    };
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B", "A"], 1e-3);
    let steps = common::agreement(&gpu, &cpu, &["steps.Y"], 0.0);
    eprintln!("beauty {beauty:.6}, steps {steps:.6}");
    assert!(beauty >= 0.999, "beauty agrees on {beauty}");
    assert!(steps >= 0.999, "steps agree on {steps}");
    common::assert_validation_clean(&session);
}

#[test]
fn bad_environments_are_clear_errors() {
    let dir = scene_dir("environment-bad", MISSES);
    std::fs::write(dir.join("text.hdr"), "#?RADIANCE but not really").unwrap();
    for (image, why) in [
        ("missing.hdr", "No such file"),
        ("text.hdr", "not an image vkmarch can decode"),
    ] {
        let path = dir.join(format!("{image}.toml"));
        std::fs::write(&path, MISSES.replace("sky.hdr", image)).unwrap();
        let err = Scene::load(&path).unwrap_err();
        let shown = err.to_string();
        assert_eq!(err.key.as_deref(), Some("shading.environment"), "{shown}");
        assert_eq!(err.line, Some(12), "{shown}");
        assert!(
            shown.contains(&dir.join(image).display().to_string()),
            "{shown}"
        );
        assert!(shown.contains(why), "{shown:?} lacks {why:?}");
    }
    let path = dir.join("turned.toml");
    std::fs::write(&path, MISSES.replace("30.0", "nan")).unwrap();
    let err = Scene::load(&path).unwrap_err();
    assert_eq!(
        err.key.as_deref(),
        Some("shading.environment_rotation"),
        "{err}"
    );
}
