//! Every node kind of the scene language, rendered on the GPU and compared
//! with the CPU reference evaluating the same compiled tree: step counts
//! exact and beauty within 1e-3 on >= 99.5% of pixels. Also user WGSL, the
//! pipeline cache, and random trees that must all compile and validate.

mod common;

use vkmarch::cpu;
use vkmarch::film::AovSet;
use vkmarch::scene::Scene;

/// One scene per node kind: (name, the [object] table's TOML).
const KINDS: &[(&str, &str)] = &[
    ("sphere", "type = \"sphere\"\nradius = 1.2\ncenter = [0.1, 0.2, 0.3]"),
    ("box", "type = \"box\"\nsize = [1.6, 1.2, 1.0]"),
    ("round-box", "type = \"round-box\"\nsize = [1.6, 1.2, 1.0]\nradius = 0.2"),
    ("box-frame", "type = \"box-frame\"\nsize = [1.8, 1.6, 1.4]\nthickness = 0.1"),
    ("torus", "type = \"torus\"\nmajor_radius = 1.0\nminor_radius = 0.3"),
    ("capped-torus", "type = \"capped-torus\"\nangle = 240.0\nmajor_radius = 1.0\nminor_radius = 0.25"),
    ("link", "type = \"link\"\nlength = 0.8\nmajor_radius = 0.6\nminor_radius = 0.2"),
    ("cylinder", "type = \"cylinder\"\nradius = 0.5"),
    ("capped-cylinder", "type = \"capped-cylinder\"\nradius = 0.8\nheight = 1.6"),
    ("rounded-cylinder", "type = \"rounded-cylinder\"\nradius = 0.6\nrounding = 0.2\nheight = 1.4"),
    ("cone", "type = \"cone\"\nangle = 30.0\nheight = 1.5\ncenter = [0.0, 0.7, 0.0]"),
    ("capped-cone", "type = \"capped-cone\"\nheight = 1.5\nbottom_radius = 0.9\ntop_radius = 0.3"),
    ("capsule", "type = \"capsule\"\na = [-0.8, -0.5, 0.0]\nb = [0.8, 0.5, 0.0]\nradius = 0.4"),
    ("plane", "type = \"plane\"\nnormal = [0.0, 1.0, 0.2]\noffset = 0.8"),
    ("hex-prism", "type = \"hex-prism\"\nradius = 0.9\nheight = 1.0"),
    ("tri-prism", "type = \"tri-prism\"\nradius = 0.9\nheight = 1.0"),
    ("octahedron", "type = \"octahedron\"\nsize = 1.3"),
    ("pyramid", "type = \"pyramid\"\nheight = 1.2\ncenter = [0.0, -0.6, 0.0]"),
    ("ellipsoid", "type = \"ellipsoid\"\nradii = [1.3, 0.8, 1.0]"),
    ("revolve", "type = \"revolve\"\noffset = 0.8\nprofile = { type = \"rounded-rect\", size = [0.5, 0.9], radius = 0.1 }"),
    ("extrude", "type = \"extrude\"\ndepth = 0.6\nprofile = { type = \"hexagon\", radius = 0.9 }"),
    ("union", "type = \"union\"\nchildren = [{ type = \"sphere\", radius = 0.7, center = [-0.5, 0.0, 0.0] }, { type = \"box\", size = [1.0, 1.0, 1.0], center = [0.6, 0.0, 0.0] }]"),
    ("intersection", "type = \"intersection\"\nchildren = [{ type = \"sphere\", radius = 1.2 }, { type = \"box\", size = [1.8, 1.8, 1.8] }]"),
    ("subtraction", "type = \"subtraction\"\nchildren = [{ type = \"box\", size = [1.8, 1.8, 1.8] }, { type = \"sphere\", radius = 1.15 }, { type = \"cylinder\", radius = 0.4 }]"),
    ("xor", "type = \"xor\"\nchildren = [{ type = \"sphere\", radius = 1.0, center = [-0.4, 0.0, 0.0] }, { type = \"sphere\", radius = 1.0, center = [0.4, 0.0, 0.0] }]"),
    ("smooth-union", "type = \"smooth-union\"\nradius = 0.5\nchildren = [{ type = \"sphere\", radius = 0.7, center = [-0.6, 0.0, 0.0] }, { type = \"sphere\", radius = 0.7, center = [0.6, 0.0, 0.0] }]"),
    ("smooth-intersection", "type = \"smooth-intersection\"\nradius = 0.3\nchildren = [{ type = \"sphere\", radius = 1.2 }, { type = \"box\", size = [1.8, 1.8, 1.8] }]"),
    ("smooth-subtraction", "type = \"smooth-subtraction\"\nradius = 0.3\nchildren = [{ type = \"box\", size = [1.8, 1.8, 1.8] }, { type = \"sphere\", radius = 1.1, center = [0.0, 0.0, -0.9] }]"),
    ("chamfer-union", "type = \"chamfer-union\"\nradius = 0.3\nchildren = [{ type = \"box\", size = [1.6, 0.6, 0.6] }, { type = \"box\", size = [0.6, 1.6, 0.6] }]"),
    ("chamfer-intersection", "type = \"chamfer-intersection\"\nradius = 0.2\nchildren = [{ type = \"sphere\", radius = 1.2 }, { type = \"box\", size = [1.8, 1.8, 1.8] }]"),
    ("chamfer-subtraction", "type = \"chamfer-subtraction\"\nradius = 0.2\nchildren = [{ type = \"box\", size = [1.8, 1.8, 1.8] }, { type = \"sphere\", radius = 1.0, center = [0.0, 0.0, -0.9] }]"),
    ("round", "type = \"round\"\nradius = 0.2\nchild = { type = \"box\", size = [1.2, 1.0, 0.8] }"),
    ("onion", "type = \"onion\"\nthickness = 0.05\nchild = { type = \"onion\", thickness = 0.1, child = { type = \"sphere\", radius = 1.0 } }"),
    ("elongate", "type = \"elongate\"\nlength = [1.0, 0.4, 0.0]\nchild = { type = \"torus\", major_radius = 0.6, minor_radius = 0.2 }"),
    ("translate", "type = \"translate\"\noffset = [0.3, -0.2, 0.5]\nchild = { type = \"box\", size = [1.0, 1.0, 1.0] }"),
    ("rotate-euler", "type = \"rotate\"\neuler = [30.0, 45.0, 10.0]\nchild = { type = \"box\", size = [1.2, 1.2, 1.2] }"),
    ("rotate-axis", "type = \"rotate\"\naxis = [1.0, 1.0, 0.0]\nangle = 60.0\nchild = { type = \"capped-cylinder\", radius = 0.5, height = 1.8 }"),
    ("scale", "type = \"scale\"\nfactor = 1.5\nchild = { type = \"octahedron\", size = 0.8 }"),
    ("scale-axes", "type = \"scale\"\nfactor = [1.6, 0.8, 1.0]\nchild = { type = \"sphere\", radius = 0.8 }"),
    ("repeat", "type = \"repeat\"\nperiod = [1.0, 1.0, 0.0]\nchild = { type = \"sphere\", radius = 0.3 }"),
    ("repeat-limited", "type = \"repeat\"\nperiod = [0.7, 0.7, 0.0]\ncount = [2, 1, 0]\nchild = { type = \"box\", size = [0.4, 0.4, 0.4] }"),
    ("mirror", "type = \"mirror\"\naxes = \"x\"\nchild = { type = \"sphere\", radius = 0.5, center = [0.7, 0.3, 0.0] }"),
    ("polar-repeat", "type = \"polar-repeat\"\ncount = 6\nchild = { type = \"sphere\", radius = 0.25, center = [1.0, 0.0, 0.0] }"),
    ("twist", "type = \"twist\"\nrate = 60.0\nextent = 0.8\nchild = { type = \"box\", size = [1.0, 2.0, 1.0] }"),
    ("bend", "type = \"bend\"\nrate = 40.0\nextent = 1.2\nchild = { type = \"box\", size = [2.0, 0.4, 0.6] }"),
    ("displace-sines", "type = \"displace\"\npattern = \"sines\"\nfrequency = 5.0\namplitude = 0.1\nchild = { type = \"sphere\", radius = 1.0 }"),
    ("displace-fbm", "type = \"displace\"\npattern = \"fbm\"\nfrequency = 2.0\namplitude = 0.2\noctaves = 4\nchild = { type = \"sphere\", radius = 1.0 }"),
];

