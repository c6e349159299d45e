//! The four seed presets against an independent implementation of the
//! tutorial: its GLSL written out literally in Rust (no vkmarch code), at the
//! tutorial's 720x720. Step counts must agree on >= 99.9% of pixels and the
//! beauty within 1e-3 on >= 99.9%.

mod common;

use glam::Vec3;
use vkmarch::film::AovSet;

/// The tutorial's shader, stage by stage, as it is written.
mod tutorial {
    use glam::Vec3;

    #[derive(Clone, Copy, PartialEq)]
    pub enum Stage {
        Flat,
        Normals,
        Diffuse,
        Displaced,
    }

    fn distance_from_sphere(p: Vec3, c: Vec3, r: f32) -> f32 {
        (p - c).length() - r
    }

    fn map_the_world(stage: Stage, p: Vec3) -> f32 {
        let sphere_0 = distance_from_sphere(p, Vec3::ZERO, 1.0);
        if stage == Stage::Displaced {
            let displacement = (5.0 * p.x).sin() * (5.0 * p.y).sin() * (5.0 * p.z).sin() * 0.25;
            sphere_0 + displacement
        } else {
            sphere_0
        }
    }

    fn calculate_normal(stage: Stage, p: Vec3) -> Vec3 {
        let small_step = Vec3::new(0.001, 0.0, 0.0);
        let xyy = Vec3::new(small_step.x, small_step.y, small_step.y);
        let yxy = Vec3::new(small_step.y, small_step.x, small_step.y);
        let yyx = Vec3::new(small_step.y, small_step.y, small_step.x);
        let gradient_x = map_the_world(stage, p + xyy) - map_the_world(stage, p - xyy);
        let gradient_y = map_the_world(stage, p + yxy) - map_the_world(stage, p - yxy);
        let gradient_z = map_the_world(stage, p + yyx) - map_the_world(stage, p - yyx);
        Vec3::new(gradient_x, gradient_y, gradient_z).normalize()
    }

    /// `ray_march`, also returning how many times it called `map_the_world`.
    pub fn ray_march(stage: Stage, ro: Vec3, rd: Vec3) -> (Vec3, u32) {
        let mut total_distance_traveled = 0.0f32;
        const NUMBER_OF_STEPS: i32 = 32;
        const MINIMUM_HIT_DISTANCE: f32 = 0.001;
        const MAXIMUM_TRACE_DISTANCE: f32 = 1000.0;
        for i in 0..NUMBER_OF_STEPS {
            let current_position = ro + total_distance_traveled * rd;
            let distance_to_closest = map_the_world(stage, current_position);
            if distance_to_closest < MINIMUM_HIT_DISTANCE {
                let colour = match stage {
                    Stage::Flat => Vec3::new(1.0, 0.0, 0.0),
                    Stage::Normals => calculate_normal(stage, current_position) * 0.5 + 0.5,
                    Stage::Diffuse | Stage::Displaced => {
                        let normal = calculate_normal(stage, current_position);
                        let light_position = Vec3::new(2.0, -5.0, 3.0);
                        let direction_to_light = (current_position - light_position).normalize();
                        let diffuse_intensity = 0.0f32.max(normal.dot(direction_to_light));
                        Vec3::new(1.0, 0.0, 0.0) * diffuse_intensity
                    }
                };
                return (colour, i as u32 + 1);
            }
            if total_distance_traveled > MAXIMUM_TRACE_DISTANCE {
                return (Vec3::ZERO, i as u32 + 1);
            }
            total_distance_traveled += distance_to_closest;
        }
        (Vec3::ZERO, NUMBER_OF_STEPS as u32)
    }

    /// `main` for the fragment at pixel (x, y) of a `size` x `size` image whose
    /// row 0 is the top: OpenGL's vUV has v = 0 at the bottom row.
    pub fn fragment(stage: Stage, x: u32, y: u32, width: u32, height: u32) -> (Vec3, u32) {
        let v_uv = glam::Vec2::new(
            (x as f32 + 0.5) / width as f32,
            (height as f32 - (y as f32 + 0.5)) / height as f32,
        );
        let uv = v_uv * 2.0 - 1.0;
        let camera_position = Vec3::new(0.0, 0.0, -5.0);
        let ro = camera_position;
        let rd = Vec3::new(uv.x, uv.y, 1.0);
        ray_march(stage, ro, rd)
    }
}

use tutorial::Stage;

fn check_stage(preset: &str, stage: Stage) {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::load_scene(preset);
    assert_eq!((scene.width(), scene.height()), (720, 720));
    let rendered = session.renderer.render(&scene, &AovSet::all()).unwrap();
    common::assert_validation_clean(&session);
    let frame = &rendered.frame;
    let steps = frame.channel("steps.Y").unwrap();
    let (r, g, b) = (
        frame.channel("R").unwrap(),
        frame.channel("G").unwrap(),
        frame.channel("B").unwrap(),
    );

    let (mut same_steps, mut close_beauty, mut hits) = (0usize, 0usize, 0usize);
    for y in 0..720 {
        for x in 0..720 {
            let i = (y * 720 + x) as usize;
            let (colour, count) = tutorial::fragment(stage, x, y, 720, 720);
            same_steps += usize::from(steps[i] == count as f32);
            let gpu = Vec3::new(r[i], g[i], b[i]);
            close_beauty += usize::from((gpu - colour).abs().max_element() <= 1e-3);
            hits += usize::from(frame.channel("A").unwrap()[i] == 1.0);
        }
    }
    let pixels = (720 * 720) as f64;
    let steps_share = same_steps as f64 / pixels;
    let beauty_share = close_beauty as f64 / pixels;
    eprintln!("{preset}: steps identical on {steps_share:.6}, beauty within 1e-3 on {beauty_share:.6}, {hits} hits");
    assert!(
        steps_share >= 0.999,
        "{preset}: steps agree on only {steps_share}"
    );
    assert!(
        beauty_share >= 0.999,
        "{preset}: beauty agrees on only {beauty_share}"
    );
    // The sphere covers about pi * (1/sqrt(24))^2 / 4 of the square image.
    let expected_hits = std::f64::consts::PI / 24.0 / 4.0 * pixels;
    assert!(
        (hits as f64 - expected_hits).abs() < 0.15 * expected_hits,
        "{preset}: {hits} hit pixels, expected about {expected_hits:.0}"
    );
}

#[test]
fn stage_1_flat_matches_the_tutorial() {
    check_stage("examples/seed/flat.toml", Stage::Flat);
}

#[test]
fn stage_2_normals_match_the_tutorial() {
    check_stage("examples/seed/normals.toml", Stage::Normals);
}

#[test]
fn stage_3_diffuse_matches_the_tutorial() {
    check_stage("examples/seed/diffuse.toml", Stage::Diffuse);
}

#[test]
fn stage_4_displaced_matches_the_tutorial() {
    check_stage("examples/seed/displaced.toml", Stage::Displaced);
}
