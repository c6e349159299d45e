// The signed-distance catalogue: primitives, 2D profiles, operators, domain
// maps and noise, after Inigo Quilez's "distfunctions" and "smin" articles.
// A library for generated kernels: no entry point, no bindings, and every name
// starts with sd_, sd2_, op_, dom_ or noise_ so it cannot collide with them.
//
// src/sdf/catalogue.rs is its Rust twin: same names, same argument order, same
// f32 operations in the same order, so CPU and GPU agree to float precision.
// Change both together. Conventions (axes, parameters, exact or bound) are
// documented there, one line per function.

const sd_sqrt3_half: f32 = 0.8660254f;
const sd_inv_sqrt3: f32 = 0.57735026f;
const op_sqrt_half: f32 = 0.70710677f;
const dom_tau: f32 = 6.2831855f;
// 1 / 1.0364, the largest magnitude of Perlin's 12-gradient noise, rounded down.
const noise_gradient_scale: f32 = 0.96f;

// Seconds into the animation, set by the kernel before any field is
// evaluated: the one name outside the prefixes, for user WGSL to animate with.
var<private> scene_time: f32;

// ---------------------------------------------------------------------------
// Primitives
// ---------------------------------------------------------------------------

fn sd_sphere(p: vec3<f32>, radius: f32) -> f32 {
    return length(p) - radius;
}

fn sd_box(p: vec3<f32>, half_size: vec3<f32>) -> f32 {
    let q = abs(p) - half_size;
    return length(max(q, vec3<f32>(0.0))) + min(max(q.x, max(q.y, q.z)), 0.0);
}

fn sd_round_box(p: vec3<f32>, half_size: vec3<f32>, radius: f32) -> f32 {
    let q = abs(p) - half_size + radius;
    return length(max(q, vec3<f32>(0.0))) + min(max(q.x, max(q.y, q.z)), 0.0) - radius;
}

fn sd_box_frame(p: vec3<f32>, half_size: vec3<f32>, thickness: f32) -> f32 {
    let o = abs(p) - half_size;
    let q = abs(o + thickness) - thickness;
    let a = length(max(vec3<f32>(o.x, q.y, q.z), vec3<f32>(0.0))) + min(max(o.x, max(q.y, q.z)), 0.0);
    let b = length(max(vec3<f32>(q.x, o.y, q.z), vec3<f32>(0.0))) + min(max(q.x, max(o.y, q.z)), 0.0);
    let c = length(max(vec3<f32>(q.x, q.y, o.z), vec3<f32>(0.0))) + min(max(q.x, max(q.y, o.z)), 0.0);
    return min(min(a, b), c);
}

fn sd_torus(p: vec3<f32>, major: f32, minor: f32) -> f32 {
    let q = vec2<f32>(length(p.xz) - major, p.y);
    return length(q) - minor;
}

fn sd_capped_torus(p: vec3<f32>, half_angle_sin_cos: vec2<f32>, major: f32, minor: f32) -> f32 {
    let sc = half_angle_sin_cos;
    let a = vec3<f32>(abs(p.x), p.y, p.z);
    var k: f32;
    if (sc.y * a.x > sc.x * a.y) {
        k = dot(a.xy, sc);
    } else {
        k = length(a.xy);
    }
    // The radicand is a squared distance; max() keeps rounding from making it negative.
    return sqrt(max(dot(a, a) + major * major - 2.0 * major * k, 0.0)) - minor;
}

fn sd_link(p: vec3<f32>, half_length: f32, major: f32, minor: f32) -> f32 {
    let q = vec3<f32>(p.x, max(abs(p.y) - half_length, 0.0), p.z);
    return length(vec2<f32>(length(q.xy) - major, q.z)) - minor;
}

fn sd_infinite_cylinder(p: vec3<f32>, radius: f32) -> f32 {
    return length(p.xz) - radius;
}

