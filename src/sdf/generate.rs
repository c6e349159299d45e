//! WGSL generation: a lowered tree becomes `scene_map` and the functions
//! it calls, reading its values from the parameter block (or, specialised,
//! from literals baked into the kernel), and the block's declaration with
//! the shading layout's constants.

use std::fmt::Write as _;

use super::compile::{varies, wgsl_f32, Ir, Shape, Shell, Warp, MAX_UNIFORM_SLOTS};
use super::cull::{self, CullPlan};
use super::heightfield;
use super::lower::contains_heightfield;
use super::shapes::{Frame, Param};

/// First slots of the shading data in the parameter block.
pub(super) struct SceneLayout {
    pub(super) camera: usize,
    pub(super) shading: usize,
    pub(super) lights: usize,
    pub(super) light_count: usize,
    pub(super) materials: usize,
}

struct Generator {
    body: String,
    next: usize,
    /// Leaf primitives the body evaluates, for the `evals` count.
    primitives: u32,
    /// For a data child's leaf function, the child's first object: its
    /// parameters are the function's arguments `t0`.. and its ids count
    /// from 0. `None` for code reading the block.
    leaf: Option<u32>,
    /// The functions the code calls (culled unions, their leaves), in the
    /// order they were made.
    functions: Vec<String>,
}

impl Generator {
    fn new(leaf: Option<u32>) -> Self {
        Self {
            body: String::new(),
            next: 0,
            primitives: 0,
            leaf,
            functions: Vec::new(),
        }
    }

    /// How the code reads parameter slot `slot`.
    fn param(&self, slot: usize) -> String {
        match self.leaf {
            Some(_) => format!("t{slot}"),
            None => format!("scene_params[{slot}]"),
        }
    }

    /// The call of a catalogue `function` at `point`, its `params` read
    /// from slot `slot` on.
    fn call(&self, function: &str, point: &str, params: &[Param], slot: usize) -> String {
        let mut call = format!("{function}({point}");
        for param in params {
            let swizzle = param.lanes.swizzle();
            write!(call, ", {}.{swizzle}", self.param(slot + param.slot)).unwrap();
        }
        call.push(')');
        call
    }

    fn fresh(&mut self, prefix: &str) -> String {
        self.next += 1;
        format!("{prefix}{}", self.next)
    }

    fn line(&mut self, line: &str) {
        self.body.push_str("    ");
        self.body.push_str(line);
        self.body.push('\n');
    }

    /// Emits `ir` evaluated at the point `p`; returns the vec2 (distance, id).
    fn emit(&mut self, ir: &Ir, p: &str) -> String {
        let s = |this: &Self, slot: usize, k: usize| this.param(slot + k);
        match ir {
            Ir::Primitive {
                shape,
                slot,
                object,
            } => self.emit_primitive(shape, *slot, *object, p),
            Ir::Combine {
                slot,
                children,
                cull: Some(plan),
                ..
            } => {
                let function = self.culled_union(*slot, children, plan);
                let d = self.fresh("d");
                self.line(&format!("let {d} = {function}({p});"));
                d
            }
            Ir::Combine {
                op,
                slot,
                children,
                cull: None,
            } => {
                let results: Vec<String> = children.iter().map(|c| self.emit(c, p)).collect();
                let k = format!("{}.x", s(self, *slot, 0));
                let mut acc = results[0].clone();
                for next in &results[1..] {
                    let combined = self.fresh("d");
                    let function = op.function();
                    let call = if op.blends() {
                        format!("{function}({acc}, {next}, {k})")
                    } else {
                        format!("{function}({acc}, {next})")
                    };
                    self.line(&format!("let {combined} = {call};"));
                    acc = combined;
                }
                acc
            }
            Ir::Warp { op, slot, child } => self.emit_warp(*op, *slot, child, p),
            Ir::Shell { op, slot, child } => {
                let inner = self.emit(child, p);
                let a = s(self, *slot, 0);
                let d = self.fresh("d");
                let distance = match op {
                    Shell::Round => format!("op_round({inner}.x, {a}.x)"),
                    Shell::Onion => format!("op_onion({inner}.x, {a}.x)"),
                    Shell::Sines => format!("{inner}.x + noise_sines({p}, {a}.x) * {a}.y"),
                    Shell::Fbm => {
                        format!("{inner}.x + noise_fbm({p}, u32({a}.z), {a}.x) * {a}.y")
                    }
                };
                self.line(&format!("let {d} = vec2<f32>({distance}, {inner}.y);"));
                d
            }
        }
    }

