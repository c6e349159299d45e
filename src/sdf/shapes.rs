//! The table of shapes: each primitive and each 2D profile described once —
//! its scene keys with the rule each must meet and the parameter each
//! becomes, its parameters and where they sit in the parameter block, the
//! catalogue function that both the generated WGSL and the CPU evaluation
//! call, its Lipschitz factor and its bounding ball. Validation checks a
//! scene's values by this table, the compiler packs them by it, the WGSL
//! generator writes the call from it, the CPU evaluator and the bounding
//! spheres read the block through it, so neither a shape's rules nor its
//! slot layout is written anywhere else.
//!
//! A row's `keys` are the scene file's keys of its primitive, each with
//! its rule and its default: `node.rs` reads a primitive's
//! table by them (there is no serde type per primitive), in the order the
//! scene format lists them, which is the order they are checked and
//! written back and the order `Node::shape` hands their values over.
//!
//! A row's `params` are the catalogue function's arguments after the point,
//! in order and under the names the function gives them (the twin test in
//! `catalogue.rs` holds every row to `sdf.wgsl`'s signature). Its `eval` is
//! the Rust twin's call reading those arguments in the same order
//! ([`Args::arg`]); `shape_rows_read_their_params_in_order` checks that.

use glam::{DVec2, DVec3, Vec2, Vec3};

use super::bounds::{Bound, Named};
use super::catalogue::*;
use crate::sdf::check::Check;

/// The lanes of a slot that a parameter fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lanes {
    X,
    Y,
    Z,
    W,
    Xy,
    Zw,
    Xyz,
}

impl Lanes {
    pub fn first(self) -> usize {
        match self {
            Lanes::X | Lanes::Xy | Lanes::Xyz => 0,
            Lanes::Y => 1,
            Lanes::Z | Lanes::Zw => 2,
            Lanes::W => 3,
        }
    }

    pub fn width(self) -> usize {
        match self {
            Lanes::X | Lanes::Y | Lanes::Z | Lanes::W => 1,
            Lanes::Xy | Lanes::Zw => 2,
            Lanes::Xyz => 3,
        }
    }

    /// The WGSL swizzle that reads these lanes of a `vec4<f32>`.
    pub fn swizzle(self) -> &'static str {
        match self {
            Lanes::X => "x",
            Lanes::Y => "y",
            Lanes::Z => "z",
            Lanes::W => "w",
            Lanes::Xy => "xy",
            Lanes::Zw => "zw",
            Lanes::Xyz => "xyz",
        }
    }
}

/// A named parameter: its slot, counted from the node's (or the profile's)
/// first, and its lanes there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Param {
    pub name: &'static str,
    pub slot: usize,
    pub lanes: Lanes,
}

const fn param(name: &'static str, slot: usize, lanes: Lanes) -> Param {
    Param { name, slot, lanes }
}

/// Where a primitive's function is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// At `p - center`, the centre in slot 0's xyz.
    Local,
    /// At `p` itself.
    World,
}

/// How a scene value becomes the parameter it fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToParam {
    /// As it is.
    Same(&'static str),
    /// Halved, lane by lane: full extents to half extents.
    Half(&'static str),
    /// Divided by its length.
    Unit(&'static str),
    /// An angle in degrees to its (sine, cosine).
    SinCos(&'static str),
    /// An angle in degrees to the (sine, cosine) of its half.
    HalfSinCos(&'static str),
}

impl ToParam {
    /// The parameter filled.
    pub fn param(self) -> &'static str {
        match self {
            ToParam::Same(name)
            | ToParam::Half(name)
            | ToParam::Unit(name)
            | ToParam::SinCos(name)
            | ToParam::HalfSinCos(name) => name,
        }
    }

    fn convert(self, value: &[f32]) -> Vec<f32> {
        let sin_cos = |degrees: f32| {
            let radians = degrees.to_radians();
            vec![radians.sin(), radians.cos()]
        };
        match self {
            ToParam::Same(_) => value.to_vec(),
            ToParam::Half(_) => value.iter().map(|x| 0.5 * x).collect(),
            ToParam::Unit(_) => {
                let v = Vec3::from_slice(value).normalize();
                v.to_array().to_vec()
            }
            ToParam::SinCos(_) => sin_cos(value[0]),
            ToParam::HalfSinCos(_) => sin_cos(0.5 * value[0]),
        }
    }

    /// Numbers the scene gives for a parameter `lanes` wide.
    pub(crate) fn scene_width(self, lanes: Lanes) -> usize {
        match self {
            ToParam::SinCos(_) | ToParam::HalfSinCos(_) => 1,
            _ => lanes.width(),
        }
    }
}

/// A key of a scene file's primitive: the rule its value must meet, and the
/// parameter it becomes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    pub name: &'static str,
    pub(crate) check: Check,
    pub to: ToParam,
    /// Absent, each of its numbers is this; without one, the key is required.
    pub default: Option<f32>,
}

const fn key(name: &'static str, check: Check, to: ToParam) -> Key {
    Key {
        name,
        check,
        to,
        default: None,
    }
}

impl Key {
    /// The key with a value for when it is absent.
    const fn or(self, default: f32) -> Key {
        Key {
            default: Some(default),
            ..self
        }
    }
}

/// A broken rule: the key to blame, and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct KeyFailure {
    pub key: &'static str,
    pub message: String,
}

/// A primitive's scene values, by key name.
pub(crate) struct SceneValues<'a> {
    keys: Vec<&'static Key>,
    values: &'a [&'a [f32]],
}

