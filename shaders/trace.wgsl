// The sphere-tracing kernel: one invocation per pixel of a tile. It marches by
// the tutorial's loop exactly (hit test, then miss test, then step) or by
// enhanced sphere tracing (over-relaxed steps, a pixel-cone hit threshold),
// and writes the beauty to a storage image and the AOVs, packed in vec4s, to a
// storage buffer.
// The scene's field, `scene_map(p) -> vec2(distance, object id)`, and its
// parameter block come from the scene compiler (src/sdf/compile.rs) and are
// compiled together with this file and shaders/lib/, after the scene's
// FEATURE_* constants (src/assembly.rs), which let the driver drop the
// code of every feature the scene leaves off. The camera, shading, lights
// and materials in that block are the headers of shaders/interface.wgsl,
// read through the loaders build.rs writes. src/cpu/mod.rs is its Rust
// twin: change both together.

struct Params {
    image_size: vec2<u32>,
    tile_origin: vec2<u32>,
    tile_size: vec2<u32>,
    max_steps: u32,
    hit_epsilon: f32,
    max_distance: f32,
    normal_epsilon: f32,
    // Multiplies every step: the scene's step scale over its Lipschitz bound.
    step_scale: f32,
    // The enhanced tracer's: the over-relaxation factor, and how much its hit
    // threshold grows per unit of t (pixel_cone times the camera's cone slope).
    over_relaxation: f32,
    hit_cone: f32,
    // Which optional AOV groups to write (AOV_GROUP_* bits).
    aov_groups: u32,
    // Seconds into the animation; user WGSL reads it as `scene_time`.
    time: f32,
    // Beauty samples per pixel, on a grid of strata_columns columns.
    spp: u32,
    strata_columns: u32,
    pixel_filter: u32,
    // The depth AOV of a miss.
    miss_depth: f32,
    // The enhanced tracer's bounding sphere (centre, radius); radius <= 0 for
    // none. Outside it no point is within a hit threshold of a surface.
    bound: vec4<f32>,
}

// Shared with Rust through the constants build.rs reflects.
const SHADING_FLAT: u32 = 0u;
const SHADING_NORMALS: u32 = 1u;
const SHADING_TUTORIAL_DIFFUSE: u32 = 2u;
const SHADING_LIT: u32 = 3u;

const NORMALS_TETRAHEDRON: u32 = 0u;
const NORMALS_CENTRAL: u32 = 1u;

const TRACER_EXACT: u32 = 0u;
const TRACER_ENHANCED: u32 = 1u;

const FILTER_BOX: u32 = 0u;
const FILTER_GAUSSIAN: u32 = 1u;

// Codes stored as floats in the headers (shaders/interface.wgsl).
const CAMERA_TUTORIAL: u32 = 0u;
const CAMERA_PERSPECTIVE: u32 = 1u;
const CAMERA_ORTHOGRAPHIC: u32 = 2u;
const LIGHT_POINT: u32 = 0u;
const LIGHT_DIRECTIONAL: u32 = 1u;
const SHADOWS_NONE: u32 = 0u;
const SHADOWS_HARD: u32 = 1u;
const SHADOWS_SOFT: u32 = 2u;
// A material map's projection (src/texture.rs samples by it).
const PROJECTION_TRIPLANAR: u32 = 0u;
const PROJECTION_PLANAR_XY: u32 = 1u;
const PROJECTION_PLANAR_XZ: u32 = 2u;
const PROJECTION_PLANAR_YZ: u32 = 3u;

const TERMINATION_MISS: f32 = 0.0;
const TERMINATION_HIT: f32 = 1.0;
const TERMINATION_OUT_OF_STEPS: f32 = 2.0;

// The AOVs are planes of one vec4 per pixel of the tile, laid out as
// `render::AOV_PLANES`: [steps, termination, t, residual] (always written)
// first, then a plane for each requested group in the order of its bit:
// [N.xyz, depth], [P.xyz, object], [shadow, ao, shadow steps, 0],
// [steps mean, steps max, evals, 0], [gradient, overshoots, epsilon, cost] and
// three planes of Cryptomatte ranks, (object, coverage) pairs by decreasing
// coverage, object -1 for an empty rank. Only requested planes exist, so the
// readback copies nothing unused; neighbouring invocations write neighbouring
// vec4s, and fewer, wider stores are much cheaper on lavapipe, which scatters
// every store lane by lane.
const AOV_PLANES: u32 = 9u;

