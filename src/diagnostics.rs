//! The diagnostics summary of a render, read like a lint: how many rays ran
//! out of steps, where the field is not a distance (its gradient above 1, so
//! the tracer may step through the surface), how often it did, and which
//! setting to change. Printed after each render and written to the stats JSON.

use serde::Serialize;

use crate::film::{Aov, Frame, Termination};

/// A gradient this far above 1 counts as the field overstating distances.
pub const OVERSTATED_GRADIENT: f32 = 1.05;

/// Shares at or below this are not worth a line of advice: 0.1% of the
/// pixels (of the hits, for the gradient), so one stray pixel in a
/// 480x360 frame (1 in 172,800) says nothing, while 173 would.
pub const NOTICEABLE: f64 = 0.001;

/// The AOVs the diagnostics read. Every render traces them, asked for or
/// not (the first four are the plane every kernel writes; the rest one
/// more plane), so the lint speaks whatever a file holds; only those asked
/// for reach a file.
pub const LINT_AOVS: [Aov; 8] = [
    Aov::Steps,
    Aov::T,
    Aov::Residual,
    Aov::Termination,
    Aov::Grad,
    Aov::Overshoot,
    Aov::Eps,
    Aov::Cost,
];

/// A ray out of steps whose last distance is more than this many times the
/// hit threshold was not closing in on a surface.
pub const FAR_FROM_A_SURFACE: f32 = 10.0;

/// Step and termination totals over every primary ray of a render.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TraceSummary {
    /// Primary rays counted: one per pixel.
    pub pixels: u64,
    /// Their step counts, summed.
    pub total_steps: u64,
    /// The largest step count of any of them.
    pub max_steps_used: u32,
    /// Rays that hit a surface.
    pub hits: u64,
    /// Rays that ran out of steps.
    pub out_of_steps: u64,
}

impl TraceSummary {
    /// Counts one ray from its `steps` and `termination` AOV samples.
    pub(crate) fn add(&mut self, steps: f32, termination: f32) {
        let steps = steps as u32;
        self.pixels += 1;
        self.total_steps += u64::from(steps);
        self.max_steps_used = self.max_steps_used.max(steps);
        match Termination::from_code(termination) {
            Some(Termination::Hit) => self.hits += 1,
            Some(Termination::OutOfSteps) => self.out_of_steps += 1,
            _ => {}
        }
    }

    /// Summarises planes of step counts and termination codes.
    pub fn from_planes(steps: &[f32], termination: &[f32]) -> Self {
        let mut summary = Self::default();
        for (s, t) in steps.iter().zip(termination) {
            summary.add(*s, *t);
        }
        summary
    }

    /// Adds `other`'s rays, e.g. another tile's.
    pub(crate) fn merge(&mut self, other: &Self) {
        self.pixels += other.pixels;
        self.total_steps += other.total_steps;
        self.max_steps_used = self.max_steps_used.max(other.max_steps_used);
        self.hits += other.hits;
        self.out_of_steps += other.out_of_steps;
    }

    /// Mean step count per ray; 0 for no rays.
    pub fn mean_steps(&self) -> f64 {
        self.total_steps as f64 / self.pixels.max(1) as f64
    }

    /// The share of rays that hit, 0..1.
    pub fn hit_fraction(&self) -> f64 {
        self.hits as f64 / self.pixels.max(1) as f64
    }

    /// The share of rays that ran out of steps, 0..1.
    pub fn out_of_steps_fraction(&self) -> f64 {
        self.out_of_steps as f64 / self.pixels.max(1) as f64
    }
}

/// The march settings the advice refers to, from a scene or read back from
/// a file's header.
#[derive(Debug, Clone, PartialEq)]
pub struct MarchSettings {
    /// The primary ray's step budget (`render.max_steps`).
    pub max_steps: u32,
    /// The hit threshold (`render.hit_epsilon`).
    pub hit_epsilon: f32,
    /// The distance past which a ray misses (`render.max_distance`).
    pub max_distance: f32,
    /// The factor each step is scaled by (`render.step_scale`).
    pub step_scale: f32,
    /// The Lipschitz bound the steps are divided by.
    pub lipschitz: f32,
}