    /// A primitive's distance and object id, its point moved into the
    /// primitive's frame where its row asks.
    fn emit_primitive(&mut self, shape: &Shape, slot: usize, object: u32, p: &str) -> String {
        let s = |this: &Self, slot: usize, k: usize| this.param(slot + k);
        let d = self.fresh("d");
        let local = |this: &mut Self| {
            let q = this.fresh("q");
            this.line(&format!("let {q} = {p} - {}.xyz;", s(this, slot, 0)));
            q
        };
        let expr = match shape {
            Shape::Catalogue(spec) => {
                let point = match spec.frame {
                    Frame::Local => local(self),
                    Frame::World => p.to_owned(),
                };
                self.call(spec.function, &point, spec.params, slot)
            }
            Shape::Revolve(profile) => {
                let q = local(self);
                let r = self.fresh("r");
                self.line(&format!(
                    "let {r} = dom_revolve({q}, {}.w) - {}.xy;",
                    s(self, slot, 0),
                    s(self, slot, 1)
                ));
                self.call(profile.function, &r, profile.params, slot + 1)
            }
            Shape::Extrude(profile) => {
                let q = local(self);
                let e = self.fresh("e");
                let profile_point = format!("({q}.xy - {}.xy)", s(self, slot, 1));
                let distance =
                    self.call(profile.function, &profile_point, profile.params, slot + 1);
                self.line(&format!("let {e} = {distance};"));
                format!("op_extrude({q}, {e}, {}.w)", s(self, slot, 0))
            }
            Shape::User(function) => format!("{function}({p})"),
            Shape::Heightfield(map) => {
                let q = local(self);
                format!(
                    "vkm_heightfield({q}, {}.xyz, {}u, {}u, {}u, bitcast<f32>({}u))",
                    s(self, slot, 1),
                    map.first,
                    map.width,
                    map.height,
                    map.max_value_bits
                )
            }
        };
        let object = object - self.leaf.unwrap_or(0);
        self.primitives += 1;
        self.line(&format!("let {d} = vec2<f32>({expr}, {object}.0);"));
        d
    }

    /// An operation on space: the child at the moved point, its distance
    /// scaled back where the operation scales.
    fn emit_warp(&mut self, op: Warp, slot: usize, child: &Ir, p: &str) -> String {
        let s = |this: &Self, slot: usize, k: usize| this.param(slot + k);
        let q = self.fresh("p");
        let a = s(self, slot, 0);
        let point = match op {
            Warp::Translate => format!("{p} - {a}.xyz"),
            Warp::Rotate => format!(
                "dom_rotate({p}, mat3x3<f32>({a}.xyz, {}.xyz, {}.xyz))",
                s(self, slot, 1),
                s(self, slot, 2)
            ),
            Warp::ScaleUniform => format!("dom_scale({p}, {a}.x)"),
            Warp::ScaleAxes => format!("{p} / {a}.xyz"),
            Warp::Repeat => format!("dom_repeat({p}, {a}.xyz)"),
            Warp::RepeatLimited => {
                format!("dom_repeat_limited({p}, {a}.xyz, {}.xyz)", s(self, slot, 1))
            }
            Warp::Mirror => format!("dom_mirror({p}, {a}.xyz)"),
            Warp::Polar => format!("dom_polar_repeat({p}, {a}.x)"),
            Warp::Twist => format!("dom_twist({p}, {a}.x)"),
            Warp::Bend => format!("dom_bend({p}, {a}.x)"),
            Warp::Elongate => {
                let e = self.fresh("e");
                self.line(&format!("let {e} = dom_elongate({p}, {a}.xyz);"));
                let inner = self.emit(child, &format!("{e}.xyz"));
                let d = self.fresh("d");
                self.line(&format!(
                    "let {d} = vec2<f32>({inner}.x + {e}.w, {inner}.y);"
                ));
                return d;
            }
        };
        self.line(&format!("let {q} = {point};"));
        let inner = self.emit(child, &q);
        match op {
            Warp::ScaleUniform => {
                let d = self.fresh("d");
                self.line(&format!(
                    "let {d} = vec2<f32>({inner}.x * {a}.x, {inner}.y);"
                ));
                d
            }
            Warp::ScaleAxes => {
                let d = self.fresh("d");
                self.line(&format!(
                    "let {d} = vec2<f32>({inner}.x * {a}.w, {inner}.y);"
                ));
                d
            }
            _ => inner,
        }
    }