// The first plane of `group` (an AOV_GROUP_* bit) for this dispatch.
fn aov_plane(group: u32) -> u32 {
    return 1u + countOneBits(params.aov_groups & ~AOV_GROUP_BEAUTY & (group - 1u));
}
const AOV_GROUP_SURFACE: u32 = 1u;
const AOV_GROUP_POSITION: u32 = 2u;
const AOV_GROUP_BEAUTY: u32 = 4u;
const AOV_GROUP_LIGHTING: u32 = 8u;
const AOV_GROUP_SAMPLES: u32 = 16u;
const AOV_GROUP_DIAGNOSTICS: u32 = 32u;
const AOV_GROUP_CRYPTOMATTE: u32 = 64u;

const MATTE_RANKS: u32 = 6u;

// With a deep output (FEATURE_MARCH_LOG), the march of every beauty sample
// follows the AOV_PLANES planes in `aovs`: for each pixel of the tile and
// each sample, MARCH_LOG_HEADER vec4s (the sample's premultiplied colour;
// its filter weight, steps, termination and object) and then its
// evaluations, (t, field value) two to a vec4, room for max_steps of them.
// src/render/mod.rs reads it back into a march::MarchBand.
const MARCH_LOG_HEADER: u32 = 2u;

// Where the sample being traced logs its march.
var<private> march_log_at: u32;

fn march_log_record(index: u32, sample: u32) -> u32 {
    let samples = select(1u, params.spp, FEATURE_SUPERSAMPLING);
    let record = MARCH_LOG_HEADER + (params.max_steps + 1u) / 2u;
    let planes = AOV_PLANES * params.tile_size.x * params.tile_size.y;
    return planes + (index * samples + sample) * record;
}

fn log_march_step(i: u32, t: f32, d: f32) {
    let at = march_log_at + MARCH_LOG_HEADER + i / 2u;
    let lane = (i % 2u) * 2u;
    aovs[at][lane] = t;
    aovs[at][lane + 1u] = d;
}

fn log_march_sample(color: vec4<f32>, weight: f32, m: March, object: f32) {
    aovs[march_log_at] = color;
    aovs[march_log_at + 1u] = vec4<f32>(weight, f32(m.steps), m.termination, object);
}

var<immediate> params: Params;

@group(0) @binding(0) var beauty: texture_storage_2d<rgba32float, write>;
@group(0) @binding(1) var<storage, read_write> aovs: array<vec4<f32>>;

fn map_the_world(p: vec3<f32>) -> f32 {
    return scene_map(p).x;
}

// Central differences (6 evaluations): 2h times the field's gradient, whose
// direction is the normal and whose length is 1 for a true distance.
fn central_differences(p: vec3<f32>) -> vec3<f32> {
    let h = vec3<f32>(params.normal_epsilon, 0.0, 0.0);
    return vec3<f32>(
        map_the_world(p + h.xyy) - map_the_world(p - h.xyy),
        map_the_world(p + h.yxy) - map_the_world(p - h.yxy),
        map_the_world(p + h.yyx) - map_the_world(p - h.yyx),
    );
}

// Quilez's tetrahedron: four evaluations at the corners (+-h, +-h, +-h),
// weighted by their corners: 4h times the gradient.
fn tetrahedron_differences(p: vec3<f32>) -> vec3<f32> {
    let k = vec2<f32>(1.0, -1.0);
    let h = params.normal_epsilon;
    return k.xyy * map_the_world(p + k.xyy * h)
        + k.yyx * map_the_world(p + k.yyx * h)
        + k.yxy * map_the_world(p + k.yxy * h)
        + k.xxx * map_the_world(p + k.xxx * h);
}

struct Ray {
    origin: vec3<f32>,
    direction: vec3<f32>,
}

