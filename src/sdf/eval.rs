//! The CPU evaluation of a lowered tree: the same walk as the WGSL the
//! compiler generates, over the same parameter block and scene data, with
//! the catalogue's Rust twins, so CPU and GPU fields agree to float
//! precision, and count the same leaf evaluations.

use glam::{Mat3, Vec2, Vec3, Vec3Swizzles, Vec4Swizzles};

use super::catalogue::*;
use super::compile::{Ir, Shape, Shell, Warp};
use super::cull;
use super::heightfield::heightfield;
use super::scene_ops::vkm_union_by_id;
use super::shapes::{Args, Frame};

/// What a tree's field reads: the parameter block and the scene-data
/// image's texels.
#[derive(Clone, Copy)]
pub struct Field<'a> {
    /// The parameter block.
    pub params: &'a [[f32; 4]],
    /// The scene-data texels (`CompiledScene::data`).
    pub data: &'a [[f32; 4]],
    /// The heightfield-data values (`CompiledScene::heights`).
    pub heights: &'a [f32],
}

/// Whether the tree calls user WGSL, which only the GPU can evaluate.
pub fn has_user_code(ir: &Ir) -> bool {
    match ir {
        Ir::Primitive { shape, .. } => matches!(shape, Shape::User(_)),
        Ir::Combine { children, .. } => children.iter().any(has_user_code),
        Ir::Warp { child, .. } | Ir::Shell { child, .. } => has_user_code(child),
    }
}

/// (distance, object id) of `ir` at `p`. User WGSL nodes evaluate to +inf:
/// check [`has_user_code`] first.
pub fn eval(ir: &Ir, field: Field<'_>, p: Vec3) -> Vec2 {
    eval_counting(ir, field, p, &mut 0)
}

/// [`eval`], adding to `evals` the leaf primitives it evaluated, as the
/// kernel's `scene_evals` counts them.
pub fn eval_counting(ir: &Ir, field: Field<'_>, p: Vec3, evals: &mut u32) -> Vec2 {
    let params = field.params;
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
            let profile_centre = |slot: usize| Vec2::new(params[slot][0], params[slot][1]);
            let d = match shape {
                Shape::Catalogue(spec) => {
                    let point = match spec.frame {
                        Frame::Local => q(),
                        Frame::World => p,
                    };
                    (spec.eval)(point, &mut Args::new(params, s, spec.params))
                }
                Shape::Revolve(profile) => {
                    let r = dom_revolve(q(), w(s)) - profile_centre(s + 1);
                    (profile.eval)(r, &mut Args::new(params, s + 1, profile.params))
                }
                Shape::Extrude(profile) => {
                    let q = q();
                    let at = q.xy() - profile_centre(s + 1);
                    let e = (profile.eval)(at, &mut Args::new(params, s + 1, profile.params));
                    op_extrude(q, e, w(s))
                }
                Shape::User(_) => f32::INFINITY,
                Shape::Heightfield(map) => heightfield(q(), v3(s + 1), map, field.heights),
            };
            *evals += 1;
            Vec2::new(d, *object as f32)
        }
        Ir::Combine {
            op,
            slot,
            children,
            cull: None,
        } => {
            let k = params[*slot][0];
            let mut acc = eval_counting(&children[0], field, p, evals);
            for child in &children[1..] {
                acc = op.apply(acc, eval_counting(child, field, p, evals), k);
            }
            acc
        }
        Ir::Combine {
            children,
            cull: Some(plan),
            ..
        } => {
            let always = plan
                .always
                .iter()
                .map(|&i| eval_counting(&children[i], field, p, evals))
                .reduce(vkm_union_by_id);
            let mut leaf = |entry: [f32; 4]| {
                let object = entry[3] as u32;
                let index = plan
                    .data
                    .binary_search_by_key(&object, |d| d.first_object)
                    .expect("an entry names a data child's first object");
                eval_counting(&children[plan.data[index].child], field, p, evals)
            };
            cull::eval(plan, field, always, p, &mut leaf)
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
                    let inner = eval_counting(child, field, e.xyz(), evals);
                    return Vec2::new(inner.x + e.w, inner.y);
                }
            };
            let inner = eval_counting(child, field, point, evals);
            match op {
                Warp::ScaleUniform => Vec2::new(inner.x * a[0], inner.y),
                Warp::ScaleAxes => Vec2::new(inner.x * a[3], inner.y),
                _ => inner,
            }
        }
        Ir::Shell { op, slot, child } => {
            let inner = eval_counting(child, field, p, evals);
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
