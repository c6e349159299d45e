//! The object tree of a scene file: primitives, operations on distances and
//! operations on space (TOML or JSON, `type = "..."` tags, unknown keys
//! rejected), and their validation. Sizes are full extents (a box of size 2
//! is 2 wide); angles are in degrees.
//!
//! A primitive of the table of shapes, and a profile, has no serde type of
//! its own: its `type` picks its row, and the row's keys say which keys its
//! table holds, each one's width, default and rule (`keys.rs` reads and
//! writes them as a derived serde enum did). The other nodes are serde's
//! derived [`SerdeNode`].

use serde::{Deserialize, Serialize};

use super::check::Check::{
    self, Finite, NonNegative, NonNegativeAll, NonZero, Positive, PositiveAll,
};
use crate::sdf::shapes::{KeyFailure, ProfileSpec, ShapeSpec};

/// How deep an object tree may nest.
pub(crate) const MAX_DEPTH: usize = 64;

/// A node of the object tree.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A primitive of the table of shapes.
    Primitive(Primitive),
    /// Any other node: the leaves the table does not hold and the operators.
    Serde(SerdeNode),
}

/// A primitive of the table of shapes: its row, and its values by the row's
/// keys.
#[derive(Clone)]
pub struct Primitive {
    pub(super) row: &'static ShapeSpec,
    /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
    /// counting primitives in tree order.
    pub name: Option<String>,
    /// The `[materials.NAME]` it is made of; absent, `shading.color`.
    pub material: Option<String>,
    /// One value per key of [`ShapeSpec::scene_keys`], in its order.
    pub(super) values: Vec<Vec<f32>>,
}

/// A 2D shape for `revolve` and `extrude`: its row of the table of
/// profiles, and its values by the row's keys.
#[derive(Clone)]
pub struct Profile {
    pub(super) row: &'static ProfileSpec,
    /// One value per key of [`ProfileSpec::scene_keys`], in its order.
    pub(super) values: Vec<Vec<f32>>,
}

impl PartialEq for Primitive {
    fn eq(&self, other: &Self) -> bool {
        self.row.kind == other.row.kind
            && self.name == other.name
            && self.material == other.material
            && self.values == other.values
    }
}

impl PartialEq for Profile {
    fn eq(&self, other: &Self) -> bool {
        self.row.kind == other.row.kind && self.values == other.values
    }
}

impl std::fmt::Debug for Primitive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut out = f.debug_struct(self.row.kind);
        out.field("name", &self.name)
            .field("material", &self.material);
        for (key, value) in self.row.scene_keys().iter().zip(&self.values) {
            out.field(key.name, value);
        }
        out.finish()
    }
}

impl std::fmt::Debug for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut out = f.debug_struct(self.row.kind);
        for (key, value) in self.row.scene_keys().iter().zip(&self.values) {
            out.field(key.name, value);
        }
        out.finish()
    }
}

/// The kinds of [`SerdeNode`], in the order of its variants (a test holds
/// the list to serde's own).
pub(super) const SERDE_KINDS: [&str; 26] = [
    "revolve",
    "extrude",
    "wgsl",
    "heightfield",
    "union",
    "intersection",
    "subtraction",
    "xor",
    "smooth-union",
    "smooth-intersection",
    "smooth-subtraction",
    "chamfer-union",
    "chamfer-intersection",
    "chamfer-subtraction",
    "round",
    "onion",
    "elongate",
    "translate",
    "rotate",
    "scale",
    "repeat",
    "mirror",
    "polar-repeat",
    "twist",
    "bend",
    "displace",
];

/// [`SerdeNode`] is a `Node` in its own module, so that serde's messages
/// name its variants as they always did (`struct variant Node::Union`).
mod derived {
    use serde::{Deserialize, Serialize};

    use super::Node as Tree;
    use super::{one, DisplacePattern, Profile, ScaleFactor};