// The camera ray through `at`, in pixels from the image's top-left corner
// (pixel (x, y)'s centre is (x + 0.5, y + 0.5)).
fn camera_ray(at: vec2<f32>) -> Ray {
    let size = vec2<f32>(params.image_size);
    let uv = vec2<f32>(at.x / size.x * 2.0 - 1.0, 1.0 - at.y / size.y * 2.0);
    // The tutorial camera keeps its own exact arithmetic.
    let camera = scene_camera();
    var ray = Ray(camera.origin, camera.forward);
    switch u32(camera.kind) {
        case CAMERA_TUTORIAL: {
            ray.direction = vec3<f32>(uv, camera.x_scale);
            if (camera.y_scale == 1.0) {
                ray.direction = normalize(ray.direction);
            }
        }
        case CAMERA_PERSPECTIVE: {
            ray.direction = normalize(camera.forward + camera.right * (uv.x * camera.x_scale) + camera.up * (uv.y * camera.y_scale));
        }
        case CAMERA_ORTHOGRAPHIC, default: {
            ray.origin = ray.origin + camera.right * (uv.x * camera.x_scale) + camera.up * (uv.y * camera.y_scale);
        }
    }
    return ray;
}

struct March {
    // The ray parameter and field value of the last evaluation.
    t: f32,
    residual: f32,
    steps: u32,
    termination: f32,
    object: f32,
    // Steps from outside a surface to inside it: the field overstated the
    // distance.
    overshoots: u32,
    // Leaf primitives the march's evaluations evaluated (the scene code
    // counts them in scene_evals).
    evals: u32,
}

fn march(ray: Ray) -> March {
    if (FEATURE_TRACER == TRACER_ENHANCED) {
        return march_enhanced(ray);
    }
    let max_steps = params.max_steps;
    let hit_epsilon = params.hit_epsilon;
    let max_distance = params.max_distance;
    let step_scale = params.step_scale;
    var t = 0.0;
    var result = March(0.0, 0.0, 0u, TERMINATION_OUT_OF_STEPS, -1.0, 0u, 0u);
    scene_evals = 0u;
    for (var i = 0u; i < max_steps; i += 1u) {
        let sample = scene_map(ray.origin + t * ray.direction);
        let d = sample.x;
        if (FEATURE_MARCH_LOG) {
            log_march_step(i, t, d);
        }
        if (i > 0u && result.residual > 0.0 && d < 0.0) {
            result.overshoots += 1u;
        }
        result.object = sample.y;
        result.steps = i + 1u;
        result.t = t;
        result.residual = d;
        if (d < hit_epsilon) {
            result.termination = TERMINATION_HIT;
            break;
        }
        if (t > max_distance) {
            result.termination = TERMINATION_MISS;
            break;
        }
        t += d * step_scale;
    }
    result.evals = scene_evals;
    return result;
}

