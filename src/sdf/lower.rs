//! Lowering: the object tree becomes the IR, each node's values written
//! into the parameter block at the slots its IR names, and the Lipschitz
//! bound of each subtree worked out on the way up.

use glam::{Mat3, Vec3};

use crate::sdf::bounds::{self, Params};
use crate::sdf::compile::{
    Combine, CompileError, HeightImage, HeightfieldSummary, Ir, Shape, Shell, Warp,
    NOISE_GRADIENT_BOUND,
};
use crate::sdf::cull::{self, CullPlan, DataChild, Structure};
use crate::sdf::eval;
use crate::sdf::generate::leaf_code;
use crate::sdf::heightfield::HeightfieldRef;
use crate::sdf::node::{DisplacePattern, Node, Profile, ScaleFactor, SerdeNode};
use crate::sdf::shapes::{self, ProfileSpec};

pub(super) struct Lowering<'a> {
    /// The fewest data children of a union compiled to data, if any is.
    pub(super) min_data_children: Option<usize>,
    pub(super) params: Vec<[f32; 4]>,
    /// The parameters of culled unions' data children, placed after the
    /// shading headers once the tree is lowered.
    pub(super) data_params: Vec<[f32; 4]>,
    pub(super) objects: Vec<String>,
    pub(super) object_materials: Vec<Option<String>>,
    pub(super) user_functions: &'a [String],
    /// The scene's height images with where each one's values start.
    pub(super) height_images: &'a [(HeightImage, u32)],
    pub(super) heightfields: Vec<HeightfieldSummary>,
}

/// A union's child lowered on its own, its slots counted from 0, before the
/// union decides where its parameters go.
struct Detached {
    ir: Ir,
    params: Vec<[f32; 4]>,
    lipschitz: f32,
    first_object: u32,
}

impl Detached {
    /// Its structure (leaf code and primitive count) if it can be data:
    /// bounded, no user WGSL, no culled union inside.
    fn structure(&self) -> Option<(String, u32)> {
        let bounded = bounds::bound(&self.ir, &Params::new(&self.params)).is_some();
        (bounded && !eval::has_user_code(&self.ir) && !contains_cull(&self.ir))
            .then(|| leaf_code(&self.ir, self.first_object))
    }
}

pub(super) fn contains_heightfield(ir: &Ir) -> bool {
    match ir {
        Ir::Primitive { shape, .. } => matches!(shape, Shape::Heightfield(_)),
        Ir::Combine { children, .. } => children.iter().any(contains_heightfield),
        Ir::Warp { child, .. } | Ir::Shell { child, .. } => contains_heightfield(child),
    }
}

fn contains_cull(ir: &Ir) -> bool {
    match ir {
        Ir::Primitive { .. } => false,
        Ir::Combine { children, cull, .. } => cull.is_some() || children.iter().any(contains_cull),
        Ir::Warp { child, .. } | Ir::Shell { child, .. } => contains_cull(child),
    }
}

/// Adds `delta` to every slot of `ir`, but a culled union's data children,
/// whose slots are placed with the data parameters.
fn relocate(ir: &mut Ir, delta: usize) {
    match ir {
        Ir::Primitive { slot, .. } => *slot += delta,
        Ir::Combine {
            slot,
            children,
            cull,
            ..
        } => {
            *slot += delta;
            if let Some(plan) = cull {
                plan.header += delta;
            }
            for (index, child) in children.iter_mut().enumerate() {
                // The data children are in child order.
                let data = cull.as_ref().is_some_and(|plan| {
                    plan.data.binary_search_by_key(&index, |d| d.child).is_ok()
                });
                if !data {
                    relocate(child, delta);
                }
            }
        }
        Ir::Warp { slot, child, .. } | Ir::Shell { slot, child, .. } => {
            *slot += delta;
            relocate(child, delta);
        }
    }
}