fn scene_for(object: &str) -> Scene {
    let text = format!(
        "version = 1\n[render]\nwidth = 96\nheight = 96\nmax_steps = 96\n[camera]\ntype = \"tutorial\"\nposition = [0.0, 0.0, -2.5]\n[shading]\nmodel = \"normals\"\n[object]\n{object}\n"
    );
    Scene::parse(&text, "kind.toml").unwrap_or_else(|err| panic!("{err}\n{text}"))
}

#[test]
fn every_node_kind_matches_the_cpu_reference() {
    let Some(mut session) = common::session() else {
        return;
    };
    let mut failures = Vec::new();
    for (name, object) in KINDS {
        let scene = scene_for(object);
        let gpu = session.renderer.render(&scene, &AovSet::all()).unwrap();
        let cpu = cpu::render(&scene, &AovSet::all(), 0).unwrap();
        let steps = common::agreement(&gpu.frame, &cpu, &["steps.Y"], 0.0);
        let beauty = common::agreement(&gpu.frame, &cpu, &["R", "G", "B", "A"], 1e-3);
        let hits = gpu.summary.hits;
        eprintln!("{name:>22}: steps {steps:.4}, beauty {beauty:.4}, {hits} hits");
        if steps < 0.995 || beauty < 0.995 || hits == 0 {
            failures.push(format!(
                "{name}: steps {steps}, beauty {beauty}, {hits} hits"
            ));
        }
    }
    common::assert_validation_clean(&session);
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn parameter_changes_reuse_the_pipeline() {
    let Some(mut session) = common::session() else {
        return;
    };
    // The generic kernel reads its values from buffers (a specialised one
    // bakes them in: tests/specialize.rs).
    let generic = |node: &str| {
        scene_for(node)
            .with_values(&[("render.specialize", "never".into())])
            .unwrap()
    };
    let small = generic("type = \"sphere\"\nradius = 0.5");
    let large = generic("type = \"sphere\"\nradius = 1.5");
    let boxed = generic("type = \"box\"\nsize = [1.0, 1.0, 1.0]");
    let a = session.renderer.render(&small, &AovSet::all()).unwrap();
    let b = session.renderer.render(&large, &AovSet::all()).unwrap();
    assert_eq!(
        session.renderer.cached_pipelines(),
        1,
        "a new radius must not recompile"
    );
    assert!(b.summary.hits > 4 * a.summary.hits);
    session.renderer.render(&boxed, &AovSet::all()).unwrap();
    assert_eq!(session.renderer.cached_pipelines(), 2);
    common::assert_validation_clean(&session);
}

#[test]
fn the_pipeline_cache_keeps_the_most_recently_used_kernels() {
    let Some(mut session) = common::session_with(vkmarch::render::RenderOptions {
        pipeline_cache: 2,
        ..Default::default()
    }) else {
        return;
    };
    let sphere = scene_for("type = \"sphere\"\nradius = 0.5");
    let boxed = scene_for("type = \"box\"\nsize = [1.0, 1.0, 1.0]");
    let octahedron = scene_for("type = \"octahedron\"\nsize = 1.0");
    let first = session.renderer.render(&sphere, &AovSet::all()).unwrap();
    session.renderer.render(&boxed, &AovSet::all()).unwrap();
    // The sphere is used again, so the box is the one evicted by the third.
    session.renderer.render(&sphere, &AovSet::all()).unwrap();
    session
        .renderer
        .render(&octahedron, &AovSet::all())
        .unwrap();
    assert_eq!(session.renderer.cached_pipelines(), 2);
    assert_eq!(session.renderer.compiled_pipelines(), 3);
    let again = session.renderer.render(&sphere, &AovSet::all()).unwrap();
    assert_eq!(
        session.renderer.compiled_pipelines(),
        3,
        "the sphere stayed"
    );
    session.renderer.render(&boxed, &AovSet::all()).unwrap();
    assert_eq!(
        session.renderer.compiled_pipelines(),
        4,
        "the box was evicted"
    );
    assert_eq!(first.summary.hits, again.summary.hits);
    common::assert_validation_clean(&session);
}

/// A scene whose object is `function` from tests/data/blob.wgsl.
fn user_scene(render: &str, function: &str) -> Scene {
    let text = format!(
        "version = 1\n[render]\n{render}\n[camera]\ntype = \"tutorial\"\nposition = [0.0, 0.0, -2.5]\n[shading]\nmodel = \"normals\"\n[object]\ntype = \"wgsl\"\nfile = \"blob.wgsl\"\nfunction = \"{function}\"\n"
    );
    Scene::parse_in(
        &text,
        "user.toml",
        vkmarch::scene::Format::Toml,
        &common::repo_path("tests/data"),
    )
    .unwrap()
}

#[test]
fn user_wgsl_traces_like_the_built_in_sphere() {
    let Some(mut session) = common::session() else {
        return;
    };
    // The exact loop: the enhanced tracer bounds the built-in sphere but not
    // user WGSL, which would change the steps of rays that miss.
    let exact = |scene: Scene| {
        scene
            .with_values(&[("render.tracer", "exact".into())])
            .unwrap()
    };
    let user = exact(user_scene(
        "width = 96\nheight = 96\nmax_steps = 96",
        "user_sphere",
    ));
    let builtin = exact(scene_for("type = \"sphere\"\nradius = 1.0"));
    let a = session
        .renderer
        .render(&user, &AovSet::all())
        .unwrap()
        .frame;
    let b = session
        .renderer
        .render(&builtin, &AovSet::all())
        .unwrap()
        .frame;
    // The same arithmetic, but compiled from different expressions, so the
    // driver may fuse or reorder it differently: agreement to float precision.
    let steps = common::agreement(&a, &b, &["steps.Y"], 0.0);
    let beauty = common::agreement(&a, &b, &["R", "G", "B", "A"], 1e-4);
    assert!(
        steps >= 0.999 && beauty >= 0.999,
        "steps {steps}, beauty {beauty}"
    );
    assert!(
        cpu::render(&user, &AovSet::all(), 0).is_err(),
        "the CPU cannot run WGSL"
    );
    common::assert_validation_clean(&session);
}

/// A deterministic xorshift, so failures reproduce.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn value(&mut self, low: f32, high: f32) -> f32 {
        low + (high - low) * (self.next() % 10_000) as f32 / 10_000.0
    }
}

