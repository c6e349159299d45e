// Floor: the tutorial's displaced stage as an expert writes it for compute:
// every constant a literal, one invocation per pixel, the normal and the
// diffuse light after the loop, the colour stored to an rgba32f image. Its
// pixels are the seed preset's (the bench's tests compare them).
struct Frame {
    size: vec2<u32>,
}

var<immediate> frame: Frame;
@group(0) @binding(0) var image: texture_storage_2d<rgba32float, write>;

fn map(p: vec3<f32>) -> f32 {
    let displacement = sin(5.0 * p.x) * sin(5.0 * p.y) * sin(5.0 * p.z) * 0.25;
    return length(p) - 1.0 + displacement;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= frame.size.x || id.y >= frame.size.y) {
        return;
    }
    let size = vec2<f32>(frame.size);
    let uv = vec2<f32>((f32(id.x) + 0.5) / size.x * 2.0 - 1.0, 1.0 - (f32(id.y) + 0.5) / size.y * 2.0);
    let ro = vec3<f32>(0.0, 0.0, -5.0);
    let rd = vec3<f32>(uv, 1.0);
    var t = 0.0;
    var hit = false;
    for (var i = 0u; i < 32u; i += 1u) {
        let d = map(ro + t * rd);
        if (d < 0.001) {
            hit = true;
            break;
        }
        if (t > 1000.0) {
            break;
        }
        t += d;
    }
    var colour = vec3<f32>(0.0);
    if (hit) {
        let p = ro + t * rd;
        let e = vec2<f32>(0.001, 0.0);
        let n = normalize(vec3<f32>(
            map(p + e.xyy) - map(p - e.xyy),
            map(p + e.yxy) - map(p - e.yxy),
            map(p + e.yyx) - map(p - e.yyx),
        ));
        let light = vec3<f32>(2.0, -5.0, 3.0);
        colour = vec3<f32>(1.0, 0.0, 0.0) * max(0.0, dot(n, normalize(p - light)));
    }
    textureStore(image, vec2<i32>(id.xy), vec4<f32>(colour, 1.0));
}