impl SceneValues<'_> {
    /// The first number of the value of `key`.
    pub(crate) fn scalar(&self, key: &str) -> f32 {
        self.vector(key)[0]
    }

    /// The value of `key`.
    pub(crate) fn vector(&self, key: &str) -> &[f32] {
        let index = self.keys.iter().position(|k| k.name == key);
        self.values[index.unwrap_or_else(|| panic!("a relation names its row's key {key}"))]
    }
}

/// A rule across a primitive's keys, checked once each key meets its own.
pub(crate) type Relation = fn(&SceneValues) -> Result<(), KeyFailure>;

/// One primitive of the catalogue.
pub struct ShapeSpec {
    /// The scene file's `type`.
    pub kind: &'static str,
    /// The catalogue function (WGSL and Rust alike).
    pub function: &'static str,
    pub frame: Frame,
    /// The scene file's keys after `center`, in the order the scene format
    /// lists them, which is the order they are checked and written.
    pub keys: &'static [Key],
    pub(crate) relation: Option<Relation>,
    /// The function's arguments after the point.
    pub params: &'static [Param],
    /// The Rust twin's call at the (local) point.
    pub eval: fn(Vec3, &mut Args) -> f32,
    /// The field's gradient bound: 1 for exact distances and for the bounds
    /// the catalogue marks (they understate the distance).
    pub lipschitz: f32,
    /// A ball holding the solid (see `bounds`' module doc); `None` for an
    /// unbounded shape or values validation does not allow.
    pub(crate) bound: fn(&Named) -> Option<Bound>,
}

/// One 2D profile of `revolve` and `extrude`: its centre is in the xy of
/// the profile's first slot, and it always takes [`PROFILE_SLOTS`] slots.
pub struct ProfileSpec {
    pub kind: &'static str,
    pub function: &'static str,
    /// The scene file's keys after `center`, in the order the scene format
    /// lists them, which is the order they are checked and written.
    pub keys: &'static [Key],
    pub(crate) relation: Option<Relation>,
    pub params: &'static [Param],
    pub eval: fn(Vec2, &mut Args) -> f32,
    /// The profile's farthest point (about its centre) from (-out, 0), for
    /// out >= 0.
    pub(crate) reach: fn(&Named, f64) -> Option<f64>,
}

/// Slots of a profile, whatever its parameters.
pub const PROFILE_SLOTS: usize = 2;

impl ShapeSpec {
    /// Slots the shape's parameters take.
    pub fn slots(&self) -> usize {
        slots_of(self.params)
    }

    /// The scene file's keys, `center` first in the local frame.
    pub fn scene_keys(&self) -> Vec<&'static Key> {
        let centre = (self.frame == Frame::Local).then_some(&CENTRE_KEY);
        centre.into_iter().chain(self.keys).collect()
    }

    /// The parameters, `center` first in the local frame.
    fn all_params(&self) -> Vec<&'static Param> {
        let centre = (self.frame == Frame::Local).then_some(&CENTRE);
        centre.into_iter().chain(self.params).collect()
    }

    /// How many numbers the scene gives for each of [`Self::scene_keys`].
    pub(crate) fn scene_widths(&self) -> Vec<usize> {
        scene_widths(&self.scene_keys(), &self.all_params())
    }

    /// Checks a primitive's scene values, given in [`Self::scene_keys`]'
    /// order: each key's rule in turn, then the row's relation.
    pub(crate) fn check(&self, values: &[&[f32]]) -> Result<(), KeyFailure> {
        check(self.scene_keys(), self.relation, values)
    }

    /// The parameter block of a primitive's scene values, given in
    /// [`Self::scene_keys`]' order. Lanes no parameter fills are 0.
    pub fn pack(&self, values: &[&[f32]]) -> Vec<[f32; 4]> {
        let mut slots = vec![[0.0; 4]; self.slots()];
        pack(&mut slots, &self.scene_keys(), &self.all_params(), values);
        slots
    }
}

