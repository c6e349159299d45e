//! Validation of a parsed scene document: every value's range and the
//! rules that tie keys together, each failure an `InvalidValue` at its key.

use super::*;

/// The key path of the first NaN or infinite number in `value`.
pub(super) fn first_non_finite(value: &toml::Value, path: &mut Vec<String>) -> Option<Vec<String>> {
    let mut descend = |key: String, inner: &toml::Value| {
        path.push(key);
        let found = first_non_finite(inner, path);
        path.pop();
        found
    };
    match value {
        toml::Value::Float(x) if !x.is_finite() => Some(path.clone()),
        toml::Value::Table(table) => table.iter().find_map(|(k, v)| descend(k.clone(), v)),
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, v)| descend(i.to_string(), v)),
        _ => None,
    }
}

/// A value that parsed but cannot be used; `key` is its path in the document.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {message}", key.join("."))]
pub struct InvalidValue {
    /// The value's key path, one entry per key or array index, e.g.
    /// `["render", "spp"]`.
    pub key: Vec<String>,
    /// What is wrong with it and what would be accepted.
    pub message: String,
}

impl InvalidValue {
    pub(super) fn at(key: &[&str], message: impl Into<String>) -> Self {
        Self {
            key: key.iter().map(|k| (*k).to_owned()).collect(),
            message: message.into(),
        }
    }
}

pub(super) fn check_resolution(width: u32, height: u32) -> Result<(), InvalidValue> {
    for (key, side) in [("width", width), ("height", height)] {
        one_to(&["render", key], side, MAX_SIDE, " pixels")?;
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

pub(super) fn positive(key: &[&str], value: f32) -> Result<(), InvalidValue> {
    checked(key, Check::Positive, &[value])
}

/// `value` against `check`, blamed on `key`.
pub(super) fn checked(key: &[&str], check: Check, value: &[f32]) -> Result<(), InvalidValue> {
    check
        .apply(value)
        .map_err(|message| InvalidValue::at(key, message))
}

pub(super) fn finite3(key: &[&str], value: &[f32; 3]) -> Result<(), InvalidValue> {
    checked(key, Check::Finite, value)
}

pub(super) fn non_negative3(key: &[&str], value: &[f32; 3]) -> Result<(), InvalidValue> {
    checked(key, Check::NonNegativeAll, value)
}

pub(super) fn check_miss_depth(depth: f32) -> Result<(), InvalidValue> {
    if depth > 0.0 {
        Ok(())
    } else {
        Err(InvalidValue::at(
            &["render", "miss_depth"],
            format!("must be above 0 (inf for +infinity), got {depth}"),
        ))
    }
}

pub(super) fn check_settings(file: &SceneFile) -> Result<(), InvalidValue> {
    let render = &file.render;
    check_resolution(render.width, render.height)?;
    one_to(
        &["render", "max_steps"],
        render.max_steps,
        MAX_STEPS_LIMIT,
        "",
    )?;
    positive(&["render", "hit_epsilon"], render.hit_epsilon)?;
    positive(&["render", "max_distance"], render.max_distance)?;
    check_miss_depth(render.miss_depth)?;
    if !(render.step_scale.is_finite() && render.step_scale > 0.0 && render.step_scale <= 1.0) {
        return Err(InvalidValue::at(
            &["render", "step_scale"],
            format!("must be in (0, 1], got {}", render.step_scale),
        ));
    }
    if let Some(lipschitz) = render.lipschitz {
        positive(&["render", "lipschitz"], lipschitz)?;
    }
    one_to(&["render", "spp"], render.spp, MAX_SPP, "")?;
    check_tracer(render)?;
    file.camera.validate()?;
    check_shading(&file.shading)?;
    for (name, material) in &file.materials {
        check_material_map(name, material)?;
        if let Some(color) = &material.color {
            non_negative3(&["materials", name, "color"], color)?;
        }
        non_negative(&["materials", name, "specular"], material.specular)?;
        if !(material.exponent.is_finite() && material.exponent >= 1.0) {
            return Err(InvalidValue::at(
                &["materials", name, "exponent"],
                format!(
                    "must be a finite number of at least 1, got {}",
                    material.exponent
                ),
            ));
        }
    }
    if file.lights.len() > MAX_LIGHTS {
        return Err(InvalidValue::at(
            &["lights"],
            format!("at most {MAX_LIGHTS} lights, got {}", file.lights.len()),
        ));
    }
    for (i, light) in file.lights.iter().enumerate() {
        check_light(light, &i.to_string())?;
    }
    check_exposure(file.output.exposure)?;
    match &file.output.deep {
        Some(path) => check_deep(path),
        None => Ok(()),
    }
}

/// A deep output is an EXR: readers go by the extension.
pub(super) fn check_deep(path: &Path) -> Result<(), InvalidValue> {
    let is_exr = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    if is_exr {
        Ok(())
    } else {
        Err(InvalidValue::at(
            &["output", "deep"],
            format!(
                "{} must end in .exr: vkmarch writes a deep OpenEXR there",
                path.display()
            ),
        ))
    }
}

/// A count from 1 to `max` (`unit` after the bound, as " pixels").
pub(super) fn one_to(key: &[&str], value: u32, max: u32, unit: &str) -> Result<(), InvalidValue> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(InvalidValue::at(
            key,
            format!("must be between 1 and {max}{unit}, got {value}"),
        ))
    }
}