/// Diagnostics counted band by band, for renders that never hold the whole frame.
#[derive(Debug, Clone)]
pub struct DiagnosticsTally {
    render: MarchSettings,
    pixels: u64,
    hits: u64,
    out_of_steps: u64,
    /// Rays out of steps far from any surface, and their `t` range.
    far_out_of_steps: u64,
    far_t: Option<(f32, f32)>,
    has_residual: bool,
    farthest_hit: Option<f32>,
    near_misses: u64,
    overstated: u64,
    worst: f32,
    has_gradient: bool,
    has_termination: bool,
    overshoots: Option<u64>,
    overshot_pixels: u64,
    sdf_evaluations: Option<u64>,
}

impl DiagnosticsTally {
    /// Nothing counted yet, for a render with `render`.
    pub fn new(render: MarchSettings) -> Self {
        Self {
            render,
            pixels: 0,
            hits: 0,
            out_of_steps: 0,
            far_out_of_steps: 0,
            far_t: None,
            has_residual: false,
            farthest_hit: None,
            near_misses: 0,
            overstated: 0,
            worst: 0.0,
            has_gradient: false,
            has_termination: false,
            overshoots: None,
            overshot_pixels: 0,
            sdf_evaluations: None,
        }
    }

    /// Counts the pixels of `frame` (a whole frame or one band of it).
    pub fn add(&mut self, frame: &Frame) {
        let termination = frame.channel("termination.Y");
        let residual = frame.channel("residual.Y");
        let gradient = frame.channel("grad.Y");
        let t = frame.channel("t.Y");
        let eps = frame.channel("eps.Y");
        self.has_gradient |= gradient.is_some();
        self.has_termination |= termination.is_some();
        self.has_residual |= residual.is_some() && termination.is_some();
        self.pixels += frame.pixel_count() as u64;
        let code = |i: usize| termination.and_then(|t| Termination::from_code(t[i]));
        let widen = |range: Option<(f32, f32)>, v: f32| match range {
            _ if !v.is_finite() => range,
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
            None => Some((v, v)),
        };
        for i in 0..frame.pixel_count() {
            match code(i) {
                Some(Termination::Hit) => {
                    self.hits += 1;
                    if let Some(t) = t {
                        self.farthest_hit =
                            widen(self.farthest_hit.map(|f| (f, f)), t[i]).map(|(_, hi)| hi);
                    }
                    if let Some(g) = gradient {
                        self.worst = self.worst.max(g[i]);
                        if g[i] > OVERSTATED_GRADIENT {
                            self.overstated += 1;
                        }
                    }
                }
                Some(Termination::OutOfSteps) => {
                    self.out_of_steps += 1;
                    // Far from any surface: the last distance well above
                    // the hit threshold in force there.
                    let threshold = eps.map_or(self.render.hit_epsilon, |e| e[i]);
                    if residual.is_some_and(|r| r[i] > FAR_FROM_A_SURFACE * threshold) {
                        self.far_out_of_steps += 1;
                        if let Some(t) = t {
                            self.far_t = widen(self.far_t, t[i]);
                        }
                    }
                }
                // Only rays that passed max_distance: the enhanced tracer's
                // misses also end where they leave the scene's bound.
                Some(Termination::Miss)
                    if residual.is_some_and(|r| r[i] < 10.0 * self.render.hit_epsilon)
                        && t.is_none_or(|t| t[i] > self.render.max_distance) =>
                {
                    self.near_misses += 1;
                }
                _ => {}
            }
        }
        // Saturating: `inspect` feeds these from files, whose values may be
        // anything (a float as u64 saturates, and a sum of those overflows).
        let total = |band: &[f32]| {
            band.iter()
                .fold(0u64, |sum, v| sum.saturating_add(*v as u64))
        };
        if let Some(band) = frame.channel("overshoot.Y") {
            self.overshot_pixels += band.iter().filter(|v| **v > 0.0).count() as u64;
            let sum = total(band);
            self.overshoots = Some(self.overshoots.unwrap_or(0).saturating_add(sum));
        }
        if let Some(band) = frame.channel("cost.Y") {
            let sum = total(band);
            self.sdf_evaluations = Some(self.sdf_evaluations.unwrap_or(0).saturating_add(sum));
        }
    }

    /// Takes hits and rays out of steps from `summary` (the kernel's own
    /// counts, always written) when the frame had no termination AOV to
    /// count them from.
    pub fn with_summary(mut self, summary: &TraceSummary) -> Self {
        if !self.has_termination {
            self.hits = summary.hits;
            self.out_of_steps = summary.out_of_steps;
        }
        self
    }

