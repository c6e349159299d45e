//! The files a scene names beside itself (user WGSL, the environment,
//! material maps, height images), resolved in the scene's folder, read
//! within their bounds and decoded, each error pointing at its key.

use super::*;

/// The folder a scene's files (WGSL, images) are relative to, and with
/// `--confine` the folder they must resolve inside, after symbolic links:
/// a scene received from someone else (a farm's submitted scenes) must not
/// read other files of the machine into the render it sends back.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SceneFolder {
    base: PathBuf,
    /// The base folder made canonical, with `--confine`.
    confined_to: Option<PathBuf>,
}

impl SceneFolder {
    /// Files relative to `base`, read wherever they lead.
    pub(super) fn anywhere(base: &Path) -> Self {
        Self {
            base: base.to_owned(),
            confined_to: None,
        }
    }

    /// Files relative to `base`, which they must resolve inside.
    pub(super) fn confined(base: &Path) -> std::io::Result<Self> {
        let folder = if base.as_os_str().is_empty() {
            Path::new(".")
        } else {
            base
        };
        Ok(Self {
            base: base.to_owned(),
            confined_to: Some(std::fs::canonicalize(folder)?),
        })
    }

    /// The file a scene names as `named`: the path as messages show it,
    /// and the path to read. Under `--confine` an absolute path or a `..`
    /// that leaves the folder is refused before anything is looked up, and
    /// the rest are read through their canonical path, which must lie in
    /// the folder; the error says why, for a message about the key.
    pub(super) fn resolve(&self, named: &Path) -> (String, Result<PathBuf, String>) {
        let joined = self.base.join(named);
        let name = joined.display().to_string();
        let Some(root) = &self.confined_to else {
            return (name, Ok(joined));
        };
        let outside = || {
            format!(
                "--confine: it is outside the scene's folder {}, the only folder a confined scene may read",
                root.display()
            )
        };
        if leaves_its_folder(named) {
            return (name, Err(outside()));
        }
        let read = match std::fs::canonicalize(&joined) {
            Ok(real) if real.starts_with(root) => Ok(real),
            Ok(_) => Err(format!("{} (through a symbolic link)", outside())),
            Err(err) => Err(err.to_string()),
        };
        (name, read)
    }
}

/// Whether the relative path `named`, taken as written, is absolute or
/// climbs out of the folder it is relative to with `..`.
pub(super) fn leaves_its_folder(named: &Path) -> bool {
    let mut depth = 0usize;
    for component in named.components() {
        match component {
            std::path::Component::Normal(_) => depth += 1,
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => match depth.checked_sub(1) {
                Some(up) => depth = up,
                None => return true,
            },
            std::path::Component::RootDir | std::path::Component::Prefix(_) => return true,
        }
    }
    false
}

