//! Tracer policy: the numbers the enhanced tracer works with for a scene
//! (a pixel's cone per unit of `t`, the hit threshold's growth with it and
//! the sphere outside which no ray can hit), read from the compiled camera
//! and field, so that the push constants and the CPU tracer get the same.

use glam::Vec3;

use super::{Scene, Tracer};
use crate::shader::kernel::{self, camera_header};

impl Scene {
    /// The radius of a pixel's cone per unit of the ray parameter `t`: half
    /// the pixel's narrower side at `t = 1`, read from the camera's slots so
    /// it follows resolution overrides and the orbit. Tutorial camera:
    /// neighbouring rays' `rd = (uv, image_plane)` differ by 2 / width or
    /// 2 / height in uv, so their points at `t` by `t` times that whatever
    /// `|rd|` is: 1 / max(width, height); with `normalize`, `t` is a
    /// distance and that is divided by `image_plane`. Perspective: the y
    /// scale (tan of half the field of view) / height, x being the same for
    /// square pixels. Orthographic: 0, as its rays do not spread. These are
    /// the cone at the image's centre; off-axis the true cone is narrower.
    pub(crate) fn cone_slope(&self) -> f32 {
        let camera = self.compiled.camera_header();
        let (width, height) = (self.width() as f32, self.height() as f32);
        match camera_header::KIND.get(camera) as u32 {
            kernel::TRACE_CAMERA_TUTORIAL => {
                let half = 1.0 / width.max(height);
                if camera_header::Y_SCALE.get(camera) == 1.0 {
                    half / camera_header::X_SCALE.get(camera)
                } else {
                    half
                }
            }
            kernel::TRACE_CAMERA_PERSPECTIVE => camera_header::Y_SCALE.get(camera) / height,
            _ => 0.0,
        }
    }

    /// What the enhanced tracer's hit threshold grows by per unit of `t`:
    /// `pixel_cone * cone_slope`, for the push constants and the CPU alike.
    pub fn hit_cone(&self) -> f32 {
        self.file.render.pixel_cone * self.cone_slope()
    }

    /// The sphere outside which the enhanced tracer's rays can meet no hit,
    /// as (centre, radius): the field's bound (`sdf::bounds`) grown by the
    /// largest hit threshold a ray can see inside it. Rays that miss it
    /// evaluate nothing; the others start where they enter it and miss where
    /// they leave it. None for the exact loop, which keeps the tutorial's
    /// steps, and for fields with no finite bound.
    pub fn march_bound(&self) -> Option<(Vec3, f32)> {
        if self.file.render.tracer != Tracer::Enhanced {
            return None;
        }
        let (ir, params) = (&self.compiled.ir, &self.compiled.params);
        let epsilon = self.file.render.hit_epsilon;
        let mut bound = crate::sdf::bounds::bounding_sphere(ir, params, epsilon)?;
        let cone = self.hit_cone();
        if cone == 0.0 {
            return Some(bound);
        }
        // The threshold at t is cone * t, and inside the sphere t is at most
        // the far side's distance over the shortest ray direction (|rd| >=
        // image_plane for the tutorial camera, 1 for normalized rays). The
        // margin grows the sphere, so iterate to a margin that covers it.
        let camera = self.compiled.camera_header();
        let shortest = match camera_header::KIND.get(camera) as u32 {
            kernel::TRACE_CAMERA_TUTORIAL if camera_header::Y_SCALE.get(camera) != 1.0 => {
                camera_header::X_SCALE.get(camera).min(1.0)
            }
            _ => 1.0,
        };
        let origin = camera_header::ORIGIN.get(camera);
        for _ in 0..8 {
            let reach = (origin.distance(bound.0) + bound.1) / shortest;
            let margin = epsilon.max(cone * reach);
            let grown = crate::sdf::bounds::bounding_sphere(ir, params, margin)?;
            let settled = grown.1 <= bound.1 * (1.0 + 1e-6);
            bound = grown;
            if settled {
                return Some(bound);
            }
        }
        None
    }
}
