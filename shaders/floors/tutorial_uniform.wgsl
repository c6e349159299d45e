// Floor: tutorial_literal.wgsl with its constants read from a uniform buffer,
// as a kernel that does not bake them in must: one invocation per pixel, the
// normal and the diffuse light after the loop. Its pixels are the seed
// preset's too.
struct Frame {
    size: vec2<u32>,
}

var<immediate> frame: Frame;
@group(0) @binding(0) var image: texture_storage_2d<rgba32float, write>;

// [origin, image plane], [light, 0], [colour, 0], [radius, frequency,
// amplitude, normal offset], [steps, hit epsilon, max distance, 0].
struct Constants {
    camera: vec4<f32>,
    light: vec4<f32>,
    colour: vec4<f32>,
    field: vec4<f32>,
    march: vec4<f32>,
}

@group(0) @binding(5) var<uniform> constants: Constants;

fn map(p: vec3<f32>) -> f32 {
    let f = constants.field;
    let displacement = sin(f.y * p.x) * sin(f.y * p.y) * sin(f.y * p.z) * f.z;
    return length(p) - f.x + displacement;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= frame.size.x || id.y >= frame.size.y) {
        return;
    }
    let size = vec2<f32>(frame.size);
    let uv = vec2<f32>((f32(id.x) + 0.5) / size.x * 2.0 - 1.0, 1.0 - (f32(id.y) + 0.5) / size.y * 2.0);
    let ro = constants.camera.xyz;
    let rd = vec3<f32>(uv, constants.camera.w);
    let steps = u32(constants.march.x);
    let hit_epsilon = constants.march.y;
    let max_distance = constants.march.z;
    var t = 0.0;
    var hit = false;
    for (var i = 0u; i < steps; i += 1u) {
        let d = map(ro + t * rd);
        if (d < hit_epsilon) {
            hit = true;
            break;
        }
        if (t > max_distance) {
            break;
        }
        t += d;
    }
    var colour = vec3<f32>(0.0);
    if (hit) {
        let p = ro + t * rd;
        let e = vec2<f32>(constants.field.w, 0.0);
        let n = normalize(vec3<f32>(
            map(p + e.xyy) - map(p - e.xyy),
            map(p + e.yxy) - map(p - e.yxy),
            map(p + e.yyx) - map(p - e.yyx),
        ));
        let light = constants.light.xyz;
        colour = constants.colour.xyz * max(0.0, dot(n, normalize(p - light)));
    }
    textureStore(image, vec2<i32>(id.xy), vec4<f32>(colour, 1.0));
}