/// A random tree drawn from every node kind above, nested up to `depth`.
fn random_tree(rng: &mut Rng, depth: usize) -> String {
    let leaves: Vec<&str> = KINDS[..21].iter().map(|(_, t)| *t).collect();
    if depth == 0 || rng.below(3) == 0 {
        let leaf = leaves[rng.below(leaves.len())];
        return format!("{{ {} }}", leaf.replace('\n', ", "));
    }
    match rng.below(5) {
        0 => {
            let ops = [
                "union",
                "intersection",
                "subtraction",
                "xor",
                "smooth-union",
                "smooth-intersection",
                "smooth-subtraction",
                "chamfer-union",
                "chamfer-intersection",
                "chamfer-subtraction",
            ];
            let op = ops[rng.below(ops.len())];
            let n = 1 + rng.below(3);
            let children: Vec<String> = (0..n).map(|_| random_tree(rng, depth - 1)).collect();
            let radius = if op.contains('-') && op != "xor" {
                format!("radius = {}, ", rng.value(0.05, 0.5))
            } else {
                String::new()
            };
            format!(
                "{{ type = \"{op}\", {radius}children = [{}] }}",
                children.join(", ")
            )
        }
        _ => {
            let wrappers = [
                format!("type = \"round\", radius = {}", rng.value(0.01, 0.2)),
                format!("type = \"onion\", thickness = {}", rng.value(0.01, 0.2)),
                "type = \"elongate\", length = [0.2, 0.0, 0.3]".to_owned(),
                format!("type = \"translate\", offset = [{}, 0.1, -0.2]", rng.value(-1.0, 1.0)),
                format!("type = \"rotate\", euler = [{}, 20.0, 0.0]", rng.value(0.0, 90.0)),
                "type = \"rotate\", axis = [0.0, 1.0, 1.0], angle = 35.0".to_owned(),
                format!("type = \"scale\", factor = {}", rng.value(0.5, 2.0)),
                "type = \"scale\", factor = [1.0, 2.0, 0.5]".to_owned(),
                "type = \"repeat\", period = [2.0, 0.0, 2.0]".to_owned(),
                "type = \"repeat\", period = [1.5, 1.5, 0.0], count = [1, 2, 0]".to_owned(),
                "type = \"mirror\", axes = \"xz\"".to_owned(),
                format!("type = \"polar-repeat\", count = {}", 1 + rng.below(12)),
                format!("type = \"twist\", rate = {}", rng.value(-90.0, 90.0)),
                format!("type = \"bend\", rate = {}, extent = 2.0", rng.value(-45.0, 45.0)),
                "type = \"displace\", pattern = \"sines\", frequency = 4.0, amplitude = 0.05".to_owned(),
                "type = \"displace\", pattern = \"fbm\", frequency = 3.0, amplitude = 0.1, octaves = 3".to_owned(),
            ];
            let wrapper = &wrappers[rng.below(wrappers.len())];
            format!("{{ {wrapper}, child = {} }}", random_tree(rng, depth - 1))
        }
    }
}