    /// A node serde reads by its derived fields: the leaves the table of shapes
    /// does not hold (profiles revolved or extruded, the user's WGSL, terrain)
    /// and the operators.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
    pub enum Node {
        /// A 2D profile in the (r, y) half-plane revolved around the y axis,
        /// `offset` out from it.
        Revolve {
            /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
            /// counting primitives in tree order.
            #[serde(default)]
            name: Option<String>,
            /// The `[materials.NAME]` it is made of; absent, `shading.color`.
            #[serde(default)]
            material: Option<String>,
            /// Where its centre is; the origin by default.
            #[serde(default)]
            center: [f32; 3],
            /// Distance of the profile's origin from the y axis, at least 0; 0 by default.
            #[serde(default)]
            offset: f32,
            /// The 2D shape revolved, in the (r, y) half-plane.
            profile: Profile,
        },
        /// A 2D profile in the xy plane extruded along z, `depth` deep.
        Extrude {
            /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
            /// counting primitives in tree order.
            #[serde(default)]
            name: Option<String>,
            /// The `[materials.NAME]` it is made of; absent, `shading.color`.
            #[serde(default)]
            material: Option<String>,
            /// Where its centre is; the origin by default.
            #[serde(default)]
            center: [f32; 3],
            /// Full length along z, above 0.
            depth: f32,
            /// The 2D shape extruded, in the xy plane.
            profile: Profile,
        },
        /// A distance from the user's own WGSL function `fn NAME(p: vec3<f32>) -> f32`.
        Wgsl {
            /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
            /// counting primitives in tree order.
            #[serde(default)]
            name: Option<String>,
            /// The `[materials.NAME]` it is made of; absent, `shading.color`.
            #[serde(default)]
            material: Option<String>,
            /// The WGSL file defining the function, relative to the scene file.
            file: String,
            /// The function called, `fn NAME(p: vec3<f32>) -> f32`, its name free of
            /// vkmarch's reserved prefixes (`sd_`, `sd2_`, `op_`, `dom_`, `noise_`, `vkm_`).
            function: String,
            /// The function's Lipschitz bound, if it is not a true distance.
            #[serde(default = "one")]
            lipschitz: f32,
        },
        /// A terrain: below the bilinear surface between a height image's texel
        /// centres, columns towards +x and rows towards +z.
        Heightfield {
            /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
            /// counting primitives in tree order.
            #[serde(default)]
            name: Option<String>,
            /// The `[materials.NAME]` it is made of; absent, `shading.color`.
            #[serde(default)]
            material: Option<String>,
            /// The height image, relative to the scene file: raw samples over
            /// 255 or 65535 (floats as they are), RGB by luminance.
            image: String,
            /// Extent along x, the height of value 1, extent along z; each above 0.
            size: [f32; 3],
            /// The centre of its base; the origin by default.
            #[serde(default)]
            center: [f32; 3],
        },