    /// The function evaluating a culled union at slot `slot` (see
    /// `cull.rs`), made with its leaves' functions; returns its name.
    fn culled_union(&mut self, slot: usize, children: &[Ir], plan: &CullPlan) -> String {
        let name = format!("scene_cull_{slot}");
        let mut code = Generator::new(self.leaf);
        let always: Vec<String> = plan
            .always
            .iter()
            .map(|&i| code.emit(&children[i], "p"))
            .collect();
        let mut acc = always
            .first()
            .cloned()
            .unwrap_or_else(|| "vec2<f32>(bitcast<f32>(0x7f800000u), -1.0)".into());
        for next in always.iter().skip(1) {
            let folded = code.fresh("d");
            code.line(&format!("let {folded} = vkm_union_by_id({acc}, {next});"));
            acc = folded;
        }
        let [h0, h1, h2, h3] = [0, 1, 2, 3].map(|k| code.param(plan.header + k));
        let leaves = self.leaves(slot, plan);
        let (n, m) = (cull::SUBCELLS, cull::SUBCELLS - 1);
        let mut text = format!("fn {name}(p: vec3<f32>) -> vec2<f32> {{\n");
        writeln!(text, "    scene_evals += {}u;", code.primitives).unwrap();
        text.push_str(&code.body);
        write!(
            text,
            "    var acc = {acc};
    let h0 = {h0};
    let h1 = {h1};
    let h2 = {h2};
    let h3 = {h3};
    let q = clamp(p, h0.xyz, h2.xyz);
    let at = (q - h0.xyz) * h0.w;
    let cell = min(vec3<u32>(max(at, vec3<f32>(0.0))), vec3<u32>(h1.xyz) - vec3<u32>(1u));
    let top = scene_data_at(u32(h1.w) + (cell.z * u32(h1.y) + cell.y) * u32(h1.x) + cell.x);
    // A split cell's sub-cell (it names the first of its {n}^3 in w).
    let sub = min(vec3<u32>(max((at - vec3<f32>(cell)) * {n}.0, vec3<f32>(0.0))), vec3<u32>({m}u));
    let fine = scene_data_at(u32(max(top.w, 0.0)) + (sub.z * {n}u + sub.y) * {n}u + sub.x);
    let record = select(top, fine, top.w >= 0.0);
    // Outside the grid's box the cell's bound grows with the distance.
    let out = length(p - q) / h3.y;
    let certificate = select(record.x, sqrt(out * out + record.x * record.x) - h3.w, record.x > 0.0 && out > 0.0);
    // One loop over the cell's list and, where its certificate fails, the
    // walk of every child; the exit test comes last, as a loop whose test
    // comes first runs one more (masked) pass on a device that runs a row
    // of invocations together.
    var i = u32(record.y);
    var end = i + u32(record.z);
    var walking = false;
    loop {{
        if (i < end) {{
            let a = scene_data_at(i);
            let b = scene_data_at(i + 1u);
            let s = length(p - a.xyz);
            let ball = select(-3.4028235e38, (s - a.w) * b.x, s >= a.w);
            let gap = length(max(max(a.xyz - p, p - b.xyz), vec3<f32>(0.0)));
            let box = select(-3.4028235e38, gap * -a.w, gap > 0.0);
            let leaf = !walking || a.w >= 0.0;
            let pruned = walking && select(box, ball, a.w >= 0.0) - h3.w > acc.x;
            if (leaf && !pruned) {{
                acc = vkm_union_by_id(acc, {leaves}(p, select(a, b, walking)));
            }}
            i = select(i + select(1u, 2u, walking), u32(b.w), walking && pruned && !leaf);
        }}
        if (i >= end) {{
            if (walking || acc.x < certificate) {{
                break;
            }}
            walking = true;
            i = u32(h2.w);
            end = u32(h3.x);
        }}
    }}
    return acc;
}}
"
        )
        .unwrap();
        self.functions.append(&mut code.functions);
        self.functions.push(text);
        name
    }

    /// The functions evaluating a culled union's data children: one per
    /// structure, and the one that takes an entry (1/growth, structure,
    /// record, object), loads the record and calls its structure's; returns
    /// the latter's name.
    fn leaves(&mut self, slot: usize, plan: &CullPlan) -> String {
        let mut calls = Vec::new();
        for (index, structure) in plan.structures.iter().enumerate() {
            let name = format!("scene_leaf_{slot}_{index}");
            let arguments: String = (0..structure.slots)
                .map(|t| format!(", t{t}: vec4<f32>"))
                .collect();
            self.functions.push(format!(
                "fn {name}(p: vec3<f32>{arguments}) -> vec2<f32> {{\n{}}}\n",
                structure.code
            ));
            let passed: String = (0..structure.slots).map(|t| format!(", t{t}")).collect();
            calls.push(format!("{name}(p{passed})"));
        }
        let name = format!("scene_leaves_{slot}");
        let mut text = format!(
            "fn {name}(p: vec3<f32>, entry: vec4<f32>) -> vec2<f32> {{\n    let record = u32(entry.z);\n"
        );
        for t in 0..plan.record_texels() {
            writeln!(text, "    let t{t} = scene_data_at(record + {t}u);").unwrap();
        }
        match calls.as_slice() {
            [only] => writeln!(text, "    let d = {only};").unwrap(),
            _ => {
                text.push_str("    var d: vec2<f32>;\n    switch u32(entry.y) {\n");
                for (index, call) in calls.iter().enumerate() {
                    if index + 1 == calls.len() {
                        writeln!(text, "        default: {{ d = {call}; }}").unwrap();
                    } else {
                        writeln!(text, "        case {index}u: {{ d = {call}; }}").unwrap();
                    }
                }
                text.push_str("    }\n");
            }
        }
        text.push_str("    return vec2<f32>(d.x, d.y + entry.w);\n}\n");
        self.functions.push(text);
        name
    }
}

