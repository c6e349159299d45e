//! Animation: keyframe interpolation, `[[animate]]` validation and its
//! errors, the orbit camera, and on the GPU that sequences are deterministic,
//! that a sequence's frame is the still at its time, and that user WGSL sees
//! the time.

mod common;

use vkmarch::film::{AovSet, Frame};
use vkmarch::job::RenderRequest;
use vkmarch::scene::animate::{Animation, Interpolation, Key, KeyValue};
use vkmarch::scene::{Camera, Format, Scene, SceneError};
use vkmarch::sequence;

fn animation(keys: Vec<Key>, interpolation: Interpolation) -> Animation {
    Animation {
        path: "object.radius".into(),
        keys,
        interpolation,
    }
}

fn number(value: Option<KeyValue>) -> f32 {
    match value {
        Some(KeyValue::Number(x)) => x,
        other => panic!("not a number: {other:?}"),
    }
}

fn numbers(value: Option<KeyValue>) -> Vec<f32> {
    match value {
        Some(KeyValue::Array(xs)) => xs,
        other => panic!("not an array: {other:?}"),
    }
}

#[test]
fn linear_interpolation() {
    let ramp = animation(
        vec![
            Key(1.0, KeyValue::Number(2.0)),
            Key(3.0, KeyValue::Number(6.0)),
            Key(4.0, KeyValue::Number(5.0)),
        ],
        Interpolation::Linear,
    );
    assert_eq!(number(ramp.value_at(1.0)), 2.0);
    assert_eq!(number(ramp.value_at(1.5)), 3.0);
    assert_eq!(number(ramp.value_at(2.0)), 4.0);
    assert_eq!(number(ramp.value_at(3.0)), 6.0);
    assert_eq!(number(ramp.value_at(3.75)), 5.25);
    assert_eq!(number(ramp.value_at(4.0)), 5.0);
}

#[test]
fn smooth_interpolation_eases_in_and_out() {
    let ease = animation(
        vec![
            Key(0.0, KeyValue::Number(0.0)),
            Key(2.0, KeyValue::Number(8.0)),
        ],
        Interpolation::Smooth,
    );
    // smoothstep(u) = u^2 (3 - 2u): 0.25 -> 0.15625, 0.5 -> 0.5, 0.75 -> 0.84375
    assert_eq!(number(ease.value_at(0.5)), 8.0 * 0.15625);
    assert_eq!(number(ease.value_at(1.0)), 4.0);
    assert_eq!(number(ease.value_at(1.5)), 8.0 * 0.84375);
    assert_eq!(number(ease.value_at(2.0)), 8.0);
    // At rest at both keys: a tiny step moves it far less than linearly.
    assert!(number(ease.value_at(0.01)) < 0.01 * 4.0 * 0.1);
}

#[test]
fn values_hold_outside_the_keys() {
    for interpolation in [Interpolation::Linear, Interpolation::Smooth] {
        let keyed = animation(
            vec![
                Key(1.0, KeyValue::Number(-3.0)),
                Key(2.0, KeyValue::Number(7.0)),
            ],
            interpolation,
        );
        assert_eq!(number(keyed.value_at(-100.0)), -3.0);
        assert_eq!(number(keyed.value_at(0.999)), -3.0);
        assert_eq!(number(keyed.value_at(2.001)), 7.0);
        assert_eq!(number(keyed.value_at(1e9)), 7.0);
    }
    let single = animation(vec![Key(5.0, KeyValue::Number(9.0))], Interpolation::Linear);
    assert_eq!(number(single.value_at(0.0)), 9.0);
    assert_eq!(number(single.value_at(10.0)), 9.0);
}

