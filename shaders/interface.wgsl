// The kernel's inputs in the scene's parameter block, beside the field's own
// parameters: each header is a whole number of vec4 slots of that block, as
// WGSL's uniform layout packs the struct. build.rs reflects every member's
// slot and component into `shader::kernel` and writes the loaders
// (`scene_camera()`, `scene_shading()`, `scene_light(i)`,
// `scene_material(object)`) that trace.wgsl reads them through; the scene
// (src/scene/{materials,camera,schema}.rs) writes them and the CPU tracer (src/cpu/mod.rs) reads
// them by those names. The headers start at the block's SCENE_CAMERA,
// SCENE_SHADING, SCENE_LIGHTS and SCENE_MATERIALS slots.

struct CameraHeader {
    origin: vec3<f32>,
    // CAMERA_TUTORIAL, CAMERA_PERSPECTIVE or CAMERA_ORTHOGRAPHIC.
    kind: f32,
    // The image's right and up directions and their half extents (on the
    // plane at distance 1, or in world units for the orthographic camera).
    // The tutorial camera keeps its own arithmetic, `rd = (uv, x_scale)`,
    // normalized where y_scale is 1.
    right: vec3<f32>,
    x_scale: f32,
    up: vec3<f32>,
    y_scale: f32,
    forward: vec3<f32>,
    // How wide a pixel is at the hit, in world units, per unit of the ray
    // parameter t (for the orthographic camera, whatever t is): what picks
    // a material map's mip level.
    pixel_footprint: f32,
}

struct ShadingHeader {
    // The miss colour, the bottom of a gradient where background_gradient
    // is 1, and the premultiplied background's alpha.
    background: vec3<f32>,
    background_gradient: f32,
    background_top: vec3<f32>,
    background_alpha: f32,
    ambient: vec3<f32>,
    fog_color: vec3<f32>,
    fog_density: f32,
    // SHADOWS_NONE, SHADOWS_HARD or SHADOWS_SOFT.
    shadow_mode: f32,
    shadow_sharpness: f32,
    shadow_max_steps: f32,
    shadow_start: f32,
    ao_taps: f32,
    ao_radius: f32,
    ao_strength: f32,
    // How far a directional light's shadow ray looks for occluders.
    shadow_max_distance: f32,
    // 1 where an environment's irradiance replaces `ambient` (lit), and 1
    // where misses show it (not with a transparent background).
    environment_light: f32,
    environment_background: f32,
    // The environment's turn about +y, as its sine and cosine.
    environment_sin: f32,
    environment_cos: f32,
    // Its irradiance over pi: 9 spherical-harmonic coefficients (the basis
    // of src/environment.rs).
    environment_sh0: vec3<f32>,
    environment_sh1: vec3<f32>,
    environment_sh2: vec3<f32>,
    environment_sh3: vec3<f32>,
    environment_sh4: vec3<f32>,
    environment_sh5: vec3<f32>,
    environment_sh6: vec3<f32>,
    environment_sh7: vec3<f32>,
    environment_sh8: vec3<f32>,
}

// One per light, SCENE_LIGHT_COUNT of them.
struct LightHeader {
    // A point light's position, or the direction a directional light's rays
    // travel, by kind (LIGHT_POINT or LIGHT_DIRECTIONAL).
    position_or_direction: vec3<f32>,
    kind: f32,
    // Colour times intensity.
    radiance: vec3<f32>,
    intensity: f32,
}

// One per object id.
struct MaterialHeader {
    albedo: vec3<f32>,
    // The Blinn-Phong lobe's weight and exponent.
    specular: f32,
    exponent: f32,
    // 1 + the index of its albedo map in the material-map array (binding
    // 7), 0 for none; the map's PROJECTION_*, repeats per world unit and
    // triplanar exponent.
    albedo_map: f32,
    map_projection: f32,
    map_scale: f32,
    map_sharpness: f32,
    // 1 + the index of its specular map, whose luma scales `specular`, 0
    // for none; placed as the albedo map is.
    specular_map: f32,
}
