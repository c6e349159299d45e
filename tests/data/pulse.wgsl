// A sphere that grows with the animation's time: radius 1 + 0.5 * t, so user
// WGSL can be checked to see `scene_time`.
fn pulse(p: vec3<f32>) -> f32 {
    return length(p) - (1.0 + 0.5 * scene_time);
}