#[test]
fn arrays_interpolate_per_component() {
    let path = animation(
        vec![
            Key(0.0, KeyValue::Array(vec![0.0, 10.0, -2.0])),
            Key(4.0, KeyValue::Array(vec![4.0, 2.0, 2.0])),
        ],
        Interpolation::Linear,
    );
    assert_eq!(numbers(path.value_at(1.0)), vec![1.0, 8.0, -1.0]);
    assert_eq!(numbers(path.value_at(-1.0)), vec![0.0, 10.0, -2.0]);
    assert_eq!(numbers(path.value_at(9.0)), vec![4.0, 2.0, 2.0]);
    let smooth = Animation {
        interpolation: Interpolation::Smooth,
        ..path
    };
    assert_eq!(numbers(smooth.value_at(1.0)), vec![0.625, 8.75, -1.375]);
}

const BASE: &str = r#"version = 1
[render]
width = 32
height = 24
max_steps = 64
[camera]
type = "look-at"
position = [0.0, 0.0, -5.0]
target = [0.0, 0.0, 0.0]
fov = 40.0
[[lights]]
position = [2.0, 3.0, -4.0]
[materials.red]
color = [1.0, 0.0, 0.0]
[object]
type = "union"
[[object.children]]
type = "sphere"
radius = 1.0
material = "red"
[[object.children]]
type = "box"
center = [2.0, 0.0, 0.0]
size = [1.0, 1.0, 1.0]
"#;

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::parse_in(
        text,
        "anim.toml",
        Format::Toml,
        &common::repo_path("tests/data"),
    )
}

fn animated(entries: &str) -> Result<Scene, SceneError> {
    parse(&format!("{BASE}{entries}"))
}

/// The 1-based line of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[track_caller]
fn expect_error(entries: &str, key: &str, line_needle: &str, message: &[&str]) {
    let err = animated(entries).expect_err(entries);
    let shown = err.to_string();
    assert_eq!(err.key.as_deref(), Some(key), "{shown}");
    let text = format!("{BASE}{entries}");
    assert_eq!(err.line, Some(line_of(&text, line_needle)), "{shown}");
    for part in message {
        assert!(shown.contains(part), "{shown:?} lacks {part:?}");
    }
    assert!(!shown.contains('\n'), "one line: {shown:?}");
}

#[test]
fn animated_values_reach_every_section() {
    let scene = animated(
        r#"
[[animate]]
path = "camera.position"
keys = [[0.0, [0.0, 0.0, -5.0]], [2.0, [0.0, 2.0, -5.0]]]
[[animate]]
path = "lights.0.position.1"
keys = [[0.0, 3.0], [1.0, 5.0]]
[[animate]]
path = "object.children.0.radius"
keys = [[0.0, 1.0], [2.0, 0.5]]
interpolation = "smooth"
[[animate]]
path = "object.children.1.center"
keys = [[0.0, [2.0, 0.0, 0.0]], [4.0, [-2.0, 0.0, 0.0]]]
[[animate]]
path = "materials.red.color"
keys = [[0.0, [1.0, 0.0, 0.0]], [2.0, [0.0, 0.0, 1.0]]]
[[animate]]
path = "shading.background"
keys = [[0.0, [0.0, 0.0, 0.0]], [2.0, [0.2, 0.4, 0.6]]]
"#,
    )
    .unwrap();
    assert_eq!(scene.time(), 0.0);
    let at = scene.at_time(1.0).unwrap();
    assert_eq!(at.time(), 1.0);
    let file = at.file();
    assert_eq!(
        file.camera,
        Camera::LookAt {
            position: [0.0, 1.0, -5.0],
            target: [0.0, 0.0, 0.0],
            up: [0.0, 1.0, 0.0],
            fov: 40.0
        }
    );
    assert_eq!(file.lights[0].position, Some([2.0, 5.0, -4.0]));
    let json = serde_json::to_value(&file.object).unwrap();
    assert_eq!(json["children"][0]["radius"], 0.75);
    assert_eq!(
        json["children"][1]["center"],
        serde_json::json!([1.0, 0.0, 0.0])
    );
    assert_eq!(file.materials["red"].color, Some([0.5, 0.0, 0.5]));
    assert_eq!(file.shading.background, [0.1, 0.2, 0.3]);
    // The camera's origin slot follows the animated position.
    let origin = at.compiled().params[at.compiled().camera_slot];
    assert_eq!(&origin[..3], &[0.0, 1.0, -5.0]);
    // Numbers only: the compiled kernel is the same, so is the pipeline.
    assert_eq!(
        at.compiled().structure_key(),
        scene.compiled().structure_key()
    );
    assert_ne!(at.compiled().params, scene.compiled().params);
    // Evaluating from an evaluated scene gives the same scene.
    assert_eq!(at.at_time(0.0).unwrap(), scene);
    assert_eq!(scene.at_time(1.0).unwrap(), at);
}

