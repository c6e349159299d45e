//! The scene file: a versioned TOML (or JSON) document — render settings,
//! camera, shading, output and an object tree — read into typed structs, then
//! validated and compiled into a `Scene` whose every number is known to be
//! usable. Errors carry the file, line, column and key, and suggest the
//! nearest valid name for a misspelt one, because scene files are written by
//! hand.

pub mod animate;
mod blame;
mod camera;
mod load;
mod locate;
mod materials;
mod object_grid;
pub mod overrides;
pub use object_grid::object_grid;
mod projection;
mod schema;
mod tracer;
mod validate;

pub use camera::*;
use load::*;
pub use materials::*;
pub use schema::*;
use validate::*;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use crate::sdf::node::Node;
use crate::sdf::node::SerdeNode;
pub use animate::Animation;

use crate::diagnostics::MarchSettings;
use crate::environment::Environment;
use crate::input::Encoding;
use crate::output::OutputSection;
use crate::sdf::check::Check;
use crate::sdf::compile::{self, CompiledScene, HeightImage, UserSource};
use crate::sdf::heightfield::{self, HeightMap};
use crate::sdf::node;
use crate::shader::kernel::{self, camera_header, light_header, material_header, shading_header};
use crate::shader::{self, Segment};
use crate::suggest;
use crate::texture::{self, Texture};

/// The scene-format version this build reads and writes.
pub(crate) const FORMAT_VERSION: u32 = 1;
/// Largest width or height accepted; past the device's image limit
/// (16384 on lavapipe) the image renders through tiles.
pub(crate) const MAX_SIDE: u32 = 65536;
/// Largest pixel count accepted (2 Gpix): renders stream, so memory does
/// not grow with it, but the EXR does.
pub(crate) const MAX_PIXELS: u64 = 1 << 31;
/// Largest scene file read: far more than 4096 parameter slots of nodes
/// need, and a bound on the memory and time a runaway file can take.
pub const MAX_SCENE_BYTES: u64 = 16 << 20;
/// Largest user WGSL file read.
pub(crate) const MAX_WGSL_BYTES: u64 = 1 << 20;
/// Largest step budget accepted; bounds every ray's loop.
pub(crate) const MAX_STEPS_LIMIT: u32 = 100_000;

/// A validated, compiled scene, ready to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Where it was read from, for messages and metadata.
    pub(crate) source: String,
    /// The document, overrides applied and animated values at `time`.
    pub(crate) file: SceneFile,
    pub(crate) compiled: CompiledScene,
    /// Seconds into the animation that `compiled` was evaluated at.
    pub(crate) time: f32,
    origin: Arc<Origin>,
    /// The scene at the times `sample_times` picks, made once and shared by
    /// every frame: what a specialised kernel of an animated scene leaves
    /// unbaked is what differs among them.
    samples: Arc<OnceLock<Vec<Scene>>>,
}

/// What `Scene::at_time` needs to evaluate the file again: its text, for
/// error positions, the folder its WGSL files are relative to, and those
/// files once read and checked (animation changes numbers, never files, so
/// the frames of a sequence need not read and validate them again).
#[derive(Debug, PartialEq)]
struct Origin {
    text: String,
    /// The document as parsed, in one canonical TOML form (see
    /// `canonical_form`): what `content_hash` hashes.
    canonical: String,
    format: Format,
    folder: SceneFolder,
    user_code: OnceLock<(Vec<UserSource>, Vec<String>)>,
    /// The height images the tree names, each with its file's MurmurHash3.
    height_images: OnceLock<Vec<(HeightImage, u32)>>,
    /// The environment, with its path and its file's MurmurHash3.
    environment: OnceLock<Option<(Arc<Environment>, String, u32)>>,
    /// The material maps the materials name, each with its file's
    /// MurmurHash3, in descriptor array order.
    material_maps: OnceLock<Vec<(MaterialMap, u32)>>,
    /// The `--set` overrides applied to the text, as given.
    overrides: Vec<String>,
}

/// One change to a scene's document: a value replaced (or, `None`, removed)
/// by its dotted path, and the name its errors are given.
struct Edit<'k> {
    key: &'k str,
    value: Option<toml::Value>,
    source_name: String,
}

impl From<&Scene> for MarchSettings {
    /// The march settings `scene` renders with, as the diagnostics' advice
    /// names them.
    fn from(scene: &Scene) -> Self {
        let render = &scene.file.render;
        Self {
            max_steps: render.max_steps,
            hit_epsilon: render.hit_epsilon,
            max_distance: render.max_distance,
            step_scale: render.step_scale,
            lipschitz: scene.lipschitz(),
        }
    }
}