/// Places every culled union's data children at `base`, where the data
/// parameters start in the final block.
pub(super) fn place_data(ir: &mut Ir, base: usize) {
    match ir {
        Ir::Primitive { .. } => {}
        Ir::Combine { children, cull, .. } => {
            if let Some(plan) = cull {
                for data in &mut plan.data {
                    relocate(&mut children[data.child], base);
                    data.first_slot += base;
                }
            }
            for child in children {
                place_data(child, base);
            }
        }
        Ir::Warp { child, .. } | Ir::Shell { child, .. } => place_data(child, base),
    }
}

impl Lowering<'_> {
    pub(super) fn slots(&mut self, values: &[[f32; 4]]) -> usize {
        let slot = self.params.len();
        self.params.extend_from_slice(values);
        slot
    }

    fn object(&mut self, node: &Node) -> u32 {
        let id = self.objects.len() as u32;
        let name = node
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("{}{id}", node.kind()));
        self.objects.push(name);
        self.object_materials
            .push(node.material().map(str::to_owned));
        id
    }

    fn primitive(&mut self, node: &Node, shape: Shape, values: &[[f32; 4]]) -> (Ir, f32) {
        let object = self.object(node);
        let slot = self.slots(values);
        (
            Ir::Primitive {
                shape,
                slot,
                object,
            },
            1.0,
        )
    }

    /// A primitive of the table of shapes: its row packs its scene values.
    fn shape(&mut self, node: &Node) -> (Ir, f32) {
        let (spec, values) = node
            .shape()
            .expect("every primitive lower does not match has a row");
        let (ir, _) = self.primitive(node, Shape::Catalogue(spec), &spec.pack(&values));
        (ir, spec.lipschitz)
    }

    pub(super) fn lower(&mut self, node: &Node) -> Result<(Ir, f32), CompileError> {
        if let Some((op, radius, children)) = combination(node) {
            return self.combine(op, radius, children);
        }
        if let Some((op, values, child, added)) = shell_of(node) {
            return self.shell(op, values, child, added);
        }
        if let Some((op, values, child, factor)) = warp_of(node) {
            return self.warp(op, &values, child, factor);
        }
        let c = |center: &[f32; 3], w: f32| [center[0], center[1], center[2], w];
        let Node::Serde(leaf) = node else {
            return Ok(self.shape(node));
        };
        Ok(match leaf {
            SerdeNode::Revolve {
                center,
                offset,
                profile,
                ..
            } => {
                let (spec, [a, b]) = lower_profile(profile);
                self.primitive(node, Shape::Revolve(spec), &[c(center, *offset), a, b])
            }
            SerdeNode::Extrude {
                center,
                depth,
                profile,
                ..
            } => {
                let (spec, [a, b]) = lower_profile(profile);
                let first = c(center, 0.5 * depth);
                self.primitive(node, Shape::Extrude(spec), &[first, a, b])
            }
            SerdeNode::Heightfield {
                image,
                size,
                center,
                ..
            } => self.heightfield(node, image, size, center)?,
            SerdeNode::Wgsl {
                function,
                lipschitz,
                ..
            } => {
                if !self.user_functions.contains(function) {
                    return Err(CompileError::MissingUserFunction {
                        function: function.clone(),
                    });
                }
                let (ir, _) = self.primitive(node, Shape::User(function.clone()), &[]);
                (ir, *lipschitz)
            }
            _ => unreachable!("combinations, shells and warps are lowered above"),
        })
    }

    /// A heightfield: its image's place in the heights buffer, and the
    /// Lipschitz factor its slopes give it.
    fn heightfield(
        &mut self,
        node: &Node,
        image: &str,
        size: &[f32; 3],
        center: &[f32; 3],
    ) -> Result<(Ir, f32), CompileError> {
        let (height_image, first) = self
            .height_images
            .iter()
            .find(|(h, _)| h.key == *image)
            .ok_or_else(|| CompileError::MissingHeightImage {
                image: image.to_owned(),
            })?;
        let map = &height_image.map;
        let reference = HeightfieldRef {
            first: *first,
            width: map.width,
            height: map.height,
            max_value_bits: map.max_value.to_bits(),
        };
        let lipschitz = map.lipschitz(Vec3::from(*size));
        self.heightfields.push(HeightfieldSummary {
            image: height_image.name.clone(),
            width: map.width,
            height: map.height,
            lipschitz,
        });
        let (ir, _) = self.primitive(
            node,
            Shape::Heightfield(reference),
            &[
                [center[0], center[1], center[2], 0.0],
                [size[0], size[1], size[2], 0.0],
            ],
        );
        Ok((ir, lipschitz))
    }

    fn combine(
        &mut self,
        op: Combine,
        radius: f32,
        children: &[Node],
    ) -> Result<(Ir, f32), CompileError> {
        let slot = self.slots(&[[radius, 0.0, 0.0, 0.0]]);
        let culls = op == Combine::Union
            && self
                .min_data_children
                .is_some_and(|least| children.len() >= least);
        let mut lowered = Vec::with_capacity(children.len());
        let mut detached = Vec::new();
        let mut lipschitz = 1.0f32;
        for child in children {
            if culls {
                let first_object = self.objects.len() as u32;
                let outer = std::mem::take(&mut self.params);
                let result = self.lower(child);
                let params = std::mem::replace(&mut self.params, outer);
                let (ir, l) = result?;
                lipschitz = lipschitz.max(l);
                detached.push(Detached {
                    ir,
                    params,
                    lipschitz: l,
                    first_object,
                });
            } else {
                let (ir, l) = self.lower(child)?;
                lipschitz = lipschitz.max(l);
                lowered.push(ir);
            }
        }
        if children.len() > 1 {
            lipschitz *= op.lipschitz_factor();
        }
        let cull = self.place(detached, &mut lowered);
        Ok((
            Ir::Combine {
                op,
                slot,
                children: lowered,
                cull,
            },
            lipschitz,
        ))
    }

    /// Places a union's detached children: the most common structures as
    /// data where enough children share them (see `cull.rs`), the rest as
    /// straight code in child order, whose slots then fall where lowering
    /// in place would have put them.
    fn place(&mut self, detached: Vec<Detached>, lowered: &mut Vec<Ir>) -> Option<Box<CullPlan>> {
        let structures: Vec<Option<(String, u32)>> =
            detached.iter().map(Detached::structure).collect();
        let mut counts: Vec<(&str, usize, usize)> = Vec::new();
        for (index, key) in structures.iter().enumerate() {
            if let Some((code, _)) = key {
                match counts.iter_mut().find(|(c, _, _)| *c == code.as_str()) {
                    Some((_, n, _)) => *n += 1,
                    None => counts.push((code, 1, index)),
                }
            }
        }
        // The most common structures, ties to the first seen.
        counts.sort_by(|a, b| b.1.cmp(&a.1).then(a.2.cmp(&b.2)));
        counts.truncate(cull::MAX_STRUCTURES);
        let chosen: Vec<String> = counts.iter().map(|(c, _, _)| (*c).to_owned()).collect();
        let data_children = counts.iter().map(|(_, n, _)| n).sum::<usize>();
        let culled = self
            .min_data_children
            .is_some_and(|least| data_children >= least);
        let mut plan = CullPlan {
            header: 0,
            always: Vec::new(),
            data: Vec::new(),
            structures: chosen
                .iter()
                .map(|code| {
                    let (index, _) = structures
                        .iter()
                        .enumerate()
                        .find(|(_, key)| key.as_ref().is_some_and(|(c, _)| c == code))
                        .expect("a chosen structure has a child");
                    Structure {
                        code: code.clone(),
                        slots: detached[index].params.len(),
                        primitives: structures[index].as_ref().map_or(0, |(_, n)| *n),
                    }
                })
                .collect(),
            always_lipschitz: 1.0,
        };
        for (index, (mut child, key)) in detached.into_iter().zip(&structures).enumerate() {
            let structure = culled
                .then_some(key.as_ref())
                .flatten()
                .and_then(|(code, _)| chosen.iter().position(|c| c == code));
            match structure {
                Some(structure) => {
                    plan.data.push(DataChild {
                        child: index,
                        structure,
                        first_slot: self.data_params.len(),
                        first_object: child.first_object,
                        lipschitz: child.lipschitz,
                    });
                    relocate(&mut child.ir, self.data_params.len());
                    self.data_params.extend_from_slice(&child.params);
                }
                None => {
                    plan.always.push(index);
                    plan.always_lipschitz = plan.always_lipschitz.max(child.lipschitz);
                    relocate(&mut child.ir, self.params.len());
                    self.params.extend_from_slice(&child.params);
                }
            }
            lowered.push(child.ir);
        }
        if !culled {
            return None;
        }
        plan.header = self.slots(&[[0.0; 4]; cull::HEADER_SLOTS]);
        Some(Box::new(plan))
    }

    fn warp(
        &mut self,
        op: Warp,
        values: &[[f32; 4]],
        child: &Node,
        factor: f32,
    ) -> Result<(Ir, f32), CompileError> {
        let slot = self.slots(values);
        let (child, l) = self.lower(child)?;
        Ok((
            Ir::Warp {
                op,
                slot,
                child: Box::new(child),
            },
            l * factor,
        ))
    }

    fn shell(
        &mut self,
        op: Shell,
        values: [f32; 4],
        child: &Node,
        added: f32,
    ) -> Result<(Ir, f32), CompileError> {
        let slot = self.slots(&[values]);
        let (child, l) = self.lower(child)?;
        Ok((
            Ir::Shell {
                op,
                slot,
                child: Box::new(child),
            },
            l + added,
        ))
    }
}