        /// Inside any child: the nearest surface wins.
        Union {
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// Inside every child.
        Intersection {
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// The first child minus every other child.
        Subtraction {
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// Inside exactly one of the children.
        Xor {
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// A union whose seams blend, by a polynomial smooth minimum.
        SmoothUnion {
            /// Blend radius, above 0: how far from the seam the surfaces blend.
            radius: f32,
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// An intersection whose seams blend.
        SmoothIntersection {
            /// Blend radius, above 0.
            radius: f32,
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// A subtraction whose seams blend.
        SmoothSubtraction {
            /// Blend radius, above 0.
            radius: f32,
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// A union with a 45-degree chamfer along its seams.
        ChamferUnion {
            /// Chamfer size, above 0: a 45-degree bevel along the seam.
            radius: f32,
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// An intersection with a 45-degree chamfer along its seams.
        ChamferIntersection {
            /// Chamfer size, above 0.
            radius: f32,
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// A subtraction with a 45-degree chamfer along its seams.
        ChamferSubtraction {
            /// Chamfer size, above 0.
            radius: f32,
            /// The nodes combined, at least one.
            children: Vec<Tree>,
        },
        /// Inflates the child by `radius`.
        Round {
            /// How far the surface moves out, above 0.
            radius: f32,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Hollows the child into a shell `thickness` thick (nestable).
        Onion {
            /// The shell's thickness, above 0.
            thickness: f32,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Stretches the child by `length` along each axis, keeping its ends.
        Elongate {
            /// Length inserted along x, y and z, each at least 0.
            length: [f32; 3],
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Moves the child by `offset`.
        Translate {
            /// How far the child moves.
            offset: [f32; 3],
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Euler angles in degrees (`euler`, applied x then y then z), or an
        /// `axis` and an `angle` in degrees.
        Rotate {
            /// Angles in degrees about x, then y, then z; not with `axis`.
            #[serde(default)]
            euler: Option<[f32; 3]>,
            /// The axis to turn about (any non-zero length), with `angle`.
            #[serde(default)]
            axis: Option<[f32; 3]>,
            /// Degrees about `axis`.
            #[serde(default)]
            angle: Option<f32>,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Uniform (a number, exact) or non-uniform (three numbers, a bound) scale.
        Scale {
            /// A number (exact) or three, one per axis (a bound); each above 0.
            factor: ScaleFactor,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Copies of the child every `period` (0 on an axis: no repetition there),
        /// infinitely or `count` times on each side of the original.
        Repeat {
            /// Spacing of the copies along x, y and z, at least 0; 0: none on that axis.
            period: [f32; 3],
            /// Copies on each side of the original per axis; absent, infinitely many.
            #[serde(default)]
            count: Option<[u32; 3]>,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Mirrors the child about the planes x = 0, y = 0, z = 0 named in `axes`.
        Mirror {
            /// Some of `x`, `y` and `z`, e.g. `"xz"`.
            axes: String,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// `count` copies of the child around the y axis.
        PolarRepeat {
            /// Copies around the circle, 1 to 10000.
            count: u32,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Twists the child around y by `rate` degrees per unit of height. The
        /// distance bound assumes the child lies within `extent` of the axis.
        Twist {
            /// Degrees of twist per unit of y.
            rate: f32,
            /// How far from the y axis the child reaches, above 0; 1 by default.
            #[serde(default = "one")]
            extent: f32,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Bends the child in the xy plane by `rate` degrees per unit along x. The
        /// distance bound assumes the child lies within `extent` of the origin.
        Bend {
            /// Degrees of bend per unit of x.
            rate: f32,
            /// How far from the origin the child reaches, above 0; 1 by default.
            #[serde(default = "one")]
            extent: f32,
            /// The node it modifies.
            child: Box<Tree>,
        },
        /// Adds a displacement field to the child's distance.
        Displace {
            /// The displacement field.
            pattern: DisplacePattern,
            /// Spatial frequency of the pattern, per world unit.
            frequency: f32,
            /// Scale of the displacement, in world units (any sign).
            amplitude: f32,
            /// fBm octaves (the `fbm` pattern only).
            #[serde(default)]
            octaves: Option<u32>,
            /// The node it modifies.
            child: Box<Tree>,
        },
    }
}

pub use derived::Node as SerdeNode;

fn one() -> f32 {
    1.0
}

/// `displace`'s `pattern`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisplacePattern {
    /// The tutorial's `sin(f x) * sin(f y) * sin(f z) * amplitude`.
    Sines,
    /// Fractal sum of 3D gradient noise, `octaves` octaves.
    Fbm,
}

/// `scale`'s `factor`: one number or three.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ScaleFactor {
    /// The same factor on every axis: the distance stays exact.
    Uniform(f32),
    /// A factor per axis: the distance is divided by the smallest, a bound.
    PerAxis([f32; 3]),
}

/// A value in the tree that cannot be used, with the path to it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NodeError {
    /// Keys and array indices from the node the error is in, e.g.
    /// `["children", "2", "radius"]`.
    pub(crate) path: Vec<String>,
    pub(crate) message: String,
}

impl NodeError {
    fn new(path: &[String], key: &str, message: impl Into<String>) -> Self {
        let mut path = path.to_vec();
        if !key.is_empty() {
            path.push(key.to_owned());
        }
        Self {
            path,
            message: message.into(),
        }
    }
}

struct Checker<'a> {
    path: &'a [String],
}

impl Checker<'_> {
    fn check(&self, key: &str, check: Check, value: &[f32]) -> Result<(), NodeError> {
        check
            .apply(value)
            .map_err(|message| self.fail(key, message))
    }

    fn table(&self, checked: Result<(), KeyFailure>) -> Result<(), NodeError> {
        checked.map_err(|failure| self.fail(failure.key, failure.message))
    }

    fn fail(&self, key: &str, message: impl Into<String>) -> NodeError {
        NodeError::new(self.path, key, message)
    }
}

impl Node {
    /// The `type` name, as written in scene files.
    pub(crate) fn kind(&self) -> &'static str {
        match self {
            Node::Primitive(primitive) => primitive.row.kind,
            Node::Serde(node) => node.kind(),
        }
    }

    /// Child nodes with the key path to each, in evaluation order.
    pub(crate) fn children(&self) -> Vec<(Vec<String>, &Node)> {
        match self {
            Node::Primitive(_) => Vec::new(),
            Node::Serde(node) => node.children(),
        }
    }

    /// Checks every value of this node and, recursively, of its children.
    /// `path` is this node's key path in the document.
    pub(crate) fn validate(&self, path: &[String]) -> Result<(), NodeError> {
        if path
            .iter()
            .filter(|k| *k == "child" || *k == "children")
            .count()
            >= MAX_DEPTH
        {
            return Err(NodeError::new(
                path,
                "",
                format!("the object tree nests deeper than {MAX_DEPTH} levels"),
            ));
        }
        self.validate_own(&Checker { path })?;
        for (key, child) in self.children() {
            let mut child_path = path.to_vec();
            child_path.extend(key);
            child.validate(&child_path)?;
        }
        Ok(())
    }

    /// A primitive of the table of shapes: its row, and its scene values in
    /// the order of the row's keys ([`ShapeSpec::scene_keys`]). The row
    /// checks them and turns them into parameters.
    pub(crate) fn shape(&self) -> Option<(&'static ShapeSpec, Vec<&[f32]>)> {
        let Node::Primitive(primitive) = self else {
            return None;
        };
        Some((primitive.row, primitive.values()))
    }

    fn validate_own(&self, c: &Checker<'_>) -> Result<(), NodeError> {
        match self {
            Node::Primitive(primitive) => c.table(primitive.row.check(&primitive.values())),
            Node::Serde(node) => node.validate_own(c),
        }
    }

    /// The user-given name of a primitive.
    pub(crate) fn name(&self) -> Option<&str> {
        match self {
            Node::Primitive(primitive) => primitive.name.as_deref(),
            Node::Serde(node) => node.name(),
        }
    }

    /// The material a primitive names, if any.
    pub(crate) fn material(&self) -> Option<&str> {
        match self {
            Node::Primitive(primitive) => primitive.material.as_deref(),
            Node::Serde(node) => node.material(),
        }
    }

    /// Number of nodes in the tree rooted here.
    pub fn count(&self) -> usize {
        1 + self
            .children()
            .iter()
            .map(|(_, c)| c.count())
            .sum::<usize>()
    }
}

impl Primitive {
    fn values(&self) -> Vec<&[f32]> {
        self.values.iter().map(Vec::as_slice).collect()
    }
}

impl SerdeNode {
    /// The `type` name, as written in scene files.
    fn kind(&self) -> &'static str {
        match self {
            SerdeNode::Revolve { .. } => "revolve",
            SerdeNode::Extrude { .. } => "extrude",
            SerdeNode::Wgsl { .. } => "wgsl",
            SerdeNode::Heightfield { .. } => "heightfield",
            SerdeNode::Union { .. } => "union",
            SerdeNode::Intersection { .. } => "intersection",
            SerdeNode::Subtraction { .. } => "subtraction",
            SerdeNode::Xor { .. } => "xor",
            SerdeNode::SmoothUnion { .. } => "smooth-union",
            SerdeNode::SmoothIntersection { .. } => "smooth-intersection",
            SerdeNode::SmoothSubtraction { .. } => "smooth-subtraction",
            SerdeNode::ChamferUnion { .. } => "chamfer-union",
            SerdeNode::ChamferIntersection { .. } => "chamfer-intersection",
            SerdeNode::ChamferSubtraction { .. } => "chamfer-subtraction",
            SerdeNode::Round { .. } => "round",
            SerdeNode::Onion { .. } => "onion",
            SerdeNode::Elongate { .. } => "elongate",
            SerdeNode::Translate { .. } => "translate",
            SerdeNode::Rotate { .. } => "rotate",
            SerdeNode::Scale { .. } => "scale",
            SerdeNode::Repeat { .. } => "repeat",
            SerdeNode::Mirror { .. } => "mirror",
            SerdeNode::PolarRepeat { .. } => "polar-repeat",
            SerdeNode::Twist { .. } => "twist",
            SerdeNode::Bend { .. } => "bend",
            SerdeNode::Displace { .. } => "displace",
        }
    }

    /// Child nodes with the key path to each, in evaluation order.
    fn children(&self) -> Vec<(Vec<String>, &Node)> {
        match self {
            SerdeNode::Union { children }
            | SerdeNode::Intersection { children }
            | SerdeNode::Subtraction { children }
            | SerdeNode::Xor { children }
            | SerdeNode::SmoothUnion { children, .. }
            | SerdeNode::SmoothIntersection { children, .. }
            | SerdeNode::SmoothSubtraction { children, .. }
            | SerdeNode::ChamferUnion { children, .. }
            | SerdeNode::ChamferIntersection { children, .. }
            | SerdeNode::ChamferSubtraction { children, .. } => children
                .iter()
                .enumerate()
                .map(|(i, c)| (vec!["children".to_owned(), i.to_string()], c))
                .collect(),
            SerdeNode::Round { child, .. }
            | SerdeNode::Onion { child, .. }
            | SerdeNode::Elongate { child, .. }
            | SerdeNode::Translate { child, .. }
            | SerdeNode::Rotate { child, .. }
            | SerdeNode::Scale { child, .. }
            | SerdeNode::Repeat { child, .. }
            | SerdeNode::Mirror { child, .. }
            | SerdeNode::PolarRepeat { child, .. }
            | SerdeNode::Twist { child, .. }
            | SerdeNode::Bend { child, .. }
            | SerdeNode::Displace { child, .. } => vec![(vec!["child".to_owned()], child.as_ref())],
            _ => Vec::new(),
        }
    }

    fn validate_own(&self, c: &Checker<'_>) -> Result<(), NodeError> {
        match self {
            SerdeNode::Revolve {
                center,
                offset,
                profile,
                ..
            } => {
                c.check("center", Finite, center)?;
                c.check("offset", NonNegative, &[*offset])?;
                profile.validate(&Checker {
                    path: &extend(c.path, "profile"),
                })
            }
            SerdeNode::Extrude {
                center,
                depth,
                profile,
                ..
            } => {
                c.check("center", Finite, center)?;
                c.check("depth", Positive, &[*depth])?;
                profile.validate(&Checker {
                    path: &extend(c.path, "profile"),
                })
            }
            SerdeNode::Heightfield {
                image,
                size,
                center,
                ..
            } => {
                if image.trim().is_empty() {
                    return Err(c.fail("image", "names no file"));
                }
                c.check("size", PositiveAll, size)?;
                c.check("center", Finite, center)
            }
            SerdeNode::Wgsl {
                file,
                function,
                lipschitz,
                ..
            } => check_wgsl(c, file, function, *lipschitz),
            SerdeNode::Union { children }
            | SerdeNode::Intersection { children }
            | SerdeNode::Subtraction { children }
            | SerdeNode::Xor { children } => non_empty(c, children),
            SerdeNode::SmoothUnion { radius, children }
            | SerdeNode::SmoothIntersection { radius, children }
            | SerdeNode::SmoothSubtraction { radius, children }
            | SerdeNode::ChamferUnion { radius, children }
            | SerdeNode::ChamferIntersection { radius, children }
            | SerdeNode::ChamferSubtraction { radius, children } => {
                c.check("radius", Positive, &[*radius])?;
                non_empty(c, children)
            }
            SerdeNode::Round { radius, .. } => c.check("radius", Positive, &[*radius]),
            SerdeNode::Onion { thickness, .. } => c.check("thickness", Positive, &[*thickness]),
            SerdeNode::Elongate { length, .. } => c.check("length", NonNegativeAll, length),
            SerdeNode::Translate { offset, .. } => c.check("offset", Finite, offset),
            SerdeNode::Rotate {
                euler, axis, angle, ..
            } => match (euler, axis, angle) {
                (Some(euler), None, None) => c.check("euler", Finite, euler),
                (None, Some(axis), Some(angle)) => {
                    c.check("axis", Finite, axis)?;
                    c.check("angle", Finite, &[*angle])?;
                    c.check("axis", NonZero, axis)
                }
                _ => Err(c.fail(
                    "",
                    "give either `euler` (three angles) or both `axis` and `angle`",
                )),
            },
            SerdeNode::Scale { factor, .. } => match factor {
                ScaleFactor::Uniform(s) => c.check("factor", Positive, &[*s]),
                ScaleFactor::PerAxis(s) => c.check("factor", PositiveAll, s),
            },
            SerdeNode::Repeat { period, count, .. } => check_repeat(c, period, count.as_ref()),
            SerdeNode::Mirror { axes, .. } => check_mirror(c, axes),
            SerdeNode::PolarRepeat { count, .. } => {
                if (1..=10_000).contains(count) {
                    Ok(())
                } else {
                    Err(c.fail("count", format!("must be between 1 and 10000, got {count}")))
                }
            }
            SerdeNode::Twist { rate, extent, .. } | SerdeNode::Bend { rate, extent, .. } => {
                c.check("rate", Finite, &[*rate])?;
                c.check("extent", Positive, &[*extent])
            }
            SerdeNode::Displace {
                pattern,
                frequency,
                amplitude,
                octaves,
                ..
            } => check_displace(c, *pattern, *frequency, *amplitude, *octaves),
        }
    }

    /// The user-given name of a primitive.
    fn name(&self) -> Option<&str> {
        match self {
            SerdeNode::Revolve { name, .. }
            | SerdeNode::Extrude { name, .. }
            | SerdeNode::Wgsl { name, .. }
            | SerdeNode::Heightfield { name, .. } => name.as_deref(),
            _ => None,
        }
    }

    /// The material a primitive names, if any.
    fn material(&self) -> Option<&str> {
        match self {
            SerdeNode::Revolve { material, .. }
            | SerdeNode::Extrude { material, .. }
            | SerdeNode::Wgsl { material, .. }
            | SerdeNode::Heightfield { material, .. } => material.as_deref(),
            _ => None,
        }
    }
}
fn extend(path: &[String], key: &str) -> Vec<String> {
    let mut path = path.to_vec();
    path.push(key.to_owned());
    path
}

fn non_empty(c: &Checker<'_>, children: &[Node]) -> Result<(), NodeError> {
    if children.is_empty() {
        Err(c.fail("children", "is empty: give at least one child"))
    } else {
        Ok(())
    }
}

impl Profile {
    /// The profile's row, and its scene values in the order of the row's
    /// keys ([`ProfileSpec::scene_keys`]).
    pub(crate) fn shape(&self) -> (&'static ProfileSpec, Vec<&[f32]>) {
        (self.row, self.values.iter().map(Vec::as_slice).collect())
    }

    fn validate(&self, c: &Checker<'_>) -> Result<(), NodeError> {
        let (row, values) = self.shape();
        c.table(row.check(&values))
    }
}

/// A `wgsl` node: a file, a WGSL identifier not in vkmarch's own namespaces,
/// and a Lipschitz bound of at least 1.
fn check_wgsl(
    c: &Checker<'_>,
    file: &str,
    function: &str,
    lipschitz: f32,
) -> Result<(), NodeError> {
    if file.trim().is_empty() {
        return Err(c.fail("file", "names no file"));
    }
    let valid_identifier = function
        .chars()
        .next()
        .is_some_and(|ch| ch.is_ascii_alphabetic() || ch == '_')
        && function
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '_');
    if !valid_identifier {
        return Err(c.fail("function", format!("{function:?} is not a WGSL identifier")));
    }
    if function.starts_with("vkm_")
        || function.starts_with("sd_")
        || function.starts_with("op_")
        || function.starts_with("dom_")
        || function.starts_with("noise_")
        || function.starts_with("sd2_")
    {
        return Err(c.fail(
                "function",
                "names starting with vkm_, sd_, sd2_, op_, dom_ or noise_ are reserved for vkmarch's own library",
            ));
    }
    if !(lipschitz.is_finite() && lipschitz >= 1.0) {
        return Err(c.fail(
            "lipschitz",
            format!("must be a finite number of at least 1, got {lipschitz}"),
        ));
    }
    Ok(())
}

/// `repeat`: a period along at least one axis, and a bounded count.
fn check_repeat(
    c: &Checker<'_>,
    period: &[f32; 3],
    count: Option<&[u32; 3]>,
) -> Result<(), NodeError> {
    c.check("period", NonNegativeAll, period)?;
    if period.iter().all(|v| *v == 0.0) {
        return Err(c.fail(
            "period",
            "repeats along no axis: give at least one period above 0",
        ));
    }
    if let Some(count) = count {
        if count.iter().any(|n| *n > 1_000_000) {
            return Err(c.fail(
                "count",
                format!("at most 1000000 copies per side, got {count:?}"),
            ));
        }
    }
    Ok(())
}

/// `mirror`: axes among x, y and z.
fn check_mirror(c: &Checker<'_>, axes: &str) -> Result<(), NodeError> {
    if axes.is_empty() || !axes.chars().all(|ch| matches!(ch, 'x' | 'y' | 'z')) {
        return Err(c.fail(
            "axes",
            format!("must name axes among x, y and z, like \"xz\"; got {axes:?}"),
        ));
    }
    Ok(())
}

/// `displace`: finite values, and octaves only for fbm, 1 to 16 of them.
fn check_displace(
    c: &Checker<'_>,
    pattern: DisplacePattern,
    frequency: f32,
    amplitude: f32,
    octaves: Option<u32>,
) -> Result<(), NodeError> {
    c.check("frequency", Finite, &[frequency])?;
    c.check("amplitude", Finite, &[amplitude])?;
    match (pattern, octaves) {
        (DisplacePattern::Sines, Some(_)) => {
            Err(c.fail("octaves", "only the fbm pattern has octaves"))
        }
        (DisplacePattern::Fbm, Some(n)) if !(1..=16).contains(&n) => {
            Err(c.fail("octaves", format!("must be between 1 and 16, got {n}")))
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::shapes;

    /// A scene file's keys, each with distinct numbers, and those numbers.
    fn distinct_values(keys: &[&shapes::Key], widths: &[usize]) -> (String, Vec<Vec<f32>>) {
        let values: Vec<Vec<f32>> = widths
            .iter()
            .enumerate()
            .map(|(i, width)| (0..*width).map(|lane| (10 * i + lane + 1) as f32).collect())
            .collect();
        let toml = keys
            .iter()
            .zip(&values)
            .map(|(key, value)| match value.as_slice() {
                [scalar] => format!("{} = {scalar:?}\n", key.name),
                vector => format!("{} = {vector:?}\n", key.name),
            })
            .collect();
        (toml, values)
    }

    /// Each row's keys, parsed from a scene file, reach its row in its order:
    /// a variant whose shape arm lists its values out of order fails here.
    #[test]
    fn every_row_reads_its_keys_from_its_node() {
        for row in shapes::SHAPES {
            let (keys, widths) = (row.scene_keys(), row.scene_widths());
            let (toml, expected) = distinct_values(&keys, &widths);
            let node: Node = toml::from_str(&format!("type = {:?}\n{toml}", row.kind))
                .unwrap_or_else(|e| panic!("{}: {e}", row.kind));
            let (found, values) = node.shape().expect("a row's node has shape values");
            assert_eq!(found.kind, row.kind);
            assert_eq!(values, expected, "{}", row.kind);
            // The values meet every key's rule, so only the row's relation
            // may refuse them; it panics if it names a key the row lacks.
            if let Err(failure) = found.check(&values) {
                assert!(row.relation.is_some(), "{}: {failure:?}", row.kind);
            }
        }
        for row in shapes::PROFILES {
            let (keys, widths) = (row.scene_keys(), row.scene_widths());
            let (toml, expected) = distinct_values(&keys, &widths);
            let text = format!(
                "type = \"extrude\"\ndepth = 1.0\n[profile]\ntype = {:?}\n{toml}",
                row.kind
            );
            let node: Node = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", row.kind));
            let Node::Serde(SerdeNode::Extrude { profile, .. }) = node else {
                unreachable!("parsed as an extrude")
            };
            let (found, values) = profile.shape();
            assert_eq!(found.kind, row.kind);
            assert_eq!(values, expected, "{}", row.kind);
            if let Err(failure) = found.check(&values) {
                assert!(row.relation.is_some(), "{}: {failure:?}", row.kind);
            }
        }
    }

    /// The list a `type` is looked up in ends with serde's own variants of
    /// [`SerdeNode`], in their order.
    #[test]
    fn serde_kinds_are_the_derived_variants() {
        let err = toml::from_str::<SerdeNode>("type = \"teapot\"").unwrap_err();
        let listed: Vec<String> = SERDE_KINDS.iter().map(|k| format!("`{k}`")).collect();
        let expected = format!(
            "unknown variant `teapot`, expected one of {}",
            listed.join(", ")
        );
        assert_eq!(err.message(), expected);
    }

    /// The primitives as hand-written serde variants were, for the test
    /// below.
    /// (named `Node`, as serde's messages name the enum).
    mod old {
        use serde::{Deserialize, Serialize};

        #[derive(Debug, Deserialize, Serialize)]
        #[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
        pub enum Node {
            Sphere {
                #[serde(default)]
                name: Option<String>,
                #[serde(default)]
                material: Option<String>,
                #[serde(default)]
                center: [f32; 3],
                radius: f32,
            },
            CappedTorus {
                #[serde(default)]
                name: Option<String>,
                #[serde(default)]
                material: Option<String>,
                #[serde(default)]
                center: [f32; 3],
                angle: f32,
                major_radius: f32,
                minor_radius: f32,
            },
            Plane {
                #[serde(default)]
                name: Option<String>,
                #[serde(default)]
                material: Option<String>,
                normal: [f32; 3],
                #[serde(default)]
                offset: f32,
            },
        }
    }
    use old::Node as Derived;

    /// A primitive read by its row fails, in TOML and in JSON, with the very
    /// error (message and position) a derived serde variant of the same
    /// fields gives, and is written back as that variant was.
    #[test]
    fn rows_read_and_write_as_derived_variants_did() {
        let tables = [
            "type = \"sphere\"\nradius = 1.0\ncenter = [1, 2, 3]\nname = \"ball\"",
            "type = \"sphere\"",
            "type = \"sphere\"\nradius = \"big\"",
            "type = \"sphere\"\nradius = [1.0]",
            "type = \"sphere\"\nradius = 1.0\ncenter = [1.0, 2.0]",
            "type = \"sphere\"\nradius = 1.0\ncenter = [1.0, 2.0, 3.0, 4.0]",
            "type = \"sphere\"\nradius = 1.0\ncentre = [0.0, 0.0, 0.0]",
            "type = \"sphere\"\nradius = 1.0\nname = 5",
            "radius = 1.0\ntype = \"sphere\"\nmaterial = \"gold\"",
            "type = \"capped-torus\"\nmajor_radius = 1.0",
            "type = \"capped-torus\"\nangle = 90\nmajor_radius = 1.0\nminor_radius = 0.5",
            "type = \"plane\"\nnormal = [0.0, 1.0, 0.0]",
            "type = \"plane\"\noffset = 1.0",
            "type = \"plane\"\nnormal = [0.0, 1.0, 0.0]\noffset = true",
        ];
        for table in tables {
            let document = format!("[object]\n{table}\n");
            let ours = toml::from_str::<toml::Table>(&document).map(|_| ());
            assert!(ours.is_ok(), "{table}");
            let row = toml::from_str::<Wrapped<Node>>(&document);
            let derived = toml::from_str::<Wrapped<Derived>>(&document);
            match (&row, &derived) {
                (Ok(row), Ok(derived)) => {
                    assert_eq!(
                        toml::to_string(row).unwrap(),
                        toml::to_string(derived).unwrap()
                    );
                    let json = serde_json::to_string(row).unwrap();
                    assert_eq!(json, serde_json::to_string(derived).unwrap());
                    let back: Wrapped<Node> = serde_json::from_str(&json).unwrap();
                    assert_eq!(&back, row);
                }
                (Err(row), Err(derived)) => assert_eq!(row.to_string(), derived.to_string()),
                _ => panic!("{table}: {row:?} but {derived:?}"),
            }
            let json = serde_json::to_string(&toml::from_str::<toml::Value>(&document).unwrap())
                .unwrap()
                .replace("\"radius\":1.0", "\"radius\":1.0,\"name\":null");
            let row = serde_json::from_str::<Wrapped<Node>>(&json).map(|_| ());
            let derived = serde_json::from_str::<Wrapped<Derived>>(&json).map(|_| ());
            assert_eq!(
                row.map_err(|e| e.to_string()),
                derived.map_err(|e| e.to_string()),
                "{json}"
            );
        }
        let array = "[[\"sphere\", \"ball\"]]";
        let row = serde_json::from_str::<Vec<Node>>(array).map(|_| ());
        let derived = serde_json::from_str::<Vec<Derived>>(array).map(|_| ());
        assert_eq!(
            row.map_err(|e| e.to_string()),
            derived.map_err(|e| e.to_string())
        );
    }

    #[derive(Debug, PartialEq, Deserialize, Serialize)]
    #[serde(deny_unknown_fields)]
    struct Wrapped<T> {
        object: T,
    }

    /// docs/scene-format.md has a section for every primitive of the table,
    /// naming each of its keys.
    #[test]
    fn the_scene_format_documents_every_row() {
        let doc = include_str!("../../docs/scene-format.md");
        for row in shapes::SHAPES {
            let heading = format!("#### `{}`\n", row.kind);
            let start = doc.find(&heading).unwrap_or_else(|| panic!("no {heading}"));
            let section = &doc[start + heading.len()..];
            let section = &section[..section.find("\n#").unwrap_or(section.len())];
            for key in row.keys {
                assert!(section.contains(key.name), "{}: {}", row.kind, key.name);
            }
        }
    }
}
