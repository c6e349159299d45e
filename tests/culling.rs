//! Culled unions on the GPU: a union of many children compiled to data
//! renders what the same union in straight code renders, agrees with the
//! CPU reference (which culls the same way), counts its leaf evaluations in
//! the `evals` AOV, and compiles to a kernel whose size does not grow with
//! the number of children.

mod common;

use vkmarch::cpu;
use vkmarch::film::{Aov, AovSet};
use vkmarch::scene::Scene;

/// The bench's grid of `n` objects at 192x108, with more render keys.
fn grid(n: usize, render_keys: &str) -> String {
    vkmarch::scene::object_grid(n, 192, 108, render_keys)
}

fn aovs() -> AovSet {
    AovSet::new([
        Aov::Beauty,
        Aov::Steps,
        Aov::Termination,
        Aov::Object,
        Aov::T,
        Aov::Normal,
        Aov::Evals,
    ])
}

const MARCH: [&str; 6] = ["steps.Y", "termination.Y", "object.Y", "t.Y", "R", "N.X"];

#[test]
fn a_culled_union_renders_what_every_child_in_straight_code_renders() {
    let Some(mut session) = common::session() else {
        return;
    };
    for tracer in ["exact", "enhanced"] {
        let text = grid(
            200,
            &format!("tracer = \"{tracer}\"\nspecialize = \"never\"\ncull = \"always\""),
        );
        let culled = common::scene_from(&text);
        assert_eq!(
            culled.compiled().culled.len(),
            1,
            "{tracer}: the union is culled"
        );
        let straight = common::scene_from(&text.replace("\"always\"", "\"never\""));
        assert!(straight.compiled().culled.is_empty());
        let a = session.renderer.render(&culled, &aovs()).unwrap().frame;
        let b = session.renderer.render(&straight, &aovs()).unwrap().frame;
        // The same values in the same arithmetic: the same bits.
        assert_eq!(common::agreement(&a, &b, &MARCH, 0.0), 1.0, "{tracer}");
        let evals = |frame: &vkmarch::film::Frame| -> f64 {
            frame
                .channel("evals.Y")
                .unwrap()
                .iter()
                .map(|&e| f64::from(e))
                .sum()
        };
        // 201 children a step in straight code; the plane and a few near
        // the point culled.
        let (few, all) = (evals(&a), evals(&b));
        assert!(
            few * 20.0 < all,
            "{tracer}: {few} evaluations against {all}"
        );
    }
    common::assert_validation_clean(&session);
}

#[test]
fn shadows_and_occlusion_march_the_culled_field() {
    let Some(mut session) = common::session() else {
        return;
    };
    let text = grid(120, "specialize = \"never\"\ncull = \"always\"").replace(
        "model = \"normals\"",
        "model = \"lit\"\nambient = [0.2, 0.2, 0.2]\n\
         shadows = { mode = \"soft\", sharpness = 16.0, max_steps = 64, start = 0.01, max_distance = 100.0 }\n\
         ao = { taps = 5, radius = 0.5, strength = 1.0 }\n\
         [[lights]]\ntype = \"directional\"\ndirection = [-0.4, -1.0, 0.3]",
    );
    let culled = common::scene_from(&text);
    assert_eq!(culled.compiled().culled.len(), 1);
    let straight = common::scene_from(&text.replace("\"always\"", "\"never\""));
    let aovs = AovSet::new([Aov::Beauty, Aov::Shadow, Aov::Ao, Aov::ShadowSteps]);
    let a = session.renderer.render(&culled, &aovs).unwrap().frame;
    let b = session.renderer.render(&straight, &aovs).unwrap().frame;
    let shadowed = a
        .channel("shadow.Y")
        .unwrap()
        .iter()
        .filter(|&&s| s < 0.5)
        .count();
    assert!(shadowed > 100, "{shadowed} pixels in shadow");
    let channels = ["R", "G", "B", "shadow.Y", "ao.Y", "shadow_steps.Y"];
    assert_eq!(common::agreement(&a, &b, &channels, 0.0), 1.0);
    common::assert_validation_clean(&session);
}

#[test]
fn a_specialised_culled_kernel_agrees_with_straight_code() {
    let Some(mut session) = common::session() else {
        return;
    };
    let text = grid(300, "");
    let culled = common::scene_from(&text);
    let straight = common::scene_from(&text.replace("[camera]", "cull = \"never\"\n[camera]"));
    let a = session.renderer.render(&culled, &aovs()).unwrap().frame;
    let b = session.renderer.render(&straight, &aovs()).unwrap().frame;
    // Baked literals fold differently from values read from the data image
    // in their last bits, so a ray's last step may differ.
    let agree = common::agreement(&a, &b, &["steps.Y", "termination.Y", "object.Y"], 0.0);
    assert!(agree >= 0.999, "steps, ends and objects agree on {agree}");
    common::assert_validation_clean(&session);
}

#[test]
fn the_gpu_culls_as_the_cpu_reference_does() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(&grid(500, "specialize = \"never\""));
    let gpu = session.renderer.render(&scene, &aovs()).unwrap().frame;
    let cpu = cpu::render(&scene, &aovs(), 0).unwrap();
    let steps = common::agreement(&gpu, &cpu, &["steps.Y", "termination.Y", "object.Y"], 0.0);
    assert!(steps >= 0.999, "steps agree on {steps}");
    // The cell a point falls in and its certificate are the same f32
    // arithmetic on both, so the evaluations counted agree too.
    let evals = common::agreement(&gpu, &cpu, &["evals.Y"], 0.0);
    assert!(evals >= 0.99, "evals agree on {evals}");
    common::assert_validation_clean(&session);
}

#[test]
fn straight_code_evaluates_every_primitive_at_every_step() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::scene_from(&grid(8, ""));
    assert!(scene.compiled().culled.is_empty());
    let frame = session.renderer.render(&scene, &aovs()).unwrap().frame;
    let steps = frame.channel("steps.Y").unwrap();
    let evals = frame.channel("evals.Y").unwrap();
    for (s, e) in steps.iter().zip(evals) {
        assert_eq!(*e, 9.0 * s, "8 children and the plane a step");
    }
    common::assert_validation_clean(&session);
}

#[test]
fn four_thousand_objects_are_data_and_compile_like_sixty_four() {
    let Some(mut session) = common::session() else {
        return;
    };
    let small = common::scene_from(&grid(64, "cull = \"always\""));
    let large = common::scene_from(&grid(4096, ""));
    // The field's code reads the union's slot and header, not the children.
    assert_eq!(
        small.compiled().field_code_slots(),
        large.compiled().field_code_slots()
    );
    let words = |scene: &Scene| {
        vkmarch::assembly::compile(scene)
            .unwrap_or_else(|err| panic!("{err}"))
            .words()
            .len()
    };
    let (few, many) = (words(&small), words(&large));
    assert!(
        many.abs_diff(few) * 100 < few,
        "SPIR-V words: {few} for 64 objects, {many} for 4096"
    );
    let frame = session.renderer.render(&large, &aovs()).unwrap().frame;
    let objects = frame.channel("object.Y").unwrap();
    let seen: std::collections::BTreeSet<i64> = objects.iter().map(|&o| o as i64).collect();
    assert!(seen.len() > 1000, "{} distinct objects seen", seen.len());
    common::assert_validation_clean(&session);
}