impl ProfileSpec {
    /// The scene file's keys, `center` first.
    pub fn scene_keys(&self) -> Vec<&'static Key> {
        std::iter::once(&PROFILE_CENTRE_KEY)
            .chain(self.keys)
            .collect()
    }

    fn all_params(&self) -> Vec<&'static Param> {
        std::iter::once(&PROFILE_CENTRE)
            .chain(self.params)
            .collect()
    }

    /// How many numbers the scene gives for each of [`Self::scene_keys`].
    pub(crate) fn scene_widths(&self) -> Vec<usize> {
        scene_widths(&self.scene_keys(), &self.all_params())
    }

    /// Checks a profile's scene values, given in [`Self::scene_keys`]' order.
    pub(crate) fn check(&self, values: &[&[f32]]) -> Result<(), KeyFailure> {
        check(self.scene_keys(), self.relation, values)
    }

    /// The profile's [`PROFILE_SLOTS`] slots of its scene values, given in
    /// [`Self::scene_keys`]' order.
    pub fn pack(&self, values: &[&[f32]]) -> [[f32; 4]; PROFILE_SLOTS] {
        let mut slots = [[0.0; 4]; PROFILE_SLOTS];
        pack(&mut slots, &self.scene_keys(), &self.all_params(), values);
        slots
    }
}

fn check(
    keys: Vec<&'static Key>,
    relation: Option<Relation>,
    values: &[&[f32]],
) -> Result<(), KeyFailure> {
    assert_eq!(keys.len(), values.len(), "one value per key");
    for (key, value) in keys.iter().zip(values) {
        key.check.apply(value).map_err(|message| KeyFailure {
            key: key.name,
            message,
        })?;
    }
    match relation {
        Some(relation) => relation(&SceneValues { keys, values }),
        None => Ok(()),
    }
}

/// The parameter `key` becomes.
fn filled<'p>(key: &Key, params: &[&'p Param]) -> &'p Param {
    params
        .iter()
        .find(|p| p.name == key.to.param())
        .unwrap_or_else(|| panic!("{} becomes a parameter of its row", key.name))
}

fn scene_widths(keys: &[&Key], params: &[&Param]) -> Vec<usize> {
    keys.iter()
        .map(|key| key.to.scene_width(filled(key, params).lanes))
        .collect()
}

fn pack(slots: &mut [[f32; 4]], keys: &[&Key], params: &[&Param], values: &[&[f32]]) {
    assert_eq!(keys.len(), values.len(), "one value per key");
    for (key, value) in keys.iter().zip(values) {
        let param = filled(key, params);
        assert_eq!(
            value.len(),
            key.to.scene_width(param.lanes),
            "width of {}",
            key.name
        );
        put(slots, param, &key.to.convert(value));
    }
}

const CENTRE_KEY: Key = key("center", Check::Finite, ToParam::Same("center")).or(0.0);
const PROFILE_CENTRE_KEY: Key = key("center", Check::Finite, ToParam::Same("center")).or(0.0);
const CENTRE: Param = param("center", 0, Lanes::Xyz);
const PROFILE_CENTRE: Param = param("center", 0, Lanes::Xy);

fn slots_of(params: &[Param]) -> usize {
    params.iter().map(|p| p.slot + 1).max().unwrap_or(1)
}

fn put(slots: &mut [[f32; 4]], param: &Param, value: &[f32]) {
    assert_eq!(value.len(), param.lanes.width(), "lanes of {}", param.name);
    let first = param.lanes.first();
    slots[param.slot][first..first + value.len()].copy_from_slice(value);
}

/// A parameter's value as its catalogue function takes it.
pub trait FromLanes {
    const WIDTH: usize;
    fn from_lanes(lanes: &[f32]) -> Self;
}

impl FromLanes for f32 {
    const WIDTH: usize = 1;
    fn from_lanes(lanes: &[f32]) -> Self {
        lanes[0]
    }
}

impl FromLanes for Vec2 {
    const WIDTH: usize = 2;
    fn from_lanes(lanes: &[f32]) -> Self {
        Vec2::new(lanes[0], lanes[1])
    }
}