/// Why a scene could not be used, with where in which file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct SceneError {
    /// The file the error is in (a scene or WGSL file), or `--set KEY=VALUE`
    /// for an override.
    pub source_name: String,
    /// 1-based line, where known: not for overrides, for values of a JSON
    /// file that parse but fail validation, or for the file as a whole.
    pub line: Option<usize>,
    /// 1-based column on that line, in characters.
    pub column: Option<usize>,
    /// The dotted key path, e.g. `object.child.radius`.
    pub key: Option<String>,
    /// What is wrong, with the nearest valid name for a misspelt one.
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.source_name)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(column) = self.column {
                write!(f, ":{column}")?;
            }
        }
        if let Some(key) = &self.key {
            write!(f, ": {key}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Which files a scene may read (WGSL, images).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SceneFiles {
    /// Any path it names, relative to its folder.
    #[default]
    Anywhere,
    /// Only files that resolve, after symbolic links, inside the scene
    /// file's folder (`--confine`).
    Confined,
}

/// The syntax a scene file is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// TOML, the format's own syntax.
    Toml,
    /// JSON with the same structure (the extension `.json`).
    Json,
}

impl Format {
    /// JSON for a `.json` file, TOML otherwise.
    pub(crate) fn of(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some(ext) if ext.eq_ignore_ascii_case("json") => Format::Json,
            _ => Format::Toml,
        }
    }
}

/// `file` as one canonical TOML text: every value as parsed, defaults
/// written out, keys in the format's order, no comments or layout, so two
/// files that parse alike (TOML or JSON) have one form. `text` where the
/// document cannot be written as TOML.
fn canonical_form(file: &SceneFile, text: &str) -> String {
    toml::to_string(file).unwrap_or_else(|_| text.to_owned())
}

/// The text being read, for turning key paths into positions.
struct Document<'a> {
    text: &'a str,
    format: Format,
    source_name: &'a str,
}

impl Document<'_> {
    fn error(&self, key: &[String], message: impl Into<String>) -> SceneError {
        let (line, column) = match self.format {
            Format::Toml => locate::key_position(self.text, key).unzip(),
            Format::Json => (None, None),
        };
        SceneError {
            source_name: self.source_name.to_owned(),
            line,
            column,
            key: (!key.is_empty()).then(|| key.join(".")),
            message: message.into(),
        }
    }
}

impl Scene {
    /// The name it was read under (its path, or the name given to
    /// [`Scene::parse`]), as errors and file metadata show it.
    pub fn source_name(&self) -> &str {
        &self.source
    }

    /// The scene file's settings and object tree as rendered: every `--set`
    /// override and `with_*` replacement applied, and every `[[animate]]`
    /// value (the `animate` entries themselves kept) at [`Scene::time`].
    pub fn file(&self) -> &SceneFile {
        &self.file
    }

    /// The kernel's view of the scene: the field's IR and generated WGSL,
    /// the parameter slots (headers included) at [`Scene::time`], the
    /// objects and the compiler's Lipschitz bound.
    pub fn compiled(&self) -> &CompiledScene {
        &self.compiled
    }

    /// Seconds into the animation its values were evaluated at (0 for a
    /// scene just loaded; see [`Scene::at_time`]).
    pub fn time(&self) -> f32 {
        self.time
    }