// Enhanced sphere tracing (Keinert et al. 2014). Steps are over_relaxation
// times the empty sphere's radius r = d * step_scale. Where a step's spheres
// do not overlap (r_prev + r < step), the surface may lie in the gap: the
// march goes back to the step's origin, takes the plain step r_prev, and keeps
// over_relaxation = 1 for the rest of the ray. The field's sign is kept, so a
// step that lands inside (r < 0) always falls back. The point that failed is
// neither a hit nor a miss, but it counts as a step. The hit threshold grows
// with t to the pixel's cone.
fn march_enhanced(ray: Ray) -> March {
    var t = 0.0;
    var result = March(0.0, 0.0, 0u, TERMINATION_OUT_OF_STEPS, -1.0, 0u, 0u);
    scene_evals = 0u;
    let max_steps = params.max_steps;
    let hit_epsilon = params.hit_epsilon;
    let hit_cone = params.hit_cone;
    let max_distance = params.max_distance;
    let step_scale = params.step_scale;
    var omega = params.over_relaxation;
    // Only the stretch of the ray inside the bounding sphere is marched; a
    // ray that misses it evaluates nothing, and its residual is its gap to
    // the sphere, a lower bound on its distance to any surface.
    var far = max_distance;
    let bound = params.bound;
    if (bound.w > 0.0) {
        let to_origin = ray.origin - bound.xyz;
        let a = dot(ray.direction, ray.direction);
        let b = dot(to_origin, ray.direction);
        let closest = max(dot(to_origin, to_origin) - b * b / a, 0.0);
        let half_chord = bound.w * bound.w - closest;
        let exit = (sqrt(max(half_chord, 0.0)) - b) / a;
        if (half_chord < 0.0 || exit < 0.0) {
            result.termination = TERMINATION_MISS;
            result.residual = max(sqrt(closest) - bound.w, 0.0);
            return result;
        }
        t = max((-sqrt(half_chord) - b) / a, 0.0);
        far = min(max_distance, exit);
    }
    // Where the last step began, its sphere's radius, and its length.
    var origin_t = 0.0;
    var origin_radius = 0.0;
    var step = 0.0;
    for (var i = 0u; i < max_steps; i += 1u) {
        let sample = scene_map(ray.origin + t * ray.direction);
        let d = sample.x;
        if (FEATURE_MARCH_LOG) {
            log_march_step(i, t, d);
        }
        result.object = sample.y;
        result.steps = i + 1u;
        result.t = t;
        result.residual = d;
        let radius = d * step_scale;
        if (omega > 1.0 && i > 0u && origin_radius + radius < step) {
            t = origin_t + origin_radius;
            omega = 1.0;
            continue;
        }
        // Past the test above, a step landing inside was a plain one, from an
        // origin outside: the field overstated the distance.
        if (i > 0u && d < 0.0) {
            result.overshoots += 1u;
        }
        if (d < max(hit_epsilon, hit_cone * t)) {
            result.termination = TERMINATION_HIT;
            break;
        }
        if (t > far) {
            result.termination = TERMINATION_MISS;
            break;
        }
        origin_t = t;
        origin_radius = radius;
        step = radius * omega;
        t += step;
    }
    result.evals = scene_evals;
    return result;
}

// The hit threshold in force at ray parameter t.
fn hit_threshold(t: f32) -> f32 {
    if (FEATURE_TRACER == TRACER_ENHANCED) {
        return max(params.hit_epsilon, params.hit_cone * t);
    }
    return params.hit_epsilon;
}

@group(0) @binding(6) var environment: texture_2d<f32>;

// f32's nearest to pi, as Rust's std::f32::consts::PI.
const ENVIRONMENT_PI: f32 = 3.14159265358979;

// The world direction `d` in the environment's own frame: turned back by
// its rotation about +y.
fn environment_frame(d: vec3<f32>) -> vec3<f32> {
    let s = scene_shading();
    return vec3<f32>(s.environment_cos * d.x - s.environment_sin * d.z, d.y, s.environment_sin * d.x + s.environment_cos * d.z);
}

// The environment's radiance along the unit direction `d`: u = 0.5 +
// atan2(d.x, -d.z) / 2 pi, v = acos(d.y) / pi, bilinear between texel
// centres, wrapping in u and clamped in v (src/environment.rs does the same).
fn environment_at(world: vec3<f32>) -> vec3<f32> {
    let d = environment_frame(world);
    let size = textureDimensions(environment);
    let w = f32(size.x);
    let h = f32(size.y);
    let u = 0.5 + atan2(d.x, -d.z) / (2.0 * ENVIRONMENT_PI);
    let v = acos(clamp(d.y, -1.0, 1.0)) / ENVIRONMENT_PI;
    let s = u * w - 0.5;
    let t = min(max(v * h - 0.5, 0.0), h - 1.0);
    let s0 = floor(s);
    let t0 = floor(t);
    let fs = s - s0;
    let ft = t - t0;
    let wi = i32(size.x);
    let x0 = ((i32(s0) % wi) + wi) % wi;
    let x1 = ((i32(s0 + 1.0) % wi) + wi) % wi;
    let y0 = min(i32(t0), i32(size.y) - 1);
    let y1 = min(y0 + 1, i32(size.y) - 1);
    let a = textureLoad(environment, vec2<i32>(x0, y0), 0).xyz;
    let b = textureLoad(environment, vec2<i32>(x1, y0), 0).xyz;
    let c = textureLoad(environment, vec2<i32>(x0, y1), 0).xyz;
    let e = textureLoad(environment, vec2<i32>(x1, y1), 0).xyz;
    let top = a + (b - a) * fs;
    let bottom = c + (e - c) * fs;
    return top + (bottom - top) * ft;
}

