//! The signed-distance catalogue of `shaders/lib/sdf.wgsl`, written again in
//! Rust so the CPU reference tracer and the tests evaluate the same field as the
//! kernel. Every function has the name and argument order of its WGSL twin and
//! performs the same f32 operations in the same order, so CPU and GPU differ
//! only by the precision of the device's builtins (sqrt, sin, fused multiplies).
//!
//! Formulas follow Inigo Quilez's "distfunctions" and "smin" articles. "Exact"
//! means the value is the Euclidean distance to the surface (negative inside);
//! "bound" means its magnitude never exceeds that distance and its sign is right.
//! Unless a doc line says otherwise, a primitive is centred at the origin of its
//! local frame and its axis is +y.

use glam::{Mat3, UVec3, Vec2, Vec3, Vec4};

/// sqrt(3) / 2, written with the same digits as the WGSL constant.
const SQRT3_HALF: f32 = 0.8660254;
/// 1 / sqrt(3), written with the same digits as the WGSL constant.
const INV_SQRT3: f32 = 0.57735026;
/// 1 / 1.0364, the largest magnitude of Perlin's 12-gradient noise (found
/// numerically, at about (0.355, 0.481, 0.5) in a cell), rounded down.
pub(crate) const NOISE_GRADIENT_SCALE: f32 = 0.96;

/// WGSL's `sign`: 0 for 0, unlike `f32::signum`.
fn sign(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// WGSL's `clamp` (min of max), which unlike `f32::clamp` never panics.
fn clamp(x: f32, low: f32, high: f32) -> f32 {
    x.max(low).min(high)
}

/// WGSL's `round`, which rounds halfway cases to even.
fn round(x: f32) -> f32 {
    x.round_ties_even()
}

fn xz(p: Vec3) -> Vec2 {
    Vec2::new(p.x, p.z)
}

fn xy(p: Vec3) -> Vec2 {
    Vec2::new(p.x, p.y)
}

// ---------------------------------------------------------------------------
// Primitives
// ---------------------------------------------------------------------------

/// Sphere of `radius`. Exact.
pub fn sd_sphere(p: Vec3, radius: f32) -> f32 {
    p.length() - radius
}

/// Box with half extents `half_size`. Exact.
pub fn sd_box(p: Vec3, half_size: Vec3) -> f32 {
    let q = p.abs() - half_size;
    q.max(Vec3::ZERO).length() + q.x.max(q.y.max(q.z)).min(0.0)
}

/// Box with half extents `half_size` (rounding included) and edges rounded by
/// `radius` (at most the smallest half extent). Exact.
pub fn sd_round_box(p: Vec3, half_size: Vec3, radius: f32) -> f32 {
    let q = p.abs() - half_size + radius;
    q.max(Vec3::ZERO).length() + q.x.max(q.y.max(q.z)).min(0.0) - radius
}

/// The twelve edges of a box with outer half extents `half_size`, each a bar of
/// square section 2 `thickness` wide (IQ's e is half the bar's width), flush
/// with the box's faces. Exact.
pub fn sd_box_frame(p: Vec3, half_size: Vec3, thickness: f32) -> f32 {
    let p = p.abs() - half_size;
    let q = (p + thickness).abs() - thickness;
    let a = Vec3::new(p.x, q.y, q.z).max(Vec3::ZERO).length() + p.x.max(q.y.max(q.z)).min(0.0);
    let b = Vec3::new(q.x, p.y, q.z).max(Vec3::ZERO).length() + q.x.max(p.y.max(q.z)).min(0.0);
    let c = Vec3::new(q.x, q.y, p.z).max(Vec3::ZERO).length() + q.x.max(q.y.max(p.z)).min(0.0);
    a.min(b).min(c)
}

/// Torus around the y axis: ring of radius `major` in the xz plane, tube of
/// radius `minor`. Exact.
pub fn sd_torus(p: Vec3, major: f32, minor: f32) -> f32 {
    let q = Vec2::new(xz(p).length() - major, p.y);
    q.length() - minor
}

/// Arc of a torus (IQ's sdCappedTorus): ring of radius `major` in the xy plane
/// (axis z), tube `minor`, with round ends. The arc is symmetric about
/// +y and spans the angles up to a from +y on either side, where
/// `half_angle_sin_cos` = (sin a, cos a); the gap faces -y. Exact.
pub fn sd_capped_torus(p: Vec3, half_angle_sin_cos: Vec2, major: f32, minor: f32) -> f32 {
    let sc = half_angle_sin_cos;
    let p = Vec3::new(p.x.abs(), p.y, p.z);
    let k = if sc.y * p.x > sc.x * p.y {
        xy(p).dot(sc)
    } else {
        xy(p).length()
    };
    // The radicand is a squared distance; max() keeps rounding from making it negative.
    (p.dot(p) + major * major - 2.0 * major * k).max(0.0).sqrt() - minor
}

/// Chain link (IQ's sdLink): a torus of ring radius `major` and tube `minor` in
/// the xy plane, cut at y = 0 and stretched by `half_length` up and down, so its
/// straight parts run along y from -half_length to half_length. Exact.
pub fn sd_link(p: Vec3, half_length: f32, major: f32, minor: f32) -> f32 {
    let q = Vec3::new(p.x, (p.y.abs() - half_length).max(0.0), p.z);
    Vec2::new(xy(q).length() - major, q.z).length() - minor
}

/// Infinite cylinder of `radius` along y. Exact.
pub fn sd_infinite_cylinder(p: Vec3, radius: f32) -> f32 {
    xz(p).length() - radius
}

/// Cylinder of `radius` along y, from -half_height to half_height. Exact.
pub fn sd_capped_cylinder(p: Vec3, radius: f32, half_height: f32) -> f32 {
    let d = Vec2::new(xz(p).length(), p.y).abs() - Vec2::new(radius, half_height);
    d.x.max(d.y).min(0.0) + d.max(Vec2::ZERO).length()
}

/// Cylinder of outer `radius` along y, from -half_height to half_height, its
/// two rims rounded by `rounding` (the rounding lies inside `radius` and
/// `half_height`, as in [`sd_round_box`]). Exact.
pub fn sd_rounded_cylinder(p: Vec3, radius: f32, rounding: f32, half_height: f32) -> f32 {
    let d = Vec2::new(
        xz(p).length() - radius + rounding,
        p.y.abs() - half_height + rounding,
    );
    d.x.max(d.y).min(0.0) + d.max(Vec2::ZERO).length() - rounding
}

/// Solid cone (IQ's exact sdCone) with its tip at the origin pointing +y and its
/// base disk at y = -height; `angle_sin_cos` = (sin a, cos a) of the half
/// angle a at the tip, so the base radius is height * tan a. Exact.
pub fn sd_cone(p: Vec3, angle_sin_cos: Vec2, height: f32) -> f32 {
    let c = angle_sin_cos;
    let q = height * Vec2::new(c.x / c.y, -1.0);
    let w = Vec2::new(xz(p).length(), p.y);
    let a = w - q * clamp(w.dot(q) / q.dot(q), 0.0, 1.0);
    let b = w - q * Vec2::new(clamp(w.x / q.x, 0.0, 1.0), 1.0);
    let k = sign(q.y);
    let d = a.dot(a).min(b.dot(b));
    let s = (k * (w.x * q.y - w.y * q.x)).max(k * (w.y - q.y));
    d.sqrt() * sign(s)
}

/// Truncated cone along y from -half_height (disk of `radius_bottom`) to
/// half_height (disk of `radius_top`). Exact.
pub fn sd_capped_cone(p: Vec3, half_height: f32, radius_bottom: f32, radius_top: f32) -> f32 {
    let q = Vec2::new(xz(p).length(), p.y);
    let k1 = Vec2::new(radius_top, half_height);
    let k2 = Vec2::new(radius_top - radius_bottom, 2.0 * half_height);
    let rim = if q.y < 0.0 { radius_bottom } else { radius_top };
    let ca = Vec2::new(q.x - q.x.min(rim), q.y.abs() - half_height);
    let cb = q - k1 + k2 * clamp((k1 - q).dot(k2) / k2.dot(k2), 0.0, 1.0);
    let s = if cb.x < 0.0 && ca.y < 0.0 { -1.0 } else { 1.0 };
    s * ca.dot(ca).min(cb.dot(cb)).sqrt()
}

/// Capsule: the points within `radius` of the segment from `a` to `b` (a sphere
/// when a == b). Exact.
pub fn sd_capsule(p: Vec3, a: Vec3, b: Vec3, radius: f32) -> f32 {
    let pa = p - a;
    let ba = b - a;
    // The floor turns a == b into a sphere instead of 0 / 0.
    let h = clamp(pa.dot(ba) / ba.dot(ba).max(1e-30), 0.0, 1.0);
    (pa - ba * h).length() - radius
}

/// Half space below the plane dot(p, unit_normal) + offset = 0; `unit_normal`
/// must have length 1 and points out of the solid. Exact.
pub fn sd_plane(p: Vec3, unit_normal: Vec3, offset: f32) -> f32 {
    p.dot(unit_normal) + offset
}

/// Hexagonal prism along z (as IQ has it), from -half_height to half_height;
/// `radius` is the apothem (centre to the middle of a side): two sides face
/// ±y and two corners lie on the x axis at ±2 radius / sqrt(3). Exact.
pub fn sd_hex_prism(p: Vec3, radius: f32, half_height: f32) -> f32 {
    let k = Vec2::new(-SQRT3_HALF, 0.5);
    let p = p.abs();
    let f = xy(p) - 2.0 * k.dot(xy(p)).min(0.0) * k;
    let e = f - Vec2::new(clamp(f.x, -INV_SQRT3 * radius, INV_SQRT3 * radius), radius);
    let d = Vec2::new(e.length() * sign(f.y - radius), p.z - half_height);
    d.x.max(d.y).min(0.0) + d.max(Vec2::ZERO).length()
}

/// Triangular prism along z (IQ's sdTriPrism), from -half_height to
/// half_height: an equilateral triangle in xy with its centroid at the origin,
/// apex at (0, radius) and base at y = -radius / 2 (`radius` is the
/// circumradius). A bound: exact inside and off the edges, too small near them.
pub fn sd_tri_prism(p: Vec3, radius: f32, half_height: f32) -> f32 {
    let q = p.abs();
    (q.z - half_height).max((q.x * SQRT3_HALF + p.y * 0.5).max(-p.y) - radius * 0.5)
}

/// Regular octahedron |x| + |y| + |z| = `size` (its corners at distance `size`
/// on the axes). Exact.
pub fn sd_octahedron(p: Vec3, size: f32) -> f32 {
    let p = p.abs();
    let m = p.x + p.y + p.z - size;
    let q = if 3.0 * p.x < m {
        p
    } else if 3.0 * p.y < m {
        Vec3::new(p.y, p.z, p.x)
    } else if 3.0 * p.z < m {
        Vec3::new(p.z, p.x, p.y)
    } else {
        return m * INV_SQRT3;
    };
    let k = clamp(0.5 * (q.z - q.y + size), 0.0, size);
    Vec3::new(q.x, q.y - size + k, q.z - k).length()
}

/// Square pyramid: unit square base in the xz plane at y = 0 (x and z in
/// [-0.5, 0.5]), apex at (0, height, 0). Exact. IQ's sdPyramid measures only
/// the four side triangles, which overstates the distance below the base and
/// the depth just above it; the base is added here.
pub fn sd_pyramid(p: Vec3, height: f32) -> f32 {
    // Below the base plane the nearest point is on the base square.
    if p.y < 0.0 {
        let e = (Vec2::new(p.x.abs(), p.z.abs()) - 0.5).max(Vec2::ZERO);
        return Vec3::new(e.x, p.y, e.y).length();
    }
    let m2 = height * height + 0.25;
    let mut px = p.x.abs();
    let mut pz = p.z.abs();
    if pz > px {
        std::mem::swap(&mut px, &mut pz);
    }
    px -= 0.5;
    pz -= 0.5;
    let py = p.y;
    let q = Vec3::new(pz, height * py - 0.5 * px, height * px + 0.5 * py);
    let s = (-q.x).max(0.0);
    let t = clamp((q.y - 0.5 * pz) / (m2 + 0.25), 0.0, 1.0);
    let a = m2 * (q.x + s) * (q.x + s) + q.y * q.y;
    let b = m2 * (q.x + 0.5 * t) * (q.x + 0.5 * t) + (q.y - m2 * t) * (q.y - m2 * t);
    let d2 = if q.y.min(-q.x * m2 - q.y * 0.5) > 0.0 {
        0.0
    } else {
        a.min(b)
    };
    let sides = ((d2 + q.z * q.z) / m2).sqrt() * sign(q.z.max(-py));
    // Inside, the base may be nearer than the sides.
    sides.max(-py)
}

/// Ellipsoid with semi-axes `radii`, IQ's improved estimate k0 (k0 - 1) / k1.
/// Exact when all radii agree (a sphere) and at the centre. Otherwise its sign
/// is right everywhere and outside it never exceeds the distance (though its
/// gradient can exceed 1 there); inside it can overstate the depth.
pub fn sd_ellipsoid(p: Vec3, radii: Vec3) -> f32 {
    let k0 = (p / radii).length();
    let k1 = (p / (radii * radii)).length();
    // At the centre the estimate is 0 / 0; the distance there is the smallest radius.
    if k1 == 0.0 {
        return -radii.x.min(radii.y.min(radii.z));
    }
    k0 * (k0 - 1.0) / k1
}

// ---------------------------------------------------------------------------
// 2D profiles (for dom_revolve and op_extrude)
// ---------------------------------------------------------------------------

/// Circle of `radius`. Exact.
pub fn sd2_circle(q: Vec2, radius: f32) -> f32 {
    q.length() - radius
}

/// Rectangle with half extents `half_size`. Exact.
pub fn sd2_box(q: Vec2, half_size: Vec2) -> f32 {
    let d = q.abs() - half_size;
    d.max(Vec2::ZERO).length() + d.x.max(d.y).min(0.0)
}

/// Rectangle with half extents `half_size` (rounding included) and corners
/// rounded by `radius`. Exact.
pub fn sd2_rounded_box(q: Vec2, half_size: Vec2, radius: f32) -> f32 {
    let d = q.abs() - half_size + radius;
    d.max(Vec2::ZERO).length() + d.x.max(d.y).min(0.0) - radius
}

/// Unsigned distance to the segment from `a` to `b` (a point when a == b).
/// Exact.
pub fn sd2_segment(q: Vec2, a: Vec2, b: Vec2) -> f32 {
    let pa = q - a;
    let ba = b - a;
    let h = clamp(pa.dot(ba) / ba.dot(ba).max(1e-30), 0.0, 1.0);
    (pa - ba * h).length()
}

/// Regular hexagon of apothem `radius`, sides facing ±y, corners on the x axis
/// (the section of [`sd_hex_prism`]). Exact.
pub fn sd2_hexagon(q: Vec2, radius: f32) -> f32 {
    let k = Vec2::new(-SQRT3_HALF, 0.5);
    let a = q.abs();
    let f = a - 2.0 * k.dot(a).min(0.0) * k;
    let e = f - Vec2::new(clamp(f.x, -INV_SQRT3 * radius, INV_SQRT3 * radius), radius);
    e.length() * sign(e.y)
}

// ---------------------------------------------------------------------------
// Profile adapters
// ---------------------------------------------------------------------------

/// The 2D point at which to evaluate a profile revolved around the y axis:
/// (length(p.xz) - offset, p.y). Exact if the profile is.
pub fn dom_revolve(p: Vec3, offset: f32) -> Vec2 {
    Vec2::new(xz(p).length() - offset, p.y)
}

/// Extrudes a profile along z from -half_depth to half_depth; the caller passes
/// `profile_distance` = the profile's distance at p.xy. Exact if the profile is.
pub fn op_extrude(p: Vec3, profile_distance: f32, half_depth: f32) -> f32 {
    let w = Vec2::new(profile_distance, p.z.abs() - half_depth);
    w.x.max(w.y).min(0.0) + w.max(Vec2::ZERO).length()
}

// ---------------------------------------------------------------------------
// Operators on distances
// ---------------------------------------------------------------------------

/// Union: min(a, b). Exact outside both, a bound inside.
pub fn op_union(a: f32, b: f32) -> f32 {
    a.min(b)
}

/// Intersection: max(a, b). A bound.
pub fn op_intersection(a: f32, b: f32) -> f32 {
    a.max(b)
}

/// a minus b: max(a, -b). A bound.
pub fn op_subtraction(a: f32, b: f32) -> f32 {
    a.max(-b)
}

/// Symmetric difference: max(min(a, b), -max(a, b)). A bound.
pub fn op_xor(a: f32, b: f32) -> f32 {
    a.min(b).max(-a.max(b))
}

/// Smooth union with the quadratic polynomial smooth min: h = max(k - |a - b|,
/// 0) / k, min(a, b) - h h k / 4. `k` > 0 is the blend radius; equal to min
/// where |a - b| >= k, at most k / 4 below it. A bound.
pub fn op_smooth_union(a: f32, b: f32, k: f32) -> f32 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// Smooth intersection, the dual of [`op_smooth_union`]: max(a, b) + h h k / 4.
pub fn op_smooth_intersection(a: f32, b: f32, k: f32) -> f32 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.max(b) + h * h * k * 0.25
}

