//! The reference tracer: the kernel's semantics written again in plain Rust
//! with glam, independently of the shader, so tests can hold the GPU to it:
//! both marches (the tutorial's exact loop and enhanced sphere tracing) in
//! the kernel's order of f32 operations. It runs on every core, each row a
//! task for rayon's work stealing.

use glam::{Vec2, Vec3, Vec4};

use crate::environment;
use crate::film::{Aov, AovSet, Frame, Termination};
use crate::render::strata_columns;
use crate::scene::{Filter, NormalMethod, Scene, ShadingModel, Tracer};
use crate::sdf::compile::CompiledScene;
use crate::sdf::eval;
use crate::shader::kernel::shading_header as shading_field;
use crate::shader::kernel::{self as shaders, camera_header, light_header, material_header};

/// The scene's (distance, object id) at `p`.
pub fn map(scene: &CompiledScene, p: Vec3) -> glam::Vec2 {
    eval::eval(&scene.ir, scene.field(), p)
}

/// [`map`], adding the leaf primitives evaluated to `evals`.
fn map_counting(scene: &CompiledScene, p: Vec3, evals: &mut u32) -> glam::Vec2 {
    eval::eval_counting(&scene.ir, scene.field(), p, evals)
}

/// The value of the scene's field at `p`.
pub fn distance(scene: &CompiledScene, p: Vec3) -> f32 {
    map(scene, p).x
}

/// The normal by `method` with offset `h`.
pub fn normal(scene: &CompiledScene, p: Vec3, h: f32, method: NormalMethod) -> Vec3 {
    differences(scene, p, h, method).0.normalize()
}

/// The differences `method` takes with offset `h`, and their spacing: the
/// gradient is their quotient, as trace.wgsl computes it.
fn differences(scene: &CompiledScene, p: Vec3, h: f32, method: NormalMethod) -> (Vec3, f32) {
    match method {
        NormalMethod::Central => (central_differences(scene, p, h), 2.0 * h),
        NormalMethod::Tetrahedron => (tetrahedron_differences(scene, p, h), 4.0 * h),
    }
}

/// Quilez's tetrahedron: four evaluations at the corners (+-h, +-h, +-h),
/// weighted by their corners: 4h times the gradient.
fn tetrahedron_differences(scene: &CompiledScene, p: Vec3, h: f32) -> Vec3 {
    let corners = [
        Vec3::new(1.0, -1.0, -1.0),
        Vec3::new(-1.0, -1.0, 1.0),
        Vec3::new(-1.0, 1.0, -1.0),
        Vec3::new(1.0, 1.0, 1.0),
    ];
    let [a, b, c, d] = corners.map(|k| k * distance(scene, p + k * h));
    a + b + c + d
}

/// Central differences with offset `h`: 2h times the gradient.
fn central_differences(scene: &CompiledScene, p: Vec3, h: f32) -> Vec3 {
    let dx = Vec3::new(h, 0.0, 0.0);
    let dy = Vec3::new(0.0, h, 0.0);
    let dz = Vec3::new(0.0, 0.0, h);
    Vec3::new(
        distance(scene, p + dx) - distance(scene, p - dx),
        distance(scene, p + dy) - distance(scene, p - dy),
        distance(scene, p + dz) - distance(scene, p - dz),
    )
}

/// The sample position of pixel (x, y): its centre, +v up, row 0 at the top.
pub fn pixel_uv(x: u32, y: u32, width: u32, height: u32) -> Vec2 {
    uv_at(
        Vec2::new(x as f32 + 0.5, y as f32 + 0.5),
        width as f32,
        height as f32,
    )
}

/// `at` in pixels from the top-left corner as uv, +v up.
fn uv_at(at: Vec2, width: f32, height: f32) -> Vec2 {
    Vec2::new(at.x / width * 2.0 - 1.0, 1.0 - at.y / height * 2.0)
}

/// Everything the tracer knows about one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PixelSample {
    /// The beauty, filtered over every sample.
    color: Vec4,
    /// The primary ray's step count.
    steps: u32,
    /// Camera-space depth of the hit along the view axis; the miss depth on a miss.
    depth: f32,
    /// Ray parameter at the last evaluation.
    t: f32,
    /// World-space unit normal at the hit; zero on a miss.
    normal: Vec3,
    /// World-space point where the march stopped; zero on a miss.
    position: Vec3,
    /// Id of the primitive hit, in tree order; -1 on a miss.
    object: f32,
    /// SDF value at the last evaluation.
    residual: f32,
    /// How the primary ray's march ended.
    termination: Termination,
    /// Mean visibility of the lights at the hit, 0..1.
    shadow: f32,
    /// Ambient occlusion at the hit, 0 (enclosed) to 1 (open).
    ao: f32,
    /// SDF evaluations of all the pixel's shadow rays.
    shadow_steps: u32,
    /// Mean step count over the pixel's samples.
    steps_mean: f32,
    /// Largest step count over the pixel's samples.
    steps_max: u32,
    /// Length of the field's gradient at the hit (0 on a miss).
    gradient: f32,
    /// Steps of the primary ray from outside a surface to inside it.
    overshoots: u32,
    /// The hit threshold in force at the last evaluation.
    epsilon: f32,
    /// SDF evaluations of every ray of the pixel.
    cost: u32,
    /// Leaf primitives the primary ray's march evaluated.
    evals: u32,
    /// Cryptomatte ranks: (object index, coverage) by decreasing coverage,
    /// (-1, 0) when empty.
    mattes: [(f32, f32); MATTE_RANKS],
}

