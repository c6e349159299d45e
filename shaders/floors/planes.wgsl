// Floor: four vec4 planes per pixel stored to storage buffers, as the trace
// kernel stores its AOVs (the default set writes four planes). One buffer a
// plane: four planes of a 1080p frame pass the 128 MiB one storage binding
// may span on lavapipe.
struct Frame {
    size: vec2<u32>,
}

var<immediate> frame: Frame;
@group(0) @binding(1) var<storage, read_write> plane0: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> plane1: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> plane2: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> plane3: array<vec4<f32>>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= frame.size.x || id.y >= frame.size.y) {
        return;
    }
    let index = id.y * frame.size.x + id.x;
    let uv = vec2<f32>(id.xy) / vec2<f32>(frame.size);
    plane0[index] = vec4<f32>(uv, 0.0, 1.0);
    plane1[index] = vec4<f32>(uv, 1.0, 1.0);
    plane2[index] = vec4<f32>(uv, 2.0, 1.0);
    plane3[index] = vec4<f32>(uv, 3.0, 1.0);
}