/// A combination of distances: its operator, radius and children.
fn combination(node: &Node) -> Option<(Combine, f32, &[Node])> {
    let Node::Serde(node) = node else {
        return None;
    };
    Some(match node {
        SerdeNode::Union { children } => (Combine::Union, 0.0, children),
        SerdeNode::Intersection { children } => (Combine::Intersection, 0.0, children),
        SerdeNode::Subtraction { children } => (Combine::Subtraction, 0.0, children),
        SerdeNode::Xor { children } => (Combine::Xor, 0.0, children),
        SerdeNode::SmoothUnion { radius, children } => (Combine::SmoothUnion, *radius, children),
        SerdeNode::SmoothIntersection { radius, children } => {
            (Combine::SmoothIntersection, *radius, children)
        }
        SerdeNode::SmoothSubtraction { radius, children } => {
            (Combine::SmoothSubtraction, *radius, children)
        }
        SerdeNode::ChamferUnion { radius, children } => (Combine::ChamferUnion, *radius, children),
        SerdeNode::ChamferIntersection { radius, children } => {
            (Combine::ChamferIntersection, *radius, children)
        }
        SerdeNode::ChamferSubtraction { radius, children } => {
            (Combine::ChamferSubtraction, *radius, children)
        }
        _ => return None,
    })
}