    /// Reads, validates and compiles a scene file (TOML, or JSON for `.json`).
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        Self::load_reading(path, SceneFiles::Anywhere)
    }

    /// As [`Scene::load`], the files the scene names read as `files` says
    /// (`--confine`: only inside the scene file's folder).
    pub fn load_reading(path: &Path, files: SceneFiles) -> Result<Self, SceneError> {
        let source_name = path.display().to_string();
        let bytes =
            crate::input::read_bounded(path, MAX_SCENE_BYTES).map_err(|err| SceneError {
                source_name: source_name.clone(),
                line: None,
                column: None,
                key: None,
                message: format!("cannot read the scene file: {err}"),
            })?;
        let text = String::from_utf8(bytes).map_err(|err| {
            let (line, column) = locate::line_column(
                &String::from_utf8_lossy(err.as_bytes()),
                err.utf8_error().valid_up_to(),
            );
            SceneError {
                source_name: source_name.clone(),
                line: Some(line),
                column: Some(column),
                key: None,
                message: "the scene file is not valid UTF-8".into(),
            }
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let folder = match files {
            SceneFiles::Anywhere => SceneFolder::anywhere(base),
            SceneFiles::Confined => SceneFolder::confined(base).map_err(|err| SceneError {
                source_name: source_name.clone(),
                line: None,
                column: None,
                key: None,
                message: format!(
                    "--confine: cannot resolve the scene's folder {}: {err}",
                    base.display()
                ),
            })?,
        };
        Self::parse_with(&text, &source_name, Format::of(path), folder)
    }

    /// Parses TOML text whose WGSL files, if any, are relative to the
    /// current folder; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, SceneError> {
        Self::parse_in(text, source_name, Format::Toml, Path::new("."))
    }

    /// Parses `text`; WGSL files named in it are relative to `base`.
    pub fn parse_in(
        text: &str,
        source_name: &str,
        format: Format,
        base: &Path,
    ) -> Result<Self, SceneError> {
        Self::parse_with(text, source_name, format, SceneFolder::anywhere(base))
    }

    fn parse_with(
        text: &str,
        source_name: &str,
        format: Format,
        folder: SceneFolder,
    ) -> Result<Self, SceneError> {
        let syntax_error = |line: Option<usize>,
                            column: Option<usize>,
                            key: Option<Vec<String>>,
                            message: &str| {
            let mut message = suggest::with_suggestion(message.trim()).replace('\n', " ");
            let key = key.filter(|k| !k.is_empty()).map(|k| k.join("."));
            if let Some(stripped) = key
                .as_ref()
                .and_then(|k| message.strip_prefix(&format!("{k}: ")))
            {
                message = stripped.to_owned();
            }
            if message.contains("recurs") {
                message.push_str(&format!(
                    "; the document nests too deeply (an object tree may nest at most {} levels)",
                    node::MAX_DEPTH
                ));
            }
            SceneError {
                source_name: source_name.to_owned(),
                line,
                column,
                key,
                message,
            }
        };
        // serde names the variants but not the key of an unknown one.
        let about_variant = |message: &str| message.contains("variant");
        let file: SceneFile = match format {
            Format::Toml => toml::from_str(text).map_err(|err| {
                let at = err.span().map(|span| span.start);
                let mut message = err.message().to_owned();
                if let Some(span) = err.span().filter(|_| message == "duplicate key") {
                    let name = text.get(span).unwrap_or_default().trim();
                    if !name.is_empty() && name.len() <= 64 && !name.contains('\n') {
                        message = format!("duplicate key `{name}`");
                    }
                }
                // Blame needs the text as a tree; where it is not one (a
                // number too large for it), the position names the key.
                let key = match toml::from_str::<toml::Value>(text).ok().and_then(|tree| {
                    blame::blame::<SceneFile, _>(tree, &message, about_variant(&message))
                }) {
                    Some(key) => Some(key).filter(|key| !key.is_empty()),
                    None => at.and_then(|offset| locate::key_at(text, offset)),
                };
                let position = if message.starts_with("unknown field") {
                    locate::key_name_position
                } else {
                    locate::key_position
                };
                let (line, column) = key
                    .as_deref()
                    .and_then(|key| position(text, key))
                    .or_else(|| at.map(|offset| locate::line_column(text, offset)))
                    .unzip();
                syntax_error(line, column, key, &message)
            })?,
            Format::Json => serde_json::from_str(text).map_err(|err| {
                let message = err.to_string();
                // serde_json appends " at line L column C"; the position is shown already.
                let message = message
                    .rsplit_once(" at line ")
                    .map_or(message.as_str(), |(m, _)| m);
                let key = err
                    .is_data()
                    .then(|| serde_json::from_str::<serde_json::Value>(text).ok())
                    .flatten()
                    .and_then(|tree| {
                        blame::blame::<SceneFile, _>(tree, message, about_variant(message))
                    });
                syntax_error(Some(err.line()), Some(err.column()), key, message)
            })?,
        };
        let origin = Arc::new(Origin {
            text: text.to_owned(),
            canonical: canonical_form(&file, text),
            format,
            folder,
            user_code: OnceLock::new(),
            height_images: OnceLock::new(),
            environment: OnceLock::new(),
            material_maps: OnceLock::new(),
            overrides: Vec::new(),
        });
        Self::from_file(file, source_name, origin, 0.0)
    }

    /// The scene `time` seconds into its animation: every `[[animate]]`
    /// value and the orbit camera evaluated then, the rest (resolution
    /// overrides included) as in this scene.
    pub fn at_time(&self, time: f32) -> Result<Self, SceneError> {
        if !time.is_finite() {
            return Err(SceneError {
                source_name: self.source.clone(),
                line: None,
                column: None,
                key: None,
                message: format!("the time must be a finite number of seconds, got {time}"),
            });
        }
        let mut scene = Self::from_file(
            self.file.clone(),
            &self.source,
            Arc::clone(&self.origin),
            time,
        )?;
        scene.samples = Arc::clone(&self.samples);
        Ok(scene)
    }

    /// Replaces values by their dotted paths, as `--set` does: each is typed
    /// and validated exactly as the file's own value would be, and an error
    /// it causes names the override (`--set KEY=VALUE: ...`).
    pub fn with_overrides(self, overrides: &[overrides::Override]) -> Result<Self, SceneError> {
        let edits: Vec<Edit<'_>> = overrides
            .iter()
            .map(|o| Edit {
                key: &o.key,
                value: Some(o.value.clone()),
                source_name: format!("--set {}", o.text),
            })
            .collect();
        let recorded: Vec<String> = overrides.iter().map(|o| o.text.clone()).collect();
        self.edited(&edits, &recorded)
    }

    /// Replaces values by their dotted paths, as a flag does
    /// (`("render.width", 160.into())` is `--width 160`): each is typed and
    /// validated exactly as the file's own value would be, and an error it
    /// causes has its key and no line of the file. Unlike `--set`, they are
    /// not recorded among the scene's overrides.
    pub fn with_values(self, values: &[(&str, toml::Value)]) -> Result<Self, SceneError> {
        let edits: Vec<Edit<'_>> = values
            .iter()
            .map(|(key, value)| Edit {
                key,
                value: Some(value.clone()),
                source_name: self.source.clone(),
            })
            .collect();
        self.edited(&edits, &[])
    }

    /// Removes values by their dotted paths, so that they take their
    /// defaults as if the file did not name them (`output.deep`: no deep
    /// output); a key the scene does not hold is left as it is.
    pub fn without_values(self, keys: &[&str]) -> Result<Self, SceneError> {
        let edits: Vec<Edit<'_>> = keys
            .iter()
            .map(|key| Edit {
                key,
                value: None,
                source_name: self.source.clone(),
            })
            .collect();
        self.edited(&edits, &[])
    }

    /// The scene with `edits` made to its document, typed, validated and
    /// compiled again; `recorded` joins its overrides.
    fn edited(self, edits: &[Edit<'_>], recorded: &[String]) -> Result<Self, SceneError> {
        if edits.is_empty() {
            return Ok(self);
        }
        let named = |edit: &Edit<'_>, message: String| SceneError {
            source_name: edit.source_name.clone(),
            line: None,
            column: None,
            key: Some(edit.key.to_owned()),
            message,
        };
        let written_out = self.file.lights_written_out(edits.iter().map(|e| e.key));
        let mut document = toml::Value::try_from(&written_out).map_err(|err| SceneError {
            source_name: self.source.clone(),
            line: None,
            column: None,
            key: None,
            message: format!("the scene cannot be edited by --set: {err}"),
        })?;
        let mut file = self.file.clone();
        for edit in edits {
            match &edit.value {
                Some(value) => overrides::apply(&mut document, edit.key, value.clone()),
                None => overrides::remove(&mut document, edit.key),
            }
            .map_err(|m| named(edit, m))?;
            file = document
                .clone()
                .try_into()
                .map_err(|err: toml::de::Error| {
                    named(edit, suggest::with_suggestion(err.message().trim()))
                })?;
        }
        // Values outside the tree, the shading and the materials name no
        // file: what was loaded for the scene still holds.
        fn section<'k>(edit: &Edit<'k>) -> &'k str {
            edit.key.split('.').next().unwrap_or_default()
        }
        let same_files = edits
            .iter()
            .all(|edit| matches!(section(edit), "render" | "output" | "camera"));
        fn kept<T: Clone>(lock: &OnceLock<T>, same_files: bool) -> OnceLock<T> {
            if same_files {
                lock.clone()
            } else {
                OnceLock::new()
            }
        }
        let origin = Arc::new(Origin {
            text: self.origin.text.clone(),
            canonical: self.origin.canonical.clone(),
            format: self.origin.format,
            folder: self.origin.folder.clone(),
            user_code: kept(&self.origin.user_code, same_files),
            height_images: kept(&self.origin.height_images, same_files),
            environment: kept(&self.origin.environment, same_files),
            material_maps: kept(&self.origin.material_maps, same_files),
            overrides: [self.origin.overrides.as_slice(), recorded].concat(),
        });
        let mut scene = Self::from_file(file, &self.source, origin, self.time).map_err(|err| {
            let culprit = err.key.as_deref().and_then(|key| {
                edits
                    .iter()
                    .rev()
                    .find(|edit| overrides::concerns(edit.key, key))
            });
            match culprit {
                Some(edit) => SceneError {
                    source_name: edit.source_name.clone(),
                    line: None,
                    column: None,
                    ..err
                },
                None => err,
            }
        })?;
        // The output's settings leave every parameter slot as it was.
        if edits.iter().all(|edit| section(edit) == "output") {
            scene.samples = Arc::clone(&self.samples);
        }
        Ok(scene)
    }

    /// The `--set` overrides this scene was made with, as given.
    pub(crate) fn overrides(&self) -> &[String] {
        &self.origin.overrides
    }

    /// Validates and compiles `file` with its animations evaluated at `time`.
    fn from_file(
        file: SceneFile,
        source_name: &str,
        origin: Arc<Origin>,
        time: f32,
    ) -> Result<Self, SceneError> {
        let doc = Document {
            text: &origin.text,
            format: origin.format,
            source_name,
        };
        let invalid = |err: InvalidValue| doc.error(&err.key, err.message);
        if file.version != FORMAT_VERSION {
            return Err(invalid(InvalidValue::at(
                &["version"],
                format!(
                    "scene format version {} is not supported; this vkmarch reads version {FORMAT_VERSION}",
                    file.version
                ),
            )));
        }
        if file.animate.is_empty() {
            return Self::compile_file(file, &doc, &origin, time);
        }
        // JSON, which the animation works on, has no NaN or infinity: such a
        // value would turn into null and be blamed on the animation. (The
        // keyframes themselves are checked by animate::check.)
        if let Some(key) = toml::Value::try_from(&file).ok().and_then(|mut tree| {
            if let Some(table) = tree.as_table_mut() {
                table.remove("animate");
            }
            first_non_finite(&tree, &mut Vec::new())
        }) {
            return Err(doc.error(
                &key,
                "must be a finite number (nan and inf are refused in a scene with [[animate]])",
            ));
        }
        let not_serializable =
            |err: serde_json::Error| doc.error(&["animate".into()], err.to_string());
        let written_out = file.lights_written_out(file.animate.iter().map(|a| a.path.as_str()));
        let mut document = serde_json::to_value(&written_out).map_err(not_serializable)?;
        animate::check(&file.animate, &document).map_err(invalid)?;
        animate::apply(&file.animate, &mut document, time);
        let animated = serde_json::from_value(document).map_err(not_serializable)?;
        Self::compile_file(animated, &doc, &origin, time).map_err(|err| {
            let Some(key) = err.key.clone() else {
                return err;
            };
            let mut culprits = animate::responsible(&file.animate, &key);
            if culprits.is_empty() {
                // No entry animates the key: if the file's own values fail
                // the same way (a bad value, an override's), the animation
                // has nothing to do with it.
                let still = Self::compile_file(file.clone(), &doc, &origin, time);
                if still.is_err_and(|still| still.key.as_ref() == Some(&key)) {
                    return err;
                }
                // A value made invalid by another one (a camera position
                // reaching its target): the entries animating its section,
                // or any entry where none does.
                let section = key.split('.').next().unwrap_or_default();
                culprits = animate::responsible(&file.animate, section);
                if culprits.is_empty() {
                    culprits = (0..file.animate.len()).collect();
                }
            }
            if let [one] = culprits.as_slice() {
                return doc.error(
                    &["animate".into(), one.to_string(), "keys".into()],
                    format!("at t = {time} s, {key}: {}", err.message),
                );
            }
            let named = culprits
                .iter()
                .map(|i| format!("animate.{i}"))
                .collect::<Vec<_>>()
                .join(", ");
            SceneError {
                message: format!("at t = {time} s (animated by {named}): {}", err.message),
                ..err
            }
        })
    }

    /// Validates and compiles `file`, whose values are final.
    fn compile_file(
        file: SceneFile,
        doc: &Document<'_>,
        origin: &Arc<Origin>,
        time: f32,
    ) -> Result<Self, SceneError> {
        let invalid = |err: InvalidValue| doc.error(&err.key, err.message);
        let base = &origin.folder;
        check_settings(&file).map_err(invalid)?;
        let object_path = vec!["object".to_owned()];
        file.object
            .validate(&object_path)
            .map_err(|err| doc.error(&err.path, err.message))?;
        check_materials(&file.object, &object_path, &file.materials).map_err(invalid)?;
        let (user_sources, user_functions) = match origin.user_code.get() {
            Some(code) => code.clone(),
            None => {
                let code = load_user_code(&file.object, &object_path, doc, base)?;
                // Another thread may have filled it first, with the same files.
                origin.user_code.get_or_init(|| code.clone());
                code
            }
        };
        let height_images: Vec<HeightImage> = match origin.height_images.get() {
            Some(images) => images.iter().map(|(image, _)| image.clone()).collect(),
            None => {
                let images = load_height_images(&file.object, &object_path, doc, base)?;
                let loaded = images.iter().map(|(image, _)| image.clone()).collect();
                origin.height_images.get_or_init(|| images);
                loaded
            }
        };
        let environment = match origin.environment.get() {
            Some(loaded) => loaded.clone(),
            None => {
                let loaded = load_environment(&file.shading, doc, base)?;
                origin.environment.get_or_init(|| loaded.clone());
                loaded
            }
        };
        let material_maps: Vec<MaterialMap> = match origin.material_maps.get() {
            Some(maps) => maps.iter().map(|(map, _)| map.clone()).collect(),
            None => {
                let maps = load_material_maps(&file.materials, doc, base)?;
                let loaded = maps.iter().map(|(map, _)| map.clone()).collect();
                origin.material_maps.get_or_init(|| maps);
                loaded
            }
        };
        let shading = compile::ShadingInputs {
            camera: file
                .camera
                .slots(file.render.width, file.render.height, time),
            settings: file
                .shading
                .slots(
                    file.render.background_is_transparent(&file.shading),
                    file.ambient_in_use(),
                    environment.as_ref().map(|(e, _, _)| &**e),
                )
                .to_vec(),
            default_material: Material {
                color: Some(file.shading.color),
                specular: 0.0,
                exponent: default_exponent(),
                albedo_map: None,
                specular_map: None,
                projection: None,
                scale: None,
                sharpness: None,
            }
            .slots([None, None]),
            materials: file
                .materials
                .iter()
                .map(|(name, m)| {
                    let index = |key: &Option<String>, encoding| {
                        key.as_ref().map(|key| {
                            material_maps
                                .iter()
                                .position(|loaded| {
                                    loaded.key == *key && loaded.encoding == encoding
                                })
                                .expect("every material's map is loaded")
                        })
                    };
                    let maps = [
                        index(&m.albedo_map, Encoding::Colour),
                        index(&m.specular_map, Encoding::Data),
                    ];
                    (name.clone(), m.slots(maps))
                })
                .collect(),
            lights: file.lights_in_use().iter().map(Light::slots).collect(),
        };
        let compiled = compile::compile(
            &file.object,
            user_sources,
            &user_functions,
            &height_images,
            &shading,
            file.render.cull.min_data_children(),
        )
        .map_err(|err| doc.error(&object_path, err.to_string()))?;
        Ok(Self {
            source: doc.source_name.to_owned(),
            file,
            compiled,
            time,
            origin: Arc::clone(origin),
            samples: Arc::default(),
        })
    }

    /// Whether its kernel logs every beauty sample's march, for a deep
    /// output (`output.deep`): the renderer then hands each band's march
    /// beside its AOVs.
    pub fn logs_march(&self) -> bool {
        self.file.output.deep.is_some()
    }

    /// The deep output's path (`output.deep`), `None` for none.
    pub fn deep_output(&self) -> Option<&Path> {
        self.file.output.deep.as_deref()
    }

    /// Whether its values change with time: keyframes or an orbit camera.
    pub fn is_animated(&self) -> bool {
        !self.file.animate.is_empty() || matches!(self.file.camera, Camera::Orbit { .. })
    }

    /// Whether its renders get a specialised kernel (`render.specialize`
    /// is not `never`, and the values it bakes in can be: see
    /// `CompiledScene::bakes`).
    pub fn specializes(&self) -> bool {
        self.file.render.specialize != Specialize::Never
            && self.compiled.bakes(&self.varying_slots())
    }

    /// The parameter slots a specialised kernel of this scene reads from the
    /// block rather than bakes in: none for a still, or with `always`; for
    /// `auto`, those whose values differ across the animation's samples.
    pub fn varying_slots(&self) -> Vec<bool> {
        if self.file.render.specialize != Specialize::Auto {
            return Vec::new();
        }
        let mut varying = vec![false; self.compiled.params.len()];
        for sample in self.animation_samples() {
            for (slot, (a, b)) in sample
                .compiled
                .params
                .iter()
                .zip(&self.compiled.params)
                .enumerate()
            {
                varying[slot] |= a.map(f32::to_bits) != b.map(f32::to_bits);
            }
        }
        varying
    }

    /// The scene at each of `sample_times` (those where it is valid): empty
    /// for a still. Made once per scene file and shared by its frames.
    pub(crate) fn animation_samples(&self) -> &[Scene] {
        self.samples.get_or_init(|| {
            self.sample_times()
                .into_iter()
                .filter_map(|time| {
                    let mut sample = Self::from_file(
                        self.file.clone(),
                        &self.source,
                        Arc::clone(&self.origin),
                        time,
                    )
                    .ok()?;
                    sample.samples = Arc::default();
                    Some(sample)
                })
                .collect()
        })
    }

    /// Times that tell the values an animation changes from those it does
    /// not: every key, points between keys at fractions no period shares
    /// with a whole turn, and an orbit's period likewise; at most
    /// `MAX_ANIMATION_SAMPLES` of them. They depend on the file alone, so
    /// every frame of a sequence, on any machine, makes the same kernel.
    fn sample_times(&self) -> Vec<f32> {
        if !self.is_animated() {
            return Vec::new();
        }
        const FRACTIONS: [f64; 2] = [std::f64::consts::FRAC_1_PI, std::f64::consts::FRAC_1_SQRT_2];
        let mut keys: Vec<f64> = self
            .file
            .animate
            .iter()
            .flat_map(|animation| animation.keys.iter().map(|key| f64::from(key.0)))
            .chain([0.0])
            .collect();
        keys.sort_by(f64::total_cmp);
        keys.dedup();
        let mut times = keys.clone();
        for pair in keys.windows(2) {
            times.extend(FRACTIONS.map(|f| pair[0] + (pair[1] - pair[0]) * f));
        }
        if let Camera::Orbit { period, .. } = self.file.camera {
            times.extend(FRACTIONS.map(|f| f64::from(period) * f));
        }
        if times.len() > MAX_ANIMATION_SAMPLES {
            let stride = times.len().div_ceil(MAX_ANIMATION_SAMPLES);
            times = times.into_iter().step_by(stride).collect();
        }
        times
            .into_iter()
            .map(|t| t as f32)
            .filter(|t| t.is_finite())
            .collect()
    }

    /// MurmurHash3 of the scene as parsed (its canonical form, so that a
    /// comment, the layout or a default written out changes nothing),
    /// followed (where it names any) by each WGSL file's name and text and
    /// then by its `--set` overrides, as hex: tells renders of different
    /// versions of a scene apart, an edited WGSL file or another override
    /// included.
    pub(crate) fn content_hash(&self) -> String {
        let mut bytes = self.origin.canonical.as_bytes().to_vec();
        if let Some((sources, _)) = self.origin.user_code.get() {
            for source in sources {
                bytes.push(0);
                bytes.extend_from_slice(source.name.as_bytes());
                bytes.push(0);
                bytes.extend_from_slice(source.text.as_bytes());
            }
        }
        if let Some(images) = self.origin.height_images.get() {
            for (image, file_hash) in images {
                bytes.push(0);
                bytes.extend_from_slice(image.name.as_bytes());
                bytes.push(0);
                bytes.extend_from_slice(&file_hash.to_le_bytes());
            }
        }
        if let Some(Some((_, name, file_hash))) = self.origin.environment.get() {
            bytes.push(0);
            bytes.extend_from_slice(name.as_bytes());
            bytes.push(0);
            bytes.extend_from_slice(&file_hash.to_le_bytes());
        }
        for (map, file_hash) in self.origin.material_maps.get().into_iter().flatten() {
            bytes.push(0);
            bytes.extend_from_slice(map.name.as_bytes());
            bytes.push(0);
            bytes.extend_from_slice(&file_hash.to_le_bytes());
        }
        for text in &self.origin.overrides {
            bytes.extend_from_slice(b"\n--set ");
            bytes.extend_from_slice(text.as_bytes());
        }
        format!("{:08x}", crate::hash::murmur3_32(&bytes, 0))
    }

    /// The images the materials name (`albedo_map`, `specular_map`),
    /// decoded, in the order
    /// of the kernel's descriptor array of them.
    pub fn material_maps(&self) -> impl Iterator<Item = &MaterialMap> {
        self.origin
            .material_maps
            .get()
            .into_iter()
            .flatten()
            .map(|(map, _)| map)
    }

    /// The environment `[shading] environment` names, decoded, and its
    /// path as resolved.
    pub fn environment(&self) -> Option<(&Arc<Environment>, &str)> {
        self.origin
            .environment
            .get()
            .and_then(Option::as_ref)
            .map(|(environment, name, _)| (environment, name.as_str()))
    }

    /// The Lipschitz bound the tracer divides its steps by.
    pub fn lipschitz(&self) -> f32 {
        self.file
            .render
            .lipschitz
            .unwrap_or(self.compiled.lipschitz)
    }

    /// What each step multiplies the field's value by.
    pub fn step_multiplier(&self) -> f32 {
        self.file.render.step_scale / self.lipschitz()
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.file.render.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.file.render.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_look_at_or_orbit_camera_without_fov_sees_45_degrees() {
        let sphere = "[object]\ntype = \"sphere\"\nradius = 1.0\n";
        let look_at = "version = 1\n[camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\n";
        let scene = Scene::parse(&format!("{look_at}{sphere}"), "s.toml").unwrap();
        assert_eq!(
            scene.file.camera,
            Camera::LookAt {
                position: [0.0, 0.0, -5.0],
                target: [0.0; 3],
                up: [0.0, 1.0, 0.0],
                fov: 45.0
            }
        );
        // Same slots as a camera that says 45.
        let said = Scene::parse(&format!("{look_at}fov = 45.0\n{sphere}"), "s.toml").unwrap();
        assert_eq!(scene.compiled.params, said.compiled.params);
        let orbit = "version = 1\n[camera]\ntype = \"orbit\"\ntarget = [0.0, 0.0, 0.0]\nradius = 5.0\nperiod = 4.0\n";
        let scene = Scene::parse(&format!("{orbit}{sphere}"), "s.toml").unwrap();
        assert!(matches!(scene.file.camera, Camera::Orbit { fov, .. } if fov == 45.0));
    }

    const DISPLACED: &str = r#"
version = 1
[object]
type = "displace"
pattern = "sines"
frequency = 5.0
amplitude = 0.25
[object.child]
type = "sphere"
radius = 1.0
"#;

    #[test]
    fn defaults_are_the_tutorial_but_for_the_step_budget() {
        let scene = Scene::parse(DISPLACED, "s.toml").unwrap();
        assert_eq!(scene.file.render, RenderSection::default());
        assert_eq!(scene.file.render.max_steps, 256);
        // sines displacement: 1 + amplitude * frequency * sqrt(3)
        let expected = 1.0 + 0.25 * 5.0 * 3f32.sqrt();
        assert!((scene.lipschitz() - expected).abs() < 1e-6);
        // displacement, sphere, the tutorial camera (origin and kind, image
        // plane, normalize flag, +z and a pixel's width per unit of t: 2
        // over the 720 rows), black background, no ambient, fog,
        // shadows, AO or environment, the tutorial's white point light, the
        // red material
        assert_eq!(
            scene.compiled.params,
            vec![
                [5.0, 0.25, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, -5.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 2.0 / 720.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 16.0, 64.0, 0.01],
                [0.0, 0.5, 1.0, 100.0],
                // No environment, turned by 0 degrees (cosine 1).
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0],
                [2.0, -5.0, 3.0, 0.0],
                [1.0, 1.0, 1.0, 1.0],
                [1.0, 0.0, 0.0, 0.0],
                // No albedo map (so projection 0, triplanar), scale 1,
                // sharpness 4.
                [32.0, 0.0, 0.0, 1.0],
                [4.0, 0.0, 0.0, 0.0]
            ]
        );
    }

    #[test]
    fn misspelt_names_get_a_suggestion() {
        let err =
            Scene::parse(&DISPLACED.replace("\"sphere\"", "\"spehre\""), "s.toml").unwrap_err();
        assert!(err.message.contains("did you mean `sphere`?"), "{err}");
        let err =
            Scene::parse(&DISPLACED.replace("radius = 1.0", "radis = 1.0"), "s.toml").unwrap_err();
        assert!(err.message.contains("did you mean `radius`?"), "{err}");
    }

    #[test]
    fn json_reads_the_same_structs() {
        let toml_scene = Scene::parse(DISPLACED, "s.toml").unwrap();
        let json = serde_json::to_string(&toml_scene.file).unwrap();
        let json_scene = Scene::parse_in(&json, "s.json", Format::Json, Path::new(".")).unwrap();
        assert_eq!(json_scene.file, toml_scene.file);
        let err = Scene::parse_in(
            "{\"version\": 1,\n \"objekt\": {}}",
            "s.json",
            Format::Json,
            Path::new("."),
        )
        .unwrap_err();
        assert_eq!(err.line, Some(2), "{err}");
    }

    #[test]
    fn syntax_error_has_line_and_column() {
        let err = Scene::parse("version = 1\n[render\n", "bad.toml").unwrap_err();
        assert_eq!((err.line, err.column), (Some(2), Some(8)), "{err}");
        assert!(err.to_string().starts_with("bad.toml:2:8: "), "{err}");
    }

    #[test]
    fn unknown_field_is_named_with_its_line() {
        let text = "version = 1\n[render]\nwidht = 3\n[object]\ntype = \"sphere\"\nradius = 1.0\n";
        let err = Scene::parse(text, "s.toml").unwrap_err();
        assert!(err.message.contains("widht"), "{err}");
        assert_eq!(err.line, Some(3), "{err}");
    }

    #[test]
    fn invalid_value_points_at_its_key() {
        let text = DISPLACED.replace("radius = 1.0", "radius = -2.0");
        let err = Scene::parse(&text, "s.toml").unwrap_err();
        assert_eq!(err.key.as_deref(), Some("object.child.radius"));
        assert_eq!(err.line, Some(10), "{err}");
        assert!(err.message.contains("above 0"), "{err}");
    }

    #[test]
    fn zero_and_oversized_resolutions_are_rejected() {
        for (w, h) in [(0, 10), (10, 0), (MAX_SIDE + 1, 1), (MAX_SIDE, MAX_SIDE)] {
            let text = format!("[render]\nwidth = {w}\nheight = {h}\n{DISPLACED}");
            let text = text.replacen("\nversion = 1", "", 1);
            let text = format!("version = 1\n{text}");
            let err = Scene::parse(&text, "s.toml").unwrap_err();
            assert!(err.key.as_deref().unwrap().starts_with("render."), "{err}");
        }
    }

    #[test]
    fn nan_is_rejected() {
        let text = DISPLACED.replace("amplitude = 0.25", "amplitude = nan");
        let err = Scene::parse(&text, "s.toml").unwrap_err();
        assert_eq!(err.key.as_deref(), Some("object.amplitude"), "{err}");
    }

    #[test]
    fn wrong_version_is_rejected() {
        let err = Scene::parse(&DISPLACED.replace("version = 1", "version = 7"), "s").unwrap_err();
        assert_eq!(err.key.as_deref(), Some("version"));
        assert_eq!(err.line, Some(2));
    }
}