/// Cryptomatte ranks per pixel: trace.wgsl's `MATTE_RANKS`, as build.rs
/// reflects it.
const MATTE_RANKS: usize = shaders::TRACE_MATTE_RANKS as usize;

/// Accumulates the samples' objects as trace.wgsl does: in the order first
/// seen, at most `MATTE_RANKS`, then ranked by decreasing weight.
struct Mattes {
    objects: Vec<(f32, f32)>,
}

impl Mattes {
    fn add(&mut self, object: f32, weight: f32) {
        if let Some(entry) = self.objects.iter_mut().find(|(o, _)| *o == object) {
            entry.1 += weight;
        } else if self.objects.len() < MATTE_RANKS {
            self.objects.push((object, weight));
        }
    }

    fn ranks(mut self, weight_sum: f32) -> [(f32, f32); MATTE_RANKS] {
        let n = self.objects.len();
        for i in 0..n {
            let mut best = i;
            for j in i + 1..n {
                if self.objects[j].1 > self.objects[best].1 {
                    best = j;
                }
            }
            self.objects.swap(i, best);
            self.objects[i].1 /= weight_sum;
        }
        std::array::from_fn(|i| self.objects.get(i).copied().unwrap_or((-1.0, 0.0)))
    }
}

#[derive(Debug, Clone, Copy)]
struct Ray {
    origin: Vec3,
    direction: Vec3,
}

/// The scene's parameter block and push constants, read as the kernel
/// reads them.
struct Block<'a> {
    scene: &'a Scene,
    /// The enhanced tracer's bounding sphere, as in the push constants.
    bound: Option<(Vec3, f32)>,
    /// The scene's material maps, by their index in its materials' headers.
    maps: Vec<&'a crate::texture::Texture>,
}

impl<'a> Block<'a> {
    fn of(scene: &'a Scene) -> Self {
        Self {
            scene,
            bound: scene.march_bound(),
            maps: scene.material_maps().map(|map| &*map.texture).collect(),
        }
    }

    fn camera(&self) -> &[[f32; 4]] {
        self.scene.compiled.camera_header()
    }

    fn shading(&self) -> &[[f32; 4]] {
        self.scene.compiled.shading_header()
    }

    fn light(&self, i: usize) -> &[[f32; 4]] {
        self.scene.compiled.light_header(i)
    }

    fn material(&self, object: f32) -> &[[f32; 4]] {
        self.scene.compiled.material_header(object as usize)
    }
}

fn camera_ray(block: &Block<'_>, at: Vec2) -> Ray {
    let scene = block.scene;
    let uv = uv_at(at, scene.width() as f32, scene.height() as f32);
    use camera_header as field;
    let camera = block.camera();
    let (right, x_scale) = (field::RIGHT.get(camera), field::X_SCALE.get(camera));
    let (up, y_scale) = (field::UP.get(camera), field::Y_SCALE.get(camera));
    let forward = field::FORWARD.get(camera);
    let mut ray = Ray {
        origin: field::ORIGIN.get(camera),
        direction: forward,
    };
    match field::KIND.get(camera) as u32 {
        shaders::TRACE_CAMERA_TUTORIAL => {
            ray.direction = Vec3::new(uv.x, uv.y, x_scale);
            if y_scale == 1.0 {
                ray.direction = ray.direction.normalize();
            }
        }
        shaders::TRACE_CAMERA_PERSPECTIVE => {
            ray.direction =
                (forward + right * (uv.x * x_scale) + up * (uv.y * y_scale)).normalize();
        }
        _ => {
            ray.origin = ray.origin + right * (uv.x * x_scale) + up * (uv.y * y_scale);
        }
    }
    ray
}

