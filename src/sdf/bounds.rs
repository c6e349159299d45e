//! A conservative bounding sphere of a compiled scene's field, so that the
//! tracer can skip the rays that miss it and start the others where they
//! enter it.
//!
//! Each node is bounded by a ball B(c, R) and a growth factor G >= 1 with the
//! promise: wherever s = |p - c| >= R, the node's field is at least
//! (s - R) / G. So the field is positive outside the ball, and the points
//! where it is at most t >= 0 lie within R + G t. An exact distance to a solid
//! inside the ball keeps the promise with G = 1; fields that understate the
//! distance (the ellipsoid, the tri-prism, non-uniform scale) need G > 1,
//! which matters wherever a blend, a rounding, a displacement or the caller's
//! margin lets the surface move out to a level t > 0 of a child's field.
//!
//! The derivations are in the comments at each node. They hold in exact
//! arithmetic over the f32 parameters; bounds are computed in f64 and the
//! result is rounded outwards to f32. The field's own f32 rounding (relative
//! errors near 1e-7) is not covered; a margin of the hit epsilon dwarfs it.

use glam::{DMat3, DVec2, DVec3, Vec3};

use super::catalogue::NOISE_GRADIENT_SCALE;
use super::compile::{Combine, Ir, Shape, Shell, Warp};
use super::shapes::Param;

/// The largest |noise_gradient|, so also of fBm (a weighted mean of it).
/// The noise interpolates its corner values g . d (g has two entries ±1, one
/// 0; d = f - corner, f in the unit cell) with weights summing to 1, so its
/// magnitude is at most the same mean of |d|_1; per axis that mean is
/// f + u (1 - 2 f) with u the quintic fade, at most 1/2 (at f = 1/2, since
/// u <= f on [0, 1/2] and the term is symmetric about 1/2). Hence 3/2 times
/// the output scale. The catalogue's range [-1, 1] was found numerically
/// (about 0.995 reached); this one is proven, about 1.45 times wider.
const FBM_MAX: f64 = 1.5 * NOISE_GRADIENT_SCALE as f64;

/// A ball that contains every point where the field of `ir` (parameters
/// `params`, as compiled) is at most `margin`: pass the tracer's hit epsilon
/// to contain every point it may count as a hit, or 0 for the solid itself.
/// `None` where no finite bound is derived: unbounded shapes (planes,
/// infinite cylinders, infinite repetition), user WGSL, and parameters
/// outside what scene validation allows.
pub fn bounding_sphere(ir: &Ir, params: &[[f32; 4]], margin: f32) -> Option<(Vec3, f32)> {
    let bound = bound(ir, &Params(params))?.lowered(f64::from(margin))?;
    let centre = bound.centre.as_vec3();
    // Rounding the centre to f32 moves it; the radius absorbs the move and
    // is itself rounded up.
    let exact = bound.radius + (bound.centre - centre.as_dvec3()).length();
    let mut radius = exact as f32;
    if f64::from(radius) < exact {
        radius = radius.next_up();
    }
    (centre.is_finite() && radius.is_finite()).then_some((centre, radius))
}

/// A node's ball and growth factor (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Bound {
    centre: DVec3,
    radius: f64,
    growth: f64,
}

impl Bound {
    pub(crate) fn new(centre: DVec3, radius: f64, growth: f64) -> Option<Self> {
        // A larger growth only weakens the promise, so G >= 1 costs nothing
        // and elongation relies on it.
        let valid = centre.is_finite()
            && radius.is_finite()
            && radius >= 0.0
            && growth.is_finite()
            && growth > 0.0;
        valid.then_some(Self {
            centre,
            radius,
            growth: growth.max(1.0),
        })
    }

    pub(crate) fn exact(centre: DVec3, radius: f64) -> Option<Self> {
        Self::new(centre, radius, 1.0)
    }

    /// The ball's centre.
    pub(crate) fn centre(&self) -> DVec3 {
        self.centre
    }

    /// The ball's radius R.
    pub(crate) fn radius(&self) -> f64 {
        self.radius
    }

    /// The growth factor G (at least 1).
    pub(crate) fn growth(&self) -> f64 {
        self.growth
    }

    /// The bound of the field minus `level`: for s >= R + G t,
    /// f - t >= (s - R) / G - t = (s - (R + G t)) / G. A negative level only
    /// raises the field, so the ball stays.
    fn lowered(self, level: f64) -> Option<Self> {
        if !level.is_finite() {
            return None;
        }
        Self::new(
            self.centre,
            self.radius + self.growth * level.max(0.0),
            self.growth,
        )
    }
}

/// The parameter block, read as finite f64s.
pub(crate) struct Params<'a>(&'a [[f32; 4]]);

impl<'a> Params<'a> {
    pub(crate) fn new(block: &'a [[f32; 4]]) -> Self {
        Self(block)
    }

    fn lane(&self, slot: usize, lane: usize) -> Option<f64> {
        let value = f64::from(*self.0.get(slot)?.get(lane)?);
        value.is_finite().then_some(value)
    }

    fn v3(&self, slot: usize) -> Option<DVec3> {
        Some(DVec3::new(
            self.lane(slot, 0)?,
            self.lane(slot, 1)?,
            self.lane(slot, 2)?,
        ))
    }

    /// A length, which validation keeps at or above 0.
    fn size(&self, slot: usize, lane: usize) -> Option<f64> {
        self.lane(slot, lane).filter(|v| *v >= 0.0)
    }
}

/// The ball and growth of `ir`'s field (see the module doc), `None` where
/// none is derived.
pub(crate) fn bound(ir: &Ir, params: &Params) -> Option<Bound> {
    match ir {
        Ir::Primitive { shape, slot, .. } => primitive(shape, *slot, params),
        Ir::Combine {
            op, slot, children, ..
        } => combine(*op, *slot, children, params),
        Ir::Warp { op, slot, child } => warp(*op, *slot, child, params),
        Ir::Shell { op, slot, child } => shell(*op, *slot, child, params),
    }
}

