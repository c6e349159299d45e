// Stands in for the scene compiler's output when build.rs validates the kernel:
// the tutorial's unit sphere, with a parameter block of the shape the compiler
// declares, and every feature of the kernel on.
const FEATURE_TRACER: u32 = 1u;
const FEATURE_SHADING: u32 = 3u;
const FEATURE_NORMALS: u32 = 0u;
const FEATURE_SHADOWS: bool = true;
const FEATURE_AO: bool = true;
const FEATURE_FOG: bool = true;
const FEATURE_SUPERSAMPLING: bool = true;
const FEATURE_MARCH_LOG: bool = true;

@group(0) @binding(2) var<uniform> scene_params: array<vec4<f32>, 26>;

fn scene_param_at(slot: u32) -> vec4<f32> {
    return scene_params[slot];
}

const SCENE_CAMERA: u32 = 1u;
const SCENE_SHADING: u32 = 5u;
const SCENE_LIGHTS: u32 = 21u;
const SCENE_LIGHT_COUNT: u32 = 1u;
const SCENE_MATERIALS: u32 = 23u;

@group(0) @binding(3) var<storage, read> scene_fields: array<vec4<f32>>;
var<private> scene_field_0: vec4<f32>;

fn scene_load_fields() {
    scene_field_0 = scene_fields[0];
}

var<private> scene_evals: u32;

// A scene without material maps: every albedo and specular weight its
// material's.
fn scene_albedo(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> vec3<f32> {
    return material.albedo;
}

fn scene_specular(material: MaterialHeader, p: vec3<f32>, n: vec3<f32>, footprint: f32) -> f32 {
    return material.specular;
}

fn scene_map(p: vec3<f32>) -> vec2<f32> {
    scene_evals += 1u;
    return vec2<f32>(sd_sphere(p - scene_field_0.xyz, scene_field_0.w), 0.0);
}
