// The sphere-tracing kernel: one invocation per pixel of a tile. It follows the
// tutorial's loop exactly (hit test, then miss test, then step) and writes the
// beauty to a storage image and the AOVs, packed in vec4s, to a storage buffer.
// The scene's field, `scene_map(p) -> vec2(distance, object id)`, and its
// parameter block come from the scene compiler (src/sdf/compile.rs) and are
// compiled together with this file and shaders/lib/.

struct Params {
    image_size: vec2<u32>,
    tile_origin: vec2<u32>,
    tile_size: vec2<u32>,
    max_steps: u32,
    shading_model: u32,
    background: vec3<f32>,
    hit_epsilon: f32,
    max_distance: f32,
    normal_epsilon: f32,
    // Multiplies every step: the scene's step scale over its Lipschitz bound.
    step_scale: f32,
    // Which optional AOV groups to write (AOV_GROUP_* bits).
    aov_groups: u32,
    normal_method: u32,
    // Seconds into the animation; user WGSL reads it as `scene_time`.
    time: f32,
}

// Shared with Rust through the constants build.rs reflects.
const SHADING_FLAT: u32 = 0u;
const SHADING_NORMALS: u32 = 1u;
const SHADING_TUTORIAL_DIFFUSE: u32 = 2u;

const NORMALS_TETRAHEDRON: u32 = 0u;
const NORMALS_CENTRAL: u32 = 1u;

const CAMERA_TUTORIAL: u32 = 0u;
const CAMERA_PERSPECTIVE: u32 = 1u;

const TERMINATION_MISS: f32 = 0.0;
const TERMINATION_HIT: f32 = 1.0;
const TERMINATION_OUT_OF_STEPS: f32 = 2.0;

// Each pixel owns AOV_VEC4S consecutive vec4s, laid out as `render::AOV_LAYOUT`:
// [steps, termination, t, residual] (always written), then the optional groups
// [N.xyz, depth] and [P.xyz, object]. Fewer, wider stores are much cheaper on
// lavapipe, which scatters every store lane by lane.
const AOV_VEC4S: u32 = 3u;
const AOV_GROUP_SURFACE: u32 = 1u;
const AOV_GROUP_POSITION: u32 = 2u;
const AOV_GROUP_BEAUTY: u32 = 4u;

var<immediate> params: Params;

@group(0) @binding(0) var beauty: texture_storage_2d<rgba32float, write>;
@group(0) @binding(1) var<storage, read_write> aovs: array<vec4<f32>>;

fn map_the_world(p: vec3<f32>) -> f32 {
    return scene_map(p).x;
}

fn central_difference_normal(p: vec3<f32>) -> vec3<f32> {
    let h = vec3<f32>(params.normal_epsilon, 0.0, 0.0);
    let gradient = vec3<f32>(
        map_the_world(p + h.xyy) - map_the_world(p - h.xyy),
        map_the_world(p + h.yxy) - map_the_world(p - h.yxy),
        map_the_world(p + h.yyx) - map_the_world(p - h.yyx),
    );
    return normalize(gradient);
}

// Quilez's tetrahedron: four evaluations at the corners (+-h, +-h, +-h).
fn tetrahedron_normal(p: vec3<f32>) -> vec3<f32> {
    let k = vec2<f32>(1.0, -1.0);
    let h = params.normal_epsilon;
    let gradient = k.xyy * map_the_world(p + k.xyy * h)
        + k.yyx * map_the_world(p + k.yyx * h)
        + k.yxy * map_the_world(p + k.yxy * h)
        + k.xxx * map_the_world(p + k.xxx * h);
    return normalize(gradient);
}