/// A primitive's bound, from its row of the table of shapes.
fn primitive(shape: &Shape, slot: usize, params: &Params) -> Option<Bound> {
    match shape {
        Shape::Catalogue(spec) => (spec.bound)(&Named::new(params, slot, spec.params)),
        Shape::Revolve(profile) => {
            // The profile's field at w = (|p.xz|, p.y) - (offset + cx, cy) is
            // exact, so at least |w + (offset + cx, 0)| - R with R the
            // profile's farthest point from (-(offset + cx), 0); that norm is
            // s, the distance from (0, cy, 0).
            let offset = params.lane(slot, 3)?;
            let profile_centre = profile_centre(params, slot + 1)?;
            let out = (offset + profile_centre.x).abs();
            let radius = (profile.reach)(&Named::new(params, slot + 1, profile.params), out)?;
            Bound::exact(params.v3(slot)? + DVec3::Y * profile_centre.y, radius)
        }
        Shape::Extrude(profile) => {
            // op_extrude is monotonic in the profile's distance, which is at
            // least that of the profile's disk (every profile's field is
            // exact, so at least |q - centre| - reach); with it, op_extrude
            // is the exact distance to a capped cylinder of that disk.
            let half_depth = params.size(slot, 3)?;
            let profile_centre = profile_centre(params, slot + 1)?;
            let rho = (profile.reach)(&Named::new(params, slot + 1, profile.params), 0.0)?;
            Bound::exact(
                params.v3(slot)? + profile_centre.extend(0.0),
                DVec2::new(rho, half_depth).length(),
            )
        }
        Shape::User(_) => None,
        Shape::Heightfield(map) => {
            // The field is max(surface, box) with the box an exact distance
            // to the footprint from the base up to the largest height, which
            // holds the solid: so at least |p - c| - R for the box's centre
            // c and half diagonal R.
            let size = DVec3::new(
                params.size(slot + 1, 0)?,
                params.size(slot + 1, 1)?,
                params.size(slot + 1, 2)?,
            );
            let top = size.y * f64::from(map.max_value());
            let half = 0.5 * DVec3::new(size.x, top, size.z);
            Bound::exact(params.v3(slot)? + DVec3::Y * half.y, half.length())
        }
    }
}

/// The centre of a profile whose slots start at `slot`.
fn profile_centre(params: &Params, slot: usize) -> Option<DVec2> {
    Some(DVec2::new(params.lane(slot, 0)?, params.lane(slot, 1)?))
}

/// A node's parameters read by the names its row of the table of shapes
/// gives them, as finite f64s.
pub(crate) struct Named<'a> {
    params: &'a Params<'a>,
    slot: usize,
    names: &'static [Param],
}

impl<'a> Named<'a> {
    fn new(params: &'a Params<'a>, slot: usize, names: &'static [Param]) -> Self {
        Self {
            params,
            slot,
            names,
        }
    }

    fn lanes(&self, name: &str, width: usize) -> Option<Vec<f64>> {
        let param = self
            .names
            .iter()
            .find(|p| p.name == name)
            .unwrap_or_else(|| panic!("no parameter {name}"));
        assert_eq!(param.lanes.width(), width, "lanes of {name}");
        (param.lanes.first()..param.lanes.first() + width)
            .map(|lane| self.params.lane(self.slot + param.slot, lane))
            .collect()
    }

    /// The centre of a shape evaluated in its local frame.
    pub fn centre(&self) -> Option<DVec3> {
        self.params.v3(self.slot)
    }

    /// A one-lane parameter.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.lanes(name, 1).map(|v| v[0])
    }

    /// A length, which validation keeps at or above 0.
    pub fn size(&self, name: &str) -> Option<f64> {
        self.value(name).filter(|v| *v >= 0.0)
    }

    pub fn pair(&self, name: &str) -> Option<DVec2> {
        self.lanes(name, 2).map(|v| DVec2::new(v[0], v[1]))
    }

    /// Two lengths.
    pub fn sizes2(&self, name: &str) -> Option<DVec2> {
        self.pair(name).filter(|v| v.min_element() >= 0.0)
    }

    pub fn vector(&self, name: &str) -> Option<DVec3> {
        self.lanes(name, 3).map(|v| DVec3::new(v[0], v[1], v[2]))
    }

    /// Three lengths.
    pub fn sizes(&self, name: &str) -> Option<DVec3> {
        self.vector(name).filter(|v| v.min_element() >= 0.0)
    }
}

fn combine(op: Combine, slot: usize, children: &[Ir], params: &Params) -> Option<Bound> {
    let folds = children.len().checked_sub(1)?;
    let blend = || params.lane(slot, 0);
    let all = || {
        children
            .iter()
            .map(|c| bound(c, params))
            .collect::<Option<Vec<_>>>()
    };
    let smallest = || {
        children
            .iter()
            .filter_map(|c| bound(c, params))
            .min_by(|a, b| a.radius.total_cmp(&b.radius))
    };
    match op {
        // Outside the ball holding every child's, each child keeps its own
        // promise, and |p - c_i| - R_i >= s - R there; xor is at least the
        // union (max(min(a, b), -max(a, b)) >= min(a, b)).
        Combine::Union | Combine::Xor => enclose(&all()?),
        Combine::SmoothUnion => {
            // The children fold left: acc = smin(acc, next). smin(a, b) =
            // min(a, b) - (k - |a - b|)^2 / 4k where |a - b| < k, rising in
            // both arguments. With x a lower bound of every child (x = (s -
            // R) / G outside the enclosing ball) and acc >= x - D, the next
            // fold is at least smin(x - D, x) = x - D - (k - D)^2 / 4k. So
            // D grows from k / 4 after one fold towards, never past, k.
            let k = blend()?;
            if k <= 0.0 {
                return None;
            }
            let mut deficit = 0.0f64;
            for _ in 0..folds {
                deficit += (k - deficit).max(0.0).powi(2) / (4.0 * k);
            }
            enclose(&all()?)?.lowered(deficit)
        }
        Combine::ChamferUnion => {
            // cu(a, b) = min(a, b, (a + b - r) / sqrt 2), rising in both.
            // Where x >= D' (as above) and acc >= x - D:
            // cu(x - D, x) >= x - D' for D' = max(D, (D + r) / 2), the
            // chamfer term's excess over x - D' being sqrt 2 (D' - (D + r)
            // / 2) >= 0 at x = D' and rising in x. So D = r (1 - 2^-n).
            let r = blend()?.max(0.0);
            let mut deficit = 0.0f64;
            for _ in 0..folds {
                deficit = deficit.max(0.5 * (deficit + r));
            }
            enclose(&all()?)?.lowered(deficit)
        }
        // At least each child: max(a, b), plus a non-negative smooth term,
        // or the chamfer plane where that is larger.
        Combine::Intersection | Combine::ChamferIntersection => smallest(),
        Combine::SmoothIntersection => {
            // k = 0 divides 0 by 0.
            if blend()? <= 0.0 {
                return None;
            }
            smallest()
        }
        // At least the first child: max(a, -b), with the same additions.
        Combine::Subtraction | Combine::ChamferSubtraction => bound(&children[0], params),
        Combine::SmoothSubtraction => {
            if blend()? <= 0.0 {
                return None;
            }
            bound(&children[0], params)
        }
    }
}

