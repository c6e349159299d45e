// Parses, but does not validate: a float returned as a vector, line 4.
fn typed_sdf(p: vec3<f32>) -> f32 {
    let d = length(p) - 1.0;
    return vec2<f32>(d, d);
}
