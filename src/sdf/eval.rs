//! The CPU evaluation of a lowered tree: the same walk as the WGSL the
//! compiler generates, over the same parameter block, with the catalogue's
//! Rust twins, so CPU and GPU fields agree to float precision.

use glam::{Mat3, Vec2, Vec3, Vec3Swizzles, Vec4Swizzles};

use super::catalogue::*;
use super::compile::{Combine, Ir, ProfileShape, Shape, Shell, Warp};

fn union(a: Vec2, b: Vec2) -> Vec2 {
    if b.x < a.x {
        b
    } else {
        a
    }
}

fn intersection(a: Vec2, b: Vec2) -> Vec2 {
    if b.x > a.x {
        b
    } else {
        a
    }
}

fn subtraction(a: Vec2, b: Vec2) -> Vec2 {
    if -b.x > a.x {
        Vec2::new(-b.x, b.y)
    } else {
        a
    }
}

fn nearer(a: Vec2, b: Vec2) -> f32 {
    if b.x.abs() < a.x.abs() {
        b.y
    } else {
        a.y
    }
}

/// Whether the tree calls user WGSL, which only the GPU can evaluate.
pub fn has_user_code(ir: &Ir) -> bool {
    match ir {
        Ir::Primitive { shape, .. } => matches!(shape, Shape::User(_)),
        Ir::Combine { children, .. } => children.iter().any(has_user_code),
        Ir::Warp { child, .. } | Ir::Shell { child, .. } => has_user_code(child),
    }
}

fn profile(shape: ProfileShape, q: Vec2, a: [f32; 4], b: [f32; 4]) -> f32 {
    match shape {
        ProfileShape::Circle => sd2_circle(q, a[2]),
        ProfileShape::Rect => sd2_box(q, Vec2::new(a[2], a[3])),
        ProfileShape::RoundedRect => sd2_rounded_box(q, Vec2::new(a[2], a[3]), b[0]),
        ProfileShape::Hexagon => sd2_hexagon(q, a[2]),
    }
}