/// A ball holding all of `bounds`' balls, with their largest growth. Of the
/// pairwise fold and a few Bădoiu–Clarkson steps from the centre of the
/// balls' box, the smallest; each candidate's radius is measured, so any
/// centre gives a valid ball.
fn enclose(bounds: &[Bound]) -> Option<Bound> {
    let growth = bounds.iter().map(|b| b.growth).fold(1.0, f64::max);
    let reach = |c: DVec3| {
        bounds
            .iter()
            .map(|b| (b.centre - c).length() + b.radius)
            .fold(0.0, f64::max)
    };
    let (first, rest) = bounds.split_first()?;
    let folded = rest.iter().fold((first.centre, first.radius), |(c, r), b| {
        enclose_pair(c, r, b.centre, b.radius)
    });
    let mut best = (folded.0, reach(folded.0));
    let (low, high) = bounds.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(low, high), b| (low.min(b.centre - b.radius), high.max(b.centre + b.radius)),
    );
    let mut centre = 0.5 * (low + high);
    for step in 1..=64 {
        let radius = reach(centre);
        if radius < best.1 {
            best = (centre, radius);
        }
        let far = bounds
            .iter()
            .max_by(|a, b| {
                let reach_of = |x: &Bound| (x.centre - centre).length() + x.radius;
                reach_of(a).total_cmp(&reach_of(b))
            })
            .expect("at least one ball");
        let out = (far.centre - centre).try_normalize().unwrap_or(DVec3::X);
        let farthest_point = far.centre + out * far.radius;
        centre += (farthest_point - centre) / f64::from(step + 1);
    }
    Bound::new(best.0, best.1, growth)
}

/// The smallest ball holding two balls.
fn enclose_pair(a: DVec3, ra: f64, b: DVec3, rb: f64) -> (DVec3, f64) {
    let d = (b - a).length();
    if d + rb <= ra {
        (a, ra)
    } else if d + ra <= rb {
        (b, rb)
    } else {
        let radius = 0.5 * (d + ra + rb);
        (a + (b - a) * ((radius - ra) / d), radius)
    }
}

fn warp(op: Warp, slot: usize, child: &Ir, params: &Params) -> Option<Bound> {
    let inner = bound(child, params)?;
    let a = |lane: usize| params.lane(slot, lane);
    match op {
        Warp::Translate => Bound::new(inner.centre + params.v3(slot)?, inner.radius, inner.growth),
        Warp::Rotate => {
            // The child sees m p. Where |m p - c| >= R its promise holds, and
            // |m p - c| >= sigma |p - m^-1 c| with sigma m's smallest singular
            // value; sigma^2 >= 1 - |m^T m - I| (Frobenius norm), which for a
            // rotation rounded to f32 is within about 1e-7 of 1.
            let m = DMat3::from_cols(params.v3(slot)?, params.v3(slot + 1)?, params.v3(slot + 2)?);
            let e = m.transpose() * m - DMat3::IDENTITY;
            let error =
                (e.x_axis.length_squared() + e.y_axis.length_squared() + e.z_axis.length_squared())
                    .sqrt();
            if error >= 0.5 {
                return None;
            }
            let stretch = 1.0 / (1.0 - error).sqrt();
            Bound::new(
                m.inverse() * inner.centre,
                inner.radius * stretch,
                inner.growth * stretch,
            )
        }
        Warp::ScaleUniform => {
            // f = s g(p / s) >= s (|p / s - c| - R) / G = (|p - s c| - s R) / G.
            let s = a(0)?;
            if s <= 0.0 {
                return None;
            }
            Bound::new(inner.centre * s, inner.radius * s, inner.growth)
        }
        Warp::ScaleAxes => {
            // f = m g(p / k) with m the smallest factor; |p / k - c| >=
            // |p - k c| / k_max, so for s = |p - k c| >= k_max R:
            // f >= m (s / k_max - R) / G = (s - k_max R) m / (k_max G).
            let (factors, smallest) = (params.v3(slot)?, a(3)?);
            if factors.min_element() <= 0.0 || smallest <= 0.0 {
                return None;
            }
            let largest = factors.max_element();
            Bound::new(
                inner.centre * factors,
                inner.radius * largest,
                inner.growth * largest / smallest,
            )
        }
        Warp::Repeat => (params.v3(slot)? == DVec3::ZERO).then_some(inner),
        Warp::RepeatLimited => {
            // The child is evaluated at p minus one of its copies' offsets,
            // period * i with |i| <= count per axis; outside the ball holding
            // every copy's ball each copy keeps its promise.
            let (period, count) = (params.v3(slot)?, params.v3(slot + 1)?);
            if count.min_element() < 0.0 {
                return None;
            }
            Bound::new(
                inner.centre,
                inner.radius + (period.abs() * count).length(),
                inner.growth,
            )
        }
        Warp::Mirror => {
            // The child sees p with |.| on the mirrored axes. With c' = c
            // with those coordinates zeroed, |q - c'| = |p - c'|, so
            // |q - c| >= |p - c'| - |c - c'|: the ball about c' holding the
            // child's ball and its mirror images.
            let axes = params.v3(slot)?;
            let on_planes = DVec3::select(axes.cmpne(DVec3::ZERO), DVec3::ZERO, inner.centre);
            Bound::new(
                on_planes,
                inner.radius + (inner.centre - on_planes).length(),
                inner.growth,
            )
        }
        Warp::Polar => {
            let count = a(0)?;
            if count < 1.0 {
                return None;
            }
            swept(inner, DVec3::Y)
        }
        Warp::Twist => {
            a(0)?;
            swept(inner, DVec3::Y)
        }
        Warp::Bend => {
            a(0)?;
            swept(inner, DVec3::Z)
        }
        Warp::Elongate => {
            // The child sees xyz = sign(p) max(|p| - h, 0), within |h| of p,
            // plus w = min(max(|p| - h), 0). Outside the box |p| <= h, w = 0
            // and |xyz - c| >= s - |h|. Inside it, xyz = 0 and w = -m with
            // m = min(h_i - |p_i|) >= 0; h >= |p| + m on every axis, so
            // |h| >= |p| + m and w >= |p| - |h|. There p lies within |h| of
            // the origin, so s >= R + |h| makes |c| >= R and
            // f >= (|c| - R) / G + |p| - |h| >= (s - R - |h|) / G, as
            // |p| - |h| <= 0 and G >= 1.
            let h = params.v3(slot)?;
            Bound::new(inner.centre, inner.radius + h.length(), inner.growth)
        }
    }
}

/// For warps that turn p about an axis through the origin (`axis`, a unit
/// vector): the child's ball swept around it, within R + (the centre's
/// distance from the axis) of the centre's foot on the axis, since the turn
/// keeps distances from that foot.
fn swept(inner: Bound, axis: DVec3) -> Option<Bound> {
    let foot = axis * inner.centre.dot(axis);
    Bound::new(
        foot,
        inner.radius + (inner.centre - foot).length(),
        inner.growth,
    )
}