// The environment's irradiance over pi at the unit normal (world).
fn environment_irradiance(world: vec3<f32>) -> vec3<f32> {
    let n = environment_frame(world);
    let s = scene_shading();
    let e = vec3<f32>(0.0)
        + s.environment_sh0 * 0.282095
        + s.environment_sh1 * (0.488603 * n.y)
        + s.environment_sh2 * (0.488603 * n.z)
        + s.environment_sh3 * (0.488603 * n.x)
        + s.environment_sh4 * (1.092548 * n.x * n.y)
        + s.environment_sh5 * (1.092548 * n.y * n.z)
        + s.environment_sh6 * (0.315392 * (3.0 * n.z * n.z - 1.0))
        + s.environment_sh7 * (1.092548 * n.x * n.z)
        + s.environment_sh8 * (0.546274 * (n.x * n.x - n.y * n.y))
    ;
    return max(e, vec3<f32>(0.0));
}

// The miss colour at `at` along `direction`: the environment, or flat, or a
// vertical gradient from the bottom row to the top.
fn background_at(at: vec2<f32>, direction: vec3<f32>) -> vec3<f32> {
    let shading = scene_shading();
    if (shading.environment_background == 1.0) {
        return environment_at(normalize(direction));
    }
    if (shading.background_gradient == 1.0) {
        return mix(shading.background, shading.background_top, 1.0 - at.y / f32(params.image_size.y));
    }
    return shading.background;
}

// Marches from `p` towards a light up to `max_t`: (visibility, evaluations).
// Hard shadows are 0 or 1; soft ones keep Quilez's min(k * h / t) penumbra.
fn shadow_ray(p: vec3<f32>, l: vec3<f32>, max_t: f32) -> vec2<f32> {
    let shading = scene_shading();
    let soft = u32(shading.shadow_mode) == SHADOWS_SOFT;
    let hit_epsilon = params.hit_epsilon;
    let step_scale = params.step_scale;
    var visibility = 1.0;
    var t = shading.shadow_start;
    var steps = 0u;
    for (var i = 0u; i < u32(shading.shadow_max_steps); i += 1u) {
        if (t >= max_t) {
            break;
        }
        let h = map_the_world(p + l * t);
        steps += 1u;
        if (h < hit_epsilon) {
            visibility = 0.0;
            break;
        }
        if (soft) {
            visibility = min(visibility, shading.shadow_sharpness * h / t);
        }
        t += h * step_scale;
    }
    return vec2<f32>(clamp(visibility, 0.0, 1.0), f32(steps));
}

// Taps evenly spaced along the normal up to the radius; each tap the field
// says is closer to a surface than its height occludes.
fn ambient_occlusion(p: vec3<f32>, n: vec3<f32>) -> f32 {
    let shading = scene_shading();
    let taps = u32(shading.ao_taps);
    var occlusion = 0.0;
    for (var i = 0u; i < taps; i += 1u) {
        let h = shading.ao_radius * f32(i + 1u) / f32(taps);
        let d = map_the_world(p + n * h);
        occlusion += clamp((h - d) / h, 0.0, 1.0);
    }
    return clamp(1.0 - shading.ao_strength * occlusion / f32(taps), 0.0, 1.0);
}

struct Lighting {
    color: vec3<f32>,
    shadow: f32,
    ao: f32,
    shadow_steps: f32,
}

