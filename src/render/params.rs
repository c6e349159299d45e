//! The kernel's push-constant block, written member by member at the offsets
//! naga reflected from the shader, so the Rust side cannot drift from the WGSL.

use crate::scene::{Filter, Scene};
use crate::shader::kernel as shaders;

/// Columns of the grid of `spp` strata: as square as the count allows.
pub(crate) fn strata_columns(spp: u32) -> u32 {
    (spp as f64).sqrt().ceil().max(1.0) as u32
}

/// A tile of the image: origin and size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tile {
    /// Column of its left edge, from the image's left.
    pub x: u32,
    /// Row of its top edge, from the image's top (row 0).
    pub y: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// The largest tile, in pixels; each tile is one dispatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileSize {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl TileSize {
    /// A `side x side` tile.
    pub const fn square(side: u32) -> Self {
        Self {
            width: side,
            height: side,
        }
    }
}

impl std::str::FromStr for TileSize {
    type Err = String;

    /// `WxH`, or `N` for N x N; both sides at least 1.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let side = |s: &str| match s.trim().parse::<u32>() {
            Ok(0) => Err(format!("must be at least 1 pixel, got {text:?}")),
            Ok(n) => Ok(n),
            Err(_) => Err(format!("expected WxH or N in whole pixels, got {text:?}")),
        };
        match text.split_once(['x', 'X']) {
            Some((w, h)) => Ok(Self {
                width: side(w)?,
                height: side(h)?,
            }),
            None => side(text).map(Self::square),
        }
    }
}

#[derive(Clone)]
pub(crate) struct PushConstants {
    bytes: Vec<u8>,
    written: Vec<bool>,
    /// Each member's value as a WGSL expression, for a specialised kernel;
    /// `None` where a value has no literal (an infinite miss depth).
    literals: Vec<Option<String>>,
    /// A zero of each member's type, standing in for those left unbaked.
    zeros: Vec<String>,
}

impl PushConstants {
    fn new() -> Self {
        Self {
            bytes: vec![0; shaders::TRACE_IMMEDIATE_SIZE as usize],
            written: vec![false; shaders::TRACE_IMMEDIATE_MEMBERS.len()],
            literals: vec![None; shaders::TRACE_IMMEDIATE_MEMBERS.len()],
            zeros: vec![String::new(); shaders::TRACE_IMMEDIATE_MEMBERS.len()],
        }
    }

    fn index(member: &str) -> usize {
        shaders::TRACE_IMMEDIATE_MEMBERS
            .iter()
            .position(|(name, _)| *name == member)
            .unwrap_or_else(|| panic!("trace.wgsl has no Params member {member}"))
    }

    fn literal(&mut self, member: &str, scalar: &str, values: Vec<Option<String>>) {
        let index = Self::index(member);
        self.zeros[index] = match values.len() {
            1 => format!("{scalar}()"),
            n => format!("vec{n}<{scalar}>()"),
        };
        let values: Option<Vec<String>> = values.into_iter().collect();
        self.literals[index] = values.map(|values| match values.len() {
            1 => values[0].clone(),
            n => format!("vec{n}<{scalar}>({})", values.join(", ")),
        });
    }

    /// The frame's values as trace.wgsl's `Params(...)` and the members a
    /// specialised kernel reads from it. The tile's origin and size change
    /// with every dispatch; the image size and the time stay push constants
    /// too, so renders of one still at other sizes or times (a preview, a
    /// user function of `scene_time`) share a kernel; a value without a
    /// literal (an infinite miss depth) stays one as well, and so do the
    /// `varying` members (those an animation changes).
    pub(crate) fn baked(&self, varying: &[&str]) -> (String, Vec<&'static str>) {
        const KEPT: [&str; 4] = ["tile_origin", "tile_size", "image_size", "time"];
        let mut members = Vec::new();
        let mut values = Vec::new();
        for (((name, _), literal), zero) in shaders::TRACE_IMMEDIATE_MEMBERS
            .iter()
            .zip(&self.literals)
            .zip(&self.zeros)
        {
            match literal
                .as_ref()
                .filter(|_| !KEPT.contains(name) && !varying.contains(name))
            {
                Some(literal) => {
                    members.push(*name);
                    values.push(literal.clone());
                }
                // Read from the push constants: any value of its type will do.
                None => values.push(zero.clone()),
            }
        }
        (format!("Params({})", values.join(", ")), members)
    }

    fn put(&mut self, member: &str, words: &[[u8; 4]]) {
        let index = Self::index(member);
        let offset = shaders::TRACE_IMMEDIATE_MEMBERS[index].1 as usize;
        for (i, word) in words.iter().enumerate() {
            self.bytes[offset + 4 * i..offset + 4 * i + 4].copy_from_slice(word);
        }
        self.written[index] = true;
    }

    fn u32s(&mut self, member: &str, values: &[u32]) {
        let words: Vec<[u8; 4]> = values.iter().map(|v| v.to_le_bytes()).collect();
        self.put(member, &words);
        self.literal(
            member,
            "u32",
            values.iter().map(|v| Some(format!("{v}u"))).collect(),
        );
    }