#[test]
fn at_time_keeps_resolution_overrides() {
    let scene = animated("[[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, 40.0], [1.0, 60.0]]\n")
        .unwrap()
        .with_values(&[("render.width", 17.into()), ("render.height", 9.into())])
        .unwrap();
    let at = scene.at_time(0.5).unwrap();
    assert_eq!((at.width(), at.height()), (17, 9));
    // x scale = tan(fov / 2) * aspect at fov 50
    let slot = at.compiled().params[at.compiled().camera_slot + 1];
    let expected = 25f32.to_radians().tan() * 17.0 / 9.0;
    assert!((slot[3] - expected).abs() < 1e-6, "{slot:?}");
    assert!(scene.at_time(f32::NAN).is_err());
}

#[test]
fn unknown_paths_are_named() {
    expect_error(
        "[[animate]]\npath = \"object.children.0.raduis\"\nkeys = [[0.0, 1.0]]\n",
        "animate.0.path",
        "path = \"object.children.0.raduis\"",
        &[
            "no value at `object.children.0.raduis`",
            "did you mean `radius`?",
        ],
    );
    expect_error(
        "[[animate]]\npath = \"lights.3.position\"\nkeys = [[0.0, [1.0, 2.0, 3.0]]]\n",
        "animate.0.path",
        "path = \"lights.3.position\"",
        &["`lights` has 1 entries"],
    );
    expect_error(
        "[[animate]]\npath = \"camera\"\nkeys = [[0.0, 1.0]]\n",
        "animate.0.path",
        "path = \"camera\"",
        &["`camera` is a table"],
    );
    expect_error(
        "[[animate]]\npath = \"object.children.0.material\"\nkeys = [[0.0, 1.0]]\n",
        "animate.0.path",
        "path = \"object.children.0.material\"",
        &["not a number or an array of numbers"],
    );
}

#[test]
fn only_scene_content_can_be_animated() {
    for path in [
        "render.width",
        "version",
        "output.png_transfer",
        "animate.0.keys",
    ] {
        expect_error(
            &format!("[[animate]]\npath = \"{path}\"\nkeys = [[0.0, 100.0]]\n"),
            "animate.0.path",
            &format!("path = \"{path}\""),
            &["cannot be animated", "`camera`, `lights`"],
        );
    }
}

#[test]
fn key_values_must_match_the_target() {
    let entries = "[[animate]]\npath = \"camera.position\"\nkeys = [\n  [0.0, [0.0, 0.0, -5.0]],\n  [1.0, [0.0, 1.0]],\n]\n";
    expect_error(
        entries,
        "animate.0.keys.1",
        "[1.0, [0.0, 1.0]]",
        &[
            "the value is an array of 2 numbers",
            "`camera.position` holds an array of 3 numbers",
        ],
    );
    expect_error(
        "[[animate]]\npath = \"camera.position.2\"\nkeys = [[0.0, [0.0, 0.0, -5.0]]]\n",
        "animate.0.keys.0",
        "keys = ",
        &["holds a number"],
    );
    expect_error(
        "[[animate]]\npath = \"camera.fov\"\nkeys = []\n",
        "animate.0.keys",
        "keys = ",
        &["at least one"],
    );
    expect_error(
        "[[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, nan]]\n",
        "animate.0.keys.0",
        "keys = ",
        &["finite"],
    );
    let err = animated("[[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, \"wide\"]]\n")
        .expect_err("a string value");
    assert!(
        err.to_string().contains("a number or an array of numbers"),
        "{err}"
    );
}

