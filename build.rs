//! Validates the sphere-tracing kernel at build time with naga — the WGSL
//! library in shaders/lib/, a stand-in scene and shaders/trace.wgsl, compiled
//! with the same code the runtime scene compiler uses — and writes
//! `shaders.rs` into OUT_DIR: the kernel's entry point, workgroup size,
//! push-constant layout, named `u32` constants and the layout of the scene
//! headers that shaders/interface.wgsl declares (each member's slot and
//! component), for the Rust side to share, and the WGSL loaders through
//! which trace.wgsl reads those headers. A shader error fails the build with
//! the shader's file:line:col.

// The build reflects the kernel but keeps no SPIR-V (scenes are compiled at
// run time), so `Compiled::words` goes unread here.
#[path = "src/shader/naga_compile.rs"]
#[allow(dead_code)]
mod naga_compile;

use std::fmt::Write as _;
use std::path::PathBuf;

use naga_compile::Segment;

/// The kernel's sources in compilation order; the stand-in scene sits where
/// the compiler's generated code goes at run time, and the header loaders
/// (generated here) follow the headers' declarations.
const KERNEL: [&str; 4] = [
    "shaders/lib/sdf.wgsl",
    "shaders/lib/scene_ops.wgsl",
    "shaders/stub_scene.wgsl",
    "shaders/interface.wgsl",
];
const TRACE: &str = "shaders/trace.wgsl";
const INTERFACE: usize = 3;

/// Each header of shaders/interface.wgsl: its struct, the block constant
/// naming its first slot, its loader, and the loader's index parameter for
/// the headers that repeat (one per light, one per object).
const HEADERS: [(&str, &str, &str, Option<&str>); 4] = [
    ("CameraHeader", "SCENE_CAMERA", "scene_camera", None),
    ("ShadingHeader", "SCENE_SHADING", "scene_shading", None),
    ("LightHeader", "SCENE_LIGHTS", "scene_light", Some("light")),
    (
        "MaterialHeader",
        "SCENE_MATERIALS",
        "scene_material",
        Some("object"),
    ),
];

/// Reports a shader error as cargo warnings and fails the build.
fn fail(err: naga_compile::ShaderError) -> ! {
    println!("cargo:warning={err}");
    if !err.source_line.is_empty() {
        println!("cargo:warning=    {}", err.source_line.trim_end());
    }
    eprintln!("shader compilation failed: {err}");
    std::process::exit(1);
}

/// One member of a header: its name, vec4 slot, first component and width.
struct Member {
    name: String,
    slot: u32,
    component: u32,
    width: u32,
}