    fn f32s(&mut self, member: &str, values: &[f32]) {
        let words: Vec<[u8; 4]> = values.iter().map(|v| v.to_le_bytes()).collect();
        self.put(member, &words);
        let literals = values.iter().map(|v| crate::sdf::compile::wgsl_f32(*v));
        self.literal(member, "f32", literals.collect());
    }

    /// Everything but the tile for tracing a frame of `scene`, writing the
    /// AOV groups in `aov_groups` (the kernel's AOV_GROUP_* bits); made once
    /// per frame, since the bound takes a walk of the scene's tree.
    pub(crate) fn for_frame(scene: &Scene, aov_groups: u32) -> Self {
        let file = &scene.file;
        let mut block = Self::new();
        // Written per tile; zero in a specialised kernel's constants.
        block.u32s("tile_origin", &[0, 0]);
        block.u32s("tile_size", &[0, 0]);
        block.u32s("image_size", &[scene.width(), scene.height()]);
        block.u32s("max_steps", &[file.render.max_steps]);
        block.f32s("hit_epsilon", &[file.render.hit_epsilon]);
        block.f32s("max_distance", &[file.render.max_distance]);
        block.f32s("normal_epsilon", &[file.shading.normal_epsilon]);
        block.f32s("step_scale", &[scene.step_multiplier()]);
        block.f32s("over_relaxation", &[file.render.over_relaxation]);
        block.f32s("hit_cone", &[scene.hit_cone()]);
        block.u32s("aov_groups", &[aov_groups]);

        block.f32s("time", &[scene.time]);
        block.u32s("spp", &[file.render.spp]);
        block.u32s("strata_columns", &[strata_columns(file.render.spp)]);
        block.u32s(
            "pixel_filter",
            &[match file.render.filter {
                Filter::Box => shaders::TRACE_FILTER_BOX,
                Filter::Gaussian => shaders::TRACE_FILTER_GAUSSIAN,
            }],
        );
        block.f32s("miss_depth", &[file.render.miss_depth]);
        let (centre, radius) = scene.march_bound().unwrap_or((glam::Vec3::ZERO, -1.0));
        block.f32s("bound", &[centre.x, centre.y, centre.z, radius]);
        block
    }

    /// The members whose values differ between the frame blocks `frames`.
    pub(crate) fn varying_members(frames: &[Self]) -> Vec<&'static str> {
        let Some(first) = frames.first() else {
            return Vec::new();
        };
        shaders::TRACE_IMMEDIATE_MEMBERS
            .iter()
            .enumerate()
            .filter(|(index, _)| {
                frames
                    .iter()
                    .any(|frame| frame.literals[*index] != first.literals[*index])
            })
            .map(|(_, (name, _))| *name)
            .collect()
    }

    /// The frame's block for tracing `tile`.
    pub(crate) fn for_tile(&self, tile: Tile) -> Self {
        let mut block = self.clone();
        block.u32s("tile_origin", &[tile.x, tile.y]);
        block.u32s("tile_size", &[tile.width, tile.height]);
        debug_assert!(
            block.unwritten().is_empty(),
            "Params members left unset: {:?}",
            block.unwritten()
        );
        block
    }

    pub(crate) fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    fn unwritten(&self) -> Vec<&'static str> {
        shaders::TRACE_IMMEDIATE_MEMBERS
            .iter()
            .zip(&self.written)
            .filter(|(_, written)| !**written)
            .map(|((name, _), _)| *name)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_member_is_written() {
        let scene = Scene::parse(
            "version = 1\n[render]\npixel_cone = 1.0\n[object]\ntype = \"sphere\"\nradius = 1.0\n",
            "t.toml",
        )
        .unwrap();
        let tile = Tile {
            x: 8,
            y: 16,
            width: 4,
            height: 2,
        };
        let block = PushConstants::for_frame(&scene, 7).for_tile(tile);
        assert_eq!(block.unwritten(), Vec::<&str>::new());
        let offset = |name: &str| {
            shaders::TRACE_IMMEDIATE_MEMBERS
                .iter()
                .find(|(n, _)| *n == name)
                .unwrap()
                .1 as usize
        };
        let word = |at: usize| u32::from_le_bytes(block.bytes()[at..at + 4].try_into().unwrap());
        assert_eq!(word(offset("tile_origin") + 4), 16);
        assert_eq!(word(offset("max_steps")), crate::scene::DEFAULT_MAX_STEPS);
        assert_eq!(f32::from_bits(word(offset("max_distance"))), 1000.0);
        assert_eq!(f32::from_bits(word(offset("over_relaxation"))), 1.4);
        // The tutorial camera at 720x720: a pixel's half-width at t = 1.
        assert_eq!(f32::from_bits(word(offset("hit_cone"))), 1.0 / 720.0);
        // The unit sphere's bound, grown by the cone's threshold within it.
        let bound: Vec<f32> = (0..4)
            .map(|k| f32::from_bits(word(offset("bound") + 4 * k)))
            .collect();
        assert_eq!(bound[..3], [0.0; 3]);
        assert!(bound[3] > 1.0 && bound[3] < 1.01, "{bound:?}");
    }
}
