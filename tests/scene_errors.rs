//! Bad scene files: each gives a clear error naming the file, line, column
//! and key, never a panic. No GPU needed.

use std::path::Path;

use vkmarch::scene::{Format, Scene, SceneError};

fn parse(object: &str) -> Result<Scene, SceneError> {
    let text = format!("version = 1\n{object}\n");
    Scene::parse_in(
        &text,
        "bad.toml",
        Format::Toml,
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data"),
    )
}

#[track_caller]
fn expect_error(object: &str, key: Option<&str>, line: Option<usize>, message: &str) {
    let err = parse(object).expect_err(object);
    let shown = err.to_string();
    assert_eq!(err.key.as_deref(), key, "{shown}");
    if line.is_some() {
        assert_eq!(err.line, line, "{shown}");
    }
    assert!(shown.contains(message), "{shown:?} lacks {message:?}");
    assert!(!shown.contains('\n'), "one line: {shown:?}");
}

#[test]
fn negative_and_zero_sizes() {
    expect_error(
        "[object]\ntype = \"box\"\nsize = [1.0, -2.0, 1.0]",
        Some("object.size"),
        Some(4),
        "must all be finite numbers above 0",
    );
    expect_error(
        "[object]\ntype = \"torus\"\nmajor_radius = 0.0\nminor_radius = 0.2",
        Some("object.major_radius"),
        Some(4),
        "above 0",
    );
    expect_error(
        "[object]\ntype = \"union\"\n[[object.children]]\ntype = \"sphere\"\nradius = 1.0\n[[object.children]]\ntype = \"capsule\"\na = [0.0, 0.0, 0.0]\nb = [1.0, 0.0, 0.0]\nradius = -0.5",
        Some("object.children.1.radius"),
        Some(11),
        "above 0",
    );
}

#[test]
fn nan_and_infinite_numbers() {
    expect_error(
        "[object]\ntype = \"sphere\"\nradius = nan",
        Some("object.radius"),
        Some(4),
        "finite",
    );
    expect_error(
        "[object]\ntype = \"translate\"\noffset = [inf, 0.0, 0.0]\nchild = { type = \"sphere\", radius = 1.0 }",
        Some("object.offset"),
        Some(4),
        "finite",
    );
    expect_error(
        "[render]\nhit_epsilon = -inf\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("render.hit_epsilon"),
        Some(3),
        "above 0",
    );
}

#[test]
fn smooth_radius_must_be_positive() {
    expect_error(
        "[object]\ntype = \"smooth-union\"\nradius = 0.0\nchildren = [{ type = \"sphere\", radius = 1.0 }]",
        Some("object.radius"),
        Some(4),
        "above 0",
    );
    expect_error(
        "[object]\ntype = \"chamfer-subtraction\"\nradius = -1.0\nchildren = [{ type = \"sphere\", radius = 1.0 }]",
        Some("object.radius"),
        Some(4),
        "above 0",
    );
}

#[test]
fn empty_combinations_are_refused() {
    expect_error(
        "[object]\ntype = \"union\"\nchildren = []",
        Some("object.children"),
        Some(4),
        "is empty",
    );
}

#[test]
fn unknown_node_kinds_get_a_suggestion() {
    expect_error(
        "[object]\ntype = \"smooth-unoin\"\nradius = 0.2\nchildren = []",
        Some("object.type"),
        Some(3),
        "did you mean `smooth-union`?",
    );
    expect_error(
        "[object]\ntype = \"teapot\"",
        Some("object.type"),
        Some(3),
        "unknown variant `teapot`",
    );
    expect_error(
        "[object]\ntype = \"sphere\"\nradius = 1.0\ncentre = [0.0, 0.0, 0.0]",
        Some("object.centre"),
        Some(5),
        "did you mean `center`?",
    );
}

#[test]
fn missing_and_invalid_wgsl_files() {
    expect_error(
        "[object]\ntype = \"wgsl\"\nfile = \"nope.wgsl\"\nfunction = \"f\"",
        Some("object.file"),
        Some(4),
        "cannot read",
    );
    let err = parse("[object]\ntype = \"wgsl\"\nfile = \"broken.wgsl\"\nfunction = \"broken_sdf\"")
        .unwrap_err();
    // naga's diagnostic points into the user's file, not the generated source.
    assert!(err.source_name.ends_with("broken.wgsl"), "{err}");
    assert_eq!((err.line, err.column), (Some(4), Some(27)), "{err}");
    let err =
        parse("[object]\ntype = \"wgsl\"\nfile = \"wrong_type.wgsl\"\nfunction = \"typed_sdf\"")
            .unwrap_err();
    assert!(err.source_name.ends_with("wrong_type.wgsl"), "{err}");
    assert_eq!(err.line, Some(4), "{err}");
    expect_error(
        "[object]\ntype = \"wgsl\"\nfile = \"blob.wgsl\"\nfunction = \"missing\"",
        Some("object.function"),
        Some(5),
        "defines no function missing",
    );
    expect_error(
        "[object]\ntype = \"wgsl\"\nfile = \"blob.wgsl\"\nfunction = \"not_a_distance\"",
        Some("object.function"),
        Some(5),
        "must have the signature fn not_a_distance(p: vec3<f32>) -> f32",
    );
    expect_error(
        "[object]\ntype = \"wgsl\"\nfile = \"blob.wgsl\"\nfunction = \"sd_sphere\"",
        Some("object.function"),
        Some(5),
        "reserved",
    );
}