fn sd_capped_cylinder(p: vec3<f32>, radius: f32, half_height: f32) -> f32 {
    let d = abs(vec2<f32>(length(p.xz), p.y)) - vec2<f32>(radius, half_height);
    return min(max(d.x, d.y), 0.0) + length(max(d, vec2<f32>(0.0)));
}

fn sd_rounded_cylinder(p: vec3<f32>, radius: f32, rounding: f32, half_height: f32) -> f32 {
    let d = vec2<f32>(
        length(p.xz) - radius + rounding,
        abs(p.y) - half_height + rounding,
    );
    return min(max(d.x, d.y), 0.0) + length(max(d, vec2<f32>(0.0))) - rounding;
}

fn sd_cone(p: vec3<f32>, angle_sin_cos: vec2<f32>, height: f32) -> f32 {
    let c = angle_sin_cos;
    let q = height * vec2<f32>(c.x / c.y, -1.0);
    let w = vec2<f32>(length(p.xz), p.y);
    let a = w - q * clamp(dot(w, q) / dot(q, q), 0.0, 1.0);
    let b = w - q * vec2<f32>(clamp(w.x / q.x, 0.0, 1.0), 1.0);
    let k = sign(q.y);
    let d = min(dot(a, a), dot(b, b));
    let s = max(k * (w.x * q.y - w.y * q.x), k * (w.y - q.y));
    return sqrt(d) * sign(s);
}

fn sd_capped_cone(p: vec3<f32>, half_height: f32, radius_bottom: f32, radius_top: f32) -> f32 {
    let q = vec2<f32>(length(p.xz), p.y);
    let k1 = vec2<f32>(radius_top, half_height);
    let k2 = vec2<f32>(radius_top - radius_bottom, 2.0 * half_height);
    let rim = select(radius_top, radius_bottom, q.y < 0.0);
    let ca = vec2<f32>(q.x - min(q.x, rim), abs(q.y) - half_height);
    let cb = q - k1 + k2 * clamp(dot(k1 - q, k2) / dot(k2, k2), 0.0, 1.0);
    let s = select(1.0, -1.0, cb.x < 0.0 && ca.y < 0.0);
    return s * sqrt(min(dot(ca, ca), dot(cb, cb)));
}

fn sd_capsule(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, radius: f32) -> f32 {
    let pa = p - a;
    let ba = b - a;
    // The floor turns a == b into a sphere instead of 0 / 0.
    let h = clamp(dot(pa, ba) / max(dot(ba, ba), 1e-30f), 0.0, 1.0);
    return length(pa - ba * h) - radius;
}

fn sd_plane(p: vec3<f32>, unit_normal: vec3<f32>, offset: f32) -> f32 {
    return dot(p, unit_normal) + offset;
}

fn sd_hex_prism(p: vec3<f32>, radius: f32, half_height: f32) -> f32 {
    let k = vec2<f32>(-sd_sqrt3_half, 0.5);
    let a = abs(p);
    let f = a.xy - 2.0 * min(dot(k, a.xy), 0.0) * k;
    let e = f - vec2<f32>(clamp(f.x, -sd_inv_sqrt3 * radius, sd_inv_sqrt3 * radius), radius);
    let d = vec2<f32>(length(e) * sign(f.y - radius), a.z - half_height);
    return min(max(d.x, d.y), 0.0) + length(max(d, vec2<f32>(0.0)));
}

fn sd_tri_prism(p: vec3<f32>, radius: f32, half_height: f32) -> f32 {
    let q = abs(p);
    return max(q.z - half_height, max(q.x * sd_sqrt3_half + p.y * 0.5, -p.y) - radius * 0.5);
}

fn sd_octahedron(p: vec3<f32>, size: f32) -> f32 {
    let a = abs(p);
    let m = a.x + a.y + a.z - size;
    var q: vec3<f32>;
    if (3.0 * a.x < m) {
        q = a;
    } else if (3.0 * a.y < m) {
        q = a.yzx;
    } else if (3.0 * a.z < m) {
        q = a.zxy;
    } else {
        return m * sd_inv_sqrt3;
    }
    let k = clamp(0.5 * (q.z - q.y + size), 0.0, size);
    return length(vec3<f32>(q.x, q.y - size + k, q.z - k));
}

