//! The reference tracer: the kernel's semantics written again in plain Rust
//! with glam, independently of the shader, so tests can hold the GPU to it.
//! It runs on every core with scoped threads, one band of rows per thread.

use glam::{Vec2, Vec3, Vec4};

use crate::film::{Aov, AovSet, Frame, Termination};
use crate::scene::{Camera, NormalMethod, Scene, ShadingModel};
use crate::sdf::compile::CompiledScene;
use crate::sdf::eval;

/// The scene's (distance, object id) at `p`.
pub fn map(scene: &CompiledScene, p: Vec3) -> glam::Vec2 {
    eval::eval(&scene.ir, &scene.params, p)
}

/// The value of the scene's field at `p`.
pub fn distance(scene: &CompiledScene, p: Vec3) -> f32 {
    map(scene, p).x
}

/// The normal by `method` with offset `h`.
pub fn normal(scene: &CompiledScene, p: Vec3, h: f32, method: NormalMethod) -> Vec3 {
    match method {
        NormalMethod::Central => central_difference_normal(scene, p, h),
        NormalMethod::Tetrahedron => tetrahedron_normal(scene, p, h),
    }
}

/// Quilez's tetrahedron: four evaluations at the corners (+-h, +-h, +-h).
pub fn tetrahedron_normal(scene: &CompiledScene, p: Vec3, h: f32) -> Vec3 {
    let corners = [
        Vec3::new(1.0, -1.0, -1.0),
        Vec3::new(-1.0, -1.0, 1.0),
        Vec3::new(-1.0, 1.0, -1.0),
        Vec3::new(1.0, 1.0, 1.0),
    ];
    let [a, b, c, d] = corners.map(|k| k * distance(scene, p + k * h));
    (a + b + c + d).normalize()
}

/// The normalized central-difference gradient with offset `h`.
pub fn central_difference_normal(scene: &CompiledScene, p: Vec3, h: f32) -> Vec3 {
    let dx = Vec3::new(h, 0.0, 0.0);
    let dy = Vec3::new(0.0, h, 0.0);
    let dz = Vec3::new(0.0, 0.0, h);
    Vec3::new(
        distance(scene, p + dx) - distance(scene, p - dx),
        distance(scene, p + dy) - distance(scene, p - dy),
        distance(scene, p + dz) - distance(scene, p - dz),
    )
    .normalize()
}

/// The sample position of pixel (x, y): its centre, +v up, row 0 at the top.
pub fn pixel_uv(x: u32, y: u32, width: u32, height: u32) -> Vec2 {
    Vec2::new(
        (x as f32 + 0.5) / width as f32 * 2.0 - 1.0,
        1.0 - (y as f32 + 0.5) / height as f32 * 2.0,
    )
}

/// Everything the tracer knows about one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelSample {
    pub color: Vec4,
    pub steps: u32,
    pub depth: f32,
    pub t: f32,
    pub normal: Vec3,
    pub position: Vec3,
    pub object: f32,
    pub residual: f32,
    pub termination: Termination,
}

