// A user distance function that never returns: its loop's exit condition
// can never hold (fract stays below 1). A GPU would hang on it; lavapipe ends
// an invocation's loops after 65535 iterations in all, which for a 128x128
// tile still takes about a second.
fn spin_sdf(p: vec3<f32>) -> f32 {
    var x = p.x;
    loop {
        x = fract(x * 7.0 + 0.1);
        if (x > 2.0) {
            break;
        }
    }
    return length(p) - 1.0 + x;
}
