//! The PNG views as people read them: the `lit` example's step map uses the
//! whole colour map, every view keeps the render's size with its legend in
//! a file of its own, and object ids get distinct colours.

mod common;

use common::vkmarch;

use vkmarch::film::{Aov, AovSet};
use vkmarch::output::views::{self, HeatmapRange, ViewSettings, STEP_VIEWS};

/// The share of pixels in each tenth of the colour map, for `values`
/// mapped over `(lo, hi)`.
fn tenths(values: &[f32], (lo, hi): (f32, f32)) -> [f64; 10] {
    let mut bins = [0.0; 10];
    for v in values {
        let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
        bins[((t * 10.0) as usize).min(9)] += 1.0 / values.len() as f64;
    }
    bins
}

#[test]
fn the_lit_step_map_spans_the_colour_map() {
    let Some(mut session) = common::session() else {
        return;
    };
    let scene = common::load_scene("examples/lit.toml")
        .with_values(&[("render.width", 160.into()), ("render.height", 90.into())])
        .unwrap();
    let aovs = AovSet::new([Aov::Steps, Aov::StepsMean, Aov::StepsMax, Aov::Termination]);
    let frame = session.renderer.render(&scene, &aovs).unwrap().frame;
    let steps = frame.channel("steps.Y").unwrap();
    let most = steps.iter().copied().fold(0.0, f32::max);
    assert!(most > 100.0, "lit's rays take up to {most} steps");

    // The old rule, 0 .. max_steps (256): most pixels in the bottom tenth.
    let old = tenths(steps, (0.0, 256.0));
    let auto = views::step_limits(steps, frame.channel("termination.Y"), HeatmapRange::Auto);
    let new = tenths(steps, auto);
    let used = |bins: &[f64; 10]| bins.iter().filter(|b| **b >= 0.01).count();
    assert!(old[0] > 0.6, "{old:?}");
    assert!(used(&old) <= 5, "{old:?}");
    // Auto: every tenth of the map holds some of the picture.
    assert!(used(&new) >= 9, "{new:?} over {auto:?}");
    assert!(new[0] < old[0] - 0.1, "{new:?} over {auto:?}");
    // Rays of 20 and 60 steps, which the old rule put 0.16 of the map
    // apart, are far apart on it.
    let t = |v: f32| ((v - auto.0) / (auto.1 - auto.0)).clamp(0.0, 1.0);
    assert!(t(60.0) - t(20.0) > 0.3, "{auto:?}");

    // The views draw exactly that, and the three step AOVs use one rule.
    let settings = ViewSettings::default();
    let picture = views::picture(&frame, Aov::Steps, &settings).unwrap();
    for (i, v) in steps.iter().enumerate().step_by(97) {
        assert_eq!(
            picture.pixels[i],
            vkmarch::output::colormap::turbo_rgb8(t(*v))
        );
    }
    for aov in STEP_VIEWS {
        let values = frame.layer(aov).unwrap().channels[0].clone();
        let limits =
            views::step_limits(&values, frame.channel("termination.Y"), HeatmapRange::Auto);
        let legend = views::picture(&frame, aov, &settings).unwrap().legend;
        assert!(
            legend.contains(&format!("{} .. {} (auto", limits.0, limits.1)),
            "{legend}"
        );
    }
}

#[test]
fn every_view_keeps_the_renders_size_and_its_legend_is_a_file() {
    if !common::vulkan_available() {
        return;
    }
    let dir = common::scratch_dir("views-size");
    let exr = dir.join("f.exr");
    let names = views::view_names().replace(' ', "");
    let output = vkmarch(&[
        "render",
        "examples/fifty-blend.toml",
        "-o",
        exr.to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "54",
        "--aov",
        "all",
        "--png-aov",
        &names,
        "--png-legend",
        "--heatmap-range",
        "0..64",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for spec in views::PNG_VIEWS {
        let name = spec.aov.name();
        let view = image::open(dir.join(format!("f.{name}.png"))).unwrap();
        assert_eq!((view.width(), view.height()), (96, 54), "{name}");
        let legend = image::open(dir.join(format!("f.{name}.legend.png"))).unwrap();
        assert_eq!(legend.width(), vkmarch::output::MIN_LEGEND_WIDTH, "{name}");
    }
    // fifty-blend's fifty objects: many distinct colours, misses black.
    let objects = image::open(dir.join("f.object.png")).unwrap().to_rgb8();
    let mut colours: Vec<[u8; 3]> = objects.pixels().map(|p| p.0).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() >= 10, "{}", colours.len());
    // --heatmap-range is recorded, so --skip-existing re-renders on a change.
    let header = common::read_exr(&exr);
    let range = header.layer_data[0]
        .attributes
        .other
        .get(&exr::prelude::Text::from("vkmarch/heatmapRange"))
        .map(|v| format!("{v:?}"));
    assert!(range.is_some_and(|r| r.contains("0..64")));
}