/// The members of header `name` in `module`, and its size in slots; every
/// member is an `f32` or a `vec3<f32>` inside one slot.
fn header_layout(module: &naga::Module, name: &str) -> Result<(Vec<Member>, u32), String> {
    let (_, ty) = module
        .types
        .iter()
        .find(|(_, ty)| ty.name.as_deref() == Some(name))
        .ok_or_else(|| format!("shaders/interface.wgsl declares no struct {name}"))?;
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        return Err(format!("{name} is not a struct"));
    };
    let f32_scalar = naga::Scalar::F32;
    let members = members
        .iter()
        .map(|m| {
            let member = m.name.clone().unwrap_or_default();
            let width = match module.types[m.ty].inner {
                naga::TypeInner::Scalar(s) if s == f32_scalar => 1,
                naga::TypeInner::Vector {
                    size: naga::VectorSize::Tri,
                    scalar,
                } if scalar == f32_scalar => 3,
                _ => return Err(format!("{name}.{member} must be an f32 or a vec3<f32>")),
            };
            let (slot, component) = (m.offset / 16, m.offset % 16 / 4);
            if component + width > 4 {
                return Err(format!("{name}.{member} straddles two slots"));
            }
            Ok(Member {
                name: member,
                slot,
                component,
                width,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((members, span.div_ceil(16)))
}

/// `fn LOADER(..) -> NAME`: the header read from the block's slots, each
/// slot once. A single header reads `scene_params[FIRST + k]`, at constant
/// indices a specialised kernel can bake; a repeated one reads its slots
/// at a run-time index through `scene_param_at`.
fn loader(
    (name, first, loader, index): (&str, &str, &str, Option<&str>),
    members: &[Member],
    slots: u32,
) -> String {
    let mut out = String::new();
    match index {
        None => {
            writeln!(out, "fn {loader}() -> {name} {{").unwrap();
            for slot in 0..slots {
                let at = if slot == 0 {
                    first.to_owned()
                } else {
                    format!("{first} + {slot}u")
                };
                writeln!(out, "    let s{slot} = scene_params[{at}];").unwrap();
            }
        }
        Some(index) => {
            writeln!(out, "fn {loader}({index}: u32) -> {name} {{").unwrap();
            writeln!(out, "    let first = {first} + {slots}u * {index};").unwrap();
            for slot in 0..slots {
                let at = if slot == 0 {
                    "first".to_owned()
                } else {
                    format!("first + {slot}u")
                };
                writeln!(out, "    let s{slot} = scene_param_at({at});").unwrap();
            }
        }
    }
    let fields = constructor(name, members, |slot| format!("s{slot}"));
    writeln!(out, "    return {fields};\n}}").unwrap();
    out
}

/// `NAME(..)` of `members`, slot k read as `slot(k)`.
fn constructor(name: &str, members: &[Member], slot: impl Fn(u32) -> String) -> String {
    let fields: Vec<String> = members
        .iter()
        .map(|m| {
            let swizzle = &"xyzw"[m.component as usize..(m.component + m.width) as usize];
            format!("{}.{swizzle}", slot(m.slot))
        })
        .collect();
    format!("{name}({})", fields.join(", "))
}

/// A single header's loader call and the constructor it returns, reading
/// `scene_params` in place: a specialised kernel's tracer reads that, so
/// the baked values reach its arithmetic as literals, as they did when it
/// indexed the block itself (through a call the driver folds them later,
/// and rounds some `mix` differently).
fn inline_loader(
    (name, first, loader, _): (&str, &str, &str, Option<&str>),
    members: &[Member],
) -> (String, String) {
    let read = constructor(name, members, |slot| {
        if slot == 0 {
            format!("scene_params[{first}]")
        } else {
            format!("scene_params[{first} + {slot}u]")
        }
    });
    (format!("{loader}()"), read)
}

/// The Rust twin of a header: a module of typed fields, named as in WGSL.
fn header_module(name: &str, members: &[Member], slots: u32) -> String {
    let mut module_name = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            module_name.push('_');
        }
        module_name.push(c.to_ascii_lowercase());
    }
    let mut out = format!(
        "/// `{name}` of shaders/interface.wgsl: where each member sits in the header's vec4 slots.\n\
         pub mod {module_name} {{\n    \
         /// The header's size in vec4 slots of the scene parameter block.\n    \
         pub const SLOTS: usize = {slots};\n"
    );
    for m in members {
        let (ty, wgsl_ty) = if m.width == 1 {
            ("ScalarField", "f32")
        } else {
            ("Vec3Field", "vec3<f32>")
        };
        writeln!(
            out,
            "    /// `{name}.{}` (`{wgsl_ty}`): slot {}, from component {}.\n    \
             pub const {}: crate::shader::{ty} = crate::shader::{ty} {{ slot: {}, component: {} }};",
            m.name,
            m.slot,
            m.component,
            m.name.to_uppercase(),
            m.slot,
            m.component
        )
        .unwrap();
    }
    out.push_str("}\n");
    out
}

fn main() {
    let out_dir = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    println!("cargo:rerun-if-changed=shaders");
    let mut segments: Vec<Segment> = KERNEL
        .iter()
        .chain([&TRACE])
        .map(|path| {
            println!("cargo:rerun-if-changed={path}");
            Segment {
                name: (*path).to_owned(),
                text: std::fs::read_to_string(path).unwrap_or_else(|err| {
                    println!("cargo:warning={path}: {err}");
                    std::process::exit(1);
                }),
            }
        })
        .collect();
    let interface = naga_compile::validate(&segments[INTERFACE..=INTERFACE])
        .unwrap_or_else(|err| fail(err))
        .0;
    let mut loaders = String::from(
        "// The scene headers read from the parameter block (generated by build.rs).\n",
    );
    let mut header_modules = String::new();
    let mut inline_loaders = Vec::new();
    for header in HEADERS {
        let (members, slots) = header_layout(&interface, header.0).unwrap_or_else(|message| {
            println!("cargo:warning=shaders/interface.wgsl: {message}");
            std::process::exit(1);
        });
        loaders.push('\n');
        loaders.push_str(&loader(header, &members, slots));
        header_modules.push_str(&header_module(header.0, &members, slots));
        if header.3.is_none() {
            inline_loaders.push(inline_loader(header, &members));
        }
    }
    segments.insert(
        INTERFACE + 1,
        Segment {
            name: "<header loaders>".into(),
            text: loaders.clone(),
        },
    );
    let compiled = match naga_compile::compile(&segments) {
        Ok(compiled) => compiled,
        Err(err) => fail(err),
    };

    let mut out = String::from("// Generated by build.rs from shaders/.\n");
    writeln!(
        out,
        "/// The compute entry point of shaders/trace.wgsl.\n\
         pub const TRACE_ENTRY_POINT: &str = {:?};",
        compiled.entry_point
    )
    .unwrap();
    writeln!(
        out,
        "/// The kernel's `@workgroup_size` (x, y, z) in invocations, one per pixel.\n\
         pub const TRACE_WORKGROUP_SIZE: [u32; 3] = {:?};",
        compiled.workgroup_size
    )
    .unwrap();
    writeln!(
        out,
        "/// The size in bytes of the kernel's push constants (`var<immediate>`).\n\
         pub const TRACE_IMMEDIATE_SIZE: u32 = {};",
        compiled.immediate_size
    )
    .unwrap();
    writeln!(
        out,
        "/// Each push-constant member's name and byte offset, in declaration order.\n\
         pub const TRACE_IMMEDIATE_MEMBERS: &[(&str, u32)] = &{:?};",
        compiled.immediate_members
    )
    .unwrap();
    // The names the tracer and the stand-in scene declare: a user's WGSL
    // file, compiled into the same module, must not declare them again.
    let library_names: Vec<String> = naga_compile::validate(&segments[..2])
        .map(|(module, _)| naga_compile::global_names(&module))
        .unwrap_or_default()
        .into_iter()
        .map(|(name, _)| name)
        .collect();
    let mut kernel_names: Vec<String> = naga_compile::validate(&segments)
        .map(|(module, _)| naga_compile::global_names(&module))
        .unwrap_or_default()
        .into_iter()
        .map(|(name, _)| name)
        .filter(|name| !library_names.contains(name))
        .collect();
    kernel_names.sort();
    kernel_names.dedup();
    writeln!(
        out,
        "/// The module-scope names the kernel declares beyond the SDF library (the\n\
         /// tracer's, the headers' and the scene code's), sorted: a user's WGSL,\n\
         /// compiled into the same module, must not declare them.\n\
         pub const TRACE_KERNEL_NAMES: &[&str] = &{kernel_names:?};"
    )
    .unwrap();
    for (name, value) in &compiled.constants {
        writeln!(
            out,
            "/// The kernel's WGSL constant `{name}`.\npub const TRACE_{name}: u32 = {value};"
        )
        .unwrap();
    }
    writeln!(
        out,
        "/// WGSL of the loaders (`scene_camera()`, `scene_light(light)`, ..) that read\n\
         /// the headers of shaders/interface.wgsl from the scene parameter block;\n\
         /// compiled right after interface.wgsl.\n\
         pub const TRACE_HEADER_LOADERS: &str = {loaders:?};"
    )
    .unwrap();
    writeln!(
        out,
        "/// For each header read once per kernel: its loader call and the constructor\n\
         /// reading `scene_params` in place that a specialised kernel substitutes for\n\
         /// it, so the baked values reach the tracer's arithmetic as literals.\n\
         pub const TRACE_INLINE_LOADERS: &[(&str, &str)] = &{inline_loaders:?};"
    )
    .unwrap();
    out.push_str(&header_modules);
    std::fs::write(out_dir.join("shaders.rs"), out).expect("write shaders.rs");
}
