//! Textured materials against numbers: a textured plane in the `flat`
//! model shows the linear texture colour at P.xz times the scale (bilinear
//! between texel centres, repeating) on the GPU and the CPU reference, a
//! triplanar map on an axis-aligned face is that face's planar projection,
//! the GPU agrees with the CPU reference on a lit textured CSG object, a
//! minified map shows the mip level (or the blend of two) that the
//! pixel's footprint picks, a specular map scales the specular weight by
//! its luma, and bad images or keys are clear errors that leave no output.

mod common;

use std::path::{Path, PathBuf};

use vkmarch::film::{AovSet, Frame};
use vkmarch::render::RenderOptions;
use vkmarch::scene::Scene;
use vkmarch::vk::MipChain;

const W: u32 = 5;
const H: u32 = 4;

/// An 8-bit RGB image whose every texel differs from its neighbours.
fn texels() -> Vec<[u8; 3]> {
    (0..W * H)
        .map(|i| {
            let (c, r) = (i % W, i / W);
            [
                (40 * c + 30) as u8,
                (60 * r + 20) as u8,
                ((c * 7 + r * 13) * 9 % 256) as u8,
            ]
        })
        .collect()
}

fn write_png(path: &Path) {
    let bytes: Vec<u8> = texels().into_iter().flatten().collect();
    image::RgbImage::from_raw(W, H, bytes)
        .unwrap()
        .save(path)
        .unwrap();
}

