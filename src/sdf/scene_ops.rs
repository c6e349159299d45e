//! The Rust twins of `shaders/lib/scene_ops.wgsl`: the combinators over
//! (distance, object id) pairs that the generated code folds children with.
//! Same names, argument names and operations as the WGSL, so the CPU
//! evaluation picks the same ids on ties; the twin test in `catalogue.rs`
//! holds the two files to each other.

use glam::Vec2;

use super::catalogue::*;

/// The nearer of `a` and `b` (distance, object id): `min` by distance,
/// `a` on a tie.
pub fn vkm_union(a: Vec2, b: Vec2) -> Vec2 {
    if b.x < a.x {
        b
    } else {
        a
    }
}

/// `min` by distance, the lower object id on a tie: the same as folding
/// children left to right with [`vkm_union`] (ids grow in tree order),
/// whatever order they come in, which is what lets a culled union visit
/// its children in any order.
pub fn vkm_union_by_id(a: Vec2, b: Vec2) -> Vec2 {
    if b.x < a.x || (b.x == a.x && b.y < a.y) {
        b
    } else {
        a
    }
}

/// The farther of `a` and `b`: `max` by distance, `a` on a tie.
pub fn vkm_intersection(a: Vec2, b: Vec2) -> Vec2 {
    if b.x > a.x {
        b
    } else {
        a
    }
}

/// a minus b: where b carves a, the cut surface is b's.
pub fn vkm_subtraction(a: Vec2, b: Vec2) -> Vec2 {
    if -b.x > a.x {
        Vec2::new(-b.x, b.y)
    } else {
        a
    }
}

/// Inside exactly one of `a` and `b`; the nearer operand's id.
pub fn vkm_xor(a: Vec2, b: Vec2) -> Vec2 {
    Vec2::new(op_xor(a.x, b.x), vkm_nearer(a, b))
}

/// Smooth and chamfered blends keep the id of the nearer operand.
pub fn vkm_nearer(a: Vec2, b: Vec2) -> f32 {
    if b.x.abs() < a.x.abs() {
        b.y
    } else {
        a.y
    }
}

/// Union blended over radius `k` (the quadratic polynomial smooth minimum).
pub fn vkm_smooth_union(a: Vec2, b: Vec2, k: f32) -> Vec2 {
    Vec2::new(op_smooth_union(a.x, b.x, k), vkm_nearer(a, b))
}

/// Intersection blended over radius `k`.
pub fn vkm_smooth_intersection(a: Vec2, b: Vec2, k: f32) -> Vec2 {
    Vec2::new(op_smooth_intersection(a.x, b.x, k), vkm_nearer(a, b))
}

/// `a` minus `b`, blended over radius `k`.
pub fn vkm_smooth_subtraction(a: Vec2, b: Vec2, k: f32) -> Vec2 {
    Vec2::new(op_smooth_subtraction(a.x, b.x, k), vkm_nearer(a, b))
}

/// Union with a 45° chamfer of size `r` along the seam.
pub fn vkm_chamfer_union(a: Vec2, b: Vec2, r: f32) -> Vec2 {
    Vec2::new(op_chamfer_union(a.x, b.x, r), vkm_nearer(a, b))
}

/// Intersection with a 45° chamfer of size `r`.
pub fn vkm_chamfer_intersection(a: Vec2, b: Vec2, r: f32) -> Vec2 {
    Vec2::new(op_chamfer_intersection(a.x, b.x, r), vkm_nearer(a, b))
}

/// `a` minus `b` with a 45° chamfer of size `r`.
pub fn vkm_chamfer_subtraction(a: Vec2, b: Vec2, r: f32) -> Vec2 {
    Vec2::new(op_chamfer_subtraction(a.x, b.x, r), vkm_nearer(a, b))
}
