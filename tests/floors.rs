//! The bench's floor kernels do the work they stand for: the tutorial
//! floors render the displaced preset's pixels, with literal and with
//! uniform constants alike, and every floor runs and is timed under the
//! validation layer.

mod common;

use vkmarch::bench::{FloorKernel, Floors};
use vkmarch::film::{Aov, AovSet};

#[test]
fn tutorial_floors_render_the_displaced_preset() {
    let Some(mut session) = common::session() else {
        return;
    };
    let (width, height) = (72, 64);
    let scene = common::load_scene("examples/seed/displaced.toml")
        .with_resolution(Some(width), Some(height))
        .unwrap();
    let frame = session
        .renderer
        .render(&scene, &AovSet::new([Aov::Beauty]))
        .unwrap()
        .frame;
    let mut floors = Floors::new(session.renderer.device(), width, height).unwrap();
    for kernel in [FloorKernel::TutorialLiteral, FloorKernel::TutorialUniform] {
        let image = floors.image(kernel).unwrap();
        assert_eq!(image.len(), frame.pixel_count());
        let mut lit = 0;
        let agreeing = (0..image.len())
            .filter(|&i| {
                lit += usize::from(image[i][0] > 0.0);
                ["R", "G", "B"]
                    .iter()
                    .enumerate()
                    .all(|(c, name)| (image[i][c] - frame.channel(name).unwrap()[i]).abs() < 1e-3)
            })
            .count();
        assert!(lit > 100, "{kernel:?}: {lit} lit pixels");
        assert!(
            agreeing as f64 >= 0.999 * image.len() as f64,
            "{kernel:?}: {agreeing} of {} pixels agree",
            image.len()
        );
    }
    // The store floor writes each pixel's own coordinates: row 0 first.
    let stored = floors.image(FloorKernel::Store).unwrap();
    assert_eq!(
        stored[width as usize * 3 + 5],
        [5.0 / 72.0, 3.0 / 64.0, 0.0, 1.0]
    );
    for kernel in FloorKernel::ALL {
        let time = floors.time(kernel).unwrap();
        assert!(
            time.is_some_and(|t| t.as_nanos() > 0),
            "{kernel:?}: {time:?}"
        );
    }
    drop(floors);
    common::assert_validation_clean(&session);
}
