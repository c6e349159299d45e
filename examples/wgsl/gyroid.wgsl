// A gyroid surface thickened into a shell: sin(x)cos(y) + sin(y)cos(z) +
// sin(z)cos(x) = 0, scaled to cells of about 1.25 units. Any WGSL function
// fn NAME(p: vec3<f32>) -> f32 can be used, and may call vkmarch's library
// (sd_*, op_*, dom_*, noise_*).
fn gyroid_shell(p: vec3<f32>) -> f32 {
    let scale = 5.0;
    let q = p * scale;
    let g = dot(sin(q), cos(q.yzx));
    return op_onion(g / scale, 0.03);
}