fn sd_pyramid(p: vec3<f32>, height: f32) -> f32 {
    // Below the base plane the nearest point is on the base square.
    if (p.y < 0.0) {
        let e = max(abs(p.xz) - 0.5, vec2<f32>(0.0));
        return length(vec3<f32>(e.x, p.y, e.y));
    }
    let m2 = height * height + 0.25;
    var px = abs(p.x);
    var pz = abs(p.z);
    if (pz > px) {
        let swap = px;
        px = pz;
        pz = swap;
    }
    px -= 0.5;
    pz -= 0.5;
    let py = p.y;
    let q = vec3<f32>(pz, height * py - 0.5 * px, height * px + 0.5 * py);
    let s = max(-q.x, 0.0);
    let t = clamp((q.y - 0.5 * pz) / (m2 + 0.25), 0.0, 1.0);
    let a = m2 * (q.x + s) * (q.x + s) + q.y * q.y;
    let b = m2 * (q.x + 0.5 * t) * (q.x + 0.5 * t) + (q.y - m2 * t) * (q.y - m2 * t);
    var d2: f32;
    if (min(q.y, -q.x * m2 - q.y * 0.5) > 0.0) {
        d2 = 0.0;
    } else {
        d2 = min(a, b);
    }
    let sides = sqrt((d2 + q.z * q.z) / m2) * sign(max(q.z, -py));
    // Inside, the base may be nearer than the sides.
    return max(sides, -py);
}

fn sd_ellipsoid(p: vec3<f32>, radii: vec3<f32>) -> f32 {
    let k0 = length(p / radii);
    let k1 = length(p / (radii * radii));
    // At the centre the estimate is 0 / 0; the distance there is the smallest radius.
    if (k1 == 0.0) {
        return -min(radii.x, min(radii.y, radii.z));
    }
    return k0 * (k0 - 1.0) / k1;
}

// ---------------------------------------------------------------------------
// 2D profiles (for dom_revolve and op_extrude)
// ---------------------------------------------------------------------------

fn sd2_circle(q: vec2<f32>, radius: f32) -> f32 {
    return length(q) - radius;
}

fn sd2_box(q: vec2<f32>, half_size: vec2<f32>) -> f32 {
    let d = abs(q) - half_size;
    return length(max(d, vec2<f32>(0.0))) + min(max(d.x, d.y), 0.0);
}

fn sd2_rounded_box(q: vec2<f32>, half_size: vec2<f32>, radius: f32) -> f32 {
    let d = abs(q) - half_size + radius;
    return length(max(d, vec2<f32>(0.0))) + min(max(d.x, d.y), 0.0) - radius;
}

fn sd2_segment(q: vec2<f32>, a: vec2<f32>, b: vec2<f32>) -> f32 {
    let pa = q - a;
    let ba = b - a;
    let h = clamp(dot(pa, ba) / max(dot(ba, ba), 1e-30f), 0.0, 1.0);
    return length(pa - ba * h);
}

fn sd2_hexagon(q: vec2<f32>, radius: f32) -> f32 {
    let k = vec2<f32>(-sd_sqrt3_half, 0.5);
    let a = abs(q);
    let f = a - 2.0 * min(dot(k, a), 0.0) * k;
    let e = f - vec2<f32>(clamp(f.x, -sd_inv_sqrt3 * radius, sd_inv_sqrt3 * radius), radius);
    return length(e) * sign(e.y);
}

// ---------------------------------------------------------------------------
// Profile adapters
// ---------------------------------------------------------------------------

fn dom_revolve(p: vec3<f32>, offset: f32) -> vec2<f32> {
    return vec2<f32>(length(p.xz) - offset, p.y);
}