fn shell(op: Shell, slot: usize, child: &Ir, params: &Params) -> Option<Bound> {
    let inner = bound(child, params)?;
    let a = |lane: usize| params.lane(slot, lane);
    match op {
        // d - r.
        Shell::Round => inner.lowered(a(0)?),
        // |d| - t >= d - t.
        Shell::Onion => inner.lowered(a(0)?),
        // A product of sines lies in [-1, 1].
        Shell::Sines => {
            a(0)?;
            inner.lowered(a(1)?.abs())
        }
        Shell::Fbm => {
            a(0)?;
            a(2)?;
            inner.lowered(a(1)?.abs() * FBM_MAX)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Format, Scene};
    use crate::sdf::compile::CompiledScene;
    use crate::sdf::eval::{eval, has_user_code};
    use std::path::Path;

    /// A scene of one object, written as a TOML inline table.
    fn compiled(object: &str) -> CompiledScene {
        Scene::parse_in(
            &format!("version = 1\nobject = {object}\n"),
            "t.toml",
            Format::Toml,
            Path::new("examples"),
        )
        .unwrap_or_else(|err| panic!("{err}"))
        .compiled
    }

    fn sphere_of(scene: &CompiledScene, margin: f32) -> Option<(Vec3, f32)> {
        bounding_sphere(&scene.ir, &scene.params, margin)
    }

    /// Deterministic numbers in [-1, 1) (xorshift32).
    struct Rng(u32);

    impl Rng {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 17;
            self.0 ^= self.0 << 5;
            (self.0 >> 8) as f32 / (1u32 << 23) as f32 - 1.0
        }

        fn point(&mut self) -> Vec3 {
            Vec3::new(self.next(), self.next(), self.next())
        }
    }

    /// Asserts that the field exceeds the margin at 20000 points outside the
    /// sphere for that margin, for margins 0 and 0.1 (which tests the growth
    /// factors): half in a box three radii around it, half in the shell
    /// just outside it. Returns the sphere for margin 0.
    #[track_caller]
    fn assert_contains(scene: &CompiledScene, name: &str) -> (Vec3, f32) {
        for (margin, seed) in [(0.0, 0x9e37_79b9u32), (0.1, 0x85eb_ca6b)] {
            let (centre, radius) =
                sphere_of(scene, margin).unwrap_or_else(|| panic!("{name}: no bound"));
            let mut rng = Rng(seed);
            let mut outside = 0;
            for i in 0..20_000 {
                let p = if i % 2 == 0 {
                    centre + rng.point() * (3.0 * radius + 1.0)
                } else {
                    let Some(direction) = rng.point().try_normalize() else {
                        continue;
                    };
                    centre + direction * radius * (1.0 + 0.2 * rng.next().abs())
                };
                if (p - centre).length() <= radius {
                    continue;
                }
                outside += 1;
                let d = eval(&scene.ir, scene.field(), p).x;
                assert!(
                    d > margin,
                    "{name}: field {d} at {p}, outside ({centre}, {radius}) for margin {margin}"
                );
            }
            assert!(outside > 15_000, "{name}: only {outside} points outside");
        }
        sphere_of(scene, 0.0).unwrap()
    }

    /// The farthest of 20000 points in the sphere's cube where the field is
    /// at most 0, over the radius: how much of the sphere the solid reaches.
    fn reach(scene: &CompiledScene, (centre, radius): (Vec3, f32)) -> f32 {
        let mut rng = Rng(0xc2b2_ae35);
        let mut farthest = 0.0f32;
        for _ in 0..20_000 {
            let p = centre + rng.point() * radius;
            if eval(&scene.ir, scene.field(), p).x <= 0.0 {
                farthest = farthest.max((p - centre).length());
            }
        }
        farthest / radius
    }

    #[track_caller]
    fn close(actual: f32, expected: f32, tolerance: f32) {
        assert!(
            (actual - expected).abs() <= tolerance,
            "got {actual}, expected {expected} (tolerance {tolerance})"
        );
    }

    #[track_caller]
    fn close3(actual: Vec3, expected: Vec3, tolerance: f32) {
        assert!(
            (actual - expected).length() <= tolerance,
            "got {actual}, expected {expected} (tolerance {tolerance})"
        );
    }

    #[test]
    fn a_sphere_bounds_itself() {
        let scene = compiled(r#"{ type = "sphere", radius = 1.0, center = [1.0, 2.0, 3.0] }"#);
        let (centre, radius) = assert_contains(&scene, "sphere");
        assert_eq!(centre, Vec3::new(1.0, 2.0, 3.0));
        close(radius, 1.0, 1e-5);
        let (_, within) = sphere_of(&scene, 0.25).unwrap();
        close(within, 1.25, 1e-5);
    }

    #[test]
    fn every_finite_primitive_is_bounded_tightly() {
        // (object, centre, radius): centres are the nodes' unless the shape
        // is not symmetric about it.
        let s3 = 3f32.sqrt();
        let cases: &[(&str, Vec3, f32)] = &[
            (
                r#"{ type = "box", size = [2.0, 4.0, 6.0] }"#,
                Vec3::ZERO,
                14f32.sqrt(),
            ),
            (
                r#"{ type = "round-box", size = [2.0, 4.0, 6.0], radius = 0.5, center = [0.5, 0.0, 0.0] }"#,
                Vec3::new(0.5, 0.0, 0.0),
                8.75f32.sqrt() + 0.5,
            ),
            (
                r#"{ type = "box-frame", size = [2.0, 2.0, 2.0], thickness = 0.1 }"#,
                Vec3::ZERO,
                s3,
            ),
            (
                r#"{ type = "torus", major_radius = 1.0, minor_radius = 0.25 }"#,
                Vec3::ZERO,
                1.25,
            ),
            // A quarter turn: the ball on the chord.
            (
                r#"{ type = "capped-torus", angle = 90.0, major_radius = 1.0, minor_radius = 0.1 }"#,
                Vec3::new(0.0, 0.5f32.sqrt(), 0.0),
                0.5f32.sqrt() + 0.1,
            ),
            (
                r#"{ type = "capped-torus", angle = 260.0, major_radius = 1.0, minor_radius = 0.1 }"#,
                Vec3::ZERO,
                1.1,
            ),
            (
                r#"{ type = "link", length = 1.0, major_radius = 0.5, minor_radius = 0.1 }"#,
                Vec3::ZERO,
                1.1,
            ),
            (
                r#"{ type = "capped-cylinder", radius = 0.5, height = 2.0 }"#,
                Vec3::ZERO,
                1.25f32.sqrt(),
            ),
            (
                r#"{ type = "rounded-cylinder", radius = 0.5, rounding = 0.1, height = 2.0 }"#,
                Vec3::ZERO,
                0.97f32.sqrt() + 0.1,
            ),
            // Narrow: the ball through tip and rim, (tan^2 30 + 1) / 2 = 2/3.
            (
                r#"{ type = "cone", angle = 30.0, height = 1.0, center = [0.0, 1.0, 0.0] }"#,
                Vec3::new(0.0, 1.0 / 3.0, 0.0),
                2.0 / 3.0,
            ),
            // Wide: the base's ball holds the tip.
            (
                r#"{ type = "cone", angle = 60.0, height = 1.0 }"#,
                Vec3::new(0.0, -1.0, 0.0),
                s3,
            ),
            // Rims equally far from y = (0.25^2 - 1) / 4.
            (
                r#"{ type = "capped-cone", height = 2.0, bottom_radius = 1.0, top_radius = 0.25 }"#,
                Vec3::new(0.0, -0.234375, 0.0),
                (1.0f32 + 0.765625 * 0.765625).sqrt(),
            ),
            (
                r#"{ type = "capsule", a = [-1.0, 0.0, 0.0], b = [1.0, 1.0, 0.0], radius = 0.25 }"#,
                Vec3::new(0.0, 0.5, 0.0),
                0.5 * 5f32.sqrt() + 0.25,
            ),
            (
                r#"{ type = "hex-prism", radius = 0.5, height = 1.0 }"#,
                Vec3::ZERO,
                (1.0f32 / 3.0 + 0.25).sqrt(),
            ),
            (
                r#"{ type = "tri-prism", radius = 0.5, height = 1.0 }"#,
                Vec3::ZERO,
                0.5f32.sqrt(),
            ),
            (
                r#"{ type = "octahedron", size = 1.0, center = [0.0, 0.0, -2.0] }"#,
                Vec3::new(0.0, 0.0, -2.0),
                1.0,
            ),
            // Tall: the ball through apex and base corners, (1 - 1/2) / 2 up.
            (
                r#"{ type = "pyramid", height = 1.0 }"#,
                Vec3::new(0.0, 0.25, 0.0),
                0.75,
            ),
            // Flat: the base's ball holds the apex.
            (
                r#"{ type = "pyramid", height = 0.5 }"#,
                Vec3::ZERO,
                0.5f32.sqrt(),
            ),
            (
                r#"{ type = "ellipsoid", radii = [1.2, 0.5, 0.8] }"#,
                Vec3::ZERO,
                1.2,
            ),
            (
                r#"{ type = "revolve", offset = 1.0, profile = { type = "circle", center = [0.2, 0.5], radius = 0.25 } }"#,
                Vec3::new(0.0, 0.5, 0.0),
                1.45,
            ),
            (
                r#"{ type = "revolve", offset = 0.3, profile = { type = "rect", size = [0.2, 0.5] } }"#,
                Vec3::ZERO,
                0.2225f32.sqrt(),
            ),
            // A profile across the axis.
            (
                r#"{ type = "revolve", offset = 0.0, profile = { type = "rounded-rect", center = [0.0, 0.8], size = [0.6, 1.2], radius = 0.1 } }"#,
                Vec3::new(0.0, 0.8, 0.0),
                0.29f32.sqrt() + 0.1,
            ),
            (
                r#"{ type = "revolve", offset = 1.0, profile = { type = "hexagon", radius = 0.3 } }"#,
                Vec3::ZERO,
                1.0 + 0.6 / s3,
            ),
            (
                r#"{ type = "extrude", depth = 0.6, profile = { type = "hexagon", center = [0.1, 0.2], radius = 0.4 } }"#,
                Vec3::new(0.1, 0.2, 0.0),
                (0.64f32 / 3.0 + 0.09).sqrt(),
            ),
            (
                r#"{ type = "extrude", depth = 1.0, profile = { type = "circle", radius = 0.5 }, center = [0.0, 1.0, 0.0] }"#,
                Vec3::new(0.0, 1.0, 0.0),
                0.5f32.sqrt(),
            ),
        ];
        for &(object, centre, radius) in cases {
            let scene = compiled(object);
            let sphere = assert_contains(&scene, object);
            close3(sphere.0, centre, 1e-5);
            close(sphere.1, radius, 1e-4);
            // The solid reaches the sphere's edge (within the sampling).
            let fraction = reach(&scene, sphere);
            assert!(
                fraction > 0.85,
                "{object}: reaches {fraction} of the radius"
            );
        }
    }

    #[test]
    fn unbounded_and_user_shapes_have_no_bound() {
        for object in [
            r#"{ type = "plane", normal = [0.0, 1.0, 0.0] }"#,
            r#"{ type = "cylinder", radius = 0.5 }"#,
            r#"{ type = "wgsl", file = "wgsl/gyroid.wgsl", function = "gyroid_shell" }"#,
            r#"{ type = "repeat", period = [2.0, 0.0, 0.0], child = { type = "sphere", radius = 0.5 } }"#,
            // Unions and the first operand of a subtraction need every bound.
            r#"{ type = "union", children = [{ type = "sphere", radius = 1.0 }, { type = "plane", normal = [0.0, 1.0, 0.0] }] }"#,
            r#"{ type = "smooth-union", radius = 0.2, children = [{ type = "sphere", radius = 1.0 }, { type = "cylinder", radius = 0.5 }] }"#,
            r#"{ type = "subtraction", children = [{ type = "plane", normal = [0.0, 1.0, 0.0] }, { type = "sphere", radius = 1.0 }] }"#,
            r#"{ type = "round", radius = 0.1, child = { type = "plane", normal = [0.0, 1.0, 0.0] } }"#,
        ] {
            assert_eq!(sphere_of(&compiled(object), 0.0), None, "{object}");
        }
        let user = Ir::Primitive {
            shape: Shape::User("f".into()),
            slot: 0,
            object: 0,
        };
        assert_eq!(bounding_sphere(&user, &[], 0.0), None);
    }

    /// A combination node; blends get radius 0.4.
    fn combination(op: &str, children: &[&str]) -> String {
        let blend = if op.starts_with("smooth") || op.starts_with("chamfer") {
            "radius = 0.4, "
        } else {
            ""
        };
        format!(
            r#"{{ type = "{op}", {blend}children = [{}] }}"#,
            children.join(", ")
        )
    }

    #[test]
    fn combinations() {
        let left = r#"{ type = "sphere", radius = 1.0, center = [-2.0, 0.0, 0.0] }"#;
        let right = r#"{ type = "sphere", radius = 1.0, center = [2.0, 0.0, 0.0] }"#;
        let first = Vec3::new(-2.0, 0.0, 0.0);
        // (op, centre, radius)
        let cases = [
            ("union", Vec3::ZERO, 3.0),
            ("xor", Vec3::ZERO, 3.0),
            // One fold: at most k / 4 below the union.
            ("smooth-union", Vec3::ZERO, 3.1),
            // One fold: at most r / 2.
            ("chamfer-union", Vec3::ZERO, 3.2),
            ("subtraction", first, 1.0),
            ("smooth-subtraction", first, 1.0),
            ("chamfer-subtraction", first, 1.0),
        ];
        for (op, centre, radius) in cases {
            let scene = compiled(&combination(op, &[left, right]));
            let sphere = assert_contains(&scene, op);
            close3(sphere.0, centre, 1e-5);
            close(sphere.1, radius, 1e-5);
        }
        // Intersections take the smallest of their children's balls, and
        // need only one.
        let children = [
            r#"{ type = "sphere", radius = 2.0 }"#,
            r#"{ type = "box", size = [1.0, 1.0, 1.0], center = [0.5, 0.0, 0.0] }"#,
            r#"{ type = "plane", normal = [0.0, 1.0, 0.0] }"#,
        ];
        for op in [
            "intersection",
            "smooth-intersection",
            "chamfer-intersection",
        ] {
            let scene = compiled(&combination(op, &children));
            let sphere = assert_contains(&scene, op);
            close3(sphere.0, Vec3::new(0.5, 0.0, 0.0), 1e-6);
            close(sphere.1, 0.75f32.sqrt(), 1e-5);
        }
        // Three children fold twice: D = k/4 + (3k/4)^2 / 4k = 0.1 + 0.05625
        // for k = 0.4, and r/2 + r/4 for chamfers.
        let three = [
            r#"{ type = "sphere", radius = 0.5, center = [-1.0, 0.0, 0.0] }"#,
            r#"{ type = "sphere", radius = 0.5, center = [1.0, 0.0, 0.0] }"#,
            r#"{ type = "sphere", radius = 0.5 }"#,
        ];
        for (op, radius) in [("smooth-union", 1.65625), ("chamfer-union", 1.8)] {
            let scene = compiled(&combination(op, &three));
            let sphere = assert_contains(&scene, op);
            close3(sphere.0, Vec3::ZERO, 1e-5);
            close(sphere.1, radius, 1e-5);
        }
        // Identical children melt furthest, and there the deficit bound is
        // reached: forty unit spheres, k = 0.4, D after 39 folds.
        let mut deficit = 0.0f32;
        for _ in 0..39 {
            deficit += (0.4 - deficit).powi(2) / 1.6;
        }
        close(deficit, 0.364_894, 1e-5);
        let forty = vec![r#"{ type = "sphere", radius = 1.0 }"#; 40];
        let scene = compiled(&combination("smooth-union", &forty));
        let (centre, radius) = assert_contains(&scene, "forty spheres");
        close3(centre, Vec3::ZERO, 1e-6);
        close(radius, 1.0 + deficit, 1e-5);
        let just_inside = Vec3::X * (radius - 1e-3);
        assert!(eval(&scene.ir, scene.field(), just_inside).x <= 0.0);
        // So do two chamfered ones: (2x - r) / sqrt 2 <= 0 out to x = r / 2.
        let two = vec![r#"{ type = "sphere", radius = 1.0 }"#; 2];
        let scene = compiled(&combination("chamfer-union", &two));
        let (_, radius) = assert_contains(&scene, "two chamfered spheres");
        close(radius, 1.2, 1e-5);
        let just_inside = Vec3::Y * (radius - 1e-3);
        assert!(eval(&scene.ir, scene.field(), just_inside).x <= 0.0);
        // The ball is no fold of pairs: four unit spheres on a square's
        // corners, which folding pairs would bound by 3.51.
        let square = [
            r#"{ type = "sphere", radius = 1.0, center = [2.0, 0.0, 0.0] }"#,
            r#"{ type = "sphere", radius = 1.0, center = [0.0, 2.0, 0.0] }"#,
            r#"{ type = "sphere", radius = 1.0, center = [-2.0, 0.0, 0.0] }"#,
            r#"{ type = "sphere", radius = 1.0, center = [0.0, -2.0, 0.0] }"#,
        ];
        let (centre, radius) = assert_contains(&compiled(&combination("union", &square)), "square");
        close3(centre, Vec3::ZERO, 1e-3);
        close(radius, 3.0, 1e-3);
    }

    #[test]
    fn warps() {
        let sphere = r#"{ type = "sphere", radius = 0.5, center = [1.0, 0.0, 0.0] }"#;
        let warped = |warp: &str| format!("{{ {warp}, child = {sphere} }}");
        // (object, centre, radius)
        let cases = [
            (
                warped(r#"type = "translate", offset = [0.0, 2.0, 0.0]"#),
                Vec3::new(1.0, 2.0, 0.0),
                0.5,
            ),
            (
                warped(r#"type = "rotate", euler = [0.0, 0.0, 90.0]"#),
                Vec3::new(0.0, 1.0, 0.0),
                0.5,
            ),
            (
                warped(r#"type = "rotate", axis = [1.0, 1.0, 1.0], angle = 120.0"#),
                Vec3::new(0.0, 1.0, 0.0),
                0.5,
            ),
            (
                warped(r#"type = "scale", factor = 2.0"#),
                Vec3::new(2.0, 0.0, 0.0),
                1.0,
            ),
            (
                warped(r#"type = "scale", factor = [3.0, 1.0, 2.0]"#),
                Vec3::new(3.0, 0.0, 0.0),
                1.5,
            ),
            // Copies at x = 1 ± 2 and ± 4.
            (
                warped(r#"type = "repeat", period = [2.0, 0.0, 0.0], count = [2, 0, 0]"#),
                Vec3::new(1.0, 0.0, 0.0),
                4.5,
            ),
            (
                warped(r#"type = "repeat", period = [2.0, 0.0, 3.0], count = [1, 4, 1]"#),
                Vec3::new(1.0, 0.0, 0.0),
                0.5 + 13f32.sqrt(),
            ),
            (warped(r#"type = "mirror", axes = "x""#), Vec3::ZERO, 1.5),
            // Mirroring across a plane the ball does not reach moves nothing.
            (
                warped(r#"type = "mirror", axes = "yz""#),
                Vec3::new(1.0, 0.0, 0.0),
                0.5,
            ),
            (
                warped(r#"type = "polar-repeat", count = 6"#),
                Vec3::ZERO,
                1.5,
            ),
            (warped(r#"type = "twist", rate = 90.0"#), Vec3::ZERO, 1.5),
            (warped(r#"type = "bend", rate = 40.0"#), Vec3::ZERO, 1.5),
            // Elongation keeps the centre and adds the half length.
            (
                warped(r#"type = "elongate", length = [1.0, 0.0, 0.5]"#),
                Vec3::new(1.0, 0.0, 0.0),
                0.5 + 0.3125f32.sqrt(),
            ),
        ];
        for (object, centre, radius) in &cases {
            let scene = compiled(object);
            let sphere = assert_contains(&scene, object);
            close3(sphere.0, *centre, 1e-5);
            close(sphere.1, *radius, 1e-5);
        }
        // Off the axis of a twist or bend, centred on it, and an elongation
        // whose box is inside the child.
        for object in [
            r#"{ type = "twist", rate = 60.0, child = { type = "box", size = [0.6, 3.0, 0.6], center = [0.5, 0.0, 0.0] } }"#,
            r#"{ type = "twist", rate = 60.0, child = { type = "round-box", size = [0.7, 3.0, 0.7], radius = 0.08 } }"#,
            r#"{ type = "bend", rate = 40.0, child = { type = "round-box", size = [2.6, 0.4, 0.4], radius = 0.1, center = [0.0, 0.5, 0.3] } }"#,
            r#"{ type = "elongate", length = [2.0, 1.0, 0.0], child = { type = "torus", major_radius = 0.8, minor_radius = 0.2, center = [0.5, 0.0, 0.0] } }"#,
            r#"{ type = "elongate", length = [4.0, 4.0, 4.0], child = { type = "sphere", radius = 0.5, center = [3.0, 0.0, 0.0] } }"#,
            r#"{ type = "polar-repeat", count = 5, child = { type = "box", size = [0.5, 1.0, 0.5], center = [1.0, 0.5, 0.3] } }"#,
        ] {
            assert_contains(&compiled(object), object);
        }
        // Per-axis scale grows the field by 1/3 per unit at worst: with a
        // margin the ball grows by 3 times it.
        let scene = compiled(&warped(r#"type = "scale", factor = [3.0, 1.0, 2.0]"#));
        close(sphere_of(&scene, 0.1).unwrap().1, 1.8, 1e-5);
        // An ellipsoid's by (1.2^2 + 0.6^2) / (2 1.2 0.6) = 1.25 times it.
        let scene = compiled(r#"{ type = "ellipsoid", radii = [1.2, 0.6, 0.8] }"#);
        close(sphere_of(&scene, 0.1).unwrap().1, 1.325, 1e-5);
    }

    #[test]
    fn shells() {
        let cases = [
            (
                r#"{ type = "round", radius = 0.2, child = { type = "box", size = [1.0, 1.0, 1.0] } }"#,
                0.75f32.sqrt() + 0.2,
            ),
            (
                r#"{ type = "onion", thickness = 0.1, child = { type = "sphere", radius = 1.0 } }"#,
                1.1,
            ),
            (
                r#"{ type = "displace", pattern = "sines", frequency = 5.0, amplitude = 0.25, child = { type = "sphere", radius = 1.0 } }"#,
                1.25,
            ),
            (
                r#"{ type = "displace", pattern = "sines", frequency = 5.0, amplitude = -0.25, child = { type = "sphere", radius = 1.0 } }"#,
                1.25,
            ),
            (
                r#"{ type = "displace", pattern = "fbm", frequency = 1.5, amplitude = 0.35, octaves = 5, child = { type = "sphere", radius = 1.0 } }"#,
                1.0 + 0.35 * 1.44,
            ),
        ];
        for (object, radius) in cases {
            let scene = compiled(object);
            let sphere = assert_contains(&scene, object);
            close3(sphere.0, Vec3::ZERO, 1e-6);
            close(sphere.1, radius, 1e-5);
        }
        // An fBm displacement that reaches far beyond the sphere: the bound
        // must hold where the noise peaks, not where it averages.
        let scene = compiled(
            r#"{ type = "displace", pattern = "fbm", frequency = 3.0, amplitude = 1.0, octaves = 1, child = { type = "sphere", radius = 0.5 } }"#,
        );
        assert_contains(&scene, "strong fbm");
        // A flat ellipsoid's field understates the distance off its axes, so
        // rounding it by 0.5 reaches 2.9 out (found by a sweep of
        // directions), past the 2.5 that G = 1 would allow; G = 2.08 allows 3.3.
        let scene = compiled(
            r#"{ type = "round", radius = 0.5, child = { type = "ellipsoid", radii = [2.0, 0.4, 0.6] } }"#,
        );
        let (_, radius) = assert_contains(&scene, "rounded ellipsoid");
        close(radius, 3.3, 1e-5);
    }

    #[test]
    fn nested_trees() {
        for object in [
            // Growth factors inside blends and displacement: a stretched
            // ellipsoid and a tri-prism (both with G > 1) melted and displaced.
            r#"{ type = "displace", pattern = "sines", frequency = 4.0, amplitude = 0.15, child = { type = "smooth-union", radius = 0.5, children = [{ type = "scale", factor = [2.0, 0.5, 1.0], child = { type = "ellipsoid", radii = [1.0, 0.4, 0.6] } }, { type = "rotate", euler = [30.0, 10.0, 70.0], child = { type = "tri-prism", radius = 0.8, height = 0.3, center = [0.0, 0.8, 0.0] } }] } }"#,
            r#"{ type = "onion", thickness = 0.05, child = { type = "round", radius = 0.1, child = { type = "elongate", length = [1.0, 0.0, 0.0], child = { type = "twist", rate = 45.0, child = { type = "box", size = [0.4, 2.0, 0.4], center = [0.3, 0.0, 0.0] } } } } }"#,
            r#"{ type = "mirror", axes = "xz", child = { type = "translate", offset = [1.0, 0.0, 1.0], child = { type = "polar-repeat", count = 3, child = { type = "bend", rate = 30.0, child = { type = "capsule", a = [0.2, 0.0, 0.0], b = [0.8, 0.3, 0.0], radius = 0.1 } } } } }"#,
            r#"{ type = "chamfer-union", radius = 0.3, children = [{ type = "xor", children = [{ type = "sphere", radius = 1.0 }, { type = "box", size = [1.5, 1.5, 1.5], center = [0.5, 0.5, 0.0] }] }, { type = "repeat", period = [0.8, 0.0, 0.8], count = [2, 0, 1], child = { type = "capped-cone", height = 0.5, bottom_radius = 0.2, top_radius = 0.05 } }, { type = "smooth-subtraction", radius = 0.2, children = [{ type = "octahedron", size = 0.7, center = [0.0, 1.5, 0.0] }, { type = "plane", normal = [0.0, 1.0, 0.0], offset = -1.5 }] }] }"#,
            r#"{ type = "scale", factor = 0.5, child = { type = "smooth-union", radius = 0.6, children = [{ type = "pyramid", height = 1.5 }, { type = "link", length = 0.6, major_radius = 0.4, minor_radius = 0.1, center = [0.0, 1.0, 0.0] }, { type = "hex-prism", radius = 0.3, height = 1.0 }, { type = "displace", pattern = "fbm", frequency = 2.0, amplitude = 0.2, child = { type = "capped-torus", angle = 120.0, major_radius = 0.7, minor_radius = 0.1 } }] } }"#,
        ] {
            assert_contains(&compiled(object), object);
        }
    }

    enum Expected {
        /// A plane or the like.
        Unbounded,
        /// A radius worked by hand from the rules above.
        ByHand(f32),
        /// The rules' radius with the smallest ball holding the children's,
        /// found apart from this code (200000 Bădoiu–Clarkson steps); the
        /// 64 steps here may leave it up to 0.5% larger.
        Near(f32),
        /// A radius measured from this code, for a tree too large to work by
        /// hand.
        Measured(f32),
    }

    #[test]
    fn example_scenes() {
        use Expected::*;
        let examples: &[(&str, Expected)] = &[
            // Three axes of 1.5 with tip balls of 0.12 and a ball at the origin.
            ("axes.toml", Measured(1.4230402)),
            // Round box 2.6 x 0.4 x 0.4, r 0.1, centred: |(1.2, 0.1, 0.1)| + 0.1.
            ("bent-bar.toml", ByHand(1.46f32.sqrt() + 0.1)),
            // A link (0.2 + 0.3 + 0.08) 1.2 off the axis, swept around it.
            ("chain.toml", ByHand(1.78)),
            // Bars of |(1.1, 0.25, 0.25)|, three chamfered: + 0.25 (1/2 + 1/4).
            ("chamfered-cross.toml", ByHand(1.335f32.sqrt() + 0.1875)),
            // The intersection's sphere.
            ("csg-classic.toml", ByHand(1.05)),
            ("csg-classic.json", ByHand(1.05)),
            // 2.33064 holds the children; 49 folds of k = 0.3 add 0.27849.
            ("fifty-blend.toml", Near(2.60913)),
            // The sphere the user's gyroid is intersected with.
            ("gyroid.toml", ByHand(1.2)),
            // A floor plane.
            ("lit.toml", Unbounded),
            // The blob's three spheres in 1.12920, + 0.15625 for two folds of
            // k = 0.4, and the slab's ball |(1.5, 0.1, 1.5)| at y = -1.
            ("orbit.toml", ByHand(2.25117)),
            ("primitives.toml", Measured(3.65117)),
            // Round box |(0.15, 0.3, 0.15)| + 0.1, copies 2 x 0.9 off on x and z.
            (
                "repetition.toml",
                ByHand(0.135f32.sqrt() + 0.1 + 6.48f32.sqrt()),
            ),
            // Ellipsoid 1.2 (G = (1.2^2 + 0.9^2) / (2 1.2 0.9)) under fBm
            // 0.35 x 1.44.
            ("rock.toml", ByHand(1.2 + 0.35 * 1.44 * 2.25 / 2.16)),
            // 1.49258 holds the children; 4 folds of k = 0.5 add 0.27508.
            ("smooth-blob.toml", Near(1.76766)),
            // The heightfield's box 8 x 1.6 x 8 (its image reaches value 1)
            // at y = 0.8, |(4, 0.8, 4)|, and the water's |(4, 0.35, 4)| at
            // y = 0.35: the ball holding both, (0.45 + r1 + r2) / 2.
            (
                "terrain.toml",
                ByHand(0.5 * (0.45 + 32.64f32.sqrt() + 32.1225f32.sqrt())),
            ),
            // A floor plane under the textured block.
            ("textured.toml", Unbounded),
            // Round box |(0.27, 1.42, 0.27)| + 0.08.
            ("twisted-column.toml", ByHand(2.1622f32.sqrt() + 0.08)),
            // Circle 0.7 at 0 and rounded rect |(0.2, 0.5)| + 0.1 at 0.8,
            // melted (+ 0.3 / 4), onion 0.04.
            (
                "vase.toml",
                ByHand(0.5 * (0.8 + 0.7 + 0.29f32.sqrt() + 0.1) + 0.075 + 0.04),
            ),
            ("seed/diffuse.toml", ByHand(1.0)),
            ("seed/displaced.toml", ByHand(1.25)),
            ("seed/flat.toml", ByHand(1.0)),
            ("seed/normals.toml", ByHand(1.0)),
        ];
        let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
        let mut listed: Vec<String> = examples.iter().map(|(f, _)| f.to_string()).collect();
        listed.sort();
        let mut found = Vec::new();
        for dir in [folder.clone(), folder.join("seed")] {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if matches!(
                    path.extension().and_then(|e| e.to_str()),
                    Some("toml" | "json")
                ) {
                    let relative = path.strip_prefix(&folder).unwrap();
                    found.push(relative.to_str().unwrap().to_owned());
                }
            }
        }
        found.sort();
        assert_eq!(found, listed, "every example is listed");
        for (file, expected) in examples {
            let scene = Scene::load(&folder.join(file)).unwrap().compiled;
            let sphere = sphere_of(&scene, 0.0);
            eprintln!("{file}: {sphere:?}");
            match expected {
                Unbounded => assert_eq!(sphere, None, "{file}"),
                ByHand(radius) | Measured(radius) => {
                    let (_, actual) = sphere.unwrap_or_else(|| panic!("{file}: no bound"));
                    close(actual, *radius, 1e-4);
                }
                Near(radius) => {
                    let (_, actual) = sphere.unwrap_or_else(|| panic!("{file}: no bound"));
                    assert!(
                        actual > radius - 1e-4 && actual < radius * 1.005,
                        "{file}: {actual} against {radius}"
                    );
                }
            }
            // The user's WGSL evaluates to +inf on the CPU: nothing to check.
            if sphere.is_some() && !has_user_code(&scene.ir) {
                assert_contains(&scene, file);
            }
            if let Some(sphere) = sphere.filter(|_| !has_user_code(&scene.ir)) {
                // The rock's fBm is bounded by the proven 1.44, not the 0.995
                // it was seen to reach, and where the ellipsoid is longest it
                // does not peak.
                let least = if *file == "rock.toml" { 0.7 } else { 0.8 };
                let fraction = reach(&scene, sphere);
                assert!(fraction > least, "{file}: reaches {fraction} of the radius");
            }
        }
    }
}