#[test]
fn key_times_must_increase() {
    let entries = "[[animate]]\npath = \"camera.fov\"\nkeys = [\n  [0.0, 40.0],\n  [2.0, 50.0],\n  [1.0, 60.0],\n]\n";
    expect_error(
        entries,
        "animate.0.keys.2",
        "[1.0, 60.0]",
        &["increase strictly: 1 follows 2"],
    );
    let repeated = "[[animate]]\npath = \"camera.fov\"\nkeys = [[1.0, 40.0], [1.0, 50.0]]\n";
    expect_error(repeated, "animate.0.keys.1", "keys = ", &["1 follows 1"]);
}

#[test]
fn a_value_invalid_at_some_time_names_the_animation() {
    let entries = "[[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, 40.0], [1.0, 50.0]]\n[[animate]]\npath = \"object.children.0.radius\"\nkeys = [[0.0, 1.0], [2.0, -1.0]]\n";
    let scene = animated(entries).expect("valid at t = 0");
    assert!(scene.at_time(0.5).is_ok());
    let err = scene.at_time(1.5).unwrap_err();
    let shown = err.to_string();
    assert_eq!(err.key.as_deref(), Some("animate.1.keys"), "{shown}");
    let text = format!("{BASE}{entries}");
    assert_eq!(
        err.line,
        Some(line_of(&text, "keys = [[0.0, 1.0], [2.0, -1.0]]")),
        "{shown}"
    );
    for part in ["at t = 1.5 s", "object.children.0.radius", "above 0"] {
        assert!(shown.contains(part), "{shown:?} lacks {part:?}");
    }
    // Made invalid through another key: the camera reaches its target.
    let err = animated(
        "[[animate]]\npath = \"camera.position\"\nkeys = [[0.0, [0.0, 0.0, -5.0]], [1.0, [0.0, 0.0, 0.0]]]\n",
    )
    .unwrap()
    .at_time(1.0)
    .unwrap_err();
    assert_eq!(err.key.as_deref(), Some("animate.0.keys"), "{err}");
    assert!(
        err.to_string()
            .contains("at t = 1 s, camera.target: must differ"),
        "{err}"
    );
    // Invalid at t = 0 already: the load fails the same way.
    let err =
        animated("[[animate]]\npath = \"camera.fov\"\nkeys = [[-1.0, 170.0], [1.0, 190.0]]\n")
            .unwrap_err();
    assert_eq!(err.key.as_deref(), Some("animate.0.keys"), "{err}");
    assert!(err.to_string().contains("at t = 0 s, camera.fov"), "{err}");
}

/// A value no entry animates, bad in the file as written (or by an
/// override), is the file's error alone: no animation is named for it,
/// where every entry once was; a value made bad through another key names
/// the entries of that key's section only.
#[test]
fn an_error_names_only_the_animations_that_touch_its_key() {
    let entries = "[[animate]]\npath = \"object.children.0.radius\"\nkeys = [[0.0, 1.0], [2.0, 1.5]]\n[[animate]]\npath = \"lights.0.position\"\nkeys = [[0.0, [2.0, 2.0, -2.0]], [1.0, [-2.0, 2.0, -2.0]]]\n";
    let scene = animated(entries).unwrap();
    let fov: vkmarch::scene::overrides::Override = "camera.fov=500".parse().unwrap();
    let err = scene.with_overrides(&[fov]).unwrap_err();
    let shown = err.to_string();
    assert_eq!(
        shown,
        "--set camera.fov=500: camera.fov: must be between 0 and 180 degrees (exclusive), got 500"
    );
    assert!(!shown.contains("animate"), "{shown}");
    // Two camera entries and one on the object: a camera that reaches its
    // target names the camera's entries, not the object's.
    let err = animated(
        "[[animate]]\npath = \"camera.position\"\nkeys = [[0.0, [0.0, 0.0, -5.0]], [1.0, [0.0, 0.0, 0.0]]]\n\
         [[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, 40.0], [1.0, 50.0]]\n\
         [[animate]]\npath = \"object.children.0.radius\"\nkeys = [[0.0, 1.0], [1.0, 1.2]]\n",
    )
    .unwrap()
    .at_time(1.0)
    .unwrap_err();
    let shown = err.to_string();
    assert!(
        shown.contains("(animated by animate.0, animate.1): must differ"),
        "{shown}"
    );
    assert!(!shown.contains("animate.2"), "{shown}");
}