/// Smooth a minus b: [`op_smooth_intersection`] of a and -b.
pub fn op_smooth_subtraction(a: f32, b: f32, k: f32) -> f32 {
    let h = (k - (a + b).abs()).max(0.0) / k;
    a.max(-b) + h * h * k * 0.25
}

/// The weight in [0, 1] of b in [`op_smooth_union`] (0 = all a, 1 = all b),
/// for blending ids or materials: clamp(0.5 + 0.5 (a - b) / k, 0, 1), which is
/// the derivative of the smooth union with respect to b (IQ's mix factor).
pub fn op_smooth_mix(a: f32, b: f32, k: f32) -> f32 {
    clamp(0.5 + 0.5 * (a - b) / k, 0.0, 1.0)
}

/// Union with a 45° chamfer of size `r`: min(min(a, b), (a + b - r) sqrt(1/2))
/// (hg_sdf's fOpUnionChamfer). Exact where the surfaces meet at right angles;
/// elsewhere the chamfer term's gradient can reach sqrt(2), so it is not a
/// bound there.
pub fn op_chamfer_union(a: f32, b: f32, r: f32) -> f32 {
    a.min(b).min((a + b - r) * std::f32::consts::FRAC_1_SQRT_2)
}

/// Intersection with a 45° chamfer of size `r` (the dual of the union):
/// max(max(a, b), (a + b + r) sqrt(1/2)). Lipschitz up to sqrt(2), like
/// [`op_chamfer_union`].
pub fn op_chamfer_intersection(a: f32, b: f32, r: f32) -> f32 {
    a.max(b).max((a + b + r) * std::f32::consts::FRAC_1_SQRT_2)
}

/// a minus b with a 45° chamfer of size `r`: the chamfered intersection of a
/// and -b, max(max(a, -b), (a - b + r) sqrt(1/2)). Lipschitz up to sqrt(2).
pub fn op_chamfer_subtraction(a: f32, b: f32, r: f32) -> f32 {
    a.max(-b).max((a - b + r) * std::f32::consts::FRAC_1_SQRT_2)
}

/// Rounds a shape by `radius`: d - radius (grows it by radius). Exact if d is.
pub fn op_round(d: f32, radius: f32) -> f32 {
    d - radius
}

/// Hollows a shape into a shell of half `thickness` around its surface:
/// |d| - thickness. Exact if d is.
pub fn op_onion(d: f32, thickness: f32) -> f32 {
    d.abs() - thickness
}

// ---------------------------------------------------------------------------
// Domain operators
// ---------------------------------------------------------------------------

/// IQ's exact elongation by `h` (half the length inserted on each axis). With
/// q = |p| - h it returns xyz = sign(p) max(q, 0), the point at which to
/// evaluate the child, and w = min(max(q.x, q.y, q.z), 0); the elongated
/// distance is child(xyz) + w. Always 1-Lipschitz and a bound if the child is
/// exact; exact when, seen from the collapsed point, the child's nearest point
/// lies in the collapsed planes (e.g. spheres, boxes, a torus stretched along
/// one axis), not for a torus stretched across its hole.
pub fn dom_elongate(p: Vec3, h: Vec3) -> Vec4 {
    let q = p.abs() - h;
    let m = q.max(Vec3::ZERO);
    Vec4::new(
        sign(p.x) * m.x,
        sign(p.y) * m.y,
        sign(p.z) * m.z,
        q.x.max(q.y.max(q.z)).min(0.0),
    )
}