impl FromLanes for Vec3 {
    const WIDTH: usize = 3;
    fn from_lanes(lanes: &[f32]) -> Self {
        Vec3::new(lanes[0], lanes[1], lanes[2])
    }
}

/// Reads a node's parameters from the block, one argument after another.
pub struct Args<'a> {
    block: &'a [[f32; 4]],
    slot: usize,
    params: &'static [Param],
    next: usize,
}

impl<'a> Args<'a> {
    pub fn new(block: &'a [[f32; 4]], slot: usize, params: &'static [Param]) -> Self {
        Self {
            block,
            slot,
            params,
            next: 0,
        }
    }

    /// The next argument, of the type the catalogue function takes.
    pub fn arg<T: FromLanes>(&mut self) -> T {
        let param = self.params[self.next];
        self.next += 1;
        debug_assert_eq!(param.lanes.width(), T::WIDTH, "{}", param.name);
        let first = param.lanes.first();
        T::from_lanes(&self.block[self.slot + param.slot][first..first + T::WIDTH])
    }
}

/// The shape of a scene file's `type`, if the table has it.
#[cfg(test)]
fn shape(kind: &str) -> Option<&'static ShapeSpec> {
    SHAPES.iter().find(|s| s.kind == kind)
}

/// The profile of a profile's `type`.
#[cfg(test)]
fn profile(kind: &str) -> Option<&'static ProfileSpec> {
    PROFILES.iter().find(|s| s.kind == kind)
}

use Check::{Finite, NonNegative, NonZero, Positive, PositiveAll};
use Lanes::{Xy, Xyz, Zw, W, X, Y, Z};
use ToParam::{Half, HalfSinCos, Same, SinCos, Unit};

/// A capped torus's arc.
const ARC: Check = Check::Degrees {
    max: 360.0,
    inclusive: true,
};
/// A cone's opening from its axis.
const OPENING: Check = Check::Degrees {
    max: 90.0,
    inclusive: false,
};

fn round_box_fits(v: &SceneValues) -> Result<(), KeyFailure> {
    let smallest = v
        .vector("size")
        .iter()
        .copied()
        .fold(f32::INFINITY, f32::min);
    let radius = v.scalar("radius");
    if radius > 0.5 * smallest {
        return Err(KeyFailure {
            key: "radius",
            message: format!(
                "must be at most half the smallest size ({}), got {radius}",
                0.5 * smallest
            ),
        });
    }
    Ok(())
}

fn capped_cone_has_a_rim(v: &SceneValues) -> Result<(), KeyFailure> {
    if v.scalar("bottom_radius") == 0.0 && v.scalar("top_radius") == 0.0 {
        return Err(KeyFailure {
            key: "bottom_radius",
            message: "bottom_radius and top_radius cannot both be 0".to_owned(),
        });
    }
    Ok(())
}

fn rounded_rect_fits(v: &SceneValues) -> Result<(), KeyFailure> {
    let size = v.vector("size");
    if v.scalar("radius") > 0.5 * size[0].min(size[1]) {
        return Err(KeyFailure {
            key: "radius",
            message: "must be at most half the smaller size".to_owned(),
        });
    }
    Ok(())
}