fn op_extrude(p: vec3<f32>, profile_distance: f32, half_depth: f32) -> f32 {
    let w = vec2<f32>(profile_distance, abs(p.z) - half_depth);
    return min(max(w.x, w.y), 0.0) + length(max(w, vec2<f32>(0.0)));
}

// ---------------------------------------------------------------------------
// Operators on distances
// ---------------------------------------------------------------------------

fn op_union(a: f32, b: f32) -> f32 {
    return min(a, b);
}

fn op_intersection(a: f32, b: f32) -> f32 {
    return max(a, b);
}

fn op_subtraction(a: f32, b: f32) -> f32 {
    return max(a, -b);
}

fn op_xor(a: f32, b: f32) -> f32 {
    return max(min(a, b), -max(a, b));
}

fn op_smooth_union(a: f32, b: f32, k: f32) -> f32 {
    let h = max(k - abs(a - b), 0.0) / k;
    return min(a, b) - h * h * k * 0.25;
}

fn op_smooth_intersection(a: f32, b: f32, k: f32) -> f32 {
    let h = max(k - abs(a - b), 0.0) / k;
    return max(a, b) + h * h * k * 0.25;
}

fn op_smooth_subtraction(a: f32, b: f32, k: f32) -> f32 {
    let h = max(k - abs(a + b), 0.0) / k;
    return max(a, -b) + h * h * k * 0.25;
}

fn op_smooth_mix(a: f32, b: f32, k: f32) -> f32 {
    return clamp(0.5 + 0.5 * (a - b) / k, 0.0, 1.0);
}

fn op_chamfer_union(a: f32, b: f32, r: f32) -> f32 {
    return min(min(a, b), (a + b - r) * op_sqrt_half);
}

fn op_chamfer_intersection(a: f32, b: f32, r: f32) -> f32 {
    return max(max(a, b), (a + b + r) * op_sqrt_half);
}

fn op_chamfer_subtraction(a: f32, b: f32, r: f32) -> f32 {
    return max(max(a, -b), (a - b + r) * op_sqrt_half);
}

fn op_round(d: f32, radius: f32) -> f32 {
    return d - radius;
}

fn op_onion(d: f32, thickness: f32) -> f32 {
    return abs(d) - thickness;
}

// ---------------------------------------------------------------------------
// Domain operators
// ---------------------------------------------------------------------------

// Returns (point for the child, term to add to the child's distance).
fn dom_elongate(p: vec3<f32>, h: vec3<f32>) -> vec4<f32> {
    let q = abs(p) - h;
    let m = max(q, vec3<f32>(0.0));
    return vec4<f32>(
        sign(p.x) * m.x,
        sign(p.y) * m.y,
        sign(p.z) * m.z,
        min(max(q.x, max(q.y, q.z)), 0.0),
    );
}

fn dom_repeat(p: vec3<f32>, period: vec3<f32>) -> vec3<f32> {
    let off = period == vec3<f32>(0.0);
    // A zero period selects p unchanged; the 1 only keeps the division finite.
    let safe = select(period, vec3<f32>(1.0), off);
    return select(p - period * round(p / safe), p, off);
}

fn dom_repeat_limited(p: vec3<f32>, period: vec3<f32>, count: vec3<f32>) -> vec3<f32> {
    let off = period == vec3<f32>(0.0);
    let safe = select(period, vec3<f32>(1.0), off);
    return select(p - period * clamp(round(p / safe), -count, count), p, off);
}

fn dom_mirror(p: vec3<f32>, axes: vec3<f32>) -> vec3<f32> {
    return select(p, abs(p), axes != vec3<f32>(0.0));
}

fn dom_polar_repeat(p: vec3<f32>, count: f32) -> vec3<f32> {
    let sector = dom_tau / count;
    let a0 = atan2(p.z, p.x) + sector * 0.5;
    let a = a0 - sector * floor(a0 / sector) - sector * 0.5;
    let r = length(p.xz);
    return vec3<f32>(cos(a) * r, p.y, sin(a) * r);
}