#[test]
fn random_trees_of_every_kind_compile_and_validate() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for case in 0..300 {
        let tree = random_tree(&mut rng, 5);
        let text = format!("version = 1\nobject = {tree}\n");
        let scene = Scene::parse(&text, "random.toml")
            .unwrap_or_else(|err| panic!("case {case} does not load: {err}\n{text}"));
        if let Err(err) = vkmarch::assembly::compile(&scene) {
            panic!(
                "case {case}: generated code does not compile: {err}\n{}",
                scene.compiled().wgsl
            );
        }
    }
}

#[test]
fn materials_and_lights_match_the_cpu_reference() {
    let Some(mut session) = common::session() else {
        return;
    };
    let text = "version = 1\n[render]\nwidth = 96\nheight = 96\n[camera]\ntype = \"tutorial\"\nposition = [0.0, 0.0, -3.0]\nnormalize = true\n[shading]\nmodel = \"tutorial-diffuse\"\ncolor = [0.2, 0.2, 0.2]\n[materials.red]\ncolor = [1.0, 0.1, 0.1]\n[materials.blue]\ncolor = [0.1, 0.2, 1.0]\n[[lights]]\nposition = [3.0, -4.0, 8.0]\n[[lights]]\nposition = [-3.0, 2.0, 6.0]\nintensity = 0.5\n[object]\ntype = \"union\"\nchildren = [{ type = \"sphere\", radius = 0.6, center = [-0.6, 0.0, 0.0], material = \"red\" }, { type = \"box\", size = [0.9, 0.9, 0.9], center = [0.6, 0.0, 0.0], material = \"blue\" }, { type = \"sphere\", radius = 0.3, center = [0.0, 0.7, 0.0] }]\n";
    let scene = Scene::parse(text, "materials.toml").unwrap();
    let (gpu, cpu) = common::render_both(&mut session, &scene);
    assert!(common::agreement(&gpu, &cpu, &["R", "G", "B", "object.Y"], 1e-3) >= 0.995);
    // Each object shows its own albedo's hue.
    let (r, b, object) = (
        gpu.channel("R").unwrap(),
        gpu.channel("B").unwrap(),
        gpu.channel("object.Y").unwrap(),
    );
    let lit = |id: f32| (0..r.len()).filter(move |&i| object[i] == id && r[i] + b[i] > 0.05);
    assert!(lit(0.0).count() > 50 && lit(0.0).all(|i| r[i] > b[i]));
    assert!(lit(1.0).count() > 50 && lit(1.0).all(|i| b[i] > r[i]));
    common::assert_validation_clean(&session);
}

