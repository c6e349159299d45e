//! WGSL to SPIR-V with naga, shared by build.rs (which `include!`s this file)
//! and the runtime scene compiler, so both use the same options. A shader is
//! a list of named segments (library, generated code, user files) compiled as
//! one module; diagnostics are mapped back to the segment, line and column
//! they came from. Depends on naga and std only.

use naga::back::spv;
use naga::valid::{Capabilities, ValidationFlags, Validator};

/// One named piece of a shader's source.
#[derive(Debug, Clone)]
pub struct Segment {
    /// The name diagnostics give it: a path, or for generated code a name
    /// in angle brackets (`<header loaders>`).
    pub name: String,
    /// Its WGSL.
    pub text: String,
}

/// A diagnostic, located in the segment it points into.
#[derive(Debug, Clone, PartialEq)]
pub struct ShaderError {
    /// The segment's name.
    pub file: String,
    /// 1-based line in the segment; 0 when the error has no location.
    pub line: usize,
    /// 1-based column (in characters); 0 when the error has no location.
    pub column: usize,
    /// naga's message.
    pub message: String,
    /// The offending source line, for context.
    pub source_line: String,
}

impl std::fmt::Display for ShaderError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.line > 0 {
            write!(
                f,
                "{}:{}:{}: {}",
                self.file, self.line, self.column, self.message
            )
        } else {
            write!(f, "{}: {}", self.file, self.message)
        }
    }
}

impl std::error::Error for ShaderError {}

impl ShaderError {
    /// A diagnostic about `file` as a whole, at no line.
    pub(crate) fn in_file(file: &str, message: String) -> Self {
        Self {
            file: file.to_owned(),
            line: 0,
            column: 0,
            message,
            source_line: String::new(),
        }
    }
}

/// A compiled compute shader and what the host needs to know about it.
#[derive(Debug, Clone)]
pub struct Compiled {
    /// Private, so that a `Compiled` (and the pipeline made from it) only
    /// ever holds SPIR-V that naga wrote from a module its validator passed.
    words: Vec<u32>,
    /// The compute entry point's name.
    pub entry_point: String,
    /// Its `@workgroup_size` (x, y, z).
    pub workgroup_size: [u32; 3],
    /// Bytes of push constants (`var<immediate>`); 0 without any.
    pub immediate_size: u32,
    /// Name and byte offset of each member of the immediate-data struct.
    pub immediate_members: Vec<(String, u32)>,
    /// Named `u32` constants of the module.
    pub constants: Vec<(String, u32)>,
    /// Every resource the module declares, in declaration order.
    pub bindings: Vec<ResourceBinding>,
    /// The `(group, binding)` of each global image some `textureStore` writes.
    pub stored_images: Vec<(u32, u32)>,
}

/// What kind of descriptor a module's resource needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResourceKind {
    /// A `texture_storage_2d`.
    StorageImage,
    /// A `var<storage>` buffer.
    StorageBuffer,
    /// A `var<uniform>` buffer.
    UniformBuffer,
    /// A `texture_2d<f32>` (sampled, not multisampled, not depth).
    SampledImage,
    /// A `binding_array<texture_2d<f32>, N>`.
    SampledImages,
    /// A `sampler` (not a comparison sampler).
    Sampler,
    /// Anything else (depth or cube textures, ...), which no part of
    /// vkmarch binds.
    Other,
}

impl std::fmt::Display for ResourceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::StorageImage => "a storage image",
            Self::StorageBuffer => "a storage buffer",
            Self::UniformBuffer => "a uniform buffer",
            Self::SampledImage => "a sampled image",
            Self::SampledImages => "an array of sampled images",
            Self::Sampler => "a sampler",
            Self::Other => {
                "a resource other than a storage image or buffer, a uniform buffer, a sampled image (or an array of them) or a sampler"
            }
        })
    }
}

/// One `@group(G) @binding(B)` resource a module declares.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResourceBinding {
    /// `@group(G)`: the descriptor set.
    pub group: u32,
    /// `@binding(B)`.
    pub binding: u32,
    /// The global's name.
    pub name: String,
    /// The descriptor it needs.
    pub kind: ResourceKind,
}