fn dom_twist(p: vec3<f32>, rate: f32) -> vec3<f32> {
    let c = cos(rate * p.y);
    let s = sin(rate * p.y);
    return vec3<f32>(c * p.x - s * p.z, p.y, s * p.x + c * p.z);
}

fn dom_bend(p: vec3<f32>, rate: f32) -> vec3<f32> {
    let c = cos(rate * p.x);
    let s = sin(rate * p.x);
    return vec3<f32>(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
}

fn dom_rotate(p: vec3<f32>, m: mat3x3<f32>) -> vec3<f32> {
    return m[0] * p.x + m[1] * p.y + m[2] * p.z;
}

fn dom_scale(p: vec3<f32>, s: f32) -> vec3<f32> {
    return p / s;
}

// ---------------------------------------------------------------------------
// Displacement and noise
// ---------------------------------------------------------------------------

fn noise_sines(p: vec3<f32>, frequency: f32) -> f32 {
    return sin(frequency * p.x) * sin(frequency * p.y) * sin(frequency * p.z);
}

// PCG3D (Jarzynski and Olano 2020); WGSL's u32 arithmetic wraps.
fn noise_pcg3d(seed: vec3<u32>) -> vec3<u32> {
    var v = seed * 1664525u + 1013904223u;
    v.x += v.y * v.z;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v ^= v >> vec3<u32>(16u);
    v.x += v.y * v.z;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    return v;
}

// dot(g, d) for one of Perlin's twelve edge gradients, picked by the hash's top four bits.
fn noise_lattice_gradient(hash: u32, d: vec3<f32>) -> f32 {
    let h = hash >> 28u;
    let u = select(d.y, d.x, h < 8u);
    let v = select(select(d.z, d.x, h == 12u || h == 14u), d.y, h < 4u);
    return select(-u, u, (h & 1u) == 0u) + select(-v, v, (h & 2u) == 0u);
}

fn noise_gradient(p: vec3<f32>) -> f32 {
    let cell = floor(p);
    let f = p - cell;
    let u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
    let c = bitcast<vec3<u32>>(vec3<i32>(cell));
    let n000 = noise_lattice_gradient(noise_pcg3d(c).x, f);
    let n100 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(1u, 0u, 0u)).x, f - vec3<f32>(1.0, 0.0, 0.0));
    let n010 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(0u, 1u, 0u)).x, f - vec3<f32>(0.0, 1.0, 0.0));
    let n110 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(1u, 1u, 0u)).x, f - vec3<f32>(1.0, 1.0, 0.0));
    let n001 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(0u, 0u, 1u)).x, f - vec3<f32>(0.0, 0.0, 1.0));
    let n101 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(1u, 0u, 1u)).x, f - vec3<f32>(1.0, 0.0, 1.0));
    let n011 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(0u, 1u, 1u)).x, f - vec3<f32>(0.0, 1.0, 1.0));
    let n111 = noise_lattice_gradient(noise_pcg3d(c + vec3<u32>(1u, 1u, 1u)).x, f - vec3<f32>(1.0, 1.0, 1.0));
    let x00 = n000 + (n100 - n000) * u.x;
    let x10 = n010 + (n110 - n010) * u.x;
    let x01 = n001 + (n101 - n001) * u.x;
    let x11 = n011 + (n111 - n011) * u.x;
    let y0 = x00 + (x10 - x00) * u.y;
    let y1 = x01 + (x11 - x01) * u.y;
    return (y0 + (y1 - y0) * u.z) * noise_gradient_scale;
}

fn noise_fbm(p: vec3<f32>, octaves: u32, frequency: f32) -> f32 {
    var sum = 0.0;
    var amplitude = 1.0;
    var freq = frequency;
    var norm = 0.0;
    for (var i = 0u; i < octaves; i += 1u) {
        sum += amplitude * noise_gradient(p * freq);
        norm += amplitude;
        amplitude *= 0.5;
        freq *= 2.0;
    }
    if (octaves == 0u) {
        return 0.0;
    }
    return sum / norm;
}