#[test]
fn the_march_stays_bounded_whatever_the_user_field_returns() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = user_scene("width = 32\nheight = 32\nmax_steps = 50", "nan_field");
    let rendered = session.renderer.render(&scene, &AovSet::all()).unwrap();
    let steps = rendered.frame.channel("steps.Y").unwrap();
    let termination = rendered.frame.channel("termination.Y").unwrap();
    assert!(steps.iter().all(|s| *s == 50.0));
    assert!(
        termination.iter().all(|t| *t == 2.0),
        "every ray runs out of steps"
    );
    common::assert_validation_clean(&session);
}

fn camera_scene(camera: &str, width: u32, height: u32) -> Scene {
    let text = format!(
        "version = 1\n[render]\nwidth = {width}\nheight = {height}\nmax_steps = 128\n[camera]\n{camera}\n[shading]\nmodel = \"normals\"\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
    );
    Scene::parse(&text, "camera.toml").unwrap()
}

#[test]
fn look_at_and_orthographic_cameras() {
    let Some(mut session) = common::session() else {
        return;
    };
    let look_at =
        "type = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 40.0";
    let ortho = "type = \"orthographic\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nheight = 3.0";
    for camera in [look_at, ortho] {
        // Odd sizes put a pixel centre on the axis; 2:1 checks aspect correction.
        let scene = camera_scene(camera, 161, 81);
        let (gpu, cpu) = common::render_both(&mut session, &scene);
        assert!(common::agreement(&gpu, &cpu, &["steps.Y", "R", "G", "B", "Z"], 1e-3) >= 0.995);
        let alpha = gpu.channel("A").unwrap();
        let depth = gpu.channel("Z").unwrap();
        let centre = 40 * 161 + 80;
        assert!(
            (depth[centre] - 4.0).abs() < 1e-3,
            "{camera}: depth {}",
            depth[centre]
        );
        // The sphere is round on screen: as many pixels wide as high.
        let row: usize = (0..161).filter(|x| alpha[40 * 161 + x] == 1.0).count();
        let column: usize = (0..81).filter(|y| alpha[y * 161 + 80] == 1.0).count();
        assert!(
            row.abs_diff(column) <= 1,
            "{camera}: {row} wide, {column} high"
        );
        if camera == ortho {
            // 3 world units fill 81 rows: the unit sphere spans 2/3 of them.
            assert!((column as f32 - 81.0 * 2.0 / 3.0).abs() <= 1.0, "{column}");
        } else {
            // Angular radius asin(1/5) against a 20-degree half field of view.
            let expected = 81.0 * (1f32 / 24f32.sqrt()) / 20f32.to_radians().tan();
            assert!(
                (column as f32 - expected).abs() <= 2.0,
                "{column} vs {expected}"
            );
        }
    }
    common::assert_validation_clean(&session);
}
