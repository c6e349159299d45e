// A user file with a syntax error on line 4, column 27.
fn broken_sdf(p: vec3<f32>) -> f32 {
    let r = 1.0;
    return length(p) - r +;
}
