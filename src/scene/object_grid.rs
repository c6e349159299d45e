//! A scene of many objects, generated: the square grid the bench's `grid`
//! case and the culling tests render, so both measure the same scene.

/// A square grid of `n` spheres, boxes and tori (in turn) on a ground
/// plane, one union, seen from above at an angle, at `width` x `height`;
/// `render_keys` are more lines of the `[render]` table (`cull = "never"`).
pub fn object_grid(n: usize, width: u32, height: u32, render_keys: &str) -> String {
    let side = (n as f64).sqrt().ceil().max(1.0) as usize;
    let cell = 8.0 / side as f64;
    let r = 0.35 * cell;
    let mut children =
        vec!["{ type = \"plane\", normal = [0.0, 1.0, 0.0], offset = 0.0 }".to_owned()];
    for i in 0..n {
        let x = -4.0 + ((i % side) as f64 + 0.5) * cell;
        let z = -4.0 + ((i / side) as f64 + 0.5) * cell;
        children.push(match i % 3 {
            0 => format!("{{ type = \"sphere\", radius = {r:.5}, center = [{x:.5}, {r:.5}, {z:.5}] }}"),
            1 => format!(
                "{{ type = \"box\", size = [{s:.5}, {s:.5}, {s:.5}], center = [{x:.5}, {h:.5}, {z:.5}] }}",
                s = 1.4 * r,
                h = 0.7 * r
            ),
            _ => format!(
                "{{ type = \"torus\", major_radius = {:.5}, minor_radius = {:.5}, center = [{x:.5}, {:.5}, {z:.5}] }}",
                0.7 * r,
                0.3 * r,
                0.3 * r
            ),
        });
    }
    format!(
        "version = 1\n\n[render]\nwidth = {width}\nheight = {height}\nmax_steps = 128\nmax_distance = 40.0\n{render_keys}\n\n\
         [camera]\ntype = \"look-at\"\nposition = [0.0, 7.0, -9.0]\ntarget = [0.0, 0.0, 0.0]\nfov = 50.0\n\n\
         [shading]\nmodel = \"normals\"\n\n[object]\ntype = \"union\"\nchildren = [\n  {}\n]\n",
        children.join(",\n  ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_parses_with_its_objects() {
        let scene =
            crate::scene::Scene::parse(&object_grid(10, 64, 36, "cull = \"never\""), "grid.toml")
                .unwrap_or_else(|err| panic!("{err}"));
        // The plane and the ten objects, in order.
        assert_eq!(scene.compiled().objects.len(), 11);
        assert_eq!(scene.compiled().objects[3], "torus3");
        assert_eq!(scene.width(), 64);
    }
}