fn shade(p: vec3<f32>, n: vec3<f32>, object: f32) -> vec3<f32> {
    let albedo = scene_params[SCENE_COLORS + u32(object)].xyz;
    switch params.shading_model {
        case SHADING_NORMALS: {
            return n * 0.5 + 0.5;
        }
        case SHADING_TUTORIAL_DIFFUSE: {
            var intensity = 0.0;
            for (var i = 0u; i < SCENE_LIGHT_COUNT; i += 1u) {
                let light = scene_params[SCENE_LIGHTS + i];
                let direction_to_light = normalize(p - light.xyz);
                intensity += light.w * max(0.0, dot(n, direction_to_light));
            }
            return albedo * intensity;
        }
        default: {
            return albedo;
        }
    }
}

@compute @workgroup_size(8, 8, 1)
fn trace(@builtin(global_invocation_id) invocation: vec3<u32>) {
    scene_time = params.time;
    let id = invocation.xy;
    if (id.x >= params.tile_size.x || id.y >= params.tile_size.y) {
        return;
    }
    let pixel = params.tile_origin + id;
    let size = vec2<f32>(params.image_size);
    let uv = vec2<f32>(
        (f32(pixel.x) + 0.5) / size.x * 2.0 - 1.0,
        1.0 - (f32(pixel.y) + 0.5) / size.y * 2.0,
    );
    // The camera's slots: [origin, kind], [right, x scale], [up, y scale],
    // [forward, 0]; the tutorial camera keeps its own exact arithmetic.
    let camera = scene_params[SCENE_CAMERA];
    let right = scene_params[SCENE_CAMERA + 1u];
    let up = scene_params[SCENE_CAMERA + 2u];
    let forward = scene_params[SCENE_CAMERA + 3u].xyz;
    var ro = camera.xyz;
    var rd = forward;
    switch u32(camera.w) {
        case CAMERA_TUTORIAL: {
            rd = vec3<f32>(uv, right.w);
            if (up.w == 1.0) {
                rd = normalize(rd);
            }
        }
        case CAMERA_PERSPECTIVE: {
            rd = normalize(forward + right.xyz * (uv.x * right.w) + up.xyz * (uv.y * up.w));
        }
        default: {
            ro = ro + right.xyz * (uv.x * right.w) + up.xyz * (uv.y * up.w);
        }
    }

    var t = 0.0;
    var t_last = 0.0;
    var residual = 0.0;
    var steps = 0u;
    var termination = TERMINATION_OUT_OF_STEPS;
    var last_object = -1.0;
    for (var i = 0u; i < params.max_steps; i += 1u) {
        let sample = scene_map(ro + t * rd);
        let d = sample.x;
        last_object = sample.y;
        steps = i + 1u;
        t_last = t;
        residual = d;
        if (d < params.hit_epsilon) {
            termination = TERMINATION_HIT;
            break;
        }
        if (t > params.max_distance) {
            termination = TERMINATION_MISS;
            break;
        }
        t += d * params.step_scale;
    }

    let local = id.y * params.tile_size.x + id.x;
    var color = vec4<f32>(params.background, 0.0);
    var normal = vec3<f32>(0.0);
    var position = vec3<f32>(0.0);
    var depth = bitcast<f32>(0x7f800000u);
    var object = -1.0;
    if (termination == TERMINATION_HIT) {
        position = ro + t_last * rd;
        if (params.normal_method == NORMALS_CENTRAL) {
            normal = central_difference_normal(position);
        } else {
            normal = tetrahedron_normal(position);
        }
        color = vec4<f32>(shade(position, normal, last_object), 1.0);
        // Along the view axis (+z for the tutorial camera, so t * rd.z).
        depth = dot(t_last * rd, forward);
        object = last_object;
    }
    if ((params.aov_groups & AOV_GROUP_BEAUTY) != 0u) {
        textureStore(beauty, vec2<i32>(id), color);
    }
    let base = local * AOV_VEC4S;
    aovs[base] = vec4<f32>(f32(steps), termination, t_last, residual);
    if ((params.aov_groups & AOV_GROUP_SURFACE) != 0u) {
        aovs[base + 1u] = vec4<f32>(normal, depth);
    }
    if ((params.aov_groups & AOV_GROUP_POSITION) != 0u) {
        aovs[base + 2u] = vec4<f32>(position, object);
    }
}