#[test]
fn the_same_path_twice_is_rejected() {
    let entries = "[[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, 40.0]]\n[[animate]]\npath = \"camera.fov\"\nkeys = [[0.0, 50.0]]\n";
    let err = animated(entries).unwrap_err();
    assert_eq!(err.key.as_deref(), Some("animate.1.path"), "{err}");
    // The second entry's path: the fifth line of the entries.
    assert_eq!(err.line, Some(BASE.lines().count() + 5), "{err}");
    assert!(
        err.to_string().contains("animated by animate.0 already"),
        "{err}"
    );
}

fn orbit(extra: &str) -> String {
    format!(
        "version = 1\n[render]\nwidth = 32\nheight = 24\nmax_steps = 64\n[camera]\ntype = \"orbit\"\ntarget = [1.0, 0.5, -2.0]\nradius = 4.0\nelevation = 30.0\nfov = 45.0\nperiod = 8.0\n{extra}\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
    )
}

fn camera_origin(scene: &Scene) -> [f32; 3] {
    let slot = scene.compiled().params[scene.compiled().camera_slot];
    assert_eq!(slot[3], 1.0, "a perspective camera");
    [slot[0], slot[1], slot[2]]
}

#[track_caller]
fn assert_close(a: [f32; 3], b: [f32; 3]) {
    assert!(
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5),
        "{a:?} vs {b:?}"
    );
}

#[test]
fn orbit_camera_positions() {
    let scene = parse(&orbit("")).unwrap();
    let (cos, sin) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
    // a = 0: on the target's -z side, raised by the elevation.
    let start = [1.0, 0.5 + 4.0 * sin, -2.0 - 4.0 * cos];
    assert_close(camera_origin(&scene), start);
    // A quarter period later, a = 90: on its +x side.
    let quarter = [1.0 + 4.0 * cos, 0.5 + 4.0 * sin, -2.0];
    assert_close(camera_origin(&scene.at_time(2.0).unwrap()), quarter);
    let Camera::LookAt {
        position, target, ..
    } = scene.file().camera.at_time(2.0)
    else {
        panic!("an orbit is a look-at camera at each time");
    };
    assert_close(position, quarter);
    assert_eq!(target, [1.0, 0.5, -2.0]);
    // A whole period later it is back; a negative period goes the other way;
    // start_angle shifts the start.
    assert_close(camera_origin(&scene.at_time(8.0).unwrap()), start);
    let backwards = parse(&orbit("").replace("period = 8.0", "period = -8.0")).unwrap();
    let minus_x = [1.0 - 4.0 * cos, 0.5 + 4.0 * sin, -2.0];
    assert_close(camera_origin(&backwards.at_time(2.0).unwrap()), minus_x);
    let turned = parse(&orbit("start_angle = 90.0")).unwrap();
    assert_close(camera_origin(&turned), quarter);
    // It looks at the target: the forward slot points from origin to target.
    let at = scene.at_time(2.0).unwrap();
    let forward = at.compiled().params[at.compiled().camera_slot + 3];
    let expected = glam::Vec3::from_array([1.0, 0.5, -2.0]) - glam::Vec3::from_array(quarter);
    assert_close(
        [forward[0], forward[1], forward[2]],
        expected.normalize().to_array(),
    );
}