fn srgb_to_linear(c: u8) -> f64 {
    let c = f64::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// What the issue specifies at texture coordinates (u, v): the linear
/// colour, bilinear between texel centres, repeating, in f64.
fn expected(u: f64, v: f64) -> [f64; 3] {
    let texels = texels();
    let at = |c: i64, r: i64| {
        let c = c.rem_euclid(i64::from(W)) as u32;
        let r = r.rem_euclid(i64::from(H)) as u32;
        texels[(r * W + c) as usize].map(srgb_to_linear)
    };
    let s = u * f64::from(W) - 0.5;
    let t = v * f64::from(H) - 0.5;
    let (c, r) = (s.floor() as i64, t.floor() as i64);
    let (fs, ft) = (s - s.floor(), t - t.floor());
    std::array::from_fn(|k| {
        let top = at(c, r)[k] * (1.0 - fs) + at(c + 1, r)[k] * fs;
        let bottom = at(c, r + 1)[k] * (1.0 - fs) + at(c + 1, r + 1)[k] * fs;
        top * (1.0 - ft) + bottom * ft
    })
}

const SCALE: f64 = 0.7;

/// A plane y = 0 seen from straight above, its material `bark` made of
/// "tex.png" as `projection` says.
fn plane_scene(projection: &str) -> String {
    format!(
        r#"version = 1
[render]
width = 96
height = 64
tracer = "exact"
[camera]
type = "orthographic"
position = [0.3, 5.0, 0.2]
target = [0.3, 0.0, 0.2]
up = [0.0, 0.0, -1.0]
height = 5.0
[shading]
model = "flat"
[materials.bark]
albedo_map = "tex.png"
projection = "{projection}"
scale = {SCALE}
[object]
type = "plane"
normal = [0.0, 1.0, 0.0]
offset = 0.0
material = "bark"
"#
    )
}

fn scene_dir(name: &str, scene: &str) -> PathBuf {
    let dir = common::scratch_dir(name);
    write_png(&dir.join("tex.png"));
    std::fs::write(dir.join("scene.toml"), scene).unwrap();
    dir
}

/// The largest difference between the beauty and the texture at each
/// hit's P.xz times the scale, and the hits.
fn worst_against_the_texture(frame: &Frame) -> (f64, usize) {
    let (px, pz) = (frame.channel("P.X").unwrap(), frame.channel("P.Z").unwrap());
    let rgb = [
        frame.channel("R").unwrap(),
        frame.channel("G").unwrap(),
        frame.channel("B").unwrap(),
    ];
    let object = frame.channel("object.Y").unwrap();
    let mut worst = 0.0f64;
    let mut hits = 0;
    for i in 0..px.len() {
        if object[i] < 0.0 {
            continue;
        }
        hits += 1;
        let want = expected(f64::from(px[i]) * SCALE, f64::from(pz[i]) * SCALE);
        for k in 0..3 {
            worst = worst.max((f64::from(rgb[k][i]) - want[k]).abs());
        }
    }
    (worst, hits)
}

#[test]
fn a_flat_textured_plane_shows_the_linear_texture_at_p_xz_times_the_scale() {
    let dir = scene_dir("textures-plane", &plane_scene("planar-xz"));
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    let cpu = vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap();
    let (worst, hits) = worst_against_the_texture(&cpu);
    eprintln!("cpu: worst {worst:e} over {hits} hits");
    assert_eq!(hits, 96 * 64);
    // Half floats hold the linear values to 2^-11 of themselves.
    assert!(worst < 1e-3, "cpu: {worst}");
    let Some(mut session) = common::session() else {
        return;
    };
    let gpu = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    let (worst, hits) = worst_against_the_texture(&gpu);
    eprintln!("gpu: worst {worst:e} over {hits} hits");
    assert_eq!(hits, 96 * 64);
    assert!(worst < 1e-3, "gpu: {worst}");
    let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B", "A"], 1e-4);
    assert!(beauty >= 0.999, "GPU and CPU agree on {beauty}");
    common::assert_validation_clean(&session);
}

#[test]
fn triplanar_on_an_axis_aligned_face_is_that_faces_projection() {
    let dir = scene_dir("textures-triplanar", &plane_scene("triplanar"));
    let planar = dir.join("planar.toml");
    std::fs::write(&planar, plane_scene("planar-xz")).unwrap();
    let triplanar = Scene::load(&dir.join("scene.toml")).unwrap();
    let planar = Scene::load(&planar).unwrap();
    let beauty = ["R", "G", "B"];
    let cpu = |scene: &Scene| vkmarch::cpu::render(scene, &AovSet::all(), 0).unwrap();
    let (a, b) = (cpu(&triplanar), cpu(&planar));
    assert_eq!(common::agreement(&a, &b, &beauty, 1e-6), 1.0);
    let Some(mut session) = common::session() else {
        return;
    };
    let mut gpu = |scene: &Scene| {
        session
            .renderer
            .render(scene, &AovSet::all())
            .unwrap()
            .frame
    };
    let (a, b) = (gpu(&triplanar), gpu(&planar));
    assert_eq!(common::agreement(&a, &b, &beauty, 1e-6), 1.0);
    common::assert_validation_clean(&session);
}

#[test]
fn gpu_matches_cpu_on_a_lit_textured_csg_object() {
    let scene_text = r#"version = 1
[render]
width = 128
height = 96
[camera]
type = "look-at"
position = [2.4, 1.8, 3.0]
target = [0.0, 0.0, 0.0]
[shading]
model = "lit"
shadows = { mode = "soft", sharpness = 8.0, max_steps = 64 }
[materials.bark]
albedo_map = "tex.png"
scale = 1.3
sharpness = 6.0
[materials.tinted]
albedo_map = "tex.png"
color = [1.0, 0.5, 0.25]
projection = "planar-xy"
scale = 2.0
specular = 0.3
[[lights]]
type = "directional"
direction = [-0.5, -0.7, -0.4]
[object]
type = "union"
children = [
  { type = "subtraction", children = [
    { type = "round-box", size = [1.6, 1.6, 1.6], radius = 0.1, material = "bark" },
    { type = "sphere", radius = 1.0, material = "tinted" },
  ] },
  { type = "plane", normal = [0.0, 1.0, 0.0], offset = 0.8, material = "bark" },
]
"#;
    let dir = scene_dir("textures-parity", scene_text);
    let scene = Scene::load(&dir.join("scene.toml")).unwrap();
    assert_eq!(scene.material_maps().count(), 1, "one image, loaded once");
    let Some(mut session) = common::session() else {
        return;
    };
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    let steps = common::agreement(&gpu, &cpu, &["steps.Y", "termination.Y"], 0.0);
    let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B", "A"], 1e-3);
    eprintln!("steps {steps:.6}, beauty {beauty:.6}");
    assert!(steps >= 0.99, "step counts agree on {steps}");
    assert!(beauty >= 0.99, "beauty agrees on {beauty}");
    // A second render with the same maps uploads nothing and agrees.
    let again = session
        .renderer
        .render(&scene, &AovSet::all())
        .unwrap()
        .frame;
    assert_eq!(common::agreement(&gpu, &again, &["R", "G", "B"], 0.0), 1.0);
    common::assert_validation_clean(&session);
}

/// A 4x4 map of 16-bit values (linear as they are): level 1 is its 2x2
/// means, level 2 their mean.
fn sixteen_bit_levels() -> [Vec<[f64; 3]>; 3] {
    let level0: Vec<[f64; 3]> = (0..16u32)
        .map(|i| {
            let (c, r) = (i % 4, i / 4);
            [
                f64::from(4000 * c + 1000 * r),
                f64::from(64000 - 3000 * (c * r)),
                f64::from((c * 7 + r * 5) % 16 * 4000),
            ]
            .map(|v| v / 65535.0)
        })
        .collect();
    let halve = |level: &[[f64; 3]], side: usize| -> Vec<[f64; 3]> {
        let half = side / 2;
        (0..half * half)
            .map(|i| {
                let (c, r) = (i % half * 2, i / half * 2);
                std::array::from_fn(|k| {
                    (level[r * side + c][k]
                        + level[r * side + c + 1][k]
                        + level[(r + 1) * side + c][k]
                        + level[(r + 1) * side + c + 1][k])
                        / 4.0
                })
            })
            .collect()
    };
    let level1 = halve(&level0, 4);
    let level2 = halve(&level1, 2);
    [level0, level1, level2]
}

/// `level` (`side` x `side`) at (u, v): bilinear between texel centres,
/// repeating.
fn bilinear(level: &[[f64; 3]], side: usize, u: f64, v: f64) -> [f64; 3] {
    let n = side as i64;
    let at = |c: i64, r: i64| level[(r.rem_euclid(n) * n + c.rem_euclid(n)) as usize];
    let (s, t) = (u * side as f64 - 0.5, v * side as f64 - 0.5);
    let (c, r) = (s.floor() as i64, t.floor() as i64);
    let (fs, ft) = (s - s.floor(), t - t.floor());
    std::array::from_fn(|k| {
        let top = at(c, r)[k] * (1.0 - fs) + at(c + 1, r)[k] * fs;
        let bottom = at(c, r + 1)[k] * (1.0 - fs) + at(c + 1, r + 1)[k] * fs;
        top * (1.0 - ft) + bottom * ft
    })
}

#[test]
fn a_minified_map_shows_the_mip_level_its_footprint_picks() {
    let levels = sixteen_bit_levels();
    let dir = common::scratch_dir("textures-mips");
    let bytes: Vec<u16> = levels[0]
        .iter()
        .flat_map(|texel| texel.map(|v| (v * 65535.0).round() as u16))
        .collect();
    image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_raw(4, 4, bytes)
        .unwrap()
        .save(dir.join("mips.png"))
        .unwrap();
    // The chain made on the host and uploaded, and blitted on the device.
    let mut sessions: Vec<_> = [MipChain::Uploaded, MipChain::Blitted]
        .into_iter()
        .filter_map(|mip_chain| {
            let options = RenderOptions {
                mip_chain,
                ..RenderOptions::default()
            };
            common::session_with(options).map(|session| (mip_chain, session))
        })
        .collect();
    // An orthographic pixel is `height / 64` wide everywhere; with scale 1
    // a 4-texel map's level of detail is log2(4 * height / 64).
    for lod in [1.0f64, 1.5, 2.0, 3.0] {
        let height = 16.0 * 2f64.powf(lod);
        let text = plane_scene("planar-xz")
            .replace("tex.png", "mips.png")
            .replace("scale = 0.7", "scale = 1.0")
            .replace("height = 5.0", &format!("height = {height}"))
            .replace("width = 96\nheight = 64", "width = 64\nheight = 64");
        let path = dir.join(format!("lod-{lod}.toml"));
        std::fs::write(&path, text).unwrap();
        let scene = Scene::load(&path).unwrap();
        let expected = |u: f64, v: f64| -> [f64; 3] {
            let d = lod.min(2.0);
            let below = d.floor() as usize;
            let fraction = d - d.floor();
            let near = bilinear(&levels[below], 4 >> below, u, v);
            if fraction == 0.0 {
                return near;
            }
            let far = bilinear(&levels[below + 1], 4 >> (below + 1), u, v);
            std::array::from_fn(|k| near[k] * (1.0 - fraction) + far[k] * fraction)
        };
        let worst = |frame: &Frame| {
            let (px, pz) = (frame.channel("P.X").unwrap(), frame.channel("P.Z").unwrap());
            let rgb = ["R", "G", "B"].map(|c| frame.channel(c).unwrap());
            (0..px.len())
                .flat_map(|i| {
                    let want = expected(f64::from(px[i]), f64::from(pz[i]));
                    (0..3).map(move |k| (f64::from(rgb[k][i]) - want[k]).abs())
                })
                .fold(0.0f64, f64::max)
        };
        let cpu = vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap();
        // Each level is rounded to half floats from the one above.
        let cpu_worst = worst(&cpu);
        assert!(cpu_worst < 2e-3, "lod {lod}: cpu {cpu_worst}");
        for (chain, session) in &mut sessions {
            let gpu = session
                .renderer
                .render(&scene, &AovSet::all())
                .unwrap()
                .frame;
            let gpu_worst = worst(&gpu);
            eprintln!("lod {lod}: cpu {cpu_worst:e}, gpu ({chain:?}) {gpu_worst:e}");
            assert!(gpu_worst < 2e-3, "lod {lod}: gpu ({chain:?}) {gpu_worst}");
            let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B"], 1e-4);
            assert!(
                beauty >= 0.999,
                "lod {lod}: GPU ({chain:?}) and CPU agree on {beauty}"
            );
        }
    }
    // An odd side: 5x4 texels make a 2x2 level 1, each texel the 5x4
    // sampled bilinearly at its centre, by the host and by the blit alike.
    write_png(&dir.join("tex.png"));
    let path = dir.join("odd.toml");
    let text = plane_scene("planar-xz").replace("height = 5.0", "height = 27.0");
    std::fs::write(&path, text).unwrap();
    let scene = Scene::load(&path).unwrap();
    let cpu = vkmarch::cpu::render(&scene, &AovSet::all(), 0).unwrap();
    for (chain, session) in &mut sessions {
        let gpu = session
            .renderer
            .render(&scene, &AovSet::all())
            .unwrap()
            .frame;
        let beauty = common::agreement(&gpu, &cpu, &["R", "G", "B"], 1e-3);
        assert!(
            beauty >= 0.999,
            "odd sides: GPU ({chain:?}) and CPU agree on {beauty}"
        );
    }
    for (_, session) in &sessions {
        common::assert_validation_clean(session);
    }
}

#[test]
fn a_specular_map_scales_the_specular_weight_by_its_luma() {
    let dir = common::scratch_dir("textures-specular");
    // 8-bit data: 153 is 0.6 with no colour decoding.
    image::RgbImage::from_pixel(3, 2, image::Rgb([153, 153, 153]))
        .save(dir.join("grey.png"))
        .unwrap();
    write_png(&dir.join("tex.png"));
    let scene = |material: &str| {
        format!(
            r#"version = 1
[render]
width = 96
height = 64
[camera]
type = "look-at"
position = [0.0, 1.5, 3.0]
target = [0.0, 0.0, 0.0]
[shading]
model = "lit"
[materials.shiny]
color = [0.4, 0.5, 0.6]
exponent = 24.0
{material}
[[lights]]
type = "directional"
direction = [-0.3, -1.0, -0.6]
[object]
type = "sphere"
radius = 1.0
material = "shiny"
"#
        )
    };
    let load = |name: &str, material: &str| {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, scene(material)).unwrap();
        Scene::load(&path).unwrap()
    };
    let mapped = load("mapped", "specular = 0.9\nspecular_map = \"grey.png\"");
    let plain = load("plain", "specular = 0.54");
    let varied = load(
        "varied",
        "specular = 0.9\nspecular_map = \"tex.png\"\nscale = 2.0",
    );
    let beauty = ["R", "G", "B"];
    let cpu = |scene: &Scene| vkmarch::cpu::render(scene, &AovSet::all(), 0).unwrap();
    // 0.6 is 0.6001 as a half float.
    let (a, b) = (cpu(&mapped), cpu(&plain));
    assert_eq!(common::agreement(&a, &b, &beauty, 1e-3), 1.0);
    assert!(
        common::agreement(&a, &cpu(&varied), &beauty, 1e-3) < 0.999,
        "a varying map changes the highlight"
    );
    let Some(mut session) = common::session() else {
        return;
    };
    let (gpu, cpu_frame) = common::render_both(&mut session, &mapped);
    assert!(common::agreement(&gpu, &cpu_frame, &beauty, 1e-3) >= 0.999);
    let (gpu, cpu_frame) = common::render_both(&mut session, &varied);
    let agreed = common::agreement(&gpu, &cpu_frame, &beauty, 1e-3);
    assert!(agreed >= 0.99, "GPU and CPU agree on {agreed}");
    common::assert_validation_clean(&session);
}