pub(super) fn check_tracer(render: &RenderSection) -> Result<(), InvalidValue> {
    let w = render.over_relaxation;
    if !(w.is_finite() && (1.0..MAX_OVER_RELAXATION).contains(&w)) {
        return Err(InvalidValue::at(
            &["render", "over_relaxation"],
            format!("must be in [1, {MAX_OVER_RELAXATION}), got {w}"),
        ));
    }
    non_negative(&["render", "pixel_cone"], render.pixel_cone)
}

pub(super) fn check_exposure(exposure: f32) -> Result<(), InvalidValue> {
    if exposure.is_finite() && exposure.abs() <= 64.0 {
        Ok(())
    } else {
        Err(InvalidValue::at(
            &["output", "exposure"],
            format!("must be a number of stops between -64 and 64, got {exposure}"),
        ))
    }
}

pub(super) fn non_negative(key: &[&str], value: f32) -> Result<(), InvalidValue> {
    checked(key, Check::NonNegative, &[value])
}

pub(super) fn check_shading(shading: &Shading) -> Result<(), InvalidValue> {
    non_negative3(&["shading", "color"], &shading.color)?;
    non_negative3(&["shading", "background"], &shading.background)?;
    if let Some(top) = &shading.background_top {
        non_negative3(&["shading", "background_top"], top)?;
    }
    non_negative3(&["shading", "ambient"], &shading.ambient)?;
    if shading
        .environment
        .as_ref()
        .is_some_and(|e| e.trim().is_empty())
    {
        return Err(InvalidValue::at(
            &["shading", "environment"],
            "names no file".to_owned(),
        ));
    }
    if !shading.environment_rotation.is_finite() {
        return Err(InvalidValue::at(
            &["shading", "environment_rotation"],
            format!("must be finite, got {}", shading.environment_rotation),
        ));
    }
    positive(&["shading", "normal_epsilon"], shading.normal_epsilon)?;
    let lit_only = |key: &str, what: &str| {
        InvalidValue::at(
            &["shading", key],
            format!("{what} computed by the lit model only: set shading.model = \"lit\""),
        )
    };
    if let Some(shadows) = &shading.shadows {
        if shading.model != ShadingModel::Lit {
            return Err(lit_only("shadows", "shadows are"));
        }
        positive(&["shading", "shadows", "sharpness"], shadows.sharpness)?;
        positive(&["shading", "shadows", "start"], shadows.start)?;
        positive(
            &["shading", "shadows", "max_distance"],
            shadows.max_distance,
        )?;
        one_to(
            &["shading", "shadows", "max_steps"],
            shadows.max_steps,
            MAX_SHADOW_STEPS,
            "",
        )?;
    }
    if let Some(ao) = &shading.ao {
        if shading.model != ShadingModel::Lit {
            return Err(lit_only("ao", "ambient occlusion is"));
        }
        one_to(&["shading", "ao", "taps"], ao.taps, MAX_AO_TAPS, "")?;
        positive(&["shading", "ao", "radius"], ao.radius)?;
        non_negative(&["shading", "ao", "strength"], ao.strength)?;
    }
    if let Some(fog) = &shading.fog {
        non_negative3(&["shading", "fog", "color"], &fog.color)?;
        non_negative(&["shading", "fog", "density"], fog.density)?;
    }
    Ok(())
}