/// An operation on one child's distance: its operator, values, child and
/// what it adds to the child's Lipschitz bound.
fn shell_of(node: &Node) -> Option<(Shell, [f32; 4], &Node, f32)> {
    let Node::Serde(node) = node else {
        return None;
    };
    Some(match node {
        SerdeNode::Round { radius, child } => (Shell::Round, [*radius, 0.0, 0.0, 0.0], child, 0.0),
        SerdeNode::Onion { thickness, child } => {
            (Shell::Onion, [*thickness, 0.0, 0.0, 0.0], child, 0.0)
        }
        SerdeNode::Displace {
            pattern,
            frequency,
            amplitude,
            octaves,
            child,
        } => match pattern {
            DisplacePattern::Sines => (
                Shell::Sines,
                [*frequency, *amplitude, 0.0, 0.0],
                child,
                amplitude.abs() * frequency.abs() * 3f32.sqrt(),
            ),
            DisplacePattern::Fbm => {
                let octaves = octaves.unwrap_or(4);
                // Octave i has amplitude 0.5^i and frequency 2^i; the sum is
                // normalised by the amplitudes' total.
                let total: f32 = (0..octaves).map(|i| 0.5f32.powi(i as i32)).sum();
                let gradient =
                    amplitude.abs() * frequency.abs() * NOISE_GRADIENT_BOUND * octaves as f32
                        / total;
                (
                    Shell::Fbm,
                    [*frequency, *amplitude, octaves as f32, 0.0],
                    child,
                    gradient,
                )
            }
        },
        _ => return None,
    })
}