/// Traces the primary ray of pixel (x, y).
pub fn trace_pixel(scene: &Scene, x: u32, y: u32) -> PixelSample {
    let file = &scene.file;
    let uv = pixel_uv(x, y, scene.width(), scene.height());
    let camera = &scene.compiled.params[scene.compiled.camera_slot..][..4];
    let xyz = |s: [f32; 4]| Vec3::new(s[0], s[1], s[2]);
    let (right, up, forward) = (xyz(camera[1]), xyz(camera[2]), xyz(camera[3]));
    let mut ro = xyz(camera[0]);
    let rd = match file.camera {
        Camera::Tutorial { .. } => {
            let rd = Vec3::new(uv.x, uv.y, camera[1][3]);
            if camera[2][3] == 1.0 {
                rd.normalize()
            } else {
                rd
            }
        }
        Camera::LookAt { .. } | Camera::Orbit { .. } => {
            (forward + right * (uv.x * camera[1][3]) + up * (uv.y * camera[2][3])).normalize()
        }
        Camera::Orthographic { .. } => {
            ro = ro + right * (uv.x * camera[1][3]) + up * (uv.y * camera[2][3]);
            forward
        }
    };

    let step_scale = scene.step_multiplier();
    let mut t = 0.0f32;
    let mut t_last = 0.0f32;
    let mut residual = 0.0f32;
    let mut steps = 0;
    let mut termination = Termination::OutOfSteps;
    let mut last_object = -1.0;
    for i in 0..file.render.max_steps {
        let sample = map(&scene.compiled, ro + t * rd);
        let d = sample.x;
        last_object = sample.y;
        steps = i + 1;
        t_last = t;
        residual = d;
        if d < file.render.hit_epsilon {
            termination = Termination::Hit;
            break;
        }
        if t > file.render.max_distance {
            termination = Termination::Miss;
            break;
        }
        t += d * step_scale;
    }

    let background = Vec3::from_array(file.shading.background);
    let mut sample = PixelSample {
        color: background.extend(0.0),
        steps,
        depth: f32::INFINITY,
        t: t_last,
        normal: Vec3::ZERO,
        position: Vec3::ZERO,
        object: -1.0,
        residual,
        termination,
    };
    if termination == Termination::Hit {
        let p = ro + t_last * rd;
        let n = normal(
            &scene.compiled,
            p,
            file.shading.normal_epsilon,
            file.shading.normals,
        );
        let compiled = &scene.compiled;
        let slot = |i: usize| compiled.params[i];
        let color_slot = slot(compiled.colors_slot + last_object as usize);
        let albedo = Vec3::new(color_slot[0], color_slot[1], color_slot[2]);
        let color = match file.shading.model {
            ShadingModel::Flat => albedo,
            ShadingModel::Normals => n * 0.5 + 0.5,
            ShadingModel::TutorialDiffuse => {
                let mut intensity = 0.0f32;
                for i in 0..file.lights.len() {
                    let light = slot(compiled.lights_slot + i);
                    let position = Vec3::new(light[0], light[1], light[2]);
                    let direction_to_light = (p - position).normalize();
                    intensity += light[3] * n.dot(direction_to_light).max(0.0);
                }
                albedo * intensity
            }
        };
        sample.color = color.extend(1.0);
        sample.position = p;
        sample.normal = n;
        sample.depth = (t_last * rd).dot(forward);
        sample.object = last_object;
    }
    sample
}

/// One band of rows of every channel of a frame, as handed to one thread.
type Band<'a> = Vec<(Aov, Vec<&'a mut [f32]>)>;

fn write_sample(frame_layers: &mut Band<'_>, index: usize, s: &PixelSample) {
    for (aov, channels) in frame_layers.iter_mut() {
        let values: &[f32] = match aov {
            Aov::Beauty => &s.color.to_array(),
            Aov::Steps => &[s.steps as f32],
            Aov::Depth => &[s.depth],
            Aov::T => &[s.t],
            Aov::Normal => &s.normal.to_array(),
            Aov::Position => &s.position.to_array(),
            Aov::Object => &[s.object],
            Aov::Residual => &[s.residual],
            Aov::Termination => &[s.termination as u8 as f32],
        };
        for (channel, value) in channels.iter_mut().zip(values) {
            channel[index] = *value;
        }
    }
}

/// The CPU reference cannot run the user's WGSL.
#[derive(Debug, Clone, thiserror::Error)]
#[error("the CPU reference tracer cannot evaluate user WGSL, which {0} uses")]
pub struct UserCodeScene(pub String);