fn resource_bindings(module: &naga::Module) -> Vec<ResourceBinding> {
    module
        .global_variables
        .iter()
        .filter_map(|(_, var)| {
            let binding = var.binding.as_ref()?;
            let sampled_2d = |inner: &naga::TypeInner| {
                matches!(
                    inner,
                    naga::TypeInner::Image {
                        dim: naga::ImageDimension::D2,
                        arrayed: false,
                        class: naga::ImageClass::Sampled {
                            kind: naga::ScalarKind::Float,
                            multi: false,
                        },
                    }
                )
            };
            let kind = match (var.space, &module.types[var.ty].inner) {
                (naga::AddressSpace::Handle, naga::TypeInner::BindingArray { base, .. })
                    if sampled_2d(&module.types[*base].inner) =>
                {
                    ResourceKind::SampledImages
                }
                (naga::AddressSpace::Handle, naga::TypeInner::Sampler { comparison: false }) => {
                    ResourceKind::Sampler
                }
                (naga::AddressSpace::Uniform, _) => ResourceKind::UniformBuffer,
                (naga::AddressSpace::Storage { .. }, _) => ResourceKind::StorageBuffer,
                (
                    naga::AddressSpace::Handle,
                    naga::TypeInner::Image {
                        class: naga::ImageClass::Storage { .. },
                        ..
                    },
                ) => ResourceKind::StorageImage,
                (
                    naga::AddressSpace::Handle,
                    naga::TypeInner::Image {
                        dim: naga::ImageDimension::D2,
                        arrayed: false,
                        class:
                            naga::ImageClass::Sampled {
                                kind: naga::ScalarKind::Float,
                                multi: false,
                            },
                    },
                ) => ResourceKind::SampledImage,
                _ => ResourceKind::Other,
            };
            Some(ResourceBinding {
                group: binding.group,
                binding: binding.binding,
                name: var.name.clone().unwrap_or_default(),
                kind,
            })
        })
        .collect()
}

