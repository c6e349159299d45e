//! The cameras a scene may hold, their frames, and the camera header the
//! kernel's rays start from.

use super::*;

/// `[camera]`, chosen by its `type`. Positions are world coordinates
/// (right-handed, +y up); angles are degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Camera {
    /// The tutorial's camera: `ro = position`, `rd = (uv, image_plane)`, not
    /// aspect-corrected, looking down +z. As in the tutorial, `rd` is not
    /// normalized unless `normalize` is true: then `t` is a world distance
    /// and steps cannot overshoot off-axis.
    Tutorial {
        /// The rays' origin `ro`; (0, 0, -5) by default.
        #[serde(default = "tutorial_camera_position")]
        position: [f32; 3],
        /// The z of `rd`, above 0 (1 by default): larger is a narrower view.
        #[serde(default = "one")]
        image_plane: f32,
        /// Whether `rd` is normalized (false by default, as in the tutorial).
        #[serde(default)]
        normalize: bool,
    },
    /// A pinhole camera at `position` looking at `target`, `fov` degrees
    /// vertically, aspect-correct for any resolution.
    LookAt {
        /// Where the camera is.
        position: [f32; 3],
        /// The point at the image's centre; not the position.
        target: [f32; 3],
        /// Which way is up in the image; +y by default, not along the view.
        #[serde(default = "y_up")]
        up: [f32; 3],
        /// Vertical field of view in degrees, in (0, 180); 45 by default.
        #[serde(default = "default_fov")]
        fov: f32,
    },
    /// Parallel rays along the view direction; `height` world units fill the
    /// image vertically.
    Orthographic {
        /// Where the image plane's centre is.
        position: [f32; 3],
        /// A point along the view direction; not the position.
        target: [f32; 3],
        /// Which way is up in the image; +y by default, not along the view.
        #[serde(default = "y_up")]
        up: [f32; 3],
        /// World units the image spans vertically, above 0.
        height: f32,
    },
    /// A look-at camera circling `target` at `radius`, `elevation` degrees
    /// above the plane through the target perpendicular to `up`, once every
    /// `period` seconds (a negative period turns the other way); see
    /// `Camera::at_time` for the angle convention.
    Orbit {
        /// The point circled and looked at.
        target: [f32; 3],
        /// Distance from the target, above 0.
        radius: f32,
        /// Degrees above the target's horizontal plane, in (-90, 90); 0 by
        /// default.
        #[serde(default)]
        elevation: f32,
        /// Vertical field of view in degrees, as for `look-at`; 45 by default.
        #[serde(default = "default_fov")]
        fov: f32,
        /// The axis circled around; +y by default.
        #[serde(default = "y_up")]
        up: [f32; 3],
        /// Seconds per revolution, not 0; a negative period turns the other way.
        period: f32,
        /// The angle in degrees at time 0 (0, the default, looks from -z).
        #[serde(default)]
        start_angle: f32,
    },
}

pub(super) fn y_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

// The kernel's codes, stored as floats in the parameter block.
pub(super) const CAMERA_TUTORIAL: f32 = kernel::TRACE_CAMERA_TUTORIAL as f32;
pub(super) const CAMERA_PERSPECTIVE: f32 = kernel::TRACE_CAMERA_PERSPECTIVE as f32;
pub(super) const CAMERA_ORTHOGRAPHIC: f32 = kernel::TRACE_CAMERA_ORTHOGRAPHIC as f32;

impl Camera {
    /// The right, up and forward unit vectors of a look-at frame in the
    /// right-handed world, as `gluLookAt` and Quilez's `setCamera` build
    /// them: looking down +z with +y up, world +x is on the image's left.
    pub(super) fn basis(
        position: &[f32; 3],
        target: &[f32; 3],
        up: &[f32; 3],
    ) -> (Vec3, Vec3, Vec3) {
        let forward = (Vec3::from_array(*target) - Vec3::from_array(*position)).normalize();
        let right = forward.cross(Vec3::from_array(*up)).normalize();
        let up = right.cross(forward);
        (right, up, forward)
    }

    /// The camera `time` seconds into the animation: an orbit becomes the
    /// look-at camera where it is then, the others stay as they are. The
    /// orbit's angle is `a = start_angle + 360 * time / period` degrees; with
    /// up = +y its position is `target + radius * (cos(el) sin(a), sin(el),
    /// -cos(el) cos(a))`: a = 0 looks from -z (as the tutorial camera does),
    /// a = 90 from +x. For another `up` the same holds in the frame whose
    /// "+y" is `up` and whose "-z" is -z (-y when `up` is along z) made
    /// perpendicular to `up`.
    pub fn at_time(&self, time: f32) -> Camera {
        let Camera::Orbit {
            target,
            radius,
            elevation,
            fov,
            up,
            period,
            start_angle,
        } = self
        else {
            return self.clone();
        };
        let target_point = Vec3::from_array(*target).as_dvec3();
        let up_axis = Vec3::from_array(*up).as_dvec3().normalize_or_zero();
        let reference = if up_axis.z.abs() > 0.999 {
            glam::DVec3::NEG_Y
        } else {
            glam::DVec3::NEG_Z
        };
        let back = (reference - reference.dot(up_axis) * up_axis).normalize_or_zero();
        let side = back.cross(up_axis);
        // Whole turns dropped before the sine, so long sequences keep precision.
        let turns = (f64::from(time) / f64::from(*period)).fract();
        let angle = (f64::from(*start_angle) + 360.0 * turns).to_radians();
        let elevation = f64::from(*elevation).to_radians();
        let offset =
            elevation.cos() * (angle.cos() * back + angle.sin() * side) + elevation.sin() * up_axis;
        Camera::LookAt {
            position: (target_point + f64::from(*radius) * offset)
                .as_vec3()
                .to_array(),
            target: *target,
            up: *up,
            fov: *fov,
        }
    }