fn repeat_axis(x: f32, period: f32) -> f32 {
    if period == 0.0 {
        x
    } else {
        x - period * round(x / period)
    }
}

fn repeat_limited_axis(x: f32, period: f32, count: f32) -> f32 {
    if period == 0.0 {
        x
    } else {
        x - period * clamp(round(x / period), -count, count)
    }
}

/// Infinite repetition with cell size `period`: p - period round(p / period)
/// (halfway rounds to even, as WGSL does). A zero component leaves that axis
/// unrepeated. Exact if the child fits inside its cell.
pub fn dom_repeat(p: Vec3, period: Vec3) -> Vec3 {
    Vec3::new(
        repeat_axis(p.x, period.x),
        repeat_axis(p.y, period.y),
        repeat_axis(p.z, period.z),
    )
}

/// Repetition with cell size `period` limited to `count` copies on each side
/// of the centre (2 count + 1 in all; whole numbers), IQ's
/// p - period clamp(round(p / period), -count, count). A zero period leaves
/// that axis unrepeated.
pub fn dom_repeat_limited(p: Vec3, period: Vec3, count: Vec3) -> Vec3 {
    Vec3::new(
        repeat_limited_axis(p.x, period.x, count.x),
        repeat_limited_axis(p.y, period.y, count.y),
        repeat_limited_axis(p.z, period.z, count.z),
    )
}

/// Mirrors the axes whose component of `axes` is non-zero (normally 1): abs()
/// on those coordinates.
pub fn dom_mirror(p: Vec3, axes: Vec3) -> Vec3 {
    Vec3::new(
        if axes.x != 0.0 { p.x.abs() } else { p.x },
        if axes.y != 0.0 { p.y.abs() } else { p.y },
        if axes.z != 0.0 { p.z.abs() } else { p.z },
    )
}

/// Polar repetition around the y axis into `count` equal sectors (a whole
/// number >= 1): folds the angle atan2(p.z, p.x) into the sector centred on +x,
/// [-pi / count, pi / count), keeping length(p.xz) and p.y.
pub fn dom_polar_repeat(p: Vec3, count: f32) -> Vec3 {
    let sector = std::f32::consts::TAU / count;
    let a = p.z.atan2(p.x) + sector * 0.5;
    let a = a - sector * (a / sector).floor() - sector * 0.5;
    let r = xz(p).length();
    Vec3::new(a.cos() * r, p.y, a.sin() * r)
}

/// Twist around the y axis: rotates p.xz by the angle rate p.y (radians, from
/// +x towards +z). Not distance-preserving: within radius r of the axis, scale
/// the child's distance by 1 / sqrt(1 + (rate r)^2) to keep a bound.
pub fn dom_twist(p: Vec3, rate: f32) -> Vec3 {
    let c = (rate * p.y).cos();
    let s = (rate * p.y).sin();
    Vec3::new(c * p.x - s * p.z, p.y, s * p.x + c * p.z)
}

/// Bend in the xy plane: rotates p.xy by the angle rate p.x (radians, from +x
/// towards +y). Not distance-preserving, like [`dom_twist`].
pub fn dom_bend(p: Vec3, rate: f32) -> Vec3 {
    let c = (rate * p.x).cos();
    let s = (rate * p.x).sin();
    Vec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z)
}

/// Rotation (or any linear map) of the point: m p, summed column by column.
/// Pass the inverse (transpose) of the object's rotation. Exact for rotations.
pub fn dom_rotate(p: Vec3, m: Mat3) -> Vec3 {
    m.x_axis * p.x + m.y_axis * p.y + m.z_axis * p.z
}

/// Uniform scale by `s`: returns p / s; the caller multiplies the child's
/// distance by s. Exact if the child is.
pub fn dom_scale(p: Vec3, s: f32) -> Vec3 {
    p / s
}

// ---------------------------------------------------------------------------
// Displacement and noise
// ---------------------------------------------------------------------------

/// The tutorial's displacement: sin(f x) sin(f y) sin(f z), multiplied left to
/// right, with f = `frequency`. In [-1, 1].
pub fn noise_sines(p: Vec3, frequency: f32) -> f32 {
    (frequency * p.x).sin() * (frequency * p.y).sin() * (frequency * p.z).sin()
}

/// PCG3D (Jarzynski and Olano, "Hash Functions for GPU Rendering", 2020): three
/// well-mixed u32 from three, with wrapping arithmetic as WGSL's u32 has.
pub fn noise_pcg3d(seed: UVec3) -> UVec3 {
    let mut x = seed.x.wrapping_mul(1664525).wrapping_add(1013904223);
    let mut y = seed.y.wrapping_mul(1664525).wrapping_add(1013904223);
    let mut z = seed.z.wrapping_mul(1664525).wrapping_add(1013904223);
    x = x.wrapping_add(y.wrapping_mul(z));
    y = y.wrapping_add(z.wrapping_mul(x));
    z = z.wrapping_add(x.wrapping_mul(y));
    x ^= x >> 16;
    y ^= y >> 16;
    z ^= z >> 16;
    x = x.wrapping_add(y.wrapping_mul(z));
    y = y.wrapping_add(z.wrapping_mul(x));
    z = z.wrapping_add(x.wrapping_mul(y));
    UVec3::new(x, y, z)
}