/// Primitives whose catalogue field is exact are bounded with G = 1: their
/// field is the distance to a solid inside the ball, at least s - R outside
/// it. Each ball is the smallest one about the shape's symmetry axis unless
/// noted.
pub static SHAPES: &[ShapeSpec] = &[
    ShapeSpec {
        kind: "sphere",
        function: "sd_sphere",
        frame: Frame::Local,
        keys: &[key("radius", Positive, Same("radius"))],
        relation: None,
        params: &[param("radius", 0, W)],
        eval: |q, a| sd_sphere(q, a.arg()),
        lipschitz: 1.0,
        bound: |a| Bound::exact(a.centre()?, a.size("radius")?),
    },
    ShapeSpec {
        kind: "box",
        function: "sd_box",
        frame: Frame::Local,
        keys: &[key("size", PositiveAll, Half("half_size"))],
        relation: None,
        params: &[param("half_size", 1, Xyz)],
        eval: |q, a| sd_box(q, a.arg()),
        lipschitz: 1.0,
        bound: |a| Bound::exact(a.centre()?, a.sizes("half_size")?.length()),
    },
    ShapeSpec {
        kind: "round-box",
        function: "sd_round_box",
        frame: Frame::Local,
        keys: &[
            key("size", PositiveAll, Half("half_size")),
            key("radius", Positive, Same("radius")),
        ],
        relation: Some(round_box_fits),
        params: &[param("half_size", 1, Xyz), param("radius", 1, W)],
        eval: |q, a| sd_round_box(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // A box of the half extents less the rounding, grown by it (the
            // field is monotonic in the extents, so clamping them at 0 keeps
            // the bound if the rounding exceeds one).
            let rounding = a.size("radius")?;
            let core = (a.sizes("half_size")? - rounding).max(DVec3::ZERO);
            Bound::exact(a.centre()?, core.length() + rounding)
        },
    },
    ShapeSpec {
        kind: "box-frame",
        function: "sd_box_frame",
        frame: Frame::Local,
        keys: &[
            key("size", PositiveAll, Half("half_size")),
            key("thickness", Positive, Same("thickness")),
        ],
        relation: None,
        params: &[param("half_size", 1, Xyz), param("thickness", 1, W)],
        eval: |q, a| sd_box_frame(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // The bars are flush with the box's faces.
            a.size("thickness")?;
            Bound::exact(a.centre()?, a.sizes("half_size")?.length())
        },
    },
    ShapeSpec {
        kind: "torus",
        function: "sd_torus",
        frame: Frame::Local,
        keys: &[
            key("major_radius", Positive, Same("major")),
            key("minor_radius", Positive, Same("minor")),
        ],
        relation: None,
        params: &[param("major", 1, X), param("minor", 1, Y)],
        eval: |q, a| sd_torus(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| Bound::exact(a.centre()?, a.size("major")? + a.size("minor")?),
    },
    ShapeSpec {
        kind: "capped-torus",
        function: "sd_capped_torus",
        frame: Frame::Local,
        keys: &[
            key("angle", ARC, HalfSinCos("half_angle_sin_cos")),
            key("major_radius", Positive, Same("major")),
            key("minor_radius", Positive, Same("minor")),
        ],
        relation: None,
        params: &[
            param("half_angle_sin_cos", 1, Xy),
            param("major", 1, Z),
            param("minor", 1, W),
        ],
        eval: |q, a| sd_capped_torus(q, a.arg(), a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            let DVec2 { x: sin, y: cos } = a.pair("half_angle_sin_cos")?;
            let (major, minor) = (a.size("major")?, a.size("minor")?);
            let norm = DVec2::new(sin, cos).length();
            if !(sin >= 0.0 && (norm - 1.0).abs() < 1e-3) {
                return None;
            }
            // The arc spans the angles up to a = atan2(sin, cos) either side
            // of +y. Up to a quarter turn the ball on its chord holds it: an
            // arc point at angle t lies R sqrt(1 - 2 cos t cos a + cos^2 a)
            // <= R sin a from (0, R cos a). Beyond, the whole circle's ball.
            // The slack covers (sin, cos) being a unit vector only to f32.
            let slack = major * (norm - 1.0).abs();
            if cos >= 0.0 {
                let chord = DVec3::new(0.0, major * cos / norm, 0.0);
                Bound::exact(a.centre()? + chord, major * sin / norm + slack + minor)
            } else {
                Bound::exact(a.centre()?, major + slack + minor)
            }
        },
    },
    ShapeSpec {
        kind: "link",
        function: "sd_link",
        frame: Frame::Local,
        keys: &[
            key("length", NonNegative, Half("half_length")),
            key("major_radius", Positive, Same("major")),
            key("minor_radius", Positive, Same("minor")),
        ],
        relation: None,
        params: &[
            param("half_length", 1, X),
            param("major", 1, Y),
            param("minor", 1, Z),
        ],
        eval: |q, a| sd_link(q, a.arg(), a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // Its centre line: two half circles of radius R about (0, ±l)
            // joined by straight bars, all within l + R of the centre.
            let reach = a.size("half_length")? + a.size("major")? + a.size("minor")?;
            Bound::exact(a.centre()?, reach)
        },
    },
    ShapeSpec {
        kind: "cylinder",
        function: "sd_infinite_cylinder",
        frame: Frame::Local,
        keys: &[key("radius", Positive, Same("radius"))],
        relation: None,
        params: &[param("radius", 0, W)],
        eval: |q, a| sd_infinite_cylinder(q, a.arg()),
        lipschitz: 1.0,
        bound: |_| None,
    },
    ShapeSpec {
        kind: "capped-cylinder",
        function: "sd_capped_cylinder",
        frame: Frame::Local,
        keys: &[
            key("radius", Positive, Same("radius")),
            key("height", Positive, Half("half_height")),
        ],
        relation: None,
        params: &[param("radius", 1, X), param("half_height", 1, Y)],
        eval: |q, a| sd_capped_cylinder(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            let extent = DVec2::new(a.size("radius")?, a.size("half_height")?);
            Bound::exact(a.centre()?, extent.length())
        },
    },
    ShapeSpec {
        kind: "rounded-cylinder",
        function: "sd_rounded_cylinder",
        frame: Frame::Local,
        keys: &[
            key("radius", Positive, Same("radius")),
            key("rounding", NonNegative, Same("rounding")),
            key("height", Positive, Half("half_height")),
        ],
        relation: None,
        params: &[
            param("radius", 1, X),
            param("rounding", 1, Y),
            param("half_height", 1, Z),
        ],
        eval: |q, a| sd_rounded_cylinder(q, a.arg(), a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            let (radius, rounding) = (a.size("radius")?, a.size("rounding")?);
            let half_height = a.size("half_height")?;
            let core = DVec2::new(radius - rounding, half_height - rounding).max(DVec2::ZERO);
            Bound::exact(a.centre()?, core.length() + rounding)
        },
    },
    ShapeSpec {
        kind: "cone",
        function: "sd_cone",
        frame: Frame::Local,
        keys: &[
            key("angle", OPENING, SinCos("angle_sin_cos")),
            key("height", Positive, Same("height")),
        ],
        relation: None,
        params: &[param("angle_sin_cos", 1, Xy), param("height", 1, Z)],
        eval: |q, a| sd_cone(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // The tip at the centre, the base disk of radius h tan a at depth
            // h. A base wider than the height holds the tip in the base
            // disk's ball; otherwise the ball through the tip and the rim,
            // whose centre then lies within the height.
            let DVec2 { x: sin, y: cos } = a.pair("angle_sin_cos")?;
            let height = a.size("height")?;
            if sin < 0.0 || cos <= 0.0 {
                return None;
            }
            let base = height * sin / cos;
            if base >= height {
                Bound::exact(a.centre()? - DVec3::Y * height, base)
            } else {
                let radius = (base * base + height * height) / (2.0 * height);
                Bound::exact(a.centre()? - DVec3::Y * radius, radius)
            }
        },
    },
    ShapeSpec {
        kind: "capped-cone",
        function: "sd_capped_cone",
        frame: Frame::Local,
        keys: &[
            key("height", Positive, Half("half_height")),
            key("bottom_radius", NonNegative, Same("radius_bottom")),
            key("top_radius", NonNegative, Same("radius_top")),
        ],
        relation: Some(capped_cone_has_a_rim),
        params: &[
            param("half_height", 1, X),
            param("radius_bottom", 1, Y),
            param("radius_top", 1, Z),
        ],
        eval: |q, a| sd_capped_cone(q, a.arg(), a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // The ball through both rims, its centre on the axis where they
            // are equally far, held within the cone's height; both rims in a
            // ball put their disks' hull, the solid, in it.
            let half = a.size("half_height")?;
            let (bottom, top) = (a.size("radius_bottom")?, a.size("radius_top")?);
            let y = if half > 0.0 {
                ((top * top - bottom * bottom) / (4.0 * half)).clamp(-half, half)
            } else {
                0.0
            };
            let radius = DVec2::new(bottom, y + half)
                .length()
                .max(DVec2::new(top, half - y).length());
            Bound::exact(a.centre()? + DVec3::Y * y, radius)
        },
    },
    ShapeSpec {
        kind: "capsule",
        function: "sd_capsule",
        frame: Frame::World,
        keys: &[
            key("a", Finite, Same("a")),
            key("b", Finite, Same("b")),
            key("radius", Positive, Same("radius")),
        ],
        relation: None,
        params: &[
            param("a", 0, Xyz),
            param("b", 1, Xyz),
            param("radius", 0, W),
        ],
        eval: |p, a| sd_capsule(p, a.arg(), a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            let (start, end) = (a.vector("a")?, a.vector("b")?);
            let radius = a.size("radius")?;
            Bound::exact(0.5 * (start + end), 0.5 * (end - start).length() + radius)
        },
    },
    ShapeSpec {
        kind: "plane",
        function: "sd_plane",
        frame: Frame::World,
        keys: &[
            key("normal", NonZero, Unit("unit_normal")),
            key("offset", Finite, Same("offset")).or(0.0),
        ],
        relation: None,
        params: &[param("unit_normal", 0, Xyz), param("offset", 0, W)],
        eval: |p, a| sd_plane(p, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |_| None,
    },
    ShapeSpec {
        kind: "hex-prism",
        function: "sd_hex_prism",
        frame: Frame::Local,
        keys: &[
            key("radius", Positive, Same("radius")),
            key("height", Positive, Half("half_height")),
        ],
        relation: None,
        params: &[param("radius", 1, X), param("half_height", 1, Y)],
        eval: |q, a| sd_hex_prism(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // `radius` is the apothem; the corners are 2 / sqrt(3) of it out.
            let corner = a.size("radius")? * 2.0 / 3f64.sqrt();
            let extent = DVec2::new(corner, a.size("half_height")?);
            Bound::exact(a.centre()?, extent.length())
        },
    },
    ShapeSpec {
        kind: "tri-prism",
        function: "sd_tri_prism",
        frame: Frame::Local,
        keys: &[
            key("radius", Positive, Same("radius")),
            key("height", Positive, Half("half_height")),
        ],
        relation: None,
        params: &[param("radius", 1, X), param("half_height", 1, Y)],
        eval: |q, a| sd_tri_prism(q, a.arg(), a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // Not exact, but a maximum of plane distances, so convex. A
            // convex f with f(c) = -d < 0 whose zero set lies within R of c
            // satisfies, along each ray from c, f >= d (s - R) / R for
            // s >= R: its slope past the zero crossing (at most R out) is at
            // least the secant's d / R. At the centroid the field is
            // -min(half height, circumradius / 2).
            let (circumradius, half_height) = (a.size("radius")?, a.size("half_height")?);
            let radius = DVec2::new(circumradius, half_height).length();
            let depth = half_height.min(0.5 * circumradius);
            if depth <= 0.0 {
                return None;
            }
            Bound::new(a.centre()?, radius, radius / depth)
        },
    },
    ShapeSpec {
        kind: "octahedron",
        function: "sd_octahedron",
        frame: Frame::Local,
        keys: &[key("size", Positive, Same("size"))],
        relation: None,
        params: &[param("size", 0, W)],
        eval: |q, a| sd_octahedron(q, a.arg()),
        lipschitz: 1.0,
        bound: |a| Bound::exact(a.centre()?, a.size("size")?),
    },
    ShapeSpec {
        kind: "pyramid",
        function: "sd_pyramid",
        frame: Frame::Local,
        keys: &[key("height", Positive, Same("height"))],
        relation: None,
        params: &[param("height", 0, W)],
        eval: |q, a| sd_pyramid(q, a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // Base corners sqrt(1/2) from the base's centre, the apex h above
            // it: the ball through all five, or the base's if that holds the
            // apex.
            let height = a.size("height")?;
            let y = if height * height > 0.5 {
                (height * height - 0.5) / (2.0 * height)
            } else {
                0.0
            };
            let radius = (0.5 + y * y).sqrt().max(height - y);
            Bound::exact(a.centre()? + DVec3::Y * y, radius)
        },
    },
    ShapeSpec {
        kind: "ellipsoid",
        function: "sd_ellipsoid",
        frame: Frame::Local,
        keys: &[key("radii", PositiveAll, Same("radii"))],
        relation: None,
        params: &[param("radii", 1, Xyz)],
        eval: |q, a| sd_ellipsoid(q, a.arg()),
        lipschitz: 1.0,
        bound: |a| {
            // Along a ray p = s u, k0 = s a and k1 = s b with a = |u / r| and
            // b = |u / r^2|, so f = (a^2 / b) (s - 1 / a): linear, with
            // 1 / a <= r_max and b / a^2 = sqrt(E[x^2]) / E[x] for x = 1 / r_i^2
            // weighted by u_i^2. Kantorovich's inequality bounds that by
            // (M + m) / 2 sqrt(M m) for x in [m, M], which is
            // (r_max^2 + r_min^2) / (2 r_max r_min).
            let radii = a.sizes("radii")?;
            let (small, large) = (radii.min_element(), radii.max_element());
            if small <= 0.0 {
                return None;
            }
            let growth = (large * large + small * small) / (2.0 * large * small);
            Bound::new(a.centre()?, large, growth)
        },
    },
];

/// All profiles are symmetric about both axes and convex, so the farthest
/// point from (-out, 0) is a corner's, or the circle's point on the axis.
pub static PROFILES: &[ProfileSpec] = &[
    ProfileSpec {
        kind: "circle",
        function: "sd2_circle",
        keys: &[key("radius", Positive, Same("radius"))],
        relation: None,
        params: &[param("radius", 0, Z)],
        eval: |q, a| sd2_circle(q, a.arg()),
        reach: |a, out| Some(out + a.size("radius")?),
    },
    ProfileSpec {
        kind: "rect",
        function: "sd2_box",
        keys: &[key("size", PositiveAll, Half("half_size"))],
        relation: None,
        params: &[param("half_size", 0, Zw)],
        eval: |q, a| sd2_box(q, a.arg()),
        reach: |a, out| Some(corner(a.sizes2("half_size")?, out)),
    },
    ProfileSpec {
        kind: "rounded-rect",
        function: "sd2_rounded_box",
        keys: &[
            key("size", PositiveAll, Half("half_size")),
            key("radius", Positive, Same("radius")),
        ],
        relation: Some(rounded_rect_fits),
        params: &[param("half_size", 0, Zw), param("radius", 1, X)],
        eval: |q, a| sd2_rounded_box(q, a.arg(), a.arg()),
        reach: |a, out| {
            let rounding = a.size("radius")?;
            let core = (a.sizes2("half_size")? - rounding).max(DVec2::ZERO);
            Some(corner(core, out) + rounding)
        },
    },
    ProfileSpec {
        kind: "hexagon",
        function: "sd2_hexagon",
        keys: &[key("radius", Positive, Same("radius"))],
        relation: None,
        params: &[param("radius", 0, Z)],
        eval: |q, a| sd2_hexagon(q, a.arg()),
        reach: |a, out| {
            // Apothem a: corners at (±2a / sqrt 3, 0) and (±a / sqrt 3, ±a).
            let apothem = a.size("radius")?;
            let side = apothem / 3f64.sqrt();
            Some((out + 2.0 * side).max(corner(DVec2::new(side, apothem), out)))
        },
    },
];

/// The distance from (-out, 0) to a rectangle's corner of half extents `half`.
fn corner(half: DVec2, out: f64) -> f64 {
    DVec2::new(out + half.x, half.y).length()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Evaluates a row with every lane of its block distinct, and checks
    /// that its `eval` read exactly its params, in order, at their width.
    fn reads_in_order(kind: &str, params: &'static [Param], call: impl Fn(&mut Args)) {
        let block: Vec<[f32; 4]> = (0..slots_of(params) + 1)
            .map(|s| std::array::from_fn(|l| (4 * s + l) as f32 + 1.0))
            .collect();
        let mut args = Args::new(&block, 0, params);
        call(&mut args);
        assert_eq!(args.next, params.len(), "{kind} reads all its params");
    }

    #[test]
    fn shape_rows_read_their_params_in_order() {
        for shape in SHAPES {
            reads_in_order(shape.kind, shape.params, |a| {
                (shape.eval)(Vec3::new(0.3, -0.2, 0.1), a);
            });
        }
        for profile in PROFILES {
            reads_in_order(profile.kind, profile.params, |a| {
                (profile.eval)(Vec2::new(0.3, -0.2), a);
            });
        }
    }

    #[test]
    fn every_parameter_is_filled_by_one_key() {
        let rows = SHAPES
            .iter()
            .map(|s| (s.kind, s.scene_keys(), s.all_params()))
            .chain(
                PROFILES
                    .iter()
                    .map(|p| (p.kind, p.scene_keys(), p.all_params())),
            );
        for (kind, keys, params) in rows {
            let mut filled_by: Vec<_> = keys.iter().map(|k| k.to.param()).collect();
            filled_by.sort_unstable();
            let mut names: Vec<_> = params.iter().map(|p| p.name).collect();
            names.sort_unstable();
            assert_eq!(filled_by, names, "{kind}");
        }
    }

    #[test]
    fn rows_do_not_overlap_and_kinds_are_unique() {
        for (kind, params, centre) in SHAPES
            .iter()
            .map(|s| {
                (
                    s.kind,
                    s.params,
                    (s.frame == Frame::Local).then_some(CENTRE),
                )
            })
            .chain(
                PROFILES
                    .iter()
                    .map(|p| (p.kind, p.params, Some(PROFILE_CENTRE))),
            )
        {
            let mut used = vec![[false; 4]; slots_of(params)];
            for p in centre.iter().chain(params) {
                let lanes = &mut used[p.slot][p.lanes.first()..][..p.lanes.width()];
                assert!(lanes.iter().all(|u| !u), "{kind}: {} overlaps", p.name);
                lanes.fill(true);
            }
            assert_eq!(
                shape(kind)
                    .map(|s| s.kind)
                    .or(profile(kind).map(|p| p.kind)),
                Some(kind)
            );
        }
        assert!(PROFILES.iter().all(|p| slots_of(p.params) <= PROFILE_SLOTS));
    }
}
