//! The scene file: a versioned TOML document (render settings, camera, shading,
//! output and an object tree) read into typed structs, then validated into a
//! `Scene` whose every number is known to be usable. Errors carry the file,
//! line, column and key, because scene files are written by hand.

mod locate;

use std::fmt;
use std::path::Path;

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The scene-format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;
/// Largest width or height accepted (lavapipe's and most GPUs' image limit).
pub const MAX_SIDE: u32 = 16384;
/// Largest pixel count accepted while whole frames are held in memory.
pub const MAX_PIXELS: u64 = 64 * 1024 * 1024;
/// Largest step budget accepted; bounds every ray's loop.
pub const MAX_STEPS_LIMIT: u32 = 100_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub version: u32,
    #[serde(default)]
    pub render: RenderSection,
    #[serde(default)]
    pub camera: Camera,
    #[serde(default)]
    pub shading: Shading,
    #[serde(default)]
    pub output: OutputSection,
    pub object: Node,
}

/// Resolution and the march loop's limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    pub width: u32,
    pub height: u32,
    /// Iterations of the march loop, i.e. SDF evaluations per primary ray at most.
    pub max_steps: u32,
    /// A ray hits once the field is below this.
    pub hit_epsilon: f32,
    /// A ray misses once its parameter `t` exceeds this.
    pub max_distance: f32,
}