#[test]
fn recursion_past_the_depth_limit() {
    let depth = 70;
    let object = format!(
        "object = {}{{ type = \"sphere\", radius = 1.0 }}{}",
        "{ type = \"round\", radius = 0.01, child = ".repeat(depth),
        " }".repeat(depth)
    );
    let err = parse(&object).unwrap_err();
    assert!(
        err.to_string().contains("nests deeper than 64 levels"),
        "{err}"
    );
    // Far deeper than that, the TOML parser's own limit answers first.
    let depth = 100_000;
    let object = format!(
        "object = {}{{ type = \"sphere\", radius = 1.0 }}{}",
        "{ type = \"round\", radius = 0.01, child = ".repeat(depth),
        " }".repeat(depth)
    );
    let err = parse(&object).unwrap_err();
    assert!(err.to_string().contains("recurse"), "{err}");
}

#[test]
fn trees_too_large_for_the_parameter_buffer() {
    let children = vec!["{ type = \"sphere\", radius = 1.0 }"; 5000].join(", ");
    let err = parse(&format!(
        "object = {{ type = \"smooth-union\", radius = 0.1, children = [{children}] }}"
    ))
    .unwrap_err();
    assert!(err.to_string().contains("parameter slots"), "{err}");
    assert_eq!(err.key.as_deref(), Some("object"));
}

#[test]
fn other_invalid_operations() {
    expect_error(
        "[object]\ntype = \"rotate\"\neuler = [0.0, 1.0, 2.0]\naxis = [0.0, 1.0, 0.0]\nchild = { type = \"sphere\", radius = 1.0 }",
        Some("object"),
        None,
        "either `euler`",
    );
    expect_error(
        "[object]\ntype = \"mirror\"\naxes = \"xw\"\nchild = { type = \"sphere\", radius = 1.0 }",
        Some("object.axes"),
        Some(4),
        "among x, y and z",
    );
    expect_error(
        "[object]\ntype = \"repeat\"\nperiod = [0.0, 0.0, 0.0]\nchild = { type = \"sphere\", radius = 1.0 }",
        Some("object.period"),
        Some(4),
        "repeats along no axis",
    );
    expect_error(
        "[object]\ntype = \"displace\"\npattern = \"sines\"\nfrequency = 1.0\namplitude = 0.1\noctaves = 3\nchild = { type = \"sphere\", radius = 1.0 }",
        Some("object.octaves"),
        Some(7),
        "only the fbm pattern",
    );
    expect_error(
        "[render]\nstep_scale = 1.5\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("render.step_scale"),
        Some(3),
        "(0, 1]",
    );
}

#[test]
fn materials_and_lights_are_checked() {
    expect_error(
        "[materials.clay]\ncolor = [0.8, 0.5, 0.3]\n[object]\ntype = \"sphere\"\nradius = 1.0\nmaterial = \"cley\"",
        Some("object.material"),
        Some(7),
        "did you mean `clay`?",
    );
    expect_error(
        "[materials.clay]\ncolor = [0.8, -0.5, 0.3]\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("materials.clay.color"),
        Some(3),
        "at least 0",
    );
    expect_error(
        "[[lights]]\nposition = [0.0, 0.0, 0.0]\n[[lights]]\nposition = [1.0, nan, 0.0]\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("lights.1.position"),
        Some(5),
        "finite",
    );
}

#[test]
fn camera_errors() {
    expect_error(
        "[camera]\ntype = \"look-at\"\nposition = [1.0, 2.0, 3.0]\ntarget = [1.0, 2.0, 3.0]\nfov = 45.0\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("camera.target"),
        Some(5),
        "must differ from the camera's position",
    );
    expect_error(
        "[camera]\ntype = \"look-at\"\nposition = [0.0, 5.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 45.0\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("camera.up"),
        None,
        "parallel to the view direction",
    );
    for fov in ["0.0", "180.0", "nan"] {
        expect_error(
            &format!("[camera]\ntype = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = {fov}\n[object]\ntype = \"sphere\"\nradius = 1.0"),
            Some("camera.fov"),
            Some(6),
            "between 0 and 180",
        );
    }
    expect_error(
        "[camera]\ntype = \"orthographic\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nheight = -1.0\n[object]\ntype = \"sphere\"\nradius = 1.0",
        Some("camera.height"),
        Some(6),
        "above 0",
    );
}

const SPHERE: &str = "[object]\ntype = \"sphere\"\nradius = 1.0";