// `footprint`: how wide the pixel is at p, in world units.
fn shade(p: vec3<f32>, n: vec3<f32>, view: vec3<f32>, object: f32, footprint: f32) -> Lighting {
    let material = scene_material(u32(object));
    // The material's colour, or its map's at p (the scene's code).
    let albedo = scene_albedo(material, p, n, footprint);
    var result = Lighting(albedo, 1.0, 1.0, 0.0);
    switch FEATURE_SHADING {
        case SHADING_NORMALS: {
            result.color = n * 0.5 + 0.5;
        }
        case SHADING_TUTORIAL_DIFFUSE: {
            var light_sum = vec3<f32>(0.0);
            for (var i = 0u; i < SCENE_LIGHT_COUNT; i += 1u) {
                let light = scene_light(i);
                var direction_to_light = light.position_or_direction;
                if (u32(light.kind) == LIGHT_POINT) {
                    direction_to_light = normalize(p - light.position_or_direction);
                }
                light_sum += light.radiance * max(0.0, dot(n, direction_to_light));
            }
            result.color = albedo * light_sum;
        }
        case SHADING_LIT: {
            let specular = scene_specular(material, p, n, footprint);
            let exponent = material.exponent;
            let shading = scene_shading();
            let directional_reach = shading.shadow_max_distance;
            if (FEATURE_AO) {
                result.ao = ambient_occlusion(p, n);
            }
            var ambient = shading.ambient;
            if (shading.environment_light == 1.0) {
                ambient = environment_irradiance(n);
            }
            var color = ambient * albedo * result.ao;
            var visible = 0.0;
            for (var i = 0u; i < SCENE_LIGHT_COUNT; i += 1u) {
                let light = scene_light(i);
                var radiance = light.radiance;
                var l = -light.position_or_direction;
                var reach = directional_reach;
                if (u32(light.kind) == LIGHT_POINT) {
                    let to_light = light.position_or_direction - p;
                    reach = length(to_light);
                    l = to_light / reach;
                    radiance = radiance / (reach * reach);
                }
                let n_dot_l = dot(n, l);
                if (n_dot_l > 0.0) {
                    var visibility = 1.0;
                    if (FEATURE_SHADOWS) {
                        let shadow = shadow_ray(p, l, reach);
                        visibility = shadow.x;
                        result.shadow_steps += shadow.y;
                    }
                    visible += visibility;
                    let h = normalize(l - view);
                    let lobe = specular * pow(max(dot(n, h), 0.0), exponent);
                    color += radiance * (visibility * n_dot_l) * (albedo + lobe);
                }
            }
            if (FEATURE_SHADOWS && SCENE_LIGHT_COUNT > 0u) {
                result.shadow = visible / f32(SCENE_LIGHT_COUNT);
            }
            result.color = color;
        }
        default: {}
    }
    return result;
}

struct Sample {
    color: vec4<f32>,
    normal: vec3<f32>,
    depth: f32,
    position: vec3<f32>,
    object: f32,
    march: March,
    lighting: Lighting,
    // Length of the field's gradient at the hit.
    gradient: f32,
    // SDF evaluations: march, normal, shadow rays and occlusion taps.
    cost: u32,
}

fn trace_sample(at: vec2<f32>) -> Sample {
    let ray = camera_ray(at);
    let m = march(ray);
    var result = Sample(
        vec4<f32>(0.0),
        vec3<f32>(0.0),
        params.miss_depth,
        vec3<f32>(0.0),
        -1.0,
        m,
        Lighting(vec3<f32>(0.0), 0.0, 0.0, 0.0),
        0.0,
        m.steps,
    );
    if (m.termination == TERMINATION_HIT) {
        let p = ray.origin + m.t * ray.direction;
        var differences: vec3<f32>;
        var spacing: f32;
        if (FEATURE_NORMALS == NORMALS_CENTRAL) {
            differences = central_differences(p);
            spacing = 2.0 * params.normal_epsilon;
            result.cost += 6u;
        } else {
            differences = tetrahedron_differences(p);
            spacing = 4.0 * params.normal_epsilon;
            result.cost += 4u;
        }
        let n = normalize(differences);
        result.gradient = length(differences) / spacing;
        let camera = scene_camera();
        var footprint = camera.pixel_footprint;
        if (u32(camera.kind) != CAMERA_ORTHOGRAPHIC) {
            footprint *= m.t;
        }
        result.lighting = shade(p, n, normalize(ray.direction), m.object, footprint);
        result.cost += u32(result.lighting.shadow_steps);
        let shading = scene_shading();
        if (FEATURE_AO) {
            result.cost += u32(shading.ao_taps);
        }
        var color = result.lighting.color;
        if (FEATURE_FOG) {
            color = mix(shading.fog_color, color, exp(-shading.fog_density * length(p - ray.origin)));
        }
        result.color = vec4<f32>(color, 1.0);
        result.normal = n;
        result.position = p;
        // Along the view axis (+z for the tutorial camera, so t * rd.z).
        result.depth = dot(m.t * ray.direction, scene_camera().forward);
        result.object = m.object;
    } else {
        // Premultiplied: a transparent background is RGB 0, A 0.
        result.color = vec4<f32>(background_at(at, ray.direction), scene_shading().background_alpha);
    }
    return result;
}