#[test]
fn json_scenes_animate_the_same_way() {
    let toml = parse(&orbit(
        "[[animate]]\npath = \"camera.radius\"\nkeys = [[0.0, 4.0], [1.0, 6.0]]",
    ))
    .unwrap();
    let json = serde_json::to_string(toml.file()).unwrap();
    assert!(
        json.contains("\"animate\":[{\"path\":\"camera.radius\""),
        "{json}"
    );
    let from_json =
        Scene::parse_in(&json, "anim.json", Format::Json, std::path::Path::new(".")).unwrap();
    assert_eq!(from_json.file(), toml.file());
    assert_eq!(
        from_json.at_time(0.5).unwrap().compiled().params,
        toml.at_time(0.5).unwrap().compiled().params
    );
    // Without animations the file serialises as before: no `animate` key.
    let still = serde_json::to_string(parse(&orbit("")).unwrap().file()).unwrap();
    assert!(!still.contains("animate"), "{still}");
}

#[test]
fn the_orbit_example_compiles_once() {
    let scene = common::load_scene("examples/orbit.toml");
    assert!(!scene.file().animate.is_empty());
    for time in [0.7, 2.0, 3.9, 100.0] {
        let at = scene.at_time(time).unwrap();
        assert_eq!(
            at.compiled().structure_key(),
            scene.compiled().structure_key()
        );
        assert_ne!(at.compiled().params, scene.compiled().params, "t = {time}");
    }
}

#[test]
fn orbit_camera_errors() {
    for (bad, key, message) in [
        ("radius = 4.0", "radius = 0.0", "above 0"),
        ("elevation = 30.0", "elevation = 90.0", "between -90 and 90"),
        ("period = 8.0", "period = 0.0", "non-zero"),
        ("fov = 45.0", "fov = 180.0", "between 0 and 180"),
    ] {
        let text = orbit("").replace(bad, key);
        let err = parse(&text).unwrap_err();
        let name = key.split(' ').next().unwrap();
        assert_eq!(err.key, Some(format!("camera.{name}")), "{err}");
        assert_eq!(err.line, Some(line_of(&text, key)), "{err}");
        assert!(err.to_string().contains(message), "{err}");
    }
    let err = parse(&orbit("up = [0.0, 0.0, 0.0]")).unwrap_err();
    assert_eq!(err.key.as_deref(), Some("camera.up"), "{err}");
}

/// The tiny orbit scene with an animated radius, at 32x24.
fn sequence_scene() -> Scene {
    parse(&orbit(
        "[shading]\nmodel = \"normals\"\n[[animate]]\npath = \"object.radius\"\nkeys = [[0.0, 0.6], [0.25, 1.2]]\ninterpolation = \"smooth\"",
    ))
    .unwrap()
}

#[track_caller]
fn assert_bit_identical(a: &Frame, b: &Frame) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (x, y): (Vec<_>, Vec<_>) = (a.named_channels().collect(), b.named_channels().collect());
    assert_eq!(x.len(), y.len());
    for ((name, x), (other, y)) in x.into_iter().zip(y) {
        assert_eq!(name, other);
        let same = x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "channel {name} differs");
    }
}

fn render_sequence(session: &mut vkmarch::job::Session, scene: &Scene, fps: f32) -> Vec<Frame> {
    (0..4)
        .map(|k| {
            let at = scene.at_time(k as f32 / fps).unwrap();
            session.renderer.render(&at, &AovSet::all()).unwrap().frame
        })
        .collect()
}

#[test]
fn sequences_are_deterministic_and_compile_once() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = sequence_scene();
    let first = render_sequence(&mut session, &scene, 24.0);
    assert_eq!(
        session.renderer.cached_pipelines(),
        1,
        "frames differ in numbers only"
    );
    let second = render_sequence(&mut session, &scene, 24.0);
    for (a, b) in first.iter().zip(&second) {
        assert_bit_identical(a, b);
    }
    // And the frames do move: the radius grows, the camera turns.
    let hits = |f: &Frame| {
        f.channel("A")
            .unwrap()
            .iter()
            .filter(|a| **a == 1.0)
            .count()
    };
    assert!(hits(&first[3]) > hits(&first[0]), "the sphere grows");
    common::assert_validation_clean(&session);
}