/// Reads every WGSL file the tree names, checks each on its own (so naga's
/// diagnostics point into the user's file) and that it defines the function
/// the node calls, as `fn NAME(p: vec3<f32>) -> f32`. Returns the files, each
/// once, and the functions they define.
pub(super) fn load_user_code(
    root: &Node,
    root_path: &[String],
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<(Vec<UserSource>, Vec<String>), SceneError> {
    let mut wgsl_nodes = Vec::new();
    collect_nodes(root, root_path.to_vec(), &mut wgsl_nodes, &|node| {
        matches!(node, Node::Serde(SerdeNode::Wgsl { .. }))
    });
    if wgsl_nodes.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    let library: Vec<String> = shader::validate(&shader::library())
        .map(|(module, _)| {
            shader::global_names(&module)
                .into_iter()
                .map(|(name, _)| name)
                .collect()
        })
        .unwrap_or_default();
    let mut sources: Vec<UserSource> = Vec::new();
    // Every user function, and whether it has the signature of a distance.
    let mut functions: Vec<(String, bool)> = Vec::new();
    for (path, node) in wgsl_nodes {
        let Node::Serde(SerdeNode::Wgsl { file, function, .. }) = node else {
            continue;
        };
        let (name, resolved) = base.resolve(Path::new(file));
        let key = |k: &str| {
            let mut key = path.clone();
            key.push(k.to_owned());
            key
        };
        if !sources.iter().any(|s| s.name == name) {
            let text = resolved
                .and_then(|resolved| {
                    crate::input::read_bounded_text(&resolved, MAX_WGSL_BYTES)
                        .map_err(|err| err.to_string())
                })
                .map_err(|err| doc.error(&key("file"), format!("cannot read {name}: {err}")))?;
            let mut segments = shader::library();
            segments.push(Segment {
                name: name.clone(),
                text: text.clone(),
            });
            let (module, _) = shader::validate(&segments).map_err(|err| {
                // A file that is not WGSL may be any file of the machine:
                // where its parse stops at a token it cannot take ("...,
                // found X"), the error points at the line and column but
                // quotes none of its text. Errors about the names of a
                // file that parses as far as declarations (a redefinition,
                // a recursion) keep the names.
                let unexpected = err.message.contains(", found ");
                let message = if err.file == name && unexpected && !shader::parses(&segments) {
                    without_quotes_of(&err.message, &err.source_line)
                } else {
                    err.message.clone()
                };
                SceneError {
                    source_name: err.file.clone(),
                    line: (err.line > 0).then_some(err.line),
                    column: (err.line > 0).then_some(err.column),
                    key: None,
                    message,
                }
            })?;
            check_user_module(&module, &segments, &library)?;
            for (_, f) in module.functions.iter() {
                let Some(fname) = &f.name else { continue };
                if library.contains(fname) {
                    continue;
                }
                let takes_point = f.arguments.len() == 1
                    && matches!(
                        module.types[f.arguments[0].ty].inner,
                        naga::TypeInner::Vector {
                            size: naga::VectorSize::Tri,
                            scalar: naga::Scalar::F32
                        }
                    );
                let returns_distance = f.result.as_ref().is_some_and(|r| {
                    matches!(
                        module.types[r.ty].inner,
                        naga::TypeInner::Scalar(naga::Scalar::F32)
                    )
                });
                functions.push((fname.clone(), takes_point && returns_distance));
            }
            sources.push(UserSource {
                name: name.clone(),
                text,
            });
        }
        match functions.iter().find(|(f, _)| f == function) {
            Some((_, true)) => {}
            Some((_, false)) => {
                return Err(doc.error(
                    &key("function"),
                    format!("{function} in {name} must have the signature fn {function}(p: vec3<f32>) -> f32"),
                ))
            }
            None => {
                return Err(doc.error(
                    &key("function"),
                    format!("{name} defines no function {function}"),
                ))
            }
        }
    }
    let distances = functions
        .into_iter()
        .filter_map(|(f, is_distance)| is_distance.then_some(f))
        .collect();
    Ok((sources, distances))
}

/// `message` with every fragment it quotes (in "", '' or ``) that is text
/// of `line` replaced by an ellipsis.
pub(super) fn without_quotes_of(message: &str, line: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(start) = rest.find(['"', '\'', '`']) {
        let quote = rest[start..].chars().next().expect("a quote was found");
        let after = &rest[start + 1..];
        let Some(length) = after.find(quote) else {
            break;
        };
        let quoted = &after[..length];
        let unescaped = quoted.replace("\\\"", "\"").replace("\\\\", "\\");
        out.push_str(&rest[..start]);
        if !quoted.is_empty() && (line.contains(quoted) || line.contains(unescaped.as_str())) {
            out.push('…');
        } else {
            out.push_str(&rest[start..start + 1 + length + 1]);
        }
        rest = &after[length + 1..];
    }
    out.push_str(rest);
    out
}

/// A user file is compiled into the kernel's module, so it must leave the
/// kernel's names, bindings and entry point alone: it may declare functions,
/// types, constants, overrides and `var<private>` globals of its own. (A
/// `var<workgroup>` would also be shared between pixels, and lavapipe takes
/// many minutes to compile a large one.)
pub(super) fn check_user_module(
    module: &naga::Module,
    segments: &[Segment],
    library: &[String],
) -> Result<(), SceneError> {
    let fail = |offset: Option<usize>, message: String| {
        let err = match offset {
            Some(offset) => shader::error_at(segments, offset, message),
            None => shader::ShaderError {
                file: segments.last().map(|s| s.name.clone()).unwrap_or_default(),
                line: 0,
                column: 0,
                message,
                source_line: String::new(),
            },
        };
        SceneError {
            source_name: err.file,
            line: (err.line > 0).then_some(err.line),
            column: (err.line > 0).then_some(err.column),
            key: None,
            message: err.message,
        }
    };
    if let Some(entry) = module.entry_points.first() {
        return Err(fail(
            None,
            format!(
                "declares the entry point {}; the kernel has its own, and a user file may only define functions for it to call",
                entry.name
            ),
        ));
    }
    for (handle, var) in module.global_variables.iter() {
        if var.space != naga::AddressSpace::Private {
            let name = var.name.clone().unwrap_or_default();
            let offset = module.global_variables.get_span(handle).to_range();
            let kind = match var.space {
                naga::AddressSpace::Uniform => "a var<uniform>".to_owned(),
                naga::AddressSpace::Storage { .. } => "a var<storage>".to_owned(),
                naga::AddressSpace::Handle => "a texture or sampler".to_owned(),
                naga::AddressSpace::WorkGroup => "a var<workgroup>".to_owned(),
                naga::AddressSpace::Immediate => "a var<immediate>".to_owned(),
                other => format!("a {other:?} variable"),
            };
            return Err(fail(
                offset.map(|r| r.start),
                format!(
                    "`{name}` is {kind}; a user file may only declare var<private> globals (the kernel owns every binding and the workgroup memory)"
                ),
            ));
        }
    }
    for (name, offset) in shader::global_names(module) {
        if library.contains(&name) {
            continue;
        }
        let generated = ["scene_", "SCENE_", "FEATURE_"]
            .iter()
            .any(|prefix| name.starts_with(prefix));
        if generated || kernel::TRACE_KERNEL_NAMES.contains(&name.as_str()) {
            return Err(fail(
                offset,
                format!(
                    "`{name}` is a name the kernel declares (shaders/trace.wgsl, or the generated scene_*, SCENE_* and FEATURE_* names); rename it"
                ),
            ));
        }
    }
    Ok(())
}

/// Reads and decodes the environment `shading` names, with its path as
/// resolved and its file's MurmurHash3; an error at `shading.environment`.
pub(super) fn load_environment(
    shading: &Shading,
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<Option<(Arc<Environment>, String, u32)>, SceneError> {
    let Some(image) = &shading.environment else {
        return Ok(None);
    };
    let (name, resolved) = base.resolve(Path::new(image));
    let key = ["shading".to_owned(), "environment".to_owned()];
    let fail = |why: String| doc.error(&key, format!("cannot use the environment {name}: {why}"));
    let bytes =
        crate::input::read_bounded(&resolved.map_err(fail)?, crate::environment::MAX_FILE_BYTES)
            .map_err(|err| fail(err.to_string()))?;
    let environment = Environment::decode(&bytes).map_err(|err| fail(err.to_string()))?;
    let hash = crate::hash::murmur3_32(&bytes, 0);
    Ok(Some((Arc::new(environment), name, hash)))
}

/// An image a material names, decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialMap {
    /// As the material's key writes it.
    pub key: String,
    /// What its 8-bit values stand for: colour for an albedo map, data for
    /// a specular map.
    pub encoding: Encoding,
    /// As written in messages: the path resolved.
    pub name: String,
    /// Its texels.
    pub texture: Arc<Texture>,
}

/// Reads and decodes every image the materials name, each once per
/// encoding (an albedo map is colour, a specular map data), with its
/// file's MurmurHash3 (for `sceneHash`), at most [`texture::MAX_MAPS`]; an
/// image that cannot be read, decoded or used is an error at the
/// material's `albedo_map` or `specular_map` key.
pub(super) fn load_material_maps(
    materials: &std::collections::BTreeMap<String, Material>,
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<Vec<(MaterialMap, u32)>, SceneError> {
    let mut maps: Vec<(MaterialMap, u32)> = Vec::new();
    let named = materials.iter().flat_map(|(material, settings)| {
        [
            (
                material,
                "albedo_map",
                &settings.albedo_map,
                Encoding::Colour,
            ),
            (
                material,
                "specular_map",
                &settings.specular_map,
                Encoding::Data,
            ),
        ]
    });
    for (material, field, image, encoding) in named {
        let Some(image) = image else {
            continue;
        };
        if maps
            .iter()
            .any(|(loaded, _)| loaded.key == *image && loaded.encoding == encoding)
        {
            continue;
        }
        let (name, resolved) = base.resolve(Path::new(image));
        let key = ["materials".to_owned(), material.clone(), field.to_owned()];
        let fail =
            |why: String| doc.error(&key, format!("cannot use the material map {name}: {why}"));
        if maps.len() == texture::MAX_MAPS {
            return Err(fail(format!(
                "a scene may name at most {} material maps",
                texture::MAX_MAPS
            )));
        }
        let bytes = crate::input::read_bounded(&resolved.map_err(fail)?, texture::MAX_FILE_BYTES)
            .map_err(|err| fail(err.to_string()))?;
        let decoded = Texture::decode(&bytes, encoding).map_err(|err| fail(err.to_string()))?;
        maps.push((
            MaterialMap {
                key: image.clone(),
                encoding,
                name,
                texture: Arc::new(decoded),
            },
            crate::cryptomatte::murmur3_32(&bytes, 0),
        ));
    }
    Ok(maps)
}

/// Reads and decodes every height image the tree names, each once, with
/// its file's MurmurHash3 (for `sceneHash`). An image that cannot be read,
/// decoded or used is an error at the node's `image` key.
pub(super) fn load_height_images(
    root: &Node,
    root_path: &[String],
    doc: &Document<'_>,
    base: &SceneFolder,
) -> Result<Vec<(HeightImage, u32)>, SceneError> {
    let mut nodes = Vec::new();
    collect_nodes(root, root_path.to_vec(), &mut nodes, &|node| {
        matches!(node, Node::Serde(SerdeNode::Heightfield { .. }))
    });
    let mut images: Vec<(HeightImage, u32)> = Vec::new();
    for (path, node) in nodes {
        let Node::Serde(SerdeNode::Heightfield { image, .. }) = node else {
            continue;
        };
        if images.iter().any(|(loaded, _)| loaded.key == *image) {
            continue;
        }
        let (name, resolved) = base.resolve(Path::new(image));
        let mut key = path.clone();
        key.push("image".to_owned());
        let fail =
            |why: String| doc.error(&key, format!("cannot use the height image {name}: {why}"));
        let bytes =
            crate::input::read_bounded(&resolved.map_err(fail)?, heightfield::MAX_FILE_BYTES)
                .map_err(|err| fail(err.to_string()))?;
        let map = HeightMap::decode(&bytes).map_err(|err| fail(err.to_string()))?;
        images.push((
            HeightImage {
                key: image.clone(),
                name,
                map: Arc::new(map),
            },
            crate::hash::murmur3_32(&bytes, 0),
        ));
    }
    Ok(images)
}

pub(super) fn collect_nodes<'a>(
    node: &'a Node,
    path: Vec<String>,
    out: &mut Vec<(Vec<String>, &'a Node)>,
    wanted: &dyn Fn(&Node) -> bool,
) {
    if wanted(node) {
        out.push((path.clone(), node));
    }
    for (key, child) in node.children() {
        let mut child_path = path.clone();
        child_path.extend(key);
        collect_nodes(child, child_path, out, wanted);
    }
}
