// Floor: one colour per pixel stored to an rgba32f storage image, as the
// trace kernel stores its beauty. The least a kernel that writes a picture
// can cost.
struct Frame {
    size: vec2<u32>,
}

var<immediate> frame: Frame;
@group(0) @binding(0) var image: texture_storage_2d<rgba32float, write>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= frame.size.x || id.y >= frame.size.y) {
        return;
    }
    let uv = vec2<f32>(id.xy) / vec2<f32>(frame.size);
    textureStore(image, vec2<i32>(id.xy), vec4<f32>(uv, 0.0, 1.0));
}