fn read_exr_channels(path: &std::path::Path) -> Vec<(String, Vec<u32>)> {
    common::exr_channel_bits(&common::read_exr(path))
}

#[test]
fn a_sequence_frame_is_the_still_at_its_time() {
    let Some(mut session) = common::session() else {
        return;
    };
    let dir = common::scratch_dir("sequence-frame");
    let scene = sequence_scene();
    let template = RenderRequest {
        png: Some(dir.join("f_##.png")),
        ..RenderRequest::new(scene.clone(), AovSet::all(), dir.join("f_##.exr"))
    };
    let frames = sequence::frame_requests(&template, "0..3".parse().unwrap(), 12.0).unwrap();
    let names: Vec<_> = frames
        .iter()
        .map(|f| {
            f.request
                .exr
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(names, ["f_00.exr", "f_01.exr", "f_02.exr"]);
    assert_eq!(frames[2].request.scene.time(), 2.0 / 12.0);
    let mut done = Vec::new();
    sequence::render(&mut session, &frames, &mut |_, _| {}, |n, f, _| {
        done.push((n, f.frame))
    })
    .unwrap();
    assert_eq!(done, [(1, 0), (2, 1), (3, 2)]);
    assert_eq!(session.renderer.cached_pipelines(), 1, "compiled once");
    common::assert_validation_clean(&session);

    // The still in a fresh session: nothing carries over from earlier frames.
    let Some(mut fresh) = common::session() else {
        return;
    };
    let still = RenderRequest {
        scene: scene.at_time(2.0 / 12.0).unwrap(),
        exr: dir.join("still.exr"),
        png: Some(dir.join("still.png")),
        ..template
    };
    fresh.render_to_files(&still).unwrap();
    common::assert_validation_clean(&fresh);
    let frame = read_exr_channels(&dir.join("f_02.exr"));
    assert_eq!(
        frame.len(),
        vkmarch::film::Aov::ALL
            .iter()
            .map(|a| a.channels().len())
            .sum::<usize>(),
        "every AOV channel"
    );
    assert!(
        frame == read_exr_channels(&dir.join("still.exr")),
        "frame 2 differs from the still"
    );
    assert_eq!(
        std::fs::read(dir.join("f_02.png")).unwrap(),
        std::fs::read(dir.join("still.png")).unwrap()
    );
    assert!(
        frame != read_exr_channels(&dir.join("f_00.exr")),
        "the frames move"
    );
}

#[test]
fn user_wgsl_sees_the_time() {
    let Some(mut session) = common::session() else {
        return;
    };
    let text = "version = 1\n[render]\nwidth = 33\nheight = 33\nmax_steps = 96\n[shading]\nmodel = \"normals\"\n[object]\ntype = \"wgsl\"\nfile = \"pulse.wgsl\"\nfunction = \"pulse\"\n";
    let scene = parse(text).unwrap();
    let centre = 16 * 33 + 16;
    let depth_at = |session: &mut vkmarch::job::Session, time: f32| {
        let at = scene.at_time(time).unwrap();
        let frame = session.renderer.render(&at, &AovSet::all()).unwrap().frame;
        frame.channel("Z").unwrap()[centre]
    };
    // The tutorial camera at z = -5 looks down +z: depth 5 - (1 + 0.5 t).
    let (start, later) = (depth_at(&mut session, 0.0), depth_at(&mut session, 1.0));
    assert!((start - 4.0).abs() < 2e-3, "t = 0: depth {start}");
    assert!((later - 3.5).abs() < 2e-3, "t = 1: depth {later}");
    assert_eq!(
        session.renderer.cached_pipelines(),
        1,
        "the time is a push constant"
    );
    common::assert_validation_clean(&session);
}