#[test]
fn bad_maps_and_keys_are_clear_errors_that_write_nothing() {
    let dir = scene_dir("textures-bad", &plane_scene("planar-xz"));
    std::fs::write(dir.join("text.png"), "not an image at all").unwrap();
    image::GrayImage::new(8193, 1)
        .save(dir.join("wide.png"))
        .unwrap();
    let text = plane_scene("planar-xz");
    // Nine more materials of nine maps: m7's is the ninth, one too many.
    let mut nine = text.clone();
    for i in 0..9 {
        std::fs::copy(dir.join("tex.png"), dir.join(format!("t{i}.png"))).unwrap();
        nine.push_str(&format!("[materials.m{i}]\nalbedo_map = \"t{i}.png\"\n"));
    }
    let cases = [
        (nine, "materials.m7.albedo_map", "at most 8 material maps"),
        (
            text.replace("tex.png", "missing.png"),
            "materials.bark.albedo_map",
            "No such file",
        ),
        (
            text.replace("tex.png", "text.png"),
            "materials.bark.albedo_map",
            "not an image vkmarch can decode",
        ),
        (
            text.replace("tex.png", "wide.png"),
            "materials.bark.albedo_map",
            "it is 8193x1; a material map is at most 8192x8192",
        ),
        (
            text.replace("albedo_map", "albedo_mapp"),
            "materials.bark",
            "albedo_map",
        ),
        (
            text.replace("albedo_map = \"tex.png\"\n", "color = [1.0, 1.0, 1.0]\n"),
            "materials.bark.projection",
            "the material has none",
        ),
        (
            text.replace("scale = 0.7", "scale = 0.7\nspecular_map = \"tex.png\""),
            "materials.bark.specular_map",
            "specular weight, which is 0",
        ),
        (
            text.replace("scale = 0.7", "scale = -1.0"),
            "materials.bark.scale",
            "above 0",
        ),
        (
            text.replace("projection = \"planar-xz\"", "projection = \"cubic\""),
            "materials.bark.projection",
            "triplanar",
        ),
    ];
    for (index, (text, key, why)) in cases.into_iter().enumerate() {
        let scene = dir.join(format!("bad-{index}.toml"));
        std::fs::write(&scene, &text).unwrap();
        let err = Scene::load(&scene).unwrap_err();
        let shown = err.to_string();
        assert!(shown.contains(why), "{shown:?} lacks {why:?}");
        assert!(
            err.key.as_deref().is_some_and(|k| k.starts_with(key)),
            "{shown}"
        );
        let line = err.line.unwrap_or_else(|| panic!("no line: {shown}"));
        let named = text.lines().nth(line - 1).unwrap();
        let last = key.rsplit('.').next().unwrap();
        assert!(
            named.contains(last) || named.contains("albedo_mapp"),
            "line {line} ({named:?}) is not {key}'s: {shown}"
        );
        let out = dir.join(format!("bad-{index}.exr"));
        let output = common::vkmarch(&[
            "render",
            scene.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains(&format!("{}:{line}", scene.display())),
            "{stderr}"
        );
        assert!(!out.exists(), "{index}: no output");
    }
}

#[test]
fn an_edited_map_changes_the_scene_hash() {
    let dir = scene_dir("textures-hash", &plane_scene("planar-xz"));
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
    image::RgbImage::from_pixel(W, H, image::Rgb([1, 2, 3]))
        .save(dir.join("tex.png"))
        .unwrap();
    let edited = render();
    let said = String::from_utf8_lossy(&edited.stderr).into_owned();
    assert!(edited.status.success(), "{said}");
    assert!(said.contains("sceneHash"), "the edit is seen: {said}");
}
