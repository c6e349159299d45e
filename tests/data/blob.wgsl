// A user distance function for the tests: the unit sphere, written by hand,
// so it must trace exactly like the built-in sphere.
fn user_sphere(p: vec3<f32>) -> f32 {
    return length(p) - 1.0;
}

// A helper that is not a distance: the signature check must reject it.
fn not_a_distance(p: vec2<f32>) -> f32 {
    return p.x;
}

// Not a number anywhere: the march must still end after max_steps.
fn nan_field(p: vec3<f32>) -> f32 {
    return sqrt(-1.0 - dot(p, p));
}