// PCG's output permutation (Jarzynski and Olano, "Hash Functions for GPU
// Rendering", 2020); the same bits on every device and in src/cpu/mod.rs.
fn hash_u32(x: u32) -> u32 {
    let state = x * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// Sample k's offset from the pixel's centre, in pixels, and its filter
// weight: a jittered position in stratum k of a grid over the footprint.
fn sample_offset(pixel: vec2<u32>, k: u32) -> vec3<f32> {
    let a = hash_u32(pixel.x ^ hash_u32(pixel.y ^ hash_u32(k)));
    let b = hash_u32(a);
    let jitter = vec2<f32>(f32(a >> 8u), f32(b >> 8u)) * (1.0 / 16777216.0);
    let columns = params.strata_columns;
    let rows = (params.spp + columns - 1u) / columns;
    let cell = vec2<f32>(f32(k % columns), f32(k / columns));
    let unit = (cell + jitter) / vec2<f32>(f32(columns), f32(rows));
    if (params.pixel_filter == FILTER_GAUSSIAN) {
        // Three pixels wide: +-3 standard deviations of 0.5 pixel.
        let offset = (unit - 0.5) * 3.0;
        return vec3<f32>(offset, exp(-2.0 * dot(offset, offset)));
    }
    return vec3<f32>(unit - 0.5, 1.0);
}

@compute @workgroup_size(8, 8, 1)
fn trace(@builtin(global_invocation_id) invocation: vec3<u32>) {
    scene_time = params.time;
    scene_load_fields();
    let id = invocation.xy;
    if (id.x >= params.tile_size.x || id.y >= params.tile_size.y) {
        return;
    }
    let pixel = params.tile_origin + id;
    let centre_at = vec2<f32>(f32(pixel.x) + 0.5, f32(pixel.y) + 0.5);

    // The primary ray through the centre describes every AOV but the beauty;
    // with supersampling the beauty comes from spp more rays. The centre's
    // march goes to sample 0's record, which sample 0 then writes over.
    let index = id.y * params.tile_size.x + id.x;
    if (FEATURE_MARCH_LOG) {
        march_log_at = march_log_record(index, 0u);
    }
    let centre = trace_sample(centre_at);
    if (FEATURE_MARCH_LOG && !FEATURE_SUPERSAMPLING) {
        log_march_sample(centre.color, 1.0, centre.march, centre.object);
    }
    var color = centre.color;
    var steps_mean = f32(centre.march.steps);
    var steps_max = steps_mean;
    var cost = centre.cost;
    // Cryptomatte: the objects the samples hit and their filter weights.
    var matte_objects: array<f32, MATTE_RANKS>;
    var matte_weights: array<f32, MATTE_RANKS>;
    var mattes = 0u;
    if (centre.march.termination == TERMINATION_HIT) {
        matte_objects[0] = centre.object;
        matte_weights[0] = 1.0;
        mattes = 1u;
    }
    if (FEATURE_SUPERSAMPLING) {
        mattes = 0u;
        var color_sum = vec4<f32>(0.0);
        var weight_sum = 0.0;
        var steps_sum = 0.0;
        steps_max = 0.0;
        for (var k = 0u; k < params.spp; k += 1u) {
            let offset = sample_offset(pixel, k);
            if (FEATURE_MARCH_LOG) {
                march_log_at = march_log_record(index, k);
            }
            let s = trace_sample(centre_at + offset.xy);
            if (FEATURE_MARCH_LOG) {
                log_march_sample(s.color, offset.z, s.march, s.object);
            }
            color_sum += offset.z * s.color;
            weight_sum += offset.z;
            steps_sum += f32(s.march.steps);
            steps_max = max(steps_max, f32(s.march.steps));
            cost += s.cost;
            if (s.march.termination == TERMINATION_HIT) {
                var found = false;
                for (var j = 0u; j < mattes; j += 1u) {
                    if (matte_objects[j] == s.object) {
                        matte_weights[j] += offset.z;
                        found = true;
                        break;
                    }
                }
                // Past six objects in one pixel the rest are dropped.
                if (!found && mattes < MATTE_RANKS) {
                    matte_objects[mattes] = s.object;
                    matte_weights[mattes] = offset.z;
                    mattes += 1u;
                }
            }
        }
        color = color_sum / weight_sum;
        // Ranks by decreasing coverage; ties keep the order first seen.
        for (var i = 0u; i < mattes; i += 1u) {
            var best = i;
            for (var j = i + 1u; j < mattes; j += 1u) {
                if (matte_weights[j] > matte_weights[best]) {
                    best = j;
                }
            }
            let object = matte_objects[best];
            let weight = matte_weights[best];
            matte_objects[best] = matte_objects[i];
            matte_weights[best] = matte_weights[i];
            matte_objects[i] = object;
            matte_weights[i] = weight / weight_sum;
        }
        steps_mean = steps_sum / f32(params.spp);
    }

    if ((params.aov_groups & AOV_GROUP_BEAUTY) != 0u) {
        textureStore(beauty, vec2<i32>(id), color);
    }
    let plane_size = params.tile_size.x * params.tile_size.y;
    let m = centre.march;
    aovs[index] = vec4<f32>(f32(m.steps), m.termination, m.t, m.residual);
    if ((params.aov_groups & AOV_GROUP_SURFACE) != 0u) {
        aovs[aov_plane(AOV_GROUP_SURFACE) * plane_size + index] = vec4<f32>(centre.normal, centre.depth);
    }
    if ((params.aov_groups & AOV_GROUP_POSITION) != 0u) {
        aovs[aov_plane(AOV_GROUP_POSITION) * plane_size + index] = vec4<f32>(centre.position, centre.object);
    }
    if ((params.aov_groups & AOV_GROUP_LIGHTING) != 0u) {
        let l = centre.lighting;
        aovs[aov_plane(AOV_GROUP_LIGHTING) * plane_size + index] = vec4<f32>(l.shadow, l.ao, l.shadow_steps, 0.0);
    }
    if ((params.aov_groups & AOV_GROUP_DIAGNOSTICS) != 0u) {
        aovs[aov_plane(AOV_GROUP_DIAGNOSTICS) * plane_size + index] = vec4<f32>(centre.gradient, f32(m.overshoots), hit_threshold(m.t), f32(cost));
    }
    if ((params.aov_groups & AOV_GROUP_CRYPTOMATTE) != 0u) {
        for (var i = mattes; i < MATTE_RANKS; i += 1u) {
            matte_objects[i] = -1.0;
        }
        for (var r = 0u; r < 3u; r += 1u) {
            aovs[(aov_plane(AOV_GROUP_CRYPTOMATTE) + r) * plane_size + index] = vec4<f32>(
                matte_objects[2u * r],
                matte_weights[2u * r],
                matte_objects[2u * r + 1u],
                matte_weights[2u * r + 1u],
            );
        }
    }
    if ((params.aov_groups & AOV_GROUP_SAMPLES) != 0u) {
        aovs[aov_plane(AOV_GROUP_SAMPLES) * plane_size + index] = vec4<f32>(steps_mean, steps_max, f32(m.evals), 0.0);
    }
}