    /// The summary of everything counted, with its advice.
    pub fn finish(self) -> Diagnostics {
        let share = |n: u64| n as f64 / self.pixels.max(1) as f64;
        let mut diagnostics = Diagnostics {
            pixels: self.pixels,
            hits: self.hits,
            out_of_steps_fraction: share(self.out_of_steps),
            far_out_of_steps_fraction: self.has_residual.then(|| share(self.far_out_of_steps)),
            far_out_of_steps_t: self.far_t.map(|(lo, hi)| [lo, hi]),
            farthest_hit_t: self.farthest_hit,
            overstated_fraction: self
                .has_gradient
                .then(|| self.overstated as f64 / self.hits.max(1) as f64),
            worst_gradient: self.has_gradient.then_some(self.worst),
            overshoots: self.overshoots,
            overshot_fraction: self
                .overshoots
                .map(|_| self.overshot_pixels as f64 / self.pixels.max(1) as f64),
            near_misses: self.near_misses,
            sdf_evaluations: self.sdf_evaluations,
            advice: Vec::new(),
        };
        diagnostics.advice = diagnostics.advise(&self.render);
        diagnostics
    }
}

/// The lint's findings over a frame, as printed after a render and written
/// to the stats JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Pixels counted.
    pub pixels: u64,
    /// Pixels whose primary ray hit a surface.
    pub hits: u64,
    /// Share of pixels whose primary ray used its whole step budget.
    pub out_of_steps_fraction: f64,
    /// Of those, the share of pixels whose ray ran out of steps far from
    /// any surface (its last distance over [`FAR_FROM_A_SURFACE`] times the
    /// hit threshold): marching through empty space, as rays that graze a
    /// floor toward the horizon do; absent without the `residual` and
    /// `termination` AOVs.
    pub far_out_of_steps_fraction: Option<f64>,
    /// The least and greatest `t` those rays had reached.
    pub far_out_of_steps_t: Option<[f32; 2]>,
    /// The greatest `t` of any hit.
    pub farthest_hit_t: Option<f32>,
    /// Share of hits whose gradient is above [`OVERSTATED_GRADIENT`];
    /// absent without the `grad` AOV.
    pub overstated_fraction: Option<f64>,
    /// The largest gradient of any hit; absent without the `grad` AOV.
    pub worst_gradient: Option<f32>,
    /// Steps from outside a surface to inside it, over every primary ray;
    /// absent without the `overshoot` AOV.
    pub overshoots: Option<u64>,
    /// Share of pixels whose primary ray stepped through a surface at least
    /// once; absent without the `overshoot` AOV.
    pub overshot_fraction: Option<f64>,
    /// Misses that passed the maximum distance still close to a surface.
    pub near_misses: u64,
    /// SDF evaluations of every ray of every pixel (march, normals, shadow
    /// rays, occlusion taps, every sample); absent without the `cost` AOV.
    pub sdf_evaluations: Option<u64>,
    /// What to change, one line each; empty when nothing needs changing.
    pub advice: Vec<String>,
}

fn percent(share: f64) -> String {
    format!("{:.2}%", share * 100.0)
}