impl Default for RenderSection {
    fn default() -> Self {
        Self {
            width: 720,
            height: 720,
            max_steps: 32,
            hit_epsilon: 0.001,
            max_distance: 1000.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Camera {
    /// The tutorial's camera: `ro = position`, `rd = (uv, image_plane)`, not
    /// normalized and not aspect-corrected, looking down +z.
    Tutorial {
        #[serde(default = "tutorial_camera_position")]
        position: [f32; 3],
        #[serde(default = "one")]
        image_plane: f32,
    },
}

fn tutorial_camera_position() -> [f32; 3] {
    [0.0, 0.0, -5.0]
}

fn one() -> f32 {
    1.0
}

impl Default for Camera {
    fn default() -> Self {
        Camera::Tutorial {
            position: tutorial_camera_position(),
            image_plane: 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShadingModel {
    /// `color` wherever a ray hits.
    Flat,
    /// The normal as a colour, `n * 0.5 + 0.5`.
    Normals,
    /// `color * max(0, dot(n, normalize(p - light)))`, exactly as the tutorial
    /// writes it (the vector points from the light to the surface).
    TutorialDiffuse,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Shading {
    pub model: ShadingModel,
    pub color: [f32; 3],
    pub background: [f32; 3],
    pub light: [f32; 3],
    /// Offset of the central differences that estimate normals.
    pub normal_epsilon: f32,
}

impl Default for Shading {
    fn default() -> Self {
        Self {
            model: ShadingModel::TutorialDiffuse,
            color: [1.0, 0.0, 0.0],
            background: [0.0, 0.0, 0.0],
            light: [2.0, -5.0, 3.0],
            normal_epsilon: 0.001,
        }
    }
}

/// How the beauty PNG encodes linear values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PngTransfer {
    /// Values written as they are (what the tutorial displays).
    Linear,
    /// The sRGB transfer curve.
    #[default]
    Srgb,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    pub png_transfer: PngTransfer,
}

/// A node of the object tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Node {
    Sphere {
        #[serde(default)]
        center: [f32; 3],
        radius: f32,
    },
    /// Adds a displacement field to its child's distance.
    Displace {
        pattern: DisplacePattern,
        frequency: f32,
        amplitude: f32,
        child: Box<Node>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisplacePattern {
    /// The tutorial's `sin(f x) * sin(f y) * sin(f z) * amplitude`.
    Sines,
}

/// The field the kernel evaluates: a sphere, optionally displaced by sines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sdf {
    pub center: Vec3,
    pub radius: f32,
    pub sines: Option<Sines>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sines {
    pub frequency: f32,
    pub amplitude: f32,
}

/// A validated scene, ready to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Where it was read from, for messages and metadata.
    pub source: String,
    pub file: SceneFile,
    pub sdf: Sdf,
}

/// Why a scene could not be used, with where in which file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct SceneError {
    pub source_name: String,
    pub line: Option<usize>,
    pub column: Option<usize>,
    /// The dotted key path, e.g. `object.child.radius`.
    pub key: Option<String>,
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

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let source_name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|err| SceneError {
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
        Self::parse(&text, &source_name)
    }

    /// Parses and validates TOML text; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, SceneError> {
        let file: SceneFile = toml::from_str(text).map_err(|err| {
            let (line, column) = err
                .span()
                .map(|span| locate::line_column(text, span.start))
                .unzip();
            SceneError {
                source_name: source_name.to_owned(),
                line,
                column,
                key: None,
                message: err.message().trim().replace('\n', " "),
            }
        })?;
        Self::from_file(file, source_name).map_err(|invalid| {
            let (line, column) = locate::key_position(text, &invalid.key).unzip();
            SceneError {
                source_name: source_name.to_owned(),
                line,
                column,
                key: Some(invalid.key.join(".")),
                message: invalid.message,
            }
        })
    }

    /// Replaces the resolution, as `--width`/`--height` do, and re-validates it.
    pub fn with_resolution(
        mut self,
        width: Option<u32>,
        height: Option<u32>,
    ) -> Result<Self, InvalidValue> {
        if let Some(width) = width {
            self.file.render.width = width;
        }
        if let Some(height) = height {
            self.file.render.height = height;
        }
        check_resolution(self.file.render.width, self.file.render.height)?;
        Ok(self)
    }

    fn from_file(file: SceneFile, source_name: &str) -> Result<Self, InvalidValue> {
        if file.version != FORMAT_VERSION {
            return Err(InvalidValue::at(
                &["version"],
                format!(
                    "scene format version {} is not supported; this vkmarch reads version {FORMAT_VERSION}",
                    file.version
                ),
            ));
        }
        let render = &file.render;
        check_resolution(render.width, render.height)?;
        if !(1..=MAX_STEPS_LIMIT).contains(&render.max_steps) {
            return Err(InvalidValue::at(
                &["render", "max_steps"],
                format!(
                    "must be between 1 and {MAX_STEPS_LIMIT}, got {}",
                    render.max_steps
                ),
            ));
        }
        positive(&["render", "hit_epsilon"], render.hit_epsilon)?;
        positive(&["render", "max_distance"], render.max_distance)?;
        match &file.camera {
            Camera::Tutorial {
                position,
                image_plane,
            } => {
                finite3(&["camera", "position"], position)?;
                positive(&["camera", "image_plane"], *image_plane)?;
            }
        }
        let shading = &file.shading;
        non_negative3(&["shading", "color"], &shading.color)?;
        non_negative3(&["shading", "background"], &shading.background)?;
        finite3(&["shading", "light"], &shading.light)?;
        positive(&["shading", "normal_epsilon"], shading.normal_epsilon)?;
        let sdf = lower_object(&file.object)?;
        Ok(Self {
            source: source_name.to_owned(),
            file,
            sdf,
        })
    }

    pub fn width(&self) -> u32 {
        self.file.render.width
    }

    pub fn height(&self) -> u32 {
        self.file.render.height
    }
}

/// A value that parsed but cannot be used; `key` is its path in the document.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {message}", key.join("."))]
pub struct InvalidValue {
    pub key: Vec<String>,
    pub message: String,
}

impl InvalidValue {
    fn at(key: &[&str], message: impl Into<String>) -> Self {
        Self {
            key: key.iter().map(|k| (*k).to_owned()).collect(),
            message: message.into(),
        }
    }
}

fn check_resolution(width: u32, height: u32) -> Result<(), InvalidValue> {
    for (key, side) in [("width", width), ("height", height)] {
        if !(1..=MAX_SIDE).contains(&side) {
            return Err(InvalidValue::at(
                &["render", key],
                format!("must be between 1 and {MAX_SIDE} pixels, got {side}"),
            ));
        }
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_PIXELS {
        return Err(InvalidValue::at(
            &["render", "width"],
            format!("{width}x{height} is {pixels} pixels; at most {MAX_PIXELS} are supported"),
        ));
    }
    Ok(())
}

fn positive(key: &[&str], value: f32) -> Result<(), InvalidValue> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(InvalidValue::at(
            key,
            format!("must be a finite number above 0, got {value}"),
        ))
    }
}

fn finite3(key: &[&str], value: &[f32; 3]) -> Result<(), InvalidValue> {
    if value.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(InvalidValue::at(
            key,
            format!("must be finite numbers, got {value:?}"),
        ))
    }
}

fn non_negative3(key: &[&str], value: &[f32; 3]) -> Result<(), InvalidValue> {
    if value.iter().all(|v| v.is_finite() && *v >= 0.0) {
        Ok(())
    } else {
        Err(InvalidValue::at(
            key,
            format!("must be finite numbers of at least 0, got {value:?}"),
        ))
    }
}

/// Lowers the object tree to the field the kernel can evaluate.
fn lower_object(node: &Node) -> Result<Sdf, InvalidValue> {
    match node {
        Node::Sphere { .. } => lower_sphere(node, &["object"], None),
        Node::Displace {
            pattern: DisplacePattern::Sines,
            frequency,
            amplitude,
            child,
        } => {
            if !frequency.is_finite() {
                return Err(InvalidValue::at(
                    &["object", "frequency"],
                    format!("must be a finite number, got {frequency}"),
                ));
            }
            if !amplitude.is_finite() {
                return Err(InvalidValue::at(
                    &["object", "amplitude"],
                    format!("must be a finite number, got {amplitude}"),
                ));
            }
            let sines = Sines {
                frequency: *frequency,
                amplitude: *amplitude,
            };
            lower_sphere(child, &["object", "child"], Some(sines))
        }
    }
}

fn lower_sphere(node: &Node, key: &[&str], sines: Option<Sines>) -> Result<Sdf, InvalidValue> {
    match node {
        Node::Sphere { center, radius } => {
            let mut center_key = key.to_vec();
            center_key.push("center");
            finite3(&center_key, center)?;
            let mut radius_key = key.to_vec();
            radius_key.push("radius");
            positive(&radius_key, *radius)?;
            Ok(Sdf {
                center: Vec3::from_array(*center),
                radius: *radius,
                sines,
            })
        }
        Node::Displace { .. } => {
            let mut type_key = key.to_vec();
            type_key.push("type");
            Err(InvalidValue::at(
                &type_key,
                "scene format version 1 displaces a sphere only; a displacement cannot be displaced again",
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn defaults_are_the_tutorial() {
        let scene = Scene::parse(DISPLACED, "s.toml").unwrap();
        assert_eq!(scene.file.render, RenderSection::default());
        assert_eq!(scene.file.render.max_steps, 32);
        assert_eq!(
            scene.sdf,
            Sdf {
                center: Vec3::ZERO,
                radius: 1.0,
                sines: Some(Sines {
                    frequency: 5.0,
                    amplitude: 0.25
                })
            }
        );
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