/// The `(group, binding)` of each global image that an `ImageStore` of any
/// function of `module` writes.
fn stored_images(module: &naga::Module) -> Vec<(u32, u32)> {
    fn visit(
        block: &naga::Block,
        function: &naga::Function,
        module: &naga::Module,
        out: &mut Vec<(u32, u32)>,
    ) {
        for statement in block.iter() {
            match statement {
                naga::Statement::ImageStore { image, .. } => {
                    if let naga::Expression::GlobalVariable(var) = function.expressions[*image] {
                        if let Some(at) = &module.global_variables[var].binding {
                            if !out.contains(&(at.group, at.binding)) {
                                out.push((at.group, at.binding));
                            }
                        }
                    }
                }
                naga::Statement::Block(inner) => visit(inner, function, module, out),
                naga::Statement::If { accept, reject, .. } => {
                    visit(accept, function, module, out);
                    visit(reject, function, module, out);
                }
                naga::Statement::Switch { cases, .. } => {
                    for case in cases {
                        visit(&case.body, function, module, out);
                    }
                }
                naga::Statement::Loop {
                    body, continuing, ..
                } => {
                    visit(body, function, module, out);
                    visit(continuing, function, module, out);
                }
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    let functions = module
        .functions
        .iter()
        .map(|(_, f)| f)
        .chain(module.entry_points.iter().map(|e| &e.function));
    for function in functions {
        visit(&function.body, function, module, &mut out);
    }
    out
}

impl Compiled {
    /// The SPIR-V words: naga's output for a validated module.
    pub fn words(&self) -> &[u32] {
        &self.words
    }
}

struct Joined {
    text: String,
    starts: Vec<usize>,
}

/// The segments as one WGSL text, each after a `// ---- name ----` line:
/// what naga parses, what `check --emit-wgsl` prints, and the source that
/// SPIR-V debug info quotes, so that their line numbers agree.
fn join(segments: &[Segment]) -> Joined {
    let mut text = String::new();
    let mut starts = Vec::new();
    for segment in segments {
        text.push_str(&format!("// ---- {} ----\n", segment.name));
        starts.push(text.len());
        text.push_str(&segment.text);
        if !segment.text.ends_with('\n') {
            text.push('\n');
        }
    }
    Joined { text, starts }
}

fn locate(
    segments: &[Segment],
    joined: &Joined,
    offset: Option<usize>,
    message: String,
) -> ShaderError {
    let Some(offset) = offset else {
        let file = segments.last().map_or("", |s| s.name.as_str());
        return ShaderError::in_file(file, message);
    };
    let index = joined
        .starts
        .iter()
        .rposition(|start| *start <= offset)
        .unwrap_or(0);
    let segment = &segments[index];
    let local = (offset - joined.starts[index]).min(segment.text.len());
    let before = &segment.text[..local];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    let source_line = segment.text[line_start..]
        .lines()
        .next()
        .unwrap_or_default()
        .to_owned();
    ShaderError {
        file: segment.name.clone(),
        line,
        column,
        message,
        source_line,
    }
}

/// The one WGSL text `segments` compile as (see `join`).
pub fn source(segments: &[Segment]) -> String {
    join(segments).text
}

/// A diagnostic at byte `offset` of `segments` joined as `validate` joins
/// them (a span of the module it returned), located in its segment.
pub fn error_at(segments: &[Segment], offset: usize, message: String) -> ShaderError {
    locate(segments, &join(segments), Some(offset), message)
}

/// Every name `module` declares at module scope (functions, entry points,
/// structs, constants, overrides and variables), with the byte offset of
/// its declaration where naga keeps one.
pub fn global_names(module: &naga::Module) -> Vec<(String, Option<usize>)> {
    let start = |span: naga::Span| span.to_range().map(|r| r.start);
    let mut names = Vec::new();
    for (handle, f) in module.functions.iter() {
        names.extend(
            f.name
                .clone()
                .map(|n| (n, start(module.functions.get_span(handle)))),
        );
    }
    names.extend(module.entry_points.iter().map(|e| (e.name.clone(), None)));
    for (handle, t) in module.types.iter() {
        names.extend(
            t.name
                .clone()
                .map(|n| (n, start(module.types.get_span(handle)))),
        );
    }
    for (handle, c) in module.constants.iter() {
        names.extend(
            c.name
                .clone()
                .map(|n| (n, start(module.constants.get_span(handle)))),
        );
    }
    for (handle, o) in module.overrides.iter() {
        names.extend(
            o.name
                .clone()
                .map(|n| (n, start(module.overrides.get_span(handle)))),
        );
    }
    for (handle, v) in module.global_variables.iter() {
        names.extend(
            v.name
                .clone()
                .map(|n| (n, start(module.global_variables.get_span(handle)))),
        );
    }
    names
}

/// `error` and each error under it, joined by `: ` (naga's validation
/// errors say what is wrong only in their sources).
pub(crate) fn with_sources(error: &dyn std::error::Error) -> String {
    let mut message = error.to_string();
    let mut source = error;
    while let Some(inner) = source.source() {
        message.push_str(": ");
        message.push_str(&inner.to_string());
        source = inner;
    }
    message
}

/// Whether `segments` joined parse as WGSL (validation aside).
pub fn parses(segments: &[Segment]) -> bool {
    naga::front::wgsl::parse_str(&join(segments).text).is_ok()
}

/// Parses and validates `segments` as one module, without writing SPIR-V.
pub fn validate(
    segments: &[Segment],
) -> Result<(naga::Module, naga::valid::ModuleInfo), ShaderError> {
    let joined = join(segments);
    let module = naga::front::wgsl::parse_str(&joined.text).map_err(|err| {
        let offset = err
            .labels()
            .next()
            .map(|(span, _)| span.to_range().unwrap_or_default().start);
        locate(segments, &joined, offset, err.message().to_owned())
    })?;
    // Material maps are an array of sampled images (indexed by constants).
    let mut validator = Validator::new(
        ValidationFlags::all(),
        Capabilities::IMMEDIATES | Capabilities::TEXTURE_AND_SAMPLER_BINDING_ARRAY,
    );
    let info = validator.validate(&module).map_err(|err| {
        // The spans go from the outside in (the function, then the
        // expression in it): the last is where the error is.
        let range = err.spans().filter_map(|(span, _)| span.to_range()).last();
        let quoted = range
            .clone()
            .and_then(|r| joined.text.get(r))
            .filter(|text| !text.contains('\n') && text.chars().count() <= 60)
            .map_or_else(String::new, |text| format!("`{text}`: "));
        let message = readable(&with_sources(err.as_inner()));
        let message = match message
            .strip_prefix("in fn ")
            .and_then(|rest| rest.split_once(": "))
        {
            Some((function, rest)) => format!("in fn {function}: {quoted}{rest}"),
            None => format!("{quoted}{message}"),
        };
        locate(segments, &joined, range.map(|r| r.start), message)
    })?;
    Ok((module, info))
}

/// naga's validation message as a WGSL writer reads it: without the
/// arena handles (`Function [64] 'f' is invalid: Expression [5] is
/// invalid: `, `[3] (of type ...)`) and with WGSL's names for naga's
/// types (`Vector { size: Bi, scalar: Scalar { kind: Float, width: 4 } }`
/// is `vec2<f32>`).
fn readable(message: &str) -> String {
    let mut text = message.to_owned();
    for (ir, wgsl) in [
        ("Scalar { kind: Float, width: 4 }", "f32"),
        ("Scalar { kind: Float, width: 2 }", "f16"),
        ("Scalar { kind: Float, width: 8 }", "f64"),
        ("Scalar { kind: Sint, width: 4 }", "i32"),
        ("Scalar { kind: Uint, width: 4 }", "u32"),
        ("Scalar { kind: Bool, width: 1 }", "bool"),
        (
            "Scalar { kind: AbstractFloat, width: 8 }",
            "an abstract float",
        ),
        ("Scalar { kind: AbstractInt, width: 8 }", "an abstract int"),
    ] {
        text = text.replace(ir, wgsl);
    }
    for scalar in ["f32", "f16", "f64", "i32", "u32", "bool"] {
        text = text.replace(&format!("Scalar({scalar})"), scalar);
        for (size, n) in [("Bi", 2), ("Tri", 3), ("Quad", 4)] {
            text = text.replace(
                &format!("Vector {{ size: {size}, scalar: {scalar} }}"),
                &format!("vec{n}<{scalar}>"),
            );
        }
    }
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(at) = rest.find('[') {
        let (before, after) = rest.split_at(at);
        let digits = after[1..].chars().take_while(char::is_ascii_digit).count();
        let handle = digits > 0 && after[1 + digits..].starts_with(']');
        if !handle {
            out.push_str(before);
            out.push('[');
            rest = &after[1..];
            continue;
        }
        let tail = &after[2 + digits..];
        // `Expression [5] is invalid: ` and `Function [64] 'f' is invalid: `
        // say where, which the position says better.
        let kind = ["Function ", "Expression "]
            .into_iter()
            .find(|kind| before.ends_with(kind));
        if let Some((kind, (name, more))) = kind.zip(
            tail.split_once(" is invalid: ")
                .filter(|(name, _)| !name.contains(':')),
        ) {
            out.push_str(&before[..before.len() - kind.len()]);
            if kind == "Function " {
                let name = name.trim().trim_matches('\'');
                out.push_str(&format!("in fn {name}: "));
            }
            rest = more;
            continue;
        }
        out.push_str(before);
        // `[3] (of type T)` is T.
        match tail
            .strip_prefix(" (of type ")
            .and_then(|t| t.split_once(')'))
        {
            Some((ty, more)) if !ty.contains('(') => {
                out.push_str(ty);
                rest = more;
            }
            _ => {
                out.push_str(&after[..2 + digits]);
                rest = tail;
            }
        }
    }
    out.push_str(rest);
    out
}

/// What SPIR-V to write besides the code.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct CompileOptions {
    /// Names (OpName) and source lines (OpLine into an OpSource quoting the
    /// joined WGSL under this file name), for `spirv-dis`, RenderDoc and
    /// validation messages; `None` writes neither.
    pub debug_info: Option<String>,
}

/// Compiles `segments` (which must hold exactly one compute entry point) to
/// SPIR-V 1.3 for Vulkan 1.1, with every writer option set explicitly.
pub fn compile(segments: &[Segment]) -> Result<Compiled, ShaderError> {
    compile_with(segments, &CompileOptions::default())
}

/// [`compile`], with debug info where `options` asks for it.
pub fn compile_with(
    segments: &[Segment],
    options: &CompileOptions,
) -> Result<Compiled, ShaderError> {
    let (module, info) = validate(segments)?;
    let file = segments.last().map(|s| s.name.clone()).unwrap_or_default();
    let fail = |message: String| ShaderError::in_file(&file, message);
    let mut compiled = reflect(&module, &file)?;
    let (module, info) = naga::back::pipeline_constants::process_overrides(
        &module,
        &info,
        Some((naga::ShaderStage::Compute, &compiled.entry_point)),
        &naga::back::PipelineConstants::default(),
    )
    .map_err(|err| fail(format!("baking overrides: {err}")))?;

    // Descriptor set = WGSL group and binding = WGSL binding, stated per
    // resource so that a binding the map does not know is an error, not a guess.
    let binding_map: spv::BindingMap = module
        .global_variables
        .iter()
        .filter_map(|(_, var)| var.binding)
        .map(|binding| {
            let info = spv::BindingInfo {
                descriptor_set: binding.group,
                binding: binding.binding,
                binding_array_size: None,
                external_texture: false,
            };
            (binding, info)
        })
        .collect();
    let source = options.debug_info.as_ref().map(|_| join(segments).text);
    let debug_info =
        options
            .debug_info
            .as_deref()
            .zip(source.as_deref())
            .map(|(file_name, source_code)| spv::DebugInfo {
                source_code,
                file_name,
                // WGSL's own value (10) is newer than the spirv-val and
                // spirv-dis of Debian 12 (SPIRV-Tools 2023.1), which reject it.
                language: spv::SourceLanguage::Unknown,
            });
    let flags = if debug_info.is_some() {
        spv::WriterFlags::DEBUG
    } else {
        spv::WriterFlags::empty()
    };
    let options = spv::Options {
        lang_version: (1, 3),
        flags,
        fake_missing_bindings: false,
        binding_map,
        capabilities: None,
        bounds_check_policies: naga::proc::BoundsCheckPolicies {
            index: naga::proc::BoundsCheckPolicy::ReadZeroSkipWrite,
            buffer: naga::proc::BoundsCheckPolicy::ReadZeroSkipWrite,
            image_load: naga::proc::BoundsCheckPolicy::ReadZeroSkipWrite,
            binding_array: naga::proc::BoundsCheckPolicy::ReadZeroSkipWrite,
        },
        zero_initialize_workgroup_memory: spv::ZeroInitializeWorkgroupMemoryMode::Polyfill,
        force_loop_bounding: true,
        ray_query_initialization_tracking: false,
        trace_ray_argument_validation: false,
        use_storage_input_output_16: false,
        debug_info,
        task_dispatch_limits: None,
        mesh_shader_primitive_indices_clamp: false,
        emit_int_div_checks: true,
    };
    let pipeline_options = spv::PipelineOptions {
        shader_stage: naga::ShaderStage::Compute,
        entry_point: compiled.entry_point.clone(),
    };
    compiled.words = spv::write_vec(&module, &info, &options, Some(&pipeline_options))
        .map_err(|err| fail(format!("SPIR-V output: {err}")))?;
    Ok(compiled)
}

/// A `Compiled` of `words`, SPIR-V that naga parsed into `module` and
/// validated, reflected from that module: the driver gets the words as they
/// are, and the host's checks see what they declare.
pub fn from_validated_spirv(
    words: Vec<u32>,
    module: &naga::Module,
    file: &str,
) -> Result<Compiled, ShaderError> {
    Ok(Compiled {
        words,
        ..reflect(module, file)?
    })
}

/// What the host needs to know of a validated `module` (from `file`):
/// its one compute entry point, named constants, resources and push-constant
/// block; `words` is left empty for the caller.
fn reflect(module: &naga::Module, file: &str) -> Result<Compiled, ShaderError> {
    let fail = |message: String| ShaderError::in_file(file, message);
    let [entry] = module.entry_points.as_slice() else {
        return Err(fail("expected exactly one entry point".into()));
    };
    if entry.stage != naga::ShaderStage::Compute {
        return Err(fail("the entry point must be a compute shader".into()));
    }
    let constants = module
        .constants
        .iter()
        .filter_map(|(_, constant)| {
            let name = constant.name.clone()?;
            match module.global_expressions[constant.init] {
                naga::Expression::Literal(naga::Literal::U32(value)) => Some((name, value)),
                _ => None,
            }
        })
        .collect();
    let mut layouter = naga::proc::Layouter::default();
    layouter
        .update(module.to_ctx())
        .map_err(|err| fail(format!("layout: {err}")))?;
    let immediates: Vec<_> = module
        .global_variables
        .iter()
        .filter(|(_, var)| var.space == naga::AddressSpace::Immediate)
        .map(|(_, var)| var.ty)
        .collect();
    let (immediate_size, immediate_members) = match immediates.as_slice() {
        [] => (0, Vec::new()),
        [ty] => {
            // SPIR-V needs a Block-decorated struct, so naga's writer wraps
            // a block in a struct of one member, and its reader sees that.
            let mut block = *ty;
            while let naga::TypeInner::Struct { members, .. } = &module.types[block].inner {
                match members.as_slice() {
                    [only]
                        if only.offset == 0
                            && matches!(
                                module.types[only.ty].inner,
                                naga::TypeInner::Struct { .. }
                            ) =>
                    {
                        block = only.ty;
                    }
                    _ => break,
                }
            }
            let members = match &module.types[block].inner {
                naga::TypeInner::Struct { members, .. } => members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect(),
                _ => Vec::new(),
            };
            (layouter[*ty].size, members)
        }
        _ => return Err(fail("expected at most one var<immediate>".into())),
    };
    Ok(Compiled {
        words: Vec::new(),
        entry_point: entry.name.clone(),
        workgroup_size: entry.workgroup_size,
        immediate_size,
        immediate_members,
        constants,
        bindings: resource_bindings(module),
        stored_images: stored_images(module),
    })
}