/// (distance, object id) of `ir` at `p`. User WGSL nodes evaluate to +inf:
/// check [`has_user_code`] first.
pub fn eval(ir: &Ir, params: &[[f32; 4]], p: Vec3) -> Vec2 {
    let v3 = |slot: usize| Vec3::new(params[slot][0], params[slot][1], params[slot][2]);
    let w = |slot: usize| params[slot][3];
    match ir {
        Ir::Primitive {
            shape,
            slot,
            object,
        } => {
            let s = *slot;
            let q = || p - v3(s);
            let x = |k: usize| params[s + 1][k];
            let d = match shape {
                Shape::Sphere => sd_sphere(q(), w(s)),
                Shape::Box => sd_box(q(), v3(s + 1)),
                Shape::RoundBox => sd_round_box(q(), v3(s + 1), w(s + 1)),
                Shape::BoxFrame => sd_box_frame(q(), v3(s + 1), w(s + 1)),
                Shape::Torus => sd_torus(q(), x(0), x(1)),
                Shape::CappedTorus => sd_capped_torus(q(), Vec2::new(x(0), x(1)), x(2), x(3)),
                Shape::Link => sd_link(q(), x(0), x(1), x(2)),
                Shape::Cylinder => sd_infinite_cylinder(q(), w(s)),
                Shape::CappedCylinder => sd_capped_cylinder(q(), x(0), x(1)),
                Shape::RoundedCylinder => sd_rounded_cylinder(q(), x(0), x(1), x(2)),
                Shape::Cone => sd_cone(q(), Vec2::new(x(0), x(1)), x(2)),
                Shape::CappedCone => sd_capped_cone(q(), x(0), x(1), x(2)),
                Shape::Capsule => sd_capsule(p, v3(s), v3(s + 1), w(s)),
                Shape::Plane => sd_plane(p, v3(s), w(s)),
                Shape::HexPrism => sd_hex_prism(q(), x(0), x(1)),
                Shape::TriPrism => sd_tri_prism(q(), x(0), x(1)),
                Shape::Octahedron => sd_octahedron(q(), w(s)),
                Shape::Pyramid => sd_pyramid(q(), w(s)),
                Shape::Ellipsoid => sd_ellipsoid(q(), v3(s + 1)),
                Shape::Revolve(shape) => {
                    let a = params[s + 1];
                    let r = dom_revolve(q(), w(s)) - Vec2::new(a[0], a[1]);
                    profile(*shape, r, a, params[s + 2])
                }
                Shape::Extrude(shape) => {
                    let a = params[s + 1];
                    let q = q();
                    let e = profile(*shape, q.xy() - Vec2::new(a[0], a[1]), a, params[s + 2]);
                    op_extrude(q, e, w(s))
                }
                Shape::User(_) => f32::INFINITY,
            };
            Vec2::new(d, *object as f32)
        }
        Ir::Combine { op, slot, children } => {
            let k = params[*slot][0];
            let mut acc = eval(&children[0], params, p);
            for child in &children[1..] {
                let next = eval(child, params, p);
                acc = match op {
                    Combine::Union => union(acc, next),
                    Combine::Intersection => intersection(acc, next),
                    Combine::Subtraction => subtraction(acc, next),
                    Combine::Xor => Vec2::new(op_xor(acc.x, next.x), nearer(acc, next)),
                    Combine::SmoothUnion => {
                        Vec2::new(op_smooth_union(acc.x, next.x, k), nearer(acc, next))
                    }
                    Combine::SmoothIntersection => {
                        Vec2::new(op_smooth_intersection(acc.x, next.x, k), nearer(acc, next))
                    }
                    Combine::SmoothSubtraction => {
                        Vec2::new(op_smooth_subtraction(acc.x, next.x, k), nearer(acc, next))
                    }
                    Combine::ChamferUnion => {
                        Vec2::new(op_chamfer_union(acc.x, next.x, k), nearer(acc, next))
                    }
                    Combine::ChamferIntersection => {
                        Vec2::new(op_chamfer_intersection(acc.x, next.x, k), nearer(acc, next))
                    }
                    Combine::ChamferSubtraction => {
                        Vec2::new(op_chamfer_subtraction(acc.x, next.x, k), nearer(acc, next))
                    }
                };
            }
            acc
        }
        Ir::Warp { op, slot, child } => {
            let s = *slot;
            let a = params[s];
            let point = match op {
                Warp::Translate => p - v3(s),
                Warp::Rotate => dom_rotate(p, Mat3::from_cols(v3(s), v3(s + 1), v3(s + 2))),
                Warp::ScaleUniform => dom_scale(p, a[0]),
                Warp::ScaleAxes => p / v3(s),
                Warp::Repeat => dom_repeat(p, v3(s)),
                Warp::RepeatLimited => dom_repeat_limited(p, v3(s), v3(s + 1)),
                Warp::Mirror => dom_mirror(p, v3(s)),
                Warp::Polar => dom_polar_repeat(p, a[0]),
                Warp::Twist => dom_twist(p, a[0]),
                Warp::Bend => dom_bend(p, a[0]),
                Warp::Elongate => {
                    let e = dom_elongate(p, v3(s));
                    let inner = eval(child, params, e.xyz());
                    return Vec2::new(inner.x + e.w, inner.y);
                }
            };
            let inner = eval(child, params, point);
            match op {
                Warp::ScaleUniform => Vec2::new(inner.x * a[0], inner.y),
                Warp::ScaleAxes => Vec2::new(inner.x * a[3], inner.y),
                _ => inner,
            }
        }
        Ir::Shell { op, slot, child } => {
            let inner = eval(child, params, p);
            let a = params[*slot];
            let d = match op {
                Shell::Round => op_round(inner.x, a[0]),
                Shell::Onion => op_onion(inner.x, a[0]),
                Shell::Sines => inner.x + noise_sines(p, a[0]) * a[1],
                Shell::Fbm => inner.x + noise_fbm(p, a[2] as u32, a[0]) * a[1],
            };
            Vec2::new(d, inner.y)
        }
    }
}
