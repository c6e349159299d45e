//! The object tree of a scene file: primitives, operations on distances and
//! operations on space, as serde types (TOML or JSON, `type = "..."` tags,
//! unknown keys rejected), and their validation. Sizes are full extents (a box
//! of size 2 is 2 wide); angles are in degrees.

use serde::{Deserialize, Serialize};

use super::check::Check::{
    self, Finite, NonNegative, NonNegativeAll, NonZero, Positive, PositiveAll,
};
use crate::sdf::shapes::{self, KeyFailure, ProfileSpec, ShapeSpec};

/// How deep an object tree may nest.
pub(crate) const MAX_DEPTH: usize = 64;

/// A node of the object tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Node {
    /// A sphere.
    Sphere {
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
        /// Radius, above 0.
        radius: f32,
    },
    /// An axis-aligned box.
    Box {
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
        /// Full extents along x, y and z, each above 0.
        size: [f32; 3],
    },
    /// A box with rounded edges and corners, within its size.
    RoundBox {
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
        /// Full extents along x, y and z, each above 0, rounding included.
        size: [f32; 3],
        /// Radius of the rounded edges, above 0 and at most half the smallest size.
        radius: f32,
    },
    /// The edges of a box: twelve square bars.
    BoxFrame {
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
        /// Full extents along x, y and z, each above 0.
        size: [f32; 3],
        /// Half a bar's width, above 0.
        thickness: f32,
    },
    /// A ring in the xz plane.
    Torus {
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
        /// From the centre to the middle of the tube, above 0.
        major_radius: f32,
        /// The tube's radius, above 0.
        minor_radius: f32,
    },
    /// A torus cut to an arc of `angle` degrees, symmetric about +y.
    CappedTorus {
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
        /// Degrees of arc kept, in (0, 360], centred on +y.
        angle: f32,
        /// From the centre to the middle of the tube, above 0.
        major_radius: f32,
        /// The tube's radius, above 0.
        minor_radius: f32,
    },
    /// A chain link: a torus stretched by `length` along y.
    Link {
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
        /// Length of the straight parts, along y, at least 0.
        length: f32,
        /// From each end's centre to the middle of the tube, above 0.
        major_radius: f32,
        /// The tube's radius, above 0.
        minor_radius: f32,
    },
    /// An infinite cylinder along y.
    Cylinder {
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
        /// Radius, above 0.
        radius: f32,
    },
    /// A cylinder along y with flat ends.
    CappedCylinder {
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
        /// Radius, above 0.
        radius: f32,
        /// Full height along y, above 0.
        height: f32,
    },
    /// A capped cylinder along y with rounded rims.
    RoundedCylinder {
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
        /// Radius, above 0, rounding included.
        radius: f32,
        /// Radius of the rounded rims, at least 0, inside the radius and height.
        rounding: f32,
        /// Full height along y, above 0, rounding included.
        height: f32,
    },
    /// A cone with its tip at the centre, opening downwards (-y) at
    /// `angle` degrees from its axis, `height` tall.
    Cone {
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
        /// Degrees between the axis and the side, in (0, 90).
        angle: f32,
        /// From the tip to the base, above 0.
        height: f32,
    },
    /// A cone cut to a frustum along y, flat at both ends.
    CappedCone {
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
        /// Full height along y, above 0.
        height: f32,
        /// Radius at y = -height/2, at least 0.
        bottom_radius: f32,
        /// Radius at y = +height/2, at least 0; not both radii 0.
        top_radius: f32,
    },
    /// A segment from `a` to `b` grown by `radius`; it has no `center`.
    Capsule {
        /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
        /// counting primitives in tree order.
        #[serde(default)]
        name: Option<String>,
        /// The `[materials.NAME]` it is made of; absent, `shading.color`.
        #[serde(default)]
        material: Option<String>,
        /// One end of the segment at the capsule's core.
        a: [f32; 3],
        /// The other end.
        b: [f32; 3],
        /// Distance from the segment to the surface, above 0.
        radius: f32,
    },
    /// The half-space `dot(p, normal) + offset <= 0`.
    Plane {
        /// Its object name, as cryptomatte lists it; absent, `<type><id>`, ids
        /// counting primitives in tree order.
        #[serde(default)]
        name: Option<String>,
        /// The `[materials.NAME]` it is made of; absent, `shading.color`.
        #[serde(default)]
        material: Option<String>,
        /// Points out of the solid side; any non-zero length (normalised).
        normal: [f32; 3],
        /// The solid is `dot(p, n) + offset <= 0`, `n` the unit normal; 0 by default.
        #[serde(default)]
        offset: f32,
    },
    /// A hexagonal prism along z.
    HexPrism {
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
        /// From the axis to the middle of a side, above 0.
        radius: f32,
        /// Full length along z, above 0.
        height: f32,
    },
    /// A triangular prism along z (a distance bound).
    TriPrism {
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
        /// Circumradius of the triangle, above 0.
        radius: f32,
        /// Full length along z, above 0.
        height: f32,
    },
    /// A regular octahedron, its corners on the axes.
    Octahedron {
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
        /// From the centre to each corner, above 0.
        size: f32,
    },
    /// A pyramid on a square base of side 1 in the xz plane at the centre.
    Pyramid {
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
        /// From the base to the apex, above 0.
        height: f32,
    },
    /// An ellipsoid (a distance bound).
    Ellipsoid {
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
        /// Semi-axes along x, y and z, each above 0.
        radii: [f32; 3],
    },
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
        children: Vec<Node>,
    },
    /// Inside every child.
    Intersection {
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// The first child minus every other child.
    Subtraction {
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// Inside exactly one of the children.
    Xor {
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// A union whose seams blend, by a polynomial smooth minimum.
    SmoothUnion {
        /// Blend radius, above 0: how far from the seam the surfaces blend.
        radius: f32,
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// An intersection whose seams blend.
    SmoothIntersection {
        /// Blend radius, above 0.
        radius: f32,
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// A subtraction whose seams blend.
    SmoothSubtraction {
        /// Blend radius, above 0.
        radius: f32,
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// A union with a 45-degree chamfer along its seams.
    ChamferUnion {
        /// Chamfer size, above 0: a 45-degree bevel along the seam.
        radius: f32,
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// An intersection with a 45-degree chamfer along its seams.
    ChamferIntersection {
        /// Chamfer size, above 0.
        radius: f32,
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// A subtraction with a 45-degree chamfer along its seams.
    ChamferSubtraction {
        /// Chamfer size, above 0.
        radius: f32,
        /// The nodes combined, at least one.
        children: Vec<Node>,
    },
    /// Inflates the child by `radius`.
    Round {
        /// How far the surface moves out, above 0.
        radius: f32,
        /// The node it modifies.
        child: Box<Node>,
    },
    /// Hollows the child into a shell `thickness` thick (nestable).
    Onion {
        /// The shell's thickness, above 0.
        thickness: f32,
        /// The node it modifies.
        child: Box<Node>,
    },
    /// Stretches the child by `length` along each axis, keeping its ends.
    Elongate {
        /// Length inserted along x, y and z, each at least 0.
        length: [f32; 3],
        /// The node it modifies.
        child: Box<Node>,
    },
    /// Moves the child by `offset`.
    Translate {
        /// How far the child moves.
        offset: [f32; 3],
        /// The node it modifies.
        child: Box<Node>,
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
        child: Box<Node>,
    },
    /// Uniform (a number, exact) or non-uniform (three numbers, a bound) scale.
    Scale {
        /// A number (exact) or three, one per axis (a bound); each above 0.
        factor: ScaleFactor,
        /// The node it modifies.
        child: Box<Node>,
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
        child: Box<Node>,
    },
    /// Mirrors the child about the planes x = 0, y = 0, z = 0 named in `axes`.
    Mirror {
        /// Some of `x`, `y` and `z`, e.g. `"xz"`.
        axes: String,
        /// The node it modifies.
        child: Box<Node>,
    },
    /// `count` copies of the child around the y axis.
    PolarRepeat {
        /// Copies around the circle, 1 to 10000.
        count: u32,
        /// The node it modifies.
        child: Box<Node>,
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
        child: Box<Node>,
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
        child: Box<Node>,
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
        child: Box<Node>,
    },
}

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

/// A 2D shape for `revolve` and `extrude`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Profile {
    /// A disc.
    Circle {
        /// Where its centre is in the profile's plane; the origin by default.
        #[serde(default)]
        center: [f32; 2],
        /// Radius, above 0.
        radius: f32,
    },
    /// An axis-aligned rectangle.
    Rect {
        /// Where its centre is in the profile's plane; the origin by default.
        #[serde(default)]
        center: [f32; 2],
        /// Full extents along the plane's two axes, each above 0.
        size: [f32; 2],
    },
    /// A rectangle with rounded corners, within its size.
    RoundedRect {
        /// Where its centre is in the profile's plane; the origin by default.
        #[serde(default)]
        center: [f32; 2],
        /// Full extents along the plane's two axes, each above 0.
        size: [f32; 2],
        /// Radius of the corners, above 0 and at most half the smaller size.
        radius: f32,
    },
    /// A regular hexagon.
    Hexagon {
        /// Where its centre is in the profile's plane; the origin by default.
        #[serde(default)]
        center: [f32; 2],
        /// From its centre to the middle of a side, above 0.
        radius: f32,
    },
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
            Node::Sphere { .. } => "sphere",
            Node::Box { .. } => "box",
            Node::RoundBox { .. } => "round-box",
            Node::BoxFrame { .. } => "box-frame",
            Node::Torus { .. } => "torus",
            Node::CappedTorus { .. } => "capped-torus",
            Node::Link { .. } => "link",
            Node::Cylinder { .. } => "cylinder",
            Node::CappedCylinder { .. } => "capped-cylinder",
            Node::RoundedCylinder { .. } => "rounded-cylinder",
            Node::Cone { .. } => "cone",
            Node::CappedCone { .. } => "capped-cone",
            Node::Capsule { .. } => "capsule",
            Node::Plane { .. } => "plane",
            Node::HexPrism { .. } => "hex-prism",
            Node::TriPrism { .. } => "tri-prism",
            Node::Octahedron { .. } => "octahedron",
            Node::Pyramid { .. } => "pyramid",
            Node::Ellipsoid { .. } => "ellipsoid",
            Node::Revolve { .. } => "revolve",
            Node::Extrude { .. } => "extrude",
            Node::Wgsl { .. } => "wgsl",
            Node::Heightfield { .. } => "heightfield",
            Node::Union { .. } => "union",
            Node::Intersection { .. } => "intersection",
            Node::Subtraction { .. } => "subtraction",
            Node::Xor { .. } => "xor",
            Node::SmoothUnion { .. } => "smooth-union",
            Node::SmoothIntersection { .. } => "smooth-intersection",
            Node::SmoothSubtraction { .. } => "smooth-subtraction",
            Node::ChamferUnion { .. } => "chamfer-union",
            Node::ChamferIntersection { .. } => "chamfer-intersection",
            Node::ChamferSubtraction { .. } => "chamfer-subtraction",
            Node::Round { .. } => "round",
            Node::Onion { .. } => "onion",
            Node::Elongate { .. } => "elongate",
            Node::Translate { .. } => "translate",
            Node::Rotate { .. } => "rotate",
            Node::Scale { .. } => "scale",
            Node::Repeat { .. } => "repeat",
            Node::Mirror { .. } => "mirror",
            Node::PolarRepeat { .. } => "polar-repeat",
            Node::Twist { .. } => "twist",
            Node::Bend { .. } => "bend",
            Node::Displace { .. } => "displace",
        }
    }

    /// Child nodes with the key path to each, in evaluation order.
    pub(crate) fn children(&self) -> Vec<(Vec<String>, &Node)> {
        match self {
            Node::Union { children }
            | Node::Intersection { children }
            | Node::Subtraction { children }
            | Node::Xor { children }
            | Node::SmoothUnion { children, .. }
            | Node::SmoothIntersection { children, .. }
            | Node::SmoothSubtraction { children, .. }
            | Node::ChamferUnion { children, .. }
            | Node::ChamferIntersection { children, .. }
            | Node::ChamferSubtraction { children, .. } => children
                .iter()
                .enumerate()
                .map(|(i, c)| (vec!["children".to_owned(), i.to_string()], c))
                .collect(),
            Node::Round { child, .. }
            | Node::Onion { child, .. }
            | Node::Elongate { child, .. }
            | Node::Translate { child, .. }
            | Node::Rotate { child, .. }
            | Node::Scale { child, .. }
            | Node::Repeat { child, .. }
            | Node::Mirror { child, .. }
            | Node::PolarRepeat { child, .. }
            | Node::Twist { child, .. }
            | Node::Bend { child, .. }
            | Node::Displace { child, .. } => vec![(vec!["child".to_owned()], child.as_ref())],
            _ => Vec::new(),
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
        use std::slice::from_ref as one;
        let values: Vec<&[f32]> = match self {
            Node::Sphere { center, radius, .. } | Node::Cylinder { center, radius, .. } => {
                vec![center, one(radius)]
            }
            Node::Box { center, size, .. } => vec![center, size],
            Node::RoundBox {
                center,
                size,
                radius,
                ..
            } => vec![center, size, one(radius)],
            Node::BoxFrame {
                center,
                size,
                thickness,
                ..
            } => vec![center, size, one(thickness)],
            Node::Torus {
                center,
                major_radius,
                minor_radius,
                ..
            } => vec![center, one(major_radius), one(minor_radius)],
            Node::CappedTorus {
                center,
                angle,
                major_radius,
                minor_radius,
                ..
            } => vec![center, one(major_radius), one(minor_radius), one(angle)],
            Node::Link {
                center,
                length,
                major_radius,
                minor_radius,
                ..
            } => vec![center, one(major_radius), one(minor_radius), one(length)],
            Node::CappedCylinder {
                center,
                radius,
                height,
                ..
            }
            | Node::HexPrism {
                center,
                radius,
                height,
                ..
            }
            | Node::TriPrism {
                center,
                radius,
                height,
                ..
            } => vec![center, one(radius), one(height)],
            Node::RoundedCylinder {
                center,
                radius,
                rounding,
                height,
                ..
            } => vec![center, one(radius), one(rounding), one(height)],
            Node::Cone {
                center,
                angle,
                height,
                ..
            } => vec![center, one(angle), one(height)],
            Node::CappedCone {
                center,
                height,
                bottom_radius,
                top_radius,
                ..
            } => vec![center, one(height), one(bottom_radius), one(top_radius)],
            Node::Capsule { a, b, radius, .. } => vec![a, b, one(radius)],
            Node::Plane { normal, offset, .. } => vec![normal, one(offset)],
            Node::Octahedron { center, size, .. } => vec![center, one(size)],
            Node::Pyramid { center, height, .. } => vec![center, one(height)],
            Node::Ellipsoid { center, radii, .. } => vec![center, radii],
            _ => return None,
        };
        let row = shapes::shape(self.kind()).expect("a primitive with shape values has a row");
        Some((row, values))
    }

    fn validate_own(&self, c: &Checker<'_>) -> Result<(), NodeError> {
        if let Some((row, values)) = self.shape() {
            return c.table(row.check(&values));
        }
        match self {
            Node::Revolve {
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
            Node::Extrude {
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
            Node::Heightfield {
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
            Node::Wgsl {
                file,
                function,
                lipschitz,
                ..
            } => check_wgsl(c, file, function, *lipschitz),
            Node::Union { children }
            | Node::Intersection { children }
            | Node::Subtraction { children }
            | Node::Xor { children } => non_empty(c, children),
            Node::SmoothUnion { radius, children }
            | Node::SmoothIntersection { radius, children }
            | Node::SmoothSubtraction { radius, children }
            | Node::ChamferUnion { radius, children }
            | Node::ChamferIntersection { radius, children }
            | Node::ChamferSubtraction { radius, children } => {
                c.check("radius", Positive, &[*radius])?;
                non_empty(c, children)
            }
            Node::Round { radius, .. } => c.check("radius", Positive, &[*radius]),
            Node::Onion { thickness, .. } => c.check("thickness", Positive, &[*thickness]),
            Node::Elongate { length, .. } => c.check("length", NonNegativeAll, length),
            Node::Translate { offset, .. } => c.check("offset", Finite, offset),
            Node::Rotate {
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
            Node::Scale { factor, .. } => match factor {
                ScaleFactor::Uniform(s) => c.check("factor", Positive, &[*s]),
                ScaleFactor::PerAxis(s) => c.check("factor", PositiveAll, s),
            },
            Node::Repeat { period, count, .. } => check_repeat(c, period, count.as_ref()),
            Node::Mirror { axes, .. } => check_mirror(c, axes),
            Node::PolarRepeat { count, .. } => {
                if (1..=10_000).contains(count) {
                    Ok(())
                } else {
                    Err(c.fail("count", format!("must be between 1 and 10000, got {count}")))
                }
            }
            Node::Twist { rate, extent, .. } | Node::Bend { rate, extent, .. } => {
                c.check("rate", Finite, &[*rate])?;
                c.check("extent", Positive, &[*extent])
            }
            Node::Displace {
                pattern,
                frequency,
                amplitude,
                octaves,
                ..
            } => check_displace(c, *pattern, *frequency, *amplitude, *octaves),
            // The table of shapes checked its primitives above.
            _ => Ok(()),
        }
    }

    /// The user-given name of a primitive.
    pub(crate) fn name(&self) -> Option<&str> {
        match self {
            Node::Sphere { name, .. }
            | Node::Box { name, .. }
            | Node::RoundBox { name, .. }
            | Node::BoxFrame { name, .. }
            | Node::Torus { name, .. }
            | Node::CappedTorus { name, .. }
            | Node::Link { name, .. }
            | Node::Cylinder { name, .. }
            | Node::CappedCylinder { name, .. }
            | Node::RoundedCylinder { name, .. }
            | Node::Cone { name, .. }
            | Node::CappedCone { name, .. }
            | Node::Capsule { name, .. }
            | Node::Plane { name, .. }
            | Node::HexPrism { name, .. }
            | Node::TriPrism { name, .. }
            | Node::Octahedron { name, .. }
            | Node::Pyramid { name, .. }
            | Node::Ellipsoid { name, .. }
            | Node::Revolve { name, .. }
            | Node::Extrude { name, .. }
            | Node::Wgsl { name, .. }
            | Node::Heightfield { name, .. } => name.as_deref(),
            _ => None,
        }
    }

    /// The material a primitive names, if any.
    pub(crate) fn material(&self) -> Option<&str> {
        match self {
            Node::Sphere { material, .. }
            | Node::Box { material, .. }
            | Node::RoundBox { material, .. }
            | Node::BoxFrame { material, .. }
            | Node::Torus { material, .. }
            | Node::CappedTorus { material, .. }
            | Node::Link { material, .. }
            | Node::Cylinder { material, .. }
            | Node::CappedCylinder { material, .. }
            | Node::RoundedCylinder { material, .. }
            | Node::Cone { material, .. }
            | Node::CappedCone { material, .. }
            | Node::Capsule { material, .. }
            | Node::Plane { material, .. }
            | Node::HexPrism { material, .. }
            | Node::TriPrism { material, .. }
            | Node::Octahedron { material, .. }
            | Node::Pyramid { material, .. }
            | Node::Ellipsoid { material, .. }
            | Node::Revolve { material, .. }
            | Node::Extrude { material, .. }
            | Node::Wgsl { material, .. }
            | Node::Heightfield { material, .. } => material.as_deref(),
            _ => None,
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
        use std::slice::from_ref as one;
        let (kind, values): (_, Vec<&[f32]>) = match self {
            Profile::Circle { center, radius } => ("circle", vec![center, one(radius)]),
            Profile::Rect { center, size } => ("rect", vec![center, size]),
            Profile::RoundedRect {
                center,
                size,
                radius,
            } => ("rounded-rect", vec![center, size, one(radius)]),
            Profile::Hexagon { center, radius } => ("hexagon", vec![center, one(radius)]),
        };
        (
            shapes::profile(kind).expect("every profile has a row"),
            values,
        )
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
            let Node::Extrude { profile, .. } = node else {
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
}