/// The origin and direction of pixel (x, y)'s primary ray.
pub fn primary_ray(scene: &Scene, x: u32, y: u32) -> (Vec3, Vec3) {
    // The camera needs no bound, nor maps.
    let block = Block {
        scene,
        bound: None,
        maps: Vec::new(),
    };
    let ray = camera_ray(&block, Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
    (ray.origin, ray.direction)
}

struct March {
    t: f32,
    residual: f32,
    steps: u32,
    termination: Termination,
    object: f32,
    overshoots: u32,
    /// Leaf primitives the march's evaluations evaluated.
    evals: u32,
}

impl March {
    /// Before the first evaluation: out of steps unless a test ends it.
    const NOT_STARTED: Self = Self {
        t: 0.0,
        residual: 0.0,
        steps: 0,
        termination: Termination::OutOfSteps,
        object: -1.0,
        overshoots: 0,
        evals: 0,
    };
}

fn march(block: &Block<'_>, ray: Ray) -> March {
    let scene = block.scene;
    if scene.file.render.tracer == Tracer::Enhanced {
        return march_enhanced(block, ray);
    }
    let render = &scene.file.render;
    let step_scale = scene.step_multiplier();
    let mut t = 0.0f32;
    let mut result = March::NOT_STARTED;
    for i in 0..render.max_steps {
        let sample = map_counting(
            &scene.compiled,
            ray.origin + t * ray.direction,
            &mut result.evals,
        );
        let d = sample.x;
        if i > 0 && result.residual > 0.0 && d < 0.0 {
            result.overshoots += 1;
        }
        result.object = sample.y;
        result.steps = i + 1;
        result.t = t;
        result.residual = d;
        if d < render.hit_epsilon {
            result.termination = Termination::Hit;
            break;
        }
        if t > render.max_distance {
            result.termination = Termination::Miss;
            break;
        }
        t += d * step_scale;
    }
    result
}

/// Enhanced sphere tracing (Keinert et al. 2014), as trace.wgsl's
/// `march_enhanced`: steps of `over_relaxation` times the empty sphere's
/// radius `r = d * step_multiplier`; where a step's spheres stop overlapping
/// (`r_prev + r < step`, signed, so landing inside always fails) the march
/// goes back to the step's origin, takes the plain step `r_prev` and keeps
/// the factor at 1 for the rest of the ray. The failed evaluation counts as
/// a step but is neither hit nor miss. A hit is `d < hit_threshold(t)`.
fn march_enhanced(block: &Block<'_>, ray: Ray) -> March {
    let scene = block.scene;
    let render = &scene.file.render;
    let step_scale = scene.step_multiplier();
    let hit_cone = scene.hit_cone();
    let mut omega = render.over_relaxation;
    let mut t = 0.0f32;
    let (mut origin_t, mut origin_radius, mut step) = (0.0f32, 0.0f32, 0.0f32);
    let mut result = March::NOT_STARTED;
    let mut far = render.max_distance;
    if let Some((centre, radius)) = block.bound {
        let to_origin = ray.origin - centre;
        let a = ray.direction.dot(ray.direction);
        let b = to_origin.dot(ray.direction);
        let closest = (to_origin.dot(to_origin) - b * b / a).max(0.0);
        let half_chord = radius * radius - closest;
        let exit = (half_chord.max(0.0).sqrt() - b) / a;
        if half_chord < 0.0 || exit < 0.0 {
            result.termination = Termination::Miss;
            result.residual = (closest.sqrt() - radius).max(0.0);
            return result;
        }
        t = ((-half_chord.sqrt() - b) / a).max(0.0);
        far = render.max_distance.min(exit);
    }
    for i in 0..render.max_steps {
        let sample = map_counting(
            &scene.compiled,
            ray.origin + t * ray.direction,
            &mut result.evals,
        );
        let d = sample.x;
        result.object = sample.y;
        result.steps = i + 1;
        result.t = t;
        result.residual = d;
        let radius = d * step_scale;
        if omega > 1.0 && i > 0 && origin_radius + radius < step {
            t = origin_t + origin_radius;
            omega = 1.0;
            continue;
        }
        // Past the test above, a step landing inside was a plain one from an
        // origin outside: the field overstated the distance.
        if i > 0 && d < 0.0 {
            result.overshoots += 1;
        }
        if d < render.hit_epsilon.max(hit_cone * t) {
            result.termination = Termination::Hit;
            break;
        }
        if t > far {
            result.termination = Termination::Miss;
            break;
        }
        origin_t = t;
        origin_radius = radius;
        step = radius * omega;
        t += step;
    }
    result
}

/// The hit threshold in force at ray parameter `t`, as trace.wgsl's
/// `hit_threshold`: `hit_epsilon`, or for the enhanced tracer at least the
/// pixel's cone.
fn hit_threshold(scene: &Scene, t: f32) -> f32 {
    let epsilon = scene.file.render.hit_epsilon;
    match scene.file.render.tracer {
        Tracer::Exact => epsilon,
        Tracer::Enhanced => epsilon.max(scene.hit_cone() * t),
    }
}

/// WGSL's `mix`, with its rounding: `a * (1 - t) + b * t`.
fn mix(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    a * (1.0 - t) + b * t
}

/// The world direction `d` in the environment's own frame.
fn environment_frame(block: &Block<'_>, d: Vec3) -> Vec3 {
    let shading = block.shading();
    environment::unrotate(
        d,
        shading_field::ENVIRONMENT_SIN.get(shading),
        shading_field::ENVIRONMENT_COS.get(shading),
    )
}

/// The environment's irradiance over pi at the world normal `n`, from the
/// header's coefficients as the kernel reads them.
fn environment_irradiance(block: &Block<'_>, n: Vec3) -> Vec3 {
    let shading = block.shading();
    let sh = [
        shading_field::ENVIRONMENT_SH0,
        shading_field::ENVIRONMENT_SH1,
        shading_field::ENVIRONMENT_SH2,
        shading_field::ENVIRONMENT_SH3,
        shading_field::ENVIRONMENT_SH4,
        shading_field::ENVIRONMENT_SH5,
        shading_field::ENVIRONMENT_SH6,
        shading_field::ENVIRONMENT_SH7,
        shading_field::ENVIRONMENT_SH8,
    ]
    .map(|field| field.get(shading));
    environment::irradiance(&sh, environment_frame(block, n))
}

fn background_at(block: &Block<'_>, at: Vec2, direction: Vec3) -> Vec3 {
    let shading = block.shading();
    if shading_field::ENVIRONMENT_BACKGROUND.get(shading) == 1.0 {
        if let Some((environment, _)) = block.scene.environment() {
            return environment.radiance(environment_frame(block, direction.normalize()));
        }
    }
    let bottom = shading_field::BACKGROUND.get(shading);
    if shading_field::BACKGROUND_GRADIENT.get(shading) == 1.0 {
        let top = shading_field::BACKGROUND_TOP.get(shading);
        return mix(bottom, top, 1.0 - at.y / block.scene.height() as f32);
    }
    bottom
}

/// (visibility, evaluations) of the shadow ray from `p` along `l` up to `max_t`.
fn shadow_ray(block: &Block<'_>, p: Vec3, l: Vec3, max_t: f32) -> (f32, u32) {
    let scene = block.scene;
    let shading = block.shading();
    let soft = shading_field::SHADOW_MODE.get(shading) as u32 == shaders::TRACE_SHADOWS_SOFT;
    let sharpness = shading_field::SHADOW_SHARPNESS.get(shading);
    let step_scale = scene.step_multiplier();
    let mut visibility = 1.0f32;
    let mut t = shading_field::SHADOW_START.get(shading);
    let mut steps = 0;
    for _ in 0..shading_field::SHADOW_MAX_STEPS.get(shading) as u32 {
        if t >= max_t {
            break;
        }
        let h = distance(&scene.compiled, p + l * t);
        steps += 1;
        if h < scene.file.render.hit_epsilon {
            visibility = 0.0;
            break;
        }
        if soft {
            visibility = visibility.min(sharpness * h / t);
        }
        t += h * step_scale;
    }
    (visibility.clamp(0.0, 1.0), steps)
}

fn ambient_occlusion(block: &Block<'_>, p: Vec3, n: Vec3) -> f32 {
    let shading = block.shading();
    let taps = shading_field::AO_TAPS.get(shading) as u32;
    if taps == 0 {
        return 1.0;
    }
    let radius = shading_field::AO_RADIUS.get(shading);
    let mut occlusion = 0.0f32;
    for i in 0..taps {
        let h = radius * (i + 1) as f32 / taps as f32;
        let d = distance(&block.scene.compiled, p + n * h);
        occlusion += ((h - d) / h).clamp(0.0, 1.0);
    }
    (1.0 - shading_field::AO_STRENGTH.get(shading) * occlusion / taps as f32).clamp(0.0, 1.0)
}

struct Lighting {
    color: Vec3,
    shadow: f32,
    ao: f32,
    shadow_steps: u32,
}

/// `footprint`: how wide the pixel is at `p`, in world units.
fn shade(block: &Block<'_>, p: Vec3, n: Vec3, view: Vec3, object: f32, footprint: f32) -> Lighting {
    let scene = block.scene;
    let material = block.material(object);
    let albedo = crate::texture::albedo(material, &block.maps, p, n, footprint);
    let mut result = Lighting {
        color: albedo,
        shadow: 1.0,
        ao: 1.0,
        shadow_steps: 0,
    };
    let light_count = scene.file.lights_in_use().len();
    match scene.file.shading.model {
        ShadingModel::Flat => {}
        ShadingModel::Normals => result.color = n * 0.5 + 0.5,
        ShadingModel::TutorialDiffuse => {
            let mut light_sum = Vec3::ZERO;
            for i in 0..light_count {
                let light = block.light(i);
                let vector = light_header::POSITION_OR_DIRECTION.get(light);
                let mut direction_to_light = vector;
                if light_header::KIND.get(light) as u32 == shaders::TRACE_LIGHT_POINT {
                    direction_to_light = (p - vector).normalize();
                }
                light_sum += light_header::RADIANCE.get(light) * n.dot(direction_to_light).max(0.0);
            }
            result.color = albedo * light_sum;
        }
        ShadingModel::Lit => {
            let shading = block.shading();
            let shadows =
                shading_field::SHADOW_MODE.get(shading) as u32 != shaders::TRACE_SHADOWS_NONE;
            let directional_reach = shading_field::SHADOW_MAX_DISTANCE.get(shading);
            let specular = crate::texture::specular(material, &block.maps, p, n, footprint);
            let exponent = material_header::EXPONENT.get(material);
            result.ao = ambient_occlusion(block, p, n);
            let mut ambient = shading_field::AMBIENT.get(shading);
            if shading_field::ENVIRONMENT_LIGHT.get(shading) == 1.0 {
                ambient = environment_irradiance(block, n);
            }
            let mut color = ambient * albedo * result.ao;
            let mut visible = 0.0f32;
            for i in 0..light_count {
                let light = block.light(i);
                let vector = light_header::POSITION_OR_DIRECTION.get(light);
                let mut radiance = light_header::RADIANCE.get(light);
                let mut l = -vector;
                let mut reach = directional_reach;
                if light_header::KIND.get(light) as u32 == shaders::TRACE_LIGHT_POINT {
                    let to_light = vector - p;
                    reach = to_light.length();
                    l = to_light / reach;
                    radiance /= reach * reach;
                }
                let n_dot_l = n.dot(l);
                if n_dot_l > 0.0 {
                    let mut visibility = 1.0;
                    if shadows {
                        let (v, steps) = shadow_ray(block, p, l, reach);
                        visibility = v;
                        result.shadow_steps += steps;
                    }
                    visible += visibility;
                    let h = (l - view).normalize();
                    let lobe = specular * n.dot(h).max(0.0).powf(exponent);
                    color += radiance * (visibility * n_dot_l) * (albedo + lobe);
                }
            }
            if shadows && light_count > 0 {
                result.shadow = visible / light_count as f32;
            }
            result.color = color;
        }
    }
    result
}

/// One camera ray through `at` (pixels from the top-left corner), shaded.
fn trace_sample(block: &Block<'_>, at: Vec2) -> PixelSample {
    let scene = block.scene;
    let ray = camera_ray(block, at);
    let m = march(block, ray);
    let mut sample = PixelSample {
        color: Vec4::ZERO,
        steps: m.steps,
        depth: scene.file.render.miss_depth,
        t: m.t,
        normal: Vec3::ZERO,
        position: Vec3::ZERO,
        object: -1.0,
        residual: m.residual,
        termination: m.termination,
        shadow: 0.0,
        ao: 0.0,
        shadow_steps: 0,
        steps_mean: m.steps as f32,
        steps_max: m.steps,
        gradient: 0.0,
        overshoots: m.overshoots,
        epsilon: hit_threshold(scene, m.t),
        cost: m.steps,
        evals: m.evals,
        mattes: [(-1.0, 0.0); MATTE_RANKS],
    };
    if m.termination == Termination::Hit {
        let shading = &scene.file.shading;
        let p = ray.origin + m.t * ray.direction;
        let (differences, spacing) =
            differences(&scene.compiled, p, shading.normal_epsilon, shading.normals);
        let n = differences.normalize();
        sample.gradient = differences.length() / spacing;
        sample.cost += match shading.normals {
            NormalMethod::Central => 6,
            NormalMethod::Tetrahedron => 4,
        };
        let camera = block.camera();
        let mut footprint = camera_header::PIXEL_FOOTPRINT.get(camera);
        if camera_header::KIND.get(camera) as u32 != shaders::TRACE_CAMERA_ORTHOGRAPHIC {
            footprint *= m.t;
        }
        let lighting = shade(block, p, n, ray.direction.normalize(), m.object, footprint);
        let mut color = lighting.color;
        let density = shading_field::FOG_DENSITY.get(block.shading());
        if density > 0.0 {
            color = mix(
                shading_field::FOG_COLOR.get(block.shading()),
                color,
                (-density * (p - ray.origin).length()).exp(),
            );
        }
        sample.color = color.extend(1.0);
        sample.normal = n;
        sample.position = p;
        sample.depth = (m.t * ray.direction).dot(camera_header::FORWARD.get(block.camera()));
        sample.object = m.object;
        sample.mattes[0] = (m.object, 1.0);
        sample.shadow = lighting.shadow;
        sample.ao = lighting.ao;
        sample.shadow_steps = lighting.shadow_steps;
        sample.cost += lighting.shadow_steps;
        if let Some(ao) = &shading.ao {
            sample.cost += ao.taps;
        }
    } else {
        sample.color = background_at(block, at, ray.direction)
            .extend(shading_field::BACKGROUND_ALPHA.get(block.shading()));
    }
    sample
}

/// PCG's output permutation, as trace.wgsl's `hash_u32`.
fn hash_u32(x: u32) -> u32 {
    let state = x.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Sample k of pixel (x, y): its offset from the centre in pixels and its
/// filter weight, as trace.wgsl's `sample_offset`.
fn sample_offset(scene: &Scene, x: u32, y: u32, k: u32) -> (Vec2, f32) {
    let render = &scene.file.render;
    let a = hash_u32(x ^ hash_u32(y ^ hash_u32(k)));
    let b = hash_u32(a);
    let jitter = Vec2::new((a >> 8) as f32, (b >> 8) as f32) * (1.0 / 16_777_216.0);
    let columns = strata_columns(render.spp);
    let rows = render.spp.div_ceil(columns);
    let cell = Vec2::new((k % columns) as f32, (k / columns) as f32);
    let unit = (cell + jitter) / Vec2::new(columns as f32, rows as f32);
    match render.filter {
        Filter::Gaussian => {
            let offset = (unit - 0.5) * 3.0;
            (offset, (-2.0 * offset.dot(offset)).exp())
        }
        Filter::Box => (unit - 0.5, 1.0),
    }
}

/// [`trace_pixel_in`] with the scene's block, for the tests' single pixels.
#[cfg(test)]
fn trace_pixel(scene: &Scene, x: u32, y: u32) -> PixelSample {
    trace_pixel_in(&Block::of(scene), x, y)
}

/// Traces pixel (x, y): the primary ray through its centre, and with
/// `spp` > 1 that many more for the beauty.
fn trace_pixel_in(block: &Block<'_>, x: u32, y: u32) -> PixelSample {
    let scene = block.scene;
    let centre_at = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
    let mut centre = trace_sample(block, centre_at);
    let spp = scene.file.render.spp;
    if spp > 1 {
        let mut color_sum = Vec4::ZERO;
        let mut weight_sum = 0.0f32;
        let mut steps_sum = 0.0f32;
        let mut steps_max = 0;
        let mut mattes = Mattes {
            objects: Vec::new(),
        };
        for k in 0..spp {
            let (offset, weight) = sample_offset(scene, x, y, k);
            let sample = trace_sample(block, centre_at + offset);
            color_sum += weight * sample.color;
            weight_sum += weight;
            steps_sum += sample.steps as f32;
            steps_max = steps_max.max(sample.steps);
            centre.cost += sample.cost;
            if sample.termination == Termination::Hit {
                mattes.add(sample.object, weight);
            }
        }
        centre.mattes = mattes.ranks(weight_sum);
        centre.color = color_sum / weight_sum;
        centre.steps_mean = steps_sum / spp as f32;
        centre.steps_max = steps_max;
    }
    centre
}

/// One row of every channel of a frame: the unit of work a thread takes.
type Row<'a> = Vec<(Aov, Vec<&'a mut [f32]>)>;

fn write_sample(frame_layers: &mut Row<'_>, index: usize, s: &PixelSample) {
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
            Aov::Shadow => &[s.shadow],
            Aov::Ao => &[s.ao],
            Aov::ShadowSteps => &[s.shadow_steps as f32],
            Aov::StepsMean => &[s.steps_mean],
            Aov::StepsMax => &[s.steps_max as f32],
            Aov::Grad => &[s.gradient],
            Aov::Overshoot => &[s.overshoots as f32],
            Aov::Eps => &[s.epsilon],
            Aov::Cost => &[s.cost as f32],
            Aov::Evals => &[s.evals as f32],
            Aov::Cryptomatte => &s.mattes.map(|(o, c)| [o, c]).concat(),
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
///
/// Each row is a task of its own for rayon's work stealing: rows of sky
/// cost a few steps a pixel and rows through geometry hundreds, so fixed
/// bands of rows leave the threads that drew the sky idle.
pub fn render(scene: &Scene, aovs: &AovSet, threads: usize) -> Result<Frame, UserCodeScene> {
    use rayon::prelude::*;
    if eval::has_user_code(&scene.compiled.ir) {
        return Err(UserCodeScene(scene.source.clone()));
    }
    let (width, height) = (scene.width() as usize, scene.height() as usize);
    let mut frame = Frame::zeroed(scene.width(), scene.height(), aovs);
    let block = Block::of(scene);
    let block = &block;

    // Every channel split into rows, then row y of each gathered into one task.
    let mut rows: Vec<Row<'_>> = (0..height).map(|_| Vec::new()).collect();
    for layer in frame.layers.iter_mut() {
        let aov = layer.aov;
        let mut per_channel: Vec<std::slice::ChunksMut<'_, f32>> = layer
            .channels
            .iter_mut()
            .map(|c| c.chunks_mut(width.max(1)))
            .collect();
        for row in rows.iter_mut() {
            let channels = per_channel
                .iter_mut()
                .map(|chunks| chunks.next().expect("one chunk per row"))
                .collect();
            row.push((aov, channels));
        }
    }
    let trace_rows = || {
        rows.into_par_iter()
            .enumerate()
            .for_each(|(y, mut layers)| {
                for x in 0..width {
                    let sample = trace_pixel_in(block, x as u32, y as u32);
                    write_sample(&mut layers, x, &sample);
                }
            });
    };
    if threads == 0 {
        trace_rows();
    } else {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool of a few threads can be made")
            .install(trace_rows);
    }
    crate::cryptomatte::index_to_ids(&mut frame, &scene.compiled.objects);
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit sphere, marched by the tutorial's loop (these tests count
    /// its steps).
    fn sphere_scene(width: u32, height: u32) -> Scene {
        let text = format!(
            "version = 1\n[render]\nwidth = {width}\nheight = {height}\ntracer = \"exact\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
        );
        Scene::parse(&text, "t.toml").unwrap()
    }

    fn with_tracer(scene: &Scene, tracer: Tracer, omega: f32, cone: f32) -> Scene {
        scene
            .clone()
            .with_values(&[
                ("render.tracer", tracer.name().into()),
                ("render.over_relaxation", omega.into()),
                ("render.pixel_cone", cone.into()),
            ])
            .unwrap()
    }

    /// `ray` marched by the exact loop and by the enhanced tracer at omega
    /// 1.6 with no cone.
    fn march_exact_and_relaxed(scene: &Scene, ray: Ray) -> (March, March) {
        let exact = with_tracer(scene, Tracer::Exact, 1.6, 0.0);
        let enhanced = with_tracer(scene, Tracer::Enhanced, 1.6, 0.0);
        (
            march(&Block::of(&exact), ray),
            march(&Block::of(&enhanced), ray),
        )
    }

    /// The half-space y <= -1 seen by rays from the origin.
    fn floor_scene() -> Scene {
        let text = "version = 1\n[render]\nmax_steps = 200\n[object]\ntype = \"plane\"\nnormal = [0.0, 1.0, 0.0]\noffset = 1.0\n";
        Scene::parse(text, "t.toml").unwrap()
    }

    fn ray_down(slope: f32) -> Ray {
        Ray {
            origin: Vec3::ZERO,
            direction: Vec3::new(1.0, -slope, 0.0).normalize(),
        }
    }

    #[test]
    fn over_relaxed_step_through_a_surface_falls_back() {
        // Straight at the sphere: d = 4, a step of 6.4 lands 0.4 behind its
        // far side, the spheres (radii 4 and 0.4) do not overlap, and the
        // march goes back to t = 4, on the surface: one evaluation more than
        // the exact loop, and the same hit.
        let exact = sphere_scene(5, 5);
        let enhanced = with_tracer(&exact, Tracer::Enhanced, 1.6, 0.0);
        let unbounded = Block {
            bound: None,
            ..Block::of(&enhanced)
        };
        let (a, b) = (trace_pixel(&exact, 2, 2), trace_pixel_in(&unbounded, 2, 2));
        assert_eq!((a.steps, b.steps), (2, 3));
        assert_eq!(b.termination, Termination::Hit);
        assert_eq!(b.t, a.t);
        assert!((b.t - 4.0).abs() < 1e-3, "{b:?}");
        assert_eq!(b.overshoots, 0);
    }

    #[test]
    fn fallback_approaching_a_plane_at_an_angle_hits_it_analytically() {
        // Along a ray at 30 degrees to the floor, d falls by half of each
        // plain step: with omega = 1.6 the first relaxed step lands at d =
        // 0.2 d0, 1.6 d0 from a sphere of radius d0: no overlap, so the
        // march falls back and continues with plain steps.
        let scene = floor_scene();
        let slope = 30f32.to_radians().tan();
        let ray = ray_down(slope);
        let sin = 30f32.to_radians().sin();
        let analytic = 1.0 / sin;
        let (exact, enhanced) = march_exact_and_relaxed(&scene, ray);
        assert_eq!(exact.termination, Termination::Hit);
        assert_eq!(enhanced.termination, Termination::Hit);
        assert_eq!(enhanced.steps, exact.steps + 1);
        assert_eq!(enhanced.t, exact.t);
        // The march stops below epsilon, d = sin * (analytic - t).
        assert!(
            (0.0..=0.001 / sin + 1e-5).contains(&(analytic - enhanced.t)),
            "t {} against {analytic}",
            enhanced.t
        );
        assert_eq!(enhanced.overshoots, 0);
    }

    #[test]
    fn grazing_rays_take_fewer_steps_over_relaxed() {
        // At 5 degrees the spheres keep overlapping (omega (1 + sin) < 2),
        // so every step is relaxed, and the hit is still within epsilon.
        let scene = floor_scene();
        let angle = 5f32.to_radians();
        let ray = ray_down(angle.tan());
        let analytic = 1.0 / angle.sin();
        let (exact, enhanced) = march_exact_and_relaxed(&scene, ray);
        eprintln!(
            "5 degrees: {} steps exact, {} relaxed",
            exact.steps, enhanced.steps
        );
        assert_eq!(enhanced.termination, Termination::Hit);
        let error = analytic - enhanced.t;
        assert!(
            (0.0..=0.001 / angle.sin() + 1e-4).contains(&error),
            "t {} against {analytic}",
            enhanced.t
        );
        assert!(
            enhanced.steps * 10 < exact.steps * 7,
            "{} steps relaxed, {} exact",
            enhanced.steps,
            exact.steps
        );
    }

    fn fifty_blend(width: u32, height: u32) -> Scene {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/fifty-blend.toml"
        ))
        .unwrap();
        Scene::parse(&text, "fifty-blend.toml")
            .unwrap()
            .with_values(&[
                ("render.width", width.into()),
                ("render.height", height.into()),
            ])
            .unwrap()
    }

    #[test]
    fn enhanced_without_relaxation_cone_or_bound_is_the_exact_loop() {
        let scene = fifty_blend(24, 16);
        let exact = with_tracer(&scene, Tracer::Exact, 1.6, 1.0);
        let plain = with_tracer(&scene, Tracer::Enhanced, 1.0, 0.0);
        let unbounded = Block {
            bound: None,
            ..Block::of(&plain)
        };
        for (x, y) in (0..16).flat_map(|y| (0..24).map(move |x| (x, y))) {
            assert_eq!(trace_pixel(&exact, x, y), trace_pixel_in(&unbounded, x, y));
        }
    }

    #[test]
    fn the_bound_saves_steps_and_changes_no_hit() {
        // fifty-blend's bound has radius 2.6 and the camera stands 5 away:
        // most rays miss it and evaluate nothing; the others start at it.
        let scene = with_tracer(&fifty_blend(48, 27), Tracer::Enhanced, 1.0, 0.0);
        let bounded = Block::of(&scene);
        assert!(bounded.bound.is_some());
        let unbounded = Block {
            bound: None,
            ..Block::of(&scene)
        };
        let (mut with, mut without, mut hits, mut shaded_apart) = (0, 0, 0, 0);
        for (x, y) in (0..27).flat_map(|y| (0..48).map(move |x| (x, y))) {
            let (a, b) = (
                trace_pixel_in(&bounded, x, y),
                trace_pixel_in(&unbounded, x, y),
            );
            assert_eq!(a.termination, b.termination, "({x}, {y})");
            if a.termination == Termination::Hit {
                // Both stop within hit_epsilon of the surface, from
                // different starts; near the blends' creases the normal
                // estimate at two such points can differ visibly.
                assert!((a.t - b.t).abs() < 1e-3, "({x}, {y}): {a:?} {b:?}");
                hits += 1;
                shaded_apart += usize::from((a.color - b.color).abs().max_element() > 1e-2);
            }
            with += a.steps;
            without += b.steps;
        }
        assert!(
            shaded_apart * 50 <= hits,
            "{shaded_apart} of {hits} hits shaded apart"
        );
        assert!(
            with * 3 < without,
            "{with} steps with the bound, {without} without"
        );
    }

    #[test]
    fn the_pixel_cone_widens_the_hit_threshold_with_t() {
        let scene = sphere_scene(5, 5);
        let enhanced = with_tracer(&scene, Tracer::Enhanced, 1.6, 2.0);
        // 5x5 tutorial camera: cone slope 1 / 5 per unit t, times 2.
        assert_eq!(enhanced.hit_cone(), 0.4);
        assert_eq!(hit_threshold(&enhanced, 1e-3), 0.001);
        assert_eq!(hit_threshold(&enhanced, 4.0), 1.6);
        assert_eq!(hit_threshold(&scene, 4.0), 0.001);
        // The centre ray's relaxed step lands at t = 6.4, d = 0.4, under
        // that point's threshold of 2.56; but the spheres do not overlap, so
        // that is no hit, and the march falls back to t = 4.
        let s = trace_pixel(&enhanced, 2, 2);
        assert_eq!((s.steps, s.termination), (3, Termination::Hit));
        assert_eq!(s.epsilon, hit_threshold(&enhanced, s.t));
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
        assert_eq!(s.depth, crate::scene::DEFAULT_MISS_DEPTH);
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
            let a = normal(&scene.compiled, p, 0.001, NormalMethod::Tetrahedron);
            let b = normal(&scene.compiled, p, 0.001, NormalMethod::Central);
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

    /// Every pixel whose centre ray does not hit holds the AOV table's fill
    /// values, the ones the README lists and the kernel writes.
    #[test]
    fn a_miss_holds_the_tables_fill_values() {
        use crate::film::MissValue;
        let scene = sphere_scene(24, 24);
        let frame = render(&scene, &AovSet::all(), 1).unwrap();
        let termination = frame.channel("termination.Y").unwrap();
        let misses: Vec<usize> = (0..frame.pixel_count())
            .filter(|&pixel| termination[pixel] != Termination::Hit as u8 as f32)
            .collect();
        assert!(!misses.is_empty() && misses.len() < frame.pixel_count());
        for layer in &frame.layers {
            let fill = match layer.aov.spec().miss {
                MissValue::Fill(fill) => fill,
                MissValue::MissDepth => scene.file.render.miss_depth,
                MissValue::Traced | MissValue::Background => continue,
            };
            for (name, channel) in layer.aov.channels().iter().zip(&layer.channels) {
                for &pixel in &misses {
                    assert_eq!(channel[pixel], fill, "{name} at pixel {pixel}");
                }
            }
        }
    }
}