/// dot(g, d) for the gradient g that the top four bits of `hash` pick among
/// Perlin's twelve (±1, ±1, 0)-type edge vectors (16 slots, four repeated);
/// only additions, so it is exact.
pub fn noise_lattice_gradient(hash: u32, d: Vec3) -> f32 {
    let h = hash >> 28;
    let u = if h < 8 { d.x } else { d.y };
    let v = if h < 4 {
        d.y
    } else if h == 12 || h == 14 {
        d.x
    } else {
        d.z
    };
    (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
}

/// 3D gradient (Perlin) noise with quintic interpolation on the unit lattice;
/// the corner gradients come from [`noise_pcg3d`] of the corner's integer
/// coordinates (floor as i32, bits as u32). 0 at lattice points; scaled into
/// [-1, 1] (its largest magnitude is about 0.995).
pub fn noise_gradient(p: Vec3) -> f32 {
    let cell = p.floor();
    let f = p - cell;
    let u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
    let c = cell.as_ivec3().as_uvec3();
    let corner = |dx: u32, dy: u32, dz: u32| {
        let h = noise_pcg3d(UVec3::new(
            c.x.wrapping_add(dx),
            c.y.wrapping_add(dy),
            c.z.wrapping_add(dz),
        ));
        noise_lattice_gradient(h.x, f - Vec3::new(dx as f32, dy as f32, dz as f32))
    };
    let n000 = corner(0, 0, 0);
    let n100 = corner(1, 0, 0);
    let n010 = corner(0, 1, 0);
    let n110 = corner(1, 1, 0);
    let n001 = corner(0, 0, 1);
    let n101 = corner(1, 0, 1);
    let n011 = corner(0, 1, 1);
    let n111 = corner(1, 1, 1);
    let x00 = n000 + (n100 - n000) * u.x;
    let x10 = n010 + (n110 - n010) * u.x;
    let x01 = n001 + (n101 - n001) * u.x;
    let x11 = n011 + (n111 - n011) * u.x;
    let y0 = x00 + (x10 - x00) * u.y;
    let y1 = x01 + (x11 - x01) * u.y;
    (y0 + (y1 - y0) * u.z) * NOISE_GRADIENT_SCALE
}

/// Fractal sum of `octaves` octaves of [`noise_gradient`], the first at
/// `frequency`, each next at twice the frequency (lacunarity 2) and half the
/// amplitude (gain 0.5), divided by the sum of the amplitudes so it stays in
/// [-1, 1]. 0 when octaves is 0.
pub fn noise_fbm(p: Vec3, octaves: u32, frequency: f32) -> f32 {
    let mut sum = 0.0f32;
    let mut amplitude = 1.0f32;
    let mut freq = frequency;
    let mut norm = 0.0f32;
    for _ in 0..octaves {
        sum += amplitude * noise_gradient(p * freq);
        norm += amplitude;
        amplitude *= 0.5;
        freq *= 2.0;
    }
    if octaves == 0 {
        return 0.0;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, DVec3};
    use std::collections::{HashMap, HashSet};
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_4, FRAC_PI_6, PI};

    const TOL: f32 = 1e-5;
    const PREFIXES: [&str; 5] = ["sd_", "sd2_", "op_", "dom_", "noise_"];

    fn v3(x: f32, y: f32, z: f32) -> Vec3 {
        Vec3::new(x, y, z)
    }

    #[track_caller]
    fn close(actual: f32, expected: f32, tol: f32) {
        assert!(
            (actual - expected).abs() <= tol,
            "got {actual}, expected {expected} (tolerance {tol})"
        );
    }

    /// Deterministic points in [-extent, extent]^3 (xorshift32).
    fn points(count: usize, extent: f32, seed: u32) -> Vec<Vec3> {
        let mut state = seed;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state >> 8) as f32 / (1u32 << 24) as f32 * 2.0 * extent - extent
        };
        (0..count).map(|_| v3(next(), next(), next())).collect()
    }

    // --- Independent references, in f64 -----------------------------------

    /// Signed distance to a simple polygon (brute force over its edges).
    fn polygon_distance(q: DVec2, poly: &[DVec2]) -> f64 {
        let mut distance = f64::INFINITY;
        let mut inside = false;
        for (i, &a) in poly.iter().enumerate() {
            let b = poly[(i + 1) % poly.len()];
            let ba = b - a;
            let h = ((q - a).dot(ba) / ba.dot(ba)).clamp(0.0, 1.0);
            distance = distance.min((q - a - ba * h).length());
            if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * ba.x {
                inside = !inside;
            }
        }
        if inside {
            -distance
        } else {
            distance
        }
    }

    /// The solid swept by revolving the (full, mirrored) profile `poly` in the
    /// (r, y) plane around the y axis.
    fn revolved_distance(p: Vec3, poly: &[DVec2]) -> f32 {
        let p = p.as_dvec3();
        let q = DVec2::new(DVec2::new(p.x, p.z).length(), p.y);
        polygon_distance(q, poly) as f32
    }

    /// Ericson's closest point on a triangle, as a distance.
    fn triangle_distance(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
        let (ab, ac, ap) = (b - a, c - a, p - a);
        let (d1, d2) = (ab.dot(ap), ac.dot(ap));
        if d1 <= 0.0 && d2 <= 0.0 {
            return ap.length();
        }
        let bp = p - b;
        let (d3, d4) = (ab.dot(bp), ac.dot(bp));
        if d3 >= 0.0 && d4 <= d3 {
            return bp.length();
        }
        let vc = d1 * d4 - d3 * d2;
        if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            return (p - (a + ab * (d1 / (d1 - d3)))).length();
        }
        let cp = p - c;
        let (d5, d6) = (ab.dot(cp), ac.dot(cp));
        if d6 >= 0.0 && d5 <= d6 {
            return cp.length();
        }
        let vb = d5 * d2 - d1 * d6;
        if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            return (p - (a + ac * (d2 / (d2 - d6)))).length();
        }
        let va = d3 * d6 - d5 * d4;
        if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
            return (p - (b + (c - b) * w)).length();
        }
        let denom = 1.0 / (va + vb + vc);
        (p - (a + ab * (vb * denom) + ac * (vc * denom))).length()
    }

    /// Signed distance to the convex polyhedron bounded by `tris`: the nearest
    /// triangle outside, the nearest face plane inside.
    fn convex_distance(p: Vec3, tris: &[[DVec3; 3]]) -> f32 {
        let p = p.as_dvec3();
        let centroid = tris.iter().flatten().sum::<DVec3>() / (3 * tris.len()) as f64;
        let mut plane = f64::NEG_INFINITY;
        let mut nearest = f64::INFINITY;
        for [a, b, c] in tris.iter().copied() {
            let n = (b - a).cross(c - a).normalize();
            let n = if n.dot(a - centroid) < 0.0 { -n } else { n };
            plane = plane.max(n.dot(p - a));
            nearest = nearest.min(triangle_distance(p, a, b, c));
        }
        (if plane <= 0.0 { plane } else { nearest }) as f32
    }

    /// Triangles of a prism along z with the convex section `poly`.
    fn prism(poly: &[DVec2], half_height: f64) -> Vec<[DVec3; 3]> {
        let at = |q: DVec2, z: f64| DVec3::new(q.x, q.y, z);
        let mut tris = Vec::new();
        for i in 1..poly.len() - 1 {
            for z in [-half_height, half_height] {
                tris.push([at(poly[0], z), at(poly[i], z), at(poly[i + 1], z)]);
            }
        }
        for (i, &a) in poly.iter().enumerate() {
            let b = poly[(i + 1) % poly.len()];
            let (lo, hi) = (-half_height, half_height);
            tris.push([at(a, lo), at(b, lo), at(b, hi)]);
            tris.push([at(a, lo), at(b, hi), at(a, hi)]);
        }
        tris
    }

    fn hexagon_polygon(radius: f64) -> Vec<DVec2> {
        let corner = radius * 2.0 / 3f64.sqrt();
        (0..6)
            .map(|i| {
                let a = std::f64::consts::FRAC_PI_3 * i as f64;
                DVec2::new(a.cos(), a.sin()) * corner
            })
            .collect()
    }

    fn octahedron_triangles(size: f64) -> Vec<[DVec3; 3]> {
        let mut tris = Vec::new();
        for sx in [-size, size] {
            for sy in [-size, size] {
                for sz in [-size, size] {
                    tris.push([
                        DVec3::new(sx, 0.0, 0.0),
                        DVec3::new(0.0, sy, 0.0),
                        DVec3::new(0.0, 0.0, sz),
                    ]);
                }
            }
        }
        tris
    }

    fn pyramid_triangles(height: f64) -> Vec<[DVec3; 3]> {
        let c = |x: f64, z: f64| DVec3::new(x, 0.0, z);
        let apex = DVec3::new(0.0, height, 0.0);
        let base = [c(-0.5, -0.5), c(0.5, -0.5), c(0.5, 0.5), c(-0.5, 0.5)];
        let mut tris = vec![[base[0], base[1], base[2]], [base[0], base[2], base[3]]];
        for i in 0..4 {
            tris.push([base[i], base[(i + 1) % 4], apex]);
        }
        tris
    }

    /// The true ellipsoid distance (the nearest point solves a monotone
    /// equation in one unknown; bisection in f64). No coordinate may be 0.
    fn ellipsoid_distance(p: Vec3, radii: Vec3) -> f32 {
        let (p, r) = (p.abs().as_dvec3(), radii.as_dvec3());
        let f = |t: f64| {
            let s = p * r / (r * r + t);
            s.dot(s) - 1.0
        };
        let inside = f(0.0) < 0.0;
        let (mut lo, mut hi) = if inside {
            (-r.min_element().powi(2), 0.0)
        } else {
            (0.0, 1e4)
        };
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let t = 0.5 * (lo + hi);
        let d = (p - p * r * r / (r * r + t)).length();
        (if inside { -d } else { d }) as f32
    }

    fn dv2(x: f64, y: f64) -> DVec2 {
        DVec2::new(x, y)
    }

    // --- Primitives against analytic distances ---------------------------------

    #[test]
    fn sphere() {
        close(sd_sphere(v3(3.0, 0.0, 0.0), 1.0), 2.0, TOL);
        close(sd_sphere(v3(0.0, 0.0, 0.0), 1.5), -1.5, TOL);
        close(sd_sphere(v3(0.0, 0.6, 0.8), 1.0), 0.0, TOL);
        close(sd_sphere(v3(1.0, 2.0, 2.0), 1.0), 2.0, TOL);
    }

    #[test]
    fn box_along_axes_corners_and_inside() {
        let b = v3(1.0, 2.0, 3.0);
        close(sd_box(v3(3.0, 0.0, 0.0), b), 2.0, TOL);
        close(sd_box(v3(0.0, -2.5, 0.0), b), 0.5, TOL);
        close(sd_box(v3(0.0, 0.0, 3.0), b), 0.0, TOL);
        close(sd_box(v3(0.0, 0.0, 0.0), b), -1.0, TOL);
        close(sd_box(v3(0.5, 0.0, 2.8), b), -0.2, TOL);
        close(sd_box(v3(2.0, 3.0, 4.0), b), 3f32.sqrt(), TOL);
        close(sd_box(v3(2.0, 3.0, 0.0), b), 2f32.sqrt(), TOL);
    }

    #[test]
    fn round_box_rounds_inside_its_half_size() {
        let b = v3(1.0, 2.0, 3.0);
        let r = 0.5;
        close(sd_round_box(v3(2.0, 0.0, 0.0), b, r), 1.0, TOL);
        close(sd_round_box(v3(0.0, 0.0, -3.0), b, r), 0.0, TOL);
        close(sd_round_box(v3(0.0, 0.0, 0.0), b, r), -1.0, TOL);
        // Beyond a corner the nearest point is on the corner's sphere.
        let corner = v3(0.5, 1.5, 2.5);
        close(
            sd_round_box(b + 1.0, b, r),
            (b + 1.0 - corner).length() - r,
            TOL,
        );
        for p in points(200, 4.0, 11) {
            close(sd_round_box(p, b, r), sd_box(p, b - r) - r, TOL);
        }
    }

    #[test]
    fn box_frame_bars() {
        let b = Vec3::ONE;
        let e = 0.1;
        // Above the top of a vertical edge.
        close(sd_box_frame(v3(1.0, 1.0, 2.0), b, e), 1.0, TOL);
        // The centre sees the middle of the nearest bars.
        close(
            sd_box_frame(Vec3::ZERO, b, e),
            (2.0 * 0.8f32 * 0.8).sqrt(),
            TOL,
        );
        // Beside the middle of the bar along x at (y, z) = (1, 1).
        close(sd_box_frame(v3(0.0, 1.5, 1.5), b, e), 0.5f32.sqrt(), TOL);
        // Inside a bar (it spans 0.8..1 in y and z), nearest its outer face.
        close(sd_box_frame(v3(0.0, 0.85, 0.98), b, e), -0.02, TOL);
        // In the middle of a face there is no material: distance to the bars.
        close(sd_box_frame(v3(0.0, 0.0, 1.0), b, e), 0.8, TOL);
    }

    #[test]
    fn torus_on_its_ring_and_axis() {
        let (major, minor) = (2.0, 0.5);
        for i in 0..12 {
            let a = i as f32 * PI / 6.0;
            let ring = v3(a.cos() * major, 0.0, a.sin() * major);
            close(sd_torus(ring, major, minor), -minor, TOL);
            close(sd_torus(ring * 1.5, major, minor), 1.0 - minor, TOL);
            close(sd_torus(ring + v3(0.0, 0.5, 0.0), major, minor), 0.0, TOL);
        }
        close(sd_torus(Vec3::ZERO, major, minor), major - minor, TOL);
        close(sd_torus(v3(0.0, 1.5, 0.0), major, minor), 2.5 - minor, TOL);
    }

    #[test]
    fn capped_torus_arc_and_ends() {
        let (ra, rb) = (5.0, 0.5);
        let a = FRAC_PI_3;
        let sc = Vec2::new(a.sin(), a.cos());
        // On the arc's centre line, off it and above its plane.
        close(sd_capped_torus(v3(0.0, ra, 0.0), sc, ra, rb), -rb, TOL);
        close(sd_capped_torus(v3(3.0, 4.0, 0.0), sc, ra, rb), -rb, TOL);
        close(sd_capped_torus(v3(-3.0, 4.0, 0.0), sc, ra, rb), -rb, TOL);
        close(sd_capped_torus(v3(0.0, ra, 2.0), sc, ra, rb), 2.0 - rb, TOL);
        close(
            sd_capped_torus(v3(0.0, 7.0, 0.0), sc, ra, rb),
            2.0 - rb,
            TOL,
        );
        // Across the gap the nearest points are the arc's two ends.
        let end = ra * v3(a.sin(), a.cos(), 0.0);
        let p = v3(0.0, -ra, 0.0);
        close(
            sd_capped_torus(p, sc, ra, rb),
            (p - end).length() - rb,
            1e-4,
        );
        let p = v3(6.0, -2.0, 1.0);
        close(
            sd_capped_torus(p, sc, ra, rb),
            (p - end).length() - rb,
            1e-4,
        );
        // A half angle of pi is the whole torus (in the xy plane).
        let full = Vec2::new(0.0, -1.0);
        for p in points(100, 7.0, 12) {
            let torus = sd_torus(v3(p.x, p.z, p.y), ra, rb);
            close(sd_capped_torus(p, full, ra, rb), torus, 1e-4);
        }
    }

    #[test]
    fn link_straight_parts_and_ends() {
        let (le, r1, r2) = (1.0, 0.5, 0.1);
        close(sd_link(v3(0.5, 0.0, 0.0), le, r1, r2), -r2, TOL);
        close(sd_link(v3(-0.5, 0.7, 0.0), le, r1, r2), -r2, TOL);
        close(sd_link(v3(0.0, 1.5, 0.0), le, r1, r2), -r2, TOL);
        close(sd_link(v3(0.0, -1.5, 0.0), le, r1, r2), -r2, TOL);
        close(sd_link(Vec3::ZERO, le, r1, r2), r1 - r2, TOL);
        close(sd_link(v3(0.5, 0.3, 1.0), le, r1, r2), 1.0 - r2, TOL);
        close(sd_link(v3(0.0, 3.0, 0.0), le, r1, r2), 1.5 - r2, TOL);
    }

    #[test]
    fn cylinders() {
        close(sd_infinite_cylinder(v3(3.0, 100.0, 0.0), 1.0), 2.0, TOL);
        close(sd_infinite_cylinder(v3(0.0, -7.0, 0.0), 1.0), -1.0, TOL);
        let (r, h) = (1.0, 2.0);
        close(sd_capped_cylinder(v3(3.0, 0.0, 0.0), r, h), 2.0, TOL);
        close(sd_capped_cylinder(v3(0.0, 5.0, 0.0), r, h), 3.0, TOL);
        close(
            sd_capped_cylinder(v3(0.0, 3.0, 2.0), r, h),
            2f32.sqrt(),
            TOL,
        );
        close(sd_capped_cylinder(Vec3::ZERO, r, h), -1.0, TOL);
        close(sd_capped_cylinder(v3(0.5, 1.8, 0.0), r, h), -0.2, TOL);
        let rect = [
            dv2(-1.0, -2.0),
            dv2(1.0, -2.0),
            dv2(1.0, 2.0),
            dv2(-1.0, 2.0),
        ];
        for p in points(300, 4.0, 13) {
            close(
                sd_capped_cylinder(p, r, h),
                revolved_distance(p, &rect),
                TOL,
            );
        }
    }

    #[test]
    fn rounded_cylinder_rounds_inside_its_size() {
        let (r, rb, h) = (1.0, 0.25, 2.0);
        close(sd_rounded_cylinder(v3(3.0, 0.0, 0.0), r, rb, h), 2.0, TOL);
        close(sd_rounded_cylinder(v3(0.0, -5.0, 0.0), r, rb, h), 3.0, TOL);
        close(sd_rounded_cylinder(Vec3::ZERO, r, rb, h), -1.0, TOL);
        let rim = Vec2::new(0.75, 1.75);
        let expected = (Vec2::new(2.0, 3.0) - rim).length() - rb;
        close(
            sd_rounded_cylinder(v3(0.0, 3.0, 2.0), r, rb, h),
            expected,
            TOL,
        );
        for p in points(200, 4.0, 14) {
            let q = dom_revolve(p, 0.0);
            let profile = sd2_rounded_box(q, Vec2::new(r, h), rb);
            close(sd_rounded_cylinder(p, r, rb, h), profile, TOL);
        }
    }

    #[test]
    fn cone_tip_base_and_sides() {
        let a = FRAC_PI_6;
        let sc = Vec2::new(a.sin(), a.cos());
        let h = 2.0;
        let base = h * a.tan();
        close(sd_cone(v3(0.0, 1.0, 0.0), sc, h), 1.0, TOL);
        close(sd_cone(v3(0.0, -h - 1.0, 0.0), sc, h), 1.0, TOL);
        close(
            sd_cone(v3(0.0, -0.5 * h, 0.0), sc, h),
            -0.5 * h * a.sin(),
            TOL,
        );
        // Off the middle of the side along its outward normal.
        let normal = v3(a.cos(), a.sin(), 0.0);
        let side = v3(0.5 * base, -0.5 * h, 0.0);
        close(sd_cone(side + normal * 0.3, sc, h), 0.3, TOL);
        close(sd_cone(side, sc, h), 0.0, TOL);
        let profile = [
            dv2(0.0, 0.0),
            dv2(base as f64, -h as f64),
            dv2(-base as f64, -h as f64),
        ];
        for p in points(300, 3.0, 15) {
            close(sd_cone(p, sc, h), revolved_distance(p, &profile), TOL);
        }
    }

    #[test]
    fn capped_cone_against_its_profile() {
        let (h, r1, r2) = (1.0, 1.0, 0.5);
        close(sd_capped_cone(v3(0.0, 3.0, 0.0), h, r1, r2), 2.0, TOL);
        close(sd_capped_cone(v3(0.0, -3.0, 0.0), h, r1, r2), 2.0, TOL);
        close(sd_capped_cone(v3(0.2, 2.0, 0.0), h, r1, r2), 1.0, TOL);
        close(sd_capped_cone(v3(3.0, -1.0, 0.0), h, r1, r2), 2.0, TOL);
        close(
            sd_capped_cone(Vec3::ZERO, h, r1, r2),
            -1.5 / 4.25f32.sqrt(),
            TOL,
        );
        let profile = [
            dv2(-1.0, -1.0),
            dv2(1.0, -1.0),
            dv2(0.5, 1.0),
            dv2(-0.5, 1.0),
        ];
        for p in points(300, 3.0, 16) {
            close(
                sd_capped_cone(p, h, r1, r2),
                revolved_distance(p, &profile),
                TOL,
            );
        }
    }

    #[test]
    fn capsule_near_its_segment() {
        let (a, b) = (v3(-1.0, 0.0, 0.0), v3(1.0, 0.0, 0.0));
        let r = 0.5;
        close(sd_capsule(v3(0.3, 2.0, 0.0), a, b, r), 1.5, TOL);
        close(sd_capsule(v3(0.3, 0.0, -0.1), a, b, r), -0.4, TOL);
        close(sd_capsule(v3(3.0, 0.0, 0.0), a, b, r), 1.5, TOL);
        close(
            sd_capsule(v3(-2.0, 1.0, 0.0), a, b, r),
            2f32.sqrt() - r,
            TOL,
        );
        close(sd_capsule(v3(1.0, 0.0, 0.5), a, b, r), 0.0, TOL);
        // A zero-length capsule is a sphere.
        close(
            sd_capsule(v3(0.0, 3.0, 4.0), Vec3::ZERO, Vec3::ZERO, 1.0),
            4.0,
            TOL,
        );
        for p in points(200, 3.0, 17) {
            let q = Vec2::new(p.x, Vec2::new(p.y, p.z).length());
            let segment = sd2_segment(q, Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0));
            close(sd_capsule(p, a, b, r), segment - r, TOL);
        }
    }

    #[test]
    fn plane() {
        let n = v3(0.0, 0.6, 0.8);
        close(sd_plane(v3(0.0, 0.0, 0.0), n, 1.0), 1.0, TOL);
        close(sd_plane(v3(5.0, 3.0, 4.0), n, 0.0), 5.0, TOL);
        close(sd_plane(v3(0.0, -3.0, -4.0), n, 1.0), -4.0, TOL);
        close(sd_plane(v3(0.0, 2.0, 0.0), Vec3::Y, -2.0), 0.0, TOL);
    }

    #[test]
    fn hex_prism_against_its_polyhedron() {
        let (r, h) = (1.0, 0.5);
        close(sd_hex_prism(v3(0.0, 2.0, 0.0), r, h), 1.0, TOL);
        close(
            sd_hex_prism(v3(3.0, 0.0, 0.0), r, h),
            3.0 - 2.0 / 3f32.sqrt(),
            TOL,
        );
        close(sd_hex_prism(v3(0.0, 0.0, 2.0), r, h), 1.5, TOL);
        close(sd_hex_prism(Vec3::ZERO, r, h), -0.5, TOL);
        let tris = prism(&hexagon_polygon(1.0), 0.5);
        for p in points(300, 2.5, 18) {
            close(sd_hex_prism(p, r, h), convex_distance(p, &tris), TOL);
        }
    }

    #[test]
    fn tri_prism_is_a_bound() {
        let (r, h) = (1.0, 0.5);
        close(sd_tri_prism(v3(0.0, -1.5, 0.0), r, h), 1.0, TOL);
        // Off the middle of a slanted side, along its normal.
        let side = v3(0.5 * SQRT3_HALF, 0.25, 0.0) + v3(SQRT3_HALF, 0.5, 0.0) * 0.3;
        close(sd_tri_prism(side, r, h), 0.3, TOL);
        // Above the apex (1 away) it only sees the sides' planes.
        close(sd_tri_prism(v3(0.0, 2.0, 0.0), r, h), 0.5, TOL);
        close(sd_tri_prism(Vec3::ZERO, r, h), -0.5, TOL);
        let s = 3f64.sqrt() / 2.0;
        let triangle = [dv2(0.0, 1.0), dv2(-s, -0.5), dv2(s, -0.5)];
        let tris = prism(&triangle, 0.5);
        for p in points(300, 2.5, 19) {
            let truth = convex_distance(p, &tris);
            let d = sd_tri_prism(p, r, h);
            assert!(
                d.abs() <= truth.abs() + TOL,
                "{d} overstates {truth} at {p}"
            );
            assert_eq!(d > 0.0, truth > 0.0, "{d} vs {truth} at {p}");
            if truth < 0.0 {
                close(d, truth, TOL);
            }
        }
    }

    #[test]
    fn octahedron_against_its_polyhedron() {
        let s = 1.0;
        close(sd_octahedron(v3(2.0, 0.0, 0.0), s), 1.0, TOL);
        close(sd_octahedron(Vec3::ZERO, s), -1.0 / 3f32.sqrt(), TOL);
        close(sd_octahedron(v3(1.0, 1.0, 1.0), s), 2.0 / 3f32.sqrt(), TOL);
        close(sd_octahedron(v3(1.0, 1.0, 0.0), s), 0.5f32.sqrt(), TOL);
        let tris = octahedron_triangles(1.0);
        for p in points(300, 2.0, 20) {
            close(sd_octahedron(p, s), convex_distance(p, &tris), TOL);
        }
    }

    #[test]
    fn pyramid_against_its_polyhedron() {
        let h = 1.5;
        close(sd_pyramid(v3(0.0, 2.5, 0.0), h), 1.0, TOL);
        close(sd_pyramid(v3(0.0, -1.0, 0.0), h), 1.0, TOL);
        close(sd_pyramid(v3(0.2, -1.0, -0.3), h), 1.0, TOL);
        // Off the middle of a side, along its normal; beside a base edge.
        let normal = v3(h, 0.5, 0.0) / (h * h + 0.25).sqrt();
        close(
            sd_pyramid(v3(0.25, 0.5 * h, 0.0) + normal * 0.3, h),
            0.3,
            TOL,
        );
        close(sd_pyramid(v3(1.5, 0.0, 0.0), h), 1.0, TOL);
        close(sd_pyramid(v3(1.5, -1.0, 0.0), h), 2f32.sqrt(), TOL);
        close(sd_pyramid(v3(0.1, 0.05, 0.0), h), -0.05, TOL);
        close(sd_pyramid(v3(0.0, h, 0.0), h), 0.0, TOL);
        let tris = pyramid_triangles(1.5);
        for p in points(300, 2.0, 21) {
            close(sd_pyramid(p, h), convex_distance(p, &tris), TOL);
        }
    }

    #[test]
    fn ellipsoid_is_exact_for_spheres_and_a_bound_outside() {
        for p in points(200, 3.0, 22).into_iter().chain([Vec3::ZERO]) {
            close(sd_ellipsoid(p, Vec3::splat(1.5)), sd_sphere(p, 1.5), TOL);
        }
        close(sd_ellipsoid(Vec3::ZERO, v3(1.0, 0.5, 0.25)), -0.25, TOL);
        close(
            sd_ellipsoid(v3(2.0, 0.0, 0.0), v3(1.0, 0.5, 0.25)),
            1.0,
            TOL,
        );
        close(
            sd_ellipsoid(v3(0.0, 0.0, -1.25), v3(1.0, 0.5, 0.25)),
            1.0,
            TOL,
        );
        for radii in [v3(1.0, 0.5, 0.25), v3(1.5, 1.0, 0.5)] {
            for p in points(300, 2.0, 23) {
                let truth = ellipsoid_distance(p, radii);
                let d = sd_ellipsoid(p, radii);
                assert_eq!(d > 0.0, truth > 0.0, "{d} vs {truth} at {p}");
                if truth > 0.0 {
                    assert!(d <= truth + TOL, "{d} overstates {truth} at {p}");
                }
            }
        }
    }

    // --- 2D profiles and adapters ------------------------------------------------

    #[test]
    fn profiles() {
        close(sd2_circle(Vec2::new(3.0, 4.0), 2.0), 3.0, TOL);
        close(sd2_circle(Vec2::ZERO, 2.0), -2.0, TOL);
        let b = Vec2::new(1.0, 2.0);
        close(sd2_box(Vec2::new(2.0, 3.0), b), 2f32.sqrt(), TOL);
        close(sd2_box(Vec2::new(0.0, -3.0), b), 1.0, TOL);
        close(sd2_box(Vec2::new(0.5, 0.0), b), -0.5, TOL);
        close(
            sd2_rounded_box(Vec2::new(2.0, 3.0), b, 0.5),
            (1.5 * 1.5 * 2.0f32).sqrt() - 0.5,
            TOL,
        );
        close(sd2_rounded_box(Vec2::new(0.0, 3.0), b, 0.5), 1.0, TOL);
        let (a, c) = (Vec2::new(0.0, 0.0), Vec2::new(2.0, 0.0));
        close(sd2_segment(Vec2::new(1.0, -3.0), a, c), 3.0, TOL);
        close(sd2_segment(Vec2::new(5.0, 4.0), a, c), 5.0, TOL);
        close(sd2_segment(Vec2::new(1.0, 0.0), a, c), 0.0, TOL);
        close(sd2_segment(Vec2::new(3.0, 4.0), a, a), 5.0, TOL);
        let hexagon = hexagon_polygon(1.0);
        let rect = [
            dv2(-1.0, -2.0),
            dv2(1.0, -2.0),
            dv2(1.0, 2.0),
            dv2(-1.0, 2.0),
        ];
        for p in points(300, 3.0, 24) {
            let q = Vec2::new(p.x, p.y);
            let qd = q.as_dvec2();
            close(
                sd2_hexagon(q, 1.0),
                polygon_distance(qd, &hexagon) as f32,
                TOL,
            );
            close(sd2_box(q, b), polygon_distance(qd, &rect) as f32, TOL);
        }
    }

    #[test]
    fn revolve_and_extrude_build_the_solids() {
        for p in points(300, 3.0, 25) {
            let torus = sd2_circle(dom_revolve(p, 2.0), 0.5);
            close(torus, sd_torus(p, 2.0, 0.5), TOL);
            let cylinder = sd2_box(dom_revolve(p, 0.0), Vec2::new(1.0, 2.0));
            close(cylinder, sd_capped_cylinder(p, 1.0, 2.0), TOL);
            let b = v3(1.0, 0.5, 1.5);
            let slab = op_extrude(p, sd2_box(Vec2::new(p.x, p.y), Vec2::new(b.x, b.y)), b.z);
            close(slab, sd_box(p, b), TOL);
            let hex = op_extrude(p, sd2_hexagon(Vec2::new(p.x, p.y), 1.0), 0.5);
            close(hex, sd_hex_prism(p, 1.0, 0.5), TOL);
        }
    }

    // --- Lipschitz -----------------------------------------------------------

    /// The central-difference gradient, or None where a one-sided difference
    /// disagrees with the other on some axis (a crease within the stencil).
    fn smooth_gradient(f: &dyn Fn(Vec3) -> f32, p: Vec3) -> Option<Vec3> {
        let h = 1e-3;
        let d = f(p);
        let mut g = Vec3::ZERO;
        for axis in 0..3 {
            let mut e = Vec3::ZERO;
            e[axis] = h;
            let (fwd, bwd) = ((f(p + e) - d) / h, (d - f(p - e)) / h);
            if (fwd - bwd).abs() > 0.05 {
                return None;
            }
            g[axis] = 0.5 * (fwd + bwd);
        }
        Some(g)
    }

    type Field = Box<dyn Fn(Vec3) -> f32>;

    fn exact_fields() -> Vec<(&'static str, Field)> {
        let sc = |a: f32| Vec2::new(a.sin(), a.cos());
        vec![
            ("sphere", Box::new(|p| sd_sphere(p, 1.2))),
            ("box", Box::new(|p| sd_box(p, v3(1.0, 0.5, 1.5)))),
            (
                "round_box",
                Box::new(|p| sd_round_box(p, v3(1.0, 0.5, 1.5), 0.3)),
            ),
            (
                "box_frame",
                Box::new(|p| sd_box_frame(p, v3(1.0, 1.2, 0.8), 0.2)),
            ),
            ("torus", Box::new(|p| sd_torus(p, 1.0, 0.3))),
            (
                "capped_torus",
                Box::new(move |p| sd_capped_torus(p, sc(2.0), 1.0, 0.3)),
            ),
            ("link", Box::new(|p| sd_link(p, 0.5, 0.6, 0.2))),
            (
                "infinite_cylinder",
                Box::new(|p| sd_infinite_cylinder(p, 0.7)),
            ),
            (
                "capped_cylinder",
                Box::new(|p| sd_capped_cylinder(p, 0.7, 1.1)),
            ),
            (
                "rounded_cylinder",
                Box::new(|p| sd_rounded_cylinder(p, 0.8, 0.2, 1.0)),
            ),
            ("cone", Box::new(move |p| sd_cone(p, sc(FRAC_PI_4), 1.5))),
            (
                "capped_cone",
                Box::new(|p| sd_capped_cone(p, 1.0, 1.2, 0.4)),
            ),
            (
                "capsule",
                Box::new(|p| sd_capsule(p, v3(-1.0, -0.5, 0.2), v3(0.8, 1.0, -0.3), 0.4)),
            ),
            ("plane", Box::new(|p| sd_plane(p, v3(0.0, 0.6, 0.8), 0.3))),
            ("hex_prism", Box::new(|p| sd_hex_prism(p, 0.8, 1.2))),
            ("octahedron", Box::new(|p| sd_octahedron(p, 1.3))),
            ("pyramid", Box::new(|p| sd_pyramid(p, 1.4))),
            (
                "sphere_ellipsoid",
                Box::new(|p| sd_ellipsoid(p, Vec3::splat(1.1))),
            ),
            ("circle", Box::new(|p| sd2_circle(Vec2::new(p.x, p.y), 1.0))),
            (
                "box2",
                Box::new(|p| sd2_box(Vec2::new(p.x, p.y), Vec2::new(1.0, 0.5))),
            ),
            (
                "rounded_box2",
                Box::new(|p| sd2_rounded_box(Vec2::new(p.x, p.y), Vec2::new(1.0, 0.5), 0.2)),
            ),
            (
                "segment",
                Box::new(|p| sd2_segment(Vec2::new(p.x, p.y), Vec2::new(-1.0, 0.5), Vec2::ONE)),
            ),
            (
                "hexagon",
                Box::new(|p| sd2_hexagon(Vec2::new(p.x, p.y), 1.0)),
            ),
            (
                "revolve",
                Box::new(|p| sd2_box(dom_revolve(p, 1.0), Vec2::new(0.3, 0.6))),
            ),
            (
                "extrude",
                Box::new(|p| op_extrude(p, sd2_hexagon(Vec2::new(p.x, p.y), 1.0), 0.4)),
            ),
            (
                "elongate",
                Box::new(|p| {
                    let e = dom_elongate(p, v3(0.5, 0.0, 0.0));
                    sd_torus(e.truncate(), 0.8, 0.2) + e.w
                }),
            ),
            (
                "round",
                Box::new(|p| op_round(sd_box(p, Vec3::splat(0.6)), 0.2)),
            ),
            ("onion", Box::new(|p| op_onion(sd_sphere(p, 1.0), 0.1))),
            (
                "rotate",
                Box::new(|p| sd_box(dom_rotate(p, Mat3::from_rotation_z(0.4)), Vec3::ONE)),
            ),
            (
                "scale",
                Box::new(|p| sd_octahedron(dom_scale(p, 0.5), 1.3) * 0.5),
            ),
        ]
    }

    #[test]
    fn exact_distances_have_unit_gradient() {
        let samples = points(400, 2.0, 26);
        for (name, f) in exact_fields() {
            let mut tested = 0;
            for &p in &samples {
                if let Some(g) = smooth_gradient(&*f, p) {
                    tested += 1;
                    let n = g.length();
                    assert!((n - 1.0).abs() <= 1e-2, "{name}: |grad| = {n} at {p}");
                }
            }
            assert!(
                tested >= samples.len() / 2,
                "{name}: only {tested} smooth samples"
            );
        }
    }

    #[test]
    fn bounds_are_1_lipschitz() {
        let fields: Vec<(&str, Field)> = vec![
            ("tri_prism", Box::new(|p| sd_tri_prism(p, 1.0, 0.5))),
            (
                "union",
                Box::new(|p| op_union(sd_sphere(p, 1.0), sd_box(p - 0.5, Vec3::splat(0.5)))),
            ),
            (
                "smooth_union",
                Box::new(|p| {
                    op_smooth_union(sd_sphere(p, 1.0), sd_box(p - 0.5, Vec3::splat(0.5)), 0.3)
                }),
            ),
            (
                "smooth_subtraction",
                Box::new(|p| {
                    op_smooth_subtraction(sd_sphere(p, 1.0), sd_box(p - 0.5, Vec3::splat(0.5)), 0.3)
                }),
            ),
            (
                "elongate_across_hole",
                Box::new(|p| {
                    let e = dom_elongate(p, v3(0.5, 0.2, 0.3));
                    sd_torus(e.truncate(), 0.8, 0.2) + e.w
                }),
            ),
            (
                "xor",
                Box::new(|p| op_xor(sd_sphere(p, 1.0), sd_box(p - 0.5, Vec3::splat(0.5)))),
            ),
        ];
        for (name, f) in fields {
            for p in points(400, 2.0, 27) {
                if let Some(g) = smooth_gradient(&*f, p) {
                    assert!(
                        g.length() <= 1.0 + 1e-2,
                        "{name}: |grad| = {} at {p}",
                        g.length()
                    );
                }
            }
        }
    }

    // --- Operators -------------------------------------------------------------

    #[test]
    fn booleans() {
        assert_eq!(op_union(1.0, -2.0), -2.0);
        assert_eq!(op_intersection(1.0, -2.0), 1.0);
        assert_eq!(op_subtraction(1.0, -2.0), 2.0);
        assert_eq!(op_subtraction(-1.0, 0.5), -0.5);
        assert_eq!(op_subtraction(-1.0, -3.0), 3.0);
        // Inside exactly one of the two: the xor is inside.
        assert_eq!(op_xor(-1.0, 2.0), -1.0);
        assert_eq!(op_xor(-1.0, -2.0), 1.0);
        assert_eq!(op_xor(1.0, 2.0), 1.0);
        assert_eq!(op_round(1.0, 0.25), 0.75);
        assert_eq!(op_onion(-1.0, 0.25), 0.75);
        assert_eq!(op_onion(0.1, 0.25), -0.15);
    }

    #[test]
    fn smooth_operators() {
        let k = 0.5;
        // Far apart: the hard operators.
        assert_eq!(op_smooth_union(1.0, 3.0, k), 1.0);
        assert_eq!(op_smooth_intersection(1.0, 3.0, k), 3.0);
        assert_eq!(op_smooth_subtraction(1.0, -3.0, k), 3.0);
        assert_eq!(op_smooth_subtraction(1.0, 3.0, k), 1.0);
        // Close: below min (above max), by k / 4 where a == b.
        assert!(op_smooth_union(1.0, 1.2, k) < 1.0);
        close(op_smooth_union(1.0, 1.0, k), 1.0 - k / 4.0, TOL);
        close(op_smooth_intersection(1.0, 1.0, k), 1.0 + k / 4.0, TOL);
        close(op_smooth_subtraction(1.0, -1.0, k), 1.0 + k / 4.0, TOL);
        // |a - b| = k / 2: h = 1/2, so k h h / 4 below min.
        close(op_smooth_union(0.0, 0.25, k), -0.5 * 0.5 * 0.5 * 0.25, TOL);
        for (a, b) in [(0.3, 0.1), (-0.2, 0.1), (1.0, 1.3), (0.5, -0.5)] {
            close(
                op_smooth_intersection(a, b, k),
                -op_smooth_union(-a, -b, k),
                TOL,
            );
            close(
                op_smooth_subtraction(a, b, k),
                op_smooth_intersection(a, -b, k),
                TOL,
            );
            // The blend weight of b is the derivative of the union with respect to b.
            let e = 1e-3;
            let slope = (op_smooth_union(a, b + e, k) - op_smooth_union(a, b - e, k)) / (2.0 * e);
            close(op_smooth_mix(a, b, k), slope, 1e-3);
        }
        assert_eq!(op_smooth_mix(0.0, 2.0, k), 0.0);
        assert_eq!(op_smooth_mix(2.0, 0.0, k), 1.0);
        assert_eq!(op_smooth_mix(1.0, 1.0, k), 0.5);
    }

    #[test]
    fn chamfer_operators() {
        let r = 0.4;
        let s = 0.5f32.sqrt();
        // Far from the other surface: the hard operators.
        assert_eq!(op_chamfer_union(1.0, 3.0, r), 1.0);
        assert_eq!(op_chamfer_intersection(-3.0, 1.0, r), 1.0);
        assert_eq!(op_chamfer_subtraction(1.0, 3.0, r), 1.0);
        // Outside both, the chamfer plane of an intersection still shows.
        close(op_chamfer_intersection(1.0, 3.0, r), 4.4 * s, TOL);
        // Where both surfaces meet the chamfer cuts the corner by r / sqrt(2).
        close(op_chamfer_union(0.0, 0.0, r), -r * s, TOL);
        close(op_chamfer_intersection(0.0, 0.0, r), r * s, TOL);
        close(op_chamfer_subtraction(0.0, 0.0, r), r * s, TOL);
        close(op_chamfer_union(0.1, 0.1, r), (0.2 - r) * s, TOL);
        for (a, b) in [(0.3, 0.1), (-0.2, 0.1), (1.0, 1.3)] {
            close(
                op_chamfer_intersection(a, b, r),
                -op_chamfer_union(-a, -b, r),
                TOL,
            );
            close(
                op_chamfer_subtraction(a, b, r),
                op_chamfer_intersection(a, -b, r),
                TOL,
            );
        }
    }

    // --- Domain operators --------------------------------------------------------

    #[test]
    fn elongation_stretches_the_child() {
        let h = v3(0.5, 1.0, 0.0);
        for p in points(300, 3.0, 28) {
            let e = dom_elongate(p, h);
            close(
                sd_sphere(e.truncate(), 0.5) + e.w,
                sd_round_box(p, h + 0.5, 0.5),
                TOL,
            );
            close(
                sd_box(e.truncate(), Vec3::splat(0.5)) + e.w,
                sd_box(p, h + 0.5),
                TOL,
            );
            // A cone is not symmetric in y: its two halves move apart.
            let sc = Vec2::new(0.6, 0.8);
            let y = p.y - p.y.clamp(-1.0, 1.0);
            let expected = sd_cone(v3(p.x - p.x.clamp(-0.5, 0.5), y, p.z), sc, 1.0);
            if p.x.abs() > 0.5 && p.y.abs() > 1.0 {
                close(sd_cone(e.truncate(), sc, 1.0) + e.w, expected, TOL);
            }
        }
    }

    #[test]
    fn repetition() {
        let period = v3(2.0, 0.0, 3.0);
        for p in points(300, 10.0, 29) {
            let q = dom_repeat(p, period);
            assert_eq!(q.y, p.y);
            assert!(q.x.abs() <= 1.0 && q.z.abs() <= 1.5, "{q}");
            close((p.x - q.x) / 2.0, ((p.x - q.x) / 2.0).round(), TOL);
            close((p.z - q.z) / 3.0, ((p.z - q.z) / 3.0).round(), TOL);
            assert_eq!(dom_repeat(p, Vec3::ZERO), p);
            let limited = dom_repeat_limited(p, period, v3(1.0, 5.0, 2.0));
            assert_eq!(limited.y, p.y);
            let cell_x = (p.x / 2.0).round_ties_even().clamp(-1.0, 1.0);
            let cell_z = (p.z / 3.0).round_ties_even().clamp(-2.0, 2.0);
            assert_eq!(limited.x, p.x - 2.0 * cell_x);
            assert_eq!(limited.z, p.z - 3.0 * cell_z);
        }
        // Halfway points round to even, as WGSL's round() does.
        assert_eq!(
            dom_repeat(v3(3.0, 1.0, 0.0), Vec3::splat(2.0)),
            v3(-1.0, 1.0, 0.0)
        );
        assert_eq!(
            dom_repeat(v3(5.0, -1.0, 0.0), Vec3::splat(2.0)),
            v3(1.0, -1.0, 0.0)
        );
    }

    #[test]
    fn mirror_polar_and_rotations() {
        let p = v3(-1.0, -2.0, 3.0);
        assert_eq!(dom_mirror(p, v3(1.0, 0.0, 1.0)), v3(1.0, -2.0, 3.0));
        assert_eq!(dom_mirror(p, Vec3::ONE), v3(1.0, 2.0, 3.0));
        assert_eq!(dom_mirror(p, Vec3::ZERO), p);
        for count in [1.0, 2.0, 5.0, 6.0] {
            let half = PI / count;
            for p in points(300, 3.0, 30) {
                let q = dom_polar_repeat(p, count);
                let angle = q.z.atan2(q.x);
                assert!(angle.abs() <= half + 1e-4, "{count}: {p} -> {q}");
                assert_eq!(q.y, p.y);
                close(
                    Vec2::new(q.x, q.z).length(),
                    Vec2::new(p.x, p.z).length(),
                    TOL,
                );
                // The fold turns by a whole number of sectors.
                let turns = (p.z.atan2(p.x) - angle) / (2.0 * half);
                close(turns, turns.round(), 1e-4);
            }
        }
        for p in points(100, 3.0, 31) {
            assert_eq!(dom_twist(p, 0.0), p);
            assert_eq!(dom_bend(p, 0.0), p);
            let t = dom_twist(p, 0.7);
            assert_eq!(t.y, p.y);
            close(
                Vec2::new(t.x, t.z).length(),
                Vec2::new(p.x, p.z).length(),
                TOL,
            );
            let angle = 0.7 * p.y;
            close(t.x, angle.cos() * p.x - angle.sin() * p.z, TOL);
            let b = dom_bend(p, 0.7);
            assert_eq!(b.z, p.z);
            close(
                Vec2::new(b.x, b.y).length(),
                Vec2::new(p.x, p.y).length(),
                TOL,
            );
            let m = Mat3::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0);
            let r = dom_rotate(p, m);
            close((r - m * p).length(), 0.0, TOL);
            close(
                sd_sphere(dom_scale(p, 2.0), 0.5) * 2.0,
                sd_sphere(p, 1.0),
                TOL,
            );
        }
        let quarter = dom_twist(v3(1.0, FRAC_PI_2, 0.0), 1.0);
        close((quarter - v3(0.0, FRAC_PI_2, 1.0)).length(), 0.0, TOL);
        let quarter = dom_bend(v3(FRAC_PI_2, 0.0, 0.0), 1.0);
        close((quarter - v3(0.0, FRAC_PI_2, 0.0)).length(), 0.0, TOL);
    }

    // --- Noise -------------------------------------------------------------------

    #[test]
    fn sines() {
        let p = v3(0.1, 0.2, 0.3);
        let expected = (5.0 * p.x).sin() * (5.0 * p.y).sin() * (5.0 * p.z).sin();
        assert_eq!(noise_sines(p, 5.0), expected);
        assert_eq!(noise_sines(v3(0.0, 1.0, 2.0), 5.0), 0.0);
    }

    #[test]
    fn pcg3d_known_values() {
        // Values from a separate big-integer transcription of the paper's
        // algorithm; the GPU must produce the same bits.
        let cases = [
            ([0, 0, 0], [2611992518, 2833812075, 1058359340]),
            ([1, 2, 3], [4204755366, 1223881804, 1500469937]),
            (
                [u32::MAX, 5, (-7i32) as u32],
                [4181134013, 84228192, 1811866596],
            ),
        ];
        for (seed, hash) in cases {
            assert_eq!(
                noise_pcg3d(UVec3::from_array(seed)),
                UVec3::from_array(hash)
            );
        }
        // Neighbouring seeds differ in many bits.
        let a = noise_pcg3d(UVec3::new(1, 2, 3));
        let b = noise_pcg3d(UVec3::new(1, 2, 4));
        assert!(
            (a ^ b).to_array().iter().all(|d| d.count_ones() >= 6),
            "{a} vs {b}"
        );
    }

    #[test]
    fn lattice_gradients_are_perlins_edges() {
        let d = v3(0.25, 0.5, 2.0);
        let mut seen = HashSet::new();
        for slot in 0u32..16 {
            let g = Vec3::new(
                noise_lattice_gradient(slot << 28, Vec3::X),
                noise_lattice_gradient(slot << 28, Vec3::Y),
                noise_lattice_gradient(slot << 28, Vec3::Z),
            );
            assert_eq!(g.abs().element_sum(), 2.0, "{g}");
            assert_eq!(noise_lattice_gradient(slot << 28, d), g.dot(d));
            seen.insert(g.to_array().map(f32::to_bits));
        }
        assert_eq!(seen.len(), 12);
    }

    #[test]
    fn gradient_noise_is_bounded_and_zero_on_the_lattice() {
        let mut low = f32::INFINITY;
        let mut high = f32::NEG_INFINITY;
        for p in points(20000, 50.0, 32) {
            let n = noise_gradient(p);
            assert!((-1.01..=1.01).contains(&n), "{n} at {p}");
            low = low.min(n);
            high = high.max(n);
        }
        // Values from a separate f64 transcription of Perlin's improved noise
        // with this hash.
        let reference = [
            (v3(0.3, 1.7, -2.2), 0.07402800031378652),
            (v3(-5.25, 0.5, 3.75), -0.411822509765625),
            (v3(10.1, -20.9, 0.45), -0.009230826455769803),
        ];
        for (p, expected) in reference {
            close(noise_gradient(p), expected as f32, 1e-6);
        }
        // It uses most of its range.
        assert!(low < -0.6 && high > 0.6, "range [{low}, {high}]");
        for p in points(200, 50.0, 33) {
            assert_eq!(noise_gradient(p.floor()), 0.0);
        }
        // Continuous across cell faces.
        for p in points(200, 20.0, 34) {
            let face = v3(p.x.round(), p.y, p.z);
            let (e, x) = (Vec3::X * 1e-3, noise_gradient(face));
            close(noise_gradient(face - e), x, 1e-2);
            close(noise_gradient(face + e), x, 1e-2);
        }
    }

    #[test]
    fn fbm_is_deterministic_and_bounded() {
        for p in points(2000, 10.0, 35) {
            let n = noise_fbm(p, 5, 0.7);
            assert_eq!(n, noise_fbm(p, 5, 0.7));
            assert!((-1.0..=1.0).contains(&n), "{n} at {p}");
        }
        let p = v3(0.3, 1.7, -2.2);
        assert_eq!(noise_fbm(p, 0, 1.0), 0.0);
        assert_eq!(noise_fbm(p, 1, 1.0), noise_gradient(p));
        let two = (noise_gradient(p) + 0.5 * noise_gradient(p * 2.0)) / 1.5;
        assert_eq!(noise_fbm(p, 2, 1.0), two);
    }

    // --- The WGSL twin -------------------------------------------------------------

    /// The argument names of each `pub fn` of `source` whose name starts
    /// with one of `prefixes`.
    fn rust_signatures(source: &str, prefixes: &[&str]) -> Vec<(String, Vec<String>)> {
        let mut signatures = Vec::new();
        for (start, _) in source.match_indices("\npub fn ") {
            let rest = &source[start + "\npub fn ".len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !prefixes.iter().any(|prefix| name.starts_with(prefix)) {
                continue;
            }
            let open = rest.find('(').expect("a parameter list");
            let close = rest.find(')').expect("a parameter list");
            let arguments = rest[open + 1..close]
                .split(',')
                .map(str::trim)
                .filter(|argument| !argument.is_empty())
                .map(|argument| argument.split(':').next().unwrap().trim().to_string())
                .collect();
            signatures.push((name, arguments));
        }
        signatures
    }

    #[test]
    fn wgsl_library_validates_and_mirrors_the_rust() {
        let source = include_str!("../../shaders/lib/sdf.wgsl");
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|err| panic!("{}", err.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|err| panic!("{}", err.emit_to_string(source)));
        assert!(
            module.entry_points.is_empty(),
            "a library has no entry point"
        );
        assert!(
            module
                .global_variables
                .iter()
                .all(|(_, g)| g.binding.is_none()),
            "a library has no bindings"
        );

        let prefixed = |name: &str| PREFIXES.iter().any(|prefix| name.starts_with(prefix));
        let mut wgsl = HashMap::new();
        for (_, function) in module.functions.iter() {
            let name = function.name.clone().expect("named functions");
            assert!(
                prefixed(&name),
                "WGSL function {name} lacks a library prefix"
            );
            let arguments: Vec<String> = function
                .arguments
                .iter()
                .map(|argument| argument.name.clone().unwrap_or_default())
                .collect();
            wgsl.insert(name, arguments);
        }
        for (_, constant) in module.constants.iter() {
            let name = constant.name.as_deref().unwrap_or_default();
            assert!(
                prefixed(name),
                "WGSL constant {name} lacks a library prefix"
            );
        }

        let rust = rust_signatures(include_str!("catalogue.rs"), &PREFIXES);
        assert!(rust.len() >= 50, "found only {} Rust functions", rust.len());
        assert_twins(&rust, &wgsl);
    }

    /// Every Rust function has a WGSL twin of the same argument names, and
    /// every WGSL function a Rust twin.
    fn assert_twins(rust: &[(String, Vec<String>)], wgsl: &HashMap<String, Vec<String>>) {
        for (name, arguments) in rust {
            let twin = wgsl
                .get(name)
                .unwrap_or_else(|| panic!("no WGSL twin of {name}"));
            assert_eq!(twin, arguments, "arguments of {name}");
        }
        let rust_names: HashSet<&str> = rust.iter().map(|(name, _)| name.as_str()).collect();
        for name in wgsl.keys() {
            assert!(
                rust_names.contains(name.as_str()),
                "no Rust twin of WGSL {name}"
            );
        }
    }

    /// `sdf.wgsl` and `scene_ops.wgsl` parsed and validated together (the
    /// second calls the first), as the kernel includes them.
    fn library_module() -> naga::Module {
        let source = [
            include_str!("../../shaders/lib/sdf.wgsl"),
            include_str!("../../shaders/lib/scene_ops.wgsl"),
        ]
        .join("\n");
        let module = naga::front::wgsl::parse_str(&source)
            .unwrap_or_else(|err| panic!("{}", err.emit_to_string(&source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|err| panic!("{}", err.emit_to_string(&source)));
        module
    }

    /// Each function's arguments: (name, lanes: 1 for a scalar, n for vecn).
    fn wgsl_arguments(module: &naga::Module) -> HashMap<String, Vec<(String, usize)>> {
        module
            .functions
            .iter()
            .map(|(_, function)| {
                let arguments = function
                    .arguments
                    .iter()
                    .map(|argument| {
                        let lanes = match module.types[argument.ty].inner {
                            naga::TypeInner::Vector { size, .. } => size as usize,
                            _ => 1,
                        };
                        (argument.name.clone().unwrap_or_default(), lanes)
                    })
                    .collect();
                (function.name.clone().unwrap_or_default(), arguments)
            })
            .collect()
    }

    #[test]
    fn scene_ops_wgsl_mirrors_scene_ops_rs() {
        let wgsl: HashMap<String, Vec<String>> = wgsl_arguments(&library_module())
            .into_iter()
            .filter(|(name, _)| name.starts_with("vkm_"))
            .map(|(name, arguments)| (name, arguments.into_iter().map(|(n, _)| n).collect()))
            .collect();
        let rust = rust_signatures(include_str!("scene_ops.rs"), &["vkm_"]);
        assert_eq!(rust.len(), 12, "{rust:?}");
        assert_twins(&rust, &wgsl);
        for op in super::super::compile::Combine::ALL {
            assert!(wgsl.contains_key(op.function()), "{op:?}");
        }
    }

    #[test]
    fn the_table_of_shapes_matches_the_wgsl_signatures() {
        use super::super::shapes::{Param, PROFILES, SHAPES};
        let wgsl = wgsl_arguments(&library_module());
        let check = |function: &str, params: &[Param]| {
            let arguments = wgsl
                .get(function)
                .unwrap_or_else(|| panic!("no WGSL function {function}"));
            let expected: Vec<(String, usize)> = params
                .iter()
                .map(|p| (p.name.to_owned(), p.lanes.width()))
                .collect();
            assert_eq!(arguments[1..], expected, "{function}");
        };
        for shape in SHAPES {
            check(shape.function, shape.params);
        }
        for profile in PROFILES {
            check(profile.function, profile.params);
        }
    }
}