fn wgsl_vec4(values: &[f32; 4]) -> String {
    let [x, y, z, w] = values.map(|v| wgsl_f32(v).expect("checked by the caller"));
    format!("vec4<f32>({x}, {y}, {z}, {w})")
}

/// A frame's parameter values for a specialised kernel, and the slots among
/// them that it still reads from the block.
#[derive(Clone, Copy)]
pub(super) struct Baked<'a> {
    pub(super) values: &'a [[f32; 4]],
    pub(super) varying: &'a [bool],
}

/// The parameter block's declaration, the shading layout's constants and
/// `scene_map`. With `baked` values the block is a WGSL constant and the
/// field reads them as literals, but for the varying slots.
pub(super) fn generate(
    ir: &Ir,
    slots: usize,
    layout: SceneLayout,
    baked: Option<Baked<'_>>,
) -> String {
    let mut generator = Generator::new(None);
    let result = generator.emit(ir, "p");
    let mut out = String::new();
    let slots = slots.max(1);
    // Past what a uniform buffer holds, the block is read as storage alone.
    let uniform = slots <= MAX_UNIFORM_SLOTS;
    write_parameter_block(&mut out, slots, uniform, layout, baked);
    // The leaf evaluations of the primary march, for the `evals` AOV.
    out.push_str("var<private> scene_evals: u32;\n\n");
    let mut code = format!("    scene_evals += {}u;\n", generator.primitives);
    code.push_str(&generator.body);
    let functions = generator.functions.concat();
    let (localised, fields) = localise_fields(&format!("{functions}\u{0}{code}"));
    let (functions, body) = localised
        .split_once('\u{0}')
        .expect("the separator survives localising");
    let (constant, loaded): (Vec<usize>, Vec<usize>) = fields
        .iter()
        .partition(|slot| baked.is_some_and(|baked| !varies(baked.varying, **slot)));
    if let Some(Baked { values, .. }) = baked {
        for slot in &constant {
            writeln!(
                out,
                "const scene_field_{slot} = {};",
                wgsl_vec4(&values[*slot])
            )
            .unwrap();
        }
    }
    // lavapipe (Mesa 22) loads a uniform lane by lane, bounds-checked, at
    // every use: inside the march loop that cost more than the field itself.
    // The kernel copies the slots the field reads into private variables
    // once per invocation, from the same buffer bound as storage: a variable
    // stored from uniform loads makes lavapipe recompile at every dispatch.
    if !loaded.is_empty() || baked.is_none() || !uniform {
        out.push_str(
            "@group(0) @binding(3) var<storage, read> scene_fields: array<vec4<f32>>;\n\n",
        );
    }
    if !functions.is_empty() {
        // Culled unions read their children from an image: its texel loads
        // are vector gathers on lavapipe, where a storage buffer's are a
        // loop over the lanes.
        writeln!(
            out,
            "@group(0) @binding(4) var scene_data: texture_2d<f32>;\n\n\
             fn scene_data_at(i: u32) -> vec4<f32> {{\n    \
             return textureLoad(scene_data, vec2<u32>(i % {w}u, i / {w}u), 0);\n}}\n",
            w = cull::DATA_WIDTH
        )
        .unwrap();
    }
    if contains_heightfield(ir) {
        out.push_str(&heightfield::wgsl());
    }
    for slot in &loaded {
        writeln!(out, "var<private> scene_field_{slot}: vec4<f32>;").unwrap();
    }
    out.push_str("\nfn scene_load_fields() {\n");
    for slot in &loaded {
        writeln!(out, "    scene_field_{slot} = scene_fields[{slot}];").unwrap();
    }
    out.push_str("}\n\n");
    out.push_str(functions);
    out.push_str("\nfn scene_map(p: vec3<f32>) -> vec2<f32> {\n");
    out.push_str(body);
    writeln!(out, "    return {result};").unwrap();
    out.push_str("}\n");
    out
}

