// Combinators over (distance, object id) pairs, used by the code the scene
// compiler generates; mirrored in src/sdf/scene_ops.rs. On a tie the left operand
// wins, so ids are deterministic.

fn vkm_union(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return select(a, b, b.x < a.x);
}

// min by distance, the lower id on a tie: folding in any order gives what
// vkm_union folding left to right gives, ids growing in tree order.
fn vkm_union_by_id(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return select(a, b, b.x < a.x || (b.x == a.x && b.y < a.y));
}

fn vkm_intersection(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return select(a, b, b.x > a.x);
}

// a minus b: where b carves a, the cut surface is b's.
fn vkm_subtraction(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return select(a, vec2<f32>(-b.x, b.y), -b.x > a.x);
}

fn vkm_xor(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(op_xor(a.x, b.x), select(a.y, b.y, abs(b.x) < abs(a.x)));
}

// Smooth and chamfered blends keep the id of the nearer operand.
fn vkm_nearer(a: vec2<f32>, b: vec2<f32>) -> f32 {
    return select(a.y, b.y, abs(b.x) < abs(a.x));
}

fn vkm_smooth_union(a: vec2<f32>, b: vec2<f32>, k: f32) -> vec2<f32> {
    return vec2<f32>(op_smooth_union(a.x, b.x, k), vkm_nearer(a, b));
}

fn vkm_smooth_intersection(a: vec2<f32>, b: vec2<f32>, k: f32) -> vec2<f32> {
    return vec2<f32>(op_smooth_intersection(a.x, b.x, k), vkm_nearer(a, b));
}

fn vkm_smooth_subtraction(a: vec2<f32>, b: vec2<f32>, k: f32) -> vec2<f32> {
    return vec2<f32>(op_smooth_subtraction(a.x, b.x, k), vkm_nearer(a, b));
}

fn vkm_chamfer_union(a: vec2<f32>, b: vec2<f32>, r: f32) -> vec2<f32> {
    return vec2<f32>(op_chamfer_union(a.x, b.x, r), vkm_nearer(a, b));
}

fn vkm_chamfer_intersection(a: vec2<f32>, b: vec2<f32>, r: f32) -> vec2<f32> {
    return vec2<f32>(op_chamfer_intersection(a.x, b.x, r), vkm_nearer(a, b));
}

fn vkm_chamfer_subtraction(a: vec2<f32>, b: vec2<f32>, r: f32) -> vec2<f32> {
    return vec2<f32>(op_chamfer_subtraction(a.x, b.x, r), vkm_nearer(a, b));
}
