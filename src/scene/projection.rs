//! The camera as matrices, for the EXR header's standard `worldToCamera` and
//! `worldToNDC` attributes, so compositors can rebuild the camera. Read from
//! the camera's parameter slots, so they describe exactly what the kernel
//! traced, animated cameras included.

use glam::{Mat3, Mat4, Vec4};

use super::Scene;
use crate::shader::kernel;

/// Column-vector matrices (`p' = M * p`); OpenEXR's row-vector `M44f` is
/// their transpose, which `to_cols_array` writes in its row-major order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CameraMatrices {
    /// To OpenEXR's camera space: +x right, +y up, +z along the view.
    pub(crate) world_to_camera: Mat4,
    /// To normalized device coordinates after the homogeneous divide: (0, 0)
    /// the display window's top-left corner, (1, 1) its bottom-right.
    pub(crate) world_to_ndc: Mat4,
    /// OpenEXR's `screenWindowWidth`: the image's width on the plane at
    /// camera-space z = 1 (perspective), or in world units (orthographic).
    pub(crate) screen_window_width: f32,
    /// OpenEXR's `pixelAspectRatio`: 1 but for the tutorial camera, which
    /// stretches a non-square image (height / width).
    pub(crate) pixel_aspect: f32,
}

impl Scene {
    /// The matrices of the camera the kernel traces with, read from its
    /// slots (so at this scene's time and resolution).
    pub(crate) fn camera_matrices(&self) -> CameraMatrices {
        use kernel::camera_header as field;
        let camera = self.compiled.camera_header();
        let kind = field::KIND.get(camera) as u32;
        // The tutorial camera keeps world axes and puts its image plane at
        // z = image_plane: uv = x * image_plane / z.
        let (basis, x_scale, y_scale) = if kind == kernel::TRACE_CAMERA_TUTORIAL {
            let image_plane = field::X_SCALE.get(camera);
            (Mat3::IDENTITY, 1.0 / image_plane, 1.0 / image_plane)
        } else {
            let basis = Mat3::from_cols(
                field::RIGHT.get(camera),
                field::UP.get(camera),
                field::FORWARD.get(camera),
            );
            (
                basis,
                field::X_SCALE.get(camera),
                field::Y_SCALE.get(camera),
            )
        };
        let world_to_camera =
            Mat4::from_mat3(basis.transpose()) * Mat4::from_translation(-field::ORIGIN.get(camera));
        // uv = (x / x_scale, y / y_scale) (over z for perspective), then
        // ndc = ((u + 1) / 2, (1 - v) / 2).
        let (sx, sy) = (0.5 / x_scale, -0.5 / y_scale);
        let camera_to_ndc = if kind == kernel::TRACE_CAMERA_ORTHOGRAPHIC {
            Mat4::from_cols(
                Vec4::new(sx, 0.0, 0.0, 0.0),
                Vec4::new(0.0, sy, 0.0, 0.0),
                Vec4::new(0.0, 0.0, 1.0, 0.0),
                Vec4::new(0.5, 0.5, 0.0, 1.0),
            )
        } else {
            // w = z; the third row keeps 1 / z after the divide.
            Mat4::from_cols(
                Vec4::new(sx, 0.0, 0.0, 0.0),
                Vec4::new(0.0, sy, 0.0, 0.0),
                Vec4::new(0.5, 0.5, 0.0, 1.0),
                Vec4::new(0.0, 0.0, 1.0, 0.0),
            )
        };
        let (width, height) = (self.width() as f32, self.height() as f32);
        CameraMatrices {
            world_to_camera,
            world_to_ndc: camera_to_ndc * world_to_camera,
            screen_window_width: 2.0 * x_scale,
            pixel_aspect: (x_scale / width) / (y_scale / height),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    impl CameraMatrices {
        /// Where `p` lands in NDC (x right, y down, both in [0, 1] on screen).
        fn project(&self, p: Vec3) -> glam::Vec2 {
            let h = self.world_to_ndc * p.extend(1.0);
            glam::Vec2::new(h.x / h.w, h.y / h.w)
        }
    }

    fn scene(camera: &str, width: u32, height: u32) -> Scene {
        Scene::parse(
            &format!(
                "version = 1\n[render]\nwidth = {width}\nheight = {height}\n[camera]\n{camera}\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
            ),
            "t.toml",
        )
        .unwrap()
    }

    /// Every pixel centre's camera ray, pushed to some depth, projects back
    /// onto that pixel centre.
    fn check_round_trip(scene: &Scene) {
        let m = scene.camera_matrices();
        let (w, h) = (scene.width(), scene.height());
        let origin = Vec4::from_array(scene.compiled.params[scene.compiled.camera_slot]).truncate();
        let camera_origin = m.world_to_camera * origin.extend(1.0);
        assert!(camera_origin.truncate().length() < 1e-5, "{camera_origin}");
        for (x, y) in [(0, 0), (w - 1, 0), (w / 2, h / 3), (w - 1, h - 1)] {
            let s = crate::cpu::primary_ray(scene, x, y);
            for t in [1.0, 7.5] {
                let ndc = m.project(s.0 + s.1 * t);
                let expected =
                    glam::Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
                assert!(
                    (ndc - expected).length() < 1e-5,
                    "{x},{y}: {ndc} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn every_camera_projects_its_rays_back_onto_their_pixels() {
        check_round_trip(&scene("type = \"tutorial\"", 40, 30));
        check_round_trip(&scene("type = \"tutorial\"\nimage_plane = 2.0", 16, 16));
        check_round_trip(&scene(
            "type = \"look-at\"\nposition = [3.0, 2.0, -4.0]\ntarget = [0.0, 0.5, 0.0]\nfov = 40.0",
            64,
            36,
        ));
        check_round_trip(&scene(
            "type = \"orthographic\"\nposition = [0.0, 5.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nheight = 3.0",
            30,
            20,
        ));
    }

    /// The orbit's documented direction, seen through a right-handed top
    /// view (+x on the image's right, -z at its top): clockwise.
    #[test]
    fn a_positive_period_turns_the_orbit_clockwise_seen_from_above() {
        let top = scene(
            "type = \"look-at\"\nposition = [0.0, 10.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, -1.0]\nfov = 60.0",
            64,
            64,
        )
        .camera_matrices();
        assert!(top.project(Vec3::X).x > 0.55 && top.project(Vec3::NEG_Z).y < 0.45);
        let orbit = super::super::Camera::Orbit {
            target: [0.0; 3],
            radius: 3.0,
            elevation: 0.0,
            fov: 45.0,
            up: [0.0, 1.0, 0.0],
            period: 4.0,
            start_angle: 0.0,
        };
        let on_screen = |time: f32| match orbit.at_time(time) {
            super::super::Camera::LookAt { position, .. } => {
                top.project(Vec3::from_array(position)) - glam::Vec2::splat(0.5)
            }
            other => panic!("{other:?}"),
        };
        // a = 0 at the top of the image (-z), a = 90 on its right (+x).
        assert!(on_screen(0.0).y < -0.2 && on_screen(1.0).x > 0.2);
        for step in 0..16 {
            let (a, b) = (
                on_screen(step as f32 * 0.25),
                on_screen(step as f32 * 0.25 + 0.1),
            );
            // x right, y down: a positive cross product turns clockwise.
            assert!(a.perp_dot(b) > 0.0, "{a} -> {b}");
        }
    }

    #[test]
    fn the_screen_window_is_the_image_on_the_plane_at_distance_one() {
        let look_at = scene(
            "type = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 90.0",
            64,
            32,
        )
        .camera_matrices();
        // tan(45 degrees) = 1 above and below the axis, twice that across.
        assert!((look_at.screen_window_width - 4.0).abs() < 1e-5);
        assert_eq!(look_at.pixel_aspect, 1.0);
        let tutorial = scene("type = \"tutorial\"\nimage_plane = 2.0", 64, 32).camera_matrices();
        // uv in [-1, 1] over image_plane: 1 across at z = 1, whatever the size.
        assert!((tutorial.screen_window_width - 1.0).abs() < 1e-6);
        assert!((tutorial.pixel_aspect - 0.5).abs() < 1e-6);
        let orthographic = scene(
            "type = \"orthographic\"\nposition = [0.0, 5.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nheight = 3.0",
            30,
            20,
        )
        .camera_matrices();
        assert!((orthographic.screen_window_width - 4.5).abs() < 1e-5);
        assert!((orthographic.pixel_aspect - 1.0).abs() < 1e-6);
    }

    #[test]
    fn world_to_camera_is_openexrs_left_handed_view_of_a_right_handed_world() {
        let s = scene(
            "type = \"look-at\"\nposition = [0.0, 0.0, -5.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 60.0",
            8,
            8,
        );
        let m = s.camera_matrices().world_to_camera;
        // The target is 5 units straight ahead: +z in camera space.
        let target = m * Vec4::new(0.0, 0.0, 0.0, 1.0);
        assert!((target - Vec4::new(0.0, 0.0, 5.0, 1.0)).length() < 1e-6);
        // World +y stays up; in a right-handed world, world +x is to the
        // left of a camera looking down +z.
        assert!(
            (m * Vec4::new(1.0, 1.0, -5.0, 1.0) - Vec4::new(-1.0, 1.0, 0.0, 1.0)).length() < 1e-6
        );
        assert!((Mat3::from_mat4(m).determinant() + 1.0).abs() < 1e-6);
        // The tutorial camera keeps the world's axes: a mirror camera.
        let tutorial = scene("type = \"tutorial\"", 8, 8).camera_matrices();
        assert!((Mat3::from_mat4(tutorial.world_to_camera).determinant() - 1.0).abs() < 1e-6);
    }
}