/// The parameter block's declarations: the baked constant (specialised),
/// the uniform binding, `scene_param_at` and where the headers start.
fn write_parameter_block(
    out: &mut String,
    slots: usize,
    uniform: bool,
    layout: SceneLayout,
    baked: Option<Baked<'_>>,
) {
    // Baked, `scene_params` is a constant and the block's buffer is read
    // only at a run-time index (a light, a material) or for a varying slot:
    // a constant array read at a run-time index becomes a copy of the whole
    // array in every invocation's scratch memory. Nothing reads the
    // constant past the camera and shading headers, so it ends there.
    let buffer = match baked {
        Some(Baked { values, varying }) => {
            let baked_slots = layout.lights.max(1);
            writeln!(out, "const scene_params = array<vec4<f32>, {baked_slots}>(").unwrap();
            for (slot, value) in values.iter().enumerate().take(layout.lights) {
                if varies(varying, slot) {
                    // Read from the buffer (see bake_header_reads).
                    writeln!(out, "    vec4<f32>(),").unwrap();
                } else {
                    writeln!(out, "    {},", wgsl_vec4(value)).unwrap();
                }
            }
            if layout.lights == 0 {
                writeln!(out, "    vec4<f32>(),").unwrap();
            }
            out.push_str(");\n\n");
            "scene_params_buffer"
        }
        None => "scene_params",
    };
    // The camera and shading headers always fit the uniform buffer (see
    // `compile`); lights and materials past it are read as storage.
    writeln!(
        out,
        "@group(0) @binding(2) var<uniform> {buffer}: array<vec4<f32>, {}>;\n",
        slots.min(MAX_UNIFORM_SLOTS)
    )
    .unwrap();
    let read_at = if uniform { buffer } else { "scene_fields" };
    writeln!(
        out,
        "fn scene_param_at(slot: u32) -> vec4<f32> {{\n    return {read_at}[slot];\n}}\n"
    )
    .unwrap();
    // Where the kernel finds the camera, the shading settings, the lights
    // and each object's material in the block.
    let SceneLayout {
        camera,
        shading,
        lights,
        light_count,
        materials,
    } = layout;
    writeln!(out, "const SCENE_CAMERA: u32 = {camera}u;").unwrap();
    writeln!(out, "const SCENE_SHADING: u32 = {shading}u;").unwrap();
    writeln!(out, "const SCENE_LIGHTS: u32 = {lights}u;").unwrap();
    writeln!(out, "const SCENE_LIGHT_COUNT: u32 = {light_count}u;").unwrap();
    writeln!(out, "const SCENE_MATERIALS: u32 = {materials}u;\n").unwrap();
}

/// The body of a data child's leaf function, whose arguments `t0`.. are its
/// record (its slots counted from 0) and whose ids count from its first
/// object, and the leaf primitives one evaluation evaluates.
pub(super) fn leaf_code(ir: &Ir, first_object: u32) -> (String, u32) {
    let mut generator = Generator::new(Some(first_object));
    let result = generator.emit(ir, "p");
    let text = format!(
        "    scene_evals += {}u;\n{}    return {result};\n",
        generator.primitives, generator.body
    );
    (text, generator.primitives)
}

/// `body` with each `scene_params[N]` read as the private `scene_field_N`,
/// and the slots it reads.
fn localise_fields(body: &str) -> (String, std::collections::BTreeSet<usize>) {
    const READ: &str = "scene_params[";
    let mut fields = std::collections::BTreeSet::new();
    let mut out = String::with_capacity(body.len());
    let mut rest = body;
    while let Some(at) = rest.find(READ) {
        out.push_str(&rest[..at]);
        let after = &rest[at + READ.len()..];
        let end = after.find(']').expect("the generator closes every index");
        let slot: usize = after[..end]
            .parse()
            .expect("the generator indexes by literal");
        fields.insert(slot);
        out.push_str(&format!("scene_field_{slot}"));
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    (out, fields)
}