/// A distance to three significant digits, as advice quotes it.
fn short(v: f32) -> String {
    if !v.is_finite() || v == 0.0 {
        return v.to_string();
    }
    let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

impl Diagnostics {
    /// Summarises `frame`, rendered with `render` (a
    /// [`Scene`](crate::scene::Scene) converts into the settings it renders
    /// with); uses the diagnostics AOVs where the frame has them.
    pub fn of(frame: &Frame, render: impl Into<MarchSettings>) -> Self {
        Self::with_settings(frame, &render.into())
    }

    /// Summarises `frame`, rendered with `render`.
    pub fn with_settings(frame: &Frame, render: &MarchSettings) -> Self {
        let mut tally = DiagnosticsTally::new(render.clone());
        tally.add(frame);
        tally.finish()
    }

    fn advise(&self, render: &MarchSettings) -> Vec<String> {
        let mut advice = Vec::new();
        let far = self.far_out_of_steps_fraction.unwrap_or(0.0);
        let near = self.out_of_steps_fraction - far;
        if near > NOTICEABLE {
            let which = if self.far_out_of_steps_fraction.is_some() {
                " close to a surface"
            } else {
                ""
            };
            advice.push(format!(
                "{} of pixels ran out of steps{which}: raise render.max_steps (now {}) or render.hit_epsilon (now {})",
                percent(near),
                render.max_steps,
                render.hit_epsilon
            ));
        }
        if far > NOTICEABLE {
            let farthest = self.farthest_hit_t.map_or_else(String::new, |t| {
                format!(" toward the farthest hit, t = {}", short(t))
            });
            let reached = self
                .far_out_of_steps_t
                .map_or_else(String::new, |[lo, hi]| {
                    format!(
                        " (these rays had reached t = {} .. {})",
                        short(lo),
                        short(hi)
                    )
                });
            advice.push(format!(
                "{} of pixels ran out of steps far from any surface, their steps shrinking slowly as rays grazing a floor toward the horizon do: lower render.max_distance (now {}){farthest}{reached}, or raise render.max_steps (now {})",
                percent(far),
                render.max_distance,
                render.max_steps
            ));
        }
        if let (Some(share), Some(worst)) = (self.overstated_fraction, self.worst_gradient) {
            // Steps are d * multiplier: safe while multiplier * gradient <= 1.
            let multiplier = render.step_scale / render.lipschitz;
            if share > NOTICEABLE && worst * multiplier > 1.0 {
                advice.push(format!(
                    "{} of hits see a gradient above {OVERSTATED_GRADIENT} (worst {worst:.3}): the field overstates distances; set render.lipschitz = {:.3} (now {}) or render.step_scale = {:.3}",
                    percent(share),
                    worst,
                    render.lipschitz,
                    (render.step_scale / (worst * multiplier)).min(1.0),
                ));
            }
        }
        if let (Some(overshoots), Some(share)) = (self.overshoots, self.overshot_fraction) {
            if share > NOTICEABLE {
                advice.push(format!(
                    "{overshoots} step(s) went through a surface ({} of pixels): lower render.step_scale (now {})",
                    percent(share),
                    render.step_scale
                ));
            }
        }
        if self.near_misses as f64 > NOTICEABLE * self.pixels as f64 {
            advice.push(format!(
                "{} rays passed render.max_distance (now {}) still near a surface: raise it",
                self.near_misses, render.max_distance
            ));
        }
        advice
    }

    /// The summary as lines for stderr.
    pub fn lines(&self) -> Vec<String> {
        let mut first = format!(
            "diagnostics: {} hits, {} out of steps",
            percent(self.hits as f64 / self.pixels.max(1) as f64),
            percent(self.out_of_steps_fraction)
        );
        if let (Some(share), Some(worst)) = (self.overstated_fraction, self.worst_gradient) {
            first += &format!(
                ", {} of hits with gradient > {OVERSTATED_GRADIENT} (worst {worst:.3})",
                percent(share)
            );
        }
        if let Some(overshoots) = self.overshoots {
            first += &format!(", {overshoots} overshoot(s)");
        }
        let mut lines = vec![first];
        lines.extend(self.advice.iter().map(|a| format!("advice: {a}")));
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::{Aov, AovSet};
    use crate::scene::Scene;

    fn frame(termination: &[f32], gradient: &[f32], overshoot: &[f32]) -> Frame {
        let aovs = AovSet::new([Aov::Termination, Aov::Residual, Aov::Grad, Aov::Overshoot]);
        let mut frame = Frame::zeroed(termination.len() as u32, 1, &aovs);
        frame.layer_mut(Aov::Termination).unwrap().channels[0] = termination.to_vec();
        frame.layer_mut(Aov::Residual).unwrap().channels[0] = vec![1.0; termination.len()];
        frame.layer_mut(Aov::Grad).unwrap().channels[0] = gradient.to_vec();
        frame.layer_mut(Aov::Overshoot).unwrap().channels[0] = overshoot.to_vec();
        frame
    }

    fn scene(render: &str) -> Scene {
        Scene::parse(
            &format!(
                "version = 1\n[render]\n{render}\n[object]\ntype = \"sphere\"\nradius = 1.0\n"
            ),
            "t.toml",
        )
        .unwrap()
    }

    #[test]
    fn without_the_termination_aov_hits_come_from_the_kernels_summary() {
        // --aov steps,beauty: no termination channel to count from.
        let frame = Frame::zeroed(4, 1, &AovSet::new([Aov::Steps]));
        let summary = TraceSummary::from_planes(&[3.0; 4], &[1.0, 1.0, 2.0, 0.0]);
        let mut tally = DiagnosticsTally::new(MarchSettings::from(&scene("")));
        tally.add(&frame);
        let d = tally.with_summary(&summary).finish();
        assert_eq!(d.hits, 2);
        assert_eq!(d.out_of_steps_fraction, 0.25);
        assert!(d.lines()[0].starts_with("diagnostics: 50.00% hits, 25.00% out of steps"));
        // With it, the channel's counts stand.
        let f = frame_with_termination(&[1.0, 0.0, 0.0, 0.0]);
        let mut tally = DiagnosticsTally::new(MarchSettings::from(&scene("")));
        tally.add(&f);
        assert_eq!(tally.with_summary(&summary).finish().hits, 1);
    }

    fn frame_with_termination(termination: &[f32]) -> Frame {
        frame(
            termination,
            &vec![1.0; termination.len()],
            &vec![0.0; termination.len()],
        )
    }

    #[test]
    fn a_true_distance_gets_no_advice() {
        let d = Diagnostics::of(
            &frame(&[1.0, 1.0, 0.0], &[1.0, 0.999, 0.0], &[0.0; 3]),
            &scene(""),
        );
        assert_eq!(d.hits, 2);
        assert_eq!(d.overstated_fraction, Some(0.0));
        assert_eq!(d.overshoots, Some(0));
        assert!(d.advice.is_empty(), "{:?}", d.advice);
    }

    #[test]
    fn each_problem_names_the_setting_to_change() {
        // Half the hits overstate by 2x, one ray stepped through, one of
        // four pixels ran out of steps.
        let f = frame(
            &[1.0, 1.0, 2.0, 0.0],
            &[2.0, 1.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0],
        );
        let d = Diagnostics::of(&f, &scene("lipschitz = 1.0"));
        assert_eq!(d.overstated_fraction, Some(0.5));
        assert_eq!(d.worst_gradient, Some(2.0));
        assert_eq!(d.out_of_steps_fraction, 0.25);
        let advice = d.advice.join("\n");
        // Its last distance (1) is far above the threshold (0.001); the
        // frame has no t to say how far it went.
        assert!(
            advice.contains("25.00% of pixels ran out of steps far from any surface, their steps shrinking slowly as rays grazing a floor toward the horizon do: lower render.max_distance (now 1000), or raise render.max_steps (now 256)"),
            "{advice}"
        );
        assert!(
            advice.contains("set render.lipschitz = 2.000 (now 1) or render.step_scale = 0.500"),
            "{advice}"
        );
        assert!(
            advice.contains("1 step(s) went through a surface (25.00% of pixels)"),
            "{advice}"
        );
        // A tracer that already divides by 2 needs no lipschitz advice.
        let d = Diagnostics::of(&f, &scene("lipschitz = 2.0"));
        assert!(!d.advice.join("\n").contains("lipschitz"), "{:?}", d.advice);
    }

    /// Rays out of steps close to a surface want more steps; those far
    /// from any (their last distance over ten thresholds) want a nearer
    /// max_distance, and the advice says how far the hits and they went.
    #[test]
    fn rays_out_of_steps_far_from_a_surface_are_told_apart() {
        let aovs = AovSet::new([Aov::Termination, Aov::Residual, Aov::T]);
        let mut f = Frame::zeroed(1000, 1, &aovs);
        let mut set = |aov: Aov, value: &dyn Fn(usize) -> f32| {
            f.layer_mut(aov).unwrap().channels[0] = (0..1000).map(value).collect();
        };
        // 0..10 near a surface, 10..30 far from any, the rest hits.
        set(Aov::Termination, &|i| if i < 30 { 2.0 } else { 1.0 });
        set(Aov::Residual, &|i| match i {
            i if i < 10 => 0.005,
            i if i < 30 => 0.5,
            _ => 0.0,
        });
        set(Aov::T, &|i| if i < 30 { 40.0 + i as f32 } else { 12.5 });
        let d = Diagnostics::of(&f, &scene(""));
        assert_eq!(d.out_of_steps_fraction, 0.03);
        assert_eq!(d.far_out_of_steps_fraction, Some(0.02));
        assert_eq!(d.far_out_of_steps_t, Some([50.0, 69.0]));
        assert_eq!(d.farthest_hit_t, Some(12.5));
        assert_eq!(
            d.advice,
            [
                "1.00% of pixels ran out of steps close to a surface: raise render.max_steps (now 256) or render.hit_epsilon (now 0.001)",
                "2.00% of pixels ran out of steps far from any surface, their steps shrinking slowly as rays grazing a floor toward the horizon do: lower render.max_distance (now 1000) toward the farthest hit, t = 12.5 (these rays had reached t = 50.0 .. 69.0), or raise render.max_steps (now 256)",
            ]
        );
    }

    /// A frame of 480x360 pixels (172,800), `bad` of them showing every
    /// problem at once: out of steps, a gradient of 2 (hits), a step
    /// through the surface, a near miss past the maximum distance.
    fn frame_with_bad_pixels(bad: usize) -> Frame {
        let pixels = 480 * 360;
        let aovs = AovSet::new([
            Aov::Termination,
            Aov::Residual,
            Aov::T,
            Aov::Grad,
            Aov::Overshoot,
        ]);
        let mut frame = Frame::zeroed(480, 360, &aovs);
        let mut set = |aov: Aov, value: &dyn Fn(usize) -> f32| {
            frame.layer_mut(aov).unwrap().channels[0] = (0..pixels).map(value).collect();
        };
        // Pixels 0..bad ran out of steps, bad..2 bad are near misses, the
        // rest hit, and of those 2 bad..3 bad overstate and overshoot.
        let (a, b, c) = (bad, 2 * bad, 3 * bad);
        set(Aov::Termination, &|i| match i {
            i if i < a => 2.0,
            i if i < b => 0.0,
            _ => 1.0,
        });
        set(Aov::Residual, &|i| {
            if (a..b).contains(&i) {
                0.002
            } else {
                0.0
            }
        });
        set(Aov::T, &|i| if (a..b).contains(&i) { 2000.0 } else { 1.0 });
        set(Aov::Grad, &|i| if (b..c).contains(&i) { 2.0 } else { 1.0 });
        set(Aov::Overshoot, &|i| {
            if (b..c).contains(&i) {
                1.0
            } else {
                0.0
            }
        });
        frame
    }

    #[test]
    fn one_pixel_in_172800_gives_no_advice_and_one_percent_does() {
        let settings = scene("lipschitz = 1.0");
        let d = Diagnostics::of(&frame_with_bad_pixels(1), &settings);
        assert_eq!(d.pixels, 172_800);
        assert_eq!(d.overshoots, Some(1));
        assert_eq!(d.near_misses, 1);
        assert_eq!(d.out_of_steps_fraction, 1.0 / 172_800.0);
        assert_eq!(d.overshot_fraction, Some(1.0 / 172_800.0));
        assert_eq!(d.overstated_fraction, Some(1.0 / 172_798.0));
        assert_eq!(d.advice, Vec::<String>::new());

        // 1728 pixels (1%) of each: every line of advice, with its share.
        let d = Diagnostics::of(&frame_with_bad_pixels(1728), &settings);
        assert_eq!(d.advice.len(), 4, "{:?}", d.advice);
        assert!(
            d.advice[0].starts_with("1.00% of pixels ran out of steps"),
            "{:?}",
            d.advice
        );
        assert!(
            d.advice[1].starts_with("1.02% of hits see a gradient above 1.05 (worst 2.000)"),
            "{:?}",
            d.advice
        );
        assert_eq!(
            d.advice[2],
            "1728 step(s) went through a surface (1.00% of pixels): lower render.step_scale (now 1)"
        );
        assert!(
            d.advice[3].starts_with("1728 rays passed render.max_distance"),
            "{:?}",
            d.advice
        );

        // Just at the threshold (0.1%, 172.8 pixels): 172 say nothing, 174 do.
        assert!(Diagnostics::of(&frame_with_bad_pixels(172), &settings)
            .advice
            .is_empty());
        assert_eq!(
            Diagnostics::of(&frame_with_bad_pixels(174), &settings)
                .advice
                .len(),
            4
        );
    }

    #[test]
    fn summary_counts_hits_and_budget_exhaustion() {
        let s = TraceSummary::from_planes(&[2.0, 32.0, 7.0, 32.0], &[1.0, 2.0, 0.0, 1.0]);
        assert_eq!(s.pixels, 4);
        assert_eq!(s.max_steps_used, 32);
        assert_eq!(s.mean_steps(), 73.0 / 4.0);
        assert_eq!(s.hit_fraction(), 0.5);
        assert_eq!(s.out_of_steps_fraction(), 0.25);
    }
}