/// Renders the whole frame on `threads` threads (0 = every core).
pub fn render(scene: &Scene, aovs: &AovSet, threads: usize) -> Result<Frame, UserCodeScene> {
    if eval::has_user_code(&scene.compiled.ir) {
        return Err(UserCodeScene(scene.source.clone()));
    }
    let (width, height) = (scene.width(), scene.height());
    let mut frame = Frame::zeroed(width, height, aovs);
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    let rows_per_band = (height as usize).div_ceil(threads).max(1);
    let band_len = rows_per_band * width as usize;

    // Split every channel into bands of rows, then hand band k of each to thread k.
    let mut bands: Vec<Band<'_>> = Vec::new();
    for layer in frame.layers.iter_mut() {
        let aov = layer.aov;
        let mut per_channel: Vec<std::slice::ChunksMut<'_, f32>> = layer
            .channels
            .iter_mut()
            .map(|c| c.chunks_mut(band_len))
            .collect();
        let band_count = (height as usize).div_ceil(rows_per_band);
        for band in 0..band_count {
            if bands.len() <= band {
                bands.push(Vec::new());
            }
            let channels = per_channel
                .iter_mut()
                .map(|chunks| chunks.next().expect("one chunk per band"))
                .collect();
            bands[band].push((aov, channels));
        }
    }
    std::thread::scope(|scope| {
        for (band_index, mut layers) in bands.into_iter().enumerate() {
            scope.spawn(move || {
                let first_row = band_index * rows_per_band;
                let last_row = (first_row + rows_per_band).min(height as usize);
                for y in first_row..last_row {
                    for x in 0..width as usize {
                        let sample = trace_pixel(scene, x as u32, y as u32);
                        let index = (y - first_row) * width as usize + x;
                        write_sample(&mut layers, index, &sample);
                    }
                }
            });
        }
    });
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere_scene(width: u32, height: u32) -> Scene {
        let text = format!(
            "version = 1\n[render]\nwidth = {width}\nheight = {height}\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
        );
        Scene::parse(&text, "t.toml").unwrap()
    }

    #[test]
    fn pixel_centres_follow_the_convention() {
        assert_eq!(pixel_uv(0, 0, 2, 2), Vec2::new(-0.5, 0.5));
        assert_eq!(pixel_uv(1, 1, 2, 2), Vec2::new(0.5, -0.5));
    }

    #[test]
    fn centre_ray_hits_the_sphere_front() {
        // An odd size puts a pixel centre exactly on the axis: t -> 4, z = -1.
        let scene = sphere_scene(5, 5);
        let s = trace_pixel(&scene, 2, 2);
        assert_eq!(s.termination, Termination::Hit);
        assert!((s.t - 4.0).abs() < 1e-3, "{s:?}");
        assert!((s.position - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-3);
        assert!((s.normal - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-3);
        // Stepping straight at a sphere: d = 4 once, then below epsilon.
        assert_eq!(s.steps, 2);
    }

    #[test]
    fn corner_ray_misses_after_passing_max_distance() {
        let s = trace_pixel(&sphere_scene(4, 4), 0, 0);
        assert_eq!(s.termination, Termination::Miss);
        assert!(s.t > 1000.0);
        assert_eq!(s.depth, f32::INFINITY);
        assert_eq!(s.color, Vec4::ZERO);
    }

    #[test]
    fn tetrahedron_and_central_normals_agree_on_a_sphere() {
        let scene = sphere_scene(4, 4);
        for p in [
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.6, 0.8, 0.0),
            Vec3::new(-0.48, 0.6, 0.64),
        ] {
            let a = tetrahedron_normal(&scene.compiled, p, 0.001);
            let b = central_difference_normal(&scene.compiled, p, 0.001);
            // Central differences cancel the curvature term; the tetrahedron
            // keeps an O(h) bias.
            assert!((b - p).length() < 1e-4, "{p}: {b}");
            assert!((a - p).length() < 1e-3, "{p}: {a}");
        }
    }

    #[test]
    fn threaded_render_matches_per_pixel_trace() {
        let scene = sphere_scene(13, 7);
        let frame = render(&scene, &AovSet::all(), 3).unwrap();
        let steps = frame.channel("steps.Y").unwrap();
        for y in 0..7 {
            for x in 0..13 {
                assert_eq!(
                    steps[(y * 13 + x) as usize],
                    trace_pixel(&scene, x, y).steps as f32
                );
            }
        }
    }
}
