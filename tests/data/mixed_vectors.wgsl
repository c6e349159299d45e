// Parses, but does not validate: a vec2 added to a vec3, line 3.
fn mixed_sdf(p: vec3<f32>) -> f32 {
    let q = p.xy + p;
    return length(q) - 1.0;
}