pub(super) fn check_light(light: &Light, index: &str) -> Result<(), InvalidValue> {
    let (kind, wanted, given, unwanted, other) = match light.kind {
        LightKind::Point => (
            "point",
            "position",
            light.position,
            "direction",
            light.direction,
        ),
        LightKind::Directional => (
            "directional",
            "direction",
            light.direction,
            "position",
            light.position,
        ),
    };
    if other.is_some() {
        return Err(InvalidValue::at(
            &["lights", index, unwanted],
            format!("a {kind} light has no {unwanted}; give it a {wanted}"),
        ));
    }
    let Some(vector) = given else {
        return Err(InvalidValue::at(
            &["lights", index],
            format!("a {kind} light needs a {wanted}"),
        ));
    };
    finite3(&["lights", index, wanted], &vector)?;
    if light.kind == LightKind::Directional && Vec3::from_array(vector).length() <= 1e-6 {
        return Err(InvalidValue::at(
            &["lights", index, "direction"],
            "must not be zero",
        ));
    }
    non_negative3(&["lights", index, "color"], &light.color)?;
    non_negative(&["lights", index, "intensity"], light.intensity)
}

/// A material without an albedo map needs a colour, a specular map a
/// specular weight to scale, and the maps' settings need a map (sharpness
/// a triplanar one); scale and sharpness are positive.
pub(super) fn check_material_map(name: &str, material: &Material) -> Result<(), InvalidValue> {
    let key = |k: &'static str| ["materials", name, k];
    if material.albedo_map.is_none() && material.color.is_none() {
        return Err(InvalidValue::at(
            &["materials", name],
            "needs a color (or an albedo_map)",
        ));
    }
    if material.specular_map.is_some() && material.specular <= 0.0 {
        return Err(InvalidValue::at(
            &key("specular_map"),
            "scales the material's specular weight, which is 0: give `specular` (its weight where the map is 1)",
        ));
    }
    if material.albedo_map.is_none() && material.specular_map.is_none() {
        for (field, given) in [
            ("projection", material.projection.is_some()),
            ("scale", material.scale.is_some()),
            ("sharpness", material.sharpness.is_some()),
        ] {
            if given {
                return Err(InvalidValue::at(
                    &key(field),
                    format!("{field} places an albedo_map, and the material has none"),
                ));
            }
        }
    }
    if material.sharpness.is_some()
        && material
            .projection
            .is_some_and(|p| p != Projection::Triplanar)
    {
        return Err(InvalidValue::at(
            &key("sharpness"),
            "sharpness weighs the projections of a triplanar map only",
        ));
    }
    if let Some(scale) = material.scale {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(InvalidValue::at(
                &key("scale"),
                format!("must be a finite number above 0 (repeats per world unit), got {scale}"),
            ));
        }
    }
    if let Some(sharpness) = material.sharpness {
        if !(sharpness.is_finite() && (1.0..=64.0).contains(&sharpness)) {
            return Err(InvalidValue::at(
                &key("sharpness"),
                format!("must be a number from 1 to 64, got {sharpness}"),
            ));
        }
    }
    Ok(())
}

/// Every `material = "NAME"` must name a `[materials.NAME]` table.
pub(super) fn check_materials(
    node: &Node,
    path: &[String],
    materials: &std::collections::BTreeMap<String, Material>,
) -> Result<(), InvalidValue> {
    if let Some(name) = node.material() {
        if !materials.contains_key(name) {
            let known: Vec<&str> = materials.keys().map(String::as_str).collect();
            let listed = if known.is_empty() {
                "the scene defines no [materials]".to_owned()
            } else {
                suggest::with_suggestion(&format!(
                    "unknown material `{name}`, expected one of {}",
                    known
                        .iter()
                        .map(|k| format!("`{k}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            };
            let mut key: Vec<String> = path.to_vec();
            key.push("material".into());
            return Err(InvalidValue {
                key,
                message: format!("no material named {name:?}: {listed}"),
            });
        }
    }
    for (key, child) in node.children() {
        let mut child_path = path.to_vec();
        child_path.extend(key);
        check_materials(child, &child_path, materials)?;
    }
    Ok(())
}