    /// The camera's header (`CameraHeader`) for a `width x height` image
    /// at `time`.
    pub(crate) fn slots(
        &self,
        width: u32,
        height: u32,
        time: f32,
    ) -> [[f32; 4]; camera_header::SLOTS] {
        use camera_header as field;
        let aspect = width as f32 / height as f32;
        let mut header = [[0.0; 4]; camera_header::SLOTS];
        // A look-at frame with half extents `half * aspect` by `half`.
        let mut frame = |kind: f32, position: &[f32; 3], target, up, half: f32| {
            let (right, up, forward) = Self::basis(position, target, up);
            field::ORIGIN.set(&mut header, *position);
            field::KIND.set(&mut header, kind);
            field::RIGHT.set(&mut header, right);
            field::X_SCALE.set(&mut header, half * aspect);
            field::UP.set(&mut header, up);
            field::Y_SCALE.set(&mut header, half);
            field::FORWARD.set(&mut header, forward);
            // A pixel's side on the plane at distance 1 (or in world units).
            field::PIXEL_FOOTPRINT.set(&mut header, 2.0 * half / height as f32);
        };
        match self {
            Camera::Tutorial {
                position,
                image_plane,
                normalize,
            } => {
                field::ORIGIN.set(&mut header, *position);
                field::KIND.set(&mut header, CAMERA_TUTORIAL);
                field::X_SCALE.set(&mut header, *image_plane);
                field::Y_SCALE.set(&mut header, if *normalize { 1.0 } else { 0.0 });
                field::FORWARD.set(&mut header, Vec3::Z);
                // uv spans 2 across each side: the wider pixel side, at
                // distance `image_plane` where rays are normalized.
                let side = 2.0 / width.min(height) as f32;
                field::PIXEL_FOOTPRINT.set(
                    &mut header,
                    if *normalize {
                        side / *image_plane
                    } else {
                        side
                    },
                );
            }
            Camera::LookAt {
                position,
                target,
                up,
                fov,
            } => frame(
                CAMERA_PERSPECTIVE,
                position,
                target,
                up,
                (0.5 * fov).to_radians().tan(),
            ),
            Camera::Orthographic {
                position,
                target,
                up,
                height: view_height,
            } => frame(CAMERA_ORTHOGRAPHIC, position, target, up, 0.5 * view_height),
            Camera::Orbit { .. } => return self.at_time(time).slots(width, height, time),
        }
        header
    }

    pub(super) fn validate(&self) -> Result<(), InvalidValue> {
        match self {
            Camera::Orbit {
                target,
                radius,
                elevation,
                period,
                start_angle,
                ..
            } => {
                finite3(&["camera", "target"], target)?;
                positive(&["camera", "radius"], *radius)?;
                if !(elevation.is_finite() && elevation.abs() < 90.0) {
                    return Err(InvalidValue::at(
                        &["camera", "elevation"],
                        format!("must be between -90 and 90 degrees (exclusive), got {elevation}"),
                    ));
                }
                if !(period.is_finite() && *period != 0.0) {
                    return Err(InvalidValue::at(
                        &["camera", "period"],
                        format!("must be a finite, non-zero number of seconds, got {period}"),
                    ));
                }
                if !start_angle.is_finite() {
                    return Err(InvalidValue::at(
                        &["camera", "start_angle"],
                        format!("must be a finite number of degrees, got {start_angle}"),
                    ));
                }
                // Valid at one time, valid at all: the turn changes neither
                // the distance to the target nor the angle to `up`.
                self.at_time(0.0).validate()
            }
            Camera::Tutorial {
                position,
                image_plane,
                ..
            } => {
                finite3(&["camera", "position"], position)?;
                positive(&["camera", "image_plane"], *image_plane)
            }
            Camera::LookAt {
                position,
                target,
                up,
                ..
            }
            | Camera::Orthographic {
                position,
                target,
                up,
                ..
            } => {
                finite3(&["camera", "position"], position)?;
                finite3(&["camera", "target"], target)?;
                finite3(&["camera", "up"], up)?;
                let view = Vec3::from_array(*target) - Vec3::from_array(*position);
                if view.length() <= 1e-6 {
                    return Err(InvalidValue::at(
                        &["camera", "target"],
                        "must differ from the camera's position",
                    ));
                }
                let up_vector = Vec3::from_array(*up);
                if up_vector.length() <= 1e-6
                    || view.normalize().cross(up_vector.normalize()).length() <= 1e-4
                {
                    return Err(InvalidValue::at(
                        &["camera", "up"],
                        "must not be zero or parallel to the view direction",
                    ));
                }
                match self {
                    Camera::LookAt { fov, .. }
                        if !(fov.is_finite() && *fov > 0.0 && *fov < 180.0) =>
                    {
                        Err(InvalidValue::at(
                            &["camera", "fov"],
                            format!("must be between 0 and 180 degrees (exclusive), got {fov}"),
                        ))
                    }
                    Camera::Orthographic { height, .. } => positive(&["camera", "height"], *height),
                    _ => Ok(()),
                }
            }
        }
    }
}

pub(super) fn tutorial_camera_position() -> [f32; 3] {
    [0.0, 0.0, -5.0]
}

pub(super) fn one() -> f32 {
    1.0
}

impl Default for Camera {
    fn default() -> Self {
        Camera::Tutorial {
            position: tutorial_camera_position(),
            image_plane: 1.0,
            normalize: false,
        }
    }
}