/// An operation on space: its operator, values, child and the factor it
/// multiplies the child's Lipschitz bound by.
fn warp_of(node: &Node) -> Option<(Warp, Vec<[f32; 4]>, &Node, f32)> {
    let v3 = |v: &[f32; 3], w: f32| [v[0], v[1], v[2], w];
    let Node::Serde(node) = node else {
        return None;
    };
    Some(match node {
        SerdeNode::Elongate { length, child } => (
            Warp::Elongate,
            vec![v3(&length.map(|x| 0.5 * x), 0.0)],
            child,
            1.0,
        ),
        SerdeNode::Translate { offset, child } => {
            (Warp::Translate, vec![v3(offset, 0.0)], child, 1.0)
        }
        SerdeNode::Rotate {
            euler,
            axis,
            angle,
            child,
        } => {
            let rotation = match (euler, axis, angle) {
                (Some(e), _, _) => Mat3::from_euler(
                    glam::EulerRot::ZYX,
                    e[2].to_radians(),
                    e[1].to_radians(),
                    e[0].to_radians(),
                ),
                (None, Some(axis), Some(angle)) => {
                    Mat3::from_axis_angle(Vec3::from_array(*axis).normalize(), angle.to_radians())
                }
                _ => Mat3::IDENTITY,
            };
            // The child is evaluated in its own frame: the inverse rotation.
            let to_local = rotation.transpose();
            let columns = [to_local.x_axis, to_local.y_axis, to_local.z_axis]
                .map(|col| [col.x, col.y, col.z, 0.0]);
            (Warp::Rotate, columns.to_vec(), child, 1.0)
        }
        SerdeNode::Scale { factor, child } => match factor {
            ScaleFactor::Uniform(s) => (Warp::ScaleUniform, vec![[*s, 0.0, 0.0, 0.0]], child, 1.0),
            ScaleFactor::PerAxis(f) => {
                let smallest = f[0].min(f[1]).min(f[2]);
                (Warp::ScaleAxes, vec![v3(f, smallest)], child, 1.0)
            }
        },
        SerdeNode::Repeat {
            period,
            count,
            child,
        } => match count {
            None => (Warp::Repeat, vec![v3(period, 0.0)], child, 1.0),
            Some(n) => (
                Warp::RepeatLimited,
                vec![
                    v3(period, 0.0),
                    [n[0] as f32, n[1] as f32, n[2] as f32, 0.0],
                ],
                child,
                1.0,
            ),
        },
        SerdeNode::Mirror { axes, child } => {
            let on = |axis: char| if axes.contains(axis) { 1.0 } else { 0.0 };
            (
                Warp::Mirror,
                vec![[on('x'), on('y'), on('z'), 0.0]],
                child,
                1.0,
            )
        }
        SerdeNode::PolarRepeat { count, child } => (
            Warp::Polar,
            vec![[*count as f32, 0.0, 0.0, 0.0]],
            child,
            1.0,
        ),
        SerdeNode::Twist {
            rate,
            extent,
            child,
        } => {
            let rate = rate.to_radians();
            let factor = (1.0 + (rate * extent).powi(2)).sqrt();
            (Warp::Twist, vec![[rate, 0.0, 0.0, 0.0]], child, factor)
        }
        SerdeNode::Bend {
            rate,
            extent,
            child,
        } => {
            let rate = rate.to_radians();
            let factor = (1.0 + (rate * extent).powi(2)).sqrt();
            (Warp::Bend, vec![[rate, 0.0, 0.0, 0.0]], child, factor)
        }
        _ => return None,
    })
}

/// A profile's row and its slots.
fn lower_profile(profile: &Profile) -> (&'static ProfileSpec, [[f32; 4]; shapes::PROFILE_SLOTS]) {
    let (spec, values) = profile.shape();
    (spec, spec.pack(&values))
}