#[test]
fn shading_settings() {
    expect_error(
        &format!("[shading]\nmodel = \"normals\"\nshadows = {{ mode = \"hard\" }}\n{SPHERE}"),
        Some("shading.shadows"),
        Some(4),
        "set shading.model = \"lit\"",
    );
    expect_error(
        &format!("[shading]\nmodel = \"flat\"\n[shading.ao]\nradius = 0.2\n{SPHERE}"),
        Some("shading.ao"),
        Some(4),
        "lit model only",
    );
    expect_error(
        &format!("[shading]\nmodel = \"lit\"\nshadows = {{ mode = \"fuzzy\" }}\n{SPHERE}"),
        Some("shading.shadows.mode"),
        Some(4),
        "unknown variant `fuzzy`, expected `hard` or `soft`",
    );
    expect_error(
        &format!("[shading]\nmodel = \"lit\"\nshadows = {{ sharpness = 0.0 }}\n{SPHERE}"),
        Some("shading.shadows.sharpness"),
        Some(4),
        "above 0",
    );
    expect_error(
        &format!("[shading]\nmodel = \"lit\"\nao = {{ taps = 0 }}\n{SPHERE}"),
        Some("shading.ao.taps"),
        Some(4),
        "between 1 and 64",
    );
    expect_error(
        &format!("[shading]\nfog = {{ color = [0.5, 0.5, 0.5], density = -1.0 }}\n{SPHERE}"),
        Some("shading.fog.density"),
        Some(3),
        "at least 0",
    );
    expect_error(
        &format!("[shading]\nbackground_top = [0.1, nan, 0.2]\n{SPHERE}"),
        Some("shading.background_top"),
        Some(3),
        "finite",
    );
}

#[test]
fn lights_and_materials() {
    expect_error(
        &format!("[[lights]]\ntype = \"directional\"\nposition = [1.0, 2.0, 3.0]\n{SPHERE}"),
        Some("lights.0.position"),
        Some(4),
        "a directional light has no position; give it a direction",
    );
    expect_error(
        &format!("[[lights]]\nintensity = 2.0\n{SPHERE}"),
        Some("lights.0"),
        Some(2),
        "a point light needs a position",
    );
    expect_error(
        &format!("[[lights]]\ntype = \"directional\"\ndirection = [0.0, 0.0, 0.0]\n{SPHERE}"),
        Some("lights.0.direction"),
        Some(4),
        "must not be zero",
    );
    expect_error(
        &format!("[[lights]]\nposition = [0.0, 1.0, 0.0]\ncolor = [1.0, -1.0, 1.0]\n{SPHERE}"),
        Some("lights.0.color"),
        Some(4),
        "at least 0",
    );
    expect_error(
        &format!("[[lights]]\ntype = \"spot\"\nposition = [0.0, 1.0, 0.0]\n{SPHERE}"),
        Some("lights.0.type"),
        Some(3),
        "expected `point` or `directional`",
    );
    expect_error(
        &format!("[materials.m]\ncolor = [1.0, 1.0, 1.0]\nexponent = 0.5\n{SPHERE}"),
        Some("materials.m.exponent"),
        Some(4),
        "at least 1",
    );
    expect_error(
        &format!("[materials.m]\ncolor = [1.0, 1.0, 1.0]\nspecular = -0.1\n{SPHERE}"),
        Some("materials.m.specular"),
        Some(4),
        "at least 0",
    );
}

#[test]
fn sampling_and_output_settings() {
    expect_error(
        &format!("[render]\nspp = 0\n{SPHERE}"),
        Some("render.spp"),
        Some(3),
        "between 1 and 1024",
    );
    expect_error(
        &format!("[render]\nfilter = \"lanczos\"\n{SPHERE}"),
        Some("render.filter"),
        Some(3),
        "expected `box` or `gaussian`",
    );
    expect_error(
        &format!("[output]\nexposure = inf\n{SPHERE}"),
        Some("output.exposure"),
        Some(3),
        "between -64 and 64",
    );
    expect_error(
        &format!("[output]\ntone_map = \"filmic\"\n{SPHERE}"),
        Some("output.tone_map"),
        Some(3),
        "expected one of `none`, `reinhard`, `aces`",
    );
}

#[test]
fn tracer_settings() {
    expect_error(
        &format!("[render]\ntracer = \"fast\"\n{SPHERE}"),
        Some("render.tracer"),
        Some(3),
        "render.tracer: unknown variant `fast`, expected `exact` or `enhanced`",
    );
    expect_error(
        &format!("[render]\ntracer = \"exatc\"\n{SPHERE}"),
        Some("render.tracer"),
        Some(3),
        "did you mean `exact`?",
    );
    for value in ["0.5", "2.0", "nan", "inf"] {
        expect_error(
            &format!("[render]\nwidth = 64\nover_relaxation = {value}\n{SPHERE}"),
            Some("render.over_relaxation"),
            Some(4),
            "must be in [1, 2)",
        );
    }
    for value in ["-0.5", "inf", "nan"] {
        expect_error(
            &format!("[render]\npixel_cone = {value}\n{SPHERE}"),
            Some("render.pixel_cone"),
            Some(3),
            "finite number of at least 0",
        );
    }
    // The edges of the ranges are accepted.
    for render in [
        "over_relaxation = 1.0",
        "over_relaxation = 1.99",
        "pixel_cone = 0.0",
    ] {
        parse(&format!("[render]\n{render}\n{SPHERE}")).unwrap();
    }
}
